"""Storage: one SQLite file (sqlite-utils, WAL, one writer thread) for participants, trials and studies."""

from app.storage.schema import COLUMNS, MIGRATIONS
from app.storage.store import SIM_PARTICIPANT, Store, validate_participant_id
from app.storage.study_sink import StudySink, current_code_version
from app.storage.tokens import hash_token, new_token

__all__ = [
    "COLUMNS",
    "MIGRATIONS",
    "SIM_PARTICIPANT",
    "Store",
    "StudySink",
    "current_code_version",
    "hash_token",
    "new_token",
    "validate_participant_id",
]
