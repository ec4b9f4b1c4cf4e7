"""What one run's arrays take, checked when a scene is loaded, before anything is allocated.

Kept apart from :mod:`solver.simulate` so that loading a scene (the study's config check
loads one per corner of its parameter box, in Snakemake's own process) does not import
numba and the kernels.  It reads only the validated scene (:class:`solver.schema.SceneSpec`,
whose grid layout says how many cells the run has); :mod:`solver.scene` calls it.
"""

from __future__ import annotations

import os

from solver.errors import InputError
from solver.kernels import layout as T
from solver.schema import SceneSpec

#: the most memory one run's arrays may take (bytes): 4 GiB, or half the
#: machine's physical memory where that is less (:func:`check_memory`)
MAX_RUN_BYTES = 4 << 30
GIB = float(1 << 30)


def memory_limit() -> int:
    """The bytes a run may allocate: :data:`MAX_RUN_BYTES` or half the physical memory."""
    try:
        phys = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, OSError, ValueError):
        phys = 0
    return min(MAX_RUN_BYTES, phys // 2) if phys > 0 else MAX_RUN_BYTES


def run_bytes(spec: SceneSpec) -> dict:
    """The bytes the big arrays of :func:`solver.simulate.run` take for a validated scene, by part.

    ``hydrographs``: ``gauge_depth`` and its times, (gauges + 1) x
    (t_end / hydrograph_dt + 1) floats; ``snapshots``: the state at each of
    ``output.times`` (h, q, lh with ghost cells) and the depth, velocity and
    pore-pressure ratio built from them, with their temporaries, about 8 x
    times x cells floats; ``work``: the state, the work array and the grid,
    (NWORK + 16) x (cells + 4) floats, with the cells the grid really has
    (:meth:`SceneSpec.grid_layout <solver.schema.SceneSpec.grid_layout>`: a long
    release adds cells).  Computed in floats, so absurd inputs give a large number
    rather than an overflow.
    """
    n = float(spec.grid_cells)
    nt = float(len(spec.output.times))
    ng = float(len(spec.gauges))
    nh = float(spec.hydrograph_samples)
    return {"hydrographs": 8.0 * (ng + 1.0) * nh,
            "snapshots": 8.0 * nt * (3.0 * (n + 4.0) + 5.0 * n),
            "work": 8.0 * (T.NWORK + 16.0) * (n + 4.0)}


def check_memory(spec: SceneSpec, limit=None):
    """Refuse (InputError, exit 2) a run whose arrays need more than ``limit`` bytes.

    Names the keys that make the largest part and the figure in GiB; called
    when a scene is loaded, before anything is allocated.
    """
    limit = memory_limit() if limit is None else limit
    parts = run_bytes(spec)
    need = sum(parts.values())
    if need <= limit:
        return need
    num, out, ng = spec.numerics, spec.output, len(spec.gauges)
    big = max(parts, key=parts.get)
    if big == "hydrographs":
        key = "numerics.t_end, output.hydrograph_dt"
        value = f"t_end {num.t_end:g} s, hydrograph_dt {out.hydrograph_dt:g} s"
        what = (f"{ng} gauges x {parts[big] / 8 / (ng + 1):.3g}"
                " hydrograph samples (numerics.t_end / output.hydrograph_dt)")
    elif big == "snapshots":
        key = "output.times, numerics.cells"
        value = f"{len(out.times)} times, {num.cells} cells"
        what = f"{len(out.times)} snapshots x {num.cells} cells"
    else:
        key = "numerics.cells"
        value = num.cells
        what = f"{spec.grid_cells} cells (numerics.cells and the release's length set them)"
    raise InputError(key, value, f"a run whose arrays fit in {limit / GIB:.3g} GiB",
                     f"this one needs {need / GIB:.3g} GiB, for {what}")
