"""Step 4: ``results/<study>/report.html``, one self-contained page.

The figures are :mod:`solver.study.figures`.  Each is embedded in the page as a
base64 ``data:`` URI, so the page needs nothing else, and is also written beside
it in ``figures/`` (the page does not point there: nothing outside the page is
needed, and nothing outside the results folder is referenced).  The page's style
and its self-check script are the files ``solver/data/report.css`` and
``report.js``; this module writes the HTML: the sections, their tables and the
sentences that say what the study found.
"""

from __future__ import annotations

import argparse
import base64
import csv
import html
import json
import math
import sys
from importlib import resources
from pathlib import Path

import numpy as np
import yaml

from solver.accuracy import describe_column, format_errors, time_step_limited
from solver.errors import DebrisflowError
from solver.study import store as S
from solver.study.config import OUTPUTS
from solver.study.figures import (
    LABELS,
    WARN_SHARE,
    base_run,
    fig_convergence,
    fig_envelope,
    fig_indices,
    fig_runstats,
    fig_s2,
    fig_scatter,
    pct,
    png,
    units_of,
)
from solver.study.noise import out_of_bounds


def run_stats(ds) -> dict:
    status = S.status_array(ds)
    wall = ds["wall_time"].values
    sessions = json.loads(ds.attrs.get("sessions", "[]"))
    study_wall = sum(s["wall"] for s in sessions)
    runs_timed = sum(s["runs"] for s in sessions)
    reached = ds["reached"].values
    return {
        "runs": int(status.size),
        "ok": int(np.sum(status == S.OK)),
        "failed": int(np.sum(np.char.startswith(status, "failed"))),
        "pending": int(np.sum(status == S.PENDING)),
        "censored": {float(g): int((~reached[:, k]).sum())
                     for k, g in enumerate(ds["gauge"].values)},
        "solver_time_total": float(np.nansum(wall)),
        "solver_time_mean": float(np.nanmean(wall)) if np.any(np.isfinite(wall)) else np.nan,
        "solver_time_median": float(np.nanmedian(wall)) if np.any(np.isfinite(wall))
        else np.nan,
        "solver_time_max": float(np.nanmax(wall)) if np.any(np.isfinite(wall)) else np.nan,
        "study_wall": study_wall,
        "runs_per_s": runs_timed / study_wall if study_wall > 0 else np.nan,
        "sessions": sessions,
        "workers": max([s["workers"] for s in sessions], default=0),
    }


#: the page's style and its self-check script: package data, real files (solver/data)
CSS = (resources.files("solver") / "data" / "report.css").read_text()
CHECK_JS = (resources.files("solver") / "data" / "report.js").read_text()


def _table(head, rows, left=1):
    h = "".join(f"<th class='l'>{html.escape(str(c))}</th>" if i < left else
                f"<th>{html.escape(str(c))}</th>" for i, c in enumerate(head))
    body = ""
    for r in rows:
        body += "<tr>" + "".join(
            f"<td class='l'>{html.escape(str(c))}</td>" if i < left else
            f"<td>{html.escape(str(c))}</td>" for i, c in enumerate(r)) + "</tr>"
    return f"<table><tr>{h}</tr>{body}</table>"


def distribution_text(d: dict, units: str) -> str:
    """A parameter's distribution in words, its parameters with their units (``d``: one
    entry of the problem's ``distributions``, :func:`solver.study.config.problem`)."""
    u = "" if units in ("1", "") else f" {units}"
    if d["dist"] == "normal":
        return (f"normal, mean {d['mean']:g}{u}, sd {d['sd']:g}{u} (before truncation), "
                "truncated to [low, high]")
    if d["dist"] == "triangular":
        return f"triangular, mode {d['mode']:g}{u}"
    if d["dist"] == "log_uniform":
        return "log-uniform (the logarithm uniform in [log low, log high])"
    return "uniform"


def parameter_table(prob: dict) -> str:
    """The study's parameters: scene key, distribution with its parameters, bounds, units
    (a problem without ``distributions``: every parameter uniform)."""
    dists = prob.get("distributions") or [{"dist": "uniform"}] * prob["num_vars"]
    table = _table(["parameter (scene key)", "distribution", "low", "high", "units"],
                   [(n, distribution_text(d, units_of(n)), f"{b[0]:g}", f"{b[1]:g}",
                     units_of(n))
                    for n, d, b in zip(prob["names"], dists, prob["bounds"], strict=False)],
                   left=2)
    if prob.get("distributions"):
        table += ("<p>The indices apportion each output's variance under these "
                  "distributions: an input drawn from a narrower distribution within the "
                  "same bounds has less variance to pass on, and a smaller share.</p>")
    return table


def accuracy_section(acc_dir) -> str:
    """HTML for one ``debrisflow accuracy`` result folder: its plot (embedded) and table."""
    acc_dir = Path(acc_dir)
    rows = list(csv.DictReader(open(acc_dir / "accuracy.csv")))
    png = (acc_dir / "accuracy.png").read_bytes()
    uri = "data:image/png;base64," + base64.b64encode(png).decode("ascii")
    err_cols = [c for c in ("l1_error", "arrival_error_max", "peak_error_max") if c in rows[0]]
    units = {"l1_error": "L1 depth error / mass", "arrival_error_max": "arrival error, max (s)",
             "peak_error_max": "peak depth error, max (relative)"}
    head = ["scheme", "cells", "solver wall time (ms)"] + [units[c] for c in err_cols]
    tab = _table(head, [[r["scheme"], r["cells"], f"{1e3 * float(r['wall_time']):.2f}"]
                        + [f"{float(r[c]):.3g}" for c in err_cols] for r in rows], left=1)
    ref = html.escape(rows[0].get("reference", ""))
    warn = "".join(f"<p class='warn'>{html.escape(t)}</p>"
                   for t in convergence_warnings(acc_dir))
    # the command that made this table (accuracy.json), else the scene's default one
    cmd = _accuracy_doc(acc_dir).get("command") or f"debrisflow accuracy {acc_dir.name}"
    return (f"<img src='{uri}' alt='accuracy {html.escape(acc_dir.name)}'>"
            f"<p class='note'>Scene <code>{html.escape(acc_dir.name)}</code>; error against: "
            f"{ref}. Reproduce: <code>{html.escape(cmd)}</code>."
            f"</p>{tab}{warn}")


def _accuracy_doc(acc_dir):
    path = Path(acc_dir) / "accuracy.json"
    return json.loads(path.read_text()) if path.exists() else {}


def convergence_warnings(acc_dir, scheme=None) -> list:
    """One sentence per output (of ``scheme``, or of every scheme) whose error does
    not fall at every refinement in a ``debrisflow accuracy`` result."""
    doc = _accuracy_doc(acc_dir)
    conv, out = doc.get("convergence") or {}, []
    tsc = doc.get("time_step_check")
    if tsc and (scheme is None or scheme == doc.get("reference", {}).get("scheme")):
        for col, err in time_step_limited(doc):
            out.append(f"{describe_column(col)} ({doc['reference']['scheme']}) changes by "
                       f"{format_errors(col, [err])} at {tsc['cells']} cells when the Courant "
                       f"number goes from {tsc['cfl']:g} to {tsc['cfl_fine']:g}: the time step "
                       "sets it by that much, which refining the grid at a fixed cfl does not "
                       "show.")
    for s, per in conv.items():
        if scheme is not None and s != scheme:
            continue
        for col, e in per.items():
            if e.get("falls") is not False:
                continue
            errs = [math.inf if v == "inf" else (math.nan if v is None else float(v))
                    for v in e["errors"]]
            ref = e.get("reference_error")
            rtxt = "" if ref is None else (
                f"; the reference's own error is about {format_errors(col, [float(ref)])}")
            out.append(f"{describe_column(col)} ({s}) does not converge monotonically: its "
                       f"error is {format_errors(col, errs)} at "
                       f"{' / '.join(map(str, e['cells']))} cells{rtxt}.")
    return out


def resolution_section(ds, accuracy_dirs) -> str:
    """HTML: the outputs that the accuracy study of the study's own scene and scheme shows
    not converging with resolution, as one list under one sentence that says what it
    means for the indices (seven paragraphs each repeating it were a wall of red)."""
    notes = resolution_notes(ds, accuracy_dirs)
    if not notes:
        return ""
    scene = yaml_scene(ds)
    cells = scene.get("numerics", {}).get("cells")
    return ("<p class='warn'><b>Resolution</b> (the accuracy study of this scene and scheme, "
            f"docs/accuracy.md): the study runs at {cells} cells, so its indices describe "
            "the model at that resolution; a change of resolution moves these outputs by "
            "about the errors given, for every sample alike or not:</p><ul class='warn'>"
            + "".join(f"<li>{html.escape(t)}</li>" for t in notes) + "</ul>")


def yaml_scene(ds) -> dict:
    """The study's resolved scene (its attribute), {} where there is none (another model)."""
    scene = yaml.safe_load(ds.attrs.get("scene") or "{}")
    return scene if isinstance(scene, dict) else {}


def resolution_notes(ds, accuracy_dirs) -> list:
    """Sentences for the study's outputs that the accuracy study of its own scene and
    scheme shows not converging with resolution."""
    if not accuracy_dirs:
        return []
    scene = yaml_scene(ds)
    if not scene:  # a study of another model (tests): no scene
        return []
    notes = []
    for d in accuracy_dirs:
        if Path(d).name == scene.get("name"):
            notes += convergence_warnings(d, scene.get("numerics", {}).get("scheme"))
    return notes


def noise_section(sob, noise=None) -> str:
    """HTML: the numerical share of each output's variance, a warning above 1%, and the
    noise runs that failed or were censored (none dropped silently)."""
    if "noise_share" not in sob:
        return ("<p class='warn'>No noise measurement for this study (analyze was run without "
                "noise.zarr): how much of each output's variance is numerical is unknown.</p>")
    outs = list(map(str, sob["output"].values))
    gauges = sob["gauge"].values
    M = int(sob.attrs.get("noise_samples", 0))
    step = float(sob.attrs.get("noise_relative_step", np.nan))
    conf = 100 * float(sob.attrs["conf_level"])
    rows, warns = [], []
    for o, out in enumerate(outs):
        for g, gx in enumerate(gauges):
            sh = float(sob["noise_share"].values[o, g])
            lo = float(sob["noise_share_low"].values[o, g])
            hi = float(sob["noise_share_high"].values[o, g])
            used = int(sob["noise_pairs_used"].values[o, g])
            flag = "above 1%: WARNING" if sh > WARN_SHARE else (
                "could be above 1%" if hi > WARN_SHARE else "below 1%")
            rows.append((LABELS.get(out, out), f"{gx:g} m", pct(sh),
                         f"{pct(lo)} to {pct(hi)}", f"{used} of {M}", flag))
            if sh > WARN_SHARE:
                warns.append(
                    f"<p class='warn'><b>Warning:</b> {pct(sh)} of the variance of the "
                    f"{html.escape(LABELS.get(out, out))} at {gx:g} m is numerical noise (the "
                    "solver's own scatter, not the inputs): more than 1%. Its indices are not "
                    "to be trusted to that level, and the noise inflates the total indices "
                    "(ST) and the interactions; a finer grid or a smoother solver is needed "
                    "before they are read as sensitivity.</p>")
            elif hi > WARN_SHARE:
                warns.append(
                    f"<p class='warn'>The numerical noise of the "
                    f"{html.escape(LABELS.get(out, out))} at {gx:g} m is {pct(sh)} of its "
                    f"variance, but its {conf:g}% interval reaches {pct(hi)}: with {M} pairs "
                    "more than 1% cannot be ruled out (raise study.noise.samples).</p>")
    tab = _table(["output", "gauge", "numerical share of variance",
                  f"{conf:g}% interval", "pairs used", ""], rows, left=2)
    extra = []
    failed = int(sob["noise_failed"].values) if "noise_failed" in sob else 0
    if failed:
        extra.append(f"<p class='warn'>{failed} of {M} noise pairs had a failed run: they are "
                     "left out of the share (listed below).</p>")
    cens = sob["noise_censored"].values if "noise_censored" in sob else np.zeros(gauges.size)
    mixed = sob["noise_censored_mixed"].values if "noise_censored_mixed" in sob else cens * 0
    if np.any(cens):
        extra.append("<p class='note'>Noise pairs with an arrival censored at t_end (kept in "
                     "the share, as the study analyses them): " + ", ".join(
                         f"{int(c)} at {gx:g} m" + (f" ({int(m)} with one run reaching the "
                                                    "gauge and the other not)" if m else "")
                         for c, m, gx in zip(cens, mixed, gauges, strict=False) if c) + ".</p>")
    if noise is not None:
        frows = []
        for which in ("base", "perturbed"):
            st = np.array([str(x) for x in np.asarray(noise[f"{which}_status"].values,
                                                       dtype=object)])
            for i in np.nonzero(st != "ok")[0]:
                frows.append((int(noise["sample"].values[i]), which, st[i][:200]))
        if frows:
            extra.append(_table(["sample", "run", "status"], sorted(frows), left=3))
    unequal = int(sob.attrs.get("noise_base_unequal", 0))
    if unequal:
        extra.append(f"<p class='warn'>{unequal} of the {M} base reruns did not equal the "
                     "stored study values: the solver changed after the study ran, or runs "
                     "are not reproducible.</p>")
    cost = (f"{int(sob.attrs.get('noise_runs', 0))} extra runs, "
            f"{float(sob.attrs.get('noise_wall', np.nan)):.1f} s wall")
    intro = (f"<p>How much of each output's variance is numerical: {M} samples of the study "
             "(the first Sobol points, spread over the whole box) were run again as stored and "
             f"with every input moved by a relative {step:g}. A smooth output changes by "
             "about that fraction; anything more is scatter the solver makes by itself (a "
             "cell edge crossing a gauge, a sliver cell at the gate). The two runs of a pair "
             "are two draws of that scatter, so the numerical share of the variance is "
             "var(Y<sub>moved</sub> - Y<sub>base</sub>) / 2 / var(Y). Numerical variance is "
             f"read by the Sobol analysis as sensitivity. Cost: {cost}.</p>")
    if sob.attrs.get("noise_stencil") == "second_difference":
        intro = intro.replace(
            "var(Y<sub>moved</sub> - Y<sub>base</sub>) / 2 / var(Y)",
            "var(Y<sub>+</sub> - 2 Y + Y<sub>-</sub>) / 6 / var(Y), from runs moved both ways "
            "(the second difference cancels the smooth change of the step)")
    return intro + tab + "".join(warns) + "".join(extra)


def bounds_section(viol, study_path) -> str:
    """HTML: every run outside physical bounds, with the command that reruns it."""
    if not viol:
        return ("<p>Every run is within physical bounds: no arrival earlier than a "
                "frictionless dam break allows (solver.bounds.earliest_arrival of the sample's "
                "scene), no non-finite output, no negative depth.</p>")
    rows = [(v["sample"], "" if v["gauge"] is None else f"{v['gauge']:g} m", v["what"],
             f"{v['value']:.4g}", v["bound"], v["command"]) for v in viol]
    shown = rows[:500]
    more = (f"<p class='note'>... and {len(rows) - 500} more (solver.study.noise."
            "out_of_bounds lists them all).</p>") if len(rows) > 500 else ""
    return (f"<p class='warn'>{len(viol)} value(s) of {len({v['sample'] for v in viol})} run(s) "
            "are outside physical bounds: an arrival no front could make (earlier than a "
            "frictionless dam break from the release), a non-finite output or a negative "
            "depth. They enter the indices as they are; rerun one to see it.</p>"
            + _table(["sample", "gauge", "value of", "value", "bound", "rerun"], shown, left=3)
            + more)


def dominant_sentences(sob) -> list:
    """One sentence per output: the inputs that dominate it at each gauge (by ST)."""
    outs = list(map(str, sob["output"].values))
    params = list(map(str, sob["parameter"].values))
    out = []
    for o, name in enumerate(outs):
        parts = []
        for g, gx in enumerate(sob["gauge"].values):
            if bool(sob["constant"].values[o, g]):
                parts.append(f"at {gx:g} m by nothing (it is the same in every run)")
                continue
            st, cf = sob["ST"].values[o, g], sob["ST_conf"].values[o, g]
            order = [j for j in np.argsort(-st) if np.isfinite(st[j])]
            top = [order[0]] + [j for j in order[1:3] if st[j] >= max(0.1, st[order[0]] / 3)]
            names = [f"{params[j]} (ST {st[j]:.2f} ± {cf[j]:.2f})" for j in top]
            txt = names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]
            parts.append(f"at {gx:g} m by {txt}")
        out.append(f"The {LABELS.get(name, name)} is dominated " + "; ".join(parts) + ".")
    return out


def estimator_note(sob) -> str:
    """Why an S1 can exceed its ST or dip below 0 here: estimator noise, read the intervals."""
    outs = list(map(str, sob["output"].values))
    params = list(map(str, sob["parameter"].values))
    cases = []
    for o, name in enumerate(outs):
        for g, gx in enumerate(sob["gauge"].values):
            for j, pn in enumerate(params):
                s1, c1 = sob["S1"].values[o, g, j], sob["S1_conf"].values[o, g, j]
                st, ct = sob["ST"].values[o, g, j], sob["ST_conf"].values[o, g, j]
                if not (np.isfinite(s1) and np.isfinite(st)):
                    continue
                if s1 > st:
                    ok = s1 - c1 <= st + ct
                    cases.append(f"S1 {s1:.3f} ± {c1:.3f} > ST {st:.3f} ± {ct:.3f} for {pn}, "
                                 f"{LABELS.get(name, name)} at {gx:g} m ("
                                 + ("the intervals overlap" if ok else
                                    "the intervals do not overlap: more samples are needed, or "
                                    "numerical noise is at work") + ")")
                if s1 < 0:
                    ok = s1 + c1 >= 0
                    cases.append(f"S1 {s1:.3f} ± {c1:.3f} < 0 for {pn}, "
                                 f"{LABELS.get(name, name)} at {gx:g} m ("
                                 + ("its interval holds 0" if ok else
                                    "its interval excludes 0: more samples are needed") + ")")
    base = (f"from an emulator fitted to {sob.attrs['runs']} runs (Monte Carlo on its "
            f"posterior paths, base size {json.loads(sob.attrs['emulator'])['mc_samples']})"
            if sob.attrs.get("study_method") == "emulator"
            else f"from N = {sob.attrs['N']} base points")
    txt = ("<p>A first-order index is a part of its total index, and both are shares of a "
           "variance: the true indices have 0 &le; S1 &le; ST. The values here are estimates "
           f"{base}, so an S1 above its ST, or below 0, is "
           "estimator noise, not physics: read the intervals; where they overlap, the "
           "difference is not resolved.</p>")
    if cases:
        txt += (f"<p class='note'>In this study ({len(cases)}): "
                + "; ".join(html.escape(c) for c in cases[:30])
                + (" ..." if len(cases) > 30 else "") + ".</p>")
    return txt


def emulator_section(sob) -> str:
    """An emulator study's method, budget, cross-validation table and warnings."""
    em = json.loads(sob.attrs["emulator"])
    warn_at = float(sob.attrs.get("q2_warn", 0.9))
    outs = list(map(str, sob["output"].values))
    rows, warns = [], []
    for o, out in enumerate(outs):
        u = OUTPUTS.get(out, "1")
        for g, gx in enumerate(sob["gauge"].values):
            q2, rmse = float(sob["Q2"].values[o, g]), float(sob["RMSE"].values[o, g])
            cens = int(sob["censored"].values[g]) if out == "arrival_time" else 0
            sd = float(np.sqrt(sob["variance"].values[o, g]))
            flag = ""
            if bool(sob["constant"].values[o, g]):
                flag = "constant: no indices"
            elif not q2 >= warn_at:
                flag = f"WARNING: Q2 < {warn_at:g}"
                warns.append(f"{LABELS.get(out, out)} at {gx:g} m: cross-validated Q2 "
                             f"{q2:.3f} (RMSE {rmse:.3g} {u} against a spread of {sd:.3g} {u})")
            e = float(np.nanmax(sob["ST_sd_emulator"].values[o, g]))
            m = float(np.nanmax(sob["ST_sd_mc"].values[o, g]))
            rows.append((LABELS.get(out, out), f"{gx:g} m", f"{q2:.3f}", f"{rmse:.3g} {u}",
                         f"{sd:.3g} {u}", cens if out == "arrival_time" else "",
                         f"{e:.3f} / {m:.3f}", flag))
    tab = _table(["output", "gauge", "Q2 (1)", "RMSE", "standard deviation of the output",
                  "censored runs", "ST spread: emulator / Monte Carlo (largest, 1)", ""],
                 rows, left=2)
    txt = (f"<p>Method: <b>emulator</b>. {sob.attrs['runs']} solver runs of a seeded "
           f"{html.escape(str(sob.attrs.get('design')))} design (the training budget, "
           "<code>study.emulator.runs</code>); one Gaussian process per output and gauge "
           f"(scikit-learn, {html.escape(em['kernel'])} covariance with one length scale per "
           "input and a fitted white-noise term, "
           f"{em['restarts']} optimiser restarts); the indices over {em['paths']} posterior "
           f"sample paths drawn jointly on a Saltelli design of base size {em['mc_samples']}"
           f", with {sob.attrs['num_resamples']} bootstrap resamples of it per path (Le "
           "Gratiet, Cannamela &amp; Iooss 2014, doi:10.1137/130926869). Each interval "
           "(the whiskers, and &plusmn; in the table) holds both the emulator's uncertainty "
           "and the Monte Carlo error; it does not hold a misfit of the covariance family, "
           f"which the {em['folds']}-fold cross-validation below shows.</p>")
    if warns:
        txt += ("<p class='warn'>WARNING: the emulator does not follow "
                + "; ".join(html.escape(w) for w in warns)
                + f". Where Q2 &lt; {warn_at:g} the indices are the emulator's, not the "
                "model's, and their intervals can miss: use more runs, or the Saltelli "
                "method (<code>study.method: saltelli</code>).</p>")
    if int(np.sum(sob["censored"].values)):
        txt += ("<p class='note'>Arrivals censored at t_end (the flow never reached the "
                "gauge) are fitted as that value, as the Saltelli method analyses them: a "
                "step the smooth emulator rounds off, which lowers Q2 there.</p>")
    txt += ("<p class='note'>Failed runs: none (the analysis refuses a study with failed or "
            "pending runs, naming them, as the Saltelli method does).</p>")
    return txt + tab


#: the figures drawn from the indices alone (``sobol.zarr``), by key
SOBOL_FIGURES = {"indices": fig_indices, "s2": fig_s2, "convergence": fig_convergence}


def build_report(study_path, sobol_path, out_html, figures_dir=None, base=True, log=None,
                 accuracy_dirs=(), noise_path=None):
    """Rule ``report``: write the page (and its figures into ``figures_dir``) from the
    study, its indices (rule ``analyze``'s ``sobol.zarr``) and its noise runs.

    ``accuracy_dirs``: folders written by ``debrisflow accuracy`` (what accuracy
    costs in time), shown at the end of the page.  ``base``: run the base scene once, to
    draw it in the hydrograph envelope.
    """
    ds = S.load_verified(study_path)  # every chunk against its checksum, read once
    sob = S.open_zarr(sobol_path).load()
    noise = S.open_zarr(noise_path).load() if noise_path else None
    out_html = Path(out_html)
    out_html.parent.mkdir(parents=True, exist_ok=True)
    fdir = Path(figures_dir) if figures_dir else out_html.parent / "figures"
    fdir.mkdir(parents=True, exist_ok=True)
    prob = S.load_problem(ds)
    stats = run_stats(ds)
    name = ds.attrs.get("study", "study")
    with_base = base and ds.attrs.get("model", "debrisflow") == "debrisflow"
    viol = out_of_bounds(ds, str(study_path))
    emu = sob.attrs.get("study_method") == "emulator"
    with_convergence = not emu or "n_train" in sob.coords
    done = {k: png(fig(sob), fdir / f"{k}.png") for k, fig in SOBOL_FIGURES.items()
            if k != "convergence" or with_convergence}
    for o in json.loads(ds.attrs["outputs"]):  # the outputs the indices are of
        done[f"scatter_{o}"] = png(fig_scatter(ds, o), fdir / f"scatter_{o}.png")
    done["envelope"] = png(fig_envelope(ds, base_run(ds) if with_base else None),
                           fdir / "envelope.png")
    done["runstats"] = png(fig_runstats(ds), fdir / "runstats.png")
    whiskers = ("the half-width of the interval over the emulator's posterior paths and "
                "the bootstrap (its ends: the index table)" if emu
                else "the bootstrap confidence interval")
    figs = [("indices", "Sobol indices per output and gauge",
             "First-order (S1) and total (ST) indices: the share of the output's variance due "
             "to each parameter alone, and with all its interactions. Bars: the estimate; "
             f"whiskers: {whiskers}."),
            ("s2", "Second-order indices",
             "S2[i, j]: the share of variance due to the interaction of two parameters only.")]
    for o in map(str, sob["output"].values):
        n_cens = int(np.sum(sob["censored"].values)) if "censored" in sob else 0
        note = (("Each dot is one run. Red crosses: the flow never reached the gauge (arrival "
                 "censored at t_end)." if n_cens else
                 "Each dot is one run (every run reached every gauge: no arrival is "
                 "censored).") if o == "arrival_time" else
                "Each dot is one run (where the flow never reached the gauge, the largest "
                "depth that did, below the arrival threshold).")
        figs.append((f"scatter_{o}", f"{LABELS.get(o, o)} against each parameter", note))
    figs.append(("envelope", "Hydrograph envelope at each gauge",
                 "Flow depth at each gauge over time: the range of all samples, their 5-95% "
                 "band and median, and the base scene (no parameter changed)."))
    if not emu:
        figs.append(("convergence", "Convergence with N",
                     "The indices from the first N (2D+2) runs, N = 8, 16, ...: the scrambled "
                     "Sobol sample of a smaller N is the prefix of the larger one, so this "
                     "costs no extra run."))
    elif with_convergence:
        figs.append(("convergence", "Indices against the training runs",
                     "The indices of an emulator fitted to the design's first n runs (the "
                     "first 2^k points of a scrambled Sobol design are a balanced design: "
                     "no extra run), with a quarter of the paths and no optimiser restarts "
                     "below the full budget."))
    figs.append(("runstats", "Run statistics", ""))
    parts = [(key, title, done[key], caption) for key, title, caption in figs]
    D = prob["num_vars"]
    t_end = float(ds.attrs.get("t_end", np.nan))
    ptab = parameter_table(prob)
    st = stats
    cens = ", ".join(f"{c} at {g:g} m" for g, c in st["censored"].items())
    rtab = _table(["run statistic", "value"], [
        ("runs", f"{st['runs']} (the emulator's {ds.attrs.get('design')} design)" if emu
         else f"{st['runs']} = N {ds.attrs['N']} x {st['runs'] // int(ds.attrs['N'])}"),
        ("succeeded", st["ok"]), ("failed", st["failed"]),
        ("censored (never reached the gauge)", f"{cens} (arrival set to t_end = {t_end:g} s)"),
        ("solver time, total", f"{st['solver_time_total']:.1f} s"),
        ("solver time per run, mean / median / max",
         f"{1e3 * st['solver_time_mean']:.1f} / {1e3 * st['solver_time_median']:.1f} / "
         f"{1e3 * st['solver_time_max']:.1f} ms"),
        ("study wall time (simulate)", f"{st['study_wall']:.1f} s"),
        ("throughput", f"{st['runs_per_s']:.1f} runs/s on {st['workers']} workers"),
        ("sessions (a resumed study has more than one)", len(st["sessions"])),
    ])
    rows = []
    has_noise = "noise_share" in sob
    for o, out in enumerate(map(str, sob["output"].values)):
        for g, gx in enumerate(sob["gauge"].values):
            sh = float(sob["noise_share"].values[o, g]) if has_noise else np.nan
            ntxt = (pct(sh) + (" WARNING: above 1%" if sh > WARN_SHARE else "")) \
                if has_noise else "not measured"
            for j, pn in enumerate(map(str, sob["parameter"].values)):
                s1, c1 = sob["S1"].values[o, g, j], sob["S1_conf"].values[o, g, j]
                st_, ct = sob["ST"].values[o, g, j], sob["ST_conf"].values[o, g, j]
                rows.append((LABELS.get(out, out), f"{gx:g} m", pn, f"{s1:.3f} ± {c1:.3f}",
                             f"{st_:.3f} ± {ct:.3f}", ntxt))
    if emu:  # the interval's half-width: it may be asymmetric, so its ends too
        ogj = [(o, g, j) for o in range(sob.sizes["output"]) for g in range(sob.sizes["gauge"])
               for j in range(sob.sizes["parameter"])]
        for r, (o, g, j) in zip(range(len(rows)), ogj, strict=False):
            rows[r] = rows[r][:5] + (f"[{sob['ST_low'].values[o, g, j]:.3f}, "
                                     f"{sob['ST_high'].values[o, g, j]:.3f}]",) + rows[r][5:]
    itab = _table(["output", "gauge", "parameter", "S1", "ST"]
                  + (["ST interval"] if emu else []) + [
                   "numerical noise (share of the output's variance)"], rows, left=3)
    versions = json.loads(ds.attrs.get("versions", "{}"))
    vtxt = ", ".join(f"{k} {v}" for k, v in versions.items())
    cens_note = ""
    if any(st["censored"].values()):
        cens_note = (f"<p class='warn'>Some flows never reached a gauge ({cens}): their arrival "
                     f"time is censored at t_end = {t_end:g} s, which enters the indices as "
                     "that value.</p>")
    const = [(str(sob["output"].values[o]), float(sob["gauge"].values[g]))
             for o in range(sob.sizes["output"]) for g in range(sob.sizes["gauge"])
             if bool(sob["constant"].values[o, g])]
    const_note = "".join(f"<p class='warn'>{LABELS.get(o, o)} at {g:g} m is the same in every "
                         "run: its indices are undefined.</p>" for o, g in const)
    size = (f"an emulator of {st['runs']} runs (second order "
            f"{'on' if int(ds.attrs['second_order']) else 'off'})," if emu else
            f"N = {ds.attrs['N']} "
            f"(second order {'on' if int(ds.attrs['second_order']) else 'off'}),")
    body = [f"<h1>Sobol sensitivity study <code>{html.escape(name)}</code></h1>",
            f"<p>Scene <code>{html.escape(yaml_name(ds))}</code>, {D} parameters, "
            f"{size}"
            f" seed {ds.attrs['seed']}, {st['runs']} runs; outputs "
            + ", ".join(f"{LABELS.get(o, o)} ({OUTPUTS.get(o, '1')})"
                        for o in map(str, sob["output"].values))
            + f" at gauges {', '.join(f'{g:g} m' for g in sob['gauge'].values)}.</p>",
            ptab, cens_note, const_note, "<h2>Contents</h2><ul>"
            + ("<li><a href='#emulator'>The emulator and its validation</a></li>" if emu else "")
            + "<li><a href='#dominant'>What dominates each output</a></li>"
            + "<li><a href='#noise'>Numerical noise</a></li>"
            + "<li><a href='#bounds'>Runs outside physical bounds</a></li>"
            + "".join(f"<li><a href='#{k}'>{html.escape(t)}</a></li>" for k, t, _, _ in parts)
            + "<li><a href='#table'>Index table</a></li>"
            + ("<li><a href='#accuracy'>What accuracy costs in time</a></li>"
               if accuracy_dirs else "") + "</ul>"]
    if emu:
        body.append("<h2 id='emulator'>The emulator and its validation</h2>"
                    + emulator_section(sob))
    body.append("<h2 id='dominant'>What dominates each output</h2>"
                + "".join(f"<p>{html.escape(t)}</p>" for t in dominant_sentences(sob))
                + resolution_section(ds, accuracy_dirs)
                + estimator_note(sob))
    body.append("<h2 id='noise'>Numerical noise</h2>" + noise_section(sob, noise))
    body.append("<h2 id='bounds'>Runs outside physical bounds</h2>"
                + bounds_section(viol, study_path))
    for key, title, uri, caption in parts:
        body.append(f"<h2 id='{key}'>{html.escape(title)}</h2>")
        if key == "runstats":
            body.append(rtab)
        body.append(f"<img src='{uri}' alt='{html.escape(title)}'>")
        if caption:
            body.append(f"<p class='note'>{html.escape(caption)}</p>")
    body.append("<h2 id='table'>Index table</h2>" + itab)
    if accuracy_dirs:
        body.append("<h2 id='accuracy'>What accuracy costs in time</h2><p class='note'>Error "
                    "against the solver's wall time per resolution of the study's scheme "
                    "(every scheme: <code>debrisflow accuracy SCENE</code>, docs/accuracy.md): "
                    "the cost of a study's runs at each setting. The wall times are the "
                    "median of repeated runs of the solver loop alone; the workflow's "
                    "accuracy jobs take two threads, all of the default "
                    "<code>snakemake -j2</code>, so no other job of the workflow ran beside "
                    "them.</p>")
        for d in accuracy_dirs:
            body.append(accuracy_section(d))
    body.append(f"<p class='note'>Method: {html.escape(str(sob.attrs.get('method', '')))}; "
                f"{sob.attrs.get('num_resamples')} bootstrap resamples, "
                f"{100 * float(sob.attrs['conf_level']):g}% intervals. Software: "
                f"{html.escape(vtxt)}. Rerun any sample exactly: <code>debrisflow rerun "
                f"{html.escape(str(study_path))} SAMPLE</code>.</p>")
    page = ("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
            f"<title>debrisflow study {html.escape(name)}</title><style>{CSS}</style></head>"
            "<body>" + "\n".join(body) + f"<script>{CHECK_JS}</script></body></html>")
    out_html.write_text(page)
    if log:
        if viol:
            log(f"report: {len(viol)} value(s) outside physical bounds (listed in the report; "
                f"first: sample {viol[0]['sample']}, {viol[0]['what']} {viol[0]['value']:.4g}, "
                f"bound {viol[0]['bound']})")
        log(f"report: wrote {out_html} ({len(parts)} figures, {len(page) / 1e6:.1f} MB)")
    return out_html


def yaml_name(ds):
    try:
        return str(yaml_scene(ds).get("name", ""))
    except Exception:  # noqa: BLE001  (unreadable scene YAML: no name)
        return ""


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m solver.study.report")
    p.add_argument("--study", required=True)
    p.add_argument("--sobol", required=True, help="sobol.zarr (rule analyze's)")
    p.add_argument("--out", required=True, help="report.html")
    p.add_argument("--figures", default=None, help="folder for the PNG files")
    p.add_argument("--noise", default=None, help="noise.zarr (rule noise's): its failed runs")
    p.add_argument("--accuracy", nargs="*", default=[],
                   help="folders written by `debrisflow accuracy` to include")
    a = p.parse_args(argv)
    try:
        build_report(a.study, a.sobol, a.out, a.figures,
                     log=lambda m: print(m, file=sys.stderr, flush=True),
                     accuracy_dirs=a.accuracy, noise_path=a.noise)
    except S.StoreDamaged as e:
        print(f"report: {e}", file=sys.stderr)
        return e.exit_code
    except DebrisflowError as e:  # failed or pending samples (3): the analysis says which
        print(str(e), file=sys.stderr)
        return e.exit_code
    return 0


if __name__ == "__main__":
    sys.exit(main())
