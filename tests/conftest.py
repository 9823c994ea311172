"""Fixtures every test folder may use (a live server, a real browser), the CI rule on skips, and
the markers every test gets from what it uses (tests/support/markers.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.support.browser import launch
from tests.support.ci_skips import pytest_configure  # noqa: F401  (with CI=true a skip fails the run)
from tests.support.live import LiveServer, server_config
from tests.support.markers import mark_by_use


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark each test ``server``, ``browser`` or ``slow`` by what it uses (``make test-fast`` runs
    the rest), and group the tests that share a fixture onto one xdist worker."""
    mark_by_use(items)


@pytest.fixture
def live_server(tmp_path: Path):
    """A real uvicorn server on a free port with a simulated clock and its own SQLite file."""
    with LiveServer(server_config(tmp_path)) as server:
        yield server


@pytest.fixture
def live_server_factory(tmp_path: Path):
    """Start a live server with overridden settings: ``live_server_factory(viser=True)``."""
    servers: list[LiveServer] = []

    def start(**overrides) -> LiveServer:
        server = LiveServer(server_config(tmp_path, **overrides)).__enter__()
        servers.append(server)
        return server

    yield start
    for server in servers:
        server.__exit__(None, None, None)


@pytest.fixture(scope="module")
def browser():
    """Debian's headless chromium through Playwright, shared by one test module's tests.

    Not session-wide: Playwright's sync API keeps an asyncio loop running in the main thread
    while it is open, and ``asyncio.run`` in any later test module would then fail.
    """
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        chromium = launch(playwright)
        yield chromium
        chromium.close()


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item: pytest.Item):
    """Close the pages a test opened in the module's browser when it ends: a page left open goes on
    rendering (a software-rendered 3D view takes most of a core) through the module's later tests.
    Pages of a module's fixture, opened before the test, stay."""
    chromium = getattr(item, "funcargs", {}).get("browser")
    wider = set(chromium.contexts) if chromium is not None else set()
    try:
        return (yield)
    finally:
        for context in chromium.contexts if chromium is not None else ():
            if context not in wider:
                context.close()
