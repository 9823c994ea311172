"""Small text files the server reads once at start (consent, protocol, questionnaires): their
UTF-8 text, or one error naming the file and the problem."""

from __future__ import annotations

from pathlib import Path


def read_text_file(path: Path, *, what: str, max_bytes: int, error: type[Exception] = ValueError) -> str:
    """The text of ``path``; ``error`` saying ``what`` (e.g. "consent file PATH") does not exist,
    cannot be read, is larger than ``max_bytes`` [bytes] or is not UTF-8."""
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        raise error(f"{what} does not exist") from None
    except OSError as problem:
        raise error(f"{what} cannot be read ({problem.strerror or problem})") from None
    if len(data) > max_bytes:
        raise error(f"{what} is {len(data)} bytes; at most {max_bytes} are taken")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as problem:
        raise error(f"{what} is not UTF-8 text (byte {problem.start})") from None
