"""One Viser client's own scene: the race of the participant it is paired with.

Everything lives in ``client.scene`` (not the shared server scene), so two participants watching
at once each see only their own robots. Scene names, all under ``/race``: ``surface``, ``walls``,
``marks``, ``ego`` and ``opponent`` (frames, each with a ``body`` and a ``nose`` that marks the
front; in a race against several chasers ``opponent`` is the participant's and ``chasers/N`` each
other one, N its 0-based start order, made when a race first has it), ``best``, ``fail_safe``, ``mixed``, ``predicted/level0..2`` and ``belief/level0..2``.

Two roles. A *participant* client has no panel (no toggles, no share or pairing URL) and shows
only the layers the experimenter allowed it (``RaceSnapshot.layers``). An *observer* client (the
experimenter's) shows everything and has a panel with the top view and the optional layers.

Motion: ``draw`` takes each tick's snapshot (trajectories, belief, phase); ``frame`` is called
by the live view's animator at display rate and moves the robots and the chase camera along the
session's current arcs (``app.viz.motion``). The robots' pose messages are queued straight into
the client's message buffer: viser's handle setters cost ~70 us a message, the direct queue
~6 us, and the animator sends six messages per client per frame.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import viser
from viser import _messages

from app.viz.motion import RaceMotion
from app.viz.scene import (
    CHASE_FOV_RAD,
    EGO_COLOR,
    LEVEL_COLORS,
    OPPONENT_COLOR,
    OTHER_CHASER_COLORS,
    ROBOT_HEIGHT_M,
    TRAJECTORY_COLORS,
    Pose,
    RaceSnapshot,
    belief_bars,
    distance_marks,
    follow_heading,
    heading_quaternion,
    polyline_segments,
    race_camera,
    segment_colors,
    top_camera,
    track_surface,
    track_walls,
)
from controllers.config import Settings

TRACK_FROM_M = -5.0
"""Where the drawn track starts [m]."""
TRACK_TO_M = 60.0
"""Where the drawn track ends [m] (a 60 s race at 0.61 m/s ends before ~40 m)."""
SURFACE_COLOR = (88, 92, 99)
"""Track surface: asphalt grey."""
WALL_COLOR = (235, 235, 235)
"""Track walls: white."""
MARK_COLOR = np.array((200, 200, 200), dtype=np.uint8)
"""Distance marks across the track, every metre."""
NOSE_COLOR = (250, 250, 250)
"""The white block on each robot's front half."""
LABEL_EVERY_M = 5.0
"""Distance labels beside the track, every 5 m."""
TRAJECTORY_THICKNESS_M = 0.025
"""Width of the drawn ego trajectories [m]."""
PREDICTION_THICKNESS_M = 0.015
"""Width of the drawn opponent predictions [m]."""
ROLES = ("participant", "observer")
SOFTWARE_WARNING_ID = "webgl-software-rendering"
"""Id of the notification Viser's client shows when WebGL renders in software."""
_NO_SEGMENT = np.zeros((1, 2, 3))
_POSE_TOLERANCE = 1e-7


class ClientView:
    """The scene (and, for an observer, the panel) of one connected client."""

    def __init__(
        self,
        client: viser.ClientHandle,
        *,
        participant_id: str,
        settings: Settings,
        role: str = "participant",
    ):
        if role not in ROLES:
            raise ValueError(f"unknown view role {role!r}")
        self.client = client
        self.participant_id = participant_id
        self.role = role
        self.track = settings.track
        self.latest: RaceSnapshot | None = None
        self.frames_sent = 0
        self.reports = 0
        """Camera reports from the client: it sends one whenever its render loop moved the camera."""
        self.last_report_s: float | None = None
        """When the last camera report arrived [s, monotonic]."""
        self.last_frame_s: float | None = None
        """When the animator last sent this client a frame [s, monotonic]."""
        self._lock = threading.Lock()
        self._drawn: tuple | None = None
        self._camera_heading: float | None = None
        self._camera_t: float | None = None
        scene, gui, size = client.scene, client.gui, settings.track.robot_size
        with client.atomic():
            # cheap to render (no environment map, no shadows): a lab PC without a GPU renders
            # this in software and still has time left for the page's 60 Hz input loop
            scene.configure_environment_map(None)
            scene.configure_default_lights(enabled=True, cast_shadow=False)
            flat = {"cast_shadow": False, "receive_shadow": False}
            centre, dims = track_surface(self.track, TRACK_FROM_M, TRACK_TO_M)
            scene.add_box("/race/surface", color=SURFACE_COLOR, dimensions=dims, position=centre, **flat)
            for i, (centre, dims) in enumerate(track_walls(self.track, TRACK_FROM_M, TRACK_TO_M)):
                scene.add_box(f"/race/walls/{i}", color=WALL_COLOR, dimensions=dims, position=centre, **flat)
            marks = distance_marks(self.track, 0.0, TRACK_TO_M)
            scene.add_line_segments("/race/marks", marks, segment_colors(marks, MARK_COLOR), thickness=0.02)
            label_y = self.track.y_min - size - 0.15
            for x in np.arange(0.0, TRACK_TO_M + 1e-9, LABEL_EVERY_M):
                scene.add_label(
                    f"/race/labels/{int(x)}",
                    f"{int(x)} m",
                    position=(float(x), label_y, 0.0),
                    font_size_mode="scene",
                    font_scene_height=0.18,
                )
            self.ego = self._robot(scene, "/race/ego", EGO_COLOR, size)
            self.opponent = self._robot(scene, "/race/opponent", OPPONENT_COLOR, size)
            self.chasers: dict[int, viser.FrameHandle] = {}
            """The other chasers' robots by start order (``_other_chasers``)."""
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
                    visible=False,
                    **flat,
                )
                for level, color in enumerate(LEVEL_COLORS)
            ]
            gui.configure_theme(show_logo=False, show_share_button=False, control_width="small")
            self.top_view = self.show_predictions = self.show_belief = self.readout = None
            self.show_rival_references = None
            self.rival_references: dict[int, viser.LineSegmentsHandle] = {}
            """The ego's reference against each chaser (start order), made when a race first has it."""
            if role == "observer":
                self.readout = gui.add_markdown(f"**{participant_id}**: waiting for the race")
                self.top_view = gui.add_checkbox("Top view", initial_value=False)
                self.show_predictions = gui.add_checkbox(
                    "Predicted opponent (levels 0-2)", initial_value=True
                )
                self.show_belief = gui.add_checkbox("Belief bars", initial_value=True)
                self.show_rival_references = gui.add_checkbox(
                    "Ego's reference against each chaser", initial_value=False
                )
            else:  # nothing to click for a participant: the panel (its server URL, dev settings) goes
                gui.main_panel.minimize()
        for toggle in (self.top_view, self.show_predictions, self.show_belief, self.show_rival_references):
            if toggle is not None:
                toggle.on_update(lambda _event: self.redraw())
        client.camera.on_update(self._reported)

    def _reported(self, _camera) -> None:
        self.reports += 1
        self.last_report_s = time.monotonic()

    def health(self, now_s: float, *, stale_s: float = 1.0) -> str:
        """'drawing' when the client's render loop answers the frames sent to it, 'frozen' when it
        has not for ``stale_s`` [s] while frames went out, else 'paired' (nothing to draw)."""
        if self.last_frame_s is None or now_s - self.last_frame_s > stale_s:
            return "paired"
        if self.last_report_s is not None and now_s - self.last_report_s <= stale_s:
            return "drawing"
        return "frozen"

    @staticmethod
    def _robot(scene, name: str, color: tuple[int, int, int], size: float):
        """A robot: a frame moved as one, with a coloured body and a white block on its front half."""
        frame = scene.add_frame(name, show_axes=False, position=(0.0, 0.0, 0.0))
        flat = {"cast_shadow": False, "receive_shadow": False}
        scene.add_box(
            f"{name}/body",
            color=color,
            dimensions=(size, size, ROBOT_HEIGHT_M),
            position=(0, 0, ROBOT_HEIGHT_M / 2),
            **flat,
        )
        scene.add_box(
            f"{name}/nose",
            color=NOSE_COLOR,
            dimensions=(size * 0.3, size * 0.7, 0.02),
            position=(size * 0.3, 0.0, ROBOT_HEIGHT_M + 0.01),
            **flat,
        )
        return frame

    # --- per tick -----------------------------------------------------------------------------
    def draw(self, snapshot: RaceSnapshot) -> None:
        """Show ``snapshot``'s trajectories and layers, as one update (the robots move in ``frame``).

        Batched with ``client.atomic()``: this scene is the client's own, and its messages go
        through the client's buffer, which ``server.atomic()`` (the shared scene's batch) does
        not hold back.
        """
        with self._lock:
            self.latest = snapshot
            with self.client.atomic():
                self._other_chasers(snapshot)
                self._plans(snapshot)
                self._rival_references(snapshot)
                self._layers(snapshot)
                if self.readout is not None:
                    self.readout.content = observer_readout(self.participant_id, snapshot)

    def redraw(self) -> None:
        """Draw the latest snapshot again (after a toggle changed), and the camera with it."""
        if self.latest is not None:
            self.draw(self.latest)
            self._drawn = None

    def shows(self, layer: str) -> bool:
        """Whether this client may show ``layer`` ('plans', 'predictions', 'belief')."""
        if self.role == "observer":
            toggle = {
                "predictions": self.show_predictions,
                "belief": self.show_belief,
                "rival_references": self.show_rival_references,
            }.get(layer)
            return True if toggle is None else bool(toggle.value)
        return self.latest is not None and layer in self.latest.layers

    def _rival_references(self, s: RaceSnapshot) -> None:
        """The ego's reference against each chaser alone, in that chaser's colour (an observer's,
        on request)."""
        show = s.shows_plans and self.role == "observer" and self.shows("rival_references")
        for index, rival in enumerate(s.rivals):
            if index not in self.rival_references:
                self.rival_references[index] = self.client.scene.add_line_segments(
                    f"/race/rival_references/{index}",
                    _NO_SEGMENT,
                    segment_colors(_NO_SEGMENT, OPPONENT_COLOR),
                    thickness=PREDICTION_THICKNESS_M,
                    visible=False,
                )
            color = chaser_color(index, s.own_chaser, s.others)
            _set_lines(
                self.rival_references[index], polyline_segments(rival.reference, z=0.025), color, visible=show
            )
        for index, handle in self.rival_references.items():
            if index >= len(s.rivals) and handle.visible:
                handle.visible = False

    def _other_chasers(self, s: RaceSnapshot) -> None:
        """Make the robots of the chasers besides the participant's that this race has (orange,
        green in start order), and hide those it has not."""
        others = s.others
        for index in others:
            if index not in self.chasers:
                color = chaser_color(index, s.own_chaser, others)
                self.chasers[index] = self._robot(
                    self.client.scene, f"/race/chasers/{index}", color, self.track.robot_size
                )
        for index, handle in self.chasers.items():
            visible = index in others
            if handle.visible != visible:
                handle.visible = visible

    def _plans(self, s: RaceSnapshot) -> None:
        visible = s.shows_plans and self.shows("plans")
        for name, handle in self.plans.items():
            _set_lines(
                handle, polyline_segments(getattr(s, name), z=0.02), TRAJECTORY_COLORS[name], visible=visible
            )

    def _layers(self, s: RaceSnapshot) -> None:
        show = s.shows_plans and self.shows("predictions")
        for level, handle in enumerate(self.predicted):
            points = s.predicted[level] if len(s.predicted) == 3 else np.zeros((0, 2))
            _set_lines(handle, polyline_segments(points, z=0.015), LEVEL_COLORS[level], visible=show)
        show = self.shows("belief")
        for handle, (centre, dimensions) in zip(
            self.bars, belief_bars(s.belief, ego=s.ego, track=self.track), strict=True
        ):
            if show:  # a hidden layer sends nothing (each message costs the client a render)
                handle.position = centre
                handle.dimensions = dimensions
            handle.visible = show

    # --- per display frame ---------------------------------------------------------------------
    def frame(self, motion: RaceMotion | None, now: float) -> bool:
        """Move the robots and the camera to where ``motion`` has them at ``now`` [s, session clock].

        Standing robots come from the latest snapshot. Sends nothing when nothing moved; True
        when it sent a frame.
        """
        snapshot = self.latest
        y_min, y_max = self.track.y_min, self.track.y_max
        chasers: tuple[Pose, ...] = ()
        if motion is not None:
            ego, opponent = motion.poses_at(now, y_min=y_min, y_max=y_max)
            chasers = motion.chaser_poses_at(now, y_min=y_min, y_max=y_max)
        elif snapshot is not None:
            ego, opponent, chasers = snapshot.ego, snapshot.opponent, snapshot.chasers
        else:
            return False
        others = tuple(
            (index, chasers[index])
            for index in self.chasers
            if index < len(chasers) and index in self._shown()
        )
        heading = self._follow(opponent.theta, now)
        top = self.top_view.value if self.top_view is not None else False
        key = (ego, opponent, others, round(heading, 7), top)
        if key == self._drawn:
            return False
        self._drawn = key
        camera = (
            top_camera(opponent, self.track)
            if top
            else race_camera(opponent, ego, heading, self.track, fov=CHASE_FOV_RAD, aspect=self._aspect())
        )
        with self.client.atomic():
            self._move(self.ego, ego)
            self._move(self.opponent, opponent)
            for index, pose in others:
                self._move(self.chasers[index], pose)
            connection = self.client._websock_connection  # the camera handle's setters do likewise
            connection.queue_message(_messages.SetCameraLookAtMessage(camera.look_at))
            connection.queue_message(_messages.SetCameraPositionMessage(camera.position))
            if self.frames_sent == 0:
                self.client.camera.up_direction = camera.up
                connection.queue_message(_messages.SetCameraFovMessage(CHASE_FOV_RAD))
            if self.role == "participant" and self.frames_sent in (0, 60):
                # Viser's client warns about software rendering in a corner of the view: a
                # participant cannot act on it (the lab's machine is what it is), so it goes
                connection.queue_message(_messages.RemoveNotificationMessage(SOFTWARE_WARNING_ID))
        self.frames_sent += 1
        self.last_frame_s = time.monotonic()
        return True

    def _shown(self) -> tuple[int, ...]:
        """The other chasers of the latest snapshot's race (start order indices)."""
        return self.latest.others if self.latest is not None else ()

    def _aspect(self) -> float:
        """The client's canvas width / height [-] as it last reported it (1 before a report)."""
        state = self.client.camera._state  # the handle's properties assert a report came
        if state.update_timestamp == 0.0 or not state.image_height or not state.image_width:
            return 1.0
        return float(state.image_width) / float(state.image_height)

    def _follow(self, theta: float, now: float) -> float:
        if self._camera_heading is None or self._camera_t is None or now < self._camera_t:
            self._camera_heading = theta
        else:
            self._camera_heading = follow_heading(self._camera_heading, theta, now - self._camera_t)
            if abs(self._camera_heading - theta) < 1e-4:
                self._camera_heading = theta
        self._camera_t = now
        return self._camera_heading

    def _move(self, handle, pose: Pose) -> None:
        """Queue a frame's position and orientation directly (see the module docstring)."""
        impl = handle._impl
        position = (pose.x, pose.y, 0.0)
        wxyz = heading_quaternion(pose.theta)
        impl.position[:] = position
        impl.wxyz[:] = wxyz
        impl.api._queue_scene_message(_messages.SetPositionMessage(impl.name, position))
        impl.api._queue_scene_message(_messages.SetOrientationMessage(impl.name, wxyz))


def observer_readout(participant_id: str, s: RaceSnapshot) -> str:
    """The observer panel's line: phase, the belief P(level 0, 1, 2) and P_c of the last decision;
    in a race against several chasers one line per chaser (the most threatening marked)."""
    belief = " / ".join(f"{p:.2f}" for p in np.asarray(s.belief, dtype=float).reshape(-1))
    line = f"**{participant_id}** ({s.phase}): P(level 0/1/2) = {belief}, P_c = {s.potential:.2f}"
    for index, rival in enumerate(s.rivals):
        who = "the participant" if index == s.own_chaser else "another chaser"
        mark = " (most threatening)" if index == s.threat else ""
        levels = " / ".join(f"{p:.2f}" for p in rival.belief)
        line += f"  \nchaser {index + 1} ({who}){mark}: P = {levels}, P_c = {rival.potential:.2f}"
    return line


def chaser_color(index: int, own: int, others: tuple[int, ...]) -> tuple[int, int, int]:
    """Chaser ``index``'s colour: red for the participant's (``own``), else the other chasers'
    colours in their start order (``others``)."""
    if index == own:
        return OPPONENT_COLOR
    return OTHER_CHASER_COLORS[others.index(index) % len(OTHER_CHASER_COLORS)]


def _set_lines(handle, segments: np.ndarray, color: tuple[int, int, int], *, visible: bool) -> None:
    """Replace a line handle's segments (hidden when there are none)."""
    if len(segments) == 0 or not visible:
        handle.visible = False
        return
    if handle.points.shape != segments.shape or not np.allclose(handle.points, segments):
        handle.points = segments.astype(np.float32)
        handle.colors = segment_colors(segments, color)
    handle.visible = visible
