"""``python -m solver`` is the ``debrisflow`` command."""

from solver.cli import main

raise SystemExit(main())
