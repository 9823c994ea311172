"""The questionnaire file: its format, its checks, the shipped templates, and each answer's check.

A file (YAML ``.yaml``/``.yml`` or JSON ``.json``) holds ``questionnaires``, each with an ``id``,
a ``title``, an optional ``intro``, ``when`` it is asked (``after_trial``, ``after_block`` or
``end``), ``practice`` (also after practice trials / blocks; default false), its ``items`` and
optional ``scores`` (the mean of some numeric items, such as the raw TLX). Items are ``likert``
(``points`` 2-11 with ``anchors``: the two ends' labels or one per point), ``slider`` (0-100 in
``step`` units, the two ends' ``anchors``), ``choice`` (``options``) and ``text`` (``max_length``
characters); each is ``required`` (default) or not. ``README.md`` beside this file documents it.

The file is checked whole at start; the first mistake is one ``QuestionnaireError`` naming the
file, the questionnaire and item, and the problem. Each questionnaire's SHA-256 is that of its
checked definition (canonical JSON, defaults filled in), so it changes with what is asked, not
with comments or layout, and every answer carries it.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from app.textfiles import read_text_file

TEMPLATES_DIR = Path(__file__).resolve().parent / "templates"
"""The shipped questionnaire files."""

TEMPLATES = {"nasa-tlx": TEMPLATES_DIR / "nasa_tlx.yaml", "robot": TEMPLATES_DIR / "robot_behaviour.yaml"}
"""Names ``racelab serve --questionnaires`` takes for the shipped files: raw NASA-TLX, the robot's behaviour."""

MAX_FILE_BYTES = 200_000
"""Largest questionnaire file taken [bytes]."""

WHEN = ("after_trial", "after_block", "end")
"""When a questionnaire is asked: after each trial, after each block of a controller, at the end."""

SLIDER_MIN, SLIDER_MAX = 0.0, 100.0
"""A slider's range [-]."""

Id = Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]{0,39}$")]
"""An id: a lower-case letter, then up to 39 of a-z, 0-9 and '_'."""
Text = Annotated[str, Field(min_length=1, max_length=600)]
Label = Annotated[str, Field(min_length=1, max_length=80)]


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class _Item(_Spec):
    id: Id
    text: Text
    """The question or statement, in plain words."""
    required: bool = True


class LikertItem(_Item):
    """``points`` ordered answers 1..points; ``anchors``: the two ends' labels, or one per point."""

    kind: Literal["likert"]
    points: int = Field(ge=2, le=11)
    anchors: list[Label]

    @model_validator(mode="after")
    def _anchors_fit(self) -> LikertItem:
        if len(self.anchors) not in (2, self.points):
            raise ValueError(
                f"anchors: give 2 labels (the ends) or {self.points} (one per point), not {len(self.anchors)}"
            )
        return self


class SliderItem(_Item):
    """A value from 0 to 100 in ``step`` units; ``anchors``: the labels of 0 and of 100."""

    kind: Literal["slider"]
    anchors: list[Label] = Field(min_length=2, max_length=2)
    step: float = Field(1.0, gt=0, le=50)

    @model_validator(mode="after")
    def _step_divides(self) -> SliderItem:
        steps = (SLIDER_MAX - SLIDER_MIN) / self.step
        if abs(steps - round(steps)) > 1e-9:
            raise ValueError(f"step: {self.step:g} does not divide the slider's 0-100 range")
        return self


class ChoiceItem(_Item):
    """One of ``options`` (distinct labels), stored as its label."""

    kind: Literal["choice"]
    options: list[Label] = Field(min_length=2, max_length=20)

    @model_validator(mode="after")
    def _distinct(self) -> ChoiceItem:
        if len(set(self.options)) != len(self.options):
            raise ValueError("options: every option must be different")
        return self


class TextItem(_Item):
    """Free text of at most ``max_length`` characters."""

    kind: Literal["text"]
    max_length: int = Field(500, ge=1, le=5000)


Item = Annotated[LikertItem | SliderItem | ChoiceItem | TextItem, Field(discriminator="kind")]


class Score(_Spec):
    """A derived score: the unweighted mean of numeric items (e.g. the raw TLX)."""

    id: Id
    label: Label
    mean_of: list[Id] = Field(min_length=2)


class Questionnaire(_Spec):
    """One questionnaire: what it asks and when."""

    id: Id
    title: Label
    intro: Text | None = None
    when: Literal["after_trial", "after_block", "end"]
    practice: bool = False
    """Also asked after practice trials (after_trial) or practice blocks (after_block)."""
    items: list[Item] = Field(min_length=1, max_length=60)
    scores: list[Score] = []

    @model_validator(mode="after")
    def _ids_fit(self) -> Questionnaire:
        ids = [item.id for item in self.items]
        twice = sorted({i for i in ids if ids.count(i) > 1})
        if twice:
            raise ValueError(f"items: the item id {twice[0]!r} is used twice")
        numeric = {item.id for item in self.items if item.kind in ("likert", "slider")}
        for score in self.scores:
            if score.id in ids:
                raise ValueError(f"scores: the score id {score.id!r} is also an item's id")
            unknown = [i for i in score.mean_of if i not in numeric]
            if unknown:
                raise ValueError(
                    f"scores: {score.id!r} averages {unknown[0]!r}, which is not a likert or slider item here"
                )
        return self

    def item(self, item_id: str) -> LikertItem | SliderItem | ChoiceItem | TextItem | None:
        """The item with this id, or None."""
        return next((item for item in self.items if item.id == item_id), None)

    def definition(self) -> dict[str, Any]:
        """The checked definition as JSON values (defaults filled in): what is hashed and stored."""
        return self.model_dump(mode="json")

    def sha256(self) -> str:
        """SHA-256 (hex) of the canonical JSON of ``definition()``."""
        text = json.dumps(self.definition(), sort_keys=True, separators=(",", ":"), ensure_ascii=False)
        return hashlib.sha256(text.encode("utf-8")).hexdigest()


class _File(_Spec):
    questionnaires: list[Questionnaire] = Field(min_length=1, max_length=20)


class QuestionnaireError(ValueError):
    """A questionnaire file that cannot be used; the message names the file, where, and the problem."""


@dataclass(frozen=True)
class Loaded:
    """A checked questionnaire with its hash and the file it came from."""

    questionnaire: Questionnaire
    sha256: str
    source: str


def load_questionnaires(spec: str | Path | None) -> tuple[Loaded, ...]:
    """The questionnaires of ``spec``: None (none asked), a file, a shipped template's name
    (``TEMPLATES``), or several of these separated by commas, in that order.

    QuestionnaireError naming the file and the problem; a questionnaire id used twice is one too.
    """
    if spec is None or str(spec).strip() == "":
        return ()
    text = str(spec)
    sources = [text] if Path(text).is_file() else [part.strip() for part in text.split(",")]
    loaded: list[Loaded] = []
    for source in sources:
        path = TEMPLATES.get(source)
        if path is None:
            path = Path(source)
            if not path.is_file():
                names = ", ".join(TEMPLATES)
                raise QuestionnaireError(
                    f"questionnaire file {source}: no such file, and not a shipped template ({names})"
                )
        for questionnaire in read_file(path):
            clash = next((q for q in loaded if q.questionnaire.id == questionnaire.id), None)
            if clash is not None:
                raise QuestionnaireError(
                    f"questionnaire file {path}: questionnaire {questionnaire.id!r} is also in {clash.source}; "
                    "every questionnaire needs its own id"
                )
            loaded.append(Loaded(questionnaire, questionnaire.sha256(), str(path)))
    return tuple(loaded)


def read_file(path: Path) -> list[Questionnaire]:
    """The checked questionnaires of one file (YAML or JSON by its extension)."""
    where = f"questionnaire file {path}"
    suffix = path.suffix.lower()
    if suffix not in (".yaml", ".yml", ".json"):
        raise QuestionnaireError(
            f"{where}: use a YAML (.yaml) or JSON (.json) file, not {suffix or 'no extension'!r}"
        )
    text = read_text_file(path, what=where, max_bytes=MAX_FILE_BYTES, error=QuestionnaireError)
    raw = _parse(text, suffix, where)
    if not isinstance(raw, dict):
        raise QuestionnaireError(f"{where}: the file must hold a mapping with a 'questionnaires' list")
    try:
        return list(_File.model_validate(raw).questionnaires)
    except ValidationError as error:
        errors = error.errors()  # a misspelt field before the field it then lacks
        first = next((e for e in errors if e["type"] == "extra_forbidden"), errors[0])
        raise QuestionnaireError(f"{where}: {_place(raw, first['loc'])}{_message(first)}") from None


def _parse(text: str, suffix: str, where: str) -> Any:
    if suffix == ".json":
        try:
            return json.loads(text, parse_constant=_no_constant)
        except json.JSONDecodeError as error:
            raise QuestionnaireError(f"{where}: malformed JSON at line {error.lineno}: {error.msg}") from None
        except ValueError as error:
            raise QuestionnaireError(f"{where}: {error}") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark is not None else ""
        problem = getattr(error, "problem", None) or str(error).splitlines()[0]
        raise QuestionnaireError(f"{where}: malformed YAML{at}: {problem}") from None


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number a questionnaire takes")


def _message(error: Any) -> str:
    message = str(error["msg"]).removeprefix("Value error, ")
    if error["type"] == "extra_forbidden":
        return "is not a known field"
    if error["type"] == "missing":
        return "is missing"
    if error["type"] == "union_tag_invalid":
        return "kind must be one of likert, slider, choice, text"
    if error["type"] == "union_tag_not_found":
        return "needs a kind (likert, slider, choice or text)"
    return message


def _place(raw: dict, loc: tuple) -> str:
    """Where in the file an error is: the questionnaire and item by id (or number), then the field."""
    parts: list[str] = []
    node: Any = raw
    path = list(loc)
    i = 0
    while i < len(path):
        key = path[i]
        if key == "questionnaires" and i + 1 < len(path) and isinstance(path[i + 1], int):
            node = _index(node, "questionnaires", path[i + 1])
            parts.append(f"questionnaire {_name(node, path[i + 1])}")
            i += 2
        elif key in ("items", "scores") and i + 1 < len(path) and isinstance(path[i + 1], int):
            node = _index(node, key, path[i + 1])
            parts.append(f"{'item' if key == 'items' else 'score'} {_name(node, path[i + 1])}")
            i += 2
            if i < len(path) and path[i] in ("likert", "slider", "choice", "text"):
                i += 1  # the discriminator's tag
        else:
            rest = ".".join(str(p) for p in path[i:])
            parts.append(f"field {rest!r}" if rest else "")
            break
    text = ", ".join(p for p in parts if p)
    return f"{text}: " if text else ""


def _index(node: Any, key: str, index: int) -> Any:
    try:
        return node[key][index]
    except (KeyError, IndexError, TypeError):
        return None


def _name(node: Any, index: int) -> str:
    ident = node.get("id") if isinstance(node, dict) else None
    return f"{ident!r}" if isinstance(ident, str) else f"number {index + 1}"


def check_answer(
    item: LikertItem | SliderItem | ChoiceItem | TextItem, value: Any
) -> tuple[float | None, str | None]:
    """The answer ``value`` to ``item`` as stored: (number, text), both None for a skipped optional item.

    ValueError naming the problem: a required item left out, a likert point outside 1..points or
    not a whole number, a slider value outside 0-100, off its step or not finite, an unknown option,
    a text longer than max_length.
    """
    if isinstance(value, str) and item.kind == "text":
        value = value.strip() or None
    if value is None:
        if item.required:
            raise ValueError(f"item {item.id!r} needs an answer")
        return None, None
    if item.kind == "likert":
        if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= item.points:
            raise ValueError(f"item {item.id!r} takes a whole number from 1 to {item.points}, got {value!r}")
        return float(value), None
    if item.kind == "slider":
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"item {item.id!r} takes a number from 0 to 100, got {value!r}")
        if not SLIDER_MIN <= value <= SLIDER_MAX:
            raise ValueError(f"item {item.id!r} takes a number from 0 to 100, got {value!r}")
        units = (value - SLIDER_MIN) / item.step
        if abs(units - round(units)) > 1e-9:
            raise ValueError(f"item {item.id!r} moves in steps of {item.step:g}, got {value!r}")
        return float(value), None
    if item.kind == "choice":
        if not isinstance(value, str) or value not in item.options:
            raise ValueError(f"item {item.id!r} takes one of {item.options}, got {str(value)[:40]!r}")
        return None, value
    if not isinstance(value, str):
        raise ValueError(f"item {item.id!r} takes text, got {type(value).__name__}")
    if len(value) > item.max_length:
        raise ValueError(f"item {item.id!r} takes at most {item.max_length} characters, got {len(value)}")
    return None, value
