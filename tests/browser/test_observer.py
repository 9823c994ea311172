"""The experimenter's side of a live race in chromium: a Viser observer that shows the
ego's plan as it changes at each decision, and the participant page's health in /api/sessions."""

from __future__ import annotations

import json

from tests.browser.test_race_view import IN_FRAME, ready_with_view
from tests.dashboard.test_dashboard_views import log_in
from tests.support.browser import artifact
from tests.support.join_page import database, wait_for, wait_phase

PLANS = """() => {
  // the three references in one task: the client applies a tick's update as one batch
  const tree = window.__viserSceneTree && window.__viserSceneTree.getState();
  if (!tree) return null;
  const out = {};
  for (const name of ["best", "fail_safe", "mixed"]) {
    const node = tree[`/race/${name}`];
    if (!node) return null;
    const p = node.message.props.points;
    out[name] = { visible: Boolean(node.effectiveVisibility), points: p ? Array.from(p) : [] };
  }
  return out;
}"""


def _session(server, pid: str) -> dict:
    with server.client() as http:
        return next(s for s in http.get("/api/sessions").json() if s["participant_id"] == pid)


def test_an_observer_sees_the_plan_change_at_each_decision_and_the_page_health(browser, live_server_factory):
    server = live_server_factory(
        viser=True, clock="real", countdown_s=0.4, settings_overrides=["trial.duration_s=90"]
    )
    page, participant_view, _ = ready_with_view(browser, server, "obs01")
    with server.client() as http:
        pairings = [http.post("/api/sessions/obs01/observe") for _ in range(2)]
    assert all(p.status_code == 200 for p in pairings)
    observers = []
    for pairing in pairings:  # two observers at once, each its own Viser client
        body = pairing.json()
        observer = browser.new_page(viewport={"width": 640, "height": 400})
        ws = f"ws://127.0.0.1:{server.config.port}"
        observer.goto(server.http + body["url_path"].replace("{ws}", ws))
        observers.append(observer)
    wait_for(lambda: server.state.viz.observers("obs01") == 2, timeout=60, what="two observers")
    page.keyboard.down("ArrowUp")
    page.keyboard.press("Enter")
    wait_phase(page, "running", trial=1)

    def plans(frame) -> dict | None:
        shown = frame.evaluate(PLANS)
        ok = shown and all(s["visible"] and len(s["points"]) == 24 * 2 * 3 for s in shown.values())
        return shown if ok else None

    first = [wait_for(lambda o=o: plans(o), timeout=90, what="the observer's plans") for o in observers]
    # the participant's own view draws none of it
    assert participant_view.evaluate(IN_FRAME, "/race/best")["visible"] is False
    # the page reports its health; the Viser side sees the participant's 3D view drawing. A report
    # is of the last second: one taken while three Viser clients load on a loaded machine can show
    # the input loop held up (5 Hz seen with three test workers on 2 cores), so wait for one that
    # shows the page drawing and sampling its input
    seen: list[dict] = []

    def healthy() -> dict | None:
        report = _session(server, "obs01")["page"]
        seen.append(report)
        return report if report["reporting"] and report["fps"] > 1 and report["input_hz"] > 10 else None

    health = wait_for(
        healthy, interval=0.2, what="a health report of a drawing, sampling page", message=lambda: seen[-1]
    )
    assert health["focused"] is True
    assert health["device"] == "keyboard" and health["observers"] == 2
    wait_for(lambda: _session(server, "obs01")["page"]["view"] == "drawing", what="the 3D view drawing")
    observers[0].screenshot(path=str(artifact("observer.png")))
    # the next decision (1 s later) changes the plan the observers show: compared with the database
    # (plans() is None while an update is half applied: wait for a whole plan that differs)
    drawn = wait_for(
        lambda: (p := plans(observers[0])) is not None and p != first[0] and p,
        timeout=10,
        what="a new plan at the next decision",
    )
    page.keyboard.up("ArrowUp")  # the opponent stops: no collision or overtake ends the race early
    decisions = (
        database(server).execute("select best, fail_safe, mixed from decisions order by step").fetchall()
    )

    def polyline(flat: list[float]) -> list[tuple[float, float]]:
        ends = [flat[i : i + 3] for i in range(0, len(flat), 3)]  # p0 p1, p1 p2, ...
        return [(p[0], p[1]) for p in [ends[0], *ends[1::2]]]

    def same(a, b) -> bool:
        return len(a) == len(b) and all(
            abs(x - u) < 1e-4 and abs(y - v) < 1e-4 for (x, y), (u, v) in zip(a, b, strict=True)
        )

    # what the observer draws is a decision the database holds, all three references of it
    assert any(
        all(
            same(polyline(drawn[name]["points"]), json.loads(d[name]))
            for name in ("best", "fail_safe", "mixed")
        )
        for d in decisions
    )
    # the experimenter's Live card shows the page's health, and a way to watch in 3D; the two
    # observers close first (four software-rendered pages on two cores starve the page's input timer)
    for observer in observers:
        observer.close()
    wait_for(lambda: server.state.viz.observers("obs01") == 0, timeout=30, what="the observers gone")
    dashboard = browser.new_page(viewport={"width": 1280, "height": 800})
    log_in(dashboard, server)
    dashboard.click("#tabs [data-tab=live]")
    card = '[data-session="obs01"] [data-role="page-health"]'
    dashboard.wait_for_selector(card)
    wait_for(
        lambda: dashboard.get_attribute(card, "data-ok") == "1",
        what="a healthy page on the Live card",
        message=lambda: dashboard.inner_text(card),
    )
    wait_for(  # the view's state is a moment's: a loaded machine's view can be idle between frames
        lambda: "3D view drawing" in dashboard.inner_text(card),
        what="the 3D view drawing on the Live card",
        message=lambda: dashboard.inner_text(card),
    )
    assert dashboard.is_visible('[data-session="obs01"] [data-action="watch"]')
    # the participant's page is throttled: its input rate falls, the card warns
    cdp = page.context.new_cdp_session(page)
    cdp.send("Emulation.setCPUThrottlingRate", {"rate": 25})
    wait_for(
        lambda: _session(server, "obs01")["page"]["input_hz"] < 50, timeout=20, what="a slower input rate"
    )
    ended = [tuple(r) for r in database(server).execute("select status, abort_reason from trials")]
    assert _session(server, "obs01")["phase"] == "running", f"the race ended first: {ended}"
    wait_for(lambda: "input sampled at" in dashboard.inner_text(card), timeout=20, what="the card's warning")
    cdp.send("Emulation.setCPUThrottlingRate", {"rate": 1})
    # the participant loses the keyboard, then closes the 3D view: the Live card's fields change
    page.evaluate("() => window.dispatchEvent(new Event('blur'))")
    wait_for(lambda: _session(server, "obs01")["page"]["focused"] is False, what="focus lost in the report")
    wait_for(lambda: "focus lost" in dashboard.inner_text(card), what="the focus warning on the card")
    dashboard.screenshot(path=str(artifact("dashboard-live-page-health.png")))
    page.evaluate("() => document.getElementById('viser').remove()")
    wait_for(
        lambda: _session(server, "obs01")["page"]["view"] in ("frozen", "none"),
        timeout=15,
        what="the view lost",
    )
    wait_for(
        lambda: (
            "3D view" in dashboard.inner_text(card)
            and "FROZEN" in dashboard.inner_text(card)
            or "not connected" in dashboard.inner_text(card)
        ),
        what="the lost view on the card",
    )
    dashboard.close()
    assert page.errors == []
