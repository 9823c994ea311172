"""The server's shared state: what every request handler may reach, typed."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from app.live.manager import SessionManager
from app.live.questionnaires import QuestionnaireGate
from app.server.config import ServerSettings
from app.server.consent import ConsentText
from app.server.registration import RegistrationBudget
from app.storage.store import Store
from app.study.plans import protocol_plan
from app.study.protocol import Protocol
from app.study.versions import ProtocolLibrary

if TYPE_CHECKING:  # the view's process module starts Viser: imported only when the view runs
    from app.viz.view_process import ViewProcess


@dataclass
class AppState:
    """The store, the live sessions and the settings of one running server (``app.state.racelab``)."""

    config: ServerSettings
    store: Store
    sessions: SessionManager
    consent: ConsentText
    """The consent text participants read (``racelab serve --consent``)."""
    viser_port: int | None = None
    """The port Viser listens on (it may move to the next free one); None without the view."""
    viz: ViewProcess | None = None
    new_experimenter_token: str | None = None
    """The experimenter token made at this start, shown once; None when one was stored."""
    questionnaires: QuestionnaireGate | None = None
    """The questionnaires asked between races (``racelab serve --questionnaires``) against the answers."""
    protocol: Protocol | None = None
    """The protocol file's protocol (``--protocol``), None without one."""
    protocol_version: dict | None = None
    """Its stored version (``Store.protocol``): plans made now name it."""
    protocols: ProtocolLibrary | None = None
    """Every stored protocol version, for the sessions' instruction screens."""
    registrations: RegistrationBudget = field(default_factory=RegistrationBudget)
    """Visits of the self-registration link (rate limited)."""

    def protocol_plan(self, number: int, seed: int) -> dict:
        """Participant ``number``'s plan under the server's protocol, naming its stored version."""
        if self.protocol is None or self.protocol_version is None:
            raise RuntimeError("this server runs no protocol (racelab serve --protocol FILE)")
        return protocol_plan(self.protocol, self.protocol_version["version"], number, seed)
