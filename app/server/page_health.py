"""The participant page's health as the experimenter sees it: the page's own last report (its
frame rate, input rate, focus, visibility and device, sent about once a second) and the 3D
view's state as the Viser side sees it (``LiveView.view_state``)."""

from __future__ import annotations

import time

from app.live.input_health import PAGE_REPORT_FRESH_S

PAGE_HEALTH_STALE_S = PAGE_REPORT_FRESH_S
"""A page health report older than this counts as lost [s] (a trial's ticks count it the same way)."""


def page_health(session, viz) -> dict:
    """The participant page as the experimenter should see it: its last report (frame rate, input
    rate, focus, visibility, device), how old it is, and the 3D view's state from the Viser side."""
    report = dict(session.page_health or {})
    age = time.monotonic() - report.pop("received_s") if report else None
    return {
        **report,
        "report_age_s": age,
        "reporting": age is not None and age <= PAGE_HEALTH_STALE_S,
        "view": viz.view_state(session.participant_id) if viz is not None else "off",
        "observers": viz.observers(session.participant_id) if viz is not None else 0,
    }
