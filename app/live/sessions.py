"""Live participant sessions: each runs its own race on a fixed dt schedule in the event loop.

A session follows its participant's plan: ready -> countdown -> running -> finished -> next
ready, until done; a protocol's instruction screen due before a trial or at the end holds it in
phase 'instructions' until the participant continues it (``app.live.instructions``). One trial at a time: ``request_start`` decides it at once (and the Store
refuses a second running trial of a participant in the same transaction as the insert). One
page drives (``open_connection``: the newest socket takes over) and the participant has one
budget of messages and bytes. A race starts only once live input arrives and the database takes
writes; a storage fault stops it (``_check_store``); a trial that fails the exclusion rules
(``app.race.exclusion``: its input stale for more than ``max_stale_share`` of its ticks, ...)
is stored 'invalid' and repeated. Each
tick (read the latest input, ``Trial.step``) runs at its deadline on the clock's step thread
(``app.live.step_timer``), so neither a busy event loop nor another session's decisions and
MPC delay it; the loop stores the step and sends the state. A participant's last connection closing during a countdown or a race aborts
that trial (stored as 'aborted'); the plan stays at that item, so a reconnect repeats it.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import AsyncIterator, Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

from app.live.budget import MessageBudget, OpenBudget
from app.live.chased_race import ChasedRace, ChasedStepRecord, chaser_states
from app.live.clock import Clock
from app.live.input_health import TrialQuality
from app.live.instructions import Screen
from app.live.latch import INPUT_TIMEOUT_S, InputLatch, InputState
from app.live.protocol import (
    ChaserView,
    InputMessage,
    MotionMessage,
    MotionView,
    RobotView,
    SegmentView,
    StateMessage,
    finite_or_zero,
)
from app.live.recorder import TrialRecorder
from app.race.exclusion import ExclusionRules
from app.race.players import HUMAN, Workshop, parse_live_race
from app.race.trial import StepRecord, Trial, initial_layout
from app.storage.store import Store, TrialRunning
from app.storage.writer import FAULT_KINDS, StoreBusy, StoreFault
from app.viz.motion import RaceMotion, Segment
from controllers.config import Settings
from controllers.human import HumanInput
from controllers.kinematics import RobotState
from controllers.opponents import HumanOpponent

log = logging.getLogger(__name__)

NO_INPUT_REASON = "no input from your controls reached the server, so the race did not start"

TRIAL_ROW_WAIT_S = 5.0
"""How long the start of a race waits for its trial row to be written before it is called off [s]."""


CLOSE_REFUSED = 4403
"""Close code for a socket the server ends for good (its reason says why; the page shows it)."""

CLOSE_TAKEN_OVER = 4409
"""Close code for the socket of a page that another tab or window of the participant took over."""

TAKEN_OVER_REASON = "this link was opened in another tab or window, which drives now"

START_INPUT_WAIT_S = 10.0
"""How long a countdown that ended waits for live input before it is called off [s]."""


Race = Trial | ChasedRace
"""A session's race: the two-robot ``Trial``, or a ``ChasedRace`` against several chasers."""

MIN_FREE_BYTES = 64 * 2**20
"""Default free space the database's disk must have for a race to start [bytes]."""


@dataclass
class SessionOptions:
    """How sessions run: countdown and result pauses [s], how old input may be [s], the rules
    by which a trial is invalid (``app.race.exclusion``), the free space a start needs [bytes],
    and how long an ended countdown waits for live input [s]."""

    countdown_s: float = 3.0
    result_s: float = 2.0
    input_timeout_s: float = INPUT_TIMEOUT_S
    rules: ExclusionRules = field(default_factory=lambda: ExclusionRules.from_mapping({}))
    min_free_bytes: int = MIN_FREE_BYTES
    start_input_wait_s: float = START_INPUT_WAIT_S


@dataclass
class _Tick:
    """One tick: the input it read (with its staleness and age [s]), when (wall clock, UTC
    seconds; and on the session's clock [s]), the robots before it, and its step record."""

    inputs: HumanInput
    stale: bool
    age: float
    read_unix_s: float
    started: float
    before: tuple[RobotState, ...]
    """Ego, the participant's robot, then (several chasers) every chaser, before the step."""
    record: StepRecord | None = None
    seq: int | None = None
    connection: int | None = None
    """The input message's seq and page connection (None for a server-host wheel)."""


@dataclass
class Session:
    """One participant's live session."""

    participant_id: str
    plan: dict
    position: int
    settings: Settings
    clock: Clock
    options: SessionOptions
    store: Store
    executor: ThreadPoolExecutor
    code_version: str
    input_source: str = "browser"
    build_executor: ThreadPoolExecutor | None = None
    """Where trials are built (their trackers compiled): not the steps' pool, so simultaneous
    starts never queue ahead of racing sessions' steps; None: the steps' pool."""
    phase: str = "ready"
    sockets: set = field(default_factory=set)
    countdown_left: float = 0.0
    outcome: str | None = None
    trial: Race | None = None
    last_decision: Any = None
    paused: bool = False
    abort_reason: str = "aborted"
    last_abort: str | None = None
    lateness: list[float] = field(default_factory=list)
    motion: RaceMotion | None = None
    """The robots' current (sub-)step arcs on this session's clock; None when they stand."""
    view_layers: frozenset = frozenset()
    """What the participant's 3D view shows besides the robots ('plans', 'predictions', 'belief')."""
    page_health: dict | None = None
    """The page's last health report (HealthMessage fields and received_s), None before one."""
    on_change: Callable[[Session, StateMessage], None] | None = None
    budget: MessageBudget = field(default_factory=MessageBudget)
    opens: OpenBudget = field(default_factory=OpenBudget)
    wheel_error: str | None = None
    """Why the server-host wheel is unusable (told to the page), or None."""
    on_motion: Callable[[Session], None] | None = None
    """Called when the arcs change between two states (each sub-step)."""
    quality: TrialQuality | None = None
    """The current (or last) trial's tick counts: stale input, late, page hidden, ..."""

    @property
    def stale_ticks(self) -> int:
        """Ticks of the current (or last) trial that found the input stale [-]."""
        return self.quality.stale_ticks if self.quality is not None else 0

    questionnaires: Any = None
    """The QuestionnaireGate (``app.live.questionnaires``): phase 'questionnaire' while one is due."""
    screen_due: Callable[[int], Screen | None] | None = None
    """The instruction screen due at a plan position (``app.live.instructions``), None: no screens."""
    screen: Screen | None = None
    """The instruction screen the session waits on (phase 'instructions'), else None."""
    shared: Any = None
    """The ``app.live.shared_race.SharedRace`` this session races in instead of its plan, or None."""

    def __post_init__(self) -> None:
        self.latch = InputLatch(self.clock, self.options.input_timeout_s)
        """The latest input, the page connections and the server-host wheel."""
        self.recorder = TrialRecorder(self.store, self.participant_id, lambda: self.phase)
        """Every store call of this participant's trials."""
        self._workshop: Workshop | None = None  # built off the loop (prepare, or the first trial)
        self.human = HumanOpponent(self.settings)
        self._task: asyncio.Task | None = None
        self._abort = asyncio.Event()
        self._building: asyncio.Future | None = None  # the started trial, built during its countdown
        self.phase = self._between_trials()

    # --- inputs: socket -> latch -> trial, and every message to the recorder ---------------
    @property
    def input(self) -> InputState:
        """The latest input latched."""
        return self.latch.latest

    @property
    def active_connection(self) -> int | None:
        """The page connection whose input counts (the newest socket), None before one."""
        return self.latch.active_connection

    @property
    def wheel(self) -> Any:
        """The server-host wheel's reader, or None when the participant drives from the browser."""
        return self.latch.wheel

    @wheel.setter
    def wheel(self, reader: Any) -> None:
        self.latch.wheel = reader

    @property
    def trial_id(self) -> int | None:
        """The stored id of the trial being raced (or last raced), None before its row exists."""
        return self.recorder.trial_id

    def open_connection(self, socket: Any) -> tuple[int, list]:
        """Make ``socket`` the participant's connection: its number (from 1) and the sockets it
        takes over (the caller closes them; their input no longer counts)."""
        others = [s for s in self.sockets if s is not socket]
        self.sockets.add(socket)
        return self.latch.open_connection(), others

    def set_input(
        self, message: InputMessage, received_unix_s: float | None = None, connection: int | None = None
    ) -> None:
        """Keep the latest input (each tick uses whatever came last); store it in the input stream.

        received_unix_s: the server's wall-clock receive time, UTC seconds since the epoch [s].
        connection: the socket's number (``open_connection``); None: the active one. Each connection
        numbers its messages from its own start (a reloaded page counts from 1 again), so only a
        message older than the last one of the same connection is ignored; a connection that was
        taken over is ignored altogether.
        """
        connection = self.latch.active_connection if connection is None else connection
        if not self.latch.receives(connection):
            return
        self.recorder.record_message(
            message, time.time() if received_unix_s is None else received_unix_s, connection
        )
        self.latch.latch(message, connection)

    def received_hz(self) -> float:
        """Input messages received in the last second [1/s]."""
        return self.latch.received_hz()

    def record_wheel_poll(self, sample: Any, wheel: Any, polls: int) -> None:
        """Store a server-host wheel's poll in the input stream (``TrialRecorder.record_wheel_poll``)."""
        self.recorder.record_wheel_poll(sample, wheel, polls)

    def _current_input(self) -> tuple[HumanInput, bool, float]:
        return self.latch.current()

    def set_health(self, message) -> None:
        """Keep the page's latest health report, with when it arrived (monotonic)."""
        self.page_health = {**message.model_dump(exclude={"type"}), "received_s": time.monotonic()}

    # --- instruction screens (app.live.instructions) --------------------------------------
    async def instructions_continued(self) -> None:
        """The participant pressed Continue on the due screen (stored): the next screen or trial."""
        if self.phase == "instructions":
            self._settle(await asyncio.to_thread(self._between_trials))
            await self._broadcast()

    # --- plan ---------------------------------------------------------------------------
    @property
    def item(self) -> dict | None:
        """The plan item this session is at, or None when the plan is done."""
        items = self.plan["trials"]
        return items[self.position] if self.position < len(items) else None

    def start_refusal(self) -> str | None:
        """Why a start cannot be stored now (the database takes no writes, or its disk is nearly
        full), or None."""
        fault = self.store.fault()
        if fault is not None:
            return f"{_unrecordable(fault)}; tell the experimenter"
        free = self.store.free_bytes()
        if free is not None and free < self.options.min_free_bytes:
            return (
                f"the database's disk has {free / 2**20:.1f} MiB free, less than the "
                f"{self.options.min_free_bytes / 2**20:.0f} MiB a race needs"
            )
        return None

    def request_start(self) -> bool:
        """Start the next trial's countdown, if the session is ready; True if it started.

        Decided at once, on the event loop: a second start before the first one runs finds the
        session in its countdown and changes nothing.
        """
        if self.shared is not None:
            return self.shared.press_start(self)
        if self.phase != "ready" or self.item is None or self.wheel_error is not None:
            return False
        if self.start_refusal() is not None:
            return False
        if self._task is not None and not self._task.done():
            return False
        self._abort.clear()
        self.recorder.begin_countdown(lambda: setattr(self, "phase", "countdown"))
        loop = asyncio.get_running_loop()
        self._building = loop.run_in_executor(
            self.build_executor or self.executor, self._make_trial, self.item
        )
        self._task = loop.create_task(self._run_trial())
        return True

    @property
    def workshop(self) -> Workshop:
        """The session's controller builder (its candidate library and trackers), made on first use."""
        if self._workshop is None:
            self._workshop = Workshop(self.settings)
        return self._workshop

    def prepare(self) -> None:
        """Build the workshop and the ego's tracker ahead of the first start (in a worker thread)."""
        self.workshop.tracker("ego")

    def _make_trial(self, item: dict) -> Race:
        """The plan item's race with the ego's tracker built (in a worker thread, ~20-70 ms): a
        ``Trial`` against the participant, or a ``ChasedRace`` when the item's ``race`` names
        simulated chasers besides them ('human+level1')."""
        ego = self.workshop.ego(item["controller"])
        race = item.get("race", HUMAN)
        if race == HUMAN:
            return Trial(self.settings, ego=ego, opponent=self.human, seed=item["seed"])
        specs = parse_live_race(race)
        chasers = self.workshop.live_chasers(specs, [self.human])
        own = [spec.kind for spec in specs].index(HUMAN)
        return ChasedRace(self.settings, ego=ego, chasers=chasers, own=own, seed=item["seed"])

    async def _built_trial(self, item: dict) -> Race:
        """The trial built since the start was asked for (during the countdown), or built now."""
        building, self._building = self._building, None
        if building is None:
            building = asyncio.get_running_loop().run_in_executor(self.executor, self._make_trial, item)
        return await building

    async def close_sockets(self, reason: str, code: int = CLOSE_REFUSED) -> None:
        """Close every socket of this participant with ``code`` and ``reason`` (the page shows it)."""
        sockets, self.sockets = list(self.sockets), set()
        self.abort(reason)
        for socket in sockets:
            with contextlib.suppress(Exception):
                await asyncio.wait_for(socket.close(code=code, reason=reason[:120]), timeout=1.0)

    def abort(self, reason: str) -> None:
        """Stop the current countdown or race; the trial is stored as aborted (a shared race's
        for everyone in it)."""
        if self.shared is not None:
            self.shared.abort(reason)
            return
        if self.phase in ("countdown", "running") and not self._abort.is_set():  # the first reason stays
            self._abort.set()
            self.abort_reason = reason

    def connection_lost(self, reason: str, *, server_stopping: bool = False) -> None:
        """The participant's last page connection closed: its countdown or race is aborted; in a
        shared race (unless the server stops) the others race on and this member is marked dropped."""
        if self.shared is not None and not server_stopping:
            self.shared.leave(self)
        else:
            self.abort(reason)

    async def wait(self) -> None:
        """Until the current trial task ends."""
        if self.shared is not None:
            await self.shared.wait()
        if self._task is not None:
            with contextlib.suppress(asyncio.CancelledError):
                await self._task

    # --- the loop -----------------------------------------------------------------------
    async def _run_trial(self) -> None:
        item = self.item
        dt = self.settings.trial.dt
        try:
            self.phase, self.outcome, self.last_abort, self.motion = "countdown", None, None, None
            deadline = self.clock.now()
            self.countdown_left = self.options.countdown_s
            waited = 0.0  # after the countdown, for live input [s]
            while self.countdown_left > 1e-9 or self._current_input()[1]:
                self._check_store()
                if self.countdown_left <= 1e-9:  # the race starts once input arrives
                    waited += dt
                    if waited > self.options.start_input_wait_s:
                        self.abort(NO_INPUT_REASON)
                await self._broadcast()
                deadline += dt
                await self.clock.sleep_until(deadline)
                self.countdown_left = max(0.0, self.countdown_left - dt)
                if self._abort.is_set():
                    self.phase, self.last_abort = "ready", self.abort_reason
                    await self._broadcast()
                    return
            assert item is not None  # request_start checked it
            await self._race(item, dt)
        except (StoreFault, StoreBusy, TrialRunning) as error:  # the trial's row could not be written
            log.error("session %s: the trial could not be stored: %s", self.participant_id, error)
            self.phase, self.trial, self.motion = "ready", None, None
            self.last_abort = f"the race could not be stored ({error})"[:280]
            await self._broadcast()
        except Exception:  # a bug must not kill the server: store what we have, log it
            log.exception("session %s: trial failed", self.participant_id)
            self.recorder.abort("server error")
            self.phase, self.trial, self.motion = "ready", None, None
            self.last_abort = "a server error stopped the race"
            await self._broadcast()

    def _check_store(self) -> None:
        """Stop the countdown or race at once when the database takes no more writes."""
        fault = self.store.fault()
        if fault is not None:
            self.abort(f"{_unrecordable(fault)}; the experimenter is told")

    async def _race(self, item: dict, dt: float) -> None:
        trial = await self._built_trial(item)  # built off the loop during the countdown
        await asyncio.to_thread(
            self.recorder.start,
            plan_index=item["index"],
            practice=item["practice"],
            controller=item["controller"],
            opponent_kind=item.get("race", HUMAN),
            seed=item["seed"],
            settings=self.settings.to_dict(),
            code_version=self.code_version,
            input_source=self.input_source,
            chasers=_chaser_rows(trial, self.participant_id),
            wait_s=TRIAL_ROW_WAIT_S,
        )
        self.trial, self.last_decision, self.lateness = trial, None, []
        self.recorder.enter_race(lambda: setattr(self, "phase", "running"))
        await self._broadcast()
        rules = self.options.rules
        self.quality = quality = TrialQuality(rules.late_tick_ms / 1000.0)
        deadline, spread = self.clock.now() + dt, True  # the first step at a free phase (step_timer)
        while not trial.finished:
            tick = None
            async for late, tick in self._ticks(deadline, dt, trial, spread=spread):  # ends after a None tick
                if tick is None:
                    continue
                self.lateness.append(late)
                quality.count(
                    stale=tick.stale, late_s=late, connection=tick.connection, page=self.page_health
                )
                if tick.record is None:  # a sub-stepped trial: its sub-steps run on the loop
                    tick.record = await self._substeps(trial, dt)
                else:
                    self.motion = _motion(tick.started, dt, tick.before, _robots_after(tick.record))
                self._store_step(tick, late)
                self._check_store()
                await self._broadcast()
            if tick is not None:
                continue  # the steps ran to the outcome
            # paused or aborted when a tick was due: nothing moved
            if self._abort.is_set():
                self.recorder.abort(self.abort_reason)
                self.phase, self.trial, self.motion = "ready", None, None
                self.last_abort = self.abort_reason
                await self._broadcast()
                return
            self.motion = None  # the robots stand where the last step ended
            await self._broadcast()  # the page shows "Paused by the experimenter"
            while self.paused and not self._abort.is_set():
                await asyncio.sleep(0.05)
            deadline, spread = self.clock.now(), False  # the next tick at once, then every dt
        result = trial.result()
        health, invalid = quality.judged(result.steps, rules)
        outcomes = trial.chaser_outcomes() if isinstance(trial, ChasedRace) else []
        self.recorder.finish(result, self.lateness, health, invalid, chasers=outcomes)
        if invalid is not None:  # raced, but not a result: repeated like an aborted trial
            log.warning("session %s: trial %s invalid: %s", self.participant_id, self.trial_id, invalid)
            self.phase, self.trial, self.motion, self.last_abort = "ready", None, None, invalid
            await self._broadcast()
            return
        self.phase, self.outcome, self.motion = "finished", result.outcome, None
        await self._broadcast()
        await self.clock.sleep_until(self.clock.now() + self.options.result_s)
        self.position += 1
        self.trial = None  # 'ready' shows the coming trial's start, not the last one's end
        self.store.update_participant(self.participant_id, plan_position=self.position)
        self._settle(await asyncio.to_thread(self._between_trials))
        await self._broadcast()

    def _between_trials(self) -> str:
        """The phase between two races: 'questionnaire' while one is due (about what just ended),
        then 'instructions' while a screen of the protocol is due (``app.live.instructions``),
        then 'ready' or 'done'."""
        gate = self.questionnaires
        try:
            if gate is not None and gate.due(self.participant_id, self.plan, self.position) is not None:
                return "questionnaire"
        except StoreFault as fault:  # unknown what is answered: held (no race starts under a fault anyway)
            log.warning(
                "session %s: cannot read the answers (%s): questionnaire held", self.participant_id, fault
            )
            return "questionnaire"
        self.screen = self.screen_due(self.position) if self.screen_due is not None else None
        if self.screen is not None:
            return "instructions"
        return "ready" if self.item is not None else "done"

    def between_trials(self) -> str:
        """The phase between two races (``_between_trials``; it reads the store: off the loop)."""
        return self._between_trials()

    def settle(self, phase: str) -> None:
        """Enter ``phase`` (between races); 'done' is stored."""
        self._settle(phase)

    def _settle(self, phase: str) -> None:
        self.phase = phase
        if phase == "done":
            self.store.update_participant(self.participant_id, status="done")

    async def questionnaire_answered(self) -> None:
        """After a stored answer (or a page that found none due): on to the next race (or the end)
        once no questionnaire is due."""
        if self.phase != "questionnaire":
            return
        phase = await asyncio.to_thread(self._between_trials)
        if phase != "questionnaire":
            self._settle(phase)
            await self._broadcast()

    def _ticks(
        self, deadline: float, dt: float, trial: Race, *, spread: bool = False
    ) -> AsyncIterator[tuple[float, _Tick | None]]:
        """``(how late it began [s], tick)`` of the ticks at ``deadline`` and every ``dt`` [s] after,
        until the outcome or a tick that found the session paused or aborted (None). A whole step
        runs at its deadline on the clock's step thread (off the loop, see ``app.live.clock``);
        for a sub-stepped trial the tick only reads the input and ``_substeps`` moves the robots."""
        step = trial.substeps == 1

        def more(tick: _Tick | None) -> bool:
            return tick is not None and not trial.finished

        return self.clock.ticks(
            deadline,
            dt,
            lambda: self._tick(trial, step=step),
            more,
            self.executor,
            spread=spread,
            goes_stale_at=self.latch.goes_stale_at,
        )

    def _tick(self, trial: Race, *, step: bool) -> _Tick | None:
        """Read the latest input and (``step``) move the robots by one step; None when paused or
        aborted. Runs on the step thread or the loop: it only reads what the loop writes."""
        if self.paused or self._abort.is_set():
            return None
        latched, inputs, stale, age = self.latch.read()
        tick = _Tick(inputs, stale, age, time.time(), self.clock.now(), _robots(trial))
        if latched is not None:  # a page's message (a wheel's polls are no messages)
            tick.seq, tick.connection = latched.seq, latched.connection
        self.human.set_input(inputs)
        if step:
            tick.record = trial.step()
        return tick

    async def _substeps(self, trial: Race, dt: float) -> StepRecord:
        """One step whose human robot moves by dt / N at each sub-step's own time, with the input
        of that moment; the page gets each sub-step's arcs as a motion message."""
        assert isinstance(trial, Trial)  # a chased race moves its robots by whole steps
        n = trial.substeps
        await asyncio.get_running_loop().run_in_executor(self.executor, trial.begin_step)
        sub_deadline = started = self.clock.now()
        for i in range(n):
            if i > 0:
                sub_deadline = started + i * dt / n
                await self.clock.sleep_until(sub_deadline)
                self.human.set_input(self._current_input()[0])
            before = (trial.ego, trial.opponent)
            complete = trial.substep()
            self.motion = _motion(
                max(sub_deadline, self.clock.now()), dt / n, before, (trial.ego, trial.opponent)
            )
            if complete:
                break
            await self._send_motion()
        return trial.end_step()

    async def _send_motion(self) -> None:
        if self.on_motion is not None:
            self.on_motion(self)
        if not self.sockets or self.motion is None:
            return
        text = MotionMessage(motion=_motion_view(self.motion)).model_dump_json()
        await self._send_all(text)

    def _store_step(self, tick: _Tick, late: float) -> None:
        record = tick.record
        assert record is not None  # a tick is stored once its step ran
        decision = self.recorder.step(
            record,
            {
                "steering": tick.inputs.steering,
                "throttle": tick.inputs.throttle,
                "brake": tick.inputs.brake,
                "input_seq": tick.seq if self.wheel is None else self.input.seq,
                "input_connection": tick.connection,
                "input_age_s": min(tick.age, 1e6),
                "input_stale": tick.stale,
                "lateness_s": late,
                "wall_unix_s": tick.read_unix_s,
                "substep_inputs": _substep_inputs(record),
                **_chaser_columns(record, tick.inputs, tick.stale),
            },
        )
        if decision is not None:
            self.last_decision = decision

    # --- what the page sees -------------------------------------------------------------
    def state(self) -> StateMessage:
        """The state message of this moment."""
        trial, d, shared = self.trial, self.last_decision, self.shared
        s = self.settings
        item = self.item
        chasers: list[ChaserView] = []
        own = 0
        if trial is not None:
            ego, opp, t = trial.ego, trial.opponent, trial.time_s
            if isinstance(trial, ChasedRace):
                own = shared.slot(self) if shared is not None else trial.own
                chasers, opp = _chaser_views(trial.chasers, trial.kinds, trial.passed), trial.chasers[own]
        else:  # the coming race's start
            if shared is not None:
                kinds, seed = list(shared.kinds), shared.seed
                own = shared.slot(self)
            else:  # a plan's names are checked
                kinds, seed = (
                    (item.get("race", HUMAN) if item else HUMAN).split("+"),
                    item["seed"] if item else 0,
                )
                own = kinds.index(HUMAN)
            ego, placed = initial_layout(s, seed, len(kinds))
            opp, t = placed[own], 0.0
            if len(kinds) > 1:
                chasers = _chaser_views(placed, kinds, (False,) * len(kinds))
            else:
                own = 0
        empty: list[list[float]] = []
        items = self.plan["trials"]
        motion = self.motion if self.phase == "running" and self.motion is not None else None
        # Our own values, of the declared types: built without validation (model_construct),
        # 40 sessions' ticks made validating them a share of the event loop's time.
        return StateMessage.model_construct(
            phase=self.phase,
            t=t,
            time_left=max(0.0, s.trial.duration_s - t),
            gap=finite_or_zero(ego.x - opp.x),
            ego=RobotView.model_construct(x=ego.x, y=ego.y, theta=ego.theta, v=ego.v),
            opponent=RobotView.model_construct(x=opp.x, y=opp.y, theta=opp.theta, v=opp.v),
            best=d.best.points().tolist() if d else empty,
            fail_safe=d.fail_safe.points().tolist() if d else empty,
            mixed=d.mixed.points().tolist() if d else empty,
            belief=d.belief.tolist() if d else [1 / 3] * 3,
            potential=d.potential if d else 0.0,
            outcome=self.outcome,
            countdown=self.countdown_left if self.phase == "countdown" else 0.0,
            trial=1 if shared is not None else min(self.position + 1, len(items)),
            trials=1 if shared is not None else len(items),
            practice=bool(item["practice"]) if item and shared is None else False,
            input_stale=self._current_input()[1],
            last_seq=self.input.seq,
            motion=_motion_view(motion) if motion is not None else _standing_view(ego, opp, chasers),
            paused=self.paused,
            aborted=(shared.note if shared is not None else self.last_abort)
            if self.phase == "ready"
            else None,
            screen=self.screen.key if self.phase == "instructions" and self.screen else None,
            wall_contact=self._wall_contact(own),
            chasers=chasers,
            own_chaser=own,
            shared=shared is not None,
            waiting_for=shared.waiting_for(self) if shared is not None else 0,
        )

    def _wall_contact(self, own: int) -> int:
        """The wall the participant's robot touches in the step being played (0 outside a race)."""
        trial = self.trial
        if trial is None or self.phase != "running":
            return 0
        if self.shared is not None:
            contacts = self.shared.contacts
            return contacts[own] if own < len(contacts) else 0
        return trial.opponent_contact

    async def broadcast(self) -> None:
        """Send this moment's state to the listeners and every socket of the participant."""
        await self._broadcast()

    async def _broadcast(self) -> None:
        state = self.state()  # built once per change, for the listeners and every socket
        if self.on_change is not None:
            self.on_change(self, state)
        if not self.sockets:
            return
        await self._send_all(self.participant_state(state).model_dump_json())

    def participant_state(self, state: StateMessage) -> StateMessage:
        """``state`` without the layers the participant may not see (the robot's plan, the belief)."""
        hidden: dict[str, Any] = {}
        if "plans" not in self.view_layers:
            hidden.update(best=[], fail_safe=[], mixed=[])
        if "belief" not in self.view_layers:
            hidden.update(belief=[1 / 3] * 3, potential=0.0)
        return state.model_copy(update=hidden) if hidden else state

    async def _send_all(self, text: str) -> None:
        for socket in list(self.sockets):
            try:
                await asyncio.wait_for(socket.send_text(text), timeout=0.5)
            except Exception:  # a dead or slow socket is dropped; the race goes on
                self.sockets.discard(socket)


def _unrecordable(fault: StoreFault) -> str:
    """What the participant is told of a storage fault: its kind (the experimenter sees the details)."""
    return f"the race cannot be recorded: {FAULT_KINDS.get(fault.kind, fault)}"


def _substep_inputs(record: StepRecord) -> list[list[float]] | None:
    """[steering, throttle, brake] of each sub-step of ``record``, None when it had one."""
    if not record.opponent_substeps:
        return None
    return [[a.inputs.steering, a.inputs.throttle, a.inputs.brake] for a in record.opponent_substeps]


def _robots(trial: Race) -> tuple[RobotState, ...]:
    """The ego, the participant's robot and (a chased race) every chaser, now."""
    if isinstance(trial, ChasedRace):
        return (trial.ego, trial.opponent, *trial.chasers)
    return (trial.ego, trial.opponent)


def _robots_after(record: StepRecord) -> tuple[RobotState, ...]:
    """``_robots`` after the step of ``record``."""
    if isinstance(record, ChasedStepRecord) and record.race is not None:
        return (record.ego, record.opponent, *record.race.chasers)
    return (record.ego, record.opponent)


def _chaser_columns(record: StepRecord, inputs: HumanInput, stale: bool) -> dict[str, Any]:
    """The tick's ``chasers`` column in a chased race (every chaser's state, the participant's
    input beside theirs), else nothing."""
    if isinstance(record, ChasedStepRecord) and record.race is not None:
        return {"chasers": chaser_states(record.race, {record.own: (inputs, stale)})}
    return {}


def _chaser_rows(trial: Race, participant_id: str) -> list[dict]:
    """The ``trial_chasers`` rows a chased race starts with (kind, who drives), else none."""
    if not isinstance(trial, ChasedRace):
        return []
    return [
        {"kind": kind, "participant_id": participant_id if kind == HUMAN else None} for kind in trial.kinds
    ]


def _chaser_views(
    chasers: tuple[RobotState, ...], kinds: tuple[str, ...] | list[str], passed: tuple[bool, ...]
) -> list[ChaserView]:
    return [
        ChaserView.model_construct(x=c.x, y=c.y, theta=c.theta, v=c.v, kind=kind, passed=gone)
        for c, kind, gone in zip(chasers, kinds, passed, strict=True)
    ]


def _motion(
    t0: float, duration: float, before: tuple[RobotState, ...], after: tuple[RobotState, ...]
) -> RaceMotion:
    """The robots' arcs from ``before`` with the (v, w) that took them to ``after`` (``_robots``'
    order: the ego, the participant's robot, then every chaser of a chased race)."""
    segments = tuple(Segment(b.x, b.y, b.theta, a.v, a.w) for b, a in zip(before, after, strict=True))
    return RaceMotion(t0, duration, segments[0], segments[1], segments[2:])


def _segment_view(s: Segment) -> SegmentView:
    return SegmentView(x=s.x, y=s.y, theta=s.theta, v=s.v, w=s.w)


def _motion_view(motion: RaceMotion) -> MotionView:
    return MotionView(
        duration=motion.duration_s,
        ego=_segment_view(motion.ego),
        opponent=_segment_view(motion.opponent),
        chasers=[_segment_view(c) for c in motion.chasers],
    )


def _standing_view(ego: RobotState, opponent: RobotState, chasers: list[ChaserView]) -> MotionView:
    def seg(s: RobotState | ChaserView) -> SegmentView:
        return SegmentView(x=s.x, y=s.y, theta=s.theta, v=0.0, w=0.0)

    return MotionView(duration=0.0, ego=seg(ego), opponent=seg(opponent), chasers=[seg(c) for c in chasers])
