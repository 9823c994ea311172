"""Reads from other threads while the writer thread writes."""

from __future__ import annotations

import threading
import time

from sqlite_utils import Database


def test_reads_from_other_threads_while_writing(store, participant, trial_args, tick):
    trial_id = store.start_trial(participant_id=participant, **trial_args)
    errors: list[BaseException] = []
    seen: dict[int, list[int]] = {}
    done = threading.Event()

    def reader(index: int) -> None:
        counts = seen.setdefault(index, [])
        try:
            while not done.is_set():
                counts.append(len(store.ticks(trial_id)))
                assert store.get_trial(trial_id)["status"] in ("running", "finished")
                store.list_participants()
        except BaseException as error:  # reported below
            errors.append(error)

    readers = [threading.Thread(target=reader, args=(i,)) for i in range(3)]
    for thread in readers:
        thread.start()
    for step in range(0, 300, 5):
        store.add_ticks(trial_id, [tick(s) for s in range(step, step + 5)])
        if step % 50 == 0:
            store.flush()
            time.sleep(0.01)
    store.finish_trial(
        trial_id, outcome="blocked", time_s=60.0, final_gap=0.2, lateness=None, input_health=None, mpc=None
    ).result(timeout=10)
    time.sleep(0.05)
    done.set()
    for thread in readers:
        thread.join(timeout=10)
    assert errors == []
    for counts in seen.values():
        assert counts and counts == sorted(counts)  # a reader never sees rows disappear
    assert max(max(c) for c in seen.values()) == 300
    assert len(store.ticks(trial_id)) == 300


def test_writes_from_many_threads_are_serialised(store, plan):
    def create(i: int) -> None:
        store.create_participant(f"T{i:02d}", plan=plan)

    threads = [threading.Thread(target=create, args=(i,)) for i in range(8)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=10)
    assert sorted(p["id"] for p in store.list_participants()) == [f"T{i:02d}" for i in range(8)]


def test_sqlite_utils_database_is_bound_to_its_thread(tmp_path):
    """Why the Store has one writer thread: a file Database refuses use from another thread."""
    db = Database(tmp_path / "x.sqlite")
    failures: list[BaseException] = []

    def use() -> None:
        try:
            db.execute("SELECT 1")
        except Exception as error:  # sqlite3.ProgrammingError
            failures.append(error)

    thread = threading.Thread(target=use)
    thread.start()
    thread.join()
    db.close()
    assert failures and "thread" in str(failures[0])
