"""Step 2's unit of work: one chunk of samples through the model, in a dask worker.

:func:`run_chunk` is a plain function of an importable module, so dask ships
it by reference (the numba kernels are then loaded from their cache in each
worker, not pickled and recompiled).  Each sample's scene is the stored base
scene (YAML text, parsed here exactly as :mod:`solver.study.rerun` parses it)
with the sample's parameter values as overrides.  A sample whose scene is
refused (InputError) or whose run fails (SimulationError, or any other error)
is recorded in ``status`` with its error; it is never dropped.

Outputs per sample and gauge: the arrival time, censored at ``t_end`` where the
flow never reaches the gauge (``reached`` false), the peak depth, and the
hydrograph; per sample the solver's wall time, its steps and the runout.
"""

from __future__ import annotations

import copy
import functools
import math
import os
import time

import numpy as np
import yaml

from solver.errors import DebrisflowError
from solver.provenance import code_hash, versions
from solver.scene import load_scene
from solver.schema import typed, validate
from solver.simulate import run

#: environment for worker processes: one thread per library, nothing oversubscribed
SINGLE_THREAD_ENV = {k: "1" for k in (
    "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS", "GOTO_NUM_THREADS")}

MODELS = ("debrisflow", "ishigami")


@functools.lru_cache(maxsize=4)
def _parsed(scene_yaml: str) -> dict:
    # parsing the scene's YAML costs ~4 ms, a tenth of a run: once per text, not per
    # sample (load_scene copies the dict before applying the overrides)
    return yaml.safe_load(scene_yaml)


def _short_run_yaml(scene_data: dict) -> str:
    d = copy.deepcopy(scene_data)
    d["numerics"]["t_end"] = min(float(d["numerics"]["t_end"]), 0.05)
    d["output"]["times"] = []
    return yaml.safe_dump(d, sort_keys=False)


def _run_short(text: str) -> None:
    run(load_scene(yaml.safe_load(text)), progress=lambda m: None)


def scene_for(scene_yaml: str, names, row):
    """The Scene of one sample: the base scene with ``names`` set to ``row``."""
    return load_scene(_parsed(scene_yaml),
                      [(k, float(v)) for k, v in zip(names, row, strict=False)])


def gauge_layout(scene_yaml: str):
    """(gauges in m, hydrograph times in s, t_end in s) of the base scene.

    From the scene's validated keys alone (:mod:`solver.schema`): the stored scene was
    loaded whole when the study was sampled, so no grid is built for it again here."""
    spec = typed(validate(copy.deepcopy(_parsed(scene_yaml))))
    dt = spec.output.hydrograph_dt
    return (np.asarray(spec.gauges, dtype=float), dt * np.arange(spec.hydrograph_samples),
            float(spec.numerics.t_end))


def empty_result(n, ng, nh):
    """The result of ``n`` runs not made yet (``ng`` gauges, ``nh`` hydrograph samples)."""
    return {
        "arrival_time": np.full((n, ng), np.nan),
        "peak_depth": np.full((n, ng), np.nan),
        "reached": np.zeros((n, ng), dtype=bool),
        "gauge_depth": np.full((n, ng, nh), np.nan, dtype=np.float32),
        "wall_time": np.full(n, np.nan),
        "steps": np.full(n, -1, dtype=np.int64),
        "runout": np.full(n, np.nan),
        "status": ["pending"] * n,
    }


def run_chunk(model: str, scene_yaml: str, names, rows) -> dict:
    """Evaluate the rows (n, D) of one chunk; return arrays keyed by store variable.

    ``model`` is ``"debrisflow"`` (the scene, ``scene_yaml``) or ``"ishigami"``
    (the Ishigami function of the first three columns, one "gauge"; for tests
    of the whole path against analytic indices).
    """
    rows = np.asarray(rows, dtype=float)
    if model == "ishigami":
        return ishigami_chunk(rows)
    if model != "debrisflow":
        raise ValueError(f"model {model!r}: one of {MODELS}")
    gauges, gtime, t_end = gauge_layout(scene_yaml)
    out = empty_result(len(rows), gauges.size, gtime.size)

    def quiet(msg):  # a worker's runs are short; the runner reports
        pass

    for i, row in enumerate(rows):
        t0 = time.perf_counter()
        try:
            scene = scene_for(scene_yaml, names, row)
            r = run(scene, progress=quiet)
        except DebrisflowError as e:
            out["status"][i] = f"failed: {type(e).__name__}: {e}"
            out["wall_time"][i] = time.perf_counter() - t0
            continue
        except Exception as e:  # noqa: BLE001  (a bug, but the sample must not vanish)
            out["status"][i] = f"failed: {type(e).__name__}: {e}"
            out["wall_time"][i] = time.perf_counter() - t0
            continue
        reached = np.isfinite(r.arrival)
        out["reached"][i] = reached
        out["arrival_time"][i] = np.where(reached, r.arrival, t_end)
        out["peak_depth"][i] = r.peak
        nh = min(gtime.size, r.gauge_depth.shape[1])
        out["gauge_depth"][i, :, :nh] = r.gauge_depth[:, :nh]
        out["wall_time"][i] = r.summary["wall_time"]
        out["steps"][i] = r.summary["steps"]
        out["runout"][i] = np.nan if r.summary["runout"] is None else r.summary["runout"]
        out["status"][i] = "ok"
    return out


def ishigami(X, a: float = 7.0, b: float = 0.1) -> np.ndarray:
    """The Ishigami function of X[:, 0..2] on [-pi, pi]^3."""
    X = np.asarray(X, dtype=float)
    return np.sin(X[:, 0]) + a * np.sin(X[:, 1]) ** 2 + b * X[:, 2] ** 4 * np.sin(X[:, 0])


def ishigami_indices(a: float = 7.0, b: float = 0.1) -> dict:
    """The analytic S1, ST and S2 of the Ishigami function."""
    V1 = 0.5 * (1 + b * math.pi ** 4 / 5) ** 2
    V2 = a * a / 8
    V13 = b * b * math.pi ** 8 * (1 / 18 - 1 / 50)
    V = V1 + V2 + V13
    S2 = np.zeros((3, 3))
    S2[0, 2] = V13 / V
    return {"S1": np.array([V1 / V, V2 / V, 0.0]),
            "ST": np.array([(V1 + V13) / V, V2 / V, V13 / V]),
            "S2": S2}


def ishigami_chunk(rows) -> dict:
    t0 = time.perf_counter()
    y = ishigami(rows)
    out = empty_result(len(rows), 1, 1)
    out["arrival_time"][:, 0] = y
    out["peak_depth"][:, 0] = y
    out["reached"][:, 0] = True
    out["gauge_depth"][:, 0, 0] = y
    out["wall_time"][:] = (time.perf_counter() - t0) / max(len(rows), 1)
    out["steps"][:] = 0
    out["status"] = ["ok"] * len(rows)
    return out


def warm_up(model: str, scene_yaml: str) -> dict:
    """Load (or compile) the kernel in this process before any timed run."""
    for k, v in SINGLE_THREAD_ENV.items():
        os.environ.setdefault(k, v)
    t0 = time.perf_counter()
    if model == "debrisflow":
        scene = load_scene(_parsed(scene_yaml))
        _run_short(_short_run_yaml(scene.to_dict()))
    return {"pid": os.getpid(), "warm_up_s": time.perf_counter() - t0, "code_hash": code_hash(),
            "versions": versions()}
