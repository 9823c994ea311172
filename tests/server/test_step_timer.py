"""The step timer runs race steps at their deadlines on its own thread, whatever the event loop does."""

import asyncio
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import pytest

from app.live.clock import RealClock, SimulatedClock
from app.live.step_timer import StepTimer, free_phase


@pytest.fixture
def timer():
    t = StepTimer(name="test-clock")
    yield t
    t.close()


def test_steps_run_in_deadline_order_and_report_how_late_they_began(timer):
    now = time.monotonic()
    order = []
    futures = [
        timer.submit(now + delay, lambda d=delay: order.append(d) or d) for delay in (0.09, 0.03, 0.06)
    ]
    results = [f.result(timeout=5) for f in futures]
    assert order == [0.03, 0.06, 0.09]
    for (late, value), delay in zip(results, (0.09, 0.03, 0.06), strict=True):
        assert value == delay and late >= 0.0
    begun = time.monotonic()
    late, _ = timer.submit(begun - 1.0, lambda: None).result(timeout=5)  # past due: at once
    assert late >= 1.0


def test_a_chain_steps_every_dt_until_its_predicate_says_stop(timer):
    began, delivered, done = [], [], threading.Event()
    dt = 0.02

    def step():
        began.append(time.monotonic())
        return len(began)

    def deliver(late, result):
        delivered.append((late, result))
        if result == 5:
            done.set()

    start = time.monotonic() + dt
    timer.chain(start, dt, step, deliver, more=lambda n: n < 5)
    assert done.wait(5)
    time.sleep(3 * dt)  # no sixth step
    assert [r for _, r in delivered] == [1, 2, 3, 4, 5]
    for i, t in enumerate(began):  # on the schedule start + i dt (a late step starts a new one)
        assert t >= start + i * dt - 1e-3


def test_a_chain_ends_with_the_exception_of_a_failing_step(timer):
    delivered, done = [], threading.Event()

    def deliver(late, result):
        delivered.append(result)
        done.set()

    timer.chain(time.monotonic(), 0.01, lambda: 1 / 0, deliver, more=lambda _: True)
    assert done.wait(5)
    time.sleep(0.05)
    assert len(delivered) == 1 and isinstance(delivered[0], ZeroDivisionError)


def test_a_stopped_chain_runs_no_further_step(timer):
    calls = []
    stop = timer.chain(
        time.monotonic() + 0.2, 0.01, lambda: calls.append(1), lambda *_: None, more=lambda _: True
    )
    stop.set()
    time.sleep(0.3)
    assert calls == []


def test_real_clock_ticks_keep_their_schedule_while_the_event_loop_is_blocked():
    """The loop is blocked until 5 more ticks (every 50 ms) have begun on the step thread (a
    loop-driven schedule would run none of them until the loop is free: the block would end at its
    10 s bound with none)."""
    dt = 0.05
    began = []

    async def main():
        clock = RealClock()
        start = clock.now() + dt
        ticks = clock.ticks(
            start, dt, lambda: began.append(time.monotonic()) or len(began), lambda n: n < 12, None
        )
        first = await anext(ticks)  # the first tick, then the loop is busy with something else
        block_from = time.monotonic()
        bound = block_from + 10.0
        while sum(t > block_from for t in began) < 5 and time.monotonic() < bound:
            time.sleep(0.005)  # a handler that holds the loop
        block_to = time.monotonic()
        rest = [item async for item in ticks]
        return first, rest, block_from, block_to

    first, rest, block_from, block_to = asyncio.run(main())
    assert [n for _, n in [first, *rest]] == list(range(1, 13))  # every tick delivered, in order
    during = [t for t in began if block_from < t < block_to]
    assert len(during) >= 5


def test_simulated_clock_ticks_jump_to_each_deadline():
    async def main():
        clock = SimulatedClock(pause_s=0.0)
        seen = []
        with ThreadPoolExecutor(1) as pool:
            async for late, _n in clock.ticks(
                1.0, 0.2, lambda: (seen.append(clock.now()), len(seen))[1], lambda n: n < 4, pool
            ):
                assert late == 0.0
        return seen

    assert asyncio.run(main()) == pytest.approx([1.0, 1.2, 1.4, 1.6])


def test_the_server_freezes_its_start_up_heap_and_makes_full_collections_rare():
    import gc

    from app.server.main import FULL_COLLECTION_EVERY, tune_garbage_collector

    before = gc.get_threshold()
    try:
        tune_garbage_collector()
        assert gc.get_freeze_count() > 1000  # the modules and objects alive at start-up
        assert gc.get_threshold() == (before[0], before[1], FULL_COLLECTION_EVERY)
    finally:
        gc.unfreeze()
        gc.set_threshold(*before)


def test_the_server_shortens_the_switch_interval_for_its_step_thread():
    import sys

    from app.server.main import SWITCH_INTERVAL_S, shorten_switch_interval

    before = sys.getswitchinterval()  # an in-process test server may have shortened it
    try:
        sys.setswitchinterval(0.005)  # Python's default
        shorten_switch_interval()
        assert sys.getswitchinterval() == SWITCH_INTERVAL_S < 0.005
    finally:
        sys.setswitchinterval(before)


def test_the_free_phase_is_the_middle_of_the_widest_gap_around_the_period():
    assert free_phase([], 0.25) == 0.0
    # phases 0 and 0.0625 of a 0.25 s period: the gaps are 0.0625 and 0.1875, the second's middle
    assert free_phase([0.5, 0.5625], 0.25) == 0.0625 + 0.1875 / 2
    # one chain at phase 0.125: the free phase is across the period from it
    assert free_phase([10.125], 0.25) == 0.0
    # the widest gap wraps around the end of the period: phases 0.0625 and 0.1875 leave 0.125
    # from 0.1875 to 0.0625 + 0.25, whose middle is 0.25, i.e. phase 0
    assert free_phase([3.0625, 3.1875], 0.25) == 0.0


def test_chains_started_together_with_spread_step_at_distinct_phases(timer):
    """Twenty sessions starting at once: without spreading, all twenty steps are due at the same
    instant every period and the last one waits for the other nineteen."""
    dt, n = 0.25, 20
    first: dict[int, float] = {}
    started: dict[int, float] = {}
    done, ended = threading.Event(), []

    def deliver_for(i):
        def deliver(late, result):  # on the timer's thread
            # the deadline the step was due at: when it began, less how late it began (read when
            # the step itself began, not now: a loaded machine can pause the thread in between)
            first.setdefault(i, started[i] - late)
            if result == 2:
                ended.append(i)
                if len(ended) == n:
                    done.set()

        return deliver

    counts = [0] * n

    def step_for(i):
        def step():
            started.setdefault(i, time.monotonic())
            counts[i] += 1
            return counts[i]

        return step

    asked = time.monotonic() + dt
    called = time.monotonic()
    for i in range(n):
        timer.chain(asked, dt, step_for(i), deliver_for(i), more=lambda c: c < 2, spread=True)
    assert done.wait(10)
    due = sorted(first.values())
    assert len(due) == n
    assert due[0] >= called - 1e-3 and due[-1] <= asked + 1e-3  # within the period before the deadline
    phases = sorted(d % dt for d in due)
    gaps = [b - a for a, b in zip(phases, [*phases[1:], phases[0] + dt], strict=False)]
    # greedy halving of the widest gap: 20 phases are at least dt / 32 apart
    # (a deadline read back from the step's own clock, not the timer's: off by at most a GIL hand-over)
    assert min(gaps) >= dt / 32 - 1e-3
    unspread = []
    timer.chain(
        asked + 10 * dt, dt, lambda: None, lambda late, r: unspread.append(late), more=lambda _: False
    )
    time.sleep(0.05)
    assert not unspread  # a chain without spread keeps its deadline, 2.5 s away
