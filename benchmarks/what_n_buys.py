"""What N buys, and whether the Sobol indices change when the solver's resolution doubles.

Runs the default study (config/config.yaml: its scene, parameters and seed) with base sample
count N at the scene's resolution and at twice as many cells, through the study's own
sample -> evaluate -> analyze path (``solver.study``), on 2 worker processes, and prints

* for every output, gauge and parameter: S1 and ST at both resolutions with their 95%
  bootstrap half-widths, and the change;
* how the widest interval half-width shrinks with n = 8, 16, ..., N (the first n (2D + 2)
  rows of the sample are the sample of n: no extra runs) against the study's run time.

    python benchmarks/what_n_buys.py [--N 128] [--factor 2] [--plot docs/figures/what_n_buys.png]
"""

from __future__ import annotations

import argparse
import copy
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")

from solver.study.analyze import sobol_indices
from solver.study.config import load_config
from solver.study.evaluate import run_chunk
from solver.study.sample import prefix, sample, study_spec

CHUNK = 32


def evaluate(spec, X, workers):
    """arrival (runs, gauges), peak, total solver seconds, wall seconds."""
    names = spec["problem"]["names"]
    chunks = [X[i:i + CHUNK] for i in range(0, len(X), CHUNK)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(workers) as ex:
        parts = list(ex.map(run_chunk, ["debrisflow"] * len(chunks),
                            [spec["scene_yaml"]] * len(chunks), [names] * len(chunks), chunks))
    wall = time.perf_counter() - t0
    status = np.concatenate([p["status"] for p in parts])
    bad = np.nonzero(status != "ok")[0]
    if bad.size:
        raise SystemExit(f"{bad.size} runs failed, e.g. sample {bad[0]}: {status[bad[0]]}")
    cat = lambda k: np.concatenate([p[k] for p in parts])  # noqa: E731
    return {"arrival_time": cat("arrival_time"), "peak_depth": cat("peak_depth"),
            "solver": float(cat("wall_time").sum()), "wall": wall}


def indices(spec, Y, N):
    return sobol_indices(spec["problem"], Y, N=N, second_order=spec["second_order"],
                         seed=spec["seed"], num_resamples=spec["bootstrap"],
                         conf_level=spec["conf_level"])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, default=128, help="base sample count (a power of two)")
    ap.add_argument("--factor", type=int, default=2, help="resolution multiplier")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--plot", default=None)
    a = ap.parse_args(argv)
    cfg = load_config()
    cfg["study"]["samples"] = a.N
    base_spec = study_spec(cfg)
    cells0 = int(__import__("yaml").safe_load(base_spec["scene_yaml"])["numerics"]["cells"])
    res = {}
    for cells in (cells0, a.factor * cells0):
        c = copy.deepcopy(cfg)
        c["study"].setdefault("scene_overrides", {})["numerics.cells"] = cells
        spec = study_spec(c)
        X = sample(spec["problem"], a.N, spec["second_order"], spec["seed"])
        print(f"{cells} cells: {len(X)} runs ...", file=sys.stderr, flush=True)
        out = evaluate(spec, X, a.workers)
        print(f"{cells} cells: {len(X)} runs in {out['wall']:.1f} s wall, "
              f"{1e3 * out['solver'] / len(X):.1f} ms solver time per run", flush=True)
        res[cells] = (spec, X, out)
    spec = res[cells0][0]
    names = [n.split(".")[-1] for n in spec["problem"]["names"]]
    gauges = __import__("yaml").safe_load(spec["scene_yaml"])["gauges"]
    D = len(names)
    lo, hi = cells0, a.factor * cells0
    print(f"\nN = {a.N}; indices with 95% half-widths at {lo} and {hi} cells")
    print(f"{'output':13s} {'gauge':>6s} {'parameter':13s} {'S1 @' + str(lo):>14s} "
          f"{'S1 @' + str(hi):>14s} {'ST @' + str(lo):>14s} {'ST @' + str(hi):>14s} "
          f"{'|dST|/conf':>10s}")
    worst = []
    for o in ("arrival_time", "peak_depth"):
        for g, gx in enumerate(gauges):
            A = indices(spec, res[lo][2][o][:, g], a.N)
            B = indices(spec, res[hi][2][o][:, g], a.N)
            for j in range(D):
                conf = max(A["ST_conf"][j], B["ST_conf"][j])
                ratio = abs(A["ST"][j] - B["ST"][j]) / conf if conf > 0 else np.nan
                worst.append((ratio, o, gx, names[j]))
                print(f"{o:13s} {gx:5.0f}m {names[j]:13s} "
                      f"{A['S1'][j]:6.3f}±{A['S1_conf'][j]:5.3f} "
                      f"{B['S1'][j]:6.3f}±{B['S1_conf'][j]:5.3f} "
                      f"{A['ST'][j]:6.3f}±{A['ST_conf'][j]:5.3f} "
                      f"{B['ST'][j]:6.3f}±{B['ST_conf'][j]:5.3f} "
                      f"{ratio:10.2f}")
    worst.sort(key=lambda r: -np.nan_to_num(r[0]))
    r = worst[0]
    print(f"largest change of ST between {lo} and {hi} cells: {r[0]:.2f} x its 95% half-width "
          f"({r[1]} at {r[2]:g} m, {r[3]})")
    # what N buys: the widest interval against the run count, from prefixes of the sample
    X, out = res[lo][1], res[lo][2]
    per_run = out["wall"] / len(X)
    ns = [n for n in (8, 16, 32, 64, 128, 256, 512, 1024) if n <= a.N]
    widths = []
    print(f"\nwhat N buys ({lo} cells; time at the measured {1 / per_run:.0f} runs/s "
          f"on {a.workers} workers)")
    print(f"{'N':>5s} {'runs':>6s} {'time (s)':>9s} {'widest ST half-width':>21s} "
          f"{'median':>7s}")
    for n in ns:
        rows = len(prefix(X, n, D, spec["second_order"]))
        w = []
        for o in ("arrival_time", "peak_depth"):
            for g in range(len(gauges)):
                w.extend(indices(spec, out[o][:rows, g], n)["ST_conf"])
        widths.append((n, rows, rows * per_run, max(w), float(np.median(w))))
        print(f"{n:5d} {rows:6d} {rows * per_run:9.1f} {max(w):21.3f} {np.median(w):7.3f}")
    if a.plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.5))
        ax1.loglog([w[2] for w in widths], [w[3] for w in widths], "o-", label="widest")
        ax1.loglog([w[2] for w in widths], [w[4] for w in widths], "s--", label="median")
        for n, _, t, wmax, _ in widths:
            ax1.annotate(f"N={n}", (t, wmax), textcoords="offset points", xytext=(4, 4),
                         fontsize=8)
        ax1.set_xlabel(f"study run time on {a.workers} workers (s)")
        ax1.set_ylabel("95% half-width of ST (-)")
        ax1.set_title("what N buys (prefixes of one Sobol sample)")
        ax1.legend()
        k = 0
        for o, mk in (("arrival_time", "o"), ("peak_depth", "s")):
            for g, gx in enumerate(gauges):
                A = indices(spec, res[lo][2][o][:, g], a.N)
                B = indices(spec, res[hi][2][o][:, g], a.N)
                ax2.errorbar(A["ST"], B["ST"], xerr=A["ST_conf"], yerr=B["ST_conf"], fmt=mk,
                             ms=4, alpha=0.7, label=f"{o} {gx:g} m")
                k += 1
        ax2.plot([0, 1], [0, 1], "k:", lw=1)
        ax2.set_xlabel(f"ST at {lo} cells")
        ax2.set_ylabel(f"ST at {hi} cells")
        ax2.set_title(f"does doubling the resolution change ST? (N = {a.N})")
        ax2.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(a.plot, dpi=110)
        print(f"wrote {a.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
