"""The input calibration the participant page stores: which control is which, and its raw range.

Raw readings are what the browser's Gamepad API reports: ``axes[i]`` in [-1, 1] or
``buttons[i].value`` in [0, 1]. The page maps them, before sending, as
``static/js/mapping.js`` does:

- steering: 0 at ``centre``; towards ``left`` it grows linearly to +1 at ``left`` (a full LEFT
  turn), towards ``right`` to -1 at ``right``; clipped; negated if ``invert_steering``; then
  magnitudes up to ``dead_zone`` count as 0 and the rest is rescaled to reach 1 again.
- a pedal: (raw - rest) / (pressed - rest) clipped to [0, 1]; fractions up to ``pedal_dead_zone``
  count as 0 and the rest is rescaled to reach 1.
A keyboard needs none of this: ``{"device": "keyboard"}``.
"""

from __future__ import annotations

from typing import Literal, Self

from pydantic import BaseModel, ConfigDict, Field, model_validator

MIN_SPAN = 0.05
"""Smallest raw distance between a control's two calibration points [-]."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)


class Control(_Strict):
    """One control of a gamepad: an axis (raw [-1, 1]) or an analogue button (raw [0, 1])."""

    kind: Literal["axis", "button"]
    index: int = Field(ge=0, le=63)


class SteeringRange(_Strict):
    """The steering control and its raw readings at centre, full left and full right lock [-]."""

    control: Control
    centre: float = Field(ge=-1.0, le=1.0)
    left: float = Field(ge=-1.0, le=1.0)
    right: float = Field(ge=-1.0, le=1.0)

    @model_validator(mode="after")
    def _ends_on_both_sides(self) -> Self:
        if (self.left - self.centre) * (self.right - self.centre) >= 0:
            raise ValueError("steering: left and right must lie on opposite sides of centre")
        if min(abs(self.left - self.centre), abs(self.right - self.centre)) < MIN_SPAN:
            raise ValueError(f"steering: each end must be at least {MIN_SPAN} from centre")
        return self


class PedalRange(_Strict):
    """A pedal's control and its raw readings released and fully pressed [-]."""

    control: Control
    rest: float = Field(ge=-1.0, le=1.0)
    pressed: float = Field(ge=-1.0, le=1.0)

    @model_validator(mode="after")
    def _moves(self) -> Self:
        if abs(self.pressed - self.rest) < MIN_SPAN:
            raise ValueError(f"pedal: pressed must differ from rest by at least {MIN_SPAN}")
        return self


class Calibration(_Strict):
    """A participant's device and how to read it (stored as JSON with the participant)."""

    device: Literal["gamepad", "keyboard"]
    gamepad_id: str | None = Field(None, max_length=200)
    """The Gamepad API ``id`` of the calibrated device."""
    profile: str | None = Field(None, pattern=r"^[a-z0-9_]{1,64}$")
    """The shipped browser profile the calibration started from, if one matched."""
    steering: SteeringRange | None = None
    throttle: PedalRange | None = None
    brake: PedalRange | None = None
    invert_steering: bool = False
    dead_zone: float = Field(0.0, ge=0.0, le=0.5)
    """Steering magnitude that still counts as centred [-]."""
    pedal_dead_zone: float = Field(0.0, ge=0.0, le=0.5)
    """Pedal travel fraction that still counts as released [-]."""

    @model_validator(mode="after")
    def _complete(self) -> Self:
        ranges = (self.steering, self.throttle, self.brake)
        if self.device == "keyboard":
            if any(r is not None for r in ranges) or self.gamepad_id is not None:
                raise ValueError("a keyboard calibration carries no gamepad, steering or pedal ranges")
            return self
        if any(r is None for r in ranges):
            raise ValueError("a gamepad calibration needs steering, throttle and brake")
        controls = {(r.control.kind, r.control.index) for r in ranges}  # type: ignore[union-attr]
        if len(controls) != 3:
            raise ValueError("steering, throttle and brake must be three different controls")
        return self
