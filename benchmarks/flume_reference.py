"""How fine the flume's accuracy reference must be: hll2 at 400 ... --max-cells cells.

    python benchmarks/flume_reference.py [--max-cells 25600] [--json out.json]

The accuracy study of the flume (``debrisflow accuracy usgs-flume-1995``,
solver/accuracy/settings.py) measures each run's arrival times and peak depths
against one finer run of the scene's own scheme (``hll2`` at the scene's
Courant number), its *reference*.  A reference suffices when its own error is
well below the errors the table shows.  This script runs ``hll2`` at every
doubling of the cell count up to ``--max-cells`` and prints, per gauge, each
run's difference to the finest one (its error, as far as the finest can tell)
and to the next finer one (the estimate the study itself makes of its
reference, ``reference_check``).  It also prints each run's solver CPU time,
which is what a reference costs on an idle machine.

Measured (under load; the differences do not depend on it), each run against
25,600 cells, the largest over the gauges at 2, 33 and 67 m:

    cells   CPU (s)   arrival (s)   peak (%)
     3200      1.2       0.028        3.3
     6400      4.7       0.021        2.5
    12800     17.7       0.016        0.8
    25600     82.4         -           -

The errors the study's table shows (hll2 against 6,400 cells) are at most
0.22 / 0.078 s and 5.5 / 8.4 % at 400 / 800 cells: the 6,400-cell reference of
the workflow's study (100-800 cells, solver/accuracy/settings.py) has a third
or less of them as its own error.  At 1,600 cells they are 0.044 s and 5.7 %,
so that row needs the 12,800-cell reference of the command's defaults.  The
peak depths approach their limit slowly (about 1 % per doubling up to 12,800
cells): the study's own estimate of its reference's error (``reference_check``,
half the reference's cells against it) gives 0.010 s and 1.2 % for 6,400 cells,
less than the 25,600-cell run shows.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

from solver.scene import load_scene
from solver.simulate import run

SCENE = "usgs-flume-1995"


def difference(r, o) -> str:
    """Arrival (s) and peak (% of ``o``'s) differences per gauge of run ``r`` from run ``o``."""
    if o is None:
        return "-"
    da = " ".join(f"{abs(x - y):.4f}" for x, y in zip(r["arrival_s"], o["arrival_s"], strict=True))
    dp = " ".join(f"{100 * abs(x - y) / y:.2f}"
                  for x, y in zip(r["peak_m"], o["peak_m"], strict=True))
    return f"{da} s | {dp} %"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--max-cells", type=int, default=25600)
    p.add_argument("--json", default=None, help="also write the runs here")
    a = p.parse_args(argv)
    gauges = [float(g) for g in load_scene(SCENE).gauges]
    cells = [c for c in (400, 800, 1600, 3200, 6400, 12800, 25600, 51200) if c <= a.max_cells]
    rows = []
    for c in cells:
        sc = load_scene(SCENE, [("numerics.scheme", "hll2"), ("numerics.cells", c)])
        c0 = time.process_time()
        r = run(sc, progress=lambda m: None)
        cpu = time.process_time() - c0
        rows.append({"cells": c, "steps": int(r.summary["steps"]), "cpu_s": cpu,
                     "arrival_s": list(map(float, r.arrival)),
                     "peak_m": list(map(float, r.peak))})
        print(f"{c:6d} cells {r.summary['steps']:7d} steps, {cpu:7.2f} s CPU: arrival "
              + " / ".join(f"{x:.4f}" for x in r.arrival) + " s, peak "
              + " / ".join(f"{x:.4f}" for x in r.peak) + " m", file=sys.stderr, flush=True)
    labels = [f"{g:g} m" for g in gauges]
    fin = rows[-1]
    print(f"{SCENE}, hll2 at cfl {load_scene(SCENE).numerics.cfl:g}: differences per gauge "
          f"({', '.join(labels)}); arrival in s, peak in % of the finer run's")
    print(f"{'cells':>6s} {'CPU (s)':>8s}  {'to the next finer':^40s}  "
          f"{'to ' + str(fin['cells']) + ' cells':^40s}")
    for r, nxt in zip(rows, rows[1:] + [None], strict=True):
        print(f"{r['cells']:6d} {r['cpu_s']:8.2f}  {difference(r, nxt):40s}  "
              f"{difference(r, fin) if r is not fin else '-':40s}")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump({"scene": SCENE, "gauges_m": gauges, "runs": rows}, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
