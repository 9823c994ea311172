"""Per-test CPU of everything a test starts (chromium's processes, servers, subprocesses): a pytest
plugin, off unless asked for.

    .venv/bin/python -m pytest -p tests.support.cpu_profile -n 2 --dist loadgroup
    .venv/bin/python -m tests.support.cpu_profile [--top N]     # the table of the last run

Each pytest process (each xdist worker) moves itself into a cpuacct cgroup of its own (cgroup v1,
``/sys/fs/cgroup/cpuacct/racelab-<worker>``; root only), so every process it starts is counted
with it, and records the cgroup's CPU [s] and the wall time [s] of each test, setup and teardown
included. A process that outlives its test is counted with the next one. The records go to
``test-artifacts/cpu_profile/<worker>.json`` (a run starts by removing the last run's).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections import defaultdict
from pathlib import Path

import pytest

CPUACCT = Path("/sys/fs/cgroup/cpuacct")
OUT = Path(__file__).resolve().parents[2] / "test-artifacts" / "cpu_profile"

_group: Path | None = None
_records: dict[str, tuple[float, float]] = {}


def _worker() -> str:
    return os.environ.get("PYTEST_XDIST_WORKER", "main")


def _usage_s() -> float:
    assert _group is not None
    return int((_group / "cpuacct.usage").read_text()) / 1e9


def pytest_configure(config: pytest.Config) -> None:
    global _group
    group = CPUACCT / f"racelab-{_worker()}"
    try:
        group.mkdir(exist_ok=True)
        (group / "cgroup.procs").write_text(str(os.getpid()))
    except OSError as error:
        raise pytest.UsageError(
            f"tests.support.cpu_profile needs a writable cgroup v1 cpuacct hierarchy at {CPUACCT} "
            f"(as root): {error}"
        ) from None
    _group = group
    OUT.mkdir(parents=True, exist_ok=True)
    if _worker() == "main":  # the run's first process (xdist's controller): no stale worker's file
        for stale in OUT.glob("*.json"):
            stale.unlink()


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None):
    cpu, wall = _usage_s(), time.monotonic()
    try:
        return (yield)
    finally:
        _records[item.nodeid] = (_usage_s() - cpu, time.monotonic() - wall)


def pytest_unconfigure(config: pytest.Config) -> None:
    if _group is not None and _records:
        (OUT / f"{_worker()}.json").write_text(json.dumps(_records, indent=0))


def table(records: dict[str, tuple[float, float]], top: int) -> str:
    """Per file: CPU [s], wall [s], tests; the ``top`` files by CPU, then the totals."""
    files: dict[str, list[float]] = defaultdict(lambda: [0.0, 0.0, 0])
    for nodeid, (cpu, wall) in records.items():
        entry = files[nodeid.split("::")[0]]
        entry[0] += cpu
        entry[1] += wall
        entry[2] += 1
    total_cpu = sum(cpu for cpu, _ in records.values())
    total_wall = sum(wall for _, wall in records.values())
    lines = [f"{'cpu [s]':>8} {'wall [s]':>8} {'tests':>5}  file"]
    for name, (cpu, wall, n) in sorted(files.items(), key=lambda kv: -kv[1][0])[:top]:
        lines.append(f"{cpu:8.1f} {wall:8.1f} {n:5d}  {name}")
    lines.append(f"{total_cpu:8.1f} {total_wall:8.1f} {len(records):5d}  all ({len(files)} files)")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m tests.support.cpu_profile", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--top", type=int, default=30, help="files to list (default 30)")
    args = parser.parse_args(argv)
    records: dict[str, tuple[float, float]] = {}
    for path in sorted(OUT.glob("*.json")):
        try:
            records.update({k: tuple(v) for k, v in json.loads(path.read_text()).items()})
        except (OSError, ValueError) as error:
            print(f"error: cannot read {path}: {error}", file=sys.stderr)
            return 2
    if not records:
        print(
            f"error: no records in {OUT}: run pytest with -p tests.support.cpu_profile first", file=sys.stderr
        )
        return 2
    print(table(records, args.top))
    return 0


if __name__ == "__main__":
    sys.exit(main())
