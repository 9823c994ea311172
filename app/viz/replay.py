"""Replays of stored trials as Viser recordings (``.viser`` files) with a timeline.

A recording holds the track, the two 0.3 m robots (ego blue, opponent red; in a race against
several chasers the other chasers too, ``/race/others/N``, orange and green in start order, from
``ticks.chasers``) at every step, the ego's and the opponent's paths so far, and the ego's three
planned trajectories as they were at each decision (best red, fail-safe black, mixed blue), one
step per ``dt`` of race time. Viser's own client plays it
back (play, pause, seek, speed) when opened with ``?playbackPath=<url of the file>``.

The scene moves, not the camera (a recording cannot move a viewer's camera): everything is drawn
under ``/race``, shifted at each step so that the robots stay in front of the camera.

Recording needs a running ``ViserServer``: ``ReplayRecorder`` keeps one, bound to 127.0.0.1 on
a free port, that no viewer connects to; recordings are made one at a time.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from app.race.trial import initial_layout
from app.viz.scene import (
    EGO_COLOR,
    OPPONENT_COLOR,
    OTHER_CHASER_COLORS,
    ROBOT_HEIGHT_M,
    TRAJECTORY_COLORS,
    heading_quaternion,
    polyline_segments,
    segment_colors,
    track_lines,
)
from controllers.config import Settings

log = logging.getLogger(__name__)

CAMERA_POSITION = (-1.8, -2.1, 1.7)
"""Where the viewer's camera starts, relative to the followed point [m]."""
CAMERA_LOOK_AT = (0.6, 0.0, 0.0)
"""Where the camera looks, relative to the followed point [m]."""
PATH_COLORS = {"ego": (90, 140, 240), "opponent": (240, 110, 110)}
"""Paths driven so far: lighter ego blue and opponent red."""
PATH_THICKNESS = 0.035
"""Line width of the paths driven so far (viser units, as the trajectories' 0.025)."""


Pose = tuple[float, float, float]


@dataclass(frozen=True)
class Frame:
    """The robots at one moment: t [s]; (x [m], y [m], theta [rad]) of each; ``others``: in a race
    against several chasers, the chasers besides the opponent (the participant's), in start order."""

    t: float
    ego: Pose
    opponent: Pose
    others: tuple[Pose, ...] = ()


def own_chaser(trial: Mapping[str, Any]) -> int:
    """Which chaser (0-based, start order) the trial's ``opponent`` columns hold: the participant's
    in a live race against several ('level1+human': 1), else 0."""
    kinds = str(trial.get("opponent_kind") or "").split("+")
    return kinds.index("human") if len(kinds) > 1 and "human" in kinds else 0


def frames_of(trial: Mapping[str, Any], ticks: Sequence[Mapping[str, Any]]) -> list[Frame]:
    """Frame 0 is the start state (from the trial's settings and seed); frame k + 1 follows tick k."""
    settings = Settings.from_dict(trial["settings"])
    chasers = ticks[0].get("chasers") if ticks else None
    own = own_chaser(trial)
    ego, placed = initial_layout(settings, int(trial["seed"]), len(chasers) if chasers else 1)
    start = [(c.x, c.y, c.theta) for c in placed]
    frames = [Frame(0.0, (ego.x, ego.y, ego.theta), start[own], _others(start, own))]
    for tick in ticks:
        robots = [tuple(c[:3]) for c in tick.get("chasers") or ()]
        frames.append(
            Frame(
                float(tick["t"]),
                (tick["ego_x"], tick["ego_y"], tick["ego_theta"]),
                (tick["opponent_x"], tick["opponent_y"], tick["opponent_theta"]),
                _others(robots, own),  # type: ignore[arg-type]
            )
        )
    return frames


def _others(chasers: Sequence[Pose], own: int) -> tuple[Pose, ...]:
    return tuple(pose for i, pose in enumerate(chasers) if i != own) if len(chasers) > 1 else ()


class ReplayRecorder:
    """Turns a trial's ticks and decisions into ``.viser`` bytes (thread-safe, one at a time)."""

    def __init__(self, *, host: str = "127.0.0.1"):
        import viser

        self._lock = threading.Lock()
        self.server = viser.ViserServer(host=host, port=0, verbose=False)
        self.port = self.server.get_port()
        """The recording server's port (nothing needs to connect to it)."""
        self.server.scene.world_axes.visible = False

    def record(
        self,
        trial: Mapping[str, Any],
        ticks: Sequence[Mapping[str, Any]],
        decisions: Sequence[Mapping[str, Any]],
    ) -> bytes:
        """The recording of one trial: ``trial`` needs ``settings`` and ``seed``; rows as stored.

        ValueError if the trial has no ticks.
        """
        if not ticks:
            raise ValueError(f"trial {trial.get('id')} has no telemetry to replay")
        settings = Settings.from_dict(trial["settings"])
        track = settings.track
        frames = frames_of(trial, ticks)
        by_step = {int(d["step"]): d for d in decisions}
        centre_y = 0.5 * (track.y_min + track.y_max)
        xs = [x for f in frames for x in (f.ego[0], f.opponent[0], *(o[0] for o in f.others))]
        x_from, x_to = min(xs) - 3.0, max(xs) + 6.0
        size = track.robot_size
        with self._lock:
            scene = self.server.scene
            scene.reset()
            recording = self.server.get_scene_serializer()
            self.server.initial_camera.up = (0.0, 0.0, 1.0)
            self.server.initial_camera.position = CAMERA_POSITION
            self.server.initial_camera.look_at = CAMERA_LOOK_AT
            race = scene.add_frame("/race", show_axes=False)
            lines = track_lines(track, x_from, x_to)
            scene.add_line_segments(
                "/race/track", lines, segment_colors(lines, (110, 110, 110)), thickness=0.015
            )
            ground = _ground_lines(x_from, x_to, track.y_min - size, track.y_max + size)
            scene.add_line_segments(
                "/race/ground", ground, segment_colors(ground, (215, 215, 215)), thickness=0.005
            )
            boxes = {
                "ego": scene.add_box("/race/ego", color=EGO_COLOR, dimensions=(size, size, ROBOT_HEIGHT_M)),
                "opponent": scene.add_box(
                    "/race/opponent", color=OPPONENT_COLOR, dimensions=(size, size, ROBOT_HEIGHT_M)
                ),
            }
            others = [
                scene.add_box(
                    f"/race/others/{i}",
                    color=OTHER_CHASER_COLORS[i % len(OTHER_CHASER_COLORS)],
                    dimensions=(size, size, ROBOT_HEIGHT_M),
                )
                for i in range(len(frames[0].others))
            ]
            for index, frame in enumerate(frames):
                follow = 0.5 * (frame.ego[0] + frame.opponent[0])
                race.position = (-follow, -centre_y, 0.0)
                for role in ("ego", "opponent"):
                    x, y, theta = getattr(frame, role)
                    boxes[role].position = (x, y, ROBOT_HEIGHT_M / 2)
                    boxes[role].wxyz = heading_quaternion(theta)
                for box, (x, y, theta) in zip(others, frame.others, strict=True):
                    box.position = (x, y, ROBOT_HEIGHT_M / 2)
                    box.wxyz = heading_quaternion(theta)
                decision = by_step.get(index)
                if decision is not None:
                    for name, color in TRAJECTORY_COLORS.items():
                        segments = polyline_segments(decision[name], z=0.02)
                        if len(segments):
                            scene.add_line_segments(
                                f"/race/{name}", segments, segment_colors(segments, color), thickness=0.025
                            )
                if decision is not None or index == len(frames) - 1:
                    self._paths(frames[: index + 1])
                if index < len(frames) - 1:
                    recording.insert_sleep(max(0.0, frames[index + 1].t - frame.t))
            data = recording.serialize()
        log.info("recorded trial %s: %d frames, %d bytes", trial.get("id"), len(frames), len(data))
        return data

    def _paths(self, frames: Sequence[Frame]) -> None:
        for role, color in PATH_COLORS.items():
            points = [getattr(f, role)[:2] for f in frames]
            segments = polyline_segments(points, z=0.005)
            if len(segments):
                self.server.scene.add_line_segments(
                    f"/race/path_{role}", segments, segment_colors(segments, color), thickness=PATH_THICKNESS
                )

    def close(self) -> None:
        """Stop the recording server."""
        self.server.stop()


def _ground_lines(x_from: float, x_to: float, y_min: float, y_max: float, step: float = 1.0) -> np.ndarray:
    """(N, 2, 3) cross lines every ``step`` metres [m] along x, so motion along the track shows."""
    xs = np.arange(np.floor(x_from), np.ceil(x_to) + step / 2, step)
    return np.array([[[x, y_min, 0.0], [x, y_max, 0.0]] for x in xs])
