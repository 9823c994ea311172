"""``python -m app.cli``: the ``racelab`` command."""

from app.cli import main

raise SystemExit(main())
