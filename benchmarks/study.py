"""Benchmark of the study's fan-out: parallel efficiency and overhead around the solver.

    python benchmarks/study.py [--N 32] [--chunk 32] [--repeat 2]

Runs the default study's scene and parameters (config/config.yaml, full
resolution) with base size N (N (2D + 2) runs) through the real path --
:func:`solver.study.runner.simulate`: a LocalCluster of worker processes,
chunked tasks, every chunk written into ``study.zarr`` -- once with 1 worker
and once with 2, after each cluster is started and its workers warmed up.

Prints, per worker count: the wall time of the fan-out (first submit to last
chunk written), the sum of the solver's own time (each run's ``wall_time``,
measured in the worker), runs/s, and

* overhead fraction = (workers x fan-out wall - solver time) / solver time:
  everything around the solver -- scene set-up per sample, scheduling,
  transfer, zarr writes, gathering, idle workers at the end -- as a fraction
  of the solver's own time (target < 10%);
* parallel efficiency = T(1 worker) / (2 x T(2 workers)) (target >= 90%).

Also the time to start the cluster and warm the workers, which a study pays
once.  Results go to a temporary folder, or ``--keep DIR``.  The machine
should be otherwise idle: the load average before each measurement is printed.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def measure(spec, X, workers, folder, log):
    from distributed import Client, LocalCluster

    from solver.study.evaluate import SINGLE_THREAD_ENV
    from solver.study.runner import simulate

    t0 = time.perf_counter()
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address=None, env=dict(SINGLE_THREAD_ENV),
                           silence_logs=logging.ERROR)
    client = Client(cluster)
    t_start = time.perf_counter() - t0
    load = os.getloadavg()[0]
    try:
        out = Path(folder) / f"study-{workers}w.zarr"
        stats = simulate(spec, X, out, client=client, log=log)
    finally:
        client.close()
        cluster.close()
    T = stats["wall"]
    solver = stats["solver_time"]
    return {"workers": workers, "runs": stats["runs"], "wall": T, "solver_time": solver,
            "runs_per_s": stats["runs"] / T, "overhead": (workers * T - solver) / solver,
            "cluster_start": t_start, "warm_up": stats["warm_up"],
            "write_time": stats.get("write_time"), "load_before": load, "store": str(out)}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--N", type=int, default=32, help="Sobol base size (runs = 12 N)")
    p.add_argument("--chunk", type=int, default=None, help="runs per task (default: config)")
    p.add_argument("--repeat", type=int, default=1, help="measurements per worker count")
    p.add_argument("--keep", default=None, help="keep the stores in this folder")
    p.add_argument("--json", action="store_true", help="also print the numbers as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    a = p.parse_args(argv)

    from solver.study import store as S
    from solver.study.config import load_config
    from solver.study.sample import sample, study_spec

    over = {"study": {"samples": a.N}}
    if a.chunk:
        over["study"]["chunk"] = a.chunk
    cfg = load_config(None, over)
    spec = study_spec(cfg)
    X = sample(spec["problem"], spec["N"], spec["second_order"], spec["seed"])
    folder = a.keep or tempfile.mkdtemp(prefix="study-bench-")
    Path(folder).mkdir(parents=True, exist_ok=True)
    log = (lambda m: None) if a.quiet else (lambda m: print("   ", m, file=sys.stderr))
    print(f"study benchmark: scene {spec['scene']} ({cfg['study']['scene_overrides'] or 'as is'}),"
          f" D = {spec['problem']['num_vars']}, N = {a.N}: {X.shape[0]} runs in chunks of "
          f"{spec['chunk']}; {os.cpu_count()} cores")
    results = {1: [], 2: []}
    for _ in range(a.repeat):
        for w in (1, 2):
            r = measure(spec, X, w, folder, log)
            results[w].append(r)
            print(f"  {w} worker(s): fan-out {r['wall']:.2f} s wall, solver {r['solver_time']:.2f}"
                  f" s, {r['runs_per_s']:.1f} runs/s, overhead {100 * r['overhead']:.1f}% of "
                  f"solver time (cluster start {r['cluster_start']:.2f} s, warm-up "
                  f"{r['warm_up']:.2f} s, zarr writes {r['write_time']:.2f} s; load before "
                  f"{r['load_before']:.2f})")
    best = {w: min(rs, key=lambda r: r["wall"]) for w, rs in results.items()}
    T1, T2 = best[1]["wall"], best[2]["wall"]
    eff = T1 / (2 * T2)
    d1 = S.open_zarr(best[1]["store"]).load()
    d2 = S.open_zarr(best[2]["store"]).load()
    same = all(np.array_equal(d1[k].values, d2[k].values, equal_nan=True)
               for k in ("arrival_time", "peak_depth", "reached", "gauge_depth", "steps"))
    print(f"parallel efficiency (1 -> 2 workers): {100 * eff:.1f}%  (T1 {T1:.2f} s, T2 "
          f"{T2:.2f} s; target >= 90%)")
    print(f"overhead around the solver, 2 workers: {100 * best[2]['overhead']:.1f}% of the "
          f"solver's own time; 1 worker: {100 * best[1]['overhead']:.1f}% (target < 10%)")
    print(f"throughput, 2 workers: {best[2]['runs_per_s']:.1f} runs/s "
          f"({1e3 * best[2]['solver_time'] / best[2]['runs']:.1f} ms solver time per run)")
    print(f"1 and 2 workers stored identical numbers: {same}")
    if d1.attrs.get("code_hash") != d2.attrs.get("code_hash"):
        print("WARNING: the solver's source changed between the two measurements (code hash "
              f"{d1.attrs.get('code_hash')} -> {d2.attrs.get('code_hash')}): not comparable")
    per1 = best[1]["solver_time"] / best[1]["runs"]
    per2 = best[2]["solver_time"] / best[2]["runs"]
    if per2 > 1.25 * per1:
        print(f"WARNING: a run took {per2 / per1:.2f}x as long with 2 workers as with 1 "
              f"({1e3 * per1:.1f} -> {1e3 * per2:.1f} ms): something else is using the cores, "
              "so the efficiency above is not the study's; rerun on an idle machine")
    if a.json:
        print(json.dumps({"efficiency": eff, "best": best, "identical": same,
                          "N": a.N, "runs": int(X.shape[0]), "chunk": spec["chunk"]},
                         default=float))
    if not a.keep:
        shutil.rmtree(folder, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
