"""Device profiles: which joystick axes are the wheel and pedals, and what their raw readings mean.

A profile lives in a JSON file under ``app/inputs/devices/`` (or the folder given to ``racelab serve --devices``) (one object per file). Raw readings are what
pygame's ``Joystick.get_axis`` returns, in [-1, 1] (SDL's Sint16 divided by 32768). A profile turns
them into a :class:`~controllers.human.HumanInput` that is already normalised: steering in [-1, 1]
with +1 a full LEFT turn (counter-clockwise, towards +y), throttle and brake in [0, 1].

JSON fields (all required unless marked optional):

- ``name`` (str): the profile's key, as a session selects it (e.g. ``"logitech_g29"``).
- ``match`` (list of str): case-insensitive substrings of the SDL joystick name it applies to.
- ``steering_axis``, ``throttle_axis``, ``brake_axis`` (int in 0..15); ``clutch_axis`` (optional).
- ``steering_left``, ``steering_right`` (number): raw steering at full left and full right lock.
- ``throttle_rest``, ``throttle_pressed``, ``brake_rest``, ``brake_pressed`` (number): raw pedal
  readings released and fully pressed.
- ``dead_zone`` (number in [0, 1)): steering magnitude, after mapping, that still counts as centred.
- ``pedal_dead_zone`` (optional number in [0, 1), default 0): pedal travel that still counts as released.
- ``notes`` (optional str or list of str): sources and caveats, for people.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from controllers.human import HumanInput, pedal_fraction

MAX_AXIS_INDEX = 15
"""Highest joystick axis index a profile may name [-]."""

DEVICES_DIR = Path(__file__).resolve().parent / "devices"
"""The folder of the device profiles that ship with RaceLab (inside the package)."""

_AXES = ("steering_axis", "throttle_axis", "brake_axis")
_RAWS = (
    "steering_left",
    "steering_right",
    "throttle_rest",
    "throttle_pressed",
    "brake_rest",
    "brake_pressed",
)
_REQUIRED = ("name", "match", *_AXES, *_RAWS, "dead_zone")
_OPTIONAL = ("clutch_axis", "pedal_dead_zone", "notes")


@dataclass(frozen=True)
class DeviceProfile:
    """How one kind of wheel-and-pedals (or gamepad) maps onto steering, throttle and brake."""

    name: str
    """Key a session selects the profile by."""
    match: tuple[str, ...]
    """Case-insensitive substrings of the SDL joystick name this profile applies to."""
    steering_axis: int
    """Joystick axis index of the steering wheel [-]."""
    throttle_axis: int
    """Joystick axis index of the throttle pedal [-]."""
    brake_axis: int
    """Joystick axis index of the brake pedal [-]."""
    steering_left: float
    """Raw steering reading at full left lock [-]; maps to steering +1."""
    steering_right: float
    """Raw steering reading at full right lock [-]; maps to steering -1."""
    throttle_rest: float
    """Raw throttle reading with the pedal released [-]; maps to 0."""
    throttle_pressed: float
    """Raw throttle reading with the pedal fully pressed [-]; maps to 1."""
    brake_rest: float
    """Raw brake reading with the pedal released [-]; maps to 0."""
    brake_pressed: float
    """Raw brake reading with the pedal fully pressed [-]; maps to 1."""
    dead_zone: float = 0.0
    """Mapped steering magnitude that still counts as centred; the rest is rescaled to reach +-1 [-]."""
    pedal_dead_zone: float = 0.0
    """Pedal travel fraction that still counts as released; the rest is rescaled to reach 1 [-]."""
    clutch_axis: int | None = None
    """Joystick axis index of the clutch pedal, if any [-]; read by nothing yet, kept for completeness."""
    notes: tuple[str, ...] = ()
    """Sources and caveats for people; no effect on the mapping."""

    def __post_init__(self) -> None:
        problems = _check(self)
        if problems:
            field, detail = problems[0]
            raise ProfileError(
                f"device profile {self.name!r}, field {field}: {detail}", field=field, detail=detail
            )

    @property
    def axes_needed(self) -> int:
        """How many axes a joystick needs for this profile (highest axis index named + 1) [-]."""
        axes = [self.steering_axis, self.throttle_axis, self.brake_axis]
        if self.clutch_axis is not None:
            axes.append(self.clutch_axis)
        return max(axes) + 1

    def matches(self, joystick_name: str) -> bool:
        """Whether ``joystick_name`` contains one of this profile's ``match`` substrings (any case)."""
        lowered = joystick_name.lower()
        return any(m.lower() in lowered for m in self.match)

    def steering(self, raw: float) -> float:
        """Steering in [-1, 1] (+ left) from the raw steering axis reading, after the dead zone."""
        centre = 0.5 * (self.steering_left + self.steering_right)
        half_span = 0.5 * (self.steering_left - self.steering_right)
        s = min(max((raw - centre) / half_span, -1.0), 1.0)
        if abs(s) <= self.dead_zone:
            return 0.0
        return math.copysign((abs(s) - self.dead_zone) / (1.0 - self.dead_zone), s)

    def pedal(self, raw: float, *, rest: float, pressed: float) -> float:
        """Pedal fraction in [0, 1]: 0 at raw ``rest``, 1 at raw ``pressed``, after the pedal dead zone."""
        f = pedal_fraction(raw, rest=rest, pressed=pressed)
        if f <= self.pedal_dead_zone:
            return 0.0
        return (f - self.pedal_dead_zone) / (1.0 - self.pedal_dead_zone)

    def normalise(self, raw_axes: Sequence[float]) -> HumanInput:
        """Steering [-1, 1] (+ left), throttle [0, 1] and brake [0, 1] from all raw axis readings [-].

        ``raw_axes[i]`` is axis i's reading in [-1, 1]; it must hold at least :attr:`axes_needed` values.
        """
        if len(raw_axes) <= max(self.steering_axis, self.throttle_axis, self.brake_axis):
            raise ValueError(
                f"device profile {self.name!r} reads axes {self.steering_axis}, {self.throttle_axis} and "
                f"{self.brake_axis}, but only {len(raw_axes)} axis readings were given"
            )
        return HumanInput(
            steering=self.steering(float(raw_axes[self.steering_axis])),
            throttle=self.pedal(
                float(raw_axes[self.throttle_axis]), rest=self.throttle_rest, pressed=self.throttle_pressed
            ),
            brake=self.pedal(
                float(raw_axes[self.brake_axis]), rest=self.brake_rest, pressed=self.brake_pressed
            ),
        )


class ProfileError(ValueError):
    """A device profile whose values cannot work; ``field`` names the culprit."""

    def __init__(self, message: str, *, field: str, detail: str) -> None:
        super().__init__(message)
        self.field = field
        self.detail = detail


def _check(p: DeviceProfile) -> list[tuple[str, str]]:
    """(field, what is wrong) for each problem with a profile's values (empty when there is none)."""
    problems = []
    if not p.match or any(not m for m in p.match):
        problems.append(("match", "must hold at least one non-empty name substring"))
    for field in (*_AXES, "clutch_axis"):
        index = getattr(p, field)
        if index is not None and not 0 <= index <= MAX_AXIS_INDEX:
            problems.append((field, f"must lie in 0..{MAX_AXIS_INDEX}, got {index}"))
    if p.steering_axis in (p.throttle_axis, p.brake_axis, p.clutch_axis):
        problems.append(("steering_axis", f"axis {p.steering_axis} is also a pedal's axis"))
    for field in (*_RAWS, "dead_zone", "pedal_dead_zone"):
        if not math.isfinite(getattr(p, field)):
            problems.append((field, f"must be a finite number, got {getattr(p, field)}"))
    for a, b in (
        ("steering_left", "steering_right"),
        ("throttle_rest", "throttle_pressed"),
        ("brake_rest", "brake_pressed"),
    ):
        if getattr(p, a) == getattr(p, b):
            problems.append((b, f"must differ from {a}, both are {getattr(p, a)}"))
    for field in ("dead_zone", "pedal_dead_zone"):
        if not 0.0 <= getattr(p, field) < 1.0:
            problems.append((field, f"must lie in [0, 1), got {getattr(p, field)}"))
    return problems


def profile_from_dict(data: object, *, source: str = "<dict>") -> DeviceProfile:
    """The profile described by a parsed JSON object; ValueError naming ``source`` and the field."""
    if not isinstance(data, dict):
        raise ValueError(f"device profile {source}: expected a JSON object, got {type(data).__name__}")
    missing = [f for f in _REQUIRED if f not in data]
    if missing:
        detail = "is missing" if len(missing) == 1 else f"is missing (and so are {', '.join(missing[1:])})"
        raise ProfileError(
            f"device profile {source}, field {missing[0]}: {detail}", field=missing[0], detail=detail
        )
    unknown = sorted(str(k) for k in data if k not in _REQUIRED and k not in _OPTIONAL)
    if unknown:
        detail = f"is not a profile field (known: {', '.join((*_REQUIRED, *_OPTIONAL))})"
        raise ProfileError(
            f"device profile {source}, field {unknown[0]}: {detail}", field=unknown[0], detail=detail
        )

    def fail(field: str, what: str) -> ProfileError:
        detail = f"{what}, got {data[field]!r}"
        return ProfileError(f"device profile {source}, field {field}: {detail}", field=field, detail=detail)

    name = data["name"]
    if not isinstance(name, str) or not name.strip():
        raise fail("name", "must be a non-empty string")
    match = data["match"]
    if isinstance(match, str):
        match = [match]
    if not isinstance(match, list) or not match or not all(isinstance(m, str) and m.strip() for m in match):
        raise fail("match", "must be a non-empty list of non-empty strings")
    values: dict[str, object] = {"name": name, "match": tuple(m.strip() for m in match)}
    for field in (*_AXES, "clutch_axis"):
        if field not in data or (field == "clutch_axis" and data[field] is None):
            continue
        index = data[field]
        if isinstance(index, bool) or not isinstance(index, int):
            raise fail(field, "must be an integer axis index")
        if not 0 <= index <= MAX_AXIS_INDEX:
            raise fail(field, f"must lie in 0..{MAX_AXIS_INDEX}")
        values[field] = index
    for field in (*_RAWS, "dead_zone", "pedal_dead_zone"):
        if field not in data:
            continue
        number = data[field]
        if isinstance(number, bool) or not isinstance(number, int | float):
            raise fail(field, "must be a number")
        if not math.isfinite(number):
            raise fail(field, "must be finite (no NaN or Infinity)")
        values[field] = float(number)
    notes = data.get("notes", ())
    if isinstance(notes, str):
        notes = [notes]
    if not isinstance(notes, list | tuple) or not all(isinstance(n, str) for n in notes):
        raise fail("notes", "must be a string or a list of strings")
    values["notes"] = tuple(notes)
    try:
        return DeviceProfile(**values)  # type: ignore[arg-type]
    except ProfileError as error:
        raise ProfileError(
            f"device profile {source}, field {error.field}: {error.detail}",
            field=error.field,
            detail=error.detail,
        ) from None


def load_profile(path: Path) -> DeviceProfile:
    """The profile in one JSON file; ValueError naming the file and the field that is wrong."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise ValueError(f"device profile {path}: cannot be read: {error}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        raise ValueError(
            f"device profile {path}: not valid JSON: {error.msg} at line {error.lineno}, column {error.colno}"
        ) from None
    return profile_from_dict(data, source=str(path))


def load_profiles(folder: Path = DEVICES_DIR) -> dict[str, DeviceProfile]:
    """Every ``*.json`` profile in ``folder``, by name; ValueError naming the file and field that is wrong."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"device profile folder {folder} does not exist")
    profiles: dict[str, DeviceProfile] = {}
    origin: dict[str, Path] = {}
    for path in sorted(folder.glob("*.json")):
        profile = load_profile(path)
        if profile.name in profiles:
            detail = f"{profile.name!r} is already the name of {origin[profile.name]}"
            raise ProfileError(f"device profile {path}, field name: {detail}", field="name", detail=detail)
        profiles[profile.name] = profile
        origin[profile.name] = path
    return profiles


def pick_profile(joystick_name: str, profiles: Mapping[str, DeviceProfile]) -> DeviceProfile | None:
    """The profile for a joystick called ``joystick_name``, or None when none matches.

    When several match, the one with the longest matching substring wins (so "G29" beats a generic
    "Racing Wheel"); ties go to the first in ``profiles``' order.
    """
    lowered = joystick_name.lower()
    best: DeviceProfile | None = None
    best_length = 0
    for profile in profiles.values():
        length = max((len(m) for m in profile.match if m.lower() in lowered), default=0)
        if length > best_length:
            best, best_length = profile, length
    return best
