"""``racelab bench-view``: what a participant sees, measured in Debian's chromium against a real server.

For each setting (the paper's 5 Hz race, and the human's robot sub-stepped ``--substeps`` times
per step) a real ``racelab serve`` (real clock, its own SQLite file) is started and a real
participant page is driven in headless chromium, once with the keyboard and once with a fake
gamepad (a G29 as Chrome reports it). The participant holds full throttle, and the servers run
with ``opponent.v_max=0.5`` (slower than the ego's 0.6 m/s), so the robot is always moving and
never reaches the ego: the race lasts. It steers in bursts: straight for 1.0-1.6 s (so the
robot's heading stands still), then a sudden full lock for 0.4 s, left and right in turn.
Recorded in the page:

- the 3D view (inside the Viser iframe, through ``THREE.Scene.onAfterRender``): the time of every
  render and the pose of the participant's robot in it;
- the HUD top view (the page's own animation frames): the same;
- every input sample the page sends (its 60 Hz timer).

Reported per setting and view: frames per second, distinct robot poses per second, the input
sampling rate, and the latency from each steering event (the browser's event time of the key, or
the moment the fake pad's axis moved) to the first frame whose drawn robot has turned (heading
changed by more than 1 mrad): min / median / p90 / max. Time is compared on the browser's own
clock (``performance.timeOrigin + performance.now()``, shared by the page and its iframe).
"""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

from app.serve_process import free_port, racelab_command, start_server_process, stop_server_process

TURN_THRESHOLD_RAD = 1e-3
"""A drawn heading change above this counts as the robot turning [rad]."""
TARGETS = {
    "distinct_over_fps": 0.9,
    "input_hz": 55.0,
    "median_ms": 150.0,
    "p90_ms": 250.0,
    "substep_median_ms": 80.0,
}
"""The view's targets on a 2-core machine with software rendering."""
BENCH_OPPONENT_V_MAX = 0.5
"""The participant's speed limit in the benchmark [m/s]: below the ego's, so the race lasts."""
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--enable-unsafe-swiftshader"]

VIEW_PROBE = """() => {
  // In the Viser iframe: log every render with the participant's robot pose.
  const m = window.__viserMutable;
  if (!m || !m.scene || !m.nodeRefFromName["/race/opponent"]) return false;
  if (window.__bench) return true;
  window.__bench = [];
  const previous = m.scene.onAfterRender;
  m.scene.onAfterRender = function (...args) {
    previous.apply(this, args);
    const node = m.nodeRefFromName["/race/opponent"];
    if (!node) return;
    const q = node.quaternion;
    window.__bench.push([performance.timeOrigin + performance.now(), node.position.x, node.position.y,
      2 * Math.atan2(q.z, q.w)]);
  };
  return true;
}"""

PAGE_PROBE = """() => {
  // In the participant page: log the HUD's drawn pose on every animation frame, every input sent.
  if (window.__bench) return true;
  const page = window.__racelab;
  window.__bench = { hud: [], inputs: [], events: [] };
  const frame = () => {
    const d = page.drawn;
    if (d && page.state && page.state.phase === "running") {
      window.__bench.hud.push([performance.timeOrigin + performance.now(), d.opponent.x, d.opponent.y, d.opponent.theta]);
    }
    requestAnimationFrame(frame);
  };
  requestAnimationFrame(frame);
  let sent = page.sent;
  setInterval(() => {
    if (page.sent !== sent && page.state && page.state.phase === "running") {
      window.__bench.inputs.push([performance.timeOrigin + performance.now(), page.sent - sent]);
    }
    sent = page.sent;
  }, 4);
  window.addEventListener("keydown", (e) => {
    if (!e.repeat && (e.code === "ArrowLeft" || e.code === "ArrowRight")) {
      window.__bench.events.push(performance.timeOrigin + e.timeStamp);
    }
  }, true);
  return true;
}"""


def _percentiles(values: list[float]) -> dict[str, float | int]:
    if not values:
        return {"n": 0}
    a = np.asarray(values)
    return {
        "n": int(a.size),
        "min": float(a.min()),
        "median": float(np.median(a)),
        "p90": float(np.percentile(a, 90)),
        "max": float(a.max()),
    }


def frame_figures(frames: list[list[float]]) -> dict[str, float]:
    """Frames per second and distinct robot poses per second of a (time [ms], x, y, heading) log."""
    if len(frames) < 2:
        return {"fps": 0.0, "distinct_poses_per_s": 0.0}
    a = np.asarray(frames)
    span_s = (a[-1, 0] - a[0, 0]) / 1000.0
    changed = np.any(np.abs(np.diff(a[:, 1:], axis=0)) > 1e-9, axis=1)
    return {"fps": (len(a) - 1) / span_s, "distinct_poses_per_s": float(changed.sum()) / span_s}


def turn_latencies(events_ms: list[float], frames: list[list[float]]) -> list[float]:
    """For each steering event: ms to the first frame whose heading differs from the heading drawn
    just before the event by more than TURN_THRESHOLD_RAD (events with no frame before or after: none)."""
    if not frames:
        return []
    a = np.asarray(frames)
    out = []
    for event in events_ms:
        before = np.flatnonzero(a[:, 0] <= event)
        if before.size == 0:
            continue
        heading = a[before[-1], 3]
        later = a[before[-1] + 1 :]
        turned = np.flatnonzero(np.abs(np.angle(np.exp(1j * (later[:, 3] - heading)))) > TURN_THRESHOLD_RAD)
        if turned.size:
            out.append(float(later[turned[0], 0] - event))
    return out


def input_rate(inputs: list[list[float]]) -> float:
    """Input messages per second sent during the race, from (time [ms], count) samples."""
    if len(inputs) < 2:
        return 0.0
    a = np.asarray(inputs)
    return float(a[1:, 1].sum()) / ((a[-1, 0] - a[0, 0]) / 1000.0)


def _experimenter_token(db: Path) -> str:
    out = subprocess.run(
        racelab_command("token", "--db", str(db)), capture_output=True, text=True, check=True
    )
    return out.stdout.strip().split()[-1]


def _participant(base: str, token: str, pid: str) -> str:
    with httpx.Client(base_url=base, headers={"Authorization": f"Bearer {token}"}, timeout=10) as http:
        made = http.post("/api/participants", json={"id": pid, "practice": 0, "trials_per_controller": 1})
        made.raise_for_status()
        return made.json()["token"]


def _drive(browser, base: str, participant_token: str, device: str, seconds: float, rng) -> dict:
    """One participant page driven through consent, check and one race; returns the raw logs."""
    from app.inputs.fake_gamepad import FAKE_GAMEPAD, G29_CHROME_ID

    page = browser.new_page(viewport={"width": 1280, "height": 720})
    if device == "gamepad":
        page.add_init_script(FAKE_GAMEPAD)
    page.goto(f"{base}/join?token={participant_token}")
    page.click("#consent-agree")
    page.wait_for_selector("#screen-check:not([hidden])")
    if device == "keyboard":
        for key in ("ArrowLeft", "ArrowRight", "ArrowUp", "ArrowDown"):
            page.keyboard.press(key)
        page.click("#check-keyboard-continue")
    else:
        page.evaluate(f"() => window.__fakePad.plug({json.dumps(G29_CHROME_ID)}, '', [0, 1, 1, 1, 0, 0], 25)")
        for axes in ({0: -1}, {0: 1}, {0: 0}, {2: -1}, {2: 1}, {3: -1}, {3: 1}):
            page.evaluate("(a) => window.__fakePad.set({axes: a})", {str(k): v for k, v in axes.items()})
            page.wait_for_timeout(60)
        page.click("#check-pad-continue")
        page.check("#details-toggle")  # the shipped-profile shortcut is an experimenter detail
        page.click("#calibrate-profile")
    page.wait_for_selector("#screen-race:not([hidden])")
    page.wait_for_function("() => window.__racelab.state && window.__racelab.state.phase === 'ready'")
    viser = _viser_frame(page)
    page.evaluate(PAGE_PROBE)
    if device == "keyboard":
        page.keyboard.down("ArrowUp")
    else:
        page.evaluate("() => window.__fakePad.set({axes: {2: -1}})")  # G29 throttle pressed
    page.click("#start")
    page.wait_for_function("() => window.__racelab.state.phase === 'running'", timeout=30000)
    pad_events: list[float] = []
    sign = 1
    stop_at = time.monotonic() + seconds
    while time.monotonic() < stop_at:
        page.wait_for_timeout(int(rng.uniform(1000, 1600)))
        key = "ArrowLeft" if sign > 0 else "ArrowRight"
        if device == "keyboard":
            page.keyboard.down(key)
            page.wait_for_timeout(400)
            page.keyboard.up(key)
        else:  # a G29 in Chrome: axis 0 is the wheel, -1 full left
            t = page.evaluate(
                "(v) => { window.__fakePad.set({axes: {0: v}}); return performance.timeOrigin + performance.now(); }",
                -sign,
            )
            pad_events.append(t)
            page.wait_for_timeout(400)
            page.evaluate("() => window.__fakePad.set({axes: {0: 0}})")
        sign = -sign
    logs = page.evaluate("() => window.__bench")
    view = viser.evaluate("() => window.__bench || []") if viser is not None else []
    page.close()
    events = logs["events"] if device == "keyboard" else pad_events
    return {"events": events, "hud": logs["hud"], "inputs": logs["inputs"], "view3d": view}


def _viser_frame(page, timeout_s: float = 60.0):
    """The Viser iframe's frame, once its scene has the participant's robot and the probe is in."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for frame in page.frames:
            if frame is page.main_frame:
                continue
            with contextlib.suppress(Exception):
                if frame.evaluate(VIEW_PROBE):
                    return frame
        page.wait_for_timeout(200)
    return None


def _summarise(raw: dict, t0_ms: float | None = None) -> dict:
    view = [f for f in raw["view3d"] if f[0] >= raw["hud"][0][0]] if raw["hud"] else raw["view3d"]
    return {
        "fps": {"view3d": frame_figures(view)["fps"], "hud": frame_figures(raw["hud"])["fps"]},
        "distinct_poses_per_s": {
            "view3d": frame_figures(view)["distinct_poses_per_s"],
            "hud": frame_figures(raw["hud"])["distinct_poses_per_s"],
        },
        "input_hz": input_rate(raw["inputs"]),
        "latency_ms": {
            "view3d": _percentiles(turn_latencies(raw["events"], view)),
            "hud": _percentiles(turn_latencies(raw["events"], raw["hud"])),
        },
    }


def run_view_bench(*, seconds: float = 40.0, substeps: int = 10, view_nice: int = 0, progress=None) -> dict:
    """Drive both settings with both devices; the report of ``racelab bench-view --json``.

    view_nice: the servers' ``--view-nice`` (their 3D view's process that many nice steps below them).
    """
    from playwright.sync_api import sync_playwright

    say = progress or (lambda _text: None)
    rng = np.random.default_rng(0)
    slower = ["--set", f"opponent.v_max={BENCH_OPPONENT_V_MAX}"]
    settings = {
        "default": slower,
        f"substeps{substeps}": [*slower, "--set", f"trial.human_substeps={substeps}"],
    }
    report: dict = {"cpu_count": os.cpu_count(), "seconds": seconds, "view_nice": view_nice, "settings": {}}
    with tempfile.TemporaryDirectory(prefix="racelab-bench-view-") as tmp, sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            for name, options in settings.items():
                db = Path(tmp) / f"{name}.db"
                port, viser_port = free_port(), free_port()
                server = start_server_process(
                    db,
                    port,
                    "--viser-port",
                    str(viser_port),
                    "--countdown",
                    "1",
                    "--view-nice",
                    str(view_nice),
                    *options,
                )
                try:
                    token = _experimenter_token(db)
                    base = f"http://127.0.0.1:{port}"
                    per_device = {}
                    for device in ("keyboard", "gamepad"):
                        say(f"bench-view: {name}, {device}: racing {seconds:.0f} s in chromium")
                        raw = _drive(
                            browser, base, _participant(base, token, f"{name}-{device}"), device, seconds, rng
                        )
                        per_device[device] = _summarise(raw)
                    report["settings"][name] = per_device
                finally:
                    stop_server_process(server)
        finally:
            browser.close()
    report["load_average"] = list(os.getloadavg())
    return report


def format_view_bench(report: dict) -> str:
    """The report as the table ``racelab bench-view`` prints."""
    lines = [
        f"bench-view: {report['seconds']:.0f} s race per run, {report['cpu_count']} CPUs, "
        f"view process nice +{report.get('view_nice', 0)}, "
        f"load average {' '.join(f'{v:.2f}' for v in report['load_average'])}",
        f"{'setting':<12} {'device':<9} {'view':<7} {'fps':>6} {'poses/s':>8} {'input Hz':>9} "
        f"{'n':>3} {'min':>6} {'median':>7} {'p90':>6} {'max':>6}  latency [ms]",
    ]
    for name, devices in report["settings"].items():
        for device, r in devices.items():
            for view in ("view3d", "hud"):
                lat = r["latency_ms"][view]
                figures = (
                    f"{lat['n']:>3} {lat['min']:>6.0f} {lat['median']:>7.0f} {lat['p90']:>6.0f} {lat['max']:>6.0f}"
                    if lat["n"]
                    else "  0      -       -      -      -"
                )
                lines.append(
                    f"{name:<12} {device:<9} {view:<7} {r['fps'][view]:>6.1f} "
                    f"{r['distinct_poses_per_s'][view]:>8.1f} {r['input_hz']:>9.1f} {figures}"
                )
    return "\n".join(lines)
