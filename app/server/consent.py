"""The consent text participants read: the experimenter's Markdown or HTML file, or the shipped template.

The text is read once at start. Its SHA-256 (of the file's exact bytes, UTF-8) is what the stored
consent record names, and what an answer must carry. The page gets it rendered as safe HTML:
Markdown is rendered with raw HTML turned off, and both Markdown and HTML files go through an
allow-list sanitiser (nh3), so nothing in the file can run script on the participant's page.

Placeholders are written in one form, capitals in square brackets (``[LAB NAME]``); those left in
the text are listed (``ConsentText.placeholders``) so that the server can warn at start, or refuse
to start with ``--strict-consent``.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from pathlib import Path

from app.safe_markdown import render_markdown, sanitise
from app.textfiles import read_text_file

TEMPLATE = Path(__file__).resolve().parents[2] / "data" / "consent_template.md"
"""The shipped consent template, found from the package (not the working directory)."""

MAX_BYTES = 200_000
"""Largest consent file taken [bytes]."""

PLACEHOLDER = re.compile(r"""\[(?=[^\]]*[A-Z]{2})[A-Z0-9][A-Z0-9\s,.;:/'"&()+-]*\](?![(\[:])""")
"""An unfilled placeholder: capitals (two at least, with digits and punctuation) in square
brackets (over line breaks too), not a Markdown link's text (followed by ``(``, ``[`` or ``:``)."""


@dataclass(frozen=True)
class ConsentText:
    """One consent text: where it came from, its exact text, its hash and its safe HTML."""

    name: str
    """File name (no folder), shown to the experimenter and stored with the answer."""
    format: str
    """'markdown' or 'html'."""
    text: str
    """The file's text, exactly as read."""
    sha256: str
    """SHA-256 of the text's UTF-8 bytes (64 hex digits)."""
    html: str
    """The text rendered and sanitised for the page."""
    placeholders: tuple[str, ...] = ()
    """Unfilled placeholders (``[LAB NAME]``) in the text, each once, in order of appearance."""


def load_consent(path: Path | None = None) -> ConsentText:
    """The consent text of ``path`` (.md, .markdown, .html or .htm), or the shipped template.

    Raises ValueError with one line naming the problem: a missing, unreadable, empty, non-UTF-8 or
    oversized file, or an unknown extension.
    """
    source = Path(path) if path is not None else TEMPLATE
    suffix = source.suffix.lower()
    if suffix in (".md", ".markdown"):
        kind = "markdown"
    elif suffix in (".html", ".htm"):
        kind = "html"
    else:
        raise ValueError(f"consent file {source}: use a Markdown (.md) or HTML (.html) file, not {suffix!r}")
    text = read_text_file(source, what=f"consent file {source}", max_bytes=MAX_BYTES)
    if not text.strip():
        raise ValueError(f"consent file {source} is empty")
    html = render_markdown(text) if kind == "markdown" else text
    return ConsentText(
        name=source.name,
        format=kind,
        text=text,
        sha256=hashlib.sha256(text.encode("utf-8")).hexdigest(),  # the file's bytes: UTF-8 round-trips
        html=sanitise(html),
        placeholders=find_placeholders(text),
    )


def find_placeholders(text: str) -> tuple[str, ...]:
    """The distinct ``PLACEHOLDER`` matches of ``text``, in order of first appearance."""
    return tuple(dict.fromkeys(" ".join(match.group(0).split()) for match in PLACEHOLDER.finditer(text)))


def placeholder_warning(consent: ConsentText) -> str | None:
    """One line naming the unfilled placeholders of ``consent``, or None when there is none."""
    if not consent.placeholders:
        return None
    shown = ", ".join(consent.placeholders[:8]) + (", ..." if len(consent.placeholders) > 8 else "")
    return (
        f"the consent text {consent.name} has {len(consent.placeholders)} unfilled placeholder(s): "
        f"{shown}; fill them in and pass the file with --consent FILE"
    )
