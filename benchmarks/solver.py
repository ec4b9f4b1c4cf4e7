"""What each scheme and each effect costs: cell-updates per second on one core.

Runs the flume scene (``usgs-flume-1995``) with every scheme, and with the
default scheme under growing sets of effects, and prints the median speed of
REPEAT runs and its ratio to the cheapest.  ``cell-updates`` are grid cells
times time steps; ``active`` counts only the cells the solver actually updated
(it skips the dry bed).  Speeds are per second of the solver's CPU time
(``--clock cpu``, the default: robust when other jobs share the cores) or of
its wall time (``--clock wall``, the run summary's figure); on an idle machine
the two agree.

    python benchmarks/solver.py [--repeat 7] [--cells 600] [--plot benchmarks/solver.png]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
# This file is named like the package: keep its own folder off the import path.
_here = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != _here]

from solver.kernels.build import SCHEMES  # noqa: E402
from solver.scene import load_scene  # noqa: E402
from solver.simulate import run  # noqa: E402

EFFECT_SETS = [
    ("none", []),
    ("bed_friction", ["bed_friction"]),
    ("+pore_pressure", ["bed_friction", "pore_pressure"]),
    ("+earth_pressure (flume w/o curvature)", ["bed_friction", "pore_pressure", "earth_pressure"]),
    ("+curvature (flume, auto)", ["bed_friction", "pore_pressure", "earth_pressure", "curvature"]),
    ("+viscous (all five)", ["bed_friction", "pore_pressure", "earth_pressure", "curvature",
                             "viscous"]),
]


def measure(overrides, repeat, clock):
    scene = load_scene("usgs-flume-1995", overrides)
    run(scene, progress=lambda m: None)  # compile / load the kernel
    res = [run(scene, progress=lambda m: None).summary for _ in range(repeat)]
    key = "cpu_time" if clock == "cpu" else "wall_time"
    secs = statistics.median(r[key] for r in res)
    r0 = res[0]
    speed = r0["cells"] * r0["steps"] / secs
    active = r0["active_cell_updates_per_second"] * r0["wall_time"] / secs
    return speed, active, secs, r0["steps"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--cells", type=int, default=None, help="default: the scene's")
    ap.add_argument("--plot", default=None, help="write a bar chart here (PNG)")
    ap.add_argument("--clock", choices=("cpu", "wall"), default="cpu")
    a = ap.parse_args(argv)
    base = [f"numerics.cells={a.cells}"] if a.cells else []
    rows = []
    print(f"{'case':48s} {'cell-upd/s':>11s} {'active/s':>11s} {a.clock + ' ms':>8s} "
          f"{'steps':>6s} {'cost':>5s}")
    for scheme in SCHEMES:
        rows.append((f"scheme {scheme} (flume effects)",
                     *measure(base + [f"numerics.scheme={scheme}"], a.repeat, a.clock)))
    for name, eff in EFFECT_SETS:
        rows.append((f"effects {name}", *measure(base + [f"effects={eff}"], a.repeat, a.clock)))
    # Cost per *active* cell-update: effects change how far and fast the flow
    # goes, hence how much of the grid is wet; this compares the work per cell.
    fastest = max(r[2] for r in rows)
    for name, speed, active, wall, steps in rows:
        print(f"{name:48s} {speed:11.3g} {active:11.3g} {wall * 1e3:8.1f} {steps:6d} "
              f"{fastest / active:5.2f}")
    print(f"cost = {a.clock} time per active cell-update relative to the cheapest case; "
          f"median of {a.repeat} runs")
    if a.plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(8, 4.5))
        names = [r[0] for r in rows][::-1]
        ax.barh(names, [r[1] / 1e6 for r in rows][::-1], color="tab:blue")
        ax.axvline(50, color="k", ls="--", lw=1, label="target 50 M/s")
        ax.set_xlabel(f"cell-updates per {a.clock} second (millions, one core)")
        ax.set_title("usgs-flume-1995: speed per scheme and effect set")
        ax.legend()
        fig.tight_layout()
        fig.savefig(a.plot, dpi=110)
        print(f"wrote {a.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
