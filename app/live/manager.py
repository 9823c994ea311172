"""All live sessions of the server, one per participant: made on first use at the participant's
plan position, with the worker pools their trials run and are built on, and the server-host
wheel of a participant who drives one."""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from app.live.clock import Clock
from app.live.instructions import Screen, due_screen
from app.live.protocol import StateMessage
from app.live.sessions import Session, SessionOptions
from app.live.shared_race import SharedRace
from app.race.players import parse_controller, parse_live_race
from app.storage.store import Store
from controllers.config import Settings

log = logging.getLogger(__name__)


class SessionManager:
    """All live sessions of the server, one per participant."""

    def __init__(
        self,
        *,
        store: Store,
        settings: Settings,
        clock_factory: Callable[[], Clock],
        options: SessionOptions,
        code_version: str,
        wheel_factory: Callable[[str], Any] | None = None,
        view_layers: frozenset = frozenset(),
        questionnaires: Any = None,
        protocols: Any = None,
    ):
        self.store = store
        self.settings = settings
        self.clock_factory = clock_factory
        self.options = options
        self.code_version = code_version
        self.wheel_factory = wheel_factory
        self.view_layers = view_layers
        self.questionnaires = questionnaires
        """The QuestionnaireGate (``app.live.questionnaires``) the sessions ask between races, or None."""
        """Server-wide default of what participants see; a participant's plan may set its own ('view')."""
        self.protocols = protocols
        """The store's protocol versions (``app.study.versions.ProtocolLibrary``), None: no screens."""
        self.sessions: dict[str, Session] = {}
        self.executor = ThreadPoolExecutor(max_workers=4, thread_name_prefix="race")
        self.build_executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="build")
        """Builds trials one at a time (bounded): starts never crowd the steps' pool."""
        self.listeners: list[Callable[[Session, StateMessage], None]] = []
        """Called with the session and its new state at every change (the live view draws it)."""
        self.motion_listeners: list[Callable[[Session], None]] = []
        """Called with the session when its arcs change between two states (each sub-step)."""
        self.races: dict[int, SharedRace] = {}
        """The shared races not yet closed, by id."""
        self._next_race = 1

    def create_race(self, participants: list[dict], race: str, *, controller: str, seed: int) -> SharedRace:
        """A shared race of ``participants`` (their rows, in the order of the race's 'human' places)
        in ``race`` ('human+human+level1'); ValueError naming the problem (a bad race or controller,
        a participant named twice, one who races or is in another shared race now)."""
        specs = parse_live_race(race, humans=len(participants))
        parse_controller(controller)
        ids = [p["id"] for p in participants]
        if len(set(ids)) != len(ids):
            raise ValueError(f"a participant may take one place only: {', '.join(ids)}")
        if len(ids) < 2:
            raise ValueError("a shared race needs at least two participants")
        if self.settings.trial.human_substeps != 1:
            raise ValueError(
                "a shared race moves the participants' robots once a step, and this server runs "
                f"trial.human_substeps = {self.settings.trial.human_substeps}"
            )
        members = [self.session(p) for p in participants]
        for member in members:
            if member.shared is not None:
                raise ValueError(f"{member.participant_id} is in shared race {member.shared.id} already")
            if member.phase in ("countdown", "running", "finished"):
                raise ValueError(f"{member.participant_id} is racing now ({member.phase})")
        shared = SharedRace(
            self._next_race,
            race,
            specs,
            members,
            controller=controller,
            seed=seed,
            on_closed=self._race_closed,
        )
        self._next_race += 1
        self.races[shared.id] = shared
        shared.join()
        return shared

    def _race_closed(self, shared: SharedRace) -> None:
        self.races.pop(shared.id, None)

    def session(self, participant: dict) -> Session:
        """The live session of ``participant``, created at its plan position on first use."""
        pid = participant["id"]
        if pid not in self.sessions:
            source = participant.get("input_source") or "browser"
            self.sessions[pid] = Session(
                participant_id=pid,
                plan=participant["plan"],
                position=int(participant.get("plan_position") or 0),
                settings=self.settings,
                clock=self.clock_factory(),
                options=self.options,
                store=self.store,
                executor=self.executor,
                build_executor=self.build_executor,
                code_version=self.code_version,
                input_source=source,
                on_change=self._changed,
                on_motion=self._moved,
                view_layers=frozenset(participant["plan"].get("view", self.view_layers)),
                questionnaires=self.questionnaires,
                screen_due=self._screens_of(participant),
            )
            session = self.sessions[pid]
            session.last_abort = restart_note(self.store.last_trial(pid), session.position)
            self.connect_wheel(session)
            # build ahead, one session at a time, off the loop: the first start is then instant
            with contextlib.suppress(RuntimeError):  # no running loop: built at the first start
                asyncio.get_running_loop().run_in_executor(self.build_executor, session.prepare)
            self._changed(session, session.state())  # the views show the coming start at once
        return self.sessions[pid]

    def _screens_of(self, participant: dict) -> Callable[[int], Screen | None] | None:
        """The participant's due instruction screen by plan position, None without a protocol."""
        plan = participant["plan"]
        protocol = self.protocols.get(plan.get("protocol_version")) if self.protocols is not None else None
        if protocol is None:
            return None
        pid = participant["id"]

        def due(position: int) -> Screen | None:
            continued = {v["screen"] for v in self.store.instruction_views(pid) if v["continued_at"]}
            return due_screen(plan, protocol, position, continued)

        return due

    def connect_wheel(self, session: Session) -> bool:
        """Open the session's server-host wheel if it has none yet; False (and ``wheel_error`` set,
        for the page) when it cannot be opened, e.g. no wheel is plugged in."""
        if session.wheel is not None or session.input_source == "browser" or self.wheel_factory is None:
            return True
        try:
            session.wheel = self.wheel_factory(session.input_source)
            session.wheel.on_poll = session.record_wheel_poll  # its readings join the input stream
        except Exception as error:  # no wheel, a bad profile: told to the page, the server goes on
            session.wheel_error = f"the wheel on the experimenter's computer cannot be used: {error}"[:280]
            log.warning("session %s: %s", session.participant_id, session.wheel_error)
            return False
        session.wheel_error = None
        return True

    async def disconnect(self, participant_id: str, reason: str, *, forget: bool = False) -> None:
        """Close the participant's sockets with ``reason`` (their trial is aborted); ``forget``: drop
        the session too (the participant was deleted)."""
        session = self.sessions.get(participant_id)
        if session is not None:
            await session.close_sockets(reason)
        if forget:
            self.forget(participant_id)

    def _moved(self, session: Session) -> None:
        for listener in list(self.motion_listeners):
            listener(session)

    def _changed(self, session: Session, state: StateMessage) -> None:
        for listener in list(self.listeners):
            listener(session, state)

    def forget(self, participant_id: str) -> None:
        """Drop a session (its participant was deleted)."""
        session = self.sessions.pop(participant_id, None)
        if session is not None:
            session.abort("participant deleted")
            if session.wheel is not None:
                session.wheel.stop()

    async def close(self) -> None:
        """Abort every running trial and stop the worker threads."""
        for shared in list(self.races.values()):
            shared.abort(SERVER_STOPPED)
            await shared.wait()
        for session in self.sessions.values():
            session.abort(SERVER_STOPPED)
        for session in list(self.sessions.values()):
            await session.wait()
            if session.wheel is not None:
                session.wheel.stop()
        self.executor.shutdown(wait=False)
        self.build_executor.shutdown(wait=False)


SERVER_STOPPED = "server stopped"
"""Abort reason of a trial the server's stop ended (its sockets closed with 1012)."""
UNFINISHED_PREFIX = "unfinished when the store was opened"
"""How ``Store`` marks a trial left running by a process that ended without stopping."""


def restart_note(last: dict | None, position: int) -> str | None:
    """Why the participant's next trial repeats one, when the server stopped or died during it:
    their newest trial, aborted for that reason, at the plan position they resume at; else None."""
    if last is None or last.get("status") != "aborted" or last.get("plan_index") != position:
        return None
    reason = last.get("abort_reason") or ""
    if reason == SERVER_STOPPED:
        return "the race server was stopped during it"
    if reason.startswith(UNFINISHED_PREFIX):
        return "the race server ended unexpectedly during it"
    return None
