"""What each scheme and each effect costs: cell-updates per second on one core.

Runs the flume scene (``usgs-flume-1995``) with every scheme, and with the
default scheme under growing sets of effects, and prints the median speed of
REPEAT runs and its ratio to the cheapest.  ``cell-updates`` are grid cells
times time steps; ``active`` counts only the cells the solver actually updated
(it skips the dry bed).  Speeds are per second of the solver's CPU time
(``--clock cpu``, the default: robust when other jobs share the cores) or of
its wall time (``--clock wall``, the run summary's figure); on an idle machine
the two agree.

    python benchmarks/speed.py [--repeat 15] [--clock cpu|wall] \
        [--plot docs/figures/solver_speed.png]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
# This file is named like the package: keep its own folder off the import path.

from solver.kernels.options import SCHEMES
from solver.scene import load_scene
from solver.simulate import run

EFFECT_SETS = [
    ("none", []),
    ("bed_friction", ["bed_friction"]),
    ("+pore_pressure", ["bed_friction", "pore_pressure"]),
    ("+earth_pressure (flume w/o curvature)", ["bed_friction", "pore_pressure", "earth_pressure"]),
    ("+curvature (flume, auto)", ["bed_friction", "pore_pressure", "earth_pressure", "curvature"]),
    ("+viscous (all five)", ["bed_friction", "pore_pressure", "earth_pressure", "curvature",
                             "viscous"]),
]


def summaries(overrides, rounds):
    """Run one case ``rounds`` times (after a warm-up); return the summaries."""
    scene = load_scene("usgs-flume-1995", overrides)
    return scene, [run(scene, progress=lambda m: None).summary for _ in range(rounds)]


def measure(cases, repeat, clock):
    """Interleaved rounds over all cases, so a burst of load from outside (this is a
    shared VM) slows one round of every case rather than every run of one case."""
    key = "cpu_time" if clock == "cpu" else "wall_time"
    scenes = {name: load_scene("usgs-flume-1995", ov) for name, ov in cases}
    for sc in scenes.values():
        run(sc, progress=lambda m: None)  # compile / load the kernel
    times = {name: [] for name, _ in cases}
    first = {}
    for _ in range(repeat):
        for name, _ov in cases:
            r = run(scenes[name], progress=lambda m: None).summary
            times[name].append(r[key])
            first.setdefault(name, r)
    rows = []
    for name, _ in cases:
        r0 = first[name]
        best, med = min(times[name]), statistics.median(times[name])
        per_cell = r0["active_cell_updates_per_second"] * r0["wall_time"]  # active updates
        rows.append((name, r0["cells"] * r0["steps"] / best, per_cell / best, best, med,
                     r0["steps"]))
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--cells", type=int, default=None, help="default: the scene's")
    ap.add_argument("--plot", default=None, help="write a bar chart here (PNG)")
    ap.add_argument("--clock", choices=("cpu", "wall"), default="cpu")
    a = ap.parse_args(argv)
    base = [f"numerics.cells={a.cells}"] if a.cells else []
    cases = [(f"scheme {scheme} (flume effects)", base + [f"numerics.scheme={scheme}"])
             for scheme in SCHEMES]
    cases += [(f"effects {name}", base + [f"effects={eff}"]) for name, eff in EFFECT_SETS]
    rows = measure(cases, a.repeat, a.clock)
    print(f"{'case':46s} {'cell-upd/s':>11s} {'active/s':>10s} {'best ms':>8s} "
          f"{'median':>7s} {'steps':>6s} {'cost':>5s}")
    # Cost per *active* cell-update: effects change how far and fast the flow
    # goes, hence how much of the grid is wet; this compares the work per cell.
    fastest = max(r[2] for r in rows)
    for name, speed, active, best, med, steps in rows:
        print(f"{name:46s} {speed:11.3g} {active:10.3g} {best * 1e3:8.1f} {med * 1e3:7.1f} "
              f"{steps:6d} {fastest / active:5.2f}")
    print(f"speeds from the best of {a.repeat} interleaved rounds ({a.clock} time of the solver); "
          "cost = time per active cell-update relative to the cheapest case")
    if a.plot:
        # only with --plot: matplotlib's import took 2.9 s (measured, a loaded machine)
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
