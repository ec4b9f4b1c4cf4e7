"""Step 3: Sobol indices (S1, ST, S2) with bootstrap intervals, into ``sobol.zarr``.

:func:`sobol_indices` wraps SALib's ``sobol.analyze`` with the traps closed:
Y must be finite (a single NaN silently gives all-zero indices in SALib), the
bootstrap seed must be >= 1 (SALib ignores a seed of 0), and an output that is
the same for every sample has no variance to apportion (its indices are
undefined: NaN, flagged ``constant``, never a number).

:func:`analyze_store` refuses a study with failed or pending samples, naming
them and the command that reruns one, instead of returning wrong indices.
Arrival times are analysed as stored: censored at ``t_end`` where the flow
never reached the gauge (``reached`` false); the count is in ``sobol.zarr``
(``censored``) and in the report.

With the study's ``noise.zarr`` (rule ``noise``, :mod:`solver.study.noise`),
``noise_share(output, gauge)`` is the share of each output's variance that the
solver makes by itself, with its bootstrap interval and the number of pairs.

The convergence of the indices with N comes from the prefix property of the
Sobol sample: the first n (2D + 2) runs are the study of base size n, so the
indices for n = 8, 16, ..., N are computed from the same runs.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np
import xarray as xr
from SALib.analyze import sobol

from solver.errors import DebrisflowError
from solver.provenance import cf_attrs
from solver.study import emulator as E
from solver.study import noise as N
from solver.study import store as S
from solver.study.config import OUTPUTS, load_schema, n_runs
from solver.study.progress import each_output_at_each_gauge
from solver.zarrio import write_dataset


class StudyIncomplete(DebrisflowError):
    """Failed or unfinished samples: the indices would be wrong (exit 3)."""

    exit_code = 3


class NoiseMismatch(DebrisflowError):
    """A noise.zarr made from another study (exit 2)."""

    exit_code = 2


def sobol_indices(problem: dict, Y, *, N: int, second_order: bool, seed: int,
                  num_resamples: int = 200, conf_level: float = 0.95) -> dict:
    """S1, S1_conf, ST, ST_conf (D,) and S2, S2_conf (D, D) of the outputs ``Y``.

    ``Y`` is the model output for SALib's sample of base size ``N`` (same row
    order).  The ``_conf`` values are the half-widths of the bootstrap
    confidence intervals at ``conf_level``.  Returns also ``constant``.
    """
    Y = np.asarray(Y, dtype=float)
    D = problem["num_vars"]
    if Y.shape != (n_runs(N, D, second_order),):
        raise ValueError(f"Y has shape {Y.shape}; the sample of N = {N}, D = {D} "
                         f"(second order {second_order}) has {n_runs(N, D, second_order)} rows")
    if not np.all(np.isfinite(Y)):
        bad = np.nonzero(~np.isfinite(Y))[0]
        raise ValueError(f"{bad.size} non-finite outputs (rows {bad[:10].tolist()}...): SALib "
                         "would silently return wrong indices")
    if int(seed) < 1:
        raise ValueError(f"seed {seed}: SALib ignores a seed of 0 (use >= 1)")
    nan2 = np.full((D, D), np.nan)
    if np.ptp(Y) == 0.0:
        out = {k: np.full(D, np.nan) for k in ("S1", "S1_conf", "ST", "ST_conf")}
        out.update(S2=nan2.copy(), S2_conf=nan2.copy(), constant=True)
        return out
    r = sobol.analyze(problem, Y, calc_second_order=second_order, num_resamples=num_resamples,
                      conf_level=conf_level, print_to_console=False, seed=int(seed))
    out = {k: np.asarray(r[k], dtype=float) for k in ("S1", "S1_conf", "ST", "ST_conf")}
    if second_order:
        out["S2"] = np.asarray(r["S2"], dtype=float)
        out["S2_conf"] = np.asarray(r["S2_conf"], dtype=float)
    else:
        out["S2"], out["S2_conf"] = nan2.copy(), nan2.copy()
    out["constant"] = False
    return out


def convergence_sizes(N: int, smallest: int = 8) -> list:
    """The base sizes n = smallest, 2 smallest, ..., N (powers of two)."""
    out = []
    n = min(smallest, N)
    while n <= N:
        out.append(n)
        n *= 2
    return out


def check_complete(ds, store_path="results/<study>/study.zarr"):
    """Raise :class:`StudyIncomplete` if any sample failed or is pending."""
    status = S.status_array(ds)
    failed = S.failed_samples(ds)
    pending = np.nonzero(status == S.PENDING)[0]
    if failed:
        nums = [i for i, _ in failed]
        shown = ", ".join(map(str, nums[:20])) + (" ..." if len(nums) > 20 else "")
        first = failed[0][1]
        raise StudyIncomplete(
            f"analyze: {len(failed)} of {status.size} samples failed (samples {shown}); the "
            f"Sobol indices would be wrong without them, so none were computed.\n"
            f"  first failure, sample {nums[0]}: {first}\n"
            f"  rerun one to see it: debrisflow rerun {store_path} {nums[0]}\n"
            f"  (each: debrisflow rerun {store_path} SAMPLE; or narrow study.parameters / "
            f"change study.scene_overrides, e.g. a smaller numerics.cfl, and run the study again)")
    if pending.size:
        raise StudyIncomplete(
            f"analyze: {pending.size} of {status.size} samples were never run (first: "
            f"{pending[0]}); run the study again (snakemake -j2) to finish them")


def emulator_settings(given=None) -> dict:
    """``study.emulator`` with the schema's defaults filled in (``given`` may be None)."""
    props = load_schema()["properties"]["study"]["properties"]["emulator"]["properties"]
    out = {k: v["default"] for k, v in props.items()}
    out.update(given or {})
    return out


def index_coords(outputs, units: dict, gauges, names) -> dict:
    """The coordinates every ``sobol.zarr`` has: ``output`` (with each one's units),
    ``gauge`` (m), ``parameter`` and ``parameter_2`` (the dotted scene keys)."""
    return {
        "output": ("output", np.array(outputs, dtype=object),
                   {"long_name": "study output", "units_of_each": json.dumps(units)}),
        "gauge": ("gauge", gauges, {"units": "m", "long_name": "gauge position"}),
        "parameter": ("parameter", np.array(names, dtype=object),
                      {"long_name": "study parameter (dotted scene key)"}),
        "parameter_2": ("parameter_2", np.array(names, dtype=object),
                        {"long_name": "second parameter of S2"}),
    }


def analyze_dataset(ds, *, num_resamples=200, conf_level=0.95, store_path=None,
                    convergence_resamples=100, log=None, noise=None,
                    emulator=None, convergence=True) -> xr.Dataset:
    """The ``sobol.zarr`` dataset of a finished study dataset ``ds``.

    ``noise``: the ``noise.zarr`` dataset of the study (rule ``noise``); with it,
    ``noise_share(output, gauge)`` is the numerical share of each output's
    variance (:mod:`solver.study.noise`), with its bootstrap interval and counts.
    ``emulator``: the config's ``study.emulator`` (defaults where not given), used
    where the study's ``method`` attribute is ``emulator``
    (:mod:`solver.study.emulator`): the same variables, plus the cross-validation;
    ``convergence`` False leaves out its indices against the training size (fits to the
    design's prefixes: most of the emulator's analysis time).
    """
    check_complete(ds, store_path or "results/<study>/study.zarr")
    if ds.attrs.get("method", "saltelli") == "emulator":
        return emulator_dataset(ds, emulator_settings(emulator), num_resamples=num_resamples,
                                conf_level=conf_level, log=log, noise=noise,
                                convergence=convergence)
    prob = S.load_problem(ds)
    N, seed = int(ds.attrs["N"]), int(ds.attrs["seed"])
    so = bool(int(ds.attrs["second_order"]))
    outputs = json.loads(ds.attrs["outputs"])
    names = prob["names"]
    D = len(names)
    gauges = ds["gauge"].values
    G, nout = gauges.size, len(outputs)
    shape1, shape2 = (nout, G, D), (nout, G, D, D)
    res = {k: np.full(shape1, np.nan) for k in ("S1", "S1_conf", "ST", "ST_conf")}
    res.update({k: np.full(shape2, np.nan) for k in ("S2", "S2_conf")})
    constant = np.zeros((nout, G), dtype=bool)
    variance = np.zeros((nout, G))
    sizes = convergence_sizes(N)
    conv = {k: np.full((len(sizes), nout, G, D), np.nan)
            for k in ("S1", "S1_conf", "ST", "ST_conf")}
    reached = ds["reached"].values
    censored = (~reached).sum(axis=0).astype(np.int64)

    def describe(out, gauge):
        return (f"{out} at gauge {gauge:g} m", f", {num_resamples} bootstrap resamples, "
                f"convergence over N = {sizes[0]}..{sizes[-1]}")

    for o, _, g, Y in each_output_at_each_gauge(ds, outputs, log, describe):
        r = sobol_indices(prob, Y, N=N, second_order=so, seed=seed,
                          num_resamples=num_resamples, conf_level=conf_level)
        for k in res:
            res[k][o, g] = r[k]
        constant[o, g] = r["constant"]
        variance[o, g] = float(np.var(Y))
        for c, n in enumerate(sizes):
            rc = sobol_indices(prob, Y[: n_runs(n, D, so)], N=n, second_order=so,
                               seed=seed, num_resamples=convergence_resamples,
                               conf_level=conf_level)
            for k in conv:
                conv[k][c, o, g] = rc[k]
    units = {o: OUTPUTS.get(o, "1") for o in outputs}
    dims1, dims2 = ("output", "gauge", "parameter"), ("output", "gauge", "parameter",
                                                      "parameter_2")
    half = f"half-width of the {100 * conf_level:g}% bootstrap confidence interval"
    data = {
        "S1": (dims1, res["S1"], {"units": "1", "long_name": "first-order Sobol index"}),
        "S1_conf": (dims1, res["S1_conf"], {"units": "1", "long_name": f"S1 {half}"}),
        "ST": (dims1, res["ST"], {"units": "1", "long_name": "total-order Sobol index"}),
        "ST_conf": (dims1, res["ST_conf"], {"units": "1", "long_name": f"ST {half}"}),
        "S2": (dims2, res["S2"], {"units": "1", "long_name": "second-order Sobol index "
                                  "(upper triangle; NaN elsewhere)"}),
        "S2_conf": (dims2, res["S2_conf"], {"units": "1", "long_name": f"S2 {half}"}),
        "constant": (("output", "gauge"), constant,
                     {"units": "1", "long_name": "the output is the same for every sample: "
                      "its indices are undefined (NaN)"}),
        "variance": (("output", "gauge"), variance,
                     {"units": "output units squared", "long_name": "variance of the output "
                      "over the samples"}),
        "censored": (("gauge",), censored,
                     {"units": "1", "long_name": "samples whose flow never reached the gauge "
                      "(arrival time censored at t_end)"}),
        "S1_convergence": (("n_base",) + dims1, conv["S1"],
                           {"units": "1", "long_name": "S1 from the first n_base (2D+2) runs"}),
        "S1_conf_convergence": (("n_base",) + dims1, conv["S1_conf"],
                                {"units": "1", "long_name": f"S1 {half}, by n_base"}),
        "ST_convergence": (("n_base",) + dims1, conv["ST"],
                           {"units": "1", "long_name": "ST from the first n_base (2D+2) runs"}),
        "ST_conf_convergence": (("n_base",) + dims1, conv["ST_conf"],
                                {"units": "1", "long_name": f"ST {half}, by n_base"}),
    }
    coords = {
        **index_coords(outputs, units, gauges, names),
        "n_base": ("n_base", np.array(sizes), {"units": "1", "long_name": "Sobol base sample "
                                               "count N of the prefix"}),
    }
    # Conventions, title, source, history, versions, code_hash
    attrs = cf_attrs(f"debrisflow Sobol indices of study {ds.attrs.get('study', '')}")
    attrs.update({"N": N, "seed": seed, "second_order": int(so), "conf_level": conf_level,
             "num_resamples": num_resamples, "convergence_resamples": convergence_resamples,
             "problem": ds.attrs["problem"], "runs": int(ds.sizes["sample"]),
             "study": ds.attrs.get("study", ""), "t_end": ds.attrs.get("t_end"),
             "method": "SALib.analyze.sobol (Saltelli 2002, 2010) on SALib.sample.sobol"})
    if noise is not None:
        data.update(_noise_vars(noise, ds, outputs, num_resamples, conf_level, seed, log))
        attrs.update(_noise_attrs(noise))
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _version(dist: str) -> str:
    try:
        return version(dist)
    except PackageNotFoundError:
        return "not installed"


def _noise_attrs(noise) -> dict:
    return dict(noise_samples=int(noise.attrs["M"]),
                noise_relative_step=float(noise.attrs["relative_step"]),
                noise_runs=int(noise.attrs["runs"]), noise_wall=float(noise.attrs["wall"]),
                noise_solver_time=float(noise.attrs.get("solver_time", np.nan)),
                noise_base_unequal=int((~noise["base_equal"].values).sum()),
                noise_stencil=str(noise.attrs.get("method", "pair")),
                noise_method=("var(Y+ - 2 Y + Y-) / 6 / var(Y): M study samples rerun "
                              "with every input moved both ways by relative_step"
                              if noise.attrs.get("method") == "second_difference" else
                              "var(Y_perturbed - Y_base) / 2 / var(Y): M study samples "
                              "rerun with every input moved by relative_step")
                + " (solver.study.noise)")


def emulator_dataset(ds, settings: dict, *, num_resamples=200, conf_level=0.95, log=None,
                     noise=None, convergence=True) -> xr.Dataset:
    """``sobol.zarr`` of an emulator study: the Saltelli method's variables and dims
    (S1, ST, S2 and their ``_conf`` half-widths, ``constant``, ``variance``,
    ``censored``), each interval over the Gaussian process's posterior paths and a
    bootstrap of the pick-freeze design (:mod:`solver.study.emulator`), plus its ends
    (``_low``, ``_high``), the two parts of its spread (``_sd_emulator``, ``_sd_mc``),
    the k-fold cross-validation (``Q2``, ``RMSE``) and, for a nested (Sobol) design, the
    indices against the training size (``S1_convergence`` ... over ``n_train``).

    Censored arrivals (t_end where the flow never reached the gauge) are fitted as
    stored, as the Saltelli method analyses them, and counted; the cross-validation
    shows what the step they make costs the fit."""
    prob = S.load_problem(ds)
    outputs = json.loads(ds.attrs["outputs"])
    names = prob["names"]
    gauges = ds["gauge"].values
    seed, so = int(ds.attrs["seed"]), bool(int(ds.attrs["second_order"]))
    r = E.analyze_emulator(ds, settings, num_resamples=num_resamples, conf_level=conf_level,
                           log=log, convergence=convergence)
    res = r["res"]
    censored = (~ds["reached"].values).sum(axis=0).astype(np.int64)
    units = {o: OUTPUTS.get(o, "1") for o in outputs}
    dims1 = ("output", "gauge", "parameter")
    dims2 = dims1 + ("parameter_2",)
    pct = f"{100 * conf_level:g}%"
    what = (f"over {settings['paths']} posterior paths x {num_resamples} bootstrap resamples "
            f"of the pick-freeze design")
    data = {}
    for k, dims, name in (("S1", dims1, "first-order Sobol index"),
                          ("ST", dims1, "total-order Sobol index"),
                          ("S2", dims2, "second-order Sobol index (upper triangle; NaN "
                           "elsewhere)")):
        data[k] = (dims, res[k], {"units": "1", "long_name": f"{name}: mean over the "
                                  "emulator's posterior paths"})
        data[f"{k}_conf"] = (dims, res[f"{k}_conf"], {
            "units": "1", "long_name": f"{k} half-width of the {pct} interval {what}"})
        data[f"{k}_low"] = (dims, res[f"{k}_low"], {
            "units": "1", "long_name": f"{k}, lower end of the {pct} interval {what}"})
        data[f"{k}_high"] = (dims, res[f"{k}_high"], {
            "units": "1", "long_name": f"{k}, upper end of the {pct} interval {what}"})
        data[f"{k}_sd_emulator"] = (dims, res[f"{k}_sd_emulator"], {
            "units": "1", "long_name": f"{k}: standard deviation over the posterior paths "
            "(the emulator's uncertainty)"})
        data[f"{k}_sd_mc"] = (dims, res[f"{k}_sd_mc"], {
            "units": "1", "long_name": f"{k}: mean bootstrap standard deviation within a "
            "path (the Monte Carlo error of the pick-freeze design)"})
    og = ("output", "gauge")
    data.update({
        "constant": (og, r["constant"], {"units": "1", "long_name": "the output is the same "
                                         "for every run: its indices are undefined (NaN)"}),
        "variance": (og, r["variance"], {"units": "output units squared",
                                         "long_name": "variance of the output over the runs"}),
        "censored": (("gauge",), censored, {
            "units": "1", "long_name": "runs whose flow never reached the gauge (arrival time "
            "censored at t_end, fitted as that value)"}),
        "Q2": (og, r["Q2"], {"units": "1", "long_name": f"{settings['folds']}-fold "
                             "cross-validated Q2 of the emulator: 1 - sum of squared "
                             "prediction errors / sum of squares about the mean (warning "
                             "below 0.9)"}),
        "RMSE": (og, r["RMSE"], {"units": "the output's: " + ", ".join(
            f"{u} ({o})" for o, u in units.items()), "long_name": f"{settings['folds']}-fold "
            "cross-validated root-mean-square prediction error of the emulator"}),
    })
    coords = index_coords(outputs, units, gauges, names)
    if r["sizes"]:
        for k in ("S1", "S1_conf", "ST", "ST_conf"):
            data[f"{k}_convergence"] = (("n_train",) + dims1, r["conv"][k], {
                "units": "1", "long_name": f"{k} from an emulator fitted to the design's "
                "first n_train runs (a nested Sobol design; paths / 4, no restarts)"})
        coords["n_train"] = ("n_train", np.array(r["sizes"]), {
            "units": "1", "long_name": "training runs: the first n_train points of the design"})
    attrs = cf_attrs(f"debrisflow Sobol indices of study {ds.attrs.get('study', '')} "
                     "(Gaussian-process emulator)")
    attrs.update({
        "N": int(ds.attrs["N"]), "seed": seed, "second_order": int(so),
        "conf_level": conf_level, "num_resamples": num_resamples,
        "problem": ds.attrs["problem"], "runs": int(ds.sizes["sample"]),
        "study": ds.attrs.get("study", ""), "t_end": ds.attrs.get("t_end"),
        "study_method": "emulator", "design": str(ds.attrs.get("design", "")),
        "emulator": json.dumps(settings), "fitted_kernels": json.dumps(r["kernels"]),
        "scikit_learn_version": _version("scikit-learn"),
        "q2_warn": E.Q2_WARN,
        "method": ("Gaussian-process emulator (scikit-learn GaussianProcessRegressor, "
                   f"{settings['kernel']} kernel with a white-noise term) of each output "
                   f"and gauge, fitted to {int(ds.sizes['sample'])} runs of a "
                   f"{ds.attrs.get('design')} design; S1 (Saltelli 2010), ST (Jansen) and "
                   f"S2 (Saltelli 2002) over {settings['paths']} posterior sample paths on "
                   f"a Saltelli design of base size {settings['mc_samples']}, bootstrapped "
                   "(Le Gratiet, Cannamela & Iooss 2014, doi:10.1137/130926869)"),
    })
    if noise is not None:
        data.update(_noise_vars(noise, ds, outputs, num_resamples, conf_level, seed, log))
        attrs.update(_noise_attrs(noise))
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _noise_vars(noise, ds, outputs, num_resamples, conf_level, seed, log):
    if noise.attrs.get("study_fingerprint") != ds.attrs.get("fingerprint"):
        raise NoiseMismatch(
            "analyze: the noise store is of another study (its study_fingerprint "
            f"{noise.attrs.get('study_fingerprint')!r}, the study's "
            f"{ds.attrs.get('fingerprint')!r})"
            ": run rule noise again, which remeasures it (snakemake -j2 --forcerun noise)")
    if log and int((~noise["base_equal"].values).sum()):
        log(f"analyze: {int((~noise['base_equal'].values).sum())} noise base runs differ from "
            "the stored study values: the solver changed since the study was run, or its runs "
            "are not reproducible (debrisflow rerun tells which)")
    r = N.shares(noise, ds, outputs, num_resamples=num_resamples, conf_level=conf_level,
                 seed=seed)
    M = int(noise.attrs["M"])
    og = ("output", "gauge")
    pct = f"{100 * conf_level:g}%"
    if log:
        for o, out in enumerate(outputs):
            for g, gx in enumerate(ds["gauge"].values):
                log(f"analyze: numerical noise share of {out} at {gx:g} m: "
                    f"{r['noise_share'][o, g]:.3g} ({pct} interval {r['noise_share_low'][o, g]:.3g}"
                    f" to {r['noise_share_high'][o, g]:.3g}; {r['noise_pairs_used'][o, g]} of "
                    f"{M} pairs)")
        if r["noise_failed"]:
            log(f"analyze: {int(r['noise_failed'])} of {M} noise pairs had a failed run: left "
                "out of the noise share (counted in noise_failed)")
    return {
        "noise_share": (og, r["noise_share"], {
            "units": "1", "long_name": "numerical share of the output's variance: "
            "var(Y_perturbed - Y_base) / 2 / var(Y), inputs moved by a relative "
            f"{float(noise.attrs['relative_step']):g}"}),
        "noise_share_low": (og, r["noise_share_low"], {
            "units": "1", "long_name": f"noise_share, lower end of the {pct} bootstrap interval"}),
        "noise_share_high": (og, r["noise_share_high"], {
            "units": "1", "long_name": f"noise_share, upper end of the {pct} bootstrap interval"}),
        "noise_pairs_used": (og, r["noise_pairs_used"], {
            "units": "1", "long_name": "noise pairs (of noise_samples) whose two runs "
            "succeeded: the pairs of the noise share"}),
        "noise_failed": ((), r["noise_failed"], {
            "units": "1", "long_name": "noise pairs with a failed run (left out of the share)"}),
        "noise_censored": (("gauge",), r["noise_censored"], {
            "units": "1", "long_name": "noise pairs with an arrival censored at t_end (kept, "
            "as the study analyses them)"}),
        "noise_censored_mixed": (("gauge",), r["noise_censored_mixed"], {
            "units": "1", "long_name": "noise pairs where one run reached the gauge and the "
            "other did not"}),
    }


def write_finished(ds, path) -> None:
    """Write ``sobol.zarr`` atomically (a temporary sibling, renamed into place), its
    metadata consolidated: a reader never sees half of one."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.creating-{os.getpid()}")
    if tmp.exists():
        shutil.rmtree(tmp)
    write_dataset(ds, tmp, mode="w-")
    if path.exists():
        shutil.rmtree(path)
    os.rename(tmp, path)


def analyze_store(study_path, out_path, *, num_resamples=200, conf_level=0.95, log=None,
                  noise_path=None, emulator=None):
    """Rule ``analyze``: read ``study.zarr`` (and ``noise.zarr``), write ``sobol.zarr``.

    ``emulator``: the config's ``study.emulator`` (for a study whose method is
    emulator)."""
    ds = S.load_verified(study_path)  # every chunk against its checksum, read once
    noise = S.open_zarr(noise_path).load() if noise_path else None  # CRC32C checked on read
    return analyze_loaded(ds, noise, study_path, out_path, num_resamples=num_resamples,
                          conf_level=conf_level, log=log, emulator=emulator)


def analyze_loaded(ds, noise, study_path, out_path, *, num_resamples=200, conf_level=0.95,
                   log=None, emulator=None):
    """:func:`analyze_store` of a study dataset already read and verified (``ds``, and
    ``noise``, the noise dataset or None): write ``sobol.zarr`` at ``out_path``, log what
    the analysis found, return the dataset (the report computes the indices this way,
    from the stores it reads once: :func:`solver.study.report.build_report`)."""
    res = analyze_dataset(ds, num_resamples=num_resamples, conf_level=conf_level,
                          store_path=str(study_path), log=log, noise=noise,
                          emulator=emulator)
    write_finished(res, out_path)
    if log:
        for g, gx in enumerate(res["gauge"].values):
            if res["censored"].values[g]:
                log(f"analyze: gauge {gx:g} m: {int(res['censored'].values[g])} of "
                    f"{res.attrs['runs']} samples never reached it (arrival censored at "
                    f"t_end = {res.attrs['t_end']:g} s)")
        if "Q2" in res:
            low = [f"{o} at {g:g} m (Q2 {res['Q2'].values[i, j]:.3f})"
                   for i, o in enumerate(res["output"].values)
                   for j, g in enumerate(res["gauge"].values)
                   if res["Q2"].values[i, j] < res.attrs["q2_warn"]]
            if low:
                log("analyze: WARNING: the emulator does not follow " + ", ".join(low)
                    + f" (cross-validated Q2 < {res.attrs['q2_warn']}): their indices are "
                    "the emulator's, not the model's; more runs, or the Saltelli method")
            log(f"analyze: emulated Sobol indices of {list(res['output'].values)} at "
                f"{res.sizes['gauge']} gauges from {res.attrs['runs']} runs, wrote {out_path}")
        else:
            log(f"analyze: Sobol indices of {list(res['output'].values)} at "
                f"{res.sizes['gauge']} gauges, N = {res.attrs['N']}, wrote {out_path}")
    return res


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m solver.study.analyze")
    p.add_argument("--study", required=True, help="study.zarr")
    p.add_argument("--out", required=True, help="sobol.zarr to write")
    p.add_argument("--bootstrap", type=int, default=200)
    p.add_argument("--conf-level", type=float, default=0.95)
    p.add_argument("--noise", default=None, help="noise.zarr (rule noise's runs): "
                   "the numerical share of each output's variance")
    p.add_argument("--emulator", default="", help="the config's study.emulator (JSON), for a "
                   "study whose method is emulator (empty: the schema's defaults)")
    a = p.parse_args(argv)
    log = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
    if not Path(a.study).exists():
        log(f"analyze: {a.study}: no such study store")
        return 2
    try:
        analyze_store(a.study, a.out, num_resamples=a.bootstrap, conf_level=a.conf_level,
                      log=log, noise_path=a.noise,
                      emulator=json.loads(a.emulator) if a.emulator else None)
    except DebrisflowError as e:  # failed or pending samples (3), a damaged store (2)
        log(f"analyze: {e}" if isinstance(e, S.StoreDamaged) else str(e))
        return e.exit_code
    return 0


if __name__ == "__main__":
    sys.exit(main())
