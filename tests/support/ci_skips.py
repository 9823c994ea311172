"""A pytest plugin: with ``CI=true`` (as ``.ci/run`` has it) a skipped test fails the run.

A skip in CI is a test that did not run (a missing gcc, SDL or browser), so the run must not
pass on it. Locally a skip stays a skip. ``tests/conftest.py`` loads it; xfails do not count.
"""

from __future__ import annotations

import os

import pytest


def in_ci() -> bool:
    """Whether the environment says this is a CI run (CI=true, 1 or yes)."""
    return os.environ.get("CI", "").strip().lower() in ("1", "true", "yes")


class SkipsFailInCi:
    """Collects the skipped tests of one session and fails the session on them in CI."""

    def __init__(self) -> None:
        self.skipped: list[str] = []

    def pytest_runtest_logreport(self, report: pytest.TestReport) -> None:
        if report.skipped and not hasattr(report, "wasxfail"):
            self.skipped.append(report.nodeid)

    def pytest_sessionfinish(self, session: pytest.Session, exitstatus: int) -> None:
        if in_ci() and self.skipped and exitstatus == pytest.ExitCode.OK:
            session.exitstatus = pytest.ExitCode.TESTS_FAILED

    def pytest_terminal_summary(self, terminalreporter) -> None:
        if in_ci() and self.skipped:
            terminalreporter.section("CI=true: skipped tests fail the run", sep="=", red=True, bold=True)
            for nodeid in self.skipped:
                terminalreporter.line(f"not run in CI: {nodeid}")


def pytest_configure(config: pytest.Config) -> None:
    """Register one collector per session."""
    if not config.pluginmanager.has_plugin("racelab-ci-skips"):
        config.pluginmanager.register(SkipsFailInCi(), "racelab-ci-skips")
