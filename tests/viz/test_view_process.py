"""The live 3D view runs in a process of its own (``app.viz.view_process``): a real ``racelab
serve`` and its Viser child, real Viser websocket clients.

What must hold: a pairing issued over the API can be used at once; Ctrl-C does not take the
view down mid-study (the child ignores SIGINT, the server stops it); a killed server leaves no
view process behind; a dead view answers 503, not 500, and the races go on.
"""

from __future__ import annotations

import os
import signal
import socket
import time
from pathlib import Path

import httpx
import viser

from app.bench.server_load import camera_report
from app.serve_process import new_database, start_server_process, stop_server_process
from tests.support.join_page import consent_answer, create_participant, wait_for
from tests.support.live import free_port, give_consent
from tests.support.racer import Racer
from tests.support.sockets import connect


def view_children(pid: int) -> list[int]:
    """``pid``'s spawned children (multiprocessing's resource tracker aside), from /proc."""
    out = []
    for child in children_of(pid):
        try:
            command = Path(f"/proc/{child}/cmdline").read_bytes().replace(b"\0", b" ")
        except OSError:
            continue
        if b"spawn_main" in command:
            out.append(child)
    return out


def children_of(pid: int) -> list[int]:
    """Processes whose parent is ``pid`` (from /proc, independent of the code under test)."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            fields = stat.rpartition(")")[2].split()  # after "(comm)": state, ppid, ...
            if int(fields[1]) == pid:
                out.append(int(entry.name))
    return out


def alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rpartition(")")[2].split()[0] != "Z"


def listening(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


def pair_and_watch(base: str, token: str) -> str:
    """A participant's pairing over the API, then a Viser client on it at once (through the
    server's proxy): the pairing's path."""
    view = httpx.post(f"{base}/api/me/view", headers={"Authorization": f"Bearer {token}"}, timeout=30)
    assert view.status_code == 200, view.text
    path = view.json()["path"]
    ws_base = base.replace("http://", "ws://")
    with connect(f"{ws_base}{path}", subprotocols=[f"viser-v{viser.__version__}"], max_size=None) as ws:
        ws.send(camera_report())
        first = ws.recv(timeout=30)  # the scene of the paired participant's race, not the notice
        assert isinstance(first, bytes) and len(first) > 0
    return path


def test_the_view_survives_ctrl_c_until_the_server_stops_it_and_dies_with_a_killed_server(tmp_path):
    db, port, viser_port = tmp_path / "view.db", free_port(), free_port()
    token = new_database(db)
    server = start_server_process(db, port, "--viser-port", str(viser_port))
    try:
        base = f"http://127.0.0.1:{port}"
        created = httpx.post(
            f"{base}/api/participants",
            json={"id": "vp01", "practice": 0, "trials_per_controller": 1},
            headers={"Authorization": f"Bearer {token}"},
            timeout=30,
        ).json()
        give_consent(base, created["token"])
        children = wait_for(lambda: view_children(server.pid), timeout=30, what="the view's process")
        assert len(children) == 1 and listening(viser_port)
        assert pair_and_watch(base, created["token"]).startswith("/view/ws/")
        # Ctrl-C in a terminal reaches the whole process group: the view ignores it
        os.kill(children[0], signal.SIGINT)
        time.sleep(0.5)
        assert alive(children[0]) and pair_and_watch(base, created["token"]).startswith("/view/ws/")
        stop_server_process(server)  # SIGINT to the server: it stops the view, then exits
        assert server.returncode == 0
        wait_for(lambda: not alive(children[0]), timeout=10, what="the view's process to end")
        # a server killed outright: its view sees the pipe close and ends too
        server = start_server_process(db, port, "--viser-port", str(viser_port))
        child = wait_for(lambda: view_children(server.pid), timeout=30, what="the view's process")[0]
        server.kill()
        server.wait()
        wait_for(lambda: not alive(child), timeout=15, what="the orphaned view's process to end")
        wait_for(lambda: not listening(viser_port), timeout=10, what="the Viser port to close")
    finally:
        if server.poll() is None:
            stop_server_process(server)


def test_a_dead_view_answers_503_and_the_race_goes_on(live_server_factory):
    server = live_server_factory(viser=True, settings_overrides=["trial.duration_s=2"])
    made = create_participant(server, "vp02", practice=0, trials_per_controller=1)
    auth = {"Authorization": f"Bearer {made['token']}"}
    with server.client() as http:
        assert http.post("/api/me/consent", json=consent_answer(http, headers=auth), headers=auth).is_success
        assert http.post("/api/me/view", headers=auth).status_code == 200
        process = server.state.viz._process
        os.kill(process.pid, signal.SIGKILL)
        wait_for(lambda: not server.state.viz.alive, timeout=10, what="the view to be seen dead")
        # its sender thread ends too (it must not spin with nothing to send to)
        wait_for(lambda: not server.state.viz._sender.is_alive(), timeout=10, what="the sender to end")
        refused = http.post("/api/me/view", headers=auth)
        assert refused.status_code == 503 and refused.headers["Retry-After"] == "5"
        assert "3D view" in refused.json()["detail"]
        observe = http.post("/api/sessions/vp02/observe")
        assert observe.status_code == 503
        # the race does not need the view: a trial runs to its end and is stored
        url = f"{server.ws}?token={made['token']}"
        racer = Racer(url).start()  # start, then 60 Hz input
        try:
            wait_for(
                lambda: any(t["status"] == "finished" for t in http.get("/api/trials").json()),
                timeout=60,
                what="the trial finished without a view",
            )
            session = next(s for s in http.get("/api/sessions").json() if s["participant_id"] == "vp02")
        finally:
            racer.stop()
        assert session["page"]["view"] == "none"
