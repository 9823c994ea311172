"""A study protocol: the experimenter's design file (`racelab serve --protocol FILE`), validated.

The file (YAML: .yaml/.yml, or JSON: .json) names the controllers, the order of the trials and
its counterbalancing, the plan's sizes, the instruction screens, the primary outcome with its
analysis, the exclusion rules, the handling of pilots and the self-registration link. Every key
is optional except ``controllers``; unknown keys are mistakes. ``load_protocol`` reads it once at
start and raises ``ProtocolError`` with one line naming the file and the problem.

What the server stores (``canonical_text``) is the validated protocol with every default filled
in and the exclusion rules in force, as sorted-key JSON: the text whose SHA-256 identifies the
protocol version, so a change of the file, or of a rule in force, is a new version.
"""

from __future__ import annotations

import json
import math
import string
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from app.race.exclusion import ExclusionRules
from app.race.players import EGO_CONTROLLERS
from app.safe_markdown import render_markdown, sanitise
from app.study.plans import make_plan
from app.textfiles import read_text_file

MAX_BYTES = 200_000
"""Largest protocol file taken [bytes]."""

BLOCK_PLACEHOLDERS = ("block", "blocks", "trials", "practice", "measured")
"""Placeholders of the ``before_block`` text: the block's number (1-based) and the number of
blocks, the block's trials, its practice and its measured trials [-]."""
SCREEN_PLACEHOLDERS = ("blocks", "trials", "practice", "measured")
"""Placeholders of the ``start`` and ``end`` texts: the plan's blocks, trials, practice and
measured trials [-]."""

Controller = Literal[EGO_CONTROLLERS]  # type: ignore[valid-type]


class _Part(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)


class Instructions(_Part):
    """Markdown of the instruction screens (sanitised as the consent text is); None: no screen."""

    start: str | None = Field(None, max_length=20_000)
    """Before the first trial."""
    before_block: str | None = Field(None, max_length=20_000)
    """Before every block, the first one included (after ``start``); placeholders BLOCK_PLACEHOLDERS."""
    end: str | None = Field(None, max_length=20_000)
    """After the last trial, before the thank-you page."""


class Exclusions(_Part):
    """Exclusion rules (``app.race.exclusion.ExclusionRules``, the same names and bounds); a rule
    left out is the server's setting of the same name (a protocol sets or tightens rules; one the
    server applies is turned off there, not here)."""

    max_stale_share: Annotated[float, Field(ge=0, le=1)] | None = None
    """Share of a trial's ticks that may find the input stale before the trial is invalid [-]."""
    late_tick_ms: Annotated[float, Field(ge=0, le=10000)] | None = None
    """A tick later than this after its deadline counts as late [ms]."""
    max_late_share: Annotated[float, Field(ge=0, le=1)] | None = None
    """Share of late ticks above which the trial is out [-]."""
    max_hidden_share: Annotated[float, Field(ge=0, le=1)] | None = None
    """Share of ticks with the page hidden above which the trial is out [-]."""
    max_unfocused_share: Annotated[float, Field(ge=0, le=1)] | None = None
    """Share of ticks with the page unfocused above which the trial is out [-]."""
    max_unreported_share: Annotated[float, Field(ge=0, le=1)] | None = None
    """Share of ticks without a recent page health report above which the trial is out [-]."""
    max_connections: Annotated[int, Field(ge=1, le=1000)] | None = None
    """Page connections a trial may use [-]."""


class SelfRegistration(_Part):
    """The link ``/join/STUDY_CODE?pid=ID`` that makes a participant on first use (off by default)."""

    enabled: bool = False
    study_code: str | None = Field(None, pattern=r"^[A-Za-z0-9_-]{4,64}$")
    """4-64 characters of A-Z a-z 0-9 _ -; needed when enabled."""
    cap: int = Field(50, ge=1, le=10_000)
    """Participants the link may make at most [-]."""

    @model_validator(mode="after")
    def _code_when_enabled(self) -> SelfRegistration:
        if self.enabled and not self.study_code:
            raise ValueError("self_registration.enabled needs a study_code")
        return self


class Protocol(_Part):
    """A study's design, outcome and analysis (see the module and ``app/study/README.md``)."""

    name: str | None = Field(None, min_length=1, max_length=200)
    controllers: list[Controller] = Field(min_length=1, max_length=len(EGO_CONTROLLERS))
    order: Literal["alternating", "blocked"] = "alternating"
    counterbalancing: Literal["williams", "rotation"] = "williams"
    trials_per_controller: int = Field(20, ge=1, le=200)
    blocks_per_controller: int = Field(1, ge=1, le=50)
    practice: int = Field(2, ge=0, le=20)
    """Practice trials: at the start (alternating) or at the start of every block (blocked)."""
    instructions: Instructions = Instructions()
    primary_outcome: Literal["blocking", "clean"] = "blocking"
    """'blocking' (blocked or collision, as the paper counts) or 'clean' (blocked without collision)."""
    primary_comparison: list[Controller] | None = Field(None, min_length=2, max_length=2)
    """The two controllers the primary test compares (first, second); default the first two."""
    analysis: Literal["wilcoxon_signed_rank", "sign_test", "gee_logistic"] = "wilcoxon_signed_rank"
    """The participant-level test of ``app.race.human_analysis`` the primary outcome is judged by."""
    alpha: float = Field(0.05, gt=0, lt=1)
    exclusions: Exclusions = Exclusions()
    pilots: Literal["excluded", "included"] = "excluded"
    """Whether pilot participants' trials count in the results (the API's ?include_pilots overrides)."""
    self_registration: SelfRegistration = SelfRegistration()

    @model_validator(mode="after")
    def _consistent(self) -> Protocol:
        if len(set(self.controllers)) != len(self.controllers):
            raise ValueError("controllers: each controller may appear only once")
        if self.order == "alternating" and self.blocks_per_controller != 1:
            raise ValueError("blocks_per_controller: only a blocked order has blocks of a controller")
        if self.trials_per_controller % self.blocks_per_controller:
            raise ValueError(
                f"trials_per_controller ({self.trials_per_controller}) must split into "
                f"blocks_per_controller ({self.blocks_per_controller}) equal blocks"
            )
        if (
            self.order == "alternating"
            and self.instructions.before_block is not None
            and len(self.controllers) > 1
        ):
            raise ValueError(
                "instructions.before_block: an alternating order changes controller every trial, so every "
                "trial is a block; use a blocked order, or the start and end screens"
            )
        comparison = self.primary_comparison
        if comparison is not None:
            if comparison[0] == comparison[1]:
                raise ValueError("primary_comparison: two different controllers")
            missing = [c for c in comparison if c not in self.controllers]
            if missing:
                raise ValueError(f"primary_comparison: {', '.join(missing)} is not one of the controllers")
        elif len(self.controllers) < 2:
            raise ValueError("controllers: a comparison needs at least two")
        for key, placeholders in (
            ("start", SCREEN_PLACEHOLDERS),
            ("before_block", BLOCK_PLACEHOLDERS),
            ("end", SCREEN_PLACEHOLDERS),
        ):
            text = getattr(self.instructions, key)
            if text is not None:
                _check_placeholders(f"instructions.{key}", text, placeholders)
        return self

    @property
    def comparison(self) -> tuple[str, str]:
        """(first, second) of the primary test."""
        pair = self.primary_comparison or self.controllers[:2]
        return pair[0], pair[1]

    def plan(self, number: int, seed: int) -> dict:
        """The plan of participant ``number`` (0-based) under this protocol."""
        return make_plan(
            number,
            practice=self.practice,
            trials_per_controller=self.trials_per_controller,
            seed=seed,
            controllers=tuple(self.controllers),
            order=self.order,
            blocks_per_controller=self.blocks_per_controller,
            counterbalancing=self.counterbalancing,
        )


class ProtocolError(ValueError):
    """A protocol file that cannot be used; the message names the file and the problem."""


def _check_placeholders(where: str, text: str, allowed: tuple[str, ...]) -> None:
    try:
        fields = [name for _, name, _, _ in string.Formatter().parse(text) if name is not None]
    except ValueError as error:  # a lone brace
        raise ValueError(f"{where}: {error} (write {{{{ and }}}} for a literal brace)") from None
    unknown = sorted({name for name in fields if name not in allowed})
    if unknown:
        raise ValueError(
            f"{where}: unknown placeholder {{{unknown[0]}}}; it may use {', '.join('{' + a + '}' for a in allowed)}"
        )


def load_protocol(path: Path) -> Protocol:
    """The protocol of ``path`` (.yaml, .yml or .json), validated; ProtocolError otherwise."""
    source = Path(path)
    suffix = source.suffix.lower()
    if suffix not in (".yaml", ".yml", ".json"):
        raise ProtocolError(
            f"protocol file {source}: use a YAML (.yaml) or JSON (.json) file, not {suffix!r}"
        )
    text = read_text_file(source, what=f"protocol file {source}", max_bytes=MAX_BYTES, error=ProtocolError)
    raw = _parse(source, text, suffix)
    if not isinstance(raw, dict):
        raise ProtocolError(f"protocol file {source}: expected a mapping of keys (controllers, order, ...)")
    try:
        return Protocol.model_validate(raw)
    except ValidationError as error:
        first = error.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "the protocol"
        message = first["msg"].removeprefix("Value error, ")
        if first["type"] == "extra_forbidden":
            message = "unknown key"
        elif first["type"] == "missing":
            message = "is required"
        if not first["loc"]:  # a rule across keys names its key itself
            raise ProtocolError(f"protocol file {source}: {message}") from None
        raise ProtocolError(f"protocol file {source}: {where}: {message}") from None


def _parse(source: Path, text: str, suffix: str) -> Any:
    if suffix == ".json":
        try:
            return json.loads(text, parse_constant=_no_constant)
        except json.JSONDecodeError as error:
            raise ProtocolError(
                f"protocol file {source} is not valid JSON: {error.msg} (line {error.lineno}, column {error.colno})"
            ) from None
        except ValueError as error:
            raise ProtocolError(f"protocol file {source}: {error}") from None
    import yaml

    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        problem = getattr(error, "problem", None) or str(error)
        raise ProtocolError(f"protocol file {source} is not valid YAML: {problem}{where}") from None
    _refuse_non_finite(source, value)
    return value


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number a protocol takes")


def _refuse_non_finite(source: Path, value: Any, where: str = "") -> None:
    """YAML reads .nan and .inf as floats: a protocol takes none."""
    if isinstance(value, float) and not math.isfinite(value):
        raise ProtocolError(
            f"protocol file {source}: {where or 'a value'}: {value} is not a number a protocol takes"
        )
    if isinstance(value, dict):
        for key, item in value.items():
            _refuse_non_finite(source, item, f"{where}.{key}" if where else str(key))
    elif isinstance(value, list):
        for i, item in enumerate(value):
            _refuse_non_finite(source, item, f"{where}.{i}")


def rules_in_force(protocol: Protocol, server: ExclusionRules) -> ExclusionRules:
    """The exclusion rules a server with this protocol applies: the protocol's where it states
    them, the server's (``server``) for the rest."""
    stated = {k: v for k, v in protocol.exclusions.model_dump().items() if v is not None}
    return ExclusionRules.from_mapping({**server.model_dump(), **stated})


def canonical_text(protocol: Protocol, server: ExclusionRules) -> str:
    """The text stored and hashed: the validated protocol with defaults and the rules in force."""
    content = protocol.model_dump(mode="json")
    content["exclusions"] = rules_in_force(protocol, server).model_dump()
    content["primary_comparison"] = list(protocol.comparison)
    return json.dumps(content, sort_keys=True, ensure_ascii=False, indent=1)


def render_screen(markdown: str, values: dict[str, Any]) -> str:
    """An instruction text with its placeholders filled in, as safe HTML (the consent text's rules)."""
    return sanitise(render_markdown(markdown.format(**values)))
