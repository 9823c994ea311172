"""The live race is a package of its own: importing it brings no web framework along."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_the_live_package_imports_no_web_framework():
    probe = (
        "import json, sys\n"
        "import app.live.manager, app.live.sessions, app.live.latch, app.live.recorder, app.live.protocol, app.live.clock, app.live.questionnaires\n"
        "print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in ('fastapi', 'starlette', 'uvicorn'))))\n"
    )
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, check=True)
    assert json.loads(out.stdout) == []
