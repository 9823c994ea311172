"""Every store call of a participant's trials: the trial's row (with its chasers' rows in a race
against several), the countdown's input stream (held until the row has its id), the race's inputs,
its steps and decisions, and its result (each chaser's outcome too) or abort.

The input stream's rows come from the socket's and the wheel's threads and the start of a race;
one lock keeps them in order and none lost while the countdown's rows go to the store and the
race begins (``enter_race``).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Mapping
from typing import Any

from app.live.lateness import lateness_percentiles
from app.race.telemetry import decision_row, tick_row
from app.race.trial import StepRecord, TrialResult
from app.storage.store import Store

RECORDED_PHASES = ("countdown", "running")
"""Phases whose inputs are stored."""


class TrialRecorder:
    """The store calls of one participant's trials. store: the ``Store``; phase_of: the session's
    phase now (inputs are stored in a countdown and a race only)."""

    def __init__(self, store: Store, participant_id: str, phase_of: Callable[[], str]):
        self.store = store
        self.participant_id = participant_id
        self.phase_of = phase_of
        self.trial_id: int | None = None
        self._lock = threading.Lock()
        self._countdown_rows: list[dict] = []
        self._last_wheel_reading: tuple | None = None

    # --- the input stream ---------------------------------------------------------------
    def begin_countdown(self, enter: Callable[[], None]) -> None:
        """A countdown begins (``enter`` sets the phase, under the stream's lock): nothing held yet."""
        with self._lock:
            enter()
            self._countdown_rows, self._last_wheel_reading, self.trial_id = [], None, None

    def record_message(self, message: Any, received_unix_s: float, connection: int | None) -> None:
        """Store an input message of a countdown or race (the countdown's once the trial has an id).

        received_unix_s: the server's wall-clock receive time, UTC seconds since the epoch [s]."""
        self._record(
            connection=connection,
            seq=message.seq,
            t_client=message.t_client,
            received_unix_s=received_unix_s,
            steering=message.steering,
            throttle=message.throttle,
            brake=message.brake,
            raw=message.raw_values(),
        )

    def record_wheel_poll(self, sample: Any, wheel: Any, polls: int) -> None:
        """Store a server-host wheel's poll when it changed something (called on the wheel's thread
        after each poll): seq the poll's number, t_client the server's monotonic clock at the poll
        [ms], raw the device's axes and buttons before the profile. The first poll of each
        countdown is stored, then every poll that differs from the last stored one."""
        if self.phase_of() not in RECORDED_PHASES:
            return
        raw = {"axes": list(wheel.raw_axes), "buttons": [float(b) for b in getattr(wheel, "buttons", ())]}
        reading = (sample.inputs, raw["axes"], raw["buttons"], sample.connected)
        if reading == self._last_wheel_reading:
            return
        self._last_wheel_reading = reading
        self._record(
            connection=None,
            seq=polls,
            t_client=sample.polled_s * 1000.0,
            received_unix_s=time.time(),
            steering=sample.inputs.steering,
            throttle=sample.inputs.throttle,
            brake=sample.inputs.brake,
            raw=raw,
        )

    def _record(self, **row: Any) -> None:
        with self._lock:  # the socket's and the wheel's threads, and the start of a race
            phase = self.phase_of()
            if phase not in RECORDED_PHASES:
                return
            row.update(participant_id=self.participant_id, phase=phase)
            if phase == "running" and self.trial_id is not None:
                self.store.add_input(self.trial_id, **row)
            else:
                self._countdown_rows.append(row)

    # --- the trial ----------------------------------------------------------------------
    def _id(self) -> int:
        if self.trial_id is None:  # a bug: the race's rows come after its trial row
            raise RuntimeError("the trial has no stored row yet")
        return self.trial_id

    def start(self, *, wait_s: float, **trial: Any) -> int:
        """Store the trial's row (status 'running'; ``Store.start_trial``'s fields) within
        ``wait_s`` [s]; its id. StoreBusy / StoreFault / TrialRunning when it cannot be stored."""
        self.trial_id = self.store.start_trial(participant_id=self.participant_id, wait_s=wait_s, **trial)
        return self.trial_id

    def enter_race(self, enter: Callable[[], None]) -> None:
        """Hand the countdown's inputs to the store and enter the race (``enter`` sets the phase),
        with no input in between lost."""
        with self._lock:
            rows, self._countdown_rows = self._countdown_rows, []
            if rows:
                self.store.add_inputs(self._id(), rows)
            enter()

    def step(self, record: StepRecord, row: Mapping[str, Any]) -> Any:
        """Store a step (its tick row: ``tick_row`` of ``record`` and the input columns in ``row``)
        and the ego's decision of it, if it decided; that decision, or None."""
        self.store.add_ticks(self._id(), [{**tick_row(record), **row}])
        decision = record.ego_action.decision
        if decision is not None:
            self.store.add_decisions(self._id(), [decision_row(decision)])
        return decision

    def finish(
        self,
        result: TrialResult,
        lateness_s: list[float],
        input_health: Mapping[str, Any],
        invalid_reason: str | None,
        chasers: list[dict] | None = None,
    ) -> None:
        """Store the result with the ticks' lateness [s] and the input health; 'invalid' with its
        reason when the trial does not count; ``chasers``: each chaser's outcome of a race against
        several (``ChasedRace.chaser_outcomes``)."""
        self.store.finish_trial(
            self._id(),
            outcome=result.outcome,
            time_s=result.time_s,
            final_gap=result.final_gap,
            lateness=lateness_percentiles(lateness_s),
            input_health=dict(input_health),
            mpc=result.mpc,
            invalid_reason=invalid_reason,
            wall_contact_ticks=result.wall_contact_steps,
            chasers=chasers or (),
        )

    def abort(self, reason: str) -> None:
        """Mark the trial 'aborted' with ``reason`` (its telemetry so far is written first)."""
        if self.trial_id is not None:
            self.store.abort_trial(self.trial_id, reason)
