"""The routers' layout: each module in app/server/routers/ is one router with one URL prefix, and
app/server/README.md's router table names every one of them with that prefix."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

from fastapi import APIRouter

ROOT = Path(__file__).resolve().parents[2]
ROUTERS = ROOT / "app" / "server" / "routers"
TABLE_ROW = re.compile(r"^\| ((?:`\w+\.py`(?:, )?)+) \| `(/[^`]*)` \|", re.M)
"""A row of the README's router table: the modules, then their prefix."""


def router_modules() -> dict[str, APIRouter]:
    found = {}
    for path in sorted(ROUTERS.glob("*.py")):
        if path.name == "__init__.py":
            continue
        module = importlib.import_module(f"app.server.routers.{path.stem}")
        found[path.name] = module.router
    return found


def test_every_router_has_one_prefix_and_every_route_lies_under_it():
    for name, router in router_modules().items():
        assert router.prefix.startswith("/") and not router.prefix.endswith("/"), name
        for route in router.routes:
            path = route.path  # type: ignore[attr-defined]
            assert path == router.prefix or path.startswith(router.prefix + "/"), (name, path)


def test_the_readme_table_names_every_router_with_its_prefix():
    text = (ROOT / "app" / "server" / "README.md").read_text()
    documented = {}
    for modules, prefix in TABLE_ROW.findall(text):
        for module in re.findall(r"`(\w+\.py)`", modules):
            documented[module] = prefix
    actual = {name: router.prefix for name, router in router_modules().items()}
    assert documented == actual
