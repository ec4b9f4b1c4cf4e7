"""``python -m solver`` is the ``debrisflow`` command."""

from solver.cli import console

console()
