"""The participant's race view in chromium: motion along the simulated arcs, the keyboard
kept wherever the participant clicks, what a participant sees, the messages, and recovery.

Expected poses are worked out here from the stored ticks with the unicycle arc written out in
this file, not by the page's or the server's motion code.
"""

from __future__ import annotations

import math
import signal
import sqlite3

import httpx
import numpy as np
import pytest

from app.bench.view import PAGE_PROBE, VIEW_PROBE
from app.serve_process import free_port, start_server_process
from tests.support.browser import artifact
from tests.support.join_page import (
    agree,
    create_participant,
    database,
    open_page,
    trials_of,
    wait_for,
    wait_phase,
    wait_race_time,
)

SMALL = (1000, 640)
"""Window of the tests that render the software 3D view (keep it small)."""
IN_FRAME = """(name) => {
  const m = window.__viserMutable, tree = window.__viserSceneTree;
  const node = tree && tree.getState()[name], ref = m && m.nodeRefFromName[name];
  if (!node || !ref) return null;
  const q = ref.quaternion;
  return { visible: Boolean(node.effectiveVisibility), x: ref.position.x, y: ref.position.y,
           theta: 2 * Math.atan2(q.z, q.w) };
}"""


def keyboard_to_race(page) -> None:
    agree(page)
    for key in ("ArrowLeft", "ArrowRight", "ArrowUp", "ArrowDown"):
        page.keyboard.press(key)
    page.click("#check-keyboard-continue")
    page.wait_for_selector("#screen-race:not([hidden])")


def ready_with_view(browser, server, pid: str, *, practice: int = 0, size=None, controllers=None):
    """A keyboard participant's page at the first 'ready', its Viser iframe showing the race:
    (page, Viser frame, the creation answer)."""
    made = create_participant(
        server, pid, practice=practice, trials_per_controller=1, controllers=controllers
    )
    page = open_page(browser, server.http + made["join_url"], fake_gamepad=False, size=size or SMALL)
    keyboard_to_race(page)
    wait_phase(page, "ready", trial=1)
    return page, viser_frame(page), made


def viser_frame(page, timeout: float = 120.0):
    """The page's Viser iframe once its scene holds the participant's robot."""

    def found():
        for frame in page.frames:
            if frame is not page.main_frame:
                try:
                    if frame.evaluate(IN_FRAME, "/race/opponent"):
                        return frame
                except Exception:  # a frame that is navigating
                    continue
        return None

    return wait_for(found, timeout=timeout, what="the Viser iframe with the race")


def start_pose(seed: int) -> tuple[float, float]:
    """The opponent's flying start from the algorithm document: d ~ U[0.5, 2] behind, y0 ~ U[0.8, 2.2]."""
    rng = np.random.default_rng(seed)
    gap = rng.uniform(0.5, 2.0)
    return -gap, rng.uniform(0.8, 2.2)


def arc(x, y, theta, v, w, tau):
    """Poses after tau [s] (array) of constant (v, w) from (x, y, theta)."""
    tau = np.asarray(tau, dtype=float)
    if abs(w) < 1e-9:
        return x + v * tau * math.cos(theta), y + v * tau * math.sin(theta), theta + 0 * tau
    return (
        x + v / w * (np.sin(theta + w * tau) - math.sin(theta)),
        y - v / w * (np.cos(theta + w * tau) - math.cos(theta)),
        theta + w * tau,
    )


def off_arcs(drawn: list[list[float]], ticks: list[sqlite3.Row], start: tuple[float, float, float]) -> float:
    """The largest distance [m] of a drawn pose (x, y, heading) from every stored step's arc."""
    tau = np.linspace(0.0, 0.2, 801)  # 0.25 ms: at most 0.15 mm along the arc
    candidates = []
    x0, y0, th0 = start
    for t in ticks:
        ax, ay, ath = arc(x0, y0, th0, t["opponent_v"], t["opponent_w"], tau)
        candidates.append(np.column_stack((ax, np.clip(ay, 0.65, 2.35), ath)))
        x0, y0, th0 = t["opponent_x"], t["opponent_y"], t["opponent_theta"]
    points = np.concatenate(candidates)
    worst = 0.0
    for _t, x, y, heading in drawn:
        d = np.hypot(points[:, 0] - x, points[:, 1] - y)
        dh = np.abs(np.angle(np.exp(1j * (points[:, 2] - heading))))
        worst = max(worst, float(np.min(d + dh * 0.1)))
    return worst


def test_the_race_moves_every_frame_along_the_simulated_arcs(browser, live_server_factory):
    server = live_server_factory(
        viser=True, clock="real", countdown_s=0.4, settings_overrides=["trial.duration_s=60"]
    )
    page, frame, _ = ready_with_view(browser, server, "arcs01")
    assert frame.evaluate(VIEW_PROBE) and page.evaluate(PAGE_PROBE)
    page.keyboard.down("ArrowUp")
    page.keyboard.press("Enter")
    wait_phase(page, "running", trial=1)
    running_at = page.evaluate("() => performance.timeOrigin + performance.now()")  # [ms]
    wait_race_time(server, "arcs01", 3.0)
    page.keyboard.down("ArrowLeft")  # a curve, so that the arcs are arcs
    wait_race_time(server, "arcs01", 3.8)
    page.keyboard.up("ArrowLeft")
    # the race goes on until both views have drawn enough frames of it (a software renderer slowed
    # by load draws few a second), then the experimenter ends it; its steps are stored

    def frames_since(t_ms: float) -> int:
        hud = page.evaluate("() => window.__bench.hud")
        view = frame.evaluate("() => window.__bench")
        return min(sum(f[0] > t_ms for f in hud), sum(f[0] > t_ms for f in view))

    wait_for(lambda: frames_since(running_at + 250) >= 25, timeout=50, what="25 frames of each view")
    with server.client() as http:
        assert http.post("/api/sessions/arcs01/abort").status_code == 200
    wait_phase(page, "ready", trial=1)
    trial = trials_of(server, "arcs01")[0]
    ticks = (
        database(server)
        .execute("select * from ticks where trial_id = ? order by step", (trial["id"],))
        .fetchall()
    )
    x0, y0 = start_pose(trial["seed"])
    hud = page.evaluate("() => window.__bench.hud")
    view = frame.evaluate("() => window.__bench")
    running_from, running_to = hud[0][0], hud[-1][0]
    view = [f for f in view if running_from + 250 <= f[0] <= running_to - 250]
    hud = [f for f in hud if running_from + 250 <= f[0] <= running_to - 250]
    assert len(view) >= 10 and len(hud) >= 10, f"{len(view)} 3D frames and {len(hud)} top-view frames"
    ends = np.array([(t["opponent_x"], t["opponent_y"]) for t in ticks])
    for name, frames in (("3D view", view), ("top view", hud)):
        poses = np.asarray(frames)[:, 1:]
        changed = np.any(np.abs(np.diff(poses, axis=0)) > 1e-9, axis=1)
        # stepped motion draws only the poses a step ends at; motion along the arcs draws poses
        # between them, at any frame rate (so a loaded machine's few frames judge it as well; the
        # frame rate itself is racelab bench-view's figure)
        offset = poses[:, None, :2] - ends[None, :, :]  # each frame's pose from each step's end [m]
        to_end = np.min(np.hypot(offset[..., 0], offset[..., 1]), axis=1)
        between = float(np.mean(to_end > 1e-3))
        assert between >= 0.6, f"{name}: {between:.2f} of the frames show a pose between two steps"
        assert changed.mean() >= 0.6, f"{name}: {changed.mean():.2f} of the frames show a new pose"
        assert off_arcs(frames, ticks, (x0, y0, 0.0)) < 2e-3
    assert page.errors == []


def test_a_participant_sees_the_race_only_and_keeps_the_keyboard(browser, live_server_factory):
    # 12 s of race (3 s of real time): the keyboard's steering ramps to full lock in 0.6 s of the
    # page's real time before the pause, and the race must still be running then
    server = live_server_factory(viser=True, tick_pause_ms=50.0, settings_overrides=["trial.duration_s=12"])
    page, frame, made = ready_with_view(browser, server, "view01", practice=1)
    # before the countdown: the coming trial's start layout, not the origin
    seed = made["plan"]["trials"][0]["seed"]
    expected = start_pose(seed)
    wait_for(
        lambda: (
            (o := frame.evaluate(IN_FRAME, "/race/opponent")) and math.dist((o["x"], o["y"]), expected) < 1e-4
        ),
        what=f"the opponent at its start {expected}",
    )
    ego = frame.evaluate(IN_FRAME, "/race/ego")
    assert (ego["x"], ego["y"]) == pytest.approx((0.0, 1.5))
    page.screenshot(path=str(artifact("race_ready.png")))
    # no panel controls for a participant (the observer has them)
    for text in ("Top view", "Predicted opponent", "Belief bars"):
        assert frame.get_by_text(text).count() == 0
    # a click into the 3D view leaves the keyboard with the page
    box = page.query_selector("#viser").bounding_box()
    page.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    assert page.evaluate("() => document.activeElement && document.activeElement.id") != "viser"
    page.keyboard.down("ArrowUp")
    page.keyboard.press("Enter")
    wait_phase(page, "running", trial=1)
    page.keyboard.down("ArrowLeft")
    wait_for(lambda: page.evaluate("() => window.__racelab.lastInput.steering") == 1, what="left held")
    # the steering bar fills towards the turn: a full left lock fills the left half
    bar = """() => { const bar = document.querySelectorAll('#hud-inputs .bar')[0].firstChild;
                   return [bar.style.left, bar.style.width,
                           document.querySelectorAll('#hud-inputs .value')[0].textContent]; }"""
    wait_for(
        lambda: page.evaluate(bar) == ["0%", "50%", "left 1.00"], what="the steering bar filled to the left"
    )
    wait_race_time(server, "view01", 1.0)
    with server.client() as http:  # the experimenter pauses: the participant is told, the race holds
        assert http.post("/api/sessions/view01/pause").status_code == 200
        wait_for(lambda: page.inner_text("#overlay-title") == "Paused by the experimenter", what="the pause")
        page.screenshot(path=str(artifact("race_paused.png")))
        assert frame.evaluate(IN_FRAME, "/race/best")["visible"] is False  # the robot's plan stays hidden
        state = page.evaluate("() => window.__racelab.state")
        assert state["best"] == [] and state["mixed"] == [] and state["paused"] is True
        # losing the keyboard shows at once
        page.evaluate("() => window.dispatchEvent(new Event('blur'))")
        assert page.is_visible("#hud-focus") and "keyboard" in page.inner_text("#hud-focus")
        page.evaluate("() => window.dispatchEvent(new Event('focus'))")
        assert page.is_hidden("#hud-focus")
        page.keyboard.up("ArrowLeft")
        assert http.post("/api/sessions/view01/resume").status_code == 200
        wait_for(lambda: page.is_hidden("#overlay"), what="the race to go on")
        assert http.post("/api/sessions/view01/abort").status_code == 200
    wait_phase(page, "ready", trial=1)
    wait_for(lambda: "did not count" in page.inner_text("#overlay-text"), what="the abort message")
    page.screenshot(path=str(artifact("race_aborted.png")))
    # the practice trial again, to its end; then the practice is over
    page.keyboard.press("Enter")
    wait_phase(page, "ready", trial=2, timeout=60)
    assert page.inner_text("#overlay-title") == "Practice is over"
    page.screenshot(path=str(artifact("race_practice_over.png")))
    assert page.errors == []


def test_the_view_pairs_again_after_a_server_restart(browser, tmp_path):
    db, port, viser_port = tmp_path / "restart.db", free_port(), free_port()
    options = ("--viser-port", str(viser_port), "--countdown", "0.5")
    server = start_server_process(db, port, *options)
    try:
        token = _token(db)
        base = f"http://127.0.0.1:{port}"
        with httpx.Client(base_url=base, headers={"Authorization": f"Bearer {token}"}) as http:
            made = http.post(
                "/api/participants", json={"id": "again01", "practice": 0, "trials_per_controller": 1}
            )
        page = open_page(browser, base + made.json()["join_url"], fake_gamepad=False, size=SMALL)
        keyboard_to_race(page)
        viser_frame(page)
        assert page.evaluate("() => window.__racelab.viewPairings") == 1
        server.send_signal(signal.SIGINT)
        server.wait(timeout=20)
        server = start_server_process(db, port, *options)
        wait_for(
            lambda: page.evaluate("() => window.__racelab.viewPairings") == 2,
            timeout=60,
            what="a new pairing",
        )
        frame = viser_frame(page)  # the new Viser client shows the race again, no reload
        expected = start_pose(made.json()["plan"]["trials"][0]["seed"])
        wait_for(
            lambda: (
                (o := frame.evaluate(IN_FRAME, "/race/opponent"))
                and math.dist((o["x"], o["y"]), expected) < 1e-4
            ),
            what="the race in the re-paired view",
        )
        assert page.evaluate("() => window.__racelab.state.phase") == "ready"
    finally:
        server.send_signal(signal.SIGINT)
        server.wait(timeout=20)


def _token(db) -> str:
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-m", "app.cli", "token", "--db", str(db)],
        capture_output=True,
        text=True,
        check=True,
    )
    return out.stdout.strip().split()[-1]


LAB_SCREENS = ((1280, 720), (1920, 1080))
"""The smallest and the largest screen a lab uses (width, height) [px]."""
VIEW_FILLS_ITS_FRAME = """() => {
  const canvas = document.querySelector('canvas');
  return Boolean(canvas) && Math.abs(canvas.clientWidth - window.innerWidth) <= 2
    && Math.abs(canvas.clientHeight - window.innerHeight) <= 2;
}"""


def test_the_race_screens_fit_the_window(browser, live_server_factory):
    """Every race step at the smallest and largest screens a lab uses, kept as screenshots: one
    race, each step seen in a window resized to each screen."""
    # a 3 s countdown, a 6 s race and a 6 s result: on a loaded 2-core machine a page rendering in
    # software polls its state seconds apart, and misses a shorter phase (the page goes from the
    # countdown straight to the result, or from the race to the thanks)
    server = live_server_factory(
        viser=True, clock="real", countdown_s=3.0, result_s=6.0, settings_overrides=["trial.duration_s=6.0"]
    )
    page, view, _ = ready_with_view(browser, server, "fit01", size=LAB_SCREENS[0], controllers=["mixed"])
    view.evaluate(VIEW_PROBE)  # counts the frames the 3D view draws

    def fits(step: str) -> None:
        for width, height in LAB_SCREENS:
            page.set_viewport_size({"width": width, "height": height})
            if page.is_visible("#viser"):  # the screenshot shows the 3D view drawn at the new size
                wait_for(
                    lambda: view.evaluate(VIEW_FILLS_ITS_FRAME), what=f"the 3D view at {width} x {height}"
                )
                drawn = view.evaluate("() => window.__bench.length")
                wait_for(
                    lambda d=drawn: view.evaluate("() => window.__bench.length") > d, what="a frame drawn"
                )
            page.screenshot(path=str(artifact(f"race_{step}_{width}x{height}.png")))
            scroll = page.evaluate(
                "() => [document.documentElement.scrollWidth, document.documentElement.scrollHeight]"
            )
            assert scroll[0] <= width and scroll[1] <= height, (
                f"{step} at {width} x {height}: the page scrolls ({scroll})"
            )

    fits("ready")
    page.keyboard.down("ArrowUp")
    page.keyboard.press("Enter")
    wait_phase(page, "countdown", trial=1)
    fits("countdown")
    wait_phase(page, "running", trial=1)
    wait_race_time(server, "fit01", 1.0)
    fits("running")
    wait_phase(page, "finished", trial=1)
    fits("finished")
    page.keyboard.up("ArrowUp")
    page.wait_for_selector("#screen-thanks:not([hidden])", timeout=60_000)
    fits("thanks")
    assert page.errors == []
