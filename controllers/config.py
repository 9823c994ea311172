"""Typed, frozen settings for the controller, the opponents and the race.

Every algorithm setting lives here with the paper's value (or the decision documented in
controllers/README.md) as its default and its unit in the field docstring. ``Settings`` is the one object stored
with every result; ``Settings.with_overrides(["opponent.v_max=0.65"])`` is how the
command line asks "what if" without editing code.
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from dataclasses import dataclass, field
from typing import Any


class SettingsError(ValueError):
    """A setting name or value that does not fit the settings' types."""


@dataclass(frozen=True)
class RobotLimits:
    """Actuator limits of one robot."""

    v_max: float = 0.60
    """Speed limit [m/s] (ego 0.60, opponent 0.61 in the paper)."""
    w_max: float = 1.0
    """Turn-rate limit [rad/s] (ours; the paper gives none)."""


@dataclass(frozen=True)
class TrackConfig:
    """The straight track along +x."""

    y_min: float = 0.65
    """Lowest lateral position of a robot's centre [m]."""
    y_max: float = 2.35
    """Highest lateral position of a robot's centre [m]."""
    robot_size: float = 0.3
    """Side of a robot's square footprint [m]."""


@dataclass(frozen=True)
class TrajectoryConfig:
    """The quintic candidate library (paper Sec. II-B)."""

    horizon_s: float = 5.0
    """Planning horizon t_T [s]."""
    accelerations: tuple[float, ...] = (-0.05, 0.0, 0.05)
    """Longitudinal accelerations a_set of the candidates [m/s^2]."""
    lateral_targets: tuple[float, ...] = (1.0, 1.5, 2.0)
    """Terminal lateral positions y_T of the candidates [m]."""


CANDIDATE_LIBRARIES: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {
    "3x3": ((-0.05, 0.0, 0.05), (1.0, 1.5, 2.0)),
    "5x5": ((-0.05, -0.025, 0.0, 0.025, 0.05), (1.0, 1.25, 1.5, 1.75, 2.0)),
    "7x7": (
        (-0.05, -0.05 * 2 / 3, -0.05 / 3, 0.0, 0.05 / 3, 0.05 * 2 / 3, 0.05),
        (1.0, 1.0 + 1 / 6, 1.0 + 2 / 6, 1.5, 1.0 + 4 / 6, 1.0 + 5 / 6, 2.0),
    ),
}
"""Named candidate grids (accelerations [m/s^2], lateral targets [m]): the paper's 3 x 3 and finer
5 x 5 and 7 x 7 grids over the same ranges. ``--set trajectory.library=5x5`` sets both fields."""


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the opponent's reward terms (paper eq. 7); the ego's reward is its negative."""

    position: float = 1.0
    """w1, on R_pos [1/m]."""
    relative: float = 0.5
    """w2, on R_rel [1/m]."""
    block: float = 1.0
    """w3, on R_block [1/m]."""
    track_width: float = 0.3
    """t_w, the cap on the lateral gap counted by R_block [m]."""


@dataclass(frozen=True)
class BeliefConfig:
    """Online estimation of the opponent's level (paper eq. 10)."""

    delta_p: float = 0.5
    """Belief increment of the best-matching level [-]."""
    window_steps: int = 5
    """N_p: past steps compared with the predicted trajectories [steps]."""
    tie_tolerance: float = 1e-9
    """Distances within this of the minimum count as a tie [m]."""


@dataclass(frozen=True)
class MixingConfig:
    """Adaptive trajectory mixing (paper Alg. 1)."""

    pc_lim: float = 0.2
    """Upper limit of the level-change potential P_c [-]."""
    pc_step: float = 0.05
    """Increase of P_c at a decision that keeps the estimated level [-]."""


@dataclass(frozen=True)
class SafetyConfig:
    """Collision avoidance of the 'safe' controller against the predicted opponent (its README)."""

    horizon_s: float = 4.8
    """How far ahead each ego candidate is checked against the estimated level's prediction and
    the opponent's constant-velocity path [s] (4.8: every sample of a 5 s candidate)."""
    other_levels_s: float = 2.4
    """How far ahead each ego candidate is checked against the predictions of the two levels
    other than the estimated one [s] (at most horizon_s)."""
    margin: float = 0.02
    """Clearance kept beyond touching: the footprints' separating-axis gap [m]."""
    yield_s: float = 2.0
    """The escape must keep clear by the margin plus what the opponent closes at the top-speed
    difference in this [s] (a faster opponent leaves less room for prediction error)."""
    backup_s: float = 3.0
    """How far ahead the escape from the ego's next state is checked at every step [s]."""
    watch_s: float = 1.0
    """The give-way side is the ego's side of where the opponent's speed and turn rate (an arc) take
    it in this [s]."""
    escape_s: float = 3.0
    """Duration of the lateral move to the track edge when giving way [s]."""
    release_gap: float = 0.3
    """Resume blocking once the bumper gap exceeds the required escape clearance by this much [m]."""
    confident_belief: float = 0.8
    """Belief in the estimated level [-] from which its prediction is trusted to choose the give-way
    side (the edge whose escape the previous step's check found clear)."""


@dataclass(frozen=True)
class DecisionConfig:
    """When the level-K players decide."""

    period_s: float = 1.0
    """Time between two decisions [s]."""


@dataclass(frozen=True)
class MpcConfig:
    """The tracking MPC (paper Sec. IV-C)."""

    horizon: int = 5
    """N_p: prediction horizon [steps]."""
    q_x: float = 10.0
    """State weight on x [1/m^2]."""
    q_y: float = 10.0
    """State weight on y [1/m^2]."""
    q_theta: float = 0.5
    """State weight on heading [1/rad^2]."""
    r_v: float = 1.0
    """Input weight on speed error [s^2/m^2]."""
    r_w: float = 0.05
    """Input weight on turn-rate error [s^2/rad^2]."""
    max_iter: int = 30
    """SQP iteration cap [-]."""
    tolerance: float = 1e-6
    """Convergence tolerance on the KKT residual (primal and dual) [-]."""
    compiled: str = "auto"
    """'auto' (generated C when gcc is present), 'yes' (required) or 'no' (interpreted)."""


@dataclass(frozen=True)
class StartConfig:
    """Flying start of a trial (controllers/README.md; the paper gives only 'up to 2 m')."""

    speed: float = 0.5
    """Initial speed of both robots, heading +x [m/s]."""
    ego_x: float = 0.0
    """Ego's initial x [m]."""
    ego_y: float = 1.5
    """Ego's initial y [m]."""
    gap_min: float = 0.5
    """Smallest initial distance of the opponent behind the ego [m]."""
    gap_max: float = 2.0
    """Largest initial distance of the opponent behind the ego [m]."""
    opponent_y_min: float = 0.8
    """Smallest initial y of the opponent [m]."""
    opponent_y_max: float = 2.2
    """Largest initial y of the opponent [m]."""


@dataclass(frozen=True)
class TrialConfig:
    """Length and rate of one race."""

    dt: float = 0.2
    """Sample time of the race loop [s]."""
    duration_s: float = 60.0
    """Longest trial [s]; a race still open then is 'blocked'."""
    human_substeps: int = 1
    """Sub-steps per dt of a human-driven robot [-]: it maps its latest input and moves by
    dt / N, N times per step, with collision and overtake judged after each; 1 = the paper's
    5 Hz race. Simulated opponents always move once per dt (controllers/README.md)."""


@dataclass(frozen=True)
class HumanMapping:
    """Raw wheel and pedal axes to (v, w) for a human (or scripted, or greedy) opponent."""

    dead_zone: float = 0.02
    """Steering magnitudes below this count as centred [-]."""
    invert_steering: bool = False
    """Flip the steering sign (positive steering turns left, +y, by default)."""
    throttle_rest: float = 0.0
    """Raw throttle reading with the pedal released [-]."""
    throttle_pressed: float = 1.0
    """Raw throttle reading with the pedal fully pressed [-]."""
    brake_rest: float = 0.0
    """Raw brake reading with the pedal released [-]."""
    brake_pressed: float = 1.0
    """Raw brake reading with the pedal fully pressed [-]."""
    accel_limit: float = 0.5
    """Largest change of speed [m/s^2]."""


@dataclass(frozen=True)
class KeyboardRamp:
    """How the participant page ramps keyboard steering and pedals (a racing game's feel).

    Each value moves towards its key's target (full lock or full pedal while held, 0 when
    released) at a fixed rate, with the page's real elapsed time; 0 s jumps at once. A gamepad or
    wheel is not ramped. Stored with each trial's settings; the page gets them from the server.
    """

    steer_s: float = 0.6
    """Time from centre to full lock with a steering key held [s]."""
    centre_s: float = 0.3
    """Time from full lock back to centre once the key is released [s] (also the first part of a
    change of direction, down to centre)."""
    pedal_s: float = 0.3
    """Time from released to full throttle or brake with its key held [s]."""
    pedal_release_s: float = 0.2
    """Time from full throttle or brake back to released once its key is let go [s]."""


@dataclass(frozen=True)
class Settings:
    """Everything that decides a trial's outcome, stored with every result."""

    ego: RobotLimits = field(default_factory=lambda: RobotLimits(v_max=0.60))
    opponent: RobotLimits = field(default_factory=lambda: RobotLimits(v_max=0.61))
    track: TrackConfig = field(default_factory=TrackConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    reward: RewardWeights = field(default_factory=RewardWeights)
    belief: BeliefConfig = field(default_factory=BeliefConfig)
    mixing: MixingConfig = field(default_factory=MixingConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    decision: DecisionConfig = field(default_factory=DecisionConfig)
    mpc: MpcConfig = field(default_factory=MpcConfig)
    start: StartConfig = field(default_factory=StartConfig)
    trial: TrialConfig = field(default_factory=TrialConfig)
    human: HumanMapping = field(default_factory=HumanMapping)
    keyboard: KeyboardRamp = field(default_factory=KeyboardRamp)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict (tuples become lists)."""
        return json.loads(json.dumps(dataclasses.asdict(self)))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Settings:
        """Inverse of ``to_dict``; missing fields keep their defaults, unknown ones are errors."""
        return _build(cls, data, "")

    def with_overrides(self, assignments: list[str]) -> Settings:
        """Apply ``section.field=value`` strings, validated against the fields' types."""
        data = self.to_dict()
        for text in assignments:
            name, sep, raw = text.partition("=")
            if not sep:
                raise SettingsError(f"setting {text!r} is not of the form section.field=value")
            if name.strip() == "trajectory.library":
                if raw.strip() not in CANDIDATE_LIBRARIES:
                    known = ", ".join(CANDIDATE_LIBRARIES)
                    raise SettingsError(f"setting trajectory.library: {raw.strip()!r} is not one of {known}")
                accelerations, targets = CANDIDATE_LIBRARIES[raw.strip()]
                data["trajectory"]["accelerations"] = list(accelerations)
                data["trajectory"]["lateral_targets"] = list(targets)
                continue
            parts = name.strip().split(".")
            if len(parts) != 2 or parts[0] not in data or parts[1] not in data[parts[0]]:
                raise SettingsError(f"unknown setting {name.strip()!r}; known: {', '.join(known_settings())}")
            section_type = _field_types(Settings)[parts[0]]
            field_type = _field_types(section_type)[parts[1]]
            data[parts[0]][parts[1]] = _parse(raw.strip(), field_type, name.strip())
        settings = Settings.from_dict(data)
        settings.validate()
        return settings

    def validate(self) -> None:
        """Raise SettingsError for values that would make the race meaningless."""
        checks = [
            (self.ego.v_max > 0, f"ego.v_max must be > 0, got {self.ego.v_max}"),
            (self.opponent.v_max > 0, f"opponent.v_max must be > 0, got {self.opponent.v_max}"),
            (self.ego.w_max > 0, f"ego.w_max must be > 0, got {self.ego.w_max}"),
            (self.opponent.w_max > 0, f"opponent.w_max must be > 0, got {self.opponent.w_max}"),
            (self.track.y_max > self.track.y_min, "track.y_max must exceed track.y_min"),
            (self.trial.dt > 0, f"trial.dt must be > 0, got {self.trial.dt}"),
            (
                self.trial.duration_s >= self.trial.dt > 0 or self.trial.dt <= 0,
                f"trial.duration_s must be at least one step (trial.dt = {self.trial.dt} s), "
                f"got {self.trial.duration_s}",
            ),
            (1 <= self.trial.human_substeps <= 50, "trial.human_substeps must be in 1..50"),
            (self.trajectory.horizon_s >= self.trial.dt, "trajectory.horizon_s must be >= trial.dt"),
            (len(self.trajectory.accelerations) > 0, "trajectory.accelerations is empty"),
            (len(self.trajectory.lateral_targets) > 0, "trajectory.lateral_targets is empty"),
            (self.mpc.horizon >= 1, "mpc.horizon must be >= 1"),
            (self.mpc.compiled in ("auto", "yes", "no"), "mpc.compiled must be auto, yes or no"),
            (self.belief.window_steps >= 1, "belief.window_steps must be >= 1"),
            (0 <= self.mixing.pc_lim <= 1, "mixing.pc_lim must be in [0, 1]"),
            (self.safety.horizon_s >= self.trial.dt, "safety.horizon_s must be >= trial.dt"),
            (self.safety.other_levels_s >= self.trial.dt, "safety.other_levels_s must be >= trial.dt"),
            (0 <= self.safety.confident_belief <= 1, "safety.confident_belief must be in [0, 1]"),
            (self.safety.margin >= 0, "safety.margin must be >= 0"),
            (self.safety.yield_s >= 0, "safety.yield_s must be >= 0"),
            (self.safety.escape_s >= self.trial.dt, "safety.escape_s must be >= trial.dt"),
            (self.safety.watch_s >= 0, "safety.watch_s must be >= 0"),
            (self.safety.backup_s >= self.trial.dt, "safety.backup_s must be >= trial.dt"),
            (self.safety.release_gap >= 0, "safety.release_gap must be >= 0"),
            (self.decision.period_s >= self.trial.dt, "decision.period_s must be >= trial.dt"),
            (self.start.gap_max >= self.start.gap_min > 0, "start gaps must satisfy 0 < gap_min <= gap_max"),
            (self.human.accel_limit > 0, "human.accel_limit must be > 0"),
            (self.human.throttle_pressed != self.human.throttle_rest, "throttle rest equals pressed"),
            (self.human.brake_pressed != self.human.brake_rest, "brake rest equals pressed"),
            *(
                (0 <= getattr(self.keyboard, name) <= 10, f"keyboard.{name} must be in [0, 10] s")
                for name in ("steer_s", "centre_s", "pedal_s", "pedal_release_s")
            ),
        ]
        for ok, message in checks:
            if not ok:
                raise SettingsError(message)
        horizon_points = self.trajectory.horizon_s / self.trial.dt
        needed = self.decision.period_s / self.trial.dt + self.mpc.horizon
        if horizon_points < needed:
            raise SettingsError("trajectory.horizon_s too short for decision.period_s plus the MPC horizon")

    @property
    def decision_steps(self) -> int:
        """Steps between two decisions [steps]."""
        return max(1, round(self.decision.period_s / self.trial.dt))

    @property
    def trajectory_points(self) -> int:
        """N_t = t_T / dt, the samples of one candidate [-]."""
        return max(1, round(self.trajectory.horizon_s / self.trial.dt))

    @property
    def trial_steps(self) -> int:
        """Steps of a full-length trial [steps]."""
        return round(self.trial.duration_s / self.trial.dt)


def known_settings() -> list[str]:
    """Every ``section.field`` name that ``with_overrides`` accepts."""
    return [f"{s}.{f}" for s, t in _field_types(Settings).items() for f in _field_types(t)]


def _field_types(cls: type) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def _parse(raw: str, kind: Any, name: str) -> Any:
    try:
        if kind is bool:
            if raw.lower() in ("true", "1", "yes", "on"):
                return True
            if raw.lower() in ("false", "0", "no", "off"):
                return False
            raise ValueError
        if kind is int:
            return int(raw)
        if kind is float:
            value = float(raw)
            if not math.isfinite(value):
                raise ValueError
            return value
        if kind is str:
            return raw
        if typing.get_origin(kind) is tuple:
            values = [float(v) for v in raw.strip("()[] ").split(",") if v.strip()]
            if not all(math.isfinite(v) for v in values):
                raise ValueError
            return values
    except ValueError:
        raise SettingsError(f"setting {name}: {raw!r} is not a valid {_type_name(kind)}") from None
    raise SettingsError(f"setting {name} cannot be set from the command line")


def _type_name(kind: Any) -> str:
    if typing.get_origin(kind) is tuple:
        return "comma-separated list of numbers"
    return getattr(kind, "__name__", str(kind))


def _build(cls: type, data: Any, prefix: str, default: Any = None) -> Any:
    """A ``cls`` from ``data``; missing fields keep the values of ``default`` (or cls())."""
    if not isinstance(data, dict):
        raise SettingsError(f"settings {prefix or 'root'} must be an object")
    types_ = _field_types(cls)
    unknown = set(data) - set(types_)
    if unknown:
        raise SettingsError(f"unknown setting {prefix}{sorted(unknown)[0]}")
    base = default if default is not None else cls()
    values = {}
    for name, value in data.items():
        kind = types_[name]
        if dataclasses.is_dataclass(kind):
            values[name] = _build(kind, value, f"{prefix}{name}.", getattr(base, name))
        else:
            values[name] = _coerce(value, kind, f"{prefix}{name}")
    return dataclasses.replace(base, **values)


def _coerce(value: Any, kind: Any, name: str) -> Any:
    if kind is bool and isinstance(value, bool):
        return value
    if kind is int and isinstance(value, int) and not isinstance(value, bool):
        return value
    if kind is float and isinstance(value, (int, float)) and not isinstance(value, bool):
        if not math.isfinite(value):
            raise SettingsError(f"setting {name} must be finite")
        return float(value)
    if kind is str and isinstance(value, str):
        return value
    numbers = isinstance(value, (list, tuple)) and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value
    )
    if typing.get_origin(kind) is tuple and numbers:
        return tuple(float(v) for v in value)
    if isinstance(kind, types.UnionType):
        raise SettingsError(f"setting {name} has an unsupported type")
    raise SettingsError(f"setting {name}: {value!r} is not a valid {_type_name(kind)}")
