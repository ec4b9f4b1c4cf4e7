"""debrisflow's solver: Iverson's (1997) hydraulic model of unsteady debris-flow surges.

Iverson, R.M. (1997), Hydraulic modeling of unsteady debris-flow surges with
solid-fluid interactions, in Debris-Flow Hazards Mitigation (ASCE), 550-560;
Iverson, R.M. (1997), The physics of debris flows, Rev. Geophys. 35(3),
245-296, doi:10.1029/97RG00426.

``load_scene`` and ``run`` are the Python entry points; ``debrisflow`` is the CLI.
"""

__version__ = "0.1.0"


def load_scene(scene, overrides=()):
    from solver.scene import load_scene as _load

    return _load(scene, overrides)


def run(scene):
    from solver.simulate import run as _run

    return _run(scene)
