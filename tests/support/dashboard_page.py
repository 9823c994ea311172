"""The experimenter dashboard in chromium: a page that records its errors, and the login."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

TIMEOUT_MS = 60_000
"""Playwright's wait bound on a dashboard page [ms]."""


@contextmanager
def dashboard_page(browser, *, width: int = 1280, height: int = 720, downloads: bool = False) -> Iterator:
    """A page in its own browser context of ``width`` x ``height`` [px]; ``page.errors`` collects
    uncaught page errors and ``page.console_lines`` the console's messages."""
    context = browser.new_context(viewport={"width": width, "height": height}, accept_downloads=downloads)
    page = context.new_page()
    page.set_default_timeout(TIMEOUT_MS)
    page.errors = []
    page.console_lines = []
    page.on("pageerror", lambda error: page.errors.append(str(error)))
    page.on("console", lambda message: page.console_lines.append(message.text))
    try:
        yield page
    finally:
        context.close()


def log_in(page, server) -> None:
    """Open the dashboard of ``server`` and log in with its experimenter token."""
    page.goto(f"{server.http}/dashboard")
    page.fill("#token-input", server.token)
    page.click("#login-form button")
    page.wait_for_selector("#tab-participants:not([hidden])")
