"""The participant's own copy of the consent they gave: one self-contained, printable HTML page.

It holds the text exactly as it was agreed to (rendered and sanitised as the consent screen shows
it), the text's file name and SHA-256, the time of the consent and the participant id. It is made
only while the server runs the text the stored consent names (the same SHA-256): a copy of
another text would not be what was agreed to.
"""

from __future__ import annotations

from html import escape
from typing import Any

from app.server.consent import ConsentText

STYLE = """
body { font: 15px/1.5 system-ui, sans-serif; color: #1b1d21; max-width: 46rem; margin: 2rem auto; padding: 0 1rem; }
.record { border: 1px solid #c8ccd3; border-radius: 8px; padding: 0.8rem 1rem; background: #f5f6f8; }
.record dl { display: grid; grid-template-columns: max-content 1fr; gap: 0.2rem 1rem; margin: 0; }
.record dt { color: #5c6370; }
.record dd { margin: 0; overflow-wrap: anywhere; }
[data-field="text_sha256"] { font-family: ui-monospace, monospace; font-size: 0.85em; }
.text { margin-top: 1.5rem; }
@media print {
  body { margin: 0; max-width: none; font-size: 11pt; }
  .record { background: none; break-inside: avoid; }
  h2 { break-after: avoid; }
  a { color: inherit; }
}
"""


class CopyRefused(ValueError):
    """No copy can be made: the participant has not agreed, or the text agreed to is not the server's."""


def consent_copy(consent: ConsentText, record: Any, participant_id: str) -> str:
    """The copy's HTML page for ``participant_id``, whose stored consent ``record`` names ``consent``.

    Raises CopyRefused with the reason when the participant has not agreed, or agreed to another text.
    """
    if not isinstance(record, dict) or record.get("given") is not True:
        raise CopyRefused("there is no consent to copy: you have not agreed to take part")
    agreed = str(record.get("text_sha256") or "")
    if agreed != consent.sha256:
        raise CopyRefused(
            f"the consent you gave (SHA-256 {agreed[:12]}...) is of another text than the server "
            f"runs now ({consent.name}, SHA-256 {consent.sha256[:12]}...): ask the experimenter for your copy"
        )
    rows = (  # (field, label, value)
        ("participant", "Participant", participant_id),
        ("agreed_at", "Agreed at (UTC)", str(record.get("at") or "")),
        ("form", "Consent text", f"{record.get('form') or consent.name} ({consent.format})"),
        ("text_sha256", "SHA-256 of the text", consent.sha256),
    )
    fields = "\n".join(
        f'<dt>{escape(label)}</dt><dd data-field="{field}">{escape(value)}</dd>'
        for field, label, value in rows
    )
    return f"""<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>Your consent: {escape(participant_id)}</title>
<style>{STYLE}</style>
</head>
<body>
<section class="record">
<h1>Your copy of the consent you gave</h1>
<dl>
{fields}
</dl>
<p>The SHA-256 is the text's fingerprint: the same text always gives the same one, and any change
gives another. The experimenter's record of your consent names it too.</p>
</section>
<article class="text">
{consent.html}
</article>
</body>
</html>
"""
