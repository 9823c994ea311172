"""The real ``racelab`` command line, run in this process (each new process costs seconds of imports)."""

from __future__ import annotations

from app.cli import main


def racelab(capsys, *args: str) -> tuple[int, str, str]:
    """(exit code, stdout, stderr) of ``racelab ARGS...``; argparse's own errors included."""
    try:
        code = main(list(args))
    except SystemExit as exit_:
        code = exit_.code
    out = capsys.readouterr()
    return code, out.out, out.err
