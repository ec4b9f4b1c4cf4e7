"""``debrisflow rerun STUDY.zarr SAMPLE``: one sample again, exactly, from the store.

The store records everything a sample's run depends on: the fully resolved
scene (YAML, with every default and the solver settings: scheme, cells, cfl,
t_end ...), the sample's parameter values (float64, the variables named by
their scene keys) and the software versions.  The rerun builds the scene the
way the study's workers did (:func:`solver.study.evaluate.scene_for`), runs
it, and compares its arrival times and peak depths with the stored ones,
exactly (an arrival never reached is stored censored at t_end with
``reached`` false).  A mismatch raises :class:`~solver.errors.RerunMismatch`
(exit 4); a bad store or sample number raises InputError (exit 2); a sample
that fails again raises its SimulationError (exit 3).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from solver.dataset import provenance, write
from solver.errors import InputError, RerunMismatch
from solver.provenance import code_hash, versions
from solver.simulate import run
from solver.study import store as S
from solver.study.config import scene_file_drift
from solver.study.evaluate import scene_for


def _open(store, sample=None):
    """The study store, its defining attributes and (with ``sample``) the chunks
    holding that sample verified against their checksums."""
    p = Path(store)
    if not p.exists():
        raise InputError("STUDY.zarr", str(store), "the study.zarr of a study "
                         "(results/<study>/study.zarr)", "no such store")
    try:
        ds = S.open_zarr(p)
        needed = ("scene", "problem")
        if any(k not in ds.attrs for k in needed) or "arrival_time" not in ds:
            raise ValueError("not a study store")
    except Exception as e:  # noqa: BLE001
        raise InputError("STUDY.zarr", str(store), "a study.zarr written by the study "
                         "(results/<study>/study.zarr)", f"cannot read it: {e}") from None
    if sample is not None:
        damage = S.verify(p, samples=[sample])
        if damage:
            raise S.StoreDamaged(p, damage, S.study_recompute_command(p))
    return ds


def rerun(store, sample, out=None, log=None) -> dict:
    """Rerun ``sample`` of the study ``store``; return the run summary.

    Parameters
    ----------
    store : path
        The study's ``study.zarr``.
    sample : int
        The sample number (row of the Sobol matrix).
    out : path or None
        Also write the run dataset (snapshots, hydrographs) to this zarr store.
    """
    if log is None:
        log = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
    ds = _open(store)
    n = int(ds.sizes["sample"])
    try:
        i = int(sample)
    except (TypeError, ValueError):
        raise InputError("SAMPLE", sample, f"a sample number in [0, {n - 1}]") from None
    if not 0 <= i < n:
        raise InputError("SAMPLE", sample, f"a sample number in [0, {n - 1}]",
                         f"the study has {n} samples")
    ds = _open(store, sample=i)  # what the rerun reads, against its checksums
    if ds.attrs.get("model", "debrisflow") != "debrisflow":
        raise InputError("STUDY.zarr", str(store), "a study of the debrisflow solver",
                         f"this store's model is {ds.attrs.get('model')!r}")
    names = S.load_problem(ds)["names"]
    row = [float(ds[k].values[i]) for k in names]
    status = str(S.status_array(ds.isel(sample=slice(i, i + 1)))[0])
    stored_versions = json.loads(ds.attrs.get("versions", "{}"))
    now = versions()
    differ = {k: (stored_versions.get(k), now[k]) for k in now
              if stored_versions.get(k) not in (None, now[k])}
    if differ:
        log("rerun: software differs from the study's: " + ", ".join(
            f"{k} {a} -> {b}" for k, (a, b) in differ.items()))
    if ds.attrs.get("code_hash") and ds.attrs["code_hash"] != code_hash():
        log("rerun: the solver's source differs from the one that ran the study "
            f"(code hash {ds.attrs['code_hash']} -> {code_hash()})")
    if ds.attrs.get("scene_file"):
        drift = scene_file_drift(ds.attrs["scene"], ds.attrs["scene_file"],
                                 json.loads(ds.attrs.get("scene_overrides") or "{}"))
        if drift:
            log(f"rerun: note: {drift}")
    log(f"rerun: sample {i} of {n} (status {status!r}): "
        + ", ".join(f"{k} = {v!r}" for k, v in zip(names, row, strict=False)))
    scene = scene_for(ds.attrs["scene"], names, row)
    result = run(scene)
    if out:
        attrs = provenance(scene, command=f"debrisflow rerun {store} {i}")
        attrs.update(study_store=str(store), study_sample=i)
        write(result, out, attrs)
        log(f"rerun: wrote {out}")
    if status == S.PENDING:
        log("rerun: the sample was never run in the study: nothing to compare")
        return result.summary
    t_end = float(ds.attrs["t_end"])
    st_arr = ds["arrival_time"].values[i]
    st_peak = ds["peak_depth"].values[i]
    st_reached = ds["reached"].values[i].astype(bool)
    reached = np.isfinite(result.arrival)
    arrival = np.where(reached, result.arrival, t_end)
    if status.startswith("failed"):
        raise RerunMismatch(f"sample {i}: the study recorded {status!r}, the rerun succeeded")
    bad = []
    for g, gx in enumerate(ds["gauge"].values):
        if reached[g] != st_reached[g] or arrival[g] != st_arr[g]:
            bad.append(f"gauge {gx:g} m arrival {arrival[g]!r} s (reached {bool(reached[g])}) "
                       f"vs stored {st_arr[g]!r} s (reached {bool(st_reached[g])})")
        if result.peak[g] != st_peak[g]:
            bad.append(f"gauge {gx:g} m peak depth {result.peak[g]!r} m vs stored "
                       f"{st_peak[g]!r} m")
    if bad:
        raise RerunMismatch(f"sample {i} did not reproduce the stored values: "
                            + "; ".join(bad))
    log(f"rerun: sample {i} reproduces the stored arrival times and peak depths exactly "
        f"at {len(st_arr)} gauges")
    return result.summary
