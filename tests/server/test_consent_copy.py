"""The participant's copy of the consent they gave, the export's single files, and bad join links."""

from __future__ import annotations

import hashlib
import re
from html import unescape

import httpx

from app.server.consent import TEMPLATE
from tests.support.join_page import consent_answer, create_participant
from tests.support.live import LiveServer, server_config


def field(page: str, name: str) -> str:
    match = re.search(rf'data-field="{name}">([^<]*)<', page)
    assert match, name
    return unescape(match.group(1))


def test_the_copy_is_the_text_agreed_to_with_its_hash_time_and_participant(live_server):
    made = create_participant(live_server, "copy01", practice=0, trials_per_controller=1)
    me = {"Authorization": f"Bearer {made['token']}"}
    with httpx.Client(base_url=live_server.http, headers=me, timeout=30) as http:
        before = http.get("/api/me/consent/copy")
        assert before.status_code == 409 and "not agreed" in before.json()["detail"]
        answer = consent_answer(http, headers=me)
        stored = http.post("/api/me/consent", json=answer).json()["consent"]
        copy = http.get("/api/me/consent/copy")
        form = http.get("/api/me/consent").json()
    assert copy.status_code == 200 and copy.headers["content-type"].startswith("text/html")
    page = copy.text
    agreed_hash = hashlib.sha256(TEMPLATE.read_bytes()).hexdigest()  # the file's bytes, hashed here
    assert field(page, "text_sha256") == agreed_hash == stored["text_sha256"]
    assert field(page, "participant") == "copy01"
    assert field(page, "agreed_at") == stored["at"]
    assert field(page, "form") == "consent_template.md (markdown)"
    assert form["html"] in page  # the very text the consent screen showed
    assert "<h2>Your rights</h2>" in page and "@media print" in page and "<script" not in page


def test_no_copy_for_a_refusal_nor_of_another_text_than_the_one_agreed_to(tmp_path):
    config = server_config(tmp_path)
    with LiveServer(config) as server:
        declined = create_participant(server, "copy02", practice=0, trials_per_controller=1)
        agreed = create_participant(server, "copy03", practice=0, trials_per_controller=1)
        for made, agree in ((declined, False), (agreed, True)):
            me = {"Authorization": f"Bearer {made['token']}"}
            with httpx.Client(base_url=server.http, headers=me, timeout=30) as http:
                assert http.post(
                    "/api/me/consent", json=consent_answer(http, agree=agree, headers=me)
                ).is_success
        refused = httpx.get(
            f"{server.http}/api/me/consent/copy", headers={"Authorization": f"Bearer {declined['token']}"}
        )
        assert refused.status_code == 409 and "not agreed" in refused.json()["detail"]
    other = tmp_path / "other.md"
    other.write_text("# Another study\n\nAnother text.\n", encoding="utf-8")
    with LiveServer(server_config(tmp_path, consent=other, port=config.port)) as server:
        moved = httpx.get(
            f"{server.http}/api/me/consent/copy", headers={"Authorization": f"Bearer {agreed['token']}"}
        )
    assert moved.status_code == 409
    assert hashlib.sha256(TEMPLATE.read_bytes()).hexdigest()[:12] in moved.json()["detail"]
    assert "ask the experimenter" in moved.json()["detail"]


def test_the_single_file_list_is_every_file_of_the_export_zip_in_both_formats(live_server):
    with live_server.client() as http:
        listed = http.get("/api/dashboard/server").json()["export_files"]
        zipped = http.get("/api/export?format=csv").headers["X-RaceLab-Export-Files"].split(",")
        stems = [name.rsplit(".", 1)[0] for name in zipped if name != "export_info.json"]
        assert listed == [f"{stem}.{fmt}" for stem in stems for fmt in ("csv", "json")]
        assert "inputs.csv" in listed and "data_dictionary.json" in listed
        for name in listed:
            assert http.get(f"/api/export/{name}").status_code == 200, name


def test_a_bad_join_link_gets_a_styled_page_that_says_what_to_do(live_server):
    create_participant(live_server, "link01", practice=0, trials_per_controller=1)
    for query, status, title in (
        ("token=not-a-token", 403, "This join link is not valid"),
        ("token=abc%20def%3Cscript%3E", 400, "This join link is damaged"),
        (f"token={'a' * 201}", 400, "This join link is damaged"),
    ):
        answer = httpx.get(f"{live_server.http}/join?{query}")
        assert answer.status_code == status, query
        assert answer.headers["content-type"].startswith("text/html")
        assert f"<h1>{title}</h1>" in answer.text and "ask the experimenter" in answer.text
        assert '<link rel="stylesheet" href="/static/css/join.css">' in answer.text
        assert "<script" not in answer.text
