"""A trial's data quality as its ticks see it, and whether it counts (``app.race.exclusion``)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

from app.race.exclusion import ExclusionRules, invalid_reason, judge

PAGE_REPORT_FRESH_S = 3.0
"""A page health report older than this counts as lost [s] (``app.server.page_health`` too)."""


@dataclass
class TrialQuality:
    """Counts of a trial's ticks: stale input, late, the page hidden, without focus, or with no
    health report newer than ``PAGE_REPORT_FRESH_S``; and the page connections whose input it used."""

    late_tick_s: float
    stale_ticks: int = 0
    late_ticks: int = 0
    hidden_ticks: int = 0
    unfocused_ticks: int = 0
    unreported_ticks: int = 0
    connections: set[int] = field(default_factory=set)

    def count(
        self,
        *,
        stale: bool,
        late_s: float,
        connection: int | None,
        page: dict | None,
        now_s: float | None = None,
    ) -> None:
        """Count one tick: its input stale or not, how late it began [s], the connection whose
        input it used, and the page's last health report (with ``received_s``, monotonic [s])."""
        self.stale_ticks += bool(stale)
        self.late_ticks += late_s > self.late_tick_s
        if connection is not None:
            self.connections.add(connection)
        now_s = time.monotonic() if now_s is None else now_s
        if page is None or now_s - page.get("received_s", -1e9) > PAGE_REPORT_FRESH_S:
            self.unreported_ticks += 1
            return
        self.hidden_ticks += not page.get("visible", True)
        self.unfocused_ticks += not page.get("focused", True)

    def record(self, ticks: int, rules: ExclusionRules) -> dict[str, Any]:
        """The stored record (``trials.input_health``): each count with its share of ``ticks`` [-]
        (no ticks: 1.0), the connections, the rules it was judged by, the rules it failed and
        ``valid`` (whether it counts)."""
        return self.judged(ticks, rules)[0]

    def judged(self, ticks: int, rules: ExclusionRules) -> tuple[dict[str, Any], str | None]:
        """(``record``, why the trial does not count: ``exclusion.invalid_reason`` of the rules it
        failed, or None when it counts), judged once."""
        out: dict[str, Any] = {}
        for name in ("stale", "late", "hidden", "unfocused", "unreported"):
            count = int(getattr(self, f"{name}_ticks"))
            out[f"{name}_ticks"] = count
            out[f"{name}_share"] = count / ticks if ticks else 1.0
        out["ticks"] = int(ticks)
        out["max_stale_share"] = float(rules.max_stale_share)
        out["connections"] = sorted(self.connections)
        out["rules"] = rules.model_dump()
        failures = judge(out, rules)
        out["failed"] = [f.rule for f in failures]
        out["valid"] = not failures
        return out, invalid_reason(failures) if failures else None
