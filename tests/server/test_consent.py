"""The consent text: read and checked at start, hashed, rendered without anything that can run."""

from __future__ import annotations

import hashlib
import re
import subprocess
import sys
from pathlib import Path

import pytest

from app.server.consent import TEMPLATE, load_consent
from tests.support.live import free_port

ROOT = Path(__file__).resolve().parents[2]

HOSTILE_HTML = """<!doctype html><html><head><style>body{display:none}</style>
<script>alert(1)</script></head><body>
<h1 onmouseover="alert(2)">Study</h1>
<p>Contact <a href="mailto:ada@example.org">Ada</a>, <a href="javascript:alert(3)">click</a>,
<a href="https://example.org" onclick="alert(4)">site</a>.</p>
<img src="x" onerror="alert(5)"><iframe src="https://example.org"></iframe>
<form action="/steal"><input name="pw"></form><svg><script>alert(6)</script></svg>
<p style="background:url(javascript:alert(7))">styled</p>
</body></html>"""


def test_the_shipped_template_is_found_from_the_package_and_has_the_usual_sections(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # not from the working directory
    consent = load_consent()
    assert consent.name == "consent_template.md" and consent.format == "markdown"
    assert consent.sha256 == hashlib.sha256(TEMPLATE.read_bytes()).hexdigest()
    for section in (
        "Who runs this study",
        "Contact",
        "Ethics approval",
        "What the study is for",
        "What you will do",
        "Risks and discomforts",
        "What data we keep",
        "Where and for how long the data are kept",
        "Taking part is voluntary",
        "How to withdraw",
        "Questions",
    ):
        assert f"<h2>{section}</h2>" in consent.html, section
    assert "withdraw at any time, without giving a reason" in consent.text
    assert "pedal" not in consent.text.lower()  # a keyboard participant reads it too


def test_an_html_file_keeps_its_text_and_loses_everything_that_can_run(tmp_path):
    path = tmp_path / "form.html"
    path.write_text(HOSTILE_HTML, encoding="utf-8")
    consent = load_consent(path)
    html = consent.html.lower()
    for gone in ("<script", "alert", "onmouseover", "onclick", "onerror", "javascript:", "<img", "<iframe"):
        assert gone not in html, gone
    for gone in ("<form", "<input", "<style", "style=", "<svg"):
        assert gone not in html, gone
    assert '<a href="mailto:ada@example.org" rel="noopener noreferrer">Ada</a>' in consent.html
    assert '<a href="https://example.org" rel="noopener noreferrer">site</a>' in consent.html
    assert "<h1>Study</h1>" in consent.html and "styled" in consent.html
    assert (
        consent.text == HOSTILE_HTML and consent.sha256 == hashlib.sha256(HOSTILE_HTML.encode()).hexdigest()
    )


def test_raw_html_in_markdown_is_shown_as_text(tmp_path):
    path = tmp_path / "form.md"
    path.write_text(
        "# Title\n\n<script>alert(1)</script>\n\n[x](javascript:alert(2)) *ok*\n", encoding="utf-8"
    )
    html = load_consent(path).html
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in html and "<script" not in html
    assert "<a" not in html and "[x](javascript:alert(2))" in html  # no link: its text as written
    assert "<em>ok</em>" in html and "<h1>Title</h1>" in html


@pytest.mark.parametrize(
    ("name", "content", "message"),
    [
        ("missing.md", None, "does not exist"),
        ("folder.md", "dir", "cannot be read"),
        ("latin1.md", b"caf\xe9", "is not UTF-8 text"),
        ("blank.html", b"  \n", "is empty"),
        ("form.pdf", b"%PDF", "use a Markdown (.md) or HTML (.html) file"),
    ],
)
def test_a_bad_consent_file_is_one_clear_error(tmp_path, name, content, message):
    path = tmp_path / name
    if content == "dir":
        path.mkdir()
    elif content is not None:
        path.write_bytes(content)
    with pytest.raises(ValueError, match=re.escape(message)):
        load_consent(path)


def test_serve_with_a_missing_consent_file_exits_2_with_one_line(tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", "app.cli", "serve", "--no-viser", "--port", str(free_port())]
        + ["--db", str(tmp_path / "r.db"), "--consent", str(tmp_path / "nope.md")],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert done.returncode == 2
    assert f"consent file {tmp_path / 'nope.md'} does not exist" in done.stderr
    assert "Traceback" not in done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert not (tmp_path / "r.db").exists()  # refused before anything was opened
