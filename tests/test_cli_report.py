"""racelab report on a study the Store wrote: the HTML's counts, rates and tests against numbers
computed here by hand, its figures beside it, one clear line for a bad database or folder, and a
look at it in chromium."""

from __future__ import annotations

import math
import re
import sqlite3
from html.parser import HTMLParser

import pytest

from app.storage.store import Store
from app.study.plans import make_plan
from tests.support.browser import artifact, launch
from tests.support.cli import racelab

PEOPLE = 6
PAIRS = 4
STALE = {
    "stale_ticks": 20,
    "stale_share": 0.2,
    "ticks": 100,
    "max_stale_share": 0.05,
    "connections": [1],
    "valid": False,
}
"""The quality record of p02's invalid trial: 20 of 100 ticks stale, judged by the 0.05 limit."""


def blocks(person: int, controller: str, rank: int) -> bool:
    """p00 blocks under mixed only; the others block under mixed on ranks 0-2 and conventional on 0-1."""
    if person == 0:
        return controller == "mixed"
    return rank < (3 if controller == "mixed" else 2)


def record(ticks: int, hidden: int) -> dict:
    """A quality record with ``hidden`` of ``ticks`` hidden, judged with a 0.25 hidden limit."""
    return {
        "stale_ticks": 0,
        "stale_share": 0.0,
        "hidden_ticks": hidden,
        "hidden_share": hidden / ticks,
        "ticks": ticks,
        "max_stale_share": 0.05,
        "connections": [1],
        "rules": {"max_stale_share": 0.05, "max_hidden_share": 0.25},
        "valid": True,
    }


@pytest.fixture(scope="module")
def study_db(tmp_path_factory):
    """6 participants x 4 paired seeds (one practice each), a withdrawn w01 and an erased d01;
    p02's first measured trial invalid (stale input) and repeated."""
    path = tmp_path_factory.mktemp("report") / "study.db"
    store = Store(path)
    started = dict(
        opponent_kind="human", settings={"trial": {"duration_s": 20.0, "dt": 0.2}}, input_source="browser"
    )
    try:
        for number in range(PEOPLE + 2):
            person = f"p{number:02d}" if number < PEOPLE else ("w01" if number == PEOPLE else "d01")
            plan = make_plan(number, practice=1, trials_per_controller=PAIRS, seed=number)
            store.create_participant(person, plan=plan, notes=f"notes of {person}")
            seeds = sorted({i["seed"] for i in plan["trials"] if not i["practice"]})
            for item in plan["trials"]:
                args = dict(
                    participant_id=person,
                    plan_index=item["index"],
                    practice=item["practice"],
                    controller=item["controller"],
                    seed=item["seed"],
                    code_version="test-1",
                    **started,
                )
                if person == "p02" and item["index"] == 1:  # invalid, then raced again
                    trial_id = store.start_trial(**args)
                    store.finish_trial(
                        trial_id,
                        outcome="overtaken",
                        time_s=20.0,
                        final_gap=1.0,
                        lateness=None,
                        input_health=STALE,
                        mpc=None,
                        invalid_reason="stale",
                    ).result()
                trial_id = store.start_trial(**args)
                rank = seeds.index(item["seed"]) if not item["practice"] else -1
                won = not item["practice"] and blocks(number, item["controller"], rank)
                if person == "w01":
                    won = item["controller"] == "conventional"
                store.finish_trial(
                    trial_id,
                    outcome="blocked" if won else "overtaken",
                    time_s=20.0,
                    final_gap=1.0,
                    lateness=None,
                    input_health=record(100, 10 if person == "p03" else 0),
                    mpc=None,
                )
            store.update_participant(person, status="done").result()
        store.update_participant("w01", status="withdrawn").result()
        store.erase_participant_data("d01").result()
        store.flush()
    finally:
        store.close()
    return path


class Cells(HTMLParser):
    """Text of every element with a data-* attribute, by that attribute's name=value."""

    def __init__(self):
        super().__init__()
        self.found: dict[str, str] = {}
        self.images: list[str] = []
        self._open: list[tuple[str, str]] = []

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.images.append(dict(attrs)["src"])
        keys = [f"{k}={v}" for k, v in attrs if k.startswith("data-")]
        self._open.append((tag, keys[0] if keys else ""))
        if keys:
            self.found[keys[0]] = ""

    def handle_endtag(self, tag):
        while self._open:
            name, key = self._open.pop()
            if name == tag:
                break

    def handle_data(self, data):
        for _, key in self._open:
            if key:
                self.found[key] += data


def sign_test_p(up: int, down: int) -> float:
    """Two-sided exact binomial p of ``up`` against ``down`` at 1/2, by hand."""
    n, k = up + down, min(up, down)
    return min(1.0, 2 * sum(math.comb(n, i) for i in range(k + 1)) / 2**n)


def test_the_report_states_the_studys_numbers(capsys, study_db, tmp_path):
    out = tmp_path / "report"
    code, said, err = racelab(capsys, "report", "--db", str(study_db), "--out", str(out))
    assert code == 0, err
    assert "report.html" in said
    page = (out / "report.html").read_text(encoding="utf-8")
    assert "http://" not in page and "https://" not in page and "<script" not in page  # offline
    assert "; measured trials alternate the controllers, each start seed" in page  # make_plan's default order
    cells = Cells()
    cells.feed(page)

    # participants: 6 done, 1 withdrawn, 1 deleted (its tombstone)
    assert cells.found["data-status=done"] == "6 done"
    assert cells.found["data-status=withdrawn"] == "1 withdrawn"
    assert cells.found["data-status=deleted"] == "1 deleted"
    trials_each = 1 + 2 * PAIRS
    for number in range(PEOPLE):
        person = f"p{number:02d}"
        stored = trials_each + (person == "p02")
        assert cells.found[f"data-stored={person}"] == str(stored)
        assert cells.found[f"data-counted={person}"] == str(2 * PAIRS)
    assert cells.found["data-counted=w01"] == "0" and cells.found["data-stored=d01"] == "0"
    excluded = cells.found["data-role=exclusions"]
    # w01's 9, p02's invalid one, 1 practice each of 6: 16
    assert excluded.startswith(
        "excluded 16 trial(s): 9 of withdrawn participant(s) w01; 1 invalid; 6 practice"
    )

    # the blocking rates by participant
    key = "blocking_conventional_mixed"
    ups = downs = 0
    for number in range(PEOPLE):
        person = f"p{number:02d}"
        rate = {c: sum(blocks(number, c, r) for r in range(PAIRS)) for c in ("conventional", "mixed")}
        for side, controller in (("first", "conventional"), ("second", "mixed")):
            k = rate[controller]
            assert cells.found[f"data-cell={key}:{person}:{side}"] == f"{100 * k / PAIRS:.1f} % ({k}/{PAIRS})"
        ups += rate["mixed"] > rate["conventional"]
        downs += rate["mixed"] < rate["conventional"]
    assert (ups, downs) == (6, 0)
    tests = re.search(rf'<table data-role="tests-{key}">(.*?)</table>', page, re.S).group(1)
    assert f"{ups} up, {downs} down" in tests
    assert f"{sign_test_p(ups, downs):.4f}" in tests  # 2 / 2^6 = 0.03125

    # data quality: the invalid trial is left out as invalid by max_stale_share
    assert cells.found["data-role=by-rule"].endswith("max_stale_share 1")
    conn = sqlite3.connect(study_db)
    invalid_id = conn.execute("SELECT id FROM trials WHERE status = 'invalid'").fetchone()[0]
    assert cells.found[f"data-trial-excluded={invalid_id}"] == "invalid"
    assert "<td>10.0 %</td>" in page  # p03's hidden share

    # figures beside it, linked relatively, as SVG and PNG
    assert cells.images and all(not src.startswith(("/", "http")) for src in cells.images)
    for src in cells.images:
        assert (out / src).is_file() and (out / src).with_suffix(".png").is_file()
    assert f"figures/paired_{key}.svg" in cells.images


def test_the_report_in_chromium(capsys, study_db, tmp_path):
    from playwright.sync_api import sync_playwright

    out = tmp_path / "report"
    assert racelab(capsys, "report", "--db", str(study_db), "--out", str(out))[0] == 0
    with sync_playwright() as playwright:
        browser = launch(playwright)
        try:
            page = browser.new_page(viewport={"width": 1200, "height": 900})
            page.goto((out / "report.html").as_uri())
            page.wait_for_selector("#analysis img")
            widths = page.eval_on_selector_all("img", "imgs => imgs.map(i => i.naturalWidth)")
            assert widths and all(w > 0 for w in widths)  # every figure loaded from its file
            page.screenshot(path=str(artifact("report.png")), full_page=True)
        finally:
            browser.close()


def test_a_bad_database_or_folder_is_one_line(capsys, tmp_path, study_db):
    code, _, err = racelab(capsys, "report", "--db", str(tmp_path / "none.db"), "--out", str(tmp_path))
    assert code == 2 and len(err.splitlines()) == 1 and "no database" in err
    other = tmp_path / "other.db"
    sqlite3.connect(other).execute("create table x (a)").connection.close()
    code, _, err = racelab(capsys, "report", "--db", str(other), "--out", str(tmp_path / "r"))
    assert code == 2 and len(err.splitlines()) == 1 and "is not a RaceLab database" in err
    a_file = tmp_path / "a-file"
    a_file.write_text("not a folder")
    code, _, err = racelab(capsys, "report", "--db", str(study_db), "--out", str(a_file / "r"))
    assert code == 2 and len(err.splitlines()) == 1
    assert err.startswith(f"racelab report: error: cannot write the report into {a_file / 'r'}: ")


def test_no_figure_shows_a_withdrawn_participants_trial(capsys, study_db, tmp_path):
    conn = sqlite3.connect(study_db)
    trial = conn.execute("SELECT id FROM trials WHERE participant_id = 'w01' LIMIT 1").fetchone()[0]
    code, _, err = racelab(
        capsys, "figures", "--trial", str(trial), "--db", str(study_db), "--out", str(tmp_path)
    )
    assert code == 2 and len(err.splitlines()) == 1
    assert f"trial {trial} is of participant w01, who withdrew" in err
