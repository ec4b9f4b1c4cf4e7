"""Why the flume's outputs do not converge at the default Courant number.

Runs the flume scene (``usgs-flume-1995``) with ``hll2`` and ``hll2-rk2`` at
400 ... ``--max-cells`` cells, each at the scene's Courant number (0.45) and at
``--fine-cfl`` (0.05), plus a Courant sweep at the study's 600 cells, and one
variant with earth pressure switched off (k = 1, the scene's other effects on).
It prints the arrival times (s) and peak depths (m) at the three gauges and
writes a figure of them against the cell count.

What it shows (docs/accuracy.md, "Why the flume's peaks converge slowly"): at cfl 0.45 the two
second-order schemes approach different values and neither converges
monotonically; at a small Courant number they agree (they share the spatial
scheme).  The outputs depend on the time step at a fixed grid, partly as any
scheme's dissipation does.  One cause was a defect, fixed since: the
earth-pressure ramp (k from k_a to k_p over a compression rate of ``EP_RATE``
= 0.5 1/s, ``solver/kernels/physics.py``) is a diffusion of v with
coefficient nu = g cos(theta) (1 - lam) (k_p - k_a) h / (2 EP_RATE) that the
explicit step took far beyond its stability limit dx^2 / (2 nu); it is now
taken implicitly.  What remains fits the bore across which k jumps from k_a
to k_p (a non-conservative product, whose limit depends on the scheme's
viscosity); the k = 1 variant, without it, converges.

    python benchmarks/flume_convergence.py [--max-cells 6400] [--fine-cfl 0.05]
        [--plot docs/figures/flume_convergence.png]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from solver.scene import load_scene
from solver.simulate import run

SCENE = "usgs-flume-1995"
NO_EARTH = ("effects", ["bed_friction", "pore_pressure", "curvature"])


def one(scheme, cells, cfl, extra=()):
    """(arrival s per gauge, peak m per gauge, solver wall s, steps) of one flume run."""
    sc = load_scene(SCENE, [("numerics.scheme", scheme), ("numerics.cells", cells),
                            ("numerics.cfl", cfl), *extra])
    r = run(sc, progress=lambda m: None)
    return list(map(float, r.arrival)), list(map(float, r.peak)), \
        r.summary["wall_time"], r.summary["steps"]


def print_table(first, rows, labels):
    """Rows of (first column text, arrivals, peaks, solver wall s, steps) under a header."""
    print(f"{first:>6s} {'steps':>7s} {'solver (s)':>10s} "
          + " ".join(f"{'arr ' + lab:>9s}" for lab in labels) + " "
          + " ".join(f"{'peak ' + lab:>10s}" for lab in labels))
    for head, arr, peak, wall, steps in rows:
        print(f"{head} {steps:7d} {wall:10.3f} " + " ".join(f"{x:9.4f}" for x in arr) + " "
              + " ".join(f"{x:10.4f}" for x in peak))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--max-cells", type=int, default=6400)
    p.add_argument("--fine-cfl", type=float, default=0.05)
    p.add_argument("--plot", default="docs/figures/flume_convergence.png")
    a = p.parse_args(argv)
    cfl0 = float(load_scene(SCENE).numerics.cfl)
    gauges = [float(g) for g in load_scene(SCENE).gauges]
    cells = [c for c in (400, 800, 1600, 3200, 6400, 12800, 25600) if c <= a.max_cells]
    series = {}
    cases = [(s, cfl, ()) for s in ("hll2", "hll2-rk2") for cfl in (cfl0, a.fine_cfl)]
    cases.append(("hll2", cfl0, (NO_EARTH,)))
    t0 = time.perf_counter()
    total = len(cases) * len(cells)
    done = 0
    for s, cfl, extra in cases:
        key = f"{s}, cfl {cfl:g}" + (", k = 1 (no earth pressure)" if extra else "")
        series[key] = []
        for c in cells:
            arr, peak, wall, steps = one(s, c, cfl, extra)
            series[key].append((c, arr, peak, wall, steps))
            done += 1
            print(f"[{done}/{total}, {time.perf_counter() - t0:.0f} s] {key:38s} {c:6d} cells "
                  f"{steps:7d} steps {wall:7.2f} s: arrival "
                  + " / ".join(f"{x:.4f}" for x in arr) + " s, peak "
                  + " / ".join(f"{x:.4f}" for x in peak) + " m", file=sys.stderr, flush=True)
    sweep = []
    for cfl in (0.45, 0.3, 0.2, 0.1, 0.05, 0.02):
        arr, peak, wall, steps = one("hll2", 600, cfl)
        sweep.append((cfl, arr, peak, wall, steps))
    labels = [f"{g:g} m" for g in gauges]
    print(f"{SCENE}: arrival (s) and peak depth (m) at gauges {', '.join(labels)}")
    for key, rows in series.items():
        print(f"\n{key}")
        print_table("cells", [(f"{c:6d}",) + tuple(r) for c, *r in rows], labels)
    print("\nhll2 at 600 cells (the study's resolution), Courant sweep")
    print_table("cfl", [(f"{cfl:6.2f}",) + tuple(r) for cfl, *r in sweep], labels)
    ref = sweep[-1]
    print(f"\nerror of each Courant number against cfl {ref[0]:g} at 600 cells: "
          + "; ".join(f"cfl {cfl:g}: arrival "
                      f"{max(abs(x - y) for x, y in zip(arr, ref[1], strict=True)):.3f} s, peak "
                      f"{100 * max(abs(x - y) / y for x, y in zip(pk, ref[2], strict=True)):.1f} %"
                      f" ({steps} steps against {ref[4]})"
                      for cfl, arr, pk, _, steps in sweep[:-1]))
    if a.plot:
        fig, axes = plt.subplots(2, len(gauges), figsize=(4.2 * len(gauges), 7.2))
        for key, rows in series.items():
            style = ":" if "k = 1" in key else ("-" if f"cfl {cfl0:g}" in key else "--")
            cs = [r[0] for r in rows]
            for g in range(len(gauges)):
                for row, (what, idx) in enumerate((("arrival time (s)", 1), ("peak depth (m)", 2))):
                    ax = axes[row, g]
                    ax.semilogx(cs, [r[idx][g] for r in rows], "o" + style, label=key, ms=4)
                    ax.set_xticks(cs, [str(c) for c in cs], minor=False)
                    ax.set_xticks([], minor=True)
                    ax.set_title(f"{what.split(' (')[0]} at {labels[g]}", fontsize=9)
                    ax.set_ylabel(what)
                    ax.set_xlabel("cells")
                    ax.grid(True, which="both", alpha=0.3)
        axes[0, 0].legend(fontsize=7)
        fig.suptitle(f"{SCENE}: outputs against resolution at cfl {cfl0:g} and {a.fine_cfl:g} "
                     "(python benchmarks/flume_convergence.py)", fontsize=9)
        fig.tight_layout()
        fig.savefig(a.plot, dpi=110)
        print(f"wrote {a.plot}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
