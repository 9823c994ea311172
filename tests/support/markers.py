"""The markers a test gets from what it uses, so a new test file is marked without editing it.

- ``browser``: it uses the ``browser`` fixture (directly or through another fixture), or lives in
  tests/browser/.
- ``server``: it uses a server fixture, or its module imports a helper that starts or talks to a
  server (a real uvicorn server, in process or as ``racelab serve``), or it is listed below.
- ``slow``: listed below: the long runs (benchmarks, whole studies, sweeps, figures, killed
  processes) that the inner loop (``make test-fast``) leaves to ``make test``.
- ``xdist_group``: the tests that share one of this suite's fixtures wider than a test (a
  module's browser or compiled solver, the dashboard's raced server) run on one xdist worker
  (``--dist loadgroup``), so it is built once; all other tests spread over the workers one by one.

Entries below are test files under tests/, or one test as ``file::name``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parents[1]

SERVER_FIXTURES = {"live_server", "live_server_factory", "raced"}
"""Fixtures that start a real server (tests/conftest.py, tests/dashboard/conftest.py)."""

SERVER_HELPERS = (
    "tests.support.live",
    "tests.support.racer",
    "tests.support.driver",
    "tests.support.join_page",
    "app.bench.server_load",
)
"""Modules whose helpers start a server or need one: a test module importing any is a server test."""

SERVER_TESTS = {
    "server/test_loadbench.py",  # racelab bench-server starts its own servers
    "test_cli.py::test_serve_on_a_port_in_use_fails_before_it_makes_a_database",
    "study/test_rehearsal.py",  # racelab rehearse starts its own server
}
"""Tests that start servers without importing a helper of SERVER_HELPERS."""

SLOW_TESTS = {
    "controllers/test_reference.py",
    "race/test_dask.py",
    "race/test_sweep.py",
    "race/test_pinned.py",
    "storage/test_kill.py",
    "test_cli_sweep.py",
    "test_cli_analyse.py",
    "test_figures.py",
    "test_cli.py::test_bench_quick_reports_every_promised_key",
}
"""Long runs: benchmarks, whole studies and sweeps, figures, killed processes."""


def _uses_server_helper(module: object) -> bool:
    for value in vars(module).values() if module is not None else ():
        origin = getattr(value, "__module__", None) or getattr(value, "__name__", None)
        if isinstance(origin, str) and origin.startswith(SERVER_HELPERS):
            return True
    return False


def _shared_fixture_group(item: pytest.Item, relative: str) -> str | None:
    """The xdist group of a test that uses one of the suite's fixtures wider than a test: the
    fixture's name for a session-wide one, else the test's file; None when it uses none."""
    info = getattr(item, "_fixtureinfo", None)
    group = None
    for name, definitions in info.name2fixturedefs.items() if info is not None else ():
        definition = definitions[-1]
        if not definition.baseid.startswith("tests"):
            continue  # pytest's and plugins' own (tmp_path_factory, ...) cost nothing to share
        if definition.scope == "session":
            return f"session:{name}"
        if definition.scope in ("package", "module", "class"):
            group = relative
    return group


def mark_by_use(items: list[pytest.Item]) -> None:
    """Add the ``browser``, ``server``, ``slow`` and ``xdist_group`` markers to ``items``."""
    helper_modules: dict[str, bool] = {}
    for item in items:
        path = Path(str(item.path)).resolve()
        relative = path.relative_to(TESTS).as_posix() if path.is_relative_to(TESTS) else path.name
        names = {relative, f"{relative}::{getattr(item, 'originalname', item.name)}"}
        fixtures = set(getattr(item, "fixturenames", ()))
        module = getattr(item, "module", None)
        name = getattr(module, "__name__", relative)
        if name not in helper_modules:
            helper_modules[name] = _uses_server_helper(sys.modules.get(name, module))
        if "browser" in fixtures or relative.startswith("browser/"):
            item.add_marker(pytest.mark.browser)
        if fixtures & SERVER_FIXTURES or helper_modules[name] or names & SERVER_TESTS:
            item.add_marker(pytest.mark.server)
        if names & SLOW_TESTS:
            item.add_marker(pytest.mark.slow)
        group = _shared_fixture_group(item, relative)
        if group is not None:
            item.add_marker(pytest.mark.xdist_group(group))
