"""Command-line options derived from a pydantic settings model: one statement of each setting.

Each field of the model becomes one option: ``--`` + its name with dashes unless a
:class:`~app.server.config.Flag` in its ``Annotated`` metadata names it, its docstring the help, its
bounds (``ge`` / ``le``) the option's check, a ``Literal`` its choices, a ``bool`` defaulting to
true a ``--no-NAME`` switch. Options left out keep the model's default, so the model alone says
what a default is.
"""

from __future__ import annotations

import argparse
import math
import types
import typing
from pathlib import Path

import annotated_types
from pydantic import BaseModel, ValidationError
from pydantic.fields import FieldInfo

from app.cli.types import CliError, float_in, int_at_least
from app.server.config import Flag


def flag_of(name: str, field: FieldInfo) -> str:
    """The option spelling of field ``name``: its Flag's name, else ``--name-with-dashes``."""
    flag = _flag(field)
    if flag.name:
        return flag.name
    if _base(field.annotation) is bool and field.default is True:
        return "--no-" + name.replace("_", "-")
    return "--" + name.replace("_", "-")


def add_settings_options(parser: argparse.ArgumentParser, model: type[BaseModel]) -> None:
    """Add one option per field of ``model`` to ``parser`` (their values land under the field names)."""
    for name, field in model.model_fields.items():
        flag = _flag(field)
        option = flag_of(name, field)
        base = _base(field.annotation)
        metavar = flag.metavar or option.removeprefix("--").replace("-", "_").upper()
        kwargs: dict = {"dest": name, "default": argparse.SUPPRESS, "help": _help(field)}
        if base is bool:
            kwargs["action"] = "store_false" if field.default is True else "store_true"
        elif typing.get_origin(base) is list:
            if flag.comma_list:
                kwargs["type"] = _comma_list(typing.get_args(base)[0])
            else:
                kwargs["action"] = "append"
            kwargs["metavar"] = metavar
        elif typing.get_origin(base) is typing.Literal:
            kwargs["choices"] = typing.get_args(base)
        else:
            kwargs["type"] = _value_type(base, field)
            kwargs["metavar"] = metavar
        parser.add_argument(option, **kwargs)


def settings_from_args(args: argparse.Namespace, model: type[BaseModel]) -> BaseModel:
    """The model from the parsed options (defaults for those not given).

    Raises CliError naming the option when the model's own checks refuse a value."""
    given = {name: getattr(args, name) for name in model.model_fields if hasattr(args, name)}
    try:
        return model(**given)
    except ValidationError as exc:
        error = exc.errors()[0]
        name = str(error["loc"][0]) if error["loc"] else ""
        field = model.model_fields.get(name)
        option = flag_of(name, field) if field is not None else name
        message = str(error["msg"]).removeprefix("Value error, ")
        if not name:  # a check across fields names its options itself
            raise CliError(message) from None
        raise CliError(f"argument {option}: {message}") from None


def _flag(field: FieldInfo) -> Flag:
    return next((m for m in field.metadata if isinstance(m, Flag)), Flag())


def _base(annotation):
    """``X | None`` -> X; anything else as it is."""
    if isinstance(annotation, types.UnionType) or typing.get_origin(annotation) is typing.Union:
        members = [a for a in typing.get_args(annotation) if a is not type(None)]
        if len(members) == 1:
            return members[0]
    return annotation


def _bounds(field: FieldInfo) -> tuple[float | None, float | None]:
    low = next((m.ge for m in field.metadata if isinstance(m, annotated_types.Ge)), None)
    high = next((m.le for m in field.metadata if isinstance(m, annotated_types.Le)), None)
    return low, high


def _value_type(base, field: FieldInfo):
    low, high = _bounds(field)
    if base is int:
        return int_at_least(int(low) if low is not None else -(2**63), None if high is None else int(high))
    if base is float:
        return float_in(-math.inf if low is None else float(low), math.inf if high is None else float(high))
    if base is Path:
        return Path
    return str


def _comma_list(item):
    """An argparse type: ``a,b`` -> ['a', 'b'], each checked against the item's Literal choices."""
    choices = typing.get_args(item) if typing.get_origin(item) is typing.Literal else None

    def parse(text: str) -> list[str]:
        values = [part.strip() for part in text.split(",") if part.strip()]
        unknown = [v for v in values if choices is not None and v not in choices]
        if unknown:
            raise argparse.ArgumentTypeError(f"unknown value {unknown[0]!r}; known: {', '.join(choices)}")
        return values

    return parse


def _help(field: FieldInfo) -> str:
    text = " ".join((field.description or "").split()).replace("%", "%%")
    default = field.default
    if isinstance(default, bool) or default in (None, [], ()) or "default" in text:
        return text
    shown = f"{default:g}" if isinstance(default, float) else str(default)
    return f"{text} (default {shown})"
