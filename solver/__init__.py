"""debrisflow's solver: Iverson's (1997) hydraulic model of unsteady debris-flow surges.

Iverson, R.M. (1997), Hydraulic modeling of unsteady debris-flow surges with
solid-fluid interactions, in Debris-Flow Hazards Mitigation (ASCE), 550-560;
Iverson, R.M. (1997), The physics of debris flows, Rev. Geophys. 35(3),
245-296, doi:10.1029/97RG00426.

``load_scene`` and ``run`` are the Python entry points; ``debrisflow`` is the CLI.
"""

__version__ = "0.1.0"

# Every ``import solver.anything`` runs this file first: importing the solver here would
# make each of them (``debrisflow --help``, Snakemake's own process reading the study's
# config, ``python -m solver.study ...``) import numpy, numba and the kernels, seconds
# together (``python -X importtime``).  So the two entry points import on their first call.


def load_scene(scene, overrides=()):
    """:func:`solver.scene.load_scene`: a scene file, name or dict, validated."""
    from solver.scene import load_scene as load  # noqa: PLC0415  (see above)

    return load(scene, overrides)


def run(scene):
    """:func:`solver.simulate.run`: one simulation of a loaded scene."""
    from solver.simulate import run as simulate  # noqa: PLC0415  (see above)

    return simulate(scene)
