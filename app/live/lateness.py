"""How late the ticks came, one way for every view: the trial's result, the Live cards, the
sessions list and the load benchmark (linear-interpolated percentiles, numpy's default)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

TARGET_P99_MS = 20.0
"""Target for the 99th percentile of tick lateness [ms]."""
TARGET_MAX_MS = 50.0
"""Target for the worst tick lateness up to 10 sessions [ms]."""
TARGET_MAX_MANY_MS = 100.0
"""Target for the worst tick lateness with more than 10 (up to 40) sessions [ms]."""


def lateness_percentiles(lateness_s: Sequence[float]) -> dict[str, float]:
    """p50, p99 and max of tick lateness [s] (all 0.0 for no ticks) [s]."""
    values = np.asarray(lateness_s, dtype=float) if len(lateness_s) else np.zeros(1)
    return {
        "p50": float(np.percentile(values, 50)),
        "p99": float(np.percentile(values, 99)),
        "max": float(values.max()),
    }
