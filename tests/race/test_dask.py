"""The Dask backend: a LocalCluster of 2 worker processes gives the local results, trial by trial."""

from __future__ import annotations

import pytest

distributed = pytest.importorskip("distributed", reason="the 'cluster' extra (make test installs it)")

from app.race.executors import DaskExecutor, InlineExecutor  # noqa: E402
from app.race.study import StudyPlan, run_study  # noqa: E402
from controllers.config import Settings  # noqa: E402


def test_local_cluster_reproduces_local_results_trial_by_trial():
    plan = StudyPlan(
        opponents=("level2", "greedy"),
        controllers=("mixed", "safe"),
        trials=3,
        seed=11,
        settings=Settings().with_overrides(["opponent.v_max=0.64"]),
    )
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    )
    executor = DaskExecutor(distributed.Client(cluster), cluster=cluster)
    try:
        assert executor.workers == 2
        on_dask = run_study(plan, executor=executor)
        pids = executor.client.run(lambda: __import__("os").getpid())
    finally:
        executor.close()
    local = run_study(plan, executor=InlineExecutor())
    fields = ("opponent", "controller", "seed", "outcome", "time_s", "steps", "final_gap", "decisions", "mpc")
    assert [{f: t[f] for f in fields} for t in on_dask["trials"]] == [
        {f: t[f] for f in fields} for t in local["trials"]
    ]
    assert len(set(pids.values())) == 2 and on_dask["config"]["workers"] == 2
