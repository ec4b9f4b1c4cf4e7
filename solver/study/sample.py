"""Step 1: the parameter matrix from SALib's scrambled Sobol sequence (Saltelli scheme).

``sample(problem, N, second_order, seed)`` has N (2D + 2) rows with second
order (N (D + 2) without), in SALib's order: for each base point i the rows
A_i, AB_i^(1..D), [BA_i^(1..D),] B_i.  Because the scrambled Sobol sequence
of a seed is one sequence, the first n (2D + 2) rows of a sample of N >= n are
exactly the sample of n (the prefix property, tested): the convergence of the
indices with N costs no extra run.

A parameter's distribution (``study.parameters``: uniform, log-uniform, normal
truncated to its bounds, triangular) is SALib's ``dists``: SALib maps each
column of the unit-cube sequence through the distribution's inverse CDF
(:func:`solver.study.config.salib_problem`).  Columns are mapped one by one, so
the prefix property holds for every distribution, and a uniform column is the
same numbers whatever the other columns' distributions are (tested).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np
from SALib.sample import sobol
from SALib.util import scale_samples
from scipy.stats import qmc

from solver.study.config import (
    MAX_RUNS,
    n_runs,
    resolved_scene,
    salib_problem,
    scene_sha256,
)
from solver.study.config import problem as study_problem

#: how far (relative to the width of its bounds) an inverse CDF's round-off may put a
#: non-uniform sample outside [low, high] before it is clipped back; more is an error
CLIP_TOLERANCE = 1e-12


def sample(problem: dict, N: int, second_order: bool, seed: int) -> np.ndarray:
    """The (runs, D) parameter matrix; ``seed`` fixes the scrambling.

    ``problem`` as :func:`solver.study.config.problem` makes it: with
    ``distributions``, SALib samples :func:`solver.study.config.salib_problem`, and
    each non-uniform column is clipped to its [low, high] (the inverse CDFs of
    scipy, e.g. ``exp(log(low) + q log(high / low))``, can land a rounding error
    outside, and a bound may be a limit of the scene, e.g. lambda <= 1); a value
    further outside than :data:`CLIP_TOLERANCE` of the width is an error, not
    clipped.  Uniform columns are SALib's numbers untouched.

    At most :data:`solver.study.config.MAX_RUNS` rows (the config check says so
    first, with the key; this guards direct calls)."""
    if isinstance(N, bool) or not isinstance(N, (int, np.integer)):
        raise ValueError(f"N = {N!r}: an integer power of two is needed for the Sobol sequence")
    if N < 1 or N & (N - 1):
        raise ValueError(f"N = {N}: a power of two is needed for the Sobol sequence")
    if n_runs(int(N), problem["num_vars"], second_order) > MAX_RUNS:
        raise ValueError(f"N = {N}: {n_runs(int(N), problem['num_vars'], second_order):,} runs, "
                         f"more than the {MAX_RUNS:,} a study may have")
    sp = salib_problem(problem)
    X = sobol.sample(sp, N, calc_second_order=second_order, scramble=True, seed=seed)
    assert X.shape == (n_runs(N, problem["num_vars"], second_order), problem["num_vars"])
    return _into_box(problem, sp, X)


def _into_box(problem: dict, sp: dict, X: np.ndarray) -> np.ndarray:
    """``X`` (scaled by SALib with ``sp``) with each non-uniform column clipped to its
    [low, high] within :data:`CLIP_TOLERANCE` of the width (further out: ValueError)."""
    if sp is not problem:
        # SALib marks the problem it scaled; the stored problem has always carried the mark
        problem["sample_scaled"] = sp.get("sample_scaled", True)
        for j, d in enumerate(problem["distributions"]):
            if d["dist"] == "uniform":
                continue
            lo, hi = problem["bounds"][j]
            col = X[:, j]
            worst = max(float(np.max(lo - col, initial=0.0)), float(np.max(col - hi, initial=0.0)))
            if not np.all(np.isfinite(col)) or worst > CLIP_TOLERANCE * (hi - lo):
                raise ValueError(f"{problem['names'][j]}: SALib's {sp['dists'][j]} sample "
                                 f"{d} leaves [{lo!r}, {hi!r}] by {worst!r} (or is not finite)")
            np.clip(col, lo, hi, out=col)
    return X


def design(problem: dict, runs: int, seed: int, kind: str = "sobol") -> np.ndarray:
    """The emulator's (runs, D) training design: space-filling in the unit cube, mapped
    through each parameter's inverse CDF as the Saltelli sample is.

    ``kind`` ``sobol``: scipy's scrambled Sobol points (Owen scrambling, seeded;
    ``runs`` a power of two), whose first 2^k points are themselves a balanced design
    (nested designs: the indices against the training size cost no extra run);
    ``lhs``: a seeded Latin hypercube (McKay, Beckman & Conover 1979,
    doi:10.1080/00401706.1979.10489755), any ``runs``, not nested.  The unit points go
    through SALib's own scaling (``SALib.util.scale_samples``: the bounds, or each
    distribution's inverse CDF, exactly as :func:`sample` maps its sequence) and the same
    clipping of inverse-CDF round-off to [low, high]."""
    D = problem["num_vars"]
    if isinstance(runs, bool) or not isinstance(runs, (int, np.integer)) or runs < 2:
        raise ValueError(f"runs = {runs!r}: an integer >= 2 is needed for a design")
    if kind == "sobol":
        if runs & (runs - 1):
            raise ValueError(f"runs = {runs}: a power of two is needed for a Sobol design")
        U = qmc.Sobol(D, scramble=True, seed=int(seed)).random_base2(int(runs).bit_length() - 1)
    elif kind == "lhs":
        U = qmc.LatinHypercube(D, seed=int(seed)).random(int(runs))
    else:
        raise ValueError(f"design {kind!r}: sobol or lhs")
    sp = dict(salib_problem(problem))
    X = scale_samples(np.array(U, dtype=float), sp)
    problem["sample_scaled"] = True  # as SALib marks the problem it scaled (and sample does)
    if "distributions" not in problem:
        sp = problem  # uniform: no clipping (the bounds' affine map stays inside)
    return _into_box(problem, sp, np.asarray(X, dtype=float))


def prefix(X: np.ndarray, n: int, D: int, second_order: bool) -> np.ndarray:
    """The rows of ``X`` that make the sample of base size ``n`` (prefix property)."""
    return X[: n_runs(n, D, second_order)]


def write_csv(path, problem: dict, X: np.ndarray) -> None:
    """Write the matrix as CSV with round-trip exact values (repr of each float)."""
    with open(path, "w") as f:
        f.write("sample," + ",".join(problem["names"]) + "\n")
        for i, row in enumerate(X):
            f.write(f"{i}," + ",".join(repr(float(v)) for v in row) + "\n")


def read_csv(path):
    """(names, X) from :func:`write_csv`'s file."""
    with open(path) as f:
        head = f.readline().strip().split(",")
        rows = [list(map(float, line.split(",")[1:])) for line in f if line.strip()]
    return head[1:], np.array(rows, dtype=float).reshape(len(rows), len(head) - 1)


def study_spec(cfg: dict, model: str = "debrisflow") -> dict:
    """Everything the later steps need, resolved from a validated, checked config.

    The scene is stored fully resolved (every default filled in) as YAML: the
    workers and ``debrisflow rerun`` both parse exactly this text.  With it:
    ``scene_file``, the scene's file (absolute), and ``scene_sha256``, the hash
    of the resolved YAML (:func:`solver.study.config.scene_sha256`), so that
    :func:`solver.study.config.study_scene_drift` can tell a rerun whether the
    file now differs.
    """
    st = cfg["study"]
    scene_yaml, scene_path = "", None
    if model == "debrisflow":
        scene, path = resolved_scene(cfg)
        scene_yaml, scene_path = scene.to_yaml(), str(path)
    return {
        "name": st["name"], "model": model, "scene": st["scene"],
        "scene_overrides": st.get("scene_overrides") or {},
        "scene_file": scene_path, "scene_sha256": scene_sha256(scene_yaml) if scene_path else None,
        "scene_yaml": scene_yaml, "problem": study_problem(cfg), "N": int(st["samples"]),
        "seed": int(st["seed"]), "second_order": bool(st["second_order"]),
        "outputs": list(st["outputs"]), "chunk": int(st["chunk"]),
        "bootstrap": int(st["bootstrap"]), "conf_level": float(st["conf_level"]),
        "dask": dict(cfg.get("dask") or {}),
    } | _method_spec(st)


def _method_spec(st: dict) -> dict:
    """The emulator's keys of the spec (nothing for the Saltelli method, so that its
    study.json is what it was).  ``N`` is then the design's size (the runs)."""
    if st.get("method", "saltelli") != "emulator":
        return {}
    em = dict(st["emulator"])
    return {"method": "emulator", "N": int(em["runs"]), "design": em["design"],
            "emulator": em}


def make_matrix(spec: dict) -> np.ndarray:
    """The study's run matrix: the Saltelli sample, or the emulator's design."""
    if spec.get("method", "saltelli") == "emulator":
        return design(spec["problem"], spec["N"], spec["seed"], spec["design"])
    return sample(spec["problem"], spec["N"], spec["second_order"], spec["seed"])


def sample_step(cfg: dict, samples_csv, spec_json, log=None) -> np.ndarray:
    """Rule ``sample``: write the parameter matrix (CSV) and the study spec (JSON)."""
    spec = study_spec(cfg)
    X = sample_matrix(spec, log)
    write_sample(spec, X, samples_csv, spec_json)
    return X


def sample_matrix(spec: dict, log=None) -> np.ndarray:
    """The run matrix of a study spec (:func:`study_spec`), said in the log."""
    X = make_matrix(spec)
    if log and spec.get("method") == "emulator":
        log(f"sample: the emulator's {spec['design']} design of {X.shape[0]} runs "
            f"(D = {spec['problem']['num_vars']}), seed {spec['seed']}")
    elif log:
        log(f"sample: {X.shape[0]} runs = N {spec['N']} x {X.shape[0] // spec['N']} "
            f"(D = {spec['problem']['num_vars']}, second order {spec['second_order']}), "
            f"seed {spec['seed']}")
    return X


def write_sample(spec: dict, X: np.ndarray, samples_csv, spec_json) -> None:
    """``samples.csv`` (:func:`write_csv`) and ``study.json``, each written aside and
    renamed into place (the study runner writes them when its runs are done: a study
    stopped before leaves none behind for Snakemake to call incomplete)."""
    for path, write in ((Path(samples_csv), lambda p: write_csv(p, spec["problem"], X)),
                        (Path(spec_json),
                         lambda p: p.write_text(json.dumps(spec, indent=1) + "\n"))):
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.writing-{os.getpid()}")
        write(tmp)
        os.replace(tmp, path)


def main(argv=None) -> int:
    """Rule ``sample``: ``python -m solver.study.sample --study JSON --dask JSON --samples
    samples.csv --spec study.json``, the config's ``study`` and ``dask`` sections as the
    workflow validated them."""
    p = argparse.ArgumentParser(prog="python -m solver.study.sample",
                                description="the study's parameter matrix and spec")
    p.add_argument("--study", required=True, help="the config's study section (JSON), "
                   "validated (solver.study.config.validate_config)")
    p.add_argument("--dask", default="{}", help="the config's dask section (JSON)")
    p.add_argument("--samples", required=True, help="samples.csv to write")
    p.add_argument("--spec", required=True, help="study.json to write")
    a = p.parse_args(argv)
    cfg = {"study": json.loads(a.study), "dask": json.loads(a.dask)}
    sample_step(cfg, a.samples, a.spec, log=lambda m: print(m, file=sys.stderr, flush=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
