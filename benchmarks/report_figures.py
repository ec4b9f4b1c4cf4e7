"""The report's figures, each timed on its own: CPU and wall per figure, drawn and saved.

    python benchmarks/report_figures.py RESULTS_DIR [--repeat 5] [--against CHECKOUT]

RESULTS_DIR is a finished study's folder (``results/<study>``: its ``study.zarr`` and
``sobol.zarr``; ``benchmarks/pipeline.py --keep DIR`` leaves one of 768 runs in
``DIR/source-1/results/pipeline``).  Each figure of the report (``solver/study/figures.py``)
is built and written as the report writes it (:func:`solver.study.figures.png`), in this
process, ``--repeat`` times; the script prints the median CPU time (this process's, s) and
wall time per figure and their sums.  The base scene's run of the envelope figure is not
timed (the envelope is drawn without it): it is the solver's time, not the figure's.

``--against CHECKOUT`` times another checkout's figures (say an export of main) in a
child process per round, alternating with this one's, so both see the same load; it
prints both and the ratio of the sums (this / against).  The figures' CPU is what the
report job spends beyond its imports.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def time_figures(results: Path) -> dict:
    """{figure: (cpu s, wall s)} of one round, drawn by the importable ``solver``."""
    from solver.study import figures as F
    from solver.study import store as S

    ds = S.load_verified(results / "study.zarr")
    sob = S.open_zarr(results / "sobol.zarr").load()
    F._plt()
    figs = {"indices": lambda: F.fig_indices(sob), "s2": lambda: F.fig_s2(sob)}
    for o in map(str, sob["output"].values):
        figs[f"scatter_{o}"] = lambda o=o: F.fig_scatter(ds, o)
    figs["envelope"] = lambda: F.fig_envelope(ds, None)
    figs["convergence"] = lambda: F.fig_convergence(sob)
    figs["runstats"] = lambda: F.fig_runstats(ds)
    out = {}
    for k, make in figs.items():
        c0, w0 = time.process_time(), time.perf_counter()
        F.png(make())
        out[k] = (time.process_time() - c0, time.perf_counter() - w0)
    return out


def _child(checkout: str, results: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=checkout + os.pathsep + os.environ.get("PYTHONPATH", ""))
    code = ("import json, sys; sys.path.insert(0, sys.argv[1]); "
            "from pathlib import Path; import runpy; "
            "m = runpy.run_path(sys.argv[2]); "
            "print(json.dumps(m['time_figures'](Path(sys.argv[3]))))")
    r = subprocess.run([sys.executable, "-c", code, checkout, __file__, str(results)],
                       env=env, cwd=checkout, capture_output=True, text=True, check=True)
    return {k: tuple(v) for k, v in json.loads(r.stdout.strip().splitlines()[-1]).items()}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("results", help="a finished study's folder: results/<study>")
    p.add_argument("--repeat", type=int, default=5, help="rounds (default 5)")
    p.add_argument("--against", default=None, help="another checkout to time in turn")
    a = p.parse_args(argv)
    results = Path(a.results).resolve()
    for f in ("study.zarr", "sobol.zarr"):
        if not (results / f).exists():
            sys.exit(f"report_figures: {results / f}: no such store (RESULTS_DIR is a "
                     "finished study's folder, results/<study>)")
    sides = {"this": str(ROOT)} | ({"against": str(Path(a.against).resolve())}
                                   if a.against else {})
    runs = {s: [] for s in sides}
    _child(str(ROOT), results)  # untimed: the figures' modules and fonts into the caches
    for r in range(a.repeat):
        order = list(sides) if r % 2 == 0 else list(sides)[::-1]
        for s in order:
            runs[s].append(_child(sides[s], results))
        print(f"report_figures: round {r + 1}/{a.repeat} done", file=sys.stderr, flush=True)
    keys = list(runs["this"][0])
    sums = {}
    print(f"report figures of {results} (median of {a.repeat}; CPU s / wall s per figure)")
    head = f"{'figure':24s}" + "".join(f"{s + ' CPU':>14s}{s + ' wall':>14s}" for s in sides)
    print(head)
    for k in keys:
        row = f"{k:24s}"
        for s in sides:
            cpu = statistics.median(r[k][0] for r in runs[s] if k in r)
            wall = statistics.median(r[k][1] for r in runs[s] if k in r)
            row += f"{cpu:12.3f} s{wall:12.3f} s"
        print(row)
    for s in sides:
        sums[s] = statistics.median(sum(v[0] for v in r.values()) for r in runs[s])
        print(f"{s}: all figures, CPU {sums[s]:.3f} s (median of the rounds' sums)")
    if "against" in sums:
        pairs = [sum(v[0] for v in t.values()) / sum(v[0] for v in g.values())
                 for t, g in zip(runs["this"], runs["against"], strict=False)]
        print("ratio this / against (CPU of all figures), per round: "
              + ", ".join(f"{x:.2f}" for x in pairs)
              + f"; median {statistics.median(pairs):.2f}; of the medians "
              f"{sums['this'] / sums['against']:.2f}")


if __name__ == "__main__":
    main()
