"""The 3D view's websocket through the server (``app.server.routers.view_proxy``), with a real
uvicorn server, its real Viser process and real websocket clients.

What must hold: nothing reaches Viser without a pairing the server issued (an observer's once);
a frame over 4 KiB, a flood and every message type but the views' own are stopped at the server;
the Viser port itself takes no connection but the server's, on loopback.
"""

from __future__ import annotations

import logging
import socket

import httpx
import msgspec
import pytest
import viser
import zstandard
from viser import _messages
from websockets.exceptions import ConnectionClosed, InvalidStatus

from app.bench.server_load import camera_report
from app.server.routers.view_proxy import FLOOD_CLOSE, VIEW_BURST, forwarded, message_type
from app.viz.live import UNPAIRED_NOTICE
from tests.support.join_page import consent_answer, create_participant, wait_for
from tests.support.sockets import connect

PROTOCOL = f"viser-v{viser.__version__}"


def frame(message: _messages.Message) -> bytes:
    """A client message as viser's web client sends it: the message's fields and its type, msgpack."""
    return msgspec.msgpack.encode(message.as_serializable_dict())


def scene_messages(window: bytes) -> list[dict]:
    """The messages of one of Viser's frames to a browser: [8 bytes size, 8 bytes compressed size,
    zstd msgpack {"messages": [...]}, binary buffers] (viser's ``_message_producer``)."""
    size, packed = int.from_bytes(window[:8], "little"), int.from_bytes(window[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(window[16 : 16 + packed], max_output_size=size)
    return msgspec.msgpack.decode(inner)["messages"]


def notice(message: dict) -> bool:
    """Whether a scene message is the label a client that is no participant's sees."""
    props = message.get("props")
    return (
        message.get("type") == "LabelMessage"
        and isinstance(props, dict)
        and props.get("text") == UNPAIRED_NOTICE
    )


def share_request() -> bytes:
    return frame(_messages.ShareUrlRequest())


def gui_update() -> bytes:
    return frame(_messages.GuiUpdateMessage(uuid="top-view", updates={"value": True}))


def test_only_the_views_own_message_types_pass():
    assert message_type(share_request()) == "ShareUrlRequest"  # the field viser dispatches on
    for role in ("participant", "observer"):
        assert forwarded(camera_report(), role)
        assert not forwarded(share_request(), role)
        assert not forwarded(frame(_messages.ShareUrlDisconnect()), role)
        assert not forwarded(msgspec.msgpack.encode({"type": "FileTransferStartUpload"}), role)
        assert not forwarded(b"\xc1", role)  # not msgpack
        assert not forwarded(msgspec.msgpack.encode(["ViewerCameraMessage"]), role)  # not a map
        assert not forwarded(msgspec.msgpack.encode({"type": 7}), role)
    assert forwarded(gui_update(), "observer")  # an observer's panel toggles
    assert not forwarded(gui_update(), "participant")  # a participant's view has no panel
    assert not forwarded(camera_report(), "admin")


@pytest.fixture
def viewed(live_server_factory):
    """A server with its 3D view and a consenting participant 'px01': (server, participant token)."""
    server = live_server_factory(viser=True)
    made = create_participant(server, "px01", practice=0, trials_per_controller=1)
    with httpx.Client(base_url=server.http, headers={"Authorization": f"Bearer {made['token']}"}) as http:
        http.post("/api/me/consent", json=consent_answer(http)).raise_for_status()
    return server, made["token"]


def view_path(server, token: str) -> str:
    answer = httpx.post(
        f"{server.http}/api/me/view", headers={"Authorization": f"Bearer {token}"}, timeout=30
    )
    assert answer.status_code == 200, answer.text
    return answer.json()["path"]


def observer_path(server) -> str:
    with server.client() as http:
        answer = http.post("/api/sessions/px01/observe")
    assert answer.status_code == 200, answer.text
    return answer.json()["path"]


def ws_url(server, path: str) -> str:
    return f"ws://127.0.0.1:{server.config.port}{path}"


def refused(url: str) -> int:
    """The HTTP status a websocket handshake to ``url`` is refused with."""
    with pytest.raises(InvalidStatus) as refusal, connect(url, subprotocols=[PROTOCOL], open_timeout=30):
        pass
    return refusal.value.response.status_code


def test_a_view_without_a_pairing_the_server_issued_is_refused(viewed):
    server, token = viewed
    for path in (
        "/view/ws/",
        "/view/ws/not-a-pairing-id-at-all",
        f"/view/ws/{token}",  # the participant's own token is not a pairing
        f"/view/ws/{server.token}",  # nor is the experimenter's
        "/view/ws/" + "A" * 24,
    ):
        assert refused(ws_url(server, path)) in (403, 404), path
    assert server.state.viz.clients("px01") == 0


def test_a_view_through_the_server_gets_its_participants_scene(viewed):
    server, token = viewed
    with connect(ws_url(server, view_path(server, token)), subprotocols=[PROTOCOL], max_size=None) as ws:
        assert ws.subprotocol == PROTOCOL  # viser's version check sees the client's protocol
        ws.send(camera_report())
        assert isinstance(ws.recv(timeout=30), bytes)
        wait_for(lambda: server.state.viz.clients("px01") == 1, timeout=30, what="px01's view")
    wait_for(lambda: server.state.viz.clients("px01") == 0, timeout=30, what="the view to leave")


def test_an_observer_pairing_is_used_once(viewed):
    server, _ = viewed
    path = observer_path(server)
    with connect(ws_url(server, path), subprotocols=[PROTOCOL], max_size=None) as ws:
        ws.send(camera_report())
        wait_for(lambda: server.state.viz.observers("px01") == 1, timeout=30, what="the observer")
        assert refused(ws_url(server, path)) == 403  # a second use, while the first watches
    wait_for(lambda: server.state.viz.observers("px01") == 0, timeout=30, what="the observer to leave")
    assert refused(ws_url(server, path)) == 403  # and after it left


def test_an_oversized_frame_closes_the_view_with_1009(viewed):
    server, token = viewed
    with connect(ws_url(server, view_path(server, token)), subprotocols=[PROTOCOL], max_size=None) as ws:
        ws.send(camera_report())
        ws.send(b"\x80" * (64 * 1024))
        with pytest.raises(ConnectionClosed) as closed:
            while True:
                ws.recv(timeout=30)
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 1009


def test_a_flood_closes_the_view_with_1008(viewed):
    server, token = viewed
    report = camera_report()
    url = ws_url(server, view_path(server, token))
    with (
        connect(url, subprotocols=[PROTOCOL], max_size=None) as ws,
        pytest.raises(ConnectionClosed) as closed,
    ):
        for _ in range(int(VIEW_BURST) + 10 * FLOOD_CLOSE):
            ws.send(report)
        while True:
            ws.recv(timeout=30)
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 1008


def test_share_requests_stop_at_the_server(viewed, caplog):
    server, token = viewed
    caplog.set_level(logging.INFO, logger="app.server.routers.view_proxy")
    with connect(ws_url(server, view_path(server, token)), subprotocols=[PROTOCOL], max_size=None) as ws:
        for _ in range(50):
            ws.send(share_request())
        ws.send(gui_update())  # a participant's view has no panel
        ws.send(camera_report())
        wait_for(lambda: server.state.viz.clients("px01") == 1, timeout=30, what="px01's view")
    wait_for(
        lambda: "dropped from a participant view: ShareUrlRequest 50, GuiUpdateMessage 1" in caplog.text,
        timeout=30,
        what="the proxy's account of what it dropped",
    )


def test_the_viser_port_takes_no_connection_but_the_servers_on_loopback(viewed):
    server, token = viewed
    port = server.state.viz.port
    others = ["127.0.0.2"]  # another address of this machine: not the one Viser listens on
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.connect(("192.0.2.1", 9))  # no packet is sent: this only picks the outgoing address
            address = probe.getsockname()[0]
            if not address.startswith("127."):
                others.append(address)
        except OSError:
            pass
    for address in others:
        with socket.socket() as s:
            s.settimeout(10)
            assert s.connect_ex((address, port)) != 0, address
    # on loopback, a pairing the server issued is still no way in without the server's secret
    path = view_path(server, token).replace("/view/ws/", "/pair/")
    with connect(f"ws://127.0.0.1:{port}{path}", subprotocols=[PROTOCOL], max_size=None) as ws:
        ws.send(camera_report())
        wait_for(
            lambda: any(notice(m) for m in scene_messages(ws.recv(timeout=30))),
            what="the notice",
        )
    assert server.state.viz.clients("px01") == 0
