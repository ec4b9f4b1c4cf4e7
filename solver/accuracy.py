"""What accuracy costs in time: error against wall time per scheme and resolution.

``debrisflow accuracy SCENE`` (docs/interface.md, issue #4) runs one scene with every
scheme at every resolution and measures two things per run:

* the **wall time**: the median of 5-9 repeats of the solver's own
  ``summary["wall_time"]`` (the stepping loop only, the compiled kernel loaded
  and warmed beforehand), so set-up, output and compilation are not counted;
  the repeats run in rounds over all (scheme, cells), so that load from other
  jobs on a shared machine spreads over every run rather than spoiling one;
* the **error**, measured against

  - the exact solution where the scene has one (:func:`exact_solution_for`):
    the generalised Mangeney et al. (2000) dam break; the error is the L1 norm
    of the depth over the part of the bed where the finite reservoir still
    matches the infinite one, divided by the released mass (per unit width);
  - otherwise a much finer reference run (the scene's own scheme at
    :data:`REFERENCE_FACTOR` times the finest resolution asked for), for the
    quantities a study actually uses: the arrival time at each gauge (absolute,
    s) and the peak depth at each gauge (relative to the reference's).

The observed order of convergence between successive resolutions N1 < N2 is
``p = log(e1 / e2) / log(N2 / N1)``.  Whether each output converges at all,
i.e. its error falls at every refinement from :data:`CONVERGENCE_FROM` cells
on, is :func:`convergence`; the table names every output that does not, and a
study's report repeats it beside that output's indices.  Results go to ``accuracy.csv`` (one row
per scheme and resolution), ``accuracy.json`` (units, the reference and its
own estimated error, the settings) and ``accuracy.png`` (a log-log
work-precision plot: error against wall time, one line per scheme, points
labelled by cell count, observed orders in the legend).
"""

from __future__ import annotations

import csv
import json
import math
import re
import statistics
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from solver.earth import earth_pressure_coefficients
from solver.errors import InputError
from solver.exact import dambreak_depth
from solver.kernels.build import SCHEMES
from solver.scene import Scene, load_scene
from solver.schema import check_plain_name
from solver.simulate import run

#: resolutions (cells over the whole bed) when ``--cells`` is not given
DEFAULT_CELLS = (100, 200, 400, 800, 1600)
#: the reference run's resolution, as a multiple of the finest one asked for.
#: With the first-order convergence a dry front allows (tests/test_exact.py),
#: its own error is about 1/8 of the finest run's; the study also runs the
#: reference scheme at half the reference resolution and reports the
#: difference, which estimates the reference's error (see ``reference_check``).
REFERENCE_FACTOR = 8
#: the time-step check (reference mode): the reference scheme at the finest
#: resolution asked for, rerun with the Courant number divided by this.  The
#: references above refine dx and dt together, so how much of an output the
#: time step sets shows only here (issue 8, item 7).  The change is not an
#: error against the truth (a smaller step also changes the numerical
#: dissipation of the spatial scheme); it says the output at that resolution
#: depends on the time step by that much.
TIME_STEP_FACTOR = 8
#: an output whose time-step change exceeds this (relative to the output) is
#: named in the table and in a study's report
TIME_STEP_WARN = 0.01
#: timed repeats of each run, as rounds over all (scheme, cells) so that a burst
#: of load from another job on the shared machine spreads over all of them
#: instead of spoiling one: at least MIN_REPEATS rounds, more (up to
#: MAX_REPEATS) while the extra rounds fit in TIME_BUDGET seconds; the median
#: of each run's solver wall times is reported
MIN_REPEATS = 5
MAX_REPEATS = 9
TIME_BUDGET = 30.0
#: the largest cell count the schema allows (solver.schema numerics.cells)
MAX_CELLS = 2_000_000
MIN_CELLS = 10
#: errors must fall with resolution from this many cells on (issue 8, item 7):
#: coarser grids under-resolve the release (the flume's 5.6 m wedge gets 19
#: cells at 400 over its 115 m)
CONVERGENCE_FROM = 400


# --------------------------------------------------------------------------- exact solutions

@dataclass
class ExactSolution:
    """An exact solution of a scene and where/when it holds.

    Attributes
    ----------
    name : str
        What it is, for tables and plots.
    t : float
        The comparison time (s), inside the validity window.
    t_valid : float
        The solution holds for t < t_valid (s).
    params : dict
        The solution's constants (SI): h0, L0, theta, K, tan_phi_eff, a, c0, g.
    """

    name: str
    t: float
    t_valid: float
    params: dict

    def depth(self, x, t):
        """Exact depth (m) at positions x (m) and time t (s)."""
        p = self.params
        return dambreak_depth(x, t, p["h0"], p["theta"], p["K"], p["tan_phi_eff"], g=p["g"])

    def valid(self, x, t):
        """Boolean mask of the positions where the finite reservoir matches the exact one.

        The wall at the back of the reservoir (x = -L0) sends a rarefaction
        downslope whose head moves at v + c0 = a t + c0, i.e. at
        xi = x - a t^2 / 2 = -L0 + c0 t: ahead of it the dam break of an
        infinite reservoir holds exactly.
        """
        p = self.params
        xi = np.asarray(x, dtype=float) - 0.5 * p["a"] * t * t
        return xi > -p["L0"] + p["c0"] * t


def exact_solution_for(scene: Scene):
    """The exact solution of ``scene``, or None where it has none.

    A scene is the generalised Mangeney et al. (2000) dam break (MODEL.md
    "Exact solutions") when all of these hold:

    * a rectangular release (uniform depth h0 behind the gate) from rest;
    * a straight bed of one slope: no segment of another slope, hence no bend
      and no curvature term;
    * uniform pore pressure: lambda = head = body (or pore_pressure off,
      lambda = 0), so K = k_a (1 - lam) + lam is one number (the flow extends
      everywhere, v_x >= 0, so the kernel's k is k_a throughout);
    * no viscous drag (it has no similarity solution);
    * a = g sin th - g cos th (1 - lam) tan phi_bed >= 0: the whole mass slides
      (for a < 0 friction decelerates the reservoir and the solution fails).

    The comparison time is the scene's ``numerics.t_end`` if the solution still
    holds then (t < L0 / (2 c0), when the back's rarefaction meets the fan, and
    the front x = 2 c0 t + a t^2 / 2 still on the bed); otherwise the largest
    time that satisfies both, times 0.9.

    Parameters
    ----------
    scene : Scene
        A validated scene.

    Returns
    -------
    ExactSolution or None
    """
    d = scene.data
    eff = set(scene.effects)
    rel, bed, mat, pp = d["release"], d["bed"], d["material"], d["pore_pressure"]
    if rel["shape"] != "rectangle" or rel["velocity"] != 0.0:
        return None
    if "viscous" in eff or "curvature" in eff:
        return None
    if any(seg["slope_deg"] != bed["slope_deg"] for seg in bed["segments"]):
        return None
    if "pore_pressure" in eff:
        if pp["head"] != pp["body"]:
            return None
        lam = pp["head"]
    else:
        lam = 0.0
    k_a = earth_pressure_coefficients(mat["phi_int_deg"], mat["phi_bed_deg"])[0] \
        if "earth_pressure" in eff else 1.0
    K = k_a * (1.0 - lam) + lam
    g = mat["gravity"]
    theta = math.radians(bed["slope_deg"])
    tan_eff = (1.0 - lam) * math.tan(math.radians(mat["phi_bed_deg"])) \
        if "bed_friction" in eff else 0.0
    gc = g * math.cos(theta)
    a = g * math.sin(theta) - gc * tan_eff
    if a < 0.0 or K <= 0.0 or gc <= 0.0:
        return None
    h0, L0 = scene.release_height, scene.release_length
    c0 = math.sqrt(K * gc * h0)
    t_back = L0 / (2.0 * c0)
    # the front reaches the end of the bed when 2 c0 t + a t^2 / 2 = bed_end
    end = scene.bed_end
    t_front = (end / (2.0 * c0) if a == 0.0
               else (-2.0 * c0 + math.sqrt(4.0 * c0 * c0 + 2.0 * a * end)) / a)
    t_valid = min(t_back, t_front)
    t_end = d["numerics"]["t_end"]
    t = t_end if t_end < t_valid else 0.9 * t_valid
    name = ("Ritter dam break" if theta == 0.0 and tan_eff == 0.0 and K == 1.0
            else "generalised Mangeney dam break")
    return ExactSolution(name=name, t=t, t_valid=t_valid,
                         params=dict(h0=h0, L0=L0, theta=theta, K=K, tan_phi_eff=tan_eff,
                                     a=a, c0=c0, g=g, lam=lam))


def l1_error(result, exact: ExactSolution) -> float:
    """L1 depth error at ``exact.t`` over the valid region, relative to the mass (-).

    ``sum |h - h_exact| dx`` over the cells where the exact solution holds,
    divided by the released mass per unit width (m2).
    """
    k = int(np.argmin(np.abs(result.times - exact.t)))
    if abs(result.times[k] - exact.t) > 1e-12 * max(1.0, exact.t):
        raise RuntimeError(f"no snapshot at t = {exact.t} s")
    he = exact.depth(result.x, exact.t)
    sel = exact.valid(result.x, exact.t)
    dx = float(result.x[1] - result.x[0])
    return float(np.sum(np.abs(result.depth[k] - he)[sel]) * dx / result.summary["mass"]["initial"])


# --------------------------------------------------------------------------- gauge errors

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


def convergence(study: "AccuracyStudy", from_cells: int = CONVERGENCE_FROM) -> dict:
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
        for g, (lab, a, p) in enumerate(zip(labels, chk["arrival_error"], chk["peak_error"])):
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
                         else all(b < a for a, b in zip(errs, errs[1:])))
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
        return " / ".join(_fmt(e, spec=".3g") for e in errors) + " s"
    if column.startswith("peak"):
        return " / ".join(_fmt(e, 100, ".2g") for e in errors) + " %"
    return " / ".join(_fmt(e) for e in errors)


# --------------------------------------------------------------------------- parsing

def parse_cells(text) -> list:
    """``"100,200,400"`` -> [100, 200, 400] (sorted, distinct); InputError if bad.

    Each value must be an integer of at least MIN_CELLS (the schema's bound);
    None gives :data:`DEFAULT_CELLS`.
    """
    if text is None:
        return list(DEFAULT_CELLS)
    allowed = (f"comma-separated integers >= {MIN_CELLS}, e.g. 100,200,400 "
               f"(the reference runs {REFERENCE_FACTOR}x the largest; at most "
               f"{MAX_CELLS:,} cells in all)")
    items = [s.strip() for s in str(text).split(",")]
    if not items or any(not re.fullmatch(r"\d+", s) for s in items):
        raise InputError("--cells", text, allowed)
    vals = sorted(set(int(s) for s in items))
    if vals[0] < MIN_CELLS or vals[-1] > MAX_CELLS:
        raise InputError("--cells", text, allowed)
    return vals


def parse_schemes(text) -> list:
    """``"hll1,hll2"`` -> ["hll1", "hll2"] (order kept, distinct); InputError if unknown."""
    if text is None:
        return list(SCHEMES)
    allowed = "comma-separated scheme names from: " + ", ".join(SCHEMES)
    items = [s.strip() for s in str(text).split(",")]
    out = []
    for s in items:
        if s not in SCHEMES:
            raise InputError("--schemes", text, allowed,
                             f"unknown scheme {s!r}" if s else "an empty name")
        if s not in out:
            out.append(s)
    return out


# --------------------------------------------------------------------------- the study

@dataclass
class Row:
    """One scheme at one resolution."""

    scheme: str
    cells: int
    dx: float
    steps: int
    wall_time: float            # s, median of the repeats
    wall_times: list            # s, every repeat
    arrival: list               # s per gauge (NaN never reached)
    peak: list                  # m per gauge
    errors: dict = field(default_factory=dict)   # column -> value
    orders: dict = field(default_factory=dict)   # column -> value


@dataclass
class AccuracyStudy:
    """The outcome of :func:`accuracy_study`; see :func:`write_outputs`."""

    scene: str
    mode: str                   # "exact" or "reference"
    reference: str              # one line: what the errors are measured against
    gauges: list                # m
    schemes: list
    cells: list
    rows: list
    error_kinds: list           # [(max column, order column, label with units)]
    meta: dict


def same_result(a, b) -> bool:
    """True if two runs of one scene gave bitwise the same depth, arrivals and peaks."""
    return (np.array_equal(a.depth, b.depth)
            and np.array_equal(a.arrival, b.arrival, equal_nan=True)
            and np.array_equal(a.peak, b.peak))


def accuracy_study(scene, cells=None, schemes=None, overrides=(), progress=None,
                   reference_factor=REFERENCE_FACTOR, min_repeats=MIN_REPEATS,
                   max_repeats=MAX_REPEATS, budget=TIME_BUDGET) -> AccuracyStudy:
    """Error and wall time of each scheme at each resolution of one scene.

    Parameters
    ----------
    scene : str or Path or dict
        A scene name, YAML file or parsed scene (:func:`solver.scene.load_scene`).
    cells : list of int, optional
        Resolutions; default :data:`DEFAULT_CELLS`.
    schemes : list of str, optional
        Schemes; default all of :data:`solver.kernels.build.SCHEMES`.
    overrides : iterable of str
        ``KEY=VALUE`` scene overrides, applied before the study's own
        (``numerics.cells``, ``numerics.scheme`` and, for an exact solution,
        ``numerics.t_end`` and ``output.times``).
    progress : callable, optional
        ``progress(message)``; default prints to stderr.
    reference_factor : int
        Reference resolution as a multiple of the finest (no exact solution).
    min_repeats, max_repeats, budget
        Timing: at least ``min_repeats`` rounds over every (scheme, cells), more
        (up to ``max_repeats``) while the extra rounds fit in ``budget`` seconds.

    Returns
    -------
    AccuracyStudy

    Raises
    ------
    InputError
        For bad cells, schemes or overrides, before anything is computed.
    """
    if progress is None:
        progress = lambda msg: print(msg, file=sys.stderr, flush=True)  # noqa: E731
    quiet = lambda msg: None  # noqa: E731
    cells = sorted(set(int(c) for c in (cells or DEFAULT_CELLS)))
    schemes = list(schemes or SCHEMES)
    overrides = list(overrides or ())
    base = load_scene(scene, overrides)
    name = base.name
    exact = exact_solution_for(base)
    extra = []
    if exact is not None:
        # Run exactly to the comparison time, with that one snapshot.
        extra = [("numerics.t_end", exact.t), ("output.times", [exact.t])]
        base = load_scene(scene, overrides + extra)
    scheme0 = base.data["numerics"]["scheme"]
    ref_cells = reference_factor * cells[-1]
    if exact is None and ref_cells > MAX_CELLS:
        raise InputError("--cells", ",".join(map(str, cells)),
                         f"a largest value of at most {MAX_CELLS // reference_factor:,} "
                         f"(the reference runs {reference_factor}x it)")
    # Validate every run's scene before computing anything.
    scenes = {(s, c): load_scene(scene, overrides + extra + [("numerics.scheme", s),
                                                             ("numerics.cells", c)])
              for s in schemes for c in cells}
    gauges = [float(g) for g in base.data["gauges"]]
    labels = [gauge_label(g) for g in gauges]
    meta = {"scene": name, "overrides": overrides, "cells": cells, "schemes": schemes,
            "units": {"cells": "-", "dx": "m", "steps": "-", "wall_time": "s",
                      "repeats": "-"}}
    t_start = time.perf_counter()
    ref = None
    if exact is not None:
        reference = (f"exact: {exact.name} at t = {exact.t:g} s (valid for t < "
                     f"{exact.t_valid:.3g} s); L1 of depth over the valid region / mass")
        meta.update(mode="exact", exact={"name": exact.name, "t": exact.t,
                                         "t_valid": exact.t_valid, **exact.params})
        meta["units"].update(l1_error="-", order_l1="-")
        kinds = [("l1_error", "order_l1", "L1 depth error / mass (-)")]
        short = f"exact {exact.name}, t = {exact.t:g} s"
    else:
        reference = (f"reference: {scheme0} at {ref_cells} cells "
                     f"({reference_factor}x the finest)")
        ref_scene = load_scene(scene, overrides + [("numerics.cells", ref_cells)])
        half_cells = ref_cells // 2
        half_scene = load_scene(scene, overrides + [("numerics.cells", half_cells)])
        progress(f"[{name}] reference run: {scheme0} at {ref_cells} cells ...")
        t0 = time.perf_counter()
        ref = run(ref_scene, progress=progress)
        progress(f"[{name}] reference done: {ref.summary['steps']} steps, solver "
                 f"{ref.summary['wall_time']:.2f} s (total {time.perf_counter() - t0:.1f} s)")
        progress(f"[{name}] reference check: {scheme0} at {half_cells} cells ...")
        half = run(half_scene, progress=progress)
        ca, cp = gauge_errors(half.arrival, half.peak, ref.arrival, ref.peak)
        cfl0 = float(base.data["numerics"]["cfl"])
        cfl_fine = cfl0 / TIME_STEP_FACTOR
        progress(f"[{name}] time-step check: {scheme0} at {cells[-1]} cells, cfl {cfl0:g} and "
                 f"{cfl_fine:g} ...")
        coarse_dt = run(load_scene(scene, overrides + [("numerics.cells", cells[-1])]),
                        progress=quiet)
        fine_dt = run(load_scene(scene, overrides + [("numerics.cells", cells[-1]),
                                                     ("numerics.cfl", cfl_fine)]),
                      progress=quiet)
        ta, tp = gauge_errors(coarse_dt.arrival, coarse_dt.peak, fine_dt.arrival, fine_dt.peak)
        meta.update(mode="reference", reference={
            "scheme": scheme0, "cells": ref_cells, "factor": reference_factor,
            "arrival_time": [None if math.isnan(a) else float(a) for a in ref.arrival],
            "peak_depth": [float(p) for p in ref.peak],
            "wall_time": ref.summary["wall_time"], "steps": ref.summary["steps"],
            "stopped": ref.summary["stopped"], "t_stop": ref.summary["t_stop"]},
            reference_check={
                "cells": half_cells,
                "note": "difference of a run at half the reference resolution from the "
                        "reference: an estimate of the reference's own error",
                "arrival_error": [None if not math.isfinite(e) else float(e) for e in ca],
                "peak_error": [None if not math.isfinite(e) else float(e) for e in cp]},
            time_step_check={
                "cells": cells[-1], "cfl": cfl0, "cfl_fine": cfl_fine,
                "note": f"difference of {scheme0} at cfl {cfl0:g} from the same run at cfl "
                        f"{cfl_fine:g}: how much the time step sets the outputs at that "
                        "resolution, which the references (dx and dt refined together) do not "
                        "show; not an error against the truth",
                "arrival_time_fine": [None if math.isnan(a) else float(a)
                                      for a in fine_dt.arrival],
                "peak_depth_fine": [float(p) for p in fine_dt.peak],
                "arrival_error": [None if not math.isfinite(e) else float(e) for e in ta],
                "peak_error": [None if not math.isfinite(e) else float(e) for e in tp]})
        for lab in labels:
            meta["units"][f"arrival_error_{lab}"] = "s"
            meta["units"][f"peak_error_{lab}"] = "- (relative to the reference peak)"
        meta["units"].update(arrival_error_max="s", order_arrival="-",
                             peak_error_max="- (relative)", order_peak="-")
        kinds = [("arrival_error_max", "order_arrival", "arrival-time error, max over gauges (s)"),
                 ("peak_error_max", "order_peak", "peak-depth error, max over gauges (relative)")]
        short = f"{scheme0} at {ref_cells} cells ({reference_factor}x finest)"
    meta["reference_text"] = reference
    meta["reference_short"] = short
    rows = []
    first = {}
    for s in schemes:
        # Warm-up: the first run of a kernel in a process pays for loading it
        # and for cold caches; it is not timed.
        run(scenes[(s, cells[0])], progress=quiet)
    t_round = time.perf_counter()
    for s in schemes:
        for c in cells:
            res = run(scenes[(s, c)], progress=progress)
            first[(s, c)] = res
            row = Row(scheme=s, cells=c, dx=float(res.x[1] - res.x[0]),
                      steps=res.summary["steps"], wall_time=res.summary["wall_time"],
                      wall_times=[res.summary["wall_time"]],
                      arrival=[float(a) for a in res.arrival],
                      peak=[float(p) for p in res.peak])
            if exact is not None:
                row.errors["l1_error"] = l1_error(res, exact)
                msg = f"L1 error / mass {row.errors['l1_error']:.3e} (-)"
            else:
                ea, ep = gauge_errors(res.arrival, res.peak, ref.arrival, ref.peak)
                for lab, a, p in zip(labels, ea, ep):
                    row.errors[f"arrival_error_{lab}"] = float(a)
                    row.errors[f"peak_error_{lab}"] = float(p)
                row.errors["arrival_error_max"] = nanmax(ea)
                row.errors["peak_error_max"] = nanmax(ep)
                msg = (f"arrival error max {row.errors['arrival_error_max']:.3g} s, "
                       f"peak error max {100 * row.errors['peak_error_max']:.3g} %")
            rows.append(row)
            progress(f"[{name}] {s:13s} {c:7d} cells: wall {1e3 * row.wall_time:9.2f} ms "
                     f"(first run), {msg}")
    # More rounds for the timing; the solver is deterministic, so every repeat
    # must reproduce the first run bit for bit.
    round_time = time.perf_counter() - t_round
    rounds = max(min_repeats, min(max_repeats, 1 + int(budget / max(round_time, 1e-6))))
    progress(f"[{name}] timing: {rounds - 1} more rounds of {len(rows)} runs "
             f"({round_time:.1f} s a round)")
    for k in range(1, rounds):
        for row in rows:
            res = run(scenes[(row.scheme, row.cells)], progress=quiet)
            row.wall_times.append(res.summary["wall_time"])
            if not same_result(res, first[(row.scheme, row.cells)]):
                progress(f"[{name}] warning: a repeat of {row.scheme} at {row.cells} cells "
                         "differs from its first run")
        progress(f"[{name}] timing round {k + 1}/{rounds} done")
    for row in rows:
        row.wall_time = statistics.median(row.wall_times)
    for s in schemes:
        mine = [r for r in rows if r.scheme == s]
        for col, ocol, _ in kinds:
            for r, p in zip(mine, observed_orders([r.cells for r in mine],
                                                  [r.errors[col] for r in mine])):
                r.orders[ocol] = p
    meta["timing"] = (f"median of {rounds} runs each (rounds over all schemes and "
                      "resolutions), the solver's summary wall_time, kernels loaded and "
                      "warmed first")
    meta["total_time"] = time.perf_counter() - t_start
    study = AccuracyStudy(scene=name, mode=meta["mode"], reference=reference, gauges=gauges,
                          schemes=schemes, cells=cells, rows=rows, error_kinds=kinds, meta=meta)
    meta["convergence_from"] = CONVERGENCE_FROM
    meta["convergence"] = convergence(study)
    return study


# --------------------------------------------------------------------------- outputs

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


def _fmt(v, scale=1.0, spec=".3g"):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if math.isinf(v):
        return "missed"
    return format(v * scale, spec)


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
                         f"{1e3 * r.wall_time:10.3f} {_fmt(r.errors['l1_error']):>16s} "
                         f"{_fmt(r.orders['order_l1'], spec='.2f'):>9s}")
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
                + " ".join(f"{_fmt(e['arrival_error_' + lab]):>13s}" for lab in labels)
                + f" {_fmt(e['arrival_error_max']):>11s}"
                + f" {_fmt(r.orders['order_arrival'], spec='.2f'):>9s} "
                + " ".join(f"{_fmt(e['peak_error_' + lab], 100):>14s}" for lab in labels)
                + f" {_fmt(e['peak_error_max'], 100):>12s}"
                + f" {_fmt(r.orders['order_peak'], spec='.2f'):>9s}")
        ref = study.meta["reference"]
        chk = study.meta["reference_check"]
        lines.append(f"  reference ({ref['scheme']}, {ref['cells']} cells, solver "
                     f"{ref['wall_time']:.2f} s): arrival "
                     + ", ".join(f"{lab} {_fmt(a if a is not None else math.nan, spec='.4f')} s"
                                 for lab, a in zip(labels, ref["arrival_time"]))
                     + "; peak " + ", ".join(f"{lab} {p:.4f} m"
                                             for lab, p in zip(labels, ref["peak_depth"])))
        lines.append(f"  reference's own error, estimated by {chk['cells']} cells against it: "
                     "arrival " + ", ".join(
                         f"{lab} {_fmt(a if a is not None else math.inf)} s"
                         for lab, a in zip(labels, chk["arrival_error"]))
                     + "; peak " + ", ".join(
                         f"{lab} {_fmt(p if p is not None else math.inf, 100)} %"
                         for lab, p in zip(labels, chk["peak_error"])))
        tsc = study.meta.get("time_step_check")
        if tsc:
            lines.append(f"  time-step change of {ref['scheme']} at {tsc['cells']} cells (cfl "
                         f"{tsc['cfl']:g} against {tsc['cfl_fine']:g}): arrival " + ", ".join(
                             f"{lab} {_fmt(a if a is not None else math.inf)} s"
                             for lab, a in zip(labels, tsc["arrival_error"]))
                         + "; peak " + ", ".join(
                             f"{lab} {_fmt(p if p is not None else math.inf, 100)} %"
                             for lab, p in zip(labels, tsc["peak_error"])))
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
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kinds = study.error_kinds
    fig, axes = plt.subplots(1, len(kinds), figsize=(6.4 * len(kinds), 4.8), squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, (col, ocol, label) in zip(axes[0], kinds):
        for j, s in enumerate(study.schemes):
            rows = [r for r in study.rows if r.scheme == s]
            pts = [(r.wall_time, r.errors[col], r.cells) for r in rows
                   if math.isfinite(r.errors[col]) and r.errors[col] > 0 and r.wall_time > 0]
            orders = [r.orders[ocol] for r in rows[1:]]
            otext = ", ".join("-" if math.isnan(p) else f"{p:.2f}" for p in orders)
            if not pts:
                continue
            w, e, c = zip(*pts)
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
    import textwrap
    fig.suptitle(f"{study.scene}: error against wall time\n"
                 + textwrap.fill(f"errors against {study.reference}", 110), fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _json_safe(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, dict):
        return {k: _json_safe(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json_safe(x) for x in v]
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
    paths["json"].write_text(json.dumps(_json_safe(doc), indent=1))
    plot(study, paths["png"])
    return paths


def accuracy_cli(scene, cells=None, schemes=None, out=None, overrides=None) -> int:
    """``debrisflow accuracy SCENE [--cells ..] [--schemes ..] [--out DIR] [--set K=V]``.

    Checks every input before computing (InputError, exit 2), runs
    :func:`accuracy_study`, prints the table on stdout (progress on stderr)
    and writes accuracy.csv / .json / .png into ``out`` (default
    ``results/accuracy/<scene name>/``).  Returns 0.
    """
    cell_list = parse_cells(cells)
    scheme_list = parse_schemes(schemes)
    overrides = list(overrides or ())
    base = load_scene(scene, overrides)  # bad scene or --set: InputError now
    name = base.name
    if exact_solution_for(base) is None and REFERENCE_FACTOR * cell_list[-1] > MAX_CELLS:
        raise InputError("--cells", cells, f"a largest value of at most "
                         f"{MAX_CELLS // REFERENCE_FACTOR:,} (the reference runs "
                         f"{REFERENCE_FACTOR}x it)")
    if not out:
        # the default folder is named after the scene: a plain name, never a path
        try:
            check_plain_name("name", name)
        except InputError as e:
            raise InputError("name", name, e.allowed, "the default --out is "
                             "results/accuracy/<scene name>; rename the scene or give --out"
                             ) from None
    out_dir = Path(out) if out else Path("results") / "accuracy" / name
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError("--out", str(out_dir), "a folder that can be created and written",
                         str(e)) from None
    study = accuracy_study(scene, cell_list, scheme_list, overrides)
    paths = write_outputs(study, out_dir)
    print(format_table(study))
    for p in paths.values():
        print(f"wrote {p}", file=sys.stderr)
    return 0
