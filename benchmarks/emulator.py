"""The emulator against the full Saltelli study on the same model.

Runs the default study's box (config/config.yaml: scene, five parameters, seed) twice
through the study's own runner (a local dask cluster, ``study.zarr``) and analysis:

* ``study.method: emulator`` with budgets of 64, 128, 256 and 512 runs.  The scrambled
  Sobol design of a seed is one sequence, so the design of 64 runs is the first 64 runs
  of the design of 512 (asserted): the 512 runs are made once and each budget is
  analysed from its prefix, exactly as a study of that budget would be;
* ``study.method: saltelli`` at N = 512 (6,144 runs), and its prefixes n = 8 ... 512
  (the prefix property: the convergence costs no extra run).

It prints, per output and gauge and for each budget: the cross-validated Q2 and RMSE,
whether the emulator ranks the inputs by ST as the full study does, and whether every
emulated ST lies within the full study's interval (the intervals overlap) -- and, per
output, the smallest budget at which both hold at every gauge.  It plots S1 and ST with
their intervals against the number of runs for both methods.

Full scale (512 + 6,144 solver runs; measured on 2 idle cores: the runs 9.6 s and 78.5 s,
the emulators' fits and paths for the six outputs 11.5, 14.5, 29.9 and 114.0 s at 64, 128,
256 and 512 runs; the whole script about 8 minutes; the results are in docs/study.md,
"The emulator against the full study")::

    python benchmarks/emulator.py --plot docs/figures/emulator.png

A quick check at small scale (a small scene, small budgets)::

    python benchmarks/emulator.py --runs 32,64 --N 16 --paths 40 --mc-samples 64 \\
        --set numerics.cells=200 --set numerics.t_end=8 --set "output.times=[1,4]" \\
        --out /tmp/emu-bench --plot /tmp/emu.png
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import time
from pathlib import Path

import numpy as np

from solver.study import store as S
from solver.study.analyze import analyze_dataset, emulator_settings
from solver.study.config import check_study, load_config, validate_config
from solver.study.runner import simulate
from solver.study.sample import make_matrix, study_spec


def log(msg):
    print(msg, file=sys.stderr, flush=True)


def parse_set(items):
    import yaml

    out = {}
    for it in items or ():
        k, _, v = it.partition("=")
        out[k] = yaml.safe_load(v)
    return out


def run_study(cfg, out, workers):
    """(spec, the verified study dataset) of a config, through the study's runner."""
    cfg = validate_config(cfg)
    check_study(cfg)
    spec = study_spec(cfg)
    X = make_matrix(spec)
    t0 = time.perf_counter()
    simulate(spec, X, out, workers=workers, log=log)
    log(f"benchmark: {len(X)} runs ({spec.get('method', 'saltelli')}) in "
        f"{time.perf_counter() - t0:.1f} s")
    return spec, X, S.load_verified(out)


def rank_agrees(st_a, st_b, conf_b):
    """The inputs in the same order by ST, except pairs the full study does not resolve
    (their intervals overlap there): those may swap."""
    D = st_a.size
    for i in range(D):
        for j in range(D):
            if st_b[i] - conf_b[i] > st_b[j] + conf_b[j] and not st_a[i] > st_a[j]:
                return False
    return True


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default="64,128,256,512", help="emulator budgets (powers of 2)")
    ap.add_argument("--N", type=int, default=512, help="the Saltelli study's base size")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--paths", type=int, default=None, help="posterior paths (default: the "
                    "schema's)")
    ap.add_argument("--mc-samples", type=int, default=None)
    ap.add_argument("--set", action="append", help="a scene override KEY=VALUE for every "
                    "run (study.scene_overrides), e.g. numerics.cells=200")
    ap.add_argument("--out", default="results/benchmark-emulator", help="folder of the stores")
    ap.add_argument("--plot", default=None, help="the figure to write (PNG)")
    a = ap.parse_args(argv)
    budgets = sorted(int(r) for r in a.runs.split(","))
    outdir = Path(a.out)
    outdir.mkdir(parents=True, exist_ok=True)
    base = load_config()
    base["study"]["scene_overrides"] = {**base["study"].get("scene_overrides", {}),
                                        **parse_set(a.set)}
    em = emulator_settings({"runs": budgets[-1]})
    if a.paths:
        em["paths"] = a.paths
    if a.mc_samples:
        em["mc_samples"] = a.mc_samples

    # the emulator's largest design, once; each budget is its prefix
    c = copy.deepcopy(base)
    c["study"].update(name="benchmark-emulator", method="emulator", emulator=em)
    spec_e, Xe, ds_e = run_study(c, outdir / "emulator.zarr", a.workers)
    emu = {}
    for n in budgets:
        spec_n = dict(spec_e, N=n)
        assert np.array_equal(make_matrix(spec_n), Xe[:n]), "the designs are not nested"
        sub = ds_e.isel(sample=slice(0, n))
        sub.attrs = dict(ds_e.attrs, N=n, runs=n, design_runs=n)
        t0 = time.perf_counter()
        emu[n] = analyze_dataset(sub, num_resamples=spec_e["bootstrap"],
                                 conf_level=spec_e["conf_level"], emulator=dict(em, runs=n),
                                 log=log, convergence=False)  # each budget is fitted here
        log(f"benchmark: emulator of {n} runs analysed in {time.perf_counter() - t0:.1f} s")

    c = copy.deepcopy(base)
    c["study"].update(name="benchmark-saltelli", method="saltelli", samples=a.N)
    spec_s, Xs, ds_s = run_study(c, outdir / "saltelli.zarr", a.workers)
    sal = analyze_dataset(ds_s, num_resamples=spec_s["bootstrap"],
                          conf_level=spec_s["conf_level"], log=log)

    outs = list(map(str, sal["output"].values))
    gauges = sal["gauge"].values
    params = list(map(str, sal["parameter"].values))
    D = len(params)
    verdict = {}
    print(f"full study: Saltelli N = {a.N}, {len(Xs)} runs; emulator budgets {budgets}")
    print("output  gauge  runs  Q2     RMSE        ranks as full  ST within full's interval")
    for o, out in enumerate(outs):
        unit = "s" if out == "arrival_time" else "m"
        for g, gx in enumerate(gauges):
            stb, cfb = sal["ST"].values[o, g], sal["ST_conf"].values[o, g]
            for n in budgets:
                e = emu[n]
                st = e["ST"].values[o, g]
                lo, hi = e["ST_low"].values[o, g], e["ST_high"].values[o, g]
                ranks = rank_agrees(st, stb, cfb)
                within = bool(np.all((lo <= stb + cfb) & (hi >= stb - cfb)))
                verdict[(out, g, n)] = (ranks, within)
                print(f"{out:13s} {gx:4g} m {n:5d}  {e['Q2'].values[o, g]:.3f}  "
                      f"{e['RMSE'].values[o, g]:.3g} {unit:2s}  {str(ranks):13s}  {within}")
    print("\nthe smallest budget at which every gauge agrees (ranking / total indices):")
    for out in outs:
        def first(k, out=out):
            ok = [n for n in budgets
                  if all(verdict[(out, g, m)][k] for g in range(len(gauges))
                         for m in budgets if m >= n)]
            return f"{ok[0]} runs" if ok else f"not within {budgets[-1]} runs"
        print(f"  {out}: ranks the inputs as the full study from {first(0)}; ST within the "
              f"full study's intervals from {first(1)}")
    summary = {"budgets": budgets, "N": a.N, "saltelli_runs": int(len(Xs)),
               "verdict": {f"{o}@{gauges[g]:g}@{n}": v for (o, g, n), v in verdict.items()}}
    (outdir / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")

    if a.plot:
        plot(a.plot, sal, emu, budgets, D, params, outs, gauges, spec_s)
        print(f"wrote {a.plot}")
    return 0


def plot(path, sal, emu, budgets, D, params, outs, gauges, spec_s):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from solver.study.figures import LABELS, _short

    per = 2 * D + 2 if spec_s["second_order"] else D + 2
    nb = sal["n_base"].values
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    G = len(gauges)
    rows = [(o, k) for o in range(len(outs)) for k in ("ST", "S1")]
    fig, axes = plt.subplots(len(rows), G, figsize=(3.6 * G, 2.6 * len(rows)), squeeze=False,
                             sharex=True)
    for r, (o, k) in enumerate(rows):
        for g in range(G):
            ax = axes[r, g]
            for j in range(D):
                c = colors[j % len(colors)]
                v = sal[f"{k}_convergence"].values[:, o, g, j]
                cf = sal[f"{k}_conf_convergence"].values[:, o, g, j]
                ax.plot(nb * per, v, "-", color=c, lw=1, label=f"{_short(params[j])}"
                        if (r, g) == (0, 0) else None)
                ax.fill_between(nb * per, v - cf, v + cf, color=c, alpha=0.12)
                ev = np.array([emu[n][k].values[o, g, j] for n in budgets])
                elo = np.array([emu[n][f"{k}_low"].values[o, g, j] for n in budgets])
                ehi = np.array([emu[n][f"{k}_high"].values[o, g, j] for n in budgets])
                x = np.array(budgets) * (1 + 0.04 * (j - D / 2))  # side by side
                ax.errorbar(x, ev, yerr=[ev - elo, ehi - ev], fmt="o", ms=3, color=c,
                            capsize=2, lw=1)
            ax.set_xscale("log", base=2)
            ax.set_title(f"{k}, {LABELS.get(outs[o], outs[o])}, {float(gauges[g]):g} m",
                         fontsize=9)
            if g == 0:
                ax.set_ylabel(f"{k} (1)")
            if r == len(rows) - 1:
                ax.set_xlabel("solver runs")
    axes[0, 0].legend(fontsize=6, loc="upper left")
    fig.suptitle("Sobol indices against solver runs: Saltelli (lines with bands, from the "
                 "prefixes of one sample) and the emulator (dots with intervals)", fontsize=10)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    sys.exit(main())
