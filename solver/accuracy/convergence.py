"""Errors against a reference, observed orders, and whether each output converges:
the verdicts the table and a study's report show."""

from __future__ import annotations

import math
import re
from typing import TYPE_CHECKING

import numpy as np

from solver.accuracy.settings import CONVERGENCE_FROM, TIME_STEP_WARN

if TYPE_CHECKING:  # for the annotations only: the study module imports this one
    from solver.accuracy.study import AccuracyStudy


def gauge_label(x: float) -> str:
    """Column suffix of a gauge at x m: ``2m``, ``33m``, ``2.5m``, ``-1m``."""
    return f"{x:g}m"


def gauge_errors(arrival, peak, ref_arrival, ref_peak):
    """Per-gauge arrival (s) and relative peak-depth errors against a reference.

    A gauge neither run reaches has no arrival error (NaN, left out of the
    maximum); one that only one of them reaches has an infinite arrival error
    (the run misses or invents an arrival).  The peak error is relative to the
    reference's peak; NaN where both peaks are 0.

    Returns
    -------
    (ndarray, ndarray)
        Arrival errors (s) and peak errors (-), one per gauge.
    """
    arrival, peak = np.asarray(arrival, float), np.asarray(peak, float)
    ref_arrival, ref_peak = np.asarray(ref_arrival, float), np.asarray(ref_peak, float)
    ea = np.abs(arrival - ref_arrival)
    ra, rr = np.isnan(arrival), np.isnan(ref_arrival)
    ea[ra & rr] = np.nan
    ea[ra ^ rr] = np.inf
    with np.errstate(divide="ignore", invalid="ignore"):
        ep = np.abs(peak - ref_peak) / ref_peak
    ep[(ref_peak == 0.0) & (peak == 0.0)] = np.nan
    ep[(ref_peak == 0.0) & (peak != 0.0)] = np.inf
    return ea, ep


def nanmax(a) -> float:
    """Largest value ignoring NaN; NaN if all are NaN."""
    a = np.asarray(a, float)
    a = a[~np.isnan(a)]
    return float(a.max()) if a.size else math.nan


def observed_orders(cells, errors):
    """Observed orders p_i = log(e_{i-1} / e_i) / log(N_i / N_{i-1}); NaN for the first.

    NaN also where either error is not a positive finite number.
    """
    out = [math.nan]
    for i in range(1, len(cells)):
        e0, e1 = errors[i - 1], errors[i]
        ok = all(math.isfinite(e) and e > 0 for e in (e0, e1))
        out.append(math.log(e0 / e1) / math.log(cells[i] / cells[i - 1]) if ok else math.nan)
    return out


def convergence(study: AccuracyStudy, from_cells: int = CONVERGENCE_FROM) -> dict:
    """Whether each output's error falls with resolution, per scheme.

    An output *converges* here when its error falls at every refinement from
    ``from_cells`` on (at least two resolutions there).  For a scene without an
    exact solution the errors are against the reference run, whose own error
    (``reference_check``) bounds what they can show: an error below it is not
    resolved.  The verdict is used by the study's report, which names every
    output of its scheme that does not converge rather than showing its
    indices as if it did.

    Returns
    -------
    dict
        ``{scheme: {column: {"cells": [...], "errors": [...], "falls": bool or None,
        "reference_error": float or None}}}`` (and, for the reference scheme,
        ``"time_step_change"`` from ``time_step_check``); ``falls`` is None with fewer than
        two resolutions at or above ``from_cells``.  Columns: ``l1_error``, or
        ``arrival_error_<gauge>`` (s) and ``peak_error_<gauge>`` (relative).
    """
    out = {}
    if study.mode == "exact":
        cols = ["l1_error"]
        ref_err = {"l1_error": None}
    else:
        labels = [gauge_label(g) for g in study.gauges]
        chk = study.meta["reference_check"]
        tsc = study.meta.get("time_step_check")
        cols, ref_err, dt_err = [], {}, {}
        per_gauge = zip(labels, chk["arrival_error"], chk["peak_error"], strict=True)
        for g, (lab, a, p) in enumerate(per_gauge):
            cols += [f"arrival_error_{lab}", f"peak_error_{lab}"]
            ref_err[f"arrival_error_{lab}"], ref_err[f"peak_error_{lab}"] = a, p
            if tsc:
                dt_err[f"arrival_error_{lab}"] = tsc["arrival_error"][g]
                dt_err[f"peak_error_{lab}"] = tsc["peak_error"][g]
    for s in study.schemes:
        rows = sorted((r for r in study.rows if r.scheme == s and r.cells >= from_cells),
                      key=lambda r: r.cells)
        per = {}
        for c in cols:
            errs = [float(r.errors[c]) for r in rows]
            known = [e for e in errs if math.isfinite(e)]
            falls = None
            if len(errs) >= 2:
                # a NaN error (neither run reaches the gauge) has nothing to converge;
                # an infinite one (a missed or invented arrival) does not converge
                falls = (None if len(known) < len(errs) and not any(map(math.isinf, errs))
                         else all(b < a for a, b in zip(errs, errs[1:], strict=False)))
            per[c] = {"cells": [r.cells for r in rows], "errors": errs, "falls": falls,
                      "reference_error": ref_err[c]}
            if study.mode != "exact" and s == study.meta["reference"]["scheme"] and dt_err:
                per[c]["time_step_change"] = dt_err[c]
        out[s] = per
    return out


def time_step_limited(study_meta: dict) -> list:
    """``(column, change)`` of every output whose time-step change exceeds TIME_STEP_WARN.

    Arrival errors are taken relative to the arrival time (of the run at the
    finer time step), peak errors are relative already.
    """
    tsc = study_meta.get("time_step_check")
    if not tsc:
        return []
    out = []
    for g, x in enumerate(study_meta.get("gauges") or []):
        lab = gauge_label(float(x))
        a, t = tsc["arrival_error"][g], tsc["arrival_time_fine"][g]
        if a is not None and t and math.isfinite(float(a)) and float(a) > TIME_STEP_WARN * t:
            out.append((f"arrival_error_{lab}", float(a)))
        p = tsc["peak_error"][g]
        if p is not None and math.isfinite(float(p)) and float(p) > TIME_STEP_WARN:
            out.append((f"peak_error_{lab}", float(p)))
    return out


def not_converging(conv: dict, scheme: str) -> list:
    """``(column, entry)`` of every output of ``scheme`` whose error does not fall."""
    return [(c, e) for c, e in conv.get(scheme, {}).items() if e["falls"] is False]


def describe_column(column: str) -> str:
    """``peak_error_33m`` -> ``peak depth at 33 m``; ``l1_error`` -> ``L1 depth error``."""
    m = re.fullmatch(r"(arrival|peak)_error_(.+)m", column)
    if not m:
        return "L1 depth error"
    return f"{'arrival time' if m.group(1) == 'arrival' else 'peak depth'} at {m.group(2)} m"


def format_errors(column: str, errors) -> str:
    """Errors with their unit: seconds for arrivals, percent for peaks and L1 as is."""
    if column.startswith("arrival"):
        return " / ".join(fmt_value(e, spec=".3g") for e in errors) + " s"
    if column.startswith("peak"):
        return " / ".join(fmt_value(e, 100, ".2g") for e in errors) + " %"
    return " / ".join(fmt_value(e) for e in errors)


def fmt_value(v, scale=1.0, spec=".3g"):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if math.isinf(v):
        return "missed"
    return format(v * scale, spec)
