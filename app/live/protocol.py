"""Every message that crosses the participant's WebSocket: the one source of their shapes.

Client -> server: ``InputMessage`` (up to 60 Hz, optionally with the raw device values
``RawInput``), ``StartMessage`` (leave 'ready'), ``PingMessage``. Server -> client:
``StateMessage`` every tick and on every phase change, ``PongMessage`` for a ping,
``ErrorMessage`` for a message the server rejected (the race goes on).
``static/js/protocol.js`` uses the same keys; a test compares them.
"""

from __future__ import annotations

import json
import math
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError

MAX_MESSAGE_BYTES = 1024
"""Largest client message accepted [bytes]."""
MAX_MESSAGES_PER_S = 120
"""Client messages per second a participant may send, over all their sockets [1/s]."""
BURST_MESSAGES = 480
"""Messages a participant may send at once after a quiet spell (a stalled page's backlog: 8 s at
60 Hz); the budget refills at ``MAX_MESSAGES_PER_S`` [-]."""
MAX_FRAME_BYTES = 4096
"""Largest WebSocket message the server reads at all [bytes]: a larger frame is refused by the
protocol layer from its header (close 1009), before its payload is read or decoded."""
MAX_BYTES_PER_S = 32 * 1024
"""Bytes per second a participant may send, over all their messages (60 Hz input is ~12 KiB/s) [B/s]."""
BURST_BYTES = BURST_MESSAGES * 256
"""Bytes a participant may send at once after a quiet spell (a stalled page's backlog) [bytes]."""
RAW_KEY_NAMES = ("left", "right", "throttle", "brake")
"""Keyboard controls a raw input may report as held."""

PHASES = ("instructions", "ready", "countdown", "running", "finished", "questionnaire", "done")
"""A trial goes ready -> countdown -> running -> finished -> (questionnaire ->) next ready ... ->
done; an instruction screen of the protocol (phase 'instructions') may come before a 'ready' or 'done'."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)


class RawInput(_Strict):
    """The device's own readings beside the mapped ones: a pad's axes [-1, 1] and buttons [0, 1],
    or the keyboard controls held."""

    axes: list[Annotated[float, Field(ge=-1.0, le=1.0)]] | None = Field(None, max_length=16)
    buttons: list[Annotated[float, Field(ge=0.0, le=1.0)]] | None = Field(None, max_length=32)
    keys: list[Literal["left", "right", "throttle", "brake"]] | None = Field(None, max_length=8)


class InputMessage(_Strict):
    """The participant's wheel and pedals: steering [-1, 1] (+ left), throttle and brake [0, 1].

    raw (optional): the device values these were mapped from, stored with the input stream.
    """

    type: Literal["input"]
    seq: int = Field(ge=0, le=2**53)
    t_client: float = Field(ge=0, description="client timestamp [ms] (performance.now())")
    steering: float = Field(ge=-1.0, le=1.0)
    throttle: float = Field(ge=0.0, le=1.0)
    brake: float = Field(ge=0.0, le=1.0)
    raw: RawInput | None = None

    def raw_values(self) -> dict | None:
        """The raw values as sent (only the keys the page sent), or None."""
        return self.raw.model_dump(exclude_unset=True) if self.raw is not None else None


class StartMessage(_Strict):
    """The participant is ready: start the countdown of the next trial."""

    type: Literal["start"]


class HealthMessage(_Strict):
    """The participant page's own health, sent about once a second: its animation frames per
    second, its input samples per second, whether it has the keyboard (focus) and is visible, and
    whether the wheel it drives with is connected (null for the keyboard)."""

    type: Literal["health"]
    fps: float = Field(ge=0, le=1000)
    input_hz: float = Field(ge=0, le=1000)
    focused: bool
    visible: bool
    device: Literal["keyboard", "gamepad", "none"]
    device_connected: bool | None = None


class PingMessage(_Strict):
    """Keep-alive; answered by a pong."""

    type: Literal["ping"]


class PongMessage(_Strict):
    """The answer to a ping (small: a ping costs the server next to nothing)."""

    type: Literal["pong"] = "pong"


ClientMessage = Annotated[
    InputMessage | StartMessage | PingMessage | HealthMessage, Field(discriminator="type")
]
_CLIENT = TypeAdapter(ClientMessage)


class MessageError(ValueError):
    """A client message the server rejects; the text is sent back as an error message."""


def parse_client_message(text: str | bytes) -> InputMessage | StartMessage | PingMessage | HealthMessage:
    """The message in ``text``, or MessageError naming what is wrong with it."""
    if len(text) > MAX_MESSAGE_BYTES:
        raise MessageError(f"message of {len(text)} bytes exceeds {MAX_MESSAGE_BYTES}")
    try:
        data = json.loads(text, parse_constant=_reject_constant)
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise MessageError(f"malformed JSON: {error}") from None
    except ValueError as error:
        raise MessageError(str(error)) from None
    if not isinstance(data, dict) or "type" not in data:
        raise MessageError("a message must be a JSON object with a 'type'")
    if data["type"] not in ("input", "start", "ping", "health"):
        raise MessageError(f"unknown message type {str(data['type'])[:40]!r}")
    try:
        return _CLIENT.validate_python(data)
    except ValidationError as error:
        first = error.errors()[0]
        where = ".".join(str(p) for p in first["loc"][1:]) or "message"
        raise MessageError(f"invalid {data['type']} message: {where}: {first['msg']}") from None


def _reject_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number the server accepts")


class RobotView(_Strict):
    """A robot as drawn: x, y [m], theta [rad], v [m/s]."""

    x: float
    y: float
    theta: float
    v: float


class SegmentView(_Strict):
    """A robot over the current (sub-)step: start pose x, y [m], theta [rad], and the v [m/s],
    w [rad/s] applied over it (the page moves the robot along this arc)."""

    x: float
    y: float
    theta: float
    v: float
    w: float


class ChaserView(_Strict):
    """One chaser of a race against several, as drawn: x, y [m], theta [rad], v [m/s]; kind: 'human'
    (a participant's) or the simulated opponent's kind; passed: it has got past the ego."""

    x: float
    y: float
    theta: float
    v: float
    kind: str
    passed: bool = False


class MotionView(_Strict):
    """Both robots' motion from now for ``duration`` [s] (0: standing); see app/viz/motion.py.
    chasers: in a race against several, every chaser's, in start order (else empty)."""

    duration: float
    ego: SegmentView
    opponent: SegmentView
    chasers: list[SegmentView] = []


class StateMessage(_Strict):
    """The race as the participant's page shows it.

    t: race time [s]; time_left: seconds until the 60 s limit [s]; gap: ego x - opponent x [m];
    best / fail_safe / mixed: the ego's current reference points [[x, y], ...] [m];
    belief: P(level 0, 1, 2); potential: P_c; countdown: seconds left of the countdown [s];
    trial: 1-based number of this trial in the plan, of ``trials``; practice: a practice trial.
    ego / opponent: the simulation's state (the end of the step being played); motion: the
    arcs that lead there from the start of the step; paused: the experimenter paused the race;
    aborted: why the last trial stopped early (it will be repeated), else null; screen: the
    instruction screen due in phase 'instructions' ('start', 'block-N', 'end'; the page fetches
    it from GET /api/me/instructions), else null; wall_contact: the wall the participant's robot
    touched in the step being played (+1 the left wall, the y_max side; -1 the right; 0 none, and
    always 0 outside a race). chasers: in a race against several chasers, every chaser in start
    order (the participant's robot is also ``opponent``, and ``chasers[own_chaser]``); empty in a
    two-robot race. shared: the race is a shared race of several participants (trial 1 of 1,
    outside the plan); waiting_for: how many other participants have not pressed Start yet, once
    this one has.
    """

    type: Literal["state"] = "state"
    phase: str
    t: float
    time_left: float
    gap: float
    ego: RobotView
    opponent: RobotView
    best: list[list[float]]
    fail_safe: list[list[float]]
    mixed: list[list[float]]
    belief: list[float]
    potential: float
    outcome: str | None
    countdown: float
    trial: int
    trials: int
    practice: bool
    controller_hidden: bool = True
    input_stale: bool = False
    last_seq: int = -1
    motion: MotionView | None = None
    paused: bool = False
    aborted: str | None = None
    screen: str | None = None
    wall_contact: int = 0
    chasers: list[ChaserView] = []
    own_chaser: int = 0
    shared: bool = False
    waiting_for: int = 0


class MotionMessage(_Strict):
    """Sent at every sub-step between two state messages when the human's robot sub-steps."""

    type: Literal["motion"] = "motion"
    motion: MotionView


class ErrorMessage(_Strict):
    """A rejected client message; the race goes on."""

    type: Literal["error"] = "error"
    message: str


def finite_or_zero(value: float) -> float:
    """The value, or 0.0 where it is not finite (never send NaN to a browser)."""
    return value if math.isfinite(value) else 0.0


CLIENT_KEYS = {
    "input": sorted(InputMessage.model_fields),
    "start": sorted(StartMessage.model_fields),
    "ping": sorted(PingMessage.model_fields),
    "health": sorted(HealthMessage.model_fields),
}
"""Keys of every client message, for the JavaScript side's test."""
CLIENT_OPTIONAL_KEYS = {
    kind: sorted(name for name, info in model.model_fields.items() if not info.is_required())
    for kind, model in (
        ("input", InputMessage),
        ("start", StartMessage),
        ("ping", PingMessage),
        ("health", HealthMessage),
    )
}
"""Keys a client message may leave out."""
PONG = PongMessage().model_dump_json()
"""The text of every pong."""
STATE_KEYS = sorted(StateMessage.model_fields)
"""Keys of the state message, for the JavaScript side's test."""
MOTION_KEYS = sorted(MotionMessage.model_fields)
"""Keys of the motion message, for the JavaScript side's test."""
