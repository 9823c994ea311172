"""The live Viser view with real Viser clients in chromium: each client sees its own participant."""

from __future__ import annotations

from urllib.parse import quote

from tests.support.join_page import consent_answer, create_participant, wait_for

POSITION = """(name) => {
  const ref = window.__viserMutable && window.__viserMutable.nodeRefFromName[name];
  return ref ? [ref.position.x, ref.position.y] : null;
}"""
NAMES = "() => window.__viserSceneTree ? Object.keys(window.__viserSceneTree.getState()) : []"


def open_viser(browser, server, path: str, *, port: int | None = None):
    """A page showing the Viser client with websocket path ``path`` on the server's port (or
    ``port``), as the participant page's iframe does."""
    port = port or server.config.port
    page = browser.new_page(viewport={"width": 480, "height": 320})
    page.goto(f"{server.http}/viser-client/?websocket={quote(f'ws://127.0.0.1:{port}{path}', safe='')}")
    return page


def pairing_path(server, made: dict) -> str:
    with server.client() as http:
        auth = {"Authorization": f"Bearer {made['token']}"}
        answer = consent_answer(http, headers=auth)
        assert http.post("/api/me/consent", json=answer, headers=auth).status_code == 200
        response = http.post("/api/me/view", headers=auth)
    assert response.status_code == 200, response.text
    body = response.json()
    assert body["path"].startswith("/view/ws/")
    return body["path"]


def test_each_viser_client_draws_only_its_own_participants_race(browser, live_server_factory):
    server = live_server_factory(viser=True)
    made = {
        pid: create_participant(server, pid, practice=0, trials_per_controller=1)
        for pid in ("viewA", "viewB")
    }
    pages = {pid: open_viser(browser, server, pairing_path(server, made[pid])) for pid in made}
    # a client on the server's machine that goes to the loopback Viser port itself, with a path
    # of its own: it did not come through the server, so it is shown only a notice
    stranger = open_viser(
        browser, server, f"/client/{'x' * 43}/participant/viewA", port=server.state.viz.port
    )
    for pid in made:
        wait_for(lambda pid=pid: server.state.viz.clients(pid), timeout=60, what=f"the client of {pid}")
    sessions = {pid: server.state.sessions.session(server.state.store.get_participant(pid)) for pid in made}
    expected = {pid: (s.state().opponent.x, s.state().opponent.y) for pid, s in sessions.items()}
    assert expected["viewA"] != expected["viewB"]  # different plan seeds, different starts
    for session in sessions.values():
        server.state.viz.update(session)
    for pid, page in pages.items():
        drawn = wait_for(
            lambda page=page: page.evaluate(POSITION, "/race/opponent"), timeout=60, what="the robot"
        )
        wait_for(
            lambda page=page, pid=pid: _near(page.evaluate(POSITION, "/race/opponent"), expected[pid]),
            timeout=30,
            what=f"{pid}'s robot where {pid}'s session has it, not the other's ({drawn})",
        )
    names = wait_for(
        lambda: "/notice" in (n := stranger.evaluate(NAMES)) and n, timeout=60, what="the notice"
    )
    assert not any(name.startswith("/race") for name in names)
    for page in (*pages.values(), stranger):
        page.close()
    wait_for(lambda: not server.state.viz.clients("viewA"), what="the client to leave")


def _near(position, expected) -> bool:
    return (
        position is not None
        and abs(position[0] - expected[0]) < 1e-4
        and abs(position[1] - expected[1]) < 1e-4
    )
