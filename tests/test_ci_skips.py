"""With CI=true a skipped test fails the run; without it a skip is only reported."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_pytest(tmp_path: Path, ci: str | None, *options: str) -> subprocess.CompletedProcess:
    (tmp_path / "test_sample.py").write_text(
        "import pytest\n\n"
        "def test_runs():\n    pass\n\n"
        "@pytest.mark.skip(reason='no device')\n"
        "def test_needs_a_device():\n    pass\n\n"
        "@pytest.mark.xfail(reason='known')\n"
        "def test_known_bug():\n    assert False\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    env["PYTHONPATH"] = str(ROOT)
    env["PYTEST_DISABLE_PLUGIN_AUTOLOAD"] = "1"  # only this plugin: a fast inner run
    if ci is not None:
        env["CI"] = ci
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "tests.support.ci_skips",
            "-p",
            "no:cacheprovider",
            *options,
            ".",
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )


def test_a_skip_fails_the_run_in_ci(tmp_path):
    done = run_pytest(tmp_path, "true")
    assert done.returncode == 1, done.stdout
    assert "not run in CI: test_sample.py::test_needs_a_device" in done.stdout
    assert "test_known_bug" not in done.stdout.split("skipped tests fail the run")[1]


def test_a_skip_is_only_reported_outside_ci(tmp_path):
    done = run_pytest(tmp_path, None)
    assert done.returncode == 0, done.stdout
    assert "1 skipped" in done.stdout and "not run in CI" not in done.stdout


def test_a_skip_fails_the_run_in_ci_with_parallel_workers(tmp_path):
    done = run_pytest(tmp_path, "true", "-p", "xdist", "-n", "2")  # as make test runs the suite
    assert done.returncode == 1, done.stdout
    assert "not run in CI: test_sample.py::test_needs_a_device" in done.stdout
