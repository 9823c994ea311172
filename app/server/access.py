"""Who may race: the consent rule every participant endpoint that starts or records anything applies.

(The consent text itself is ``app.server.consent``.)
"""

from __future__ import annotations

from typing import Any

WITHDRAWN_REASON = "you withdrew from the study; nothing more is recorded"
"""Why a withdrawn participant's sockets are closed and refused."""

ERASED_REASON = "your data was deleted from the study; nothing more is recorded"
"""Why the sockets of a participant whose data was erased are closed and refused."""


def consent_given(participant: dict[str, Any]) -> bool | None:
    """True or False once the participant answered the consent form, None before (and after the
    experimenter reset it: the record then holds only the ``history`` of earlier answers)."""
    record = participant.get("consent")
    return bool(record["given"]) if isinstance(record, dict) and "given" in record else None


def status_change_refusal(participant: dict[str, Any], status: str | None) -> str | None:
    """Why the experimenter may not set ``status`` now, or None when they may.

    Withdrawal and a refusal of consent are final: no status brings the participant back, only
    their new consent after ``POST /api/participants/{id}/consent/reset``. 'active' needs consent.
    """
    current = participant.get("status")
    if current == "deleted":
        return f"participant {participant['id']!r}'s data was deleted: only the tombstone is left"
    if status is None or status == current:
        return None
    if current in ("withdrawn", "declined") or consent_given(participant) is False:
        return (
            f"participant {participant['id']!r} is {current}: that is final unless they consent again "
            f"(POST /api/participants/{participant['id']}/consent/reset shows them the consent form)"
        )
    if status == "active" and consent_given(participant) is not True:
        return f"participant {participant['id']!r} has not consented: they become active by consenting"
    return None


def consent_refusal(participant: dict[str, Any]) -> str | None:
    """Why this participant may not race or be recorded now, or None when they may.

    A participant may once they consented (status 'active', later 'done'), and not after they
    declined or withdrew.
    """
    status = participant.get("status")
    if status == "deleted":
        return ERASED_REASON
    if status == "declined" or consent_given(participant) is False:
        return "the participant declined consent: nothing is recorded"
    if status == "withdrawn":
        return WITHDRAWN_REASON
    if consent_given(participant) is not True:
        return "consent is needed first: open your join link and answer the consent form"
    return None
