"""Deployment settings of the server (not algorithm settings: those are controllers.config)."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from app.inputs.profiles import DEVICES_DIR

ViewLayer = Literal["plans", "predictions", "belief"]
"""Layers an experimenter may show participants: the ego's planned trajectories, the predicted
opponent, the belief bars."""


@dataclass(frozen=True)
class Flag:
    """How a setting is spelled on ``racelab serve`` when not ``--`` + its name with dashes.

    ``name`` is the flag; ``metavar`` its value's name in the help; ``comma_list`` reads a list
    setting from one comma-separated value, else each use of the flag appends one item."""

    name: str | None = None
    metavar: str | None = None
    comma_list: bool = False


class ServerSettings(BaseModel):
    """Where the server listens and stores, and how its clock runs.

    Each field is one option of ``racelab serve`` (``app.cli.settings_options``): its docstring is
    the option's help, its bounds the option's check, and a :class:`Flag` its spelling."""

    model_config = ConfigDict(use_attribute_docstrings=True)

    host: str = "127.0.0.1"
    """Address to bind; 127.0.0.1 unless told otherwise."""
    port: int = Field(8000, ge=0, le=65535)
    """HTTP port (0: any free port)."""
    public_url: str | None = Field(None, max_length=500)
    """Base URL participants open for join links, e.g. https://lab-pc:8000; None: http(s)://host:port."""
    viser_port: int = Field(8080, ge=0, le=65535)
    """Port asked of Viser; it may move to the next free one."""
    db: Annotated[Path, Flag(metavar="FILE")] = Path("data/racelab.db")
    """SQLite file, created on first start."""
    clock: Literal["real", "simulated"] = "real"
    """'real' (5 Hz in wall time) or 'simulated' (as fast as it can, for tests)."""
    tick_pause_ms: float = Field(2.0, ge=0, le=1000)
    """With the simulated clock: real time between two ticks [ms]."""
    countdown_s: Annotated[float, Flag("--countdown")] = Field(3.0, ge=0, le=60)
    """Countdown before each trial [s]."""
    result_s: Annotated[float, Flag("--result")] = Field(2.0, ge=0, le=60)
    """How long the outcome is shown before the next trial [s]."""
    max_stale_share: float = Field(0.05, ge=0, le=1)
    """Share of a trial's ticks that may find the input stale before the trial is invalid (not a
    result, repeated in the plan) [-]; stored with each trial's input health."""
    late_tick_ms: float = Field(50.0, ge=0, le=10000)
    """A tick that began more than this after its deadline counts as late (for max_late_share) [ms]."""
    max_late_share: float | None = Field(None, ge=0, le=1)
    """Share of a trial's ticks that may come late before the trial is invalid [-]; not judged unless set."""
    max_hidden_share: float | None = Field(None, ge=0, le=1)
    """Share of a trial's ticks during which the race page may be hidden (another tab or window in
    front) before the trial is invalid [-]; not judged unless set."""
    max_unfocused_share: float | None = Field(None, ge=0, le=1)
    """Share of a trial's ticks during which the race page may lack the keyboard (focus) before the
    trial is invalid [-]; not judged unless set."""
    max_unreported_share: float | None = Field(None, ge=0, le=1)
    """Share of a trial's ticks with no page health report of the last 3 s before the trial is
    invalid [-]; not judged unless set."""
    max_connections: int | None = Field(None, ge=1, le=1000)
    """Most page connections (reloads, tabs) whose input a trial may use before it is invalid [-];
    not judged unless set."""
    min_free_mib: float = Field(64.0, ge=0)
    """Free space the database's disk must have for a race to start [MiB]."""
    viser: bool = True
    """Start the Viser view (``--no-viser``: serve the pages and the race without it)."""
    devices: Annotated[Path, Flag(metavar="DIR")] = DEVICES_DIR
    """Folder of device profiles for the server-host wheel (default: those in the package)."""
    settings_overrides: Annotated[list[str], Flag("--set", metavar="SECTION.FIELD=VALUE")] = []
    """Algorithm setting overrides, as for ``racelab sim --set``."""
    participant_view: Annotated[list[ViewLayer], Flag(metavar="LAYERS", comma_list=True)] = []
    """What participants see besides the robots: any of 'plans', 'predictions', 'belief'
    (default none: seeing the robot's plan changes how people drive)."""
    view_host: str | None = None
    """Host name participants' pages load the 3D view from: another name of this server (another
    *site*) puts the view in its own browser process; default: the page swaps localhost and
    127.0.0.1, else uses its own host."""
    view_hz: float = Field(60.0, ge=5, le=120)
    """Rate at which the 3D views' robots and cameras are moved [1/s]."""
    view_nice: int = Field(0, ge=0, le=19)
    """Nice steps the Viser view's process runs below the server (``app.viz.view_process``)."""
    consent: Annotated[Path | None, Flag(metavar="FILE")] = None
    """Consent text participants read (Markdown or HTML file); None: the shipped template."""
    strict_consent: bool = False
    """Refuse to start while the consent text has unfilled placeholders ([LAB NAME]); without it
    they are a warning in the log and on the dashboard."""
    questionnaires: Annotated[Path | None, Flag(metavar="FILE|NAMES")] = None
    """Questionnaires asked between the races: a YAML or JSON file, or shipped templates by name
    (nasa-tlx, robot), several separated by commas; None: none asked (app/questionnaires/README.md)."""
    protocol: Annotated[Path | None, Flag(metavar="FILE")] = None
    """Study protocol (YAML or JSON; app/study/README.md): design, instruction screens, primary
    outcome and analysis, exclusions, pilots, self-registration; None: plans from the participant form."""
    tls_cert: Annotated[Path | None, Flag(metavar="FILE")] = None
    """Certificate (PEM, with its chain) to serve https and wss with; give --tls-key too."""
    tls_key: Annotated[Path | None, Flag(metavar="FILE")] = None
    """Private key (PEM) of --tls-cert."""

    @property
    def scheme(self) -> str:
        """'https' with a certificate, else 'http'."""
        return "https" if self.tls_cert is not None else "http"

    @field_validator("public_url")
    @classmethod
    def _public_url_is_a_base_url(cls, value: str | None) -> str | None:
        if value is not None and not re.fullmatch(r"https?://[^\s/?#]+(/[^\s?#]*)?", value):
            raise ValueError(
                f"must be an http(s) base URL without query, e.g. http://lab-pc:8000; got {value!r}"
            )
        return value

    @model_validator(mode="after")
    def _tls_cert_and_key_together(self) -> ServerSettings:
        if (self.tls_cert is None) != (self.tls_key is None):
            raise ValueError("--tls-cert and --tls-key go together: give both (https) or neither (http)")
        return self

    @field_validator("devices")
    @classmethod
    def _devices_is_a_folder(cls, value: Path) -> Path:
        if not Path(value).is_dir():
            raise ValueError(f"no such folder: {value}")
        return value
