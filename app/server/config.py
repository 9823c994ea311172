"""Deployment settings of the server (not algorithm settings: those are controllers.config)."""

from __future__ import annotations

from pathlib import Path

from pydantic import BaseModel, Field

from app.inputs.profiles import DEVICES_DIR


class ServerSettings(BaseModel):
    """Where the server listens and stores, and how its clock runs."""

    host: str = "127.0.0.1"
    """Address to bind; 127.0.0.1 unless told otherwise."""
    port: int = Field(8000, ge=0, le=65535)
    """HTTP port (0: any free port)."""
    public_url: str | None = Field(None, pattern=r"^https?://[^\s/?#]+(/[^\s?#]*)?$", max_length=500)
    """Base URL participants open for join links, e.g. http://lab-pc:8000; None: http://host:port."""
    viser_port: int = Field(8080, ge=0, le=65535)
    """Port asked of Viser; it may move to the next free one."""
    db: Path = Path("data/racelab.db")
    """SQLite file, created on first start."""
    clock: str = Field("real", pattern="^(real|simulated)$")
    """'real' (5 Hz in wall time) or 'simulated' (as fast as it can, for tests)."""
    tick_pause_ms: float = Field(2.0, ge=0, le=1000)
    """With the simulated clock: real time between two ticks [ms]."""
    countdown_s: float = Field(3.0, ge=0, le=60)
    """Countdown before each trial [s]."""
    result_s: float = Field(2.0, ge=0, le=60)
    """How long the outcome is shown before the next trial [s]."""
    max_stale_share: float = Field(0.05, ge=0, le=1)
    """Share of a trial's ticks that may find the input stale before the trial is invalid (not a
    result, repeated in the plan) [-]; stored with each trial's input health."""
    late_tick_ms: float = Field(50.0, ge=0, le=10000)
    """A tick that began more than this after its deadline counts as late (``max_late_share``) [ms]."""
    max_late_share: float | None = Field(None, ge=0, le=1)
    """Share of a trial's ticks that may come late before the trial is invalid [-]; None: not judged."""
    max_hidden_share: float | None = Field(None, ge=0, le=1)
    """Share of a trial's ticks during which the race page may be hidden (another tab or window in
    front) before the trial is invalid [-]; None: not judged."""
    max_unfocused_share: float | None = Field(None, ge=0, le=1)
    """Share of a trial's ticks during which the race page may lack the keyboard (focus) before the
    trial is invalid [-]; None: not judged."""
    max_unreported_share: float | None = Field(None, ge=0, le=1)
    """Share of a trial's ticks with no page health report of the last 3 s before the trial is
    invalid [-]; None: not judged."""
    max_connections: int | None = Field(None, ge=1, le=1000)
    """Most page connections (reloads, tabs) whose input a trial may use before it is invalid [-];
    None: not judged."""
    min_free_mib: float = Field(64.0, ge=0)
    """Free space the database's disk must have for a race to start [MiB]."""
    viser: bool = True
    """Start the Viser view."""
    devices: Path = DEVICES_DIR
    """Folder of device profiles for the server-host wheel (default: those in the package)."""
    settings_overrides: list[str] = []
    """Algorithm setting overrides, as for ``racelab sim --set``."""
    participant_view: list[str] = []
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
    consent: Path | None = None
    """Consent text participants read (Markdown or HTML file); None: the shipped template."""
