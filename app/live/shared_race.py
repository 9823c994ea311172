"""A race several participants drive together, with any simulated chasers: one trial, one countdown.

The experimenter makes it from participants and a race name whose 'human' places they take in
order ('human+human+level1': the first participant nearest the ego). While it lasts, each
member's session shows it instead of its plan (``Session.shared``) and its clock and input latch
run on the race's clock. A member's Start marks them ready; when every member is ready the one
countdown begins, and the race once every member's input is live. Each tick reads every member's
latch: a member whose page goes during the race keeps the released input (stale after 0.5 s, as
any stale input) and is marked dropped (``trial_chasers.dropped_s``); the race is aborted only
when every member has gone. The trial is judged by everyone's input: a tick counts stale when any
member's input was (``trials.input_health``), so a race a member left early is stored 'invalid'
with the reason, as a solo trial with stale input is. A member leaving during the countdown calls it off (nothing stored)
and the race waits for everyone to be ready again.

Stored: one trial (its participant the first member, ``plan_index`` NULL), each chaser's row with
who drove it, every member's input stream against it (``inputs.participant_id``), every chaser's
state and input at each tick (``ticks.chasers``; the first member's also in the ticks' own
columns). The members' plans stay where they were.
"""

from __future__ import annotations

import asyncio
import functools
import logging
import time
from collections.abc import Callable, Coroutine
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from app.live.chased_race import ChasedRace, ChasedStepRecord, chaser_states
from app.live.input_health import TrialQuality
from app.race.players import HUMAN, OpponentSpec
from app.storage.store import TrialRunning
from app.storage.writer import StoreBusy, StoreFault
from app.viz.motion import RaceMotion, Segment
from controllers.human import HumanInput
from controllers.kinematics import RobotState

if TYPE_CHECKING:
    from app.live.sessions import Session

log = logging.getLogger(__name__)

EVERYONE_LEFT = "every participant of the shared race left"
"""Why a shared race is aborted when no member's page is left."""

TRIAL_ROW_WAIT_S = 5.0
"""How long the start waits for the trial's row to be written [s]."""

PHASES = ("waiting", "countdown", "running", "finished", "closing", "closed")
"""waiting (for every member's Start) -> countdown -> running -> finished -> closed; a countdown
called off goes back to waiting, an aborted race (or a race cancelled while waiting: closing) to
closed."""


@dataclass
class _Tick:
    """One tick: each member's input (inputs, stale, age [s], seq, connection), when it was read
    (wall clock UTC [s]; race clock [s]), every robot before it, and the step."""

    reads: list[tuple[HumanInput, bool, float, int | None, int | None]]
    read_unix_s: float
    started: float
    before: tuple[RobotState, ...]
    record: ChasedStepRecord


class SharedRace:
    """One race of ``members`` (their sessions, in the order of the race's 'human' places) against
    the ego with ``controller``, from ``seed``'s start."""

    def __init__(
        self,
        race_id: int,
        name: str,
        specs: tuple[OpponentSpec, ...],
        members: list[Session],
        *,
        controller: str,
        seed: int,
        on_closed: Callable[[SharedRace], None] | None = None,
    ):
        humans = [i for i, spec in enumerate(specs) if spec.kind == HUMAN]
        if len(humans) != len(members) or len(members) < 2:
            raise ValueError("a shared race needs a 'human' place for each of its two or more members")
        self.id = race_id
        self.name = name
        self.specs = specs
        self.kinds = tuple(spec.kind for spec in specs)
        self.members = members
        self.slots = {m.participant_id: slot for m, slot in zip(members, humans, strict=True)}
        """Each member's chaser (0-based start order)."""
        self.controller = controller
        self.seed = seed
        self.on_closed = on_closed
        self.phase = "waiting"
        self.ready: set[str] = set()
        self.dropped: dict[str, float] = {}
        """Members whose page went during the race, with the race time [s]."""
        self.note: str | None = None
        """Why the last start was called off (told to every member while waiting), or None."""
        self.trial_id: int | None = None
        self.outcome: str | None = None
        self.race: ChasedRace | None = None
        self.contacts: tuple[int, ...] = ()
        """Each chaser's wall contact in the step being played."""
        self.lateness: list[float] = []
        self.clock = members[0].clock
        """The race's clock: the first member's; every member's latch stamps its input by it."""
        self._saved_clocks = {m.participant_id: m.clock for m in members}
        self._abort = asyncio.Event()
        self._abort_reason = "aborted"
        self._task: asyncio.Task | None = None

    # --- membership -----------------------------------------------------------------------
    def join(self) -> None:
        """Every member's session shows this race from now on (its phase 'ready': press Start).
        Called on the event loop, whose tasks the race runs on."""
        self._loop = asyncio.get_running_loop()
        for member in self.members:
            member.shared = self
            member.clock = member.latch.clock = self.clock
            member.phase, member.trial, member.motion, member.outcome = "ready", None, None, None

    def slot(self, member: Session) -> int:
        """The member's chaser (0-based start order)."""
        return self.slots[member.participant_id]

    def waiting_for(self, member: Session) -> int:
        """How many other members have not pressed Start yet, once ``member`` has (else 0)."""
        if self.phase != "waiting" or member.participant_id not in self.ready:
            return 0
        return len(self.members) - len(self.ready)

    def press_start(self, member: Session) -> bool:
        """``member`` is ready; the countdown begins once every member is. False when the race is
        not waiting for starts."""
        if self.phase != "waiting" or (member.start_refusal() is not None):
            return False
        self.ready.add(member.participant_id)
        if len(self.ready) == len(self.members) and all(m.sockets for m in self.members):
            self.note = None
            self._abort.clear()
            self._task = asyncio.get_running_loop().create_task(self._run())
        else:
            self._soon(self._broadcast)
        return True

    def leave(self, member: Session) -> None:
        """``member``'s last page went: while waiting they are no longer ready; in the countdown it
        is called off; in the race they keep the released input and are marked dropped."""
        pid = member.participant_id
        if self.phase == "waiting":
            self.ready.discard(pid)
            self._soon(self._broadcast)
        elif self.phase == "countdown":
            self.ready.discard(pid)
            self.abort(f"{pid} left before the start")
        elif self.phase == "running" and pid not in self.dropped:
            self.dropped[pid] = self.race.time_s if self.race is not None else 0.0
            log.warning("shared race %d: %s left at %.1f s", self.id, pid, self.dropped[pid])
            if len(self.dropped) == len(self.members):
                self.abort(EVERYONE_LEFT)

    def abort(self, reason: str) -> None:
        """Stop the countdown or the race (a race is stored aborted); before one, close it."""
        if self.phase in ("countdown", "running"):
            if not self._abort.is_set():
                self._abort_reason = reason
                self._abort.set()
        elif self.phase == "waiting":
            self.note = reason
            self.phase = "closing"  # once
            self._soon(self._close)

    async def cancel(self, reason: str) -> None:
        """The experimenter calls the race off: before its start everyone is back to their plan at
        once; a countdown or race is stopped (a race stored aborted)."""
        if self.phase == "waiting":
            self.note, self.phase = reason, "closing"
            await self._close()
        else:
            self.abort(reason)
            await self.wait()

    def _soon(self, job: Callable[[], Coroutine[Any, Any, None]]) -> None:
        """Run ``job`` as a task of the race's loop, from the loop or another thread (an API route)."""
        try:
            asyncio.get_running_loop().create_task(job())
        except RuntimeError:  # not on the loop
            self._loop.call_soon_threadsafe(lambda: self._loop.create_task(job()))

    async def wait(self) -> None:
        """Until the countdown or race task ends."""
        if self._task is not None:
            await asyncio.gather(self._task, return_exceptions=True)

    def summary(self) -> dict:
        """What the dashboard shows: id, race, members with their chaser and readiness, phase,
        controller, seed, trial_id, dropped members and the note."""
        return {
            "id": self.id,
            "race": self.name,
            "controller": self.controller,
            "seed": self.seed,
            "phase": self.phase,
            "members": [
                {
                    "participant_id": m.participant_id,
                    "chaser": self.slot(m) + 1,
                    "ready": m.participant_id in self.ready,
                    "connected": bool(m.sockets),
                    "dropped_s": self.dropped.get(m.participant_id),
                }
                for m in self.members
            ],
            "trial_id": self.trial_id,
            "outcome": self.outcome,
            "note": self.note,
        }

    # --- the countdown and the race -----------------------------------------------------------
    def _build(self) -> ChasedRace:
        """The race's drivers: the ego of the first member's workshop, each member's human robot."""
        first = self.members[0]
        ego = first.workshop.ego(self.controller)
        chasers = first.workshop.live_chasers(self.specs, [m.human for m in self.members])
        return ChasedRace(first.settings, ego=ego, chasers=chasers, own=self.slot(first), seed=self.seed)

    async def _run(self) -> None:
        first = self.members[0]
        options, dt = first.options, first.settings.trial.dt
        loop = asyncio.get_running_loop()
        building = loop.run_in_executor(first.build_executor or first.executor, self._build)
        try:
            self._set_phase("countdown")
            for member in self.members:
                member.recorder.begin_countdown(functools.partial(setattr, member, "phase", "countdown"))
            deadline, left, waited = self.clock.now(), options.countdown_s, 0.0
            while left > 1e-9 or any(m.latch.current()[1] for m in self.members):
                if left <= 1e-9:
                    waited += dt
                    if waited > options.start_input_wait_s:
                        self.abort("no input reached the server from every participant")
                for member in self.members:
                    member.countdown_left = left
                await self._broadcast()
                deadline += dt
                await self.clock.sleep_until(deadline)
                left = max(0.0, left - dt)
                if self._abort.is_set():
                    await building
                    self.note = self._abort_reason
                    self.ready.clear()
                    self._set_phase("waiting")
                    await self._broadcast()
                    return
            self.race = await building
            await self._race(dt)
        except (StoreFault, StoreBusy, TrialRunning) as error:
            log.error("shared race %d: the trial could not be stored: %s", self.id, error)
            self.note = f"the race could not be stored ({error})"[:280]
            await self._close()
        except Exception:  # a bug must not kill the server
            log.exception("shared race %d failed", self.id)
            self.members[0].recorder.abort("server error")
            self.note = "a server error stopped the race"
            await self._close()

    async def _race(self, dt: float) -> None:
        race = self.race
        assert race is not None
        first = self.members[0]
        self.trial_id = await asyncio.to_thread(
            first.recorder.start,
            plan_index=None,
            practice=False,
            controller=self.controller,
            opponent_kind=self.name,
            seed=self.seed,
            settings=first.settings.to_dict(),
            code_version=first.code_version,
            input_source="browser",
            chasers=[{"kind": kind, "participant_id": self._driver(i)} for i, kind in enumerate(self.kinds)],
            wait_s=TRIAL_ROW_WAIT_S,
        )
        for member in self.members[1:]:
            member.recorder.trial_id = self.trial_id
        for member in self.members:
            member.trial, member.last_decision = race, None
            member.recorder.enter_race(functools.partial(setattr, member, "phase", "running"))
        self.phase = "running"
        await self._broadcast()
        quality = TrialQuality(first.options.rules.late_tick_ms / 1000.0)
        stale_ticks = dict.fromkeys(self.slots, 0)
        latches = [m.latch for m in self.members]

        def goes_stale_at(t: float) -> bool:  # the simulated clock waits for every page that sends
            return any(latch.goes_stale_at(t) for latch in latches)

        ticks = self.clock.ticks(
            self.clock.now() + dt,
            dt,
            lambda: self._tick(race),
            lambda tick: tick is not None and not race.finished,
            first.executor,
            spread=True,
            goes_stale_at=goes_stale_at,
        )
        async for late, tick in ticks:
            if tick is None:
                break
            self.lateness.append(late)
            # the trial's input health is everyone's: a tick is stale when any driver's input was
            connection = tick.reads[0][4]
            stale = any(read[1] for read in tick.reads)
            quality.count(stale=stale, late_s=late, connection=connection, page=first.page_health)
            for member, read in zip(self.members, tick.reads, strict=True):
                stale_ticks[member.participant_id] += read[1]
            self._show(tick, dt)
            self._store(tick, late)
            await self._broadcast()
        if self._abort.is_set():
            first.recorder.abort(self._abort_reason)
            self.note = self._abort_reason
            await self._close()
            return
        result = race.result()
        outcomes = race.chaser_outcomes()
        for member in self.members:
            row = outcomes[self.slot(member)]
            row.update(
                dropped_s=self.dropped.get(member.participant_id),
                stale_ticks=stale_ticks[member.participant_id],
            )
        health, invalid = quality.judged(result.steps, first.options.rules)
        first.recorder.finish(result, self.lateness, health, invalid, chasers=outcomes)
        if invalid is not None:  # raced, but not a result: every member is told why
            log.warning("shared race %d: trial %s invalid: %s", self.id, self.trial_id, invalid)
            self.note = invalid
            await self._close()
            return
        self.outcome = result.outcome
        for member in self.members:
            member.outcome, member.motion = result.outcome, None
        self._set_phase("finished")
        await self._broadcast()
        await self.clock.sleep_until(self.clock.now() + first.options.result_s)
        await self._close()

    def _driver(self, chaser: int) -> str | None:
        return next((pid for pid, slot in self.slots.items() if slot == chaser), None)

    def _tick(self, race: ChasedRace) -> _Tick | None:
        """Read every member's input and move the robots by one step (on the step thread); None
        when aborted."""
        if self._abort.is_set():
            return None
        reads = []
        for member in self.members:
            latched, inputs, stale, age = member.latch.read()
            member.human.set_input(inputs)
            seq, connection = (latched.seq, latched.connection) if latched is not None else (None, None)
            reads.append((inputs, stale, age, seq, connection))
        before = (race.ego, *race.chasers)
        started = self.clock.now()
        return _Tick(reads, time.time(), started, before, race.step())

    def _show(self, tick: _Tick, dt: float) -> None:
        """Each member's arcs of the step (their robot as the opponent) and the ego's decision."""
        record = tick.record
        assert record.race is not None
        after = (record.ego, *record.race.chasers)
        segments = [Segment(b.x, b.y, b.theta, a.v, a.w) for b, a in zip(tick.before, after, strict=True)]
        self.contacts = record.race.wall_contact[1:]
        decision = record.ego_action.decision
        for member in self.members:
            own = self.slot(member)
            member.motion = RaceMotion(tick.started, dt, segments[0], segments[own + 1], tuple(segments[1:]))
            if decision is not None:
                member.last_decision = decision

    def _store(self, tick: _Tick, late: float) -> None:
        """The tick's row (the first member's input in its columns, everyone's in ``chasers``)."""
        record = tick.record
        assert record.race is not None
        inputs, stale, age, seq, connection = tick.reads[0]
        by_chaser = {
            self.slot(m): (read[0], read[1]) for m, read in zip(self.members, tick.reads, strict=True)
        }
        self.members[0].recorder.step(
            record,
            {
                "steering": inputs.steering,
                "throttle": inputs.throttle,
                "brake": inputs.brake,
                "input_seq": seq,
                "input_connection": connection,
                "input_age_s": min(age, 1e6),
                "input_stale": stale,
                "lateness_s": late,
                "wall_unix_s": tick.read_unix_s,
                "chasers": chaser_states(record.race, by_chaser),
            },
        )

    def _set_phase(self, phase: str) -> None:
        self.phase = phase
        shown = "ready" if phase == "waiting" else phase
        for member in self.members:
            member.phase = shown

    async def _broadcast(self) -> None:
        for member in self.members:
            await member.broadcast()

    async def _close(self) -> None:
        """Every member back to their own plan (its clock again), and the race forgotten."""
        self.phase = "closed"
        for member in self.members:
            member.shared = None
            member.clock = member.latch.clock = self._saved_clocks[member.participant_id]
            member.trial, member.motion, member.last_decision = None, None, None
            member.last_abort = self.note
            member.settle(await asyncio.to_thread(member.between_trials))
            await member.broadcast()
        if self.on_closed is not None:
            self.on_closed(self)
