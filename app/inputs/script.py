"""Input script files: a time series of (t, steering, throttle, brake) as CSV or JSON.

CSV: a header row naming the columns t, steering, throttle, brake (any order), one row per sample.
JSON: either a list of {"t", "steering", "throttle", "brake"} objects or an object of four
equal-length lists. t in seconds from the trial's start; steering in [-1, 1] (+ left);
pedals as readings that the human mapping's calibration turns into [0, 1].
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

from controllers.human import InputScript

COLUMNS = ("t", "steering", "throttle", "brake")


class ScriptError(ValueError):
    """A script file that cannot be read as an input time series."""


def load_script(path: Path) -> InputScript:
    """The script in ``path`` (.csv or .json); ScriptError names what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise ScriptError(f"script file {path} does not exist")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as error:
        raise ScriptError(f"script file {path} cannot be read: {error}") from None
    columns = _parse_json(text, path) if path.suffix.lower() == ".json" else _parse_csv(text, path)
    try:
        return InputScript(**columns)
    except ValueError as error:
        raise ScriptError(f"script file {path}: {error}") from None


def _parse_csv(text: str, path: Path) -> dict[str, list[float]]:
    rows = list(csv.reader(line for line in text.splitlines() if line.strip()))
    if not rows:
        raise ScriptError(f"script file {path} is empty")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise ScriptError(f"script file {path}: header lacks column(s) {', '.join(missing)}")
    columns: dict[str, list[float]] = {c: [] for c in COLUMNS}
    for number, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise ScriptError(f"script file {path}, line {number}: {len(row)} fields, expected {len(header)}")
        for c in COLUMNS:
            columns[c].append(_number(row[header.index(c)], f"{path}, line {number}, column {c}"))
    return columns


def _parse_json(text: str, path: Path) -> dict[str, list[float]]:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        raise ScriptError(
            f"script file {path} is not valid JSON: {error.msg} at line {error.lineno}"
        ) from None
    if isinstance(data, list):
        columns: dict[str, list[float]] = {c: [] for c in COLUMNS}
        for i, item in enumerate(data):
            if not isinstance(item, dict) or any(c not in item for c in COLUMNS):
                raise ScriptError(f"script file {path}, sample {i}: needs keys {', '.join(COLUMNS)}")
            for c in COLUMNS:
                columns[c].append(_number(item[c], f"{path}, sample {i}, {c}"))
        return columns
    if isinstance(data, dict) and all(isinstance(data.get(c), list) for c in COLUMNS):
        return {c: [_number(v, f"{path}, {c}[{i}]") for i, v in enumerate(data[c])] for c in COLUMNS}
    raise ScriptError(f"script file {path}: expected a list of samples or an object of lists {COLUMNS}")


def _number(value: object, where: str) -> float:
    if isinstance(value, bool):
        raise ScriptError(f"script {where}: {value!r} is not a number")
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ScriptError(f"script {where}: {value!r} is not a number") from None
    if not math.isfinite(number):
        raise ScriptError(f"script {where}: NaN or infinite value")
    return number
