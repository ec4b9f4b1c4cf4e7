"""``python -m solver`` is the ``debrisflow`` command."""

import sys

from solver.cli import main

sys.exit(main())
