"""The flume's hydrographs at 2, 33 and 67 m from ``lagrangian`` and ``hll2``, in one figure.

    python benchmarks/flume_schemes.py [--out docs/figures/flume_schemes.png]
        [--elements 200] [--cells 600] [--reference 12800]

One panel per gauge of the USGS flume run of 24 July 1995: the depth
against time from the Lagrangian scheme (``--elements``) and ``hll2`` at the
default resolution (``--cells``), with ``hll2`` at ``--reference`` cells as a
thin grey line (the converged finite-volume answer to judge both by).  Prints
each run's arrivals (s), peaks (m), steps and solver wall time (ms).
"""

from __future__ import annotations

import argparse
import sys

from hydrographs import panels, print_runs

from solver.scene import load_scene
from solver.simulate import run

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
    styles = dict(zip(runs, (dict(color="C1", lw=1.6), dict(color="C0", lw=1.6),
                             dict(color="0.45", lw=0.9, ls="--")), strict=True))
    panels(runs, styles, "usgs-flume-1995: hydrographs from the Lagrangian scheme and hll2",
           a.out)
    print_runs(runs)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
