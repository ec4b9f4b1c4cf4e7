"""``python -m solver`` is the ``debrisflow`` command."""

from solver.cli import main
from solver.teardown import quick_exit

quick_exit(main())
