"""Motion between ticks: each robot moves along the exact arc of the (v, w) its step applied.

At tick k the server knows the state of step k+1 (the step is computed at its start), so the
views can play the step's motion while it happens instead of jumping to its end. A
``RaceMotion`` holds, for both robots, the pose at the start of the current (sub-)step, the
(v [m/s], w [rad/s]) applied over it, its start on the session's clock and its length; a view
samples it at any moment and gets a pose the simulation passed through (held at the end of the
segment if the next one is late). ``static/js/motion.js`` is the same function for the page's
top view. Plain math: no viser import.
"""

from __future__ import annotations

from dataclasses import dataclass

from app.viz.scene import Pose
from controllers.kinematics import arc_step


@dataclass(frozen=True)
class Segment:
    """One robot over one (sub-)step: start pose [m, m, rad], v [m/s], w [rad/s]."""

    x: float
    y: float
    theta: float
    v: float = 0.0
    w: float = 0.0

    def pose_after(self, elapsed_s: float, *, y_min: float, y_max: float) -> Pose:
        """The pose ``elapsed_s`` [s] into the segment, its centre held inside [y_min, y_max] [m]."""
        x, y, theta = arc_step(self.x, self.y, self.theta, self.v, self.w, elapsed_s)
        return Pose(x, min(max(y, y_min), y_max), theta)


@dataclass(frozen=True)
class RaceMotion:
    """Both robots' current segments, from ``t0`` [s, session clock] for ``duration_s`` [s];
    ``chasers``: in a race against several, every chaser's in start order (``opponent``, the
    participant's robot, among them), else empty."""

    t0: float
    duration_s: float
    ego: Segment
    opponent: Segment
    chasers: tuple[Segment, ...] = ()

    def chaser_poses_at(self, t: float, *, y_min: float, y_max: float) -> tuple[Pose, ...]:
        """Every chaser at clock time ``t`` [s] (``poses_at``'s rule), in start order."""
        elapsed = min(max(t - self.t0, 0.0), self.duration_s)
        return tuple(c.pose_after(elapsed, y_min=y_min, y_max=y_max) for c in self.chasers)

    def poses_at(self, t: float, *, y_min: float, y_max: float) -> tuple[Pose, Pose]:
        """(ego, opponent) at clock time ``t`` [s]: clamped to the segment, never extrapolated."""
        elapsed = min(max(t - self.t0, 0.0), self.duration_s)
        return (
            self.ego.pose_after(elapsed, y_min=y_min, y_max=y_max),
            self.opponent.pose_after(elapsed, y_min=y_min, y_max=y_max),
        )

    @property
    def moving(self) -> bool:
        """Whether either robot moves in this segment."""
        robots = (self.ego, self.opponent, *self.chasers)
        return self.duration_s > 0 and any(s.v != 0.0 or s.w != 0.0 for s in robots)


def standing(t0: float, ego: Pose, opponent: Pose) -> RaceMotion:
    """Both robots standing at the given poses (before a race, after it)."""
    return RaceMotion(
        t0, 0.0, Segment(ego.x, ego.y, ego.theta), Segment(opponent.x, opponent.y, opponent.theta)
    )
