"""The live Viser view: track, robots and the ego's planned trajectories, updated every tick.

Sessions draw into their own subtree ``/sessions/<participant>``; each connected client gets a
chase camera behind the opponent robot (the participant's) of the session it follows, or a top
view. Frame updates are batched in ``server.atomic()``.
"""

from __future__ import annotations

import logging
import threading

import numpy as np
import viser

from app.viz.scene import (
    EGO_COLOR,
    OPPONENT_COLOR,
    TRAJECTORY_COLORS,
    heading_quaternion,
    polyline_segments,
    segment_colors,
    track_lines,
)
from controllers.config import Settings

log = logging.getLogger(__name__)


class LiveView:
    """One ViserServer drawing every live session."""

    def __init__(self, *, host: str, port: int, settings: Settings):
        self.settings = settings
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.port = self.server.get_port()
        """The port Viser really got (it may move to the next free one)."""
        self._lock = threading.Lock()
        self._robots: dict[str, tuple] = {}
        self.top_view = self.server.gui.add_checkbox("Top view", initial_value=False)
        track = settings.track
        lines = track_lines(track, -5.0, 60.0)
        self.server.scene.add_line_segments(
            "/track", lines, segment_colors(lines, (120, 120, 120)), thickness=0.01
        )
        self.server.scene.add_grid("/ground", width=70, height=4, position=(27.5, 1.5, -0.001), cell_size=0.5)

    def _handles(self, pid: str) -> tuple:
        if pid not in self._robots:
            scene = self.server.scene
            size = self.settings.track.robot_size
            ego = scene.add_box(f"/sessions/{pid}/ego", color=EGO_COLOR, dimensions=(size, size, 0.1))
            opponent = scene.add_box(
                f"/sessions/{pid}/opponent", color=OPPONENT_COLOR, dimensions=(size, size, 0.1)
            )
            self._robots[pid] = (ego, opponent)
        return self._robots[pid]

    def update(self, session) -> None:
        """Draw ``session``'s current state (called by the session loop on every change)."""
        try:
            state = session.state()
        except Exception:  # drawing never stops a race
            log.exception("live view: no state")
            return
        pid = session.participant_id
        with self._lock, self.server.atomic():
            ego, opponent = self._handles(pid)
            ego.position = (state.ego.x, state.ego.y, 0.05)
            ego.wxyz = heading_quaternion(state.ego.theta)
            opponent.position = (state.opponent.x, state.opponent.y, 0.05)
            opponent.wxyz = heading_quaternion(state.opponent.theta)
            for name, color in TRAJECTORY_COLORS.items():
                segments = polyline_segments(getattr(state, name), z=0.02)
                if len(segments):
                    self.server.scene.add_line_segments(
                        f"/sessions/{pid}/{name}", segments, segment_colors(segments, color), thickness=0.02
                    )
            for client in self.server.get_clients().values():
                self._camera(client, state)

    def _camera(self, client, state) -> None:
        x, y, theta = state.opponent.x, state.opponent.y, state.opponent.theta
        if self.top_view.value:
            client.camera.position = (x + 2.0, 1.5, 8.0)
            client.camera.look_at = (x + 2.0, 1.5, 0.0)
        else:
            client.camera.position = (x - 1.5 * np.cos(theta), y - 1.5 * np.sin(theta), 0.8)
            client.camera.look_at = (x + 2.0 * np.cos(theta), y + 2.0 * np.sin(theta), 0.0)
        client.camera.up_direction = (0.0, 0.0, 1.0)

    def stop(self) -> None:
        """Stop the Viser server."""
        self.server.stop()
