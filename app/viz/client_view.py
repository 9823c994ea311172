"""One Viser client's own scene: the race of the participant it is paired with.

Everything lives in ``client.scene`` (not the shared server scene), so two participants watching
at once each see only their own robots. Scene names, all under ``/race``: ``track``, ``ground``,
``ego``, ``opponent``, ``best``, ``fail_safe``, ``mixed``, ``predicted/level0..2`` and
``belief/level0..2``. The GUI panel holds the top-view toggle and the optional layers.
"""

from __future__ import annotations

import threading

import numpy as np
import viser

from app.viz.scene import (
    EGO_COLOR,
    LEVEL_COLORS,
    OPPONENT_COLOR,
    ROBOT_HEIGHT_M,
    TRAJECTORY_COLORS,
    RaceSnapshot,
    belief_bars,
    chase_camera,
    heading_quaternion,
    polyline_segments,
    segment_colors,
    top_camera,
    track_lines,
)
from controllers.config import Settings

TRACK_FROM_M = -5.0
"""Where the drawn track starts [m]."""
TRACK_TO_M = 60.0
"""Where the drawn track ends [m] (a 60 s race at 0.61 m/s ends before ~40 m)."""
TRACK_COLOR = np.array((60, 60, 60), dtype=np.uint8)
"""Lateral bounds and centre line: dark grey."""
TRAJECTORY_THICKNESS_M = 0.025
"""Width of the drawn ego trajectories [m]."""
PREDICTION_THICKNESS_M = 0.015
"""Width of the drawn opponent predictions [m]."""
_NO_SEGMENT = np.zeros((1, 2, 3))


class ClientView:
    """The scene and panel of one connected client, paired with ``participant_id``."""

    def __init__(self, client: viser.ClientHandle, *, participant_id: str, settings: Settings):
        self.client = client
        self.participant_id = participant_id
        self.track = settings.track
        self.latest: RaceSnapshot | None = None
        self._lock = threading.Lock()
        scene, gui, size = client.scene, client.gui, settings.track.robot_size
        with client.atomic():
            # cheap to render (no environment map, no shadows): a lab PC without a GPU renders
            # this in software and still has time left for the page's 60 Hz input loop
            scene.configure_environment_map(None)
            scene.configure_default_lights(enabled=True, cast_shadow=False)
            lines = track_lines(self.track, TRACK_FROM_M, TRACK_TO_M)
            scene.add_line_segments("/race/track", lines, segment_colors(lines, TRACK_COLOR), thickness=0.04)
            centre = 0.5 * (self.track.y_min + self.track.y_max)
            length = TRACK_TO_M - TRACK_FROM_M
            scene.add_grid(
                "/race/ground",
                width=length,
                height=4.0,
                position=(TRACK_FROM_M + length / 2, centre, -0.002),
                cell_size=0.5,
                section_size=5.0,
                shadow_opacity=0.0,
            )
            box = {"dimensions": (size, size, ROBOT_HEIGHT_M), "cast_shadow": False, "receive_shadow": False}
            self.ego = scene.add_box("/race/ego", color=EGO_COLOR, **box)
            self.opponent = scene.add_box("/race/opponent", color=OPPONENT_COLOR, **box)
            self.plans = {
                name: scene.add_line_segments(
                    f"/race/{name}",
                    _NO_SEGMENT,
                    segment_colors(_NO_SEGMENT, color),
                    thickness=TRAJECTORY_THICKNESS_M,
                    visible=False,
                )
                for name, color in TRAJECTORY_COLORS.items()
            }
            self.predicted = [
                scene.add_line_segments(
                    f"/race/predicted/level{level}",
                    _NO_SEGMENT,
                    segment_colors(_NO_SEGMENT, color),
                    thickness=PREDICTION_THICKNESS_M,
                    visible=False,
                )
                for level, color in enumerate(LEVEL_COLORS)
            ]
            self.bars = [
                scene.add_box(
                    f"/race/belief/level{level}",
                    color=color,
                    dimensions=(0.1, 0.1, 0.1),
                    cast_shadow=False,
                    receive_shadow=False,
                    visible=False,
                )
                for level, color in enumerate(LEVEL_COLORS)
            ]
            gui.configure_theme(show_logo=False, show_share_button=False, control_width="small")
            self.top_view = gui.add_checkbox("Top view", initial_value=False)
            self.show_predictions = gui.add_checkbox("Predicted opponent (levels 0-2)", initial_value=False)
            self.show_belief = gui.add_checkbox("Belief bars", initial_value=False)
        for toggle in (self.top_view, self.show_predictions, self.show_belief):
            toggle.on_update(lambda _event: self.redraw())

    def draw(self, snapshot: RaceSnapshot) -> None:
        """Show ``snapshot``: robots, trajectories, optional layers and the camera, as one update.

        The update is batched with ``client.atomic()``: this scene is the client's own, and its
        messages go through the client's buffer, which ``server.atomic()`` (the shared scene's
        batch) does not hold back.
        """
        with self._lock:
            self.latest = snapshot
            with self.client.atomic():
                self._robots(snapshot)
                self._plans(snapshot)
                self._layers(snapshot)
                self._camera(snapshot)

    def redraw(self) -> None:
        """Draw the latest snapshot again (after a toggle changed)."""
        if self.latest is not None:
            self.draw(self.latest)

    def _robots(self, s: RaceSnapshot) -> None:
        for handle, pose in ((self.ego, s.ego), (self.opponent, s.opponent)):
            handle.position = (pose.x, pose.y, ROBOT_HEIGHT_M / 2)
            handle.wxyz = heading_quaternion(pose.theta)

    def _plans(self, s: RaceSnapshot) -> None:
        for name, handle in self.plans.items():
            segments = polyline_segments(getattr(s, name), z=0.02)
            _set_lines(handle, segments, TRAJECTORY_COLORS[name], visible=s.shows_plans)

    def _layers(self, s: RaceSnapshot) -> None:
        show = self.show_predictions.value and s.shows_plans
        for level, handle in enumerate(self.predicted):
            points = s.predicted[level] if len(s.predicted) == 3 else np.zeros((0, 2))
            _set_lines(handle, polyline_segments(points, z=0.015), LEVEL_COLORS[level], visible=show)
        show = bool(self.show_belief.value)
        for handle, (centre, dimensions) in zip(
            self.bars, belief_bars(s.belief, ego=s.ego, track=self.track), strict=True
        ):
            handle.position = centre
            handle.dimensions = dimensions
            handle.visible = show

    def _camera(self, s: RaceSnapshot) -> None:
        pose = top_camera(s.opponent, self.track) if self.top_view.value else chase_camera(s.opponent)
        camera = self.client.camera
        camera.up_direction = pose.up
        camera.position = pose.position
        camera.look_at = pose.look_at


def _set_lines(handle, segments: np.ndarray, color: tuple[int, int, int], *, visible: bool) -> None:
    """Replace a line handle's segments (hidden when there are none)."""
    if len(segments) == 0:
        handle.visible = False
        return
    if handle.points.shape != segments.shape or not np.allclose(handle.points, segments):
        handle.points = segments.astype(np.float32)
        handle.colors = segment_colors(segments, color)
    handle.visible = visible
