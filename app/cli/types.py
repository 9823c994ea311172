"""The command line's argument types and its one error: each bad value gets one line naming it."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path


class CliError(Exception):
    """A problem with the command's input, reported as one line."""


class OneLineParser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, no usage dump
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def int_at_least(low: int, high: int | None = None) -> Callable[[str], int]:
    """An argparse type: an integer >= ``low`` (and <= ``high``); argparse names the option."""
    wanted = f"an integer >= {low}" if high is None else f"an integer in [{low}, {high}]"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {wanted}, got {text!r}") from None
        if value < low or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"must be {wanted}, got {value}")
        return value

    return parse


def float_in(low: float, high: float) -> Callable[[str], float]:
    """An argparse type: a finite number in [low, high]."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"must be a number in [{low:g}, {high:g}], got {text!r}"
            ) from None
        if not low <= value <= high:  # NaN fails too
            raise argparse.ArgumentTypeError(f"must be a number in [{low:g}, {high:g}], got {text}")
        return value

    return parse


def existing_db(text: str) -> Path:
    """An argparse type for ``--db`` of a command that needs the database to exist.

    A mistyped path must not silently become a new, empty database; ``racelab serve`` creates one.
    """
    path = Path(text)
    if not path.is_file():
        raise argparse.ArgumentTypeError(
            f"no database {path} (racelab serve --db {path} creates one; check the path)"
        )
    return path


def output_path(text: str | None, what: str) -> Path | None:
    if text is None:
        return None
    path = Path(text)
    if not path.parent.is_dir():
        raise CliError(f"{what} folder {path.parent} does not exist")
    return path


def names(text: str) -> tuple[str, ...]:
    return tuple(name.strip() for name in text.split(",") if name.strip())
