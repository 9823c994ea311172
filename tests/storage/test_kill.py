"""THE KILL TEST: a real child process writes trials and is killed with SIGKILL mid-trial."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from app.storage.store import Store

ROOT = Path(__file__).resolve().parents[2]

CHILD = textwrap.dedent(
    """
    import sys, time
    from pathlib import Path
    from app.storage.store import Store

    def tick(trial, step):
        return {"step": step, "t": 0.2 * step, "ego_x": trial + step / 1000, "input_seq": step}

    store = Store(Path(sys.argv[1]))
    store.create_participant("P01", plan={})
    args = dict(participant_id="P01", plan_index=None, practice=False, controller="mixed",
                opponent_kind="human", seed=0, settings={"k": 1}, code_version="kill-test",
                input_source="script")
    for trial in range(2):
        trial_id = store.start_trial(**args)
        for step in range(0, 40, 4):
            store.add_ticks(trial_id, [tick(trial, s) for s in range(step, step + 4)])
        store.finish_trial(trial_id, outcome="blocked", time_s=8.0, final_gap=0.5, lateness=None,
                           input_health=None, mpc=None, ticks=[tick(trial, 40)])
    trial_id = store.start_trial(**args)
    start, sent, marked = time.monotonic(), 0, False
    while True:
        store.add_ticks(trial_id, [tick(2, sent)])
        sent += 1
        if not marked and sent >= 50 and time.monotonic() - start >= 1.5:
            print("MARK", trial_id, sent, flush=True)
            marked = True
        time.sleep(0.01)
    """
)


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL")
def test_kill_mid_trial_keeps_finished_trials_and_aborts_the_open_one(tmp_path):
    db_path = tmp_path / "kill.sqlite"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(db_path)],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = child.stdout.readline()
        assert line.startswith("MARK"), f"child said {line!r}; stderr: {child.stderr.read()}"
        _, open_trial, sent = line.split()
        child.send_signal(signal.SIGKILL)
        assert child.wait(timeout=10) == -signal.SIGKILL
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
        child.stdout.close()
        child.stderr.close()
    open_trial, sent = int(open_trial), int(sent)

    with Store(db_path) as store:
        assert store.aborted_at_start == 1
        finished = store.list_trials(status="finished")
        assert [t["id"] for t in finished] == [1, 2]
        for index, trial in enumerate(finished):
            assert (trial["outcome"], trial["steps"], trial["time_s"]) == ("blocked", 41, 8.0)
            ticks = store.ticks(trial["id"])
            assert [r["step"] for r in ticks] == list(range(41))
            assert [r["ego_x"] for r in ticks] == [index + s / 1000 for s in range(41)]
        aborted = store.get_trial(open_trial)
        assert aborted["status"] == "aborted"
        flushed = [r["step"] for r in store.ticks(open_trial)]
        assert len(flushed) > 0
        assert flushed == list(range(len(flushed)))  # a prefix: batches go in whole and in order
        assert aborted["steps"] == len(flushed)
        # ~100 rows/s fill a 25-row batch in 0.25 s: far less than 1 s of telemetry was lost
        assert len(flushed) >= sent - 50
    with sqlite3.connect(db_path) as conn:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"


def test_normal_exit_without_close_writes_what_was_queued(tmp_path):
    db_path = tmp_path / "exit.sqlite"
    code = textwrap.dedent(
        """
        import sys
        from pathlib import Path
        from app.storage.store import Store

        store = Store(Path(sys.argv[1]))
        store.create_participant("P01", plan={})
        trial_id = store.start_trial(participant_id="P01", plan_index=None, practice=False,
                                     controller="mixed", opponent_kind="human", seed=0, settings={},
                                     code_version="x", input_source="script")
        store.add_ticks(trial_id, [{"step": s} for s in range(3)])
        store.finish_trial(trial_id, outcome="blocked", time_s=0.6, final_gap=0.1, lateness=None,
                           input_health=None, mpc=None)
        """
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    subprocess.run([sys.executable, "-c", code, str(db_path)], cwd=ROOT, env=env, check=True, timeout=30)
    with Store(db_path) as store:
        assert store.aborted_at_start == 0
        (trial,) = store.list_trials(status="finished")
        assert len(store.ticks(trial["id"])) == 3
