"""Debian's chromium driven by Playwright (never ``playwright install``: it cannot download here)."""

from __future__ import annotations

from pathlib import Path

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--enable-unsafe-swiftshader"]
ARTIFACTS = Path(__file__).resolve().parents[2] / "test-artifacts"
"""Screenshots the browser tests keep (gitignored; CI may collect them)."""


def launch(playwright):
    """A headless chromium browser."""
    return playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)


def artifact(name: str) -> Path:
    """Path for a kept test artifact, its folder created."""
    ARTIFACTS.mkdir(exist_ok=True)
    return ARTIFACTS / name
