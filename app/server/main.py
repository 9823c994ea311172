"""The FastAPI app factory: store, sessions and routers wired from one ``ServerSettings``."""

from __future__ import annotations

import gc
import logging
import sqlite3
import sys
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from fastapi.staticfiles import StaticFiles

from app.live.clock import RealClock, SimulatedClock
from app.live.manager import SessionManager
from app.live.protocol import MAX_FRAME_BYTES
from app.live.questionnaires import QuestionnaireGate
from app.live.sessions import SessionOptions
from app.questionnaires.spec import load_questionnaires
from app.race.exclusion import ExclusionRules
from app.server import errors
from app.server.config import ServerSettings
from app.server.consent import load_consent, placeholder_warning
from app.server.dashboard_services import DashboardServices
from app.server.routers import (
    dashboard,
    dashboard_pages,
    dashboard_push,
    export,
    health,
    pages,
    participant,
    participants,
    questionnaire,
    races,
    server_api,
    sessions,
    studies,
    trials,
    view_proxy,
    viser_client,
    ws,
)
from app.server.security import Guard, redact_tokens
from app.server.state import AppState
from app.storage.store import Store
from app.storage.study_sink import current_code_version
from app.storage.writer import StoreBusy, StoreFault, fault_kind, is_lock_error
from app.study.protocol import canonical_text, load_protocol, rules_in_force
from app.study.versions import ProtocolLibrary
from controllers import mpc_compiled
from controllers.config import Settings

log = logging.getLogger(__name__)
STATIC = Path(__file__).resolve().parents[2] / "static"


FULL_COLLECTION_EVERY = 1000
"""Young-generation collections between two full ones (Python's default: 10)."""


UVICORN_OPTIONS = {
    "ws": "websockets-sansio",
    "ws_per_message_deflate": False,
    "ws_max_size": MAX_FRAME_BYTES,
}
"""How uvicorn serves the app: no per-message compression on the sockets (a 60 Hz input message
is ~150 bytes; inflating each cost ~3 % of the server's GIL time at 40 sessions, for nothing), and
no frame above ``MAX_FRAME_BYTES`` (the websockets protocol refuses it from its header with close
1009, before reading its payload; uvicorn's default is 16 MiB). The ``websockets-sansio``
implementation, uvicorn's supported one (its legacy ``websockets`` one is deprecated): what it
changes under a participant's client that reconnects to send 15 MiB frames is measured in
``app/bench/README.md``."""


def tune_garbage_collector() -> None:
    """Keep the cyclic garbage collector from stopping the server for long.

    A full collection scans every tracked object while holding the GIL: at 40 sessions it stopped
    every thread, the step timer's too, for 25-180 ms, 8 times in 20 s, and that many ticks came
    late. Everything alive once the server is up (modules, the app, Viser, the store) is frozen out
    of the scans (``gc.freeze``), and full collections come 100 times less often; the young
    generations, where almost every cycle dies, are collected as usual.
    """
    gc.collect()
    gc.freeze()
    young, middle, _ = gc.get_threshold()
    gc.set_threshold(young, middle, FULL_COLLECTION_EVERY)


SWITCH_INTERVAL_S = 0.001
"""How long a thread may hold the GIL while another waits for it [s] (Python's default: 0.005)."""


def shorten_switch_interval() -> None:
    """Let a waiting thread, the step timer's above all, get the GIL within 1 ms instead of 5.

    At 40 sessions, alternating two runs each: tick lateness p99 18.0 / 19.0 ms with 1 ms,
    24.9 / 20.1 ms with Python's 5 ms."""
    sys.setswitchinterval(SWITCH_INTERVAL_S)


def keep_gil_in_compiled_calls() -> None:
    """The compiled MPC and game keep the GIL during their 20 us calls in this server, so that a
    race step never waits a switch interval to get it back (``controllers.mpc_compiled.keep_gil``;
    at 40 sessions, side by side: tick lateness p99 26-28 ms kept, 76-89 ms released)."""
    mpc_compiled.keep_gil(True)


def create_app(config: ServerSettings, *, store: Store | None = None) -> FastAPI:
    """The server: opens the store at start-up (creating the experimenter token the first time)."""
    settings = Settings().with_overrides(list(config.settings_overrides))
    consent = load_consent(config.consent)
    unfilled = placeholder_warning(consent)
    if unfilled and config.strict_consent:
        raise ValueError(f"--strict-consent: {unfilled}")
    questionnaires = load_questionnaires(config.questionnaires)  # QuestionnaireError: exit 2
    protocol = load_protocol(config.protocol) if config.protocol is not None else None
    if unfilled:  # once every file given is usable: a refusal stays the one line it says
        log.warning("%s (with --strict-consent the server would not start)", unfilled)
    server_rules = ExclusionRules.of_settings(config)
    rules = rules_in_force(protocol, server_rules) if protocol is not None else server_rules

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        redact_tokens()  # after uvicorn configured its loggers
        own_store = store or Store(Path(config.db))
        token = own_store.ensure_experimenter_token()
        own_store.register_questionnaires(
            {
                "sha256": q.sha256,
                "questionnaire_id": q.questionnaire.id,
                "definition": q.questionnaire.definition(),
                "source": q.source,
            }
            for q in questionnaires
        )
        gate = QuestionnaireGate(questionnaires, own_store)
        protocols = ProtocolLibrary(own_store)
        version = None
        if protocol is not None:
            assert config.protocol is not None
            version = own_store.store_protocol(
                name=protocol.name or config.protocol.name,
                source=str(config.protocol),
                text=canonical_text(protocol, server_rules),
            )
            log.info(
                "protocol %s: version %d (sha256 %s)", version["name"], version["version"], version["sha256"]
            )
        if config.clock == "simulated":
            pause = config.tick_pause_ms / 1000.0

            def clock_factory():
                return SimulatedClock(pause)
        else:
            clock_factory = RealClock
        keep_gil_in_compiled_calls()  # before any session builds its controllers
        shorten_switch_interval()
        sessions = SessionManager(
            store=own_store,
            settings=settings,
            clock_factory=clock_factory,
            options=SessionOptions(
                countdown_s=config.countdown_s,
                result_s=config.result_s,
                rules=rules,
                min_free_bytes=int(config.min_free_mib * 2**20),
            ),
            code_version=current_code_version(),
            wheel_factory=_wheel_factory(config),
            view_layers=frozenset(config.participant_view),
            questionnaires=gate,
            protocols=protocols,
        )
        state = AppState(
            config,
            own_store,
            sessions,
            consent,
            new_experimenter_token=token,
            questionnaires=gate,
            protocol=protocol,
            protocol_version=version,
            protocols=protocols,
        )
        app.state.racelab = state
        if config.viser:
            from app.viz.view_process import ViewProcess  # Viser in its own process

            state.viz = ViewProcess(
                port=config.viser_port,
                settings=settings,
                frame_hz=config.view_hz,
                nice=config.view_nice,
            )
            state.viser_port = state.viz.port
            sessions.listeners.append(state.viz.update)
            sessions.motion_listeners.append(state.viz.wake)
        if token:
            log.info("experimenter token (shown once, stored hashed): %s", token)
        tune_garbage_collector()
        services = DashboardServices(own_store.path)  # study jobs, re-runs, replays: stopped first
        app.state.dashboard = services
        try:
            yield
        finally:
            services.close()
        await sessions.close()
        if state.viz is not None:
            state.viz.stop()
        if store is None:
            own_store.close()

    app = FastAPI(title="RaceLab", version="0.1.0", lifespan=lifespan)
    app.add_exception_handler(RequestValidationError, errors.validation_error)
    app.add_exception_handler(StoreBusy, _busy)
    app.add_exception_handler(StoreFault, _fault)
    app.add_exception_handler(sqlite3.DatabaseError, _busy)
    app.add_middleware(Guard)
    app.include_router(health.router)
    app.include_router(participants.router)
    app.include_router(trials.router)
    app.include_router(sessions.router)
    app.include_router(races.router)
    app.include_router(studies.router)
    app.include_router(export.router)
    app.include_router(server_api.router)
    app.include_router(dashboard.router)
    app.include_router(dashboard_push.router)
    app.include_router(participant.router)
    app.include_router(questionnaire.router)
    app.include_router(ws.router)
    app.include_router(view_proxy.router)
    app.include_router(pages.router)
    app.include_router(dashboard_pages.router)
    app.include_router(viser_client.router)
    app.mount("/static", StaticFiles(directory=STATIC, check_dir=False), name="static")
    return app


async def _fault(request: Request, error: Exception) -> JSONResponse:
    """507 (disk full) or 503 with the reason when the database cannot be written or read."""
    status = getattr(error, "http_status", 503)
    log.warning("%s %s: %s", request.method, request.url.path, error)
    return JSONResponse(
        status_code=status,
        content={"detail": f"the data cannot be stored: {error}"},
        headers={"Retry-After": "10"},
    )


async def _busy(request: Request, error: Exception) -> JSONResponse:
    """503 with Retry-After when another process holds the database's write lock (never a 500)."""
    if isinstance(error, sqlite3.DatabaseError) and not is_lock_error(error):
        kind = fault_kind(error)
        if kind is None:
            raise error
        return await _fault(request, StoreFault(kind, str(error)))
    retry = getattr(error, "retry_after_s", 2.0)
    log.warning("%s %s: database busy (%s)", request.method, request.url.path, error)
    return JSONResponse(
        status_code=503,
        content={"detail": "the database is busy (another program is writing it); try again shortly"},
        headers={"Retry-After": str(max(1, round(retry)))},
    )


def _wheel_factory(config: ServerSettings):
    def make(source: str):
        from app.inputs.profiles import load_profiles
        from app.inputs.wheel import PygameWheel, WheelReader

        profiles = load_profiles(Path(config.devices))
        name = source.split(":", 1)[1] if ":" in source else None
        if name is not None and name not in profiles:
            raise ValueError(f"no device profile {name!r} in {config.devices}")
        wheel = PygameWheel(profiles[name] if name else profiles)
        reader = WheelReader(wheel)
        reader.start()
        return reader

    return make
