"""What an accuracy study writes: accuracy.csv, accuracy.json, accuracy.png, and the table."""

from __future__ import annotations

import csv
import json
import math
import textwrap
from pathlib import Path

import numpy as np

from solver.accuracy.convergence import (
    convergence,
    describe_column,
    fmt_value,
    format_errors,
    gauge_label,
    not_converging,
    time_step_limited,
)
from solver.accuracy.settings import CONVERGENCE_FROM, TIME_STEP_FACTOR, TIME_STEP_WARN
from solver.accuracy.study import AccuracyStudy, Row


def csv_columns(study: AccuracyStudy) -> list:
    """The CSV's columns, in order."""
    cols = ["scheme", "cells", "dx", "steps", "wall_time", "repeats"]
    if study.mode == "exact":
        cols += ["l1_error", "order_l1"]
    else:
        labels = [gauge_label(g) for g in study.gauges]
        cols += [f"arrival_error_{lab}" for lab in labels] + ["arrival_error_max", "order_arrival"]
        cols += [f"peak_error_{lab}" for lab in labels] + ["peak_error_max", "order_peak"]
    return cols + ["reference"]


def row_values(study: AccuracyStudy, row: Row) -> dict:
    vals = {"scheme": row.scheme, "cells": row.cells, "dx": row.dx, "steps": row.steps,
            "wall_time": row.wall_time, "repeats": len(row.wall_times),
            "reference": study.meta["reference_short"]}
    vals.update(row.errors)
    vals.update(row.orders)
    return vals


def _csv_number(v):
    if isinstance(v, float):
        if math.isnan(v):
            return ""
        return repr(v) if math.isfinite(v) else ("inf" if v > 0 else "-inf")
    return v


def write_csv(study: AccuracyStudy, path) -> None:
    """One row per scheme and resolution; empty cells where a value is undefined."""
    cols = csv_columns(study)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in study.rows:
            vals = row_values(study, r)
            w.writerow([_csv_number(vals.get(c, math.nan)) for c in cols])


def format_table(study: AccuracyStudy) -> str:
    """The table printed by the CLI; every number has its unit in the header."""
    lines = [f"{study.scene}: error and cost per scheme and resolution",
             f"  errors against {study.reference}",
             f"  wall time: {study.meta['timing']}"]
    if study.mode == "exact":
        head = f"{'scheme':13s} {'cells':>7s} {'dx (m)':>9s} {'steps':>6s} {'wall (ms)':>10s} " \
               f"{'L1 err/mass (-)':>16s} {'order (-)':>9s}"
        lines.append(head)
        for r in study.rows:
            lines.append(f"{r.scheme:13s} {r.cells:7d} {r.dx:9.4g} {r.steps:6d} "
                         f"{1e3 * r.wall_time:10.3f} {fmt_value(r.errors['l1_error']):>16s} "
                         f"{fmt_value(r.orders['order_l1'], spec='.2f'):>9s}")
    else:
        labels = [gauge_label(g) for g in study.gauges]
        head = (f"{'scheme':13s} {'cells':>7s} {'dx (m)':>9s} {'steps':>6s} {'wall (ms)':>10s} "
                + " ".join(f"{'arr ' + lab + ' (s)':>13s}" for lab in labels)
                + f" {'arr max (s)':>11s} {'order (-)':>9s} "
                + " ".join(f"{'peak ' + lab + ' (%)':>14s}" for lab in labels)
                + f" {'peak max (%)':>12s} {'order (-)':>9s}")
        lines.append(head)
        for r in study.rows:
            e = r.errors
            lines.append(
                f"{r.scheme:13s} {r.cells:7d} {r.dx:9.4g} {r.steps:6d} {1e3 * r.wall_time:10.3f} "
                + " ".join(f"{fmt_value(e['arrival_error_' + lab]):>13s}" for lab in labels)
                + f" {fmt_value(e['arrival_error_max']):>11s}"
                + f" {fmt_value(r.orders['order_arrival'], spec='.2f'):>9s} "
                + " ".join(f"{fmt_value(e['peak_error_' + lab], 100):>14s}" for lab in labels)
                + f" {fmt_value(e['peak_error_max'], 100):>12s}"
                + f" {fmt_value(r.orders['order_peak'], spec='.2f'):>9s}")
        ref = study.meta["reference"]
        chk = study.meta["reference_check"]
        lines.append(f"  reference ({ref['scheme']}, {ref['cells']} cells, solver "
                     f"{ref['wall_time']:.2f} s): arrival "
                     + ", ".join(
                         f"{lab} {fmt_value(a if a is not None else math.nan, spec='.4f')} s"
                         for lab, a in zip(labels, ref["arrival_time"], strict=True))
                     + "; peak " + ", ".join(
                         f"{lab} {p:.4f} m"
                         for lab, p in zip(labels, ref["peak_depth"], strict=True)))
        lines.append(f"  reference's own error, estimated by {chk['cells']} cells against it: "
                     "arrival " + ", ".join(
                         f"{lab} {fmt_value(a if a is not None else math.inf)} s"
                         for lab, a in zip(labels, chk["arrival_error"], strict=True))
                     + "; peak " + ", ".join(
                         f"{lab} {fmt_value(p if p is not None else math.inf, 100)} %"
                         for lab, p in zip(labels, chk["peak_error"], strict=True)))
        tsc = study.meta.get("time_step_check")
        if tsc:
            lines.append(f"  time-step change of {ref['scheme']} at {tsc['cells']} cells (cfl "
                         f"{tsc['cfl']:g} against {tsc['cfl_fine']:g}): arrival " + ", ".join(
                             f"{lab} {fmt_value(a if a is not None else math.inf)} s"
                             for lab, a in zip(labels, tsc["arrival_error"], strict=True))
                         + "; peak " + ", ".join(
                             f"{lab} {fmt_value(p if p is not None else math.inf, 100)} %"
                             for lab, p in zip(labels, tsc["peak_error"], strict=True)))
    lines.append("  order: observed order of convergence from the previous resolution, "
                 "log(e1/e2)/log(N2/N1)")
    conv = study.meta.get("convergence") or convergence(study)
    for s in study.schemes:
        bad = not_converging(conv, s)
        if bad:
            cells = " / ".join(map(str, bad[0][1]["cells"]))
            lines.append(f"  {s}: error does not fall at every refinement from "
                         f"{CONVERGENCE_FROM} cells on ({cells} cells): " + "; ".join(
                             f"{describe_column(c)} {format_errors(c, e['errors'])}"
                             for c, e in bad))
    limited = time_step_limited(dict(study.meta, gauges=study.gauges))
    if limited:
        lines.append(f"  outputs that change by more than {100 * TIME_STEP_WARN:g}% when cfl is "
                     f"divided by {TIME_STEP_FACTOR} (at a fixed cfl, refining dx does not show "
                     "this): " + "; ".join(
                         f"{describe_column(c)} {format_errors(c, [e])}" for c, e in limited))
    return "\n".join(lines)


def plot(study: AccuracyStudy, path) -> None:
    """Work-precision plot: error against wall time, log-log, one line per scheme.

    One panel per error kind (the dam break: L1; otherwise arrival time in s
    and peak depth, relative); each point is labelled by its cell count and
    the legend gives the observed orders between successive resolutions.
    """
    # matplotlib here, not at import: Snakemake's own process imports this package for
    # workflow/rules/accuracy.smk's settings, and pyplot added 2.9 s to every snakemake
    # command (measured under load)
    import matplotlib  # noqa: PLC0415
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    kinds = study.error_kinds
    width = 6.4 * len(kinds)
    fig, axes = plt.subplots(1, len(kinds), figsize=(width, 4.8), squeeze=False,
                             layout="constrained")
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, (col, ocol, label) in zip(axes[0], kinds, strict=True):
        for j, s in enumerate(study.schemes):
            rows = [r for r in study.rows if r.scheme == s]
            pts = [(r.wall_time, r.errors[col], r.cells) for r in rows
                   if math.isfinite(r.errors[col]) and r.errors[col] > 0 and r.wall_time > 0]
            orders = [r.orders[ocol] for r in rows[1:]]
            otext = ", ".join("-" if math.isnan(p) else f"{p:.2f}" for p in orders)
            if not pts:
                continue
            w, e, c = zip(*pts, strict=True)
            ax.loglog(w, e, "o-", color=colours[j % len(colours)],
                      label=f"{s} (orders {otext})")
            for wi, ei, ci in pts:
                ax.annotate(str(ci), (wi, ei), textcoords="offset points", xytext=(4, 4),
                            fontsize=7, color=colours[j % len(colours)])
        ax.set_xlabel("wall time per run (s, solver only, median)")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, title="scheme (observed order per refinement)",
                  title_fontsize=8)
    # about 13 characters of 9 pt text per inch: the title wraps inside the figure
    # (a fixed 110 characters ran past both edges of the one-panel dam-break plot)
    fig.suptitle(f"{study.scene}: error against wall time\n"
                 + textwrap.fill(f"errors against {study.reference}", int(13 * width)),
                 fontsize=9)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _json_numbers(v):
    """JSON-ready values: NaN -> None, +-inf -> "inf" / "-inf" (an arrival missed is not an
    arrival unknown), numpy scalars -> Python; the CLI's summary maps every non-finite to
    None instead (docs/interface.md's summary JSON)."""
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, dict):
        return {k: _json_numbers(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json_numbers(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    return v


def write_outputs(study: AccuracyStudy, out) -> dict:
    """Write accuracy.csv, accuracy.json and accuracy.png into ``out``; return the paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"csv": out / "accuracy.csv", "json": out / "accuracy.json",
             "png": out / "accuracy.png"}
    write_csv(study, paths["csv"])
    doc = dict(study.meta)
    doc["rows"] = [dict(row_values(study, r), wall_times=r.wall_times,
                        arrival_time=r.arrival, peak_depth=r.peak) for r in study.rows]
    doc["gauges"] = study.gauges
    paths["json"].write_text(json.dumps(_json_numbers(doc), indent=1))
    plot(study, paths["png"])
    return paths
