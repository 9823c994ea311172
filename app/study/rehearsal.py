"""``racelab rehearse``: a study of scripted participants through a real server, then its report.

A dry run of a protocol before real people: a real ``racelab serve`` process (its own fresh
SQLite file, the simulated clock, no 3D view) with the protocol, questionnaires and consent text
given; N scripted participants of spread skills (``participant_skills``), each made through the
experimenter API as the dashboard makes them, who consent, continue every instruction screen,
race their whole plan over the WebSocket (``rehearsal_driving``: what they see -> wheel inputs),
send the page's health reports and answer every questionnaire through the participant API
(``rehearsal_answers``), several at once; then the study report (``app.study.report``) of what
the server stored. Nothing here reaches into the server: it sees what a lab's pages would see.
"""

from __future__ import annotations

import asyncio
import json
import subprocess
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from app.serve_process import ServeFailed, free_port, new_database, start_server_process, stop_server_process
from app.study.rehearsal_answers import Experience, RaceMemory, answer
from app.study.rehearsal_driving import ParticipantDriver, Pose
from controllers.config import Settings

TEMPLATE = Path(__file__).resolve().parent / "templates" / "blocked_two_controllers.yaml"
"""The protocol a rehearsal runs unless told another (the README's walkthrough starts from it)."""
PARTICIPANT_PREFIX = "rehearsal"
"""Participant ids are this and a two-digit number: rehearsal01, rehearsal02, ..."""
HEALTH_PERIOD_S = 1.0
"""How often a participant's page reports its health, as the real page does [s of real time]."""
MESSAGE_TIMEOUT_S = 120.0
"""Longest wait for the server's next message before the rehearsal gives up [s]."""


class RehearsalError(ValueError):
    """The rehearsal cannot run or did not finish: one line saying why."""


@dataclass(frozen=True)
class RehearsalOptions:
    """What to rehearse: the server's files (protocol, questionnaires, consent), the participants
    (how many, the seed of their skills and noise, how many race at once), the algorithm setting
    overrides, the simulated clock's pause between ticks [ms], the fresh database and the report's
    folder."""

    out: Path
    db: Path
    protocol: Path = TEMPLATE
    questionnaires: str | None = "nasa-tlx,robot"
    consent: Path | None = None
    participants: int = 10
    seed: int = 0
    concurrent: int = 10
    settings_overrides: tuple[str, ...] = ()
    tick_pause_ms: float = 10.0


@dataclass
class ParticipantRun:
    """One scripted participant: id, skill [0, 1], their plan, and what they raced and answered."""

    number: int
    of: int
    participant_id: str
    skill: float
    plan: dict = field(default_factory=dict)
    races: dict[int, RaceMemory] = field(default_factory=dict)
    """Their races by 1-based plan position (a repeated trial's last attempt)."""
    outcomes: list[str] = field(default_factory=list)
    answers: int = 0
    screens: int = 0

    @property
    def label(self) -> str:
        """How progress lines name them: participant k/N, id and skill."""
        return f"participant {self.number}/{self.of} {self.participant_id} (skill {self.skill:.2f})"


@dataclass(frozen=True)
class RehearsalSummary:
    """What a rehearsal did: its participants, trials finished, answers, wall time [s], report path."""

    participants: list[ParticipantRun]
    trials: int
    answers: int
    seconds: float
    report: Path


def participant_skills(n: int, seed: int) -> list[float]:
    """Skills in [0, 1] of ``n`` participants: one in each of n equal strata of [0, 1] (an even
    spread, each drawn within its stratum), in a seeded order so that skill is not tied to the
    participant number (and with it the counterbalancing row)."""
    rng = np.random.default_rng([seed, 0x534B494C])
    strata = (np.arange(n) + rng.uniform(size=n)) / n
    return [round(float(s), 3) for s in rng.permutation(strata)]


# ------------------------------------------------------------------------------ the server
def serve_options(options: RehearsalOptions) -> list[str]:
    """The ``racelab serve`` options of the rehearsal's server, after its port and database."""
    command = [
        "--clock",
        "simulated",
        "--tick-pause-ms",
        f"{options.tick_pause_ms:g}",
        "--no-viser",
        "--protocol",
        str(options.protocol),
    ]
    if options.questionnaires:
        command += ["--questionnaires", options.questionnaires]
    if options.consent is not None:
        command += ["--consent", str(options.consent)]
    for override in options.settings_overrides:
        command += ["--set", override]
    return command


def start_server(options: RehearsalOptions, port: int) -> subprocess.Popen:
    """``racelab serve`` in a process of its own (``app.serve_process``), returned once ``/health``
    answers; RehearsalError when it does not start."""
    try:
        return start_server_process(options.db, port, *serve_options(options))
    except ServeFailed as failed:
        raise RehearsalError(str(failed)) from None


# ------------------------------------------------------------------------------ a participant
async def take_part(
    base_url: str,
    token: str,
    run: ParticipantRun,
    driver: ParticipantDriver,
    say: Callable[[str], None],
) -> None:
    """Consent, then follow the plan to the end as the page does: Continue on every instruction
    screen, race every trial (an input answering each state), answer every questionnaire due."""
    import httpx
    import websockets

    headers = {"Authorization": f"Bearer {token}"}
    ws_url = base_url.replace("http://", "ws://") + f"/ws?token={token}"
    items = run.plan["trials"]
    async with httpx.AsyncClient(base_url=base_url, headers=headers, timeout=60) as http:
        form = (await _ok(await http.get("/api/me/consent"))).json()
        await _ok(
            await http.post("/api/me/consent", json={"agree": True, "text_sha256": form["text_sha256"]})
        )
        async with websockets.connect(ws_url) as ws:
            seq, last, trial, memory = 0, None, 0, RaceMemory()
            sent_health, handled, started = time.monotonic(), 0, time.monotonic()
            while True:
                message = json.loads(await asyncio.wait_for(ws.recv(), timeout=MESSAGE_TIMEOUT_S))
                if message["type"] == "error":
                    raise RehearsalError(
                        f"{run.participant_id}: the server refused a message: {message['message']}"
                    )
                if message["type"] != "state":
                    continue
                handled += 1
                phase, screen = message["phase"], message["screen"]
                new = (phase, screen) != last
                last = (phase, screen)
                if phase == "instructions" and new:
                    await _ok(await http.get("/api/me/instructions"))
                    await _ok(await http.post(f"/api/me/instructions/{screen}/continue"))
                    run.screens += 1
                elif phase == "ready" and new:
                    await ws.send(json.dumps({"type": "start"}))
                elif phase in ("countdown", "running"):
                    if phase == "countdown" and new:
                        trial, memory = message["trial"], RaceMemory()
                        driver.start_trial(trial)
                    own, ego = Pose.of(message["opponent"]), Pose.of(message["ego"])
                    if phase == "running":
                        memory.see(message["t"], own.y, own.x, ego.x, ego.y, message["wall_contact"])
                    seq += 1
                    wheel = driver.respond(message["t"], own, ego)
                    await ws.send(
                        json.dumps(
                            {"type": "input", "seq": seq, "t_client": seq * 16.7, **wheel.message_fields()}
                        )
                    )
                elif phase == "finished" and new:
                    memory.outcome = message["outcome"]
                    run.races[trial] = memory
                    run.outcomes.append(message["outcome"])
                    item = items[trial - 1]
                    say(
                        f"{run.label}: trial {trial}/{len(items)} {item['controller']}"
                        f"{' (practice)' if item['practice'] else ''} {message['outcome']}"
                    )
                elif phase == "questionnaire" and new:
                    run.answers += await answer_questionnaires(http, run, driver.seed)
                elif phase == "done":
                    return
                now = time.monotonic()
                if now - sent_health >= HEALTH_PERIOD_S:
                    rate = handled / max(now - started, 1e-6)
                    await ws.send(json.dumps(_health(rate)))
                    sent_health = now


async def answer_questionnaires(http, run: ParticipantRun, seed: int) -> int:
    """Answer, item by item, every questionnaire due now; the answers stored."""
    stored = 0
    due = (await _ok(await http.get("/api/me/questionnaire"))).json()["due"]
    while due is not None:
        asked = time.monotonic()
        after = int(due["after_index"])
        races = [
            run.races[p]
            for p in _positions_asked_about(run.plan["trials"], after, due["when"])
            if p in run.races
        ]
        experience = Experience.of(run.skill, races)
        rng = np.random.default_rng([seed, after, zlib.crc32(due["questionnaire_id"].encode()), 0x414E53])
        values = {item["id"]: answer(item, due["questionnaire_id"], experience, rng) for item in due["items"]}
        item_id = due["next_item"]
        body = {
            "questionnaire_id": due["questionnaire_id"],
            "questionnaire_sha256": due["questionnaire_sha256"],
            "after_index": after,
            "item_id": item_id,
            "value": values[item_id],
            "duration_s": round(time.monotonic() - asked, 3),  # what it really took
        }
        due = (await _ok(await http.post("/api/me/answers", json=body))).json()["due"]
        stored += 1
    return stored


def _positions_asked_about(items: list[dict], after_index: int, when: str) -> list[int]:
    """1-based plan positions of the measured trials a questionnaire after plan item
    ``after_index`` asks about: that trial, its block, or (at the end) every one."""
    if when == "end":
        return [i + 1 for i, item in enumerate(items) if not item["practice"]]
    if when == "after_trial":
        return [after_index + 1]
    block = items[after_index].get("block")
    return [
        i + 1
        for i, item in enumerate(items[: after_index + 1])
        if item.get("block") == block and not item["practice"]
    ]


def _health(states_per_s: float) -> dict:
    """The page's health report of a scripted participant: always focused and visible, a gamepad,
    and as its frame rate the states it handled per second (it draws no frames)."""
    return {
        "type": "health",
        "fps": round(min(states_per_s, 1000.0), 1),
        "input_hz": round(min(states_per_s, 1000.0), 1),
        "focused": True,
        "visible": True,
        "device": "gamepad",
        "device_connected": True,
    }


async def _ok(response):
    """The response, or RehearsalError naming the request and the server's answer."""
    if response.status_code >= 400:
        try:
            detail = response.json().get("detail", response.text)
        except ValueError:
            detail = response.text
        raise RehearsalError(
            f"{response.request.method} {response.request.url.path}: {response.status_code} {detail}"
        )
    return response


# ------------------------------------------------------------------------------ the rehearsal
def check_options(options: RehearsalOptions) -> None:
    """RehearsalError naming the option that cannot work, before anything starts."""
    if options.out.exists() and not options.out.is_dir():
        raise RehearsalError(f"--out {options.out} is a file, not a folder")
    if options.out.suffix.lower() in (".html", ".htm") and not options.out.exists():
        raise RehearsalError(
            f"--out {options.out}: give a folder; the report is DIR/report.html (as racelab report --out writes it)"
        )
    if options.db.exists():
        raise RehearsalError(
            f"--db {options.db} exists: a rehearsal makes a fresh database (give a new path, or remove it)"
        )
    if not options.db.parent.is_dir() and options.db.parent != options.out:
        raise RehearsalError(f"--db {options.db}: folder {options.db.parent} does not exist")
    from app.questionnaires.spec import load_questionnaires
    from app.server.consent import load_consent
    from app.study.protocol import load_protocol

    load_protocol(options.protocol)  # the server's own checks, each a one-line ValueError
    load_questionnaires(options.questionnaires)
    load_consent(options.consent)
    if options.participants < 1 or options.concurrent < 1:
        raise RehearsalError("--participants and --concurrent must be at least 1")
    Settings().with_overrides(list(options.settings_overrides))  # SettingsError names a bad one


def run_rehearsal(
    options: RehearsalOptions, progress: Callable[[str], None] | None = None
) -> RehearsalSummary:
    """Serve, race every participant's plan, stop the server, write the report into ``options.out``."""
    from app.study.report import write_report

    say = progress or (lambda _text: None)
    check_options(options)
    try:
        options.out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise RehearsalError(f"--out {options.out}: {error.strerror or error}") from None
    began = time.monotonic()
    settings = Settings().with_overrides(list(options.settings_overrides))
    token = new_database(options.db)
    port = free_port()
    say(f"starting racelab serve on port {port} (database {options.db}, protocol {options.protocol.name})")
    server = start_server(options, port)
    skills = participant_skills(options.participants, options.seed)
    runs = [
        ParticipantRun(
            number=k + 1, of=len(skills), participant_id=f"{PARTICIPANT_PREFIX}{k + 1:02d}", skill=skill
        )
        for k, skill in enumerate(skills)
    ]
    try:
        asyncio.run(_everyone(f"http://127.0.0.1:{port}", token, runs, options, settings, say))
    finally:
        stop_server_process(server)
    say(f"all {len(runs)} participants done; writing the report")
    report = write_report(options.db, options.out)
    return RehearsalSummary(
        participants=runs,
        trials=sum(len(r.outcomes) for r in runs),
        answers=sum(r.answers for r in runs),
        seconds=time.monotonic() - began,
        report=report,
    )


async def _everyone(
    base_url: str,
    token: str,
    runs: list[ParticipantRun],
    options: RehearsalOptions,
    settings: Settings,
    say: Callable[[str], None],
) -> None:
    """Make every participant (in order: their numbers pick the counterbalancing rows), then race
    them, ``options.concurrent`` at once."""
    import httpx

    tokens = {}
    async with httpx.AsyncClient(
        base_url=base_url, headers={"Authorization": f"Bearer {token}"}, timeout=60
    ) as http:
        for run in runs:
            body = {
                "id": run.participant_id,
                "notes": f"rehearsal: a scripted participant of skill {run.skill:.2f}",
            }
            created = (await _ok(await http.post("/api/participants", json=body))).json()
            run.plan, tokens[run.participant_id] = created["plan"], created["token"]
    gate = asyncio.Semaphore(options.concurrent)

    async def one(run: ParticipantRun) -> None:
        async with gate:
            say(f"{run.label}: starts, {len(run.plan['trials'])} trials")
            driver = ParticipantDriver(run.skill, options.seed * 1000 + run.number, settings)
            try:
                await take_part(base_url, tokens[run.participant_id], run, driver, say)
            except RehearsalError:
                raise
            except Exception as error:  # the socket or a request failed: one line, the server's log has more
                raise RehearsalError(f"{run.label}: {type(error).__name__}: {error}") from None
            say(f"{run.label}: done, {_tally(run.outcomes)}, {run.answers} answers")

    tasks = [asyncio.create_task(one(run)) for run in runs]
    try:
        await asyncio.gather(*tasks)
    finally:
        for task in tasks:
            task.cancel()


def _tally(outcomes: list[str]) -> str:
    counts = {o: outcomes.count(o) for o in dict.fromkeys(outcomes)}
    return ", ".join(f"{n} {o}" for o, n in counts.items()) or "no trials"
