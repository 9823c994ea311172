"""Whether a test runs under mutmut (``make mutation``), where the slowest sweeps take fewer seeds.

mutmut runs every covering test once per surviving mutant; on 2 shared cores the full sweeps
(the reference's 126 trials, the 60 pinned ones) would make a run last for hours. Under mutation
they keep every opponent kind and controller but fewer seeds: a weaker suite, so the survivor
counts are an upper bound of the full suite's. ``make test`` always runs them whole.
"""

from __future__ import annotations

import os


def under_mutation() -> bool:
    """True in mutmut's runs (its stats run and each mutant's), read at call time."""
    return bool(os.environ.get("MUTANT_UNDER_TEST"))
