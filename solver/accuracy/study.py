"""The accuracy study itself: every scheme at every resolution, timed, with its errors."""

from __future__ import annotations

import math
import shlex
import statistics
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from solver.accuracy.convergence import (
    convergence,
    gauge_errors,
    gauge_label,
    nanmax,
    observed_orders,
)
from solver.accuracy.settings import (
    CONVERGENCE_FROM,
    DEFAULT_CELLS,
    MAX_CELLS,
    MAX_REPEATS,
    MIN_REPEATS,
    REFERENCE_FACTOR,
    TIME_BUDGET,
    TIME_STEP_FACTOR,
)
from solver.accuracy.solutions import exact_solution_for, l1_error
from solver.errors import InputError
from solver.kernels.options import ALL_SCHEMES, LAGRANGIAN
from solver.scene import load_scene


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


def reproduce_command(scene, name, cells, schemes, overrides) -> str:
    """The ``debrisflow accuracy`` command line that makes the same study (without --out)."""
    words = ["debrisflow", "accuracy", str(scene) if isinstance(scene, (str, Path)) else name,
             "--cells", ",".join(map(str, cells)), "--schemes", ",".join(schemes)]
    for ov in overrides:
        words += ["--set", ov if isinstance(ov, str) else f"{ov[0]}={ov[1]}"]
    return shlex.join(words)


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
        Schemes; default all of :data:`solver.kernels.options.ALL_SCHEMES`, the
        finite-volume ones and ``lagrangian`` (its elements = the cells).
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
    # the solver (numba) here, not at import: Snakemake's own process imports this package
    # for workflow/rules/accuracy.smk's settings, and numba with the solver added 1.7 s to
    # every snakemake command (measured under load)
    from solver.simulate import run  # noqa: PLC0415

    if progress is None:
        progress = lambda msg: print(msg, file=sys.stderr, flush=True)  # noqa: E731
    quiet = lambda msg: None  # noqa: E731
    cells = sorted(set(int(c) for c in (cells or DEFAULT_CELLS)))
    schemes = list(schemes or ALL_SCHEMES)
    overrides = list(overrides or ())
    base = load_scene(scene, overrides)
    name = base.name
    exact = exact_solution_for(base)
    extra = []
    if exact is not None:
        # Run exactly to the comparison time, with that one snapshot.
        extra = [("numerics.t_end", exact.t), ("output.times", [exact.t])]
        base = load_scene(scene, overrides + extra)
    scheme0 = base.numerics.scheme
    ref_cells = reference_factor * cells[-1]
    if exact is None and ref_cells > MAX_CELLS:
        raise InputError("--cells", ",".join(map(str, cells)),
                         f"a largest value of at most {MAX_CELLS // reference_factor:,} "
                         f"(the reference runs {reference_factor}x it)")
    # Validate every run's scene before computing anything.
    # The Lagrangian scheme's resolution is its elements: as many as the grid's cells (the
    # same number of unknowns); its output goes onto that grid (solver.lagrangian).
    scenes = {(s, c): load_scene(scene, overrides + extra + [("numerics.scheme", s),
                                                             ("numerics.cells", c)]
                                 + ([("numerics.elements", c)] if s == LAGRANGIAN else []))
              for s in schemes for c in cells}
    gauges = [float(g) for g in base.gauges]
    labels = [gauge_label(g) for g in gauges]
    meta = {"scene": name, "overrides": overrides, "cells": cells, "schemes": schemes,
            "command": reproduce_command(scene, name, cells, schemes, overrides),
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
        cfl0 = float(base.numerics.cfl)
        cfl_fine = cfl0 / TIME_STEP_FACTOR
        progress(f"[{name}] time-step check: {scheme0} at {cells[-1]} cells, cfl {cfl0:g} and "
                 f"{cfl_fine:g} ...")
        # the same scene at cfl0 is a run the study makes anyway (the reference scheme
        # at the finest resolution): taken from its first round below where it is there
        coarse_scene = load_scene(scene, overrides + [("numerics.cells", cells[-1])])
        fine_dt = run(load_scene(scene, overrides + [("numerics.cells", cells[-1]),
                                                     ("numerics.cfl", cfl_fine)]),
                      progress=quiet)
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
                "peak_depth_fine": [float(p) for p in fine_dt.peak]})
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
                for lab, a, p in zip(labels, ea, ep, strict=True):
                    row.errors[f"arrival_error_{lab}"] = float(a)
                    row.errors[f"peak_error_{lab}"] = float(p)
                row.errors["arrival_error_max"] = nanmax(ea)
                row.errors["peak_error_max"] = nanmax(ep)
                msg = (f"arrival error max {row.errors['arrival_error_max']:.3g} s, "
                       f"peak error max {100 * row.errors['peak_error_max']:.3g} %")
            rows.append(row)
            progress(f"[{name}] {s:13s} {c:7d} cells: wall {1e3 * row.wall_time:9.2f} ms "
                     f"(first run), {msg}")
    if ref is not None:
        coarse_dt = first.get((scheme0, cells[-1]))
        if coarse_dt is None:  # --schemes without the reference scheme
            coarse_dt = run(coarse_scene, progress=quiet)
        ta, tp = gauge_errors(coarse_dt.arrival, coarse_dt.peak, fine_dt.arrival,
                              fine_dt.peak)
        meta["time_step_check"].update(
            arrival_error=[None if not math.isfinite(e) else float(e) for e in ta],
            peak_error=[None if not math.isfinite(e) else float(e) for e in tp])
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
                                                  [r.errors[col] for r in mine]), strict=True):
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
