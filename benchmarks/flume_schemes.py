"""The flume's hydrographs at 2, 33 and 67 m from ``lagrangian`` and ``hll2``, in one figure.

    python benchmarks/flume_schemes.py [--out docs/figures/flume_schemes.png]
        [--elements 200] [--cells 600] [--reference 12800]

One panel per gauge of the USGS flume run of 24 July 1995 (issue 11): the depth
against time from the Lagrangian scheme (``--elements``) and ``hll2`` at the
default resolution (``--cells``), with ``hll2`` at ``--reference`` cells as a
thin grey line (the converged finite-volume answer to judge both by).  Prints
each run's arrivals (s), peaks (m), steps and solver wall time (ms).
"""

from __future__ import annotations

import argparse
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from solver.scene import load_scene  # noqa: E402
from solver.simulate import run  # noqa: E402

QUIET = lambda m: None  # noqa: E731


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/figures/flume_schemes.png")
    ap.add_argument("--elements", type=int, default=200)
    ap.add_argument("--cells", type=int, default=600)
    ap.add_argument("--reference", type=int, default=12800)
    a = ap.parse_args(argv)
    runs = {
        f"lagrangian, {a.elements} elements": run(load_scene("usgs-flume-1995", [
            "numerics.scheme=lagrangian", f"numerics.elements={a.elements}"]), progress=QUIET),
        f"hll2, {a.cells} cells": run(load_scene("usgs-flume-1995", [
            f"numerics.cells={a.cells}"]), progress=QUIET),
        f"hll2, {a.reference} cells (reference)": run(load_scene("usgs-flume-1995", [
            f"numerics.cells={a.reference}"]), progress=QUIET),
    }
    style = {0: dict(color="C1", lw=1.6), 1: dict(color="C0", lw=1.6),
             2: dict(color="0.45", lw=0.9, ls="--")}
    gauges = next(iter(runs.values())).gauges
    fig, axes = plt.subplots(len(gauges), 1, figsize=(9, 8), sharex=True)
    for k, (ax, g) in enumerate(zip(axes, gauges)):
        for j, (name, r) in enumerate(runs.items()):
            ax.plot(r.gauge_time, r.gauge_depth[k],
                    label=f"{name}: arrival {r.arrival[k]:.3f} s, peak {r.peak[k]:.3f} m",
                    **style[j])
        ax.set_ylabel("flow depth (m)")
        ax.set_title(f"gauge {g:g} m below the gate", fontsize=9)
        ax.legend(fontsize=7.5)
        ax.grid(True, lw=0.3)
    axes[-1].set_xlim(0, 8)
    axes[-1].set_xlabel("time since release (s)")
    fig.suptitle("usgs-flume-1995: hydrographs from the Lagrangian scheme and hll2")
    fig.tight_layout()
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    fig.savefig(a.out, dpi=110)
    print(f"{'run':34s} {'steps':>7s} {'wall ms':>9s}  arrivals (s) / peaks (m) at "
          + ", ".join(f"{g:g}" for g in gauges) + " m")
    for name, r in runs.items():
        s = r.summary
        print(f"{name:34s} {s['steps']:7d} {1e3 * s['wall_time']:9.2f}  "
              + " ".join(f"{v:6.3f}" for v in r.arrival) + " / "
              + " ".join(f"{v:5.3f}" for v in r.peak))
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
