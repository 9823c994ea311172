"""What every request body and participant id the API takes shares: strict bodies, one id pattern."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict

ID_PATTERN = r"^[A-Za-z0-9_-]{1,64}$"
"""A participant id: 1-64 of [A-Za-z0-9_-] (``app.storage.store.validate_participant_id``)."""


class StrictBody(BaseModel):
    """A request body: unknown fields and NaN or infinite numbers are refused (422)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
