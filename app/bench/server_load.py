"""``racelab bench-server``: many live sessions at once against a real ``racelab serve`` in real time.

A real server process (its own SQLite file, real clock) is started; N scripted participants
connect over WebSockets, start their trials, send input at ``input_hz`` and start again whenever a
trial ends; with Viser each also pairs a Viser client (as the page's iframe does) that takes its
scene updates, so the per-client drawing is part of the load. After ``seconds`` they disconnect (aborting the open trials) and the tick lateness the
server stored for every running tick is read back from the database: how late each 0.2 s tick
began after its deadline. The targets: 10 sessions on 2 cores, p99 <= 20 ms, max <= 50 ms; up to
40 sessions, p99 <= 20 ms and max <= 100 ms.

The simultaneous-start phase: the first half of the participants start at once at the beginning;
the second half all start at the same instant ``BURST_AFTER_S`` later, while the first half races.
The report gives the first half's tick lateness in the ``BURST_WINDOW_S`` after that instant
(the starts must not delay racing sessions) and the lateness of the second half's first ticks.
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import sqlite3
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from app.live.lateness import TARGET_MAX_MANY_MS, TARGET_MAX_MS, TARGET_P99_MS
from app.serve_process import free_port, new_database, start_server_process, stop_server_process

BURST_AFTER_S = 5.0
"""When the second half of the participants all start at once, after the first half [s]."""
CONNECT_BEFORE_S = 2.0
"""How long before its first start a scripted participant connects and begins sending input [s]."""
BURST_WINDOW_S = 6.0
"""How long after that instant the racing half's lateness is reported (countdown and first ticks) [s]."""


@dataclass
class ClientLog:
    """What one scripted participant saw and sent."""

    sent: int = 0
    states: int = 0
    errors: int = 0
    viser_messages: int = 0
    """Messages this participant's paired Viser client received [-]."""
    running_arrivals: list[float] = field(default_factory=list)
    """Wall-clock arrival times of running-phase states [s]."""


def camera_report() -> bytes:
    """A Viser client's first message, its camera: Viser counts a client as connected only once
    it has reported one, as viser's own web client does."""
    import msgspec
    from viser import _messages

    camera = _messages.ViewerCameraMessage(
        wxyz=(1.0, 0.0, 0.0, 0.0),
        position=(0.0, 0.0, 5.0),
        fov=1.0,
        near=0.01,
        far=100.0,
        image_height=480,
        image_width=640,
        look_at=(0.0, 0.0, 0.0),
        up_direction=(0.0, 0.0, 1.0),
    )
    return msgspec.msgpack.encode(camera.as_serializable_dict())


async def _viewer(url: str, stop_at: float, log: ClientLog) -> None:
    """A Viser client paired with the participant: takes its scene updates until ``stop_at``
    (after reporting its camera, ``camera_report``)."""
    import viser
    import websockets

    async with websockets.connect(
        url, subprotocols=[f"viser-v{viser.__version__}"], max_size=None, max_queue=None
    ) as ws:
        await ws.send(camera_report())
        while time.monotonic() < stop_at:
            try:
                await asyncio.wait_for(ws.recv(), timeout=max(0.01, stop_at - time.monotonic()))
            except TimeoutError:
                return
            log.viser_messages += 1


async def _participant(
    url: str,
    viewer_urls: list[str],
    stop_at: float,
    input_hz: float,
    index: int,
    log: ClientLog,
    start_at: float = 0.0,
    shared: bool = False,
) -> None:
    """Start trials back to back and steer a slow weave at ``input_hz`` until ``stop_at`` (monotonic).

    The first start waits for ``start_at`` (monotonic). Each of ``viewer_urls`` is a paired Viser
    client that takes the participant's scene, as the page's iframe (and an observer) does.
    ``shared``: press Start only in a shared race (``_race_maker`` makes them), once per race.
    """
    import websockets

    await asyncio.sleep(max(0.0, start_at - time.monotonic() - CONNECT_BEFORE_S))
    async with websockets.connect(url, max_queue=None) as ws:

        async def send_inputs() -> None:
            period = 1.0 / input_hz
            next_send = time.monotonic()
            while time.monotonic() < stop_at:
                t = time.monotonic()
                log.sent += 1
                message = {
                    "type": "input",
                    "seq": log.sent,
                    "t_client": t * 1e3,
                    "steering": 0.5 * math.sin(0.7 * t + index),
                    "throttle": 1.0,
                    "brake": 0.0,
                }
                await ws.send(json.dumps(message))
                next_send += period
                await asyncio.sleep(max(0.0, next_send - time.monotonic()))

        async def receive() -> None:
            pressed = False
            while time.monotonic() < stop_at:
                try:
                    text = await asyncio.wait_for(ws.recv(), timeout=max(0.01, stop_at - time.monotonic()))
                except TimeoutError:
                    return
                message = json.loads(text)
                if message["type"] == "error":
                    log.errors += 1
                    continue
                log.states += 1
                if message["phase"] == "running":
                    log.running_arrivals.append(time.monotonic())
                    pressed = False
                elif message["phase"] == "ready" and (not shared or (message["shared"] and not pressed)):
                    await asyncio.sleep(max(0.0, start_at - time.monotonic()))
                    await ws.send(json.dumps({"type": "start"}))
                    pressed = True
                elif message["phase"] == "ready" and not message["shared"]:
                    pressed = False

        viewing = [_viewer(viewer, stop_at, log) for viewer in viewer_urls]
        await asyncio.gather(send_inputs(), receive(), *viewing)


async def _race_maker(
    base_url: str, token: str, members: list[str], race: str, start_at: float, stop_at: float
) -> int:
    """Put ``members`` into one shared race ``race`` after another (``POST /api/races``) from
    ``start_at`` until ``stop_at`` (monotonic), each once the last one closed; races made."""
    import httpx

    made = 0
    await asyncio.sleep(max(0.0, start_at - time.monotonic() - CONNECT_BEFORE_S / 2))
    async with httpx.AsyncClient(base_url=base_url, headers={"Authorization": f"Bearer {token}"}) as http:
        while time.monotonic() < stop_at:
            answer = await http.post("/api/races", json={"participants": members, "race": race, "seed": made})
            if answer.status_code != 201:  # a member still shows the last race's result
                await asyncio.sleep(0.1)
                continue
            made += 1
            race_id = answer.json()["id"]
            while time.monotonic() < stop_at:
                await asyncio.sleep(0.1)
                if all(r["id"] != race_id for r in (await http.get("/api/races")).json()):
                    break
    return made


OVERSIZED_BYTES = 15 * 2**20
"""Size of the attack's frames [bytes] (the 15 MiB frames uvicorn's default 16 MiB limit let in)."""


@dataclass
class AttackLog:
    """What the oversized-frame attacker did: connections tried, frames sent, close codes it got,
    handshakes refused (the participant's open budget), failed connections."""

    attempts: int = 0
    frames: int = 0
    closes: dict = field(default_factory=dict)
    refused: int = 0
    failures: int = 0


async def _oversized(url: str, start_at: float, stop_at: float, log: AttackLog) -> None:
    """From ``start_at`` to ``stop_at`` (monotonic): connect, send one ``OVERSIZED_BYTES`` frame,
    note how the server ends the socket; again and again."""
    import websockets

    frame = "x" * OVERSIZED_BYTES
    await asyncio.sleep(max(0.0, start_at - time.monotonic()))
    while time.monotonic() < stop_at:
        log.attempts += 1
        try:
            async with websockets.connect(url, max_size=None, open_timeout=5) as ws:
                await ws.recv()
                log.frames += 1
                await ws.send(frame)
                await asyncio.wait_for(ws.recv(), timeout=5)
        except websockets.InvalidStatus:
            log.refused += 1
        except websockets.ConnectionClosed as closed:
            code = closed.rcvd.code if closed.rcvd else None
            log.closes[code] = log.closes.get(code, 0) + 1
        except (OSError, TimeoutError):
            log.failures += 1


def _percentiles(values_ms: np.ndarray) -> dict[str, float]:
    if len(values_ms) == 0:
        return {"p50": math.nan, "p99": math.nan, "max": math.nan, "n": 0}
    return {
        "p50": float(np.percentile(values_ms, 50)),
        "p99": float(np.percentile(values_ms, 99)),
        "max": float(values_ms.max()),
        "n": int(len(values_ms)),
    }


def run_load_bench(
    *,
    sessions: int = 10,
    seconds: float = 30.0,
    input_hz: float = 60.0,
    viser: bool = True,
    observers: int = 0,
    client_nice: int = 0,
    view_nice: int = 0,
    oversized: int = 0,
    shared: int = 0,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Race ``sessions`` scripted participants for ``seconds`` [s] of wall time; the lateness report.

    ``client_nice``: the benchmark's own clients (the participants' pages and Viser clients, which
    in a lab run on other machines) run that many nice steps below the server, so that on a small
    machine they do not take the cores the server's steps need; the report says whether they
    still sent every input. ``view_nice``: the server's ``--view-nice``. ``oversized``: sockets of
    one more participant that, over the second half, keep sending ``OVERSIZED_BYTES`` frames; the
    report then compares the racing sessions' lateness before and during the attack. ``shared``:
    the participants race in shared races of that many each ('human+human+...'), one race after
    another per group (``sessions`` a multiple of it); the groups start as the sessions would."""
    import httpx

    say = progress or (lambda _text: None)
    with tempfile.TemporaryDirectory(prefix="racelab-load-") as folder:
        db, port = Path(folder) / "load.db", free_port()
        token = new_database(db)
        say(f"starting racelab serve on port {port} ({'with' if viser else 'without'} Viser)")
        server = start_server_process(
            db,
            port,
            *(["--viser-port", str(free_port()), "--view-nice", str(view_nice)] if viser else ["--no-viser"]),
        )
        try:
            urls, viewer_urls = [], []
            with httpx.Client(
                base_url=f"http://127.0.0.1:{port}", headers={"Authorization": f"Bearer {token}"}
            ) as http:
                for i in range(sessions):
                    created = http.post(
                        "/api/participants",
                        json={"id": f"load{i:02d}", "practice": 0, "trials_per_controller": 20},
                    )
                    created.raise_for_status()
                    participant = {"Authorization": f"Bearer {created.json()['token']}"}
                    urls.append(f"ws://127.0.0.1:{port}/ws?token={created.json()['token']}")
                    form = http.get("/api/me/consent", headers=participant).json()  # only a consenting
                    answer = {"agree": True, "text_sha256": form["text_sha256"]}  # participant may race
                    http.post("/api/me/consent", json=answer, headers=participant).raise_for_status()
                    viewers = []
                    if viser:  # pair a Viser client as the page does, and the experimenter's observers
                        pairing = http.post("/api/me/view", headers=participant)
                        pairing.raise_for_status()
                        view = pairing.json()
                        viewers.append(f"ws://127.0.0.1:{port}{view['path']}")  # through the server's proxy
                        for _ in range(observers):
                            watch = http.post(f"/api/sessions/load{i:02d}/observe")
                            watch.raise_for_status()
                            viewers.append(f"ws://127.0.0.1:{port}{watch.json()['path']}")
                    viewer_urls.append(viewers)
                attacker_url = None
                if oversized:
                    made = http.post("/api/participants", json={"id": "attacker", "practice": 0})
                    made.raise_for_status()
                    attacker = {"Authorization": f"Bearer {made.json()['token']}"}
                    form = http.get("/api/me/consent", headers=attacker).json()
                    answer = {"agree": True, "text_sha256": form["text_sha256"]}
                    http.post("/api/me/consent", json=answer, headers=attacker).raise_for_status()
                    attacker_url = f"ws://127.0.0.1:{port}/ws?token={made.json()['token']}"
            logs = [ClientLog() for _ in urls]
            attack = AttackLog()
            group = shared if shared > 1 else 1
            groups = sessions // group
            first_half = ((groups + 1) // 2) * group  # whole groups start together
            starts = [0.0 if i < first_half else BURST_AFTER_S for i in range(sessions)]  # [s] from begin
            say(
                f"{sessions} sessions racing for {seconds:.0f} s of real time; {first_half} start at once, "
                f"the other {sessions - first_half} all at once {BURST_AFTER_S:.0f} s later"
            )
            begin = time.monotonic()
            stop_at = begin + seconds
            attack_at = begin + seconds / 2
            attack_unix_s = time.time() + seconds / 2
            burst_at = begin + BURST_AFTER_S
            burst_unix_s = time.time() + BURST_AFTER_S

            async def everyone() -> None:
                await asyncio.gather(
                    *(
                        _participant(
                            url,
                            viewer,
                            stop_at,
                            input_hz,
                            i,
                            log,
                            start_at=begin if i < first_half else burst_at,
                            shared=group > 1,
                        )
                        for i, (url, viewer, log) in enumerate(zip(urls, viewer_urls, logs, strict=True))
                    ),
                    *(_oversized(attacker_url, attack_at, stop_at, attack) for _ in range(oversized)),
                    *(
                        _race_maker(
                            f"http://127.0.0.1:{port}",
                            token,
                            [f"load{i:02d}" for i in range(g * group, (g + 1) * group)],
                            "+".join(["human"] * group),
                            begin if g * group < first_half else burst_at,
                            stop_at,
                        )
                        for g in (range(groups) if group > 1 else ())
                    ),
                )

            def clients() -> None:  # a thread of their own: nice applies to the calling thread
                if client_nice:
                    os.nice(client_nice)
                asyncio.run(everyone())

            racing = threading.Thread(target=clients, name="bench-clients")
            racing.start()
            racing.join()
            time.sleep(1.0)  # let the server store the aborted trials' last telemetry
        finally:
            stop_server_process(server)
        connection = sqlite3.connect(db)
        try:
            rows = connection.execute(
                "SELECT t.participant_id, k.lateness_s, k.wall_unix_s, k.step, t.id FROM ticks k "
                "JOIN trials t ON t.id = k.trial_id"
            ).fetchall()
            owners = np.array([r[0] for r in rows])
            lateness = np.array([r[1] for r in rows], dtype=float) * 1e3
            first_ids = {f"load{i:02d}" for i in range(first_half)}
            window = [
                r[1] * 1e3
                for r in rows
                if r[0] in first_ids
                and r[2] is not None
                and burst_unix_s <= r[2] <= burst_unix_s + BURST_WINDOW_S
            ]
            first_trials = {}
            for r in rows:
                if r[0] not in first_ids:
                    first_trials[r[0]] = min(first_trials.get(r[0], r[4]), r[4])
            starters = [r[1] * 1e3 for r in rows if first_trials.get(r[0]) == r[4] and r[3] < 5]
            per_session = [float(np.percentile(lateness[owners == who], 99)) for who in np.unique(owners)]
            trials = connection.execute("SELECT COUNT(*) FROM trials").fetchone()[0]
            # before and during the attack, after the simultaneous starts settled [ms]
            settled_unix_s = burst_unix_s + BURST_WINDOW_S
            before = [r[1] * 1e3 for r in rows if r[2] is not None and settled_unix_s <= r[2] < attack_unix_s]
            during = [r[1] * 1e3 for r in rows if r[2] is not None and r[2] >= attack_unix_s + 1.0]
            input_age = np.array(
                [r[0] for r in connection.execute("SELECT input_age_s FROM ticks WHERE input_stale = 0")],
                dtype=float,
            )
            solve_us = np.array(
                [
                    r[0]
                    for r in connection.execute(
                        "SELECT ego_solve_us FROM ticks WHERE ego_solve_us IS NOT NULL"
                    )
                ]
            )
        finally:
            connection.close()
    intervals = np.concatenate([np.zeros(0), *(np.diff(log.running_arrivals) for log in logs)])
    max_target = TARGET_MAX_MS if sessions <= 10 else TARGET_MAX_MANY_MS
    report = {
        "sessions": sessions,
        "seconds": seconds,
        "input_hz": input_hz,
        "viser": viser,
        "observers": observers if viser else 0,
        "shared": group if group > 1 else 0,
        "races": groups if group > 1 else 0,
        "client_nice": client_nice,
        "view_nice": view_nice if viser else 0,
        "cpus": os.cpu_count(),
        "ticks": int(len(lateness)),
        "trials": int(trials),
        "lateness_ms": _percentiles(lateness),
        "worst_session_p99_ms": max(per_session) if per_session else math.nan,
        "sessions_raced": len(per_session),
        "state_interval_ms": _percentiles(intervals * 1e3),
        "input_age_ms": _percentiles(input_age * 1e3),
        "inputs_sent": sum(log.sent for log in logs),
        "inputs_due": round(input_hz * sum(seconds - max(0.0, start - CONNECT_BEFORE_S) for start in starts)),
        "states_received": sum(log.states for log in logs),
        "errors": sum(log.errors for log in logs),
        "viser_messages": sum(log.viser_messages for log in logs),
        "ego_solve_us_median": float(np.median(solve_us)) if len(solve_us) else math.nan,
        "simultaneous_start": {
            "sessions": sessions - first_half,
            "after_s": BURST_AFTER_S,
            "racing_lateness_ms": _percentiles(np.asarray(window, dtype=float)),
            "first_ticks_lateness_ms": _percentiles(np.asarray(starters, dtype=float)),
        },
        "targets": {"p99_ms": TARGET_P99_MS, "max_ms": max_target},
    }
    if oversized:
        report["oversized"] = {
            "sockets": oversized,
            "frame_bytes": OVERSIZED_BYTES,
            "attempts": attack.attempts,
            "frames": attack.frames,
            "closes": {str(code): n for code, n in attack.closes.items()},
            "refused": attack.refused,
            "failures": attack.failures,
            "lateness_before_ms": _percentiles(np.asarray(before, dtype=float)),
            "lateness_during_ms": _percentiles(np.asarray(during, dtype=float)),
        }
    report["met"] = bool(
        report["ticks"] > 0
        and report["lateness_ms"]["p99"] <= TARGET_P99_MS
        and report["lateness_ms"]["max"] <= max_target
    )
    return report


def format_load_bench(report: dict) -> str:
    """The report as a few readable lines."""
    late, interval, age = report["lateness_ms"], report["state_interval_ms"], report["input_age_ms"]
    burst = report["simultaneous_start"]
    racing, starters = burst["racing_lateness_ms"], burst["first_ticks_lateness_ms"]
    verdict = "met" if report["met"] else "MISSED"
    return "\n".join(
        [
            f"{report['sessions']} live sessions, {report['seconds']:.0f} s real time, input at "
            f"{report['input_hz']:.0f} Hz, Viser {'on' if report['viser'] else 'off'}"
            f"{', ' + str(report['observers']) + ' observer(s) per session' if report.get('observers') else ''}, "
            f"{report['cpus']} CPUs"
            f"{'; ' + str(report['races']) + ' shared races of ' + str(report['shared']) + ' participants, one after another' if report.get('shared') else ''}",
            f"ticks stored: {report['ticks']} in {report['trials']} trials of {report['sessions_raced']} "
            f"sessions; inputs sent {report['inputs_sent']} of {report['inputs_due']} due"
            f"{' (clients at nice ' + str(report['client_nice']) + ')' if report.get('client_nice') else ''}"
            f"{', the view at nice ' + str(report['view_nice']) if report.get('view_nice') else ''}, "
            f"states received {report['states_received']}, "
            f"errors {report['errors']}, Viser messages to the paired viewers {report['viser_messages']}",
            f"tick lateness [ms]: p50 {late['p50']:.2f}  p99 {late['p99']:.2f}  max {late['max']:.2f}  "
            f"(target p99 <= {TARGET_P99_MS:.0f}, max <= {report['targets']['max_ms']:.0f}: {verdict}); "
            f"worst session p99 {report['worst_session_p99_ms']:.2f}",
            f"{burst['sessions']} simultaneous starts at {burst['after_s']:.0f} s: racing sessions' lateness "
            f"[ms] p99 {racing['p99']:.2f} max {racing['max']:.2f} (n {racing['n']}); the starters' first "
            f"ticks p99 {starters['p99']:.2f} max {starters['max']:.2f}",
            f"state interval at the clients [ms]: p50 {interval['p50']:.1f}  p99 {interval['p99']:.1f}  "
            f"max {interval['max']:.1f} (nominal 200)",
            f"age of the input a tick used [ms]: p50 {age['p50']:.1f}  p99 {age['p99']:.1f}  "
            f"max {age['max']:.1f} (sent every {1000 / report['input_hz']:.1f}; more is the event loop's lag)",
            *_attack_lines(report.get("oversized")),
        ]
    )


def _attack_lines(attack: dict | None) -> list[str]:
    if not attack:
        return []
    before, during = attack["lateness_before_ms"], attack["lateness_during_ms"]
    return [
        f"oversized frames: {attack['sockets']} socket(s) of one participant tried {attack['attempts']} "
        f"connections over the second half, {attack['refused']} refused in the handshake, and sent "
        f"{attack['frames']} frames of {attack['frame_bytes'] / 2**20:.0f} MiB; closes {attack['closes']}, "
        f"failed connections {attack['failures']}",
        f"racing sessions' lateness [ms] before: p50 {before['p50']:.2f} p99 {before['p99']:.2f} "
        f"(n {before['n']}); during: p50 {during['p50']:.2f} p99 {during['p99']:.2f} (n {during['n']}); "
        f"p99 change {during['p99'] - before['p99']:+.2f}",
    ]
