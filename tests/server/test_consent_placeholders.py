"""Unfilled placeholders of the consent text: a warning at start and on the dashboard, an error with
``--strict-consent``; the template's sections an ethics board asks for."""

from __future__ import annotations

import hashlib
import logging
import re
import subprocess
import sys
from pathlib import Path

from app.server.config import ServerSettings
from app.server.consent import TEMPLATE, find_placeholders, load_consent
from app.server.main import create_app
from tests.support.live import LiveServer, free_port, server_config

ROOT = Path(__file__).resolve().parents[2]


def bracketed(text: str) -> list[str]:
    """Every [...] of a text without Markdown links, found by scanning for brackets (no regex)."""
    found, start = [], text.find("[")
    while start != -1:
        end = text.index("]", start)
        found.append(" ".join(text[start : end + 1].split()))
        start = text.find("[", end)
    return list(dict.fromkeys(found))


def filled(text: str) -> str:
    """The template with every placeholder replaced by ordinary text."""
    for placeholder in bracketed(text):
        words = placeholder.strip("[]").split()
        pattern = r"\[" + r"\s+".join(re.escape(w) for w in words) + r"\]"
        text = re.sub(pattern, "Filled in", text)
    return text


def test_the_template_states_eligibility_payment_legal_basis_rights_and_retention():
    consent = load_consent()
    for section in (
        "Who can take part",
        "Payment",
        "The legal basis",
        "Your rights",
        "Where and for how long the data are kept",
        "How to withdraw",
        "Your copy",
    ):
        assert f"<h2>{section}</h2>" in consent.html, section
    text = " ".join(consent.text.split())
    for fact in (
        "18 years or older",
        "photosensitive epilepsy",
        "motion sickness",
        "Article 6(1)(a) of the General Data Protection Regulation",
        "data protection officer",
        "(access)",
        "(rectification)",
        "(erasure)",
        "withdraw your consent",
        "without giving a reason",
        "supervisory authority",
    ):
        assert fact in text, fact


def test_every_placeholder_of_the_template_has_the_one_form_and_is_found():
    text = TEMPLATE.read_text(encoding="utf-8")
    every = bracketed(text)  # the template has no links: every bracket is a placeholder
    assert len(every) >= 20
    assert all(p == p.upper() for p in every), [p for p in every if p != p.upper()]
    assert list(load_consent().placeholders) == every
    assert find_placeholders(filled(text)) == ()


def test_links_checkboxes_and_lower_case_brackets_are_not_placeholders():
    text = (
        "See [PDF](https://example.org/a.pdf), [the form][1], [X] done, [note], [ ] and [LAB NAME].\n\n[1]: x"
    )
    assert find_placeholders(text) == ("[LAB NAME]",)
    assert find_placeholders("[DATE OF\n   APPROVAL] and [DATE OF APPROVAL]") == ("[DATE OF APPROVAL]",)


def test_the_template_is_a_warning_in_the_log_at_start_and_on_the_dashboard(tmp_path, caplog):
    config = server_config(tmp_path)
    with caplog.at_level(logging.WARNING, logger="app.server.main"):
        create_app(config)
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "consent_template.md has 24 unfilled placeholder(s)" in warnings[0]
    assert "[NAME OF THE RESEARCHER]" in warnings[0] and "--strict-consent" in warnings[0]
    with LiveServer(server_config(tmp_path)) as server, server.client() as http:
        info = http.get("/api/dashboard/server").json()["consent"]
    assert info["name"] == "consent_template.md"
    assert info["sha256"] == hashlib.sha256(TEMPLATE.read_bytes()).hexdigest()
    assert info["placeholders"] == bracketed(TEMPLATE.read_text(encoding="utf-8"))


def test_a_filled_in_text_starts_strict_with_no_warning(tmp_path, caplog):
    form = tmp_path / "ours.md"
    form.write_text(filled(TEMPLATE.read_text(encoding="utf-8")), encoding="utf-8")
    config = server_config(tmp_path, consent=form, strict_consent=True)
    with caplog.at_level(logging.WARNING, logger="app.server.main"):
        create_app(config)
    assert [r for r in caplog.records if "placeholder" in r.getMessage()] == []
    with LiveServer(config) as server, server.client() as http:
        info = http.get("/api/dashboard/server").json()["consent"]
    assert info == {
        "name": "ours.md",
        "sha256": hashlib.sha256(form.read_bytes()).hexdigest(),
        "placeholders": [],
    }


def test_serve_strict_with_placeholders_left_exits_2_with_one_line_naming_them(tmp_path):
    form = tmp_path / "half.md"
    form.write_text("# Study\n\nRun by [NAME OF THE RESEARCHER] at Filled University.\n", encoding="utf-8")
    done = subprocess.run(
        [sys.executable, "-m", "app.cli", "serve", "--no-viser", "--port", str(free_port())]
        + ["--db", str(tmp_path / "r.db"), "--consent", str(form), "--strict-consent"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert done.returncode == 2, done.stderr
    errors = [line for line in done.stderr.splitlines() if "error" in line]
    assert len(errors) == 1 and "Traceback" not in done.stderr, done.stderr
    assert (
        "--strict-consent" in errors[0]
        and "half.md has 1 unfilled placeholder(s): [NAME OF THE RESEARCHER]" in errors[0]
    )
    assert not (tmp_path / "r.db").exists()


def test_strict_consent_is_a_serve_option_defaulting_off():
    assert ServerSettings().strict_consent is False
    help_text = subprocess.run(
        [sys.executable, "-m", "app.cli", "serve", "--help"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    ).stdout
    assert "--strict-consent" in help_text
