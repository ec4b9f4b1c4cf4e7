"""The study's numerical noise, measured, and its runs checked against physical bounds.

Rule ``noise``, after ``simulate`` and before ``analyze``, on a dask cluster of its own
(:mod:`solver.study.cluster`): M samples of the study (the first M 'A' rows of the Saltelli
matrix, i.e. the first M points of the scrambled Sobol sequence, spread over
the whole box; in an emulator study the first M points of its design) are run twice with the
current solver: once as stored (the *base*) and once with every study input
moved by a relative ``relative_step`` (1e-9 by default), each in a seeded
random direction (inward where a step would leave the study's bounds).  An
input change of 1e-9 changes a smooth output by ~1e-9 of its range; what
changes more is noise the solver makes by itself (a cell edge crossing a gauge,
a sliver cell at the gate, a time step that lands elsewhere).

The numerical share of an output's variance (:func:`noise_share`)::

    share = var(Y_perturbed - Y_base) / 2 / var(Y over the study)

The base and the perturbed run are two independent draws of the noise, so
their difference has twice its variance; a smooth output gives ~0.  Its
sampling error comes from a bootstrap over the M pairs
(:func:`noise_share_interval`).  Runs that failed are recorded (``status``)
and left out of the share, with their number kept beside it; censored
arrivals (the flow never reached the gauge: arrival = t_end) enter as the
study analyses them, and their number is kept too.

Both runs of a pair are made here, with the same code, rather than taking the
base from ``study.zarr``: the difference is then never a code change, and
each base rerun is also compared with the stored value (``base_equal``).

:func:`out_of_bounds` lists every run of ``study.zarr`` outside physical
bounds: an arrival earlier than :func:`solver.bounds.earliest_arrival` for that
sample's scene, a non-finite output of a run that succeeded, a negative depth.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import xarray as xr

from solver.bounds import earliest_arrival
from solver.errors import DebrisflowError
from solver.provenance import cf_attrs
from solver.study import store as S
from solver.study.cluster import (
    Stopped,
    add_cluster_arguments,
    connect,
    each_result,
    stop_on_signals,
)
from solver.study.evaluate import empty_result, scene_for, warm_up
from solver.study.progress import Progress, stderr
from solver.zarrio import write_dataset

#: the default noise set and step (config ``study.noise``)
DEFAULT_SAMPLES = 256
DEFAULT_RELATIVE_STEP = 1e-9
#: ``pair``: base and one moved run; ``second_difference``: base and runs moved both ways
METHODS = ("pair", "second_difference")


_stderr = stderr


# ------------------------------------------------------------------ which samples, how moved

def noise_rows(N: int, D: int, second_order: bool, M: int, method: str = "saltelli") -> np.ndarray:
    """Sample numbers of the first ``min(M, N)`` 'A' rows of the Saltelli matrix.

    Row ``i (2D + 2)`` (``i (D + 2)`` without second order) is A_i, the i-th point
    of the scrambled Sobol sequence: the first M of them cover the box evenly.  An
    emulator study (``method`` emulator, N its design's size) takes the first M points
    of its design: a scrambled Sobol design's prefix covers the box evenly too (a Latin
    hypercube's rows are in no order, so any M of them are a random subset).
    """
    if method == "emulator":
        return np.arange(min(int(M), int(N)), dtype=np.int64)
    per = 2 * D + 2 if second_order else D + 2
    return np.arange(min(int(M), int(N)), dtype=np.int64) * per


def perturb(X, bounds, relative_step: float, seed: int):
    """(X moved, signs): each entry moved by ``relative_step`` of its value.

    The sign of each move (per sample and input) is seeded random; a move that
    would leave ``[low, high]`` goes the other way.  ``bounds`` is the study
    problem's: each parameter's [low, high] whatever its distribution (a normal is
    truncated to them, a log-uniform's low is > 0), so every moved input stays where
    the study's own samples may lie, and the move is relative to the value, the
    right scale for a log-uniform input spanning decades too.  An input of exactly 0 is
    moved by ``relative_step`` of its range instead (a relative move of 0 is none).
    """
    X = np.asarray(X, dtype=float)
    lo = np.array([b[0] for b in bounds], dtype=float)
    hi = np.array([b[1] for b in bounds], dtype=float)
    # a stream of its own from the study's seed (the 8 sets it apart; it is part of the
    # numbers: changing it moves every noise run)
    rng = np.random.default_rng([int(seed), 8])
    sign = rng.choice([-1.0, 1.0], size=X.shape)
    scale = np.where(X != 0.0, np.abs(X), hi - lo)
    step = relative_step * scale
    out = X + sign * step
    flip = (out > hi) | (out < lo)
    sign = np.where(flip, -sign, sign)
    out = X + sign * step
    return out, sign


# ------------------------------------------------------------------------------ the share

def stencil(X, bounds, relative_step: float, seed: int):
    """(X + h s, X - h s, s): the second-difference stencil about each row of ``X``.

    The signs ``s`` are those of :func:`perturb`; ``h`` is ``relative_step`` of each
    value (of the range for a value of 0), shortened where ``X +- h`` would leave
    ``[low, high]``.
    """
    X = np.asarray(X, dtype=float)
    lo = np.array([b[0] for b in bounds], dtype=float)
    hi = np.array([b[1] for b in bounds], dtype=float)
    _, sign = perturb(X, bounds, relative_step, seed)
    h = relative_step * np.where(X != 0.0, np.abs(X), hi - lo)
    h = np.minimum(h, np.minimum(X - lo, hi - X))
    return X + sign * h, X - sign * h, sign


def _difference(base, perturbed, minus=None):
    """(d, c): the difference that cancels the smooth part, and var(d) / var(noise)."""
    b = np.asarray(base, dtype=float)
    p = np.asarray(perturbed, dtype=float)
    if minus is None:
        d, c = p - b, 2.0
    else:  # Y(x + h) - 2 Y(x) + Y(x - h): (1 + 4 + 1) times the noise variance
        d, c = p - 2.0 * b + np.asarray(minus, dtype=float), 6.0
    return d[np.isfinite(d)], c


def noise_share(base, perturbed, study_values, minus=None) -> float:
    """var(perturbed - base) / 2 / var(study_values); NaN without two pairs or variance.

    ``base`` and ``perturbed`` are the outputs of the same M samples (non-finite
    pairs are left out: the caller counts them); ``study_values`` are the output
    over the whole study.  With ``minus`` (the runs moved the other way), the second
    difference: var(perturbed - 2 base + minus) / 6 / var(study_values).
    """
    d, c = _difference(base, perturbed, minus)
    v = float(np.var(np.asarray(study_values, dtype=float)))
    if d.size < 2 or not v > 0.0:
        return float("nan")
    return float(np.var(d, ddof=1)) / c / v


def noise_share_interval(base, perturbed, study_values, *, num_resamples=200,
                         conf_level=0.95, seed=1, minus=None):
    """(low, high) bootstrap percentile interval of :func:`noise_share` over the pairs.

    The study's variance is taken as known (its own sampling error is far
    smaller than that of M differences).  Seeded; NaN where the share is.
    """
    d, c = _difference(base, perturbed, minus)
    v = float(np.var(np.asarray(study_values, dtype=float)))
    if d.size < 2 or not v > 0.0:
        return float("nan"), float("nan")
    rng = np.random.default_rng([int(seed), 8])
    idx = rng.integers(0, d.size, size=(int(num_resamples), d.size))
    s = np.var(d[idx], axis=1, ddof=1) / c / v
    a = (1.0 - conf_level) / 2.0
    return float(np.quantile(s, a)), float(np.quantile(s, 1.0 - a))


def shares(noise_ds: xr.Dataset, study_ds: xr.Dataset, outputs, *, num_resamples=200,
           conf_level=0.95, seed=1) -> dict:
    """The share, its interval and the counts per (output, gauge), as arrays.

    Keys: ``noise_share``, ``noise_share_low``, ``noise_share_high`` (nout, G);
    ``noise_pairs_used`` (nout, G), ``noise_failed`` (), ``noise_censored`` (G,):
    pairs with at least one censored arrival, ``noise_censored_mixed`` (G,): pairs
    where one run reached the gauge and the other did not.
    """
    G = study_ds.sizes["gauge"]
    nout = len(outputs)
    sets = _sets(noise_ds)
    ok = np.all([_status(noise_ds, f"{w}_status") == "ok" for w in sets], axis=0)
    out = {k: np.full((nout, G), np.nan) for k in ("noise_share", "noise_share_low",
                                                 "noise_share_high")}
    out["noise_pairs_used"] = np.zeros((nout, G), dtype=np.int64)
    rs = np.stack([noise_ds[f"{w}_reached"].values for w in sets])
    out["noise_censored"] = (np.any(~rs, axis=0) & ok[:, None]).sum(axis=0).astype(np.int64)
    mixed = np.any(rs, axis=0) & np.any(~rs, axis=0)
    out["noise_censored_mixed"] = (mixed & ok[:, None]).sum(axis=0).astype(np.int64)
    out["noise_failed"] = np.int64((~ok).sum())
    for o, name in enumerate(outputs):
        Yb, Yp = noise_ds[f"base_{name}"].values, noise_ds[f"perturbed_{name}"].values
        Ym = noise_ds[f"minus_{name}"].values if "minus" in sets else None
        Ys = study_ds[name].values
        for g in range(G):
            b, p = Yb[ok, g], Yp[ok, g]
            m = None if Ym is None else Ym[ok, g]
            fin = np.isfinite(b) & np.isfinite(p) & (True if m is None else np.isfinite(m))
            m = None if m is None else m[fin]
            out["noise_pairs_used"][o, g] = int(fin.sum())
            out["noise_share"][o, g] = noise_share(b[fin], p[fin], Ys[:, g], minus=m)
            lo, hi = noise_share_interval(b[fin], p[fin], Ys[:, g], num_resamples=num_resamples,
                                          conf_level=conf_level, seed=seed, minus=m)
            out["noise_share_low"][o, g], out["noise_share_high"][o, g] = lo, hi
    return out


def _sets(ds):
    """The run sets of a noise dataset: base, perturbed (and minus)."""
    return ("base", "perturbed") + (("minus",) if "minus_status" in ds else ())


def _status(ds, name):
    return np.array([str(s) for s in np.asarray(ds[name].values, dtype=object)], dtype=str)


# -------------------------------------------------------------------------- the noise runs

def plan_rows(study_ds: xr.Dataset, samples: int) -> np.ndarray:
    """The study samples the noise set reruns (:func:`noise_rows`), from the study's
    attributes alone."""
    N, so = int(study_ds.attrs["N"]), bool(int(study_ds.attrs["second_order"]))
    return noise_rows(N, len(S.load_problem(study_ds)["names"]), so, samples,
                      study_ds.attrs.get("method", "saltelli"))


def noise_plan(study_ds: xr.Dataset, samples: int, relative_step: float, seed: int | None = None,
               method: str = "pair"):
    """(sample numbers, X base, X perturbed, X minus or None, signs) of the noise set."""
    prob = S.load_problem(study_ds)
    names = prob["names"]
    rows = plan_rows(study_ds, samples)
    Xb = np.stack([study_ds[n].values[rows] for n in names], axis=1).astype(float)
    seed = int(study_ds.attrs["seed"]) if seed is None else int(seed)
    if method == "second_difference":
        Xp, Xm, sign = stencil(Xb, prob["bounds"], relative_step, seed)
        return rows, Xb, Xp, Xm, sign
    if method != "pair":
        raise ValueError(f"noise method {method!r}: one of {METHODS}")
    Xp, sign = perturb(Xb, prob["bounds"], relative_step, seed)
    return rows, Xb, Xp, None, sign


def _tasks(n: int, workers: int, size: int = 16):
    size = max(1, min(size, -(-n // max(2 * workers, 1))))
    return [(a, min(a + size, n)) for a in range(0, n, size)]


def run_set(client, model, scene_yaml, names, X, G, log=_stderr, label="noise") -> dict:
    """Run the rows of ``X`` on dask (``run_chunk``), with progress lines; gather them."""
    n = X.shape[0]
    parts = {}
    nw = max(1, len(client.scheduler_info(n_workers=-1)["workers"]))
    prog = Progress(n, 0, log=log, label=label)
    tasks = [(a, a, b) for a, b in _tasks(n, nw)]
    with contextlib.closing(each_result(client, tasks, model, scene_yaml, names, X,
                                        label)) as results:
        for _, a, b, res in results:
            if isinstance(res, BaseException):  # a lost worker: every run of it recorded
                parts[a] = empty_result(b - a, G, 1)
                parts[a]["status"] = [f"failed: {type(res).__name__}: {res}"] * (b - a)
                log(f"{label}: runs {a}-{b - 1} did not finish: {type(res).__name__}: {res}")
            else:
                parts[a] = res
            prog.update(b - a)
    keys = ("arrival_time", "peak_depth", "reached", "wall_time")
    res = {"arrival_time": np.full((n, G), np.nan), "peak_depth": np.full((n, G), np.nan),
           "reached": np.zeros((n, G), dtype=bool), "wall_time": np.full(n, np.nan),
           "status": [""] * n}
    for a, p in parts.items():
        b = a + len(p["status"])
        for k in keys:
            res[k][a:b] = p[k]
        res["status"][a:b] = list(p["status"])
    return res


def noise_dataset(study_ds, rows, Xb, Xp, sign, rb, rp, *, relative_step, seed, wall,
                  workers, Xm=None, rm=None) -> xr.Dataset:
    """``noise.zarr``'s dataset from the two sets of runs (``run_chunk`` results)."""
    prob = S.load_problem(study_ds)
    names = prob["names"]
    outputs = json.loads(study_ds.attrs["outputs"])
    M = rows.size
    dims = ("pair", "gauge")
    data = {}
    for j, n in enumerate(names):
        data[f"base_{n}"] = (("pair",), Xb[:, j], {"units": S.units(n),
                                                   "long_name": f"{n} of the study sample"})
        data[f"perturbed_{n}"] = (("pair",), Xp[:, j], {
            "units": S.units(n), "long_name": f"{n} moved by {relative_step:g} of its value"})
        if Xm is not None:
            data[f"minus_{n}"] = (("pair",), Xm[:, j], {
                "units": S.units(n), "long_name": f"{n} moved the other way"})
    stored = {o: study_ds[o].values[rows] for o in outputs}
    equal = np.ones(M, dtype=bool)
    for which, r in (("base", rb), ("perturbed", rp)) + ((("minus", rm),) if rm else ()):
        data[f"{which}_status"] = (("pair",), np.array(r["status"], dtype=object),
                                   {"units": "1", "long_name": "ok or 'failed: <error>'"})
        data[f"{which}_reached"] = (dims, r["reached"], {
            "units": "1", "long_name": "the flow reached the gauge before t_end"})
        data[f"{which}_wall_time"] = (("pair",), r["wall_time"],
                                      {"units": "s", "long_name": "solver wall time"})
        for o in outputs:
            data[f"{which}_{o}"] = (dims, r[o], {
                "units": {"arrival_time": "s", "peak_depth": "m"}.get(o, "1"),
                "long_name": f"{o} of the {which} run (arrival censored at t_end)"})
    for o in outputs:
        equal &= np.all((rb[o] == stored[o]) | (np.isnan(rb[o]) & np.isnan(stored[o])), axis=1)
    data["base_equal"] = (("pair",), equal, {
        "units": "1", "long_name": "the base rerun equals the stored study values exactly"})
    data["sign"] = (("pair", "parameter"), sign, {"units": "1",
                                                   "long_name": "direction of each move"})
    coords = {"pair": ("pair", np.arange(M), {"units": "1", "long_name": "noise pair"}),
              "sample": ("pair", rows, {"units": "1", "long_name": "study sample number"}),
              "gauge": ("gauge", study_ds["gauge"].values, {"units": "m",
                                                            "long_name": "gauge position"}),
              "parameter": ("parameter", np.array(names, dtype=object),
                            {"long_name": "study parameter (dotted scene key)"})}
    attrs = cf_attrs("debrisflow numerical-noise runs")
    attrs.update({
             "relative_step": float(relative_step), "seed": int(seed), "M": int(M),
             "runs": int((3 if rm else 2) * M), "wall": float(wall), "workers": int(workers),
             "solver_time": float(sum(np.nansum(r["wall_time"]) for r in (rb, rp, rm) if r)),
             "method": "second_difference" if rm else "pair",
             "outputs": json.dumps(outputs),
             "study_fingerprint": study_ds.attrs.get("fingerprint", ""),
             "t_end": float(study_ds.attrs.get("t_end", np.nan)),
             "selection": ("the first M points of the emulator's design"
                           if study_ds.attrs.get("method") == "emulator" else
                           "the first M 'A' rows of the Saltelli matrix (Sobol points 0..M-1)")})
    return xr.Dataset(data, coords=coords, attrs=attrs)


def write_store(ds: xr.Dataset, path) -> None:
    """Write ``ds`` with zstd + CRC32C on every chunk, atomically (temporary, renamed),
    its metadata consolidated (a finished store)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.creating-{os.getpid()}")
    if tmp.exists():
        shutil.rmtree(tmp)
    enc = {v: {"compressors": S.compressors()} for v in list(ds.data_vars) + list(ds.coords)}
    write_dataset(ds, tmp, mode="w-", encoding=enc)
    if path.exists():
        shutil.rmtree(path)
    os.rename(tmp, path)


def run_noise(study_path, out_path, *, samples=DEFAULT_SAMPLES,
              relative_step=DEFAULT_RELATIVE_STEP, seed=None, workers=2, threads_per_worker=1,
              scheduler_address=None, client=None, log=_stderr, method="pair",
              dashboard=None) -> xr.Dataset:
    """The base and perturbed runs of the noise set into ``noise.zarr`` (:func:`noise_step`),
    on ``client``, or on a cluster connected here (:func:`solver.study.cluster.connect`)."""
    t_all = time.perf_counter()
    # the chunks of the samples it reruns, verified (their inputs and stored outputs are
    # all of the study it reads; the report verifies the store whole)
    with S.open_zarr(study_path) as lazy:
        rows = plan_rows(lazy, samples)
    sds = S.open_verified(study_path, samples=rows)
    model = sds.attrs.get("model", "debrisflow")
    scene_yaml = sds.attrs["scene"]
    names = S.load_problem(sds)["names"]
    rows, Xb, Xp, Xm, sign = noise_plan(sds, samples, relative_step, seed, method)
    M = rows.size
    k = 2 if Xm is None else 3
    if M < int(samples):
        log(f"noise: the study has N = {sds.attrs['N']} base points: {M} noise pairs, not "
            f"{samples}")
    how = "" if Xm is None else " either way (second differences)"
    log(f"noise: {M} samples of the study, each run as stored and with every input moved by "
        f"a relative {relative_step:g}{how}: {k * M} runs")
    # base and perturbed rows side by side, so the two halves see the same load
    X = np.empty((k * M, Xb.shape[1]))
    X[0::k], X[1::k] = Xb, Xp
    if Xm is not None:
        X[2::k] = Xm

    def runs(client):
        t_w = time.perf_counter()
        warm = client.run(warm_up, model, scene_yaml)
        log(f"noise: {len(warm)} workers warmed up in {time.perf_counter() - t_w:.2f} s")
        t0 = time.perf_counter()
        r = run_set(client, model, scene_yaml, names, X, sds.sizes["gauge"], log=log)
        return r, time.perf_counter() - t0, len(warm)

    if client is not None:
        r, wall, nw = runs(client)
    else:
        with connect(workers, threads_per_worker, scheduler_address, log=log,
                     dashboard=dashboard, label="noise") as own:
            r, wall, nw = runs(own)
    rb, rp, rm = ({key: v[i::k] for key, v in r.items()} for i in range(3))
    ds = noise_dataset(sds, rows, Xb, Xp, sign, rb, rp, Xm=Xm, rm=rm if k == 3 else None,
                       relative_step=relative_step,
                       seed=int(sds.attrs["seed"]) if seed is None else int(seed), wall=wall,
                       workers=nw)
    sds.close()
    write_store(ds, out_path)
    failed = [(int(ds["sample"].values[i]), w, s) for w in _sets(ds)
              for i, s in enumerate(_status(ds, f"{w}_status")) if s != "ok"]
    for smp, w, s in failed[:10]:
        log(f"noise: the {w} run of sample {smp} failed ({s}); the pair is left out of the "
            f"share and counted")
    neq = int((~ds["base_equal"].values).sum())
    if neq:
        log(f"noise: {neq} of {M} base reruns differ from the stored study values (the solver "
            "changed since the study, or a run is not reproducible)")
    log(f"noise: {k * M} runs in {wall:.1f} s wall ({k * M / max(wall, 1e-9):.1f} runs/s on "
        f"{nw} workers; solver time {ds.attrs['solver_time']:.1f} s; "
        f"{time.perf_counter() - t_all:.1f} s in all); {len(failed)} failed; wrote {out_path}")
    return ds


def stale_reason(noise_path, study_ds, *, samples, relative_step, method, seed=None):
    """Why the noise store at ``noise_path`` is not the one :func:`run_noise` would write
    now for ``study_ds`` (a text), or None where it is: there, read back whole (every chunk
    against its CRC32C), of this study (its fingerprint: the scene, the problem, the
    sample matrix and the solver's code), with the same samples, step, method and seed."""
    if not (Path(noise_path) / "zarr.json").is_file():
        return "none yet"
    try:
        nz = S.open_zarr(noise_path).load()
    except Exception as e:  # noqa: BLE001  (a damaged chunk, unreadable metadata)
        return f"unreadable ({type(e).__name__}: {str(e)[:120]})"
    N = int(study_ds.attrs["N"])
    want = {"study_fingerprint": study_ds.attrs.get("fingerprint", ""),
            "M": min(int(samples), N), "relative_step": float(relative_step),
            "method": method,
            "seed": int(study_ds.attrs["seed"]) if seed is None else int(seed)}
    for k, v in want.items():
        if nz.attrs.get(k) != v:
            return f"its {k} is {nz.attrs.get(k)!r}, not {v!r}"
    return None


def noise_step(study_path, out_path, *, samples=DEFAULT_SAMPLES,
               relative_step=DEFAULT_RELATIVE_STEP, method="pair", seed=None, client=None,
               log=_stderr, **kw):
    """The noise runs of a finished study, unless ``out_path`` already holds them
    (:func:`stale_reason`): then nothing is rerun, as a finished chunk of the study is
    not (delete ``noise.zarr`` to measure it again).  The cluster is connected only if
    there are runs to make.  Returns the noise dataset, or None where nothing was rerun."""
    sds = S.open_zarr(study_path)
    why = stale_reason(out_path, sds, samples=samples, relative_step=relative_step,
                       method=method, seed=seed)
    sds.close()
    if why is None:
        log(f"noise: {out_path} already holds the noise runs of this study (same samples, "
            "step, method and solver code): nothing to rerun")
        return None
    return run_noise(study_path, out_path, samples=samples, relative_step=relative_step,
                     method=method, seed=seed, log=log, client=client, **kw)


# -------------------------------------------------------------------- outside physical bounds

def out_of_bounds(ds: xr.Dataset, study_path="results/<study>/study.zarr", samples=None) -> list:
    """Every run of a study dataset outside physical bounds, as dicts (``samples``: the
    sample numbers to check, default all; the report checks a large study in pieces).

    Each: ``sample``, ``gauge`` (m, or None), ``what``, ``value``, ``bound`` (text),
    ``command`` (the rerun).  Checked: an arrival (of a flow that reached the
    gauge) earlier than :func:`solver.bounds.earliest_arrival` of that sample's
    scene; a non-finite arrival or peak depth of a run that succeeded; a negative
    peak depth or hydrograph depth.
    """
    if ds.attrs.get("model", "debrisflow") != "debrisflow":
        return []
    names = S.load_problem(ds)["names"]
    gauges = ds["gauge"].values.astype(float)
    ok = S.status_array(ds) == S.OK
    arr, peak = ds["arrival_time"].values, ds["peak_depth"].values
    reached = ds["reached"].values
    X = np.stack([ds[n].values for n in names], axis=1)
    scene_yaml = ds.attrs["scene"]
    out = []

    def add(i, g, what, value, bound):
        out.append({"sample": int(i), "gauge": None if g is None else float(gauges[g]),
                    "what": what, "value": float(value), "bound": bound,
                    "command": f"debrisflow rerun {study_path} {int(i)}"})

    if samples is not None:
        sel = np.zeros(ok.size, dtype=bool)
        sel[np.asarray(samples, dtype=np.int64)] = True
        ok = ok & sel
    for i in np.nonzero(ok)[0]:
        scene = None
        for g in range(gauges.size):
            for name, v in (("arrival_time", arr[i, g]), ("peak_depth", peak[i, g])):
                if not np.isfinite(v):
                    add(i, g, name, v, "a finite value")
            if np.isfinite(peak[i, g]) and peak[i, g] < 0:
                add(i, g, "peak_depth", peak[i, g], ">= 0 m")
            if reached[i, g] and np.isfinite(arr[i, g]):
                if scene is None:
                    scene = scene_for(scene_yaml, names, X[i])
                t_min = earliest_arrival(scene, float(gauges[g]))
                if arr[i, g] < t_min:
                    add(i, g, "arrival_time", arr[i, g],
                        f">= {t_min:.4g} s (solver.bounds.earliest_arrival)")
    if "gauge_depth" in ds:
        rows = np.nonzero(ok)[0]  # the hydrographs of the checked runs alone
        h = ds["gauge_depth"].values[rows]
        neg = np.nanmin(np.where(np.isfinite(h), h, np.inf), axis=2) < 0
        for r, g in zip(*np.nonzero(neg), strict=False):
            add(rows[r], g, "gauge_depth (hydrograph minimum)", float(np.nanmin(h[r, g])),
                ">= 0 m")
    out.sort(key=lambda d: (d["sample"], d["gauge"] if d["gauge"] is not None else -1))
    return out


# ------------------------------------------------------------------------------------- CLI

def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m solver.study.noise",
                                description="rerun M study samples with their inputs moved "
                                "by a relative step: the numerical noise, into noise.zarr")
    p.add_argument("--study", required=True, help="study.zarr")
    p.add_argument("--out", required=True, help="noise.zarr to write")
    p.add_argument("--samples", type=int, default=DEFAULT_SAMPLES)
    p.add_argument("--relative-step", type=float, default=DEFAULT_RELATIVE_STEP)
    p.add_argument("--seed", type=int, default=None, help="default: the study's seed")
    p.add_argument("--method", choices=METHODS, default="pair",
                   help="pair: var(Y+ - Y) / 2; second_difference: var(Y+ - 2 Y + Y-) / 6")
    add_cluster_arguments(p)
    a = p.parse_args(argv)
    stop_on_signals(a.watch_pid, label="noise")
    if not Path(a.study).exists():
        _stderr(f"noise: {a.study}: no such study store")
        return 2
    try:
        noise_step(a.study, a.out, samples=a.samples, relative_step=a.relative_step,
                   seed=a.seed, method=a.method, workers=a.workers,
                   threads_per_worker=a.threads_per_worker,
                   scheduler_address=a.scheduler_address or None,
                   dashboard=a.dashboard or None)
    except (KeyboardInterrupt, Stopped) as e:
        _stderr(f"noise: stopped ({e or 'interrupted'}); nothing was written")
        return 130 if isinstance(e, KeyboardInterrupt) else 143
    except DebrisflowError as e:
        _stderr(f"noise: {e}")
        return e.exit_code
    return 0


if __name__ == "__main__":
    sys.exit(main())
