"""The run dataset (docs/interface.md): a :class:`~solver.problem.Result` as xarray / zarr."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import xarray as xr

from solver.errors import InputError
from solver.provenance import cf_attrs
from solver.zarrio import write_dataset

#: files that mark a folder as a zarr store (v3, v2)
ZARR_MARKERS = ("zarr.json", ".zgroup", ".zarray", ".zattrs")


def _attr(v):
    if isinstance(v, (dict, list)):
        return json.dumps(v)
    if v is None:
        return "null"
    if isinstance(v, bool):
        return int(v)
    return v


def provenance(scene, overrides=(), command=None) -> dict:
    """Attributes that say where a run dataset came from: the fully resolved scene
    (YAML), the ``--set`` overrides as given (JSON), and :func:`solver.provenance.cf_attrs`
    (Conventions, title, source, history with the command, versions, code hash), so that
    the run can be repeated from the dataset alone.
    """
    out = cf_attrs(f"debrisflow run of scene {scene.name}", command)
    out["scene_yaml"] = scene.to_yaml()
    out["overrides"] = json.dumps([o if isinstance(o, str) else f"{o[0]}={o[1]!r}"
                                   for o in overrides or ()])
    return out


def element_variables(nodes) -> dict:
    """The Lagrangian scheme's own unknowns (``Result.nodes``) as run-dataset variables.

    Dimensions ``node`` (N + 1, from the tail) and ``element`` (N, element j between
    nodes j and j + 1).  An element's depth is its fixed area over its current length,
    its velocity the mean of its two nodes' (the momentum the output grid receives from
    it, solver.lagrangian.on_grid), so sum(element_area) is the mass the grid holds.
    """
    x = np.asarray(nodes["x"])
    u = np.asarray(nodes["velocity"])
    area = np.asarray(nodes["area"])
    return {
        "node_x": (("time", "node"), x,
                   {"units": "m", "long_name": "Lagrangian node position along the bed "
                    "(0 at the gate; node 0 the tail, the last the front)"}),
        "node_velocity": (("time", "node"), u,
                          {"units": "m/s", "long_name": "Lagrangian node velocity"}),
        "element_area": (("element",), area,
                         {"units": "m2", "long_name": "Lagrangian element area (volume per "
                          "unit width, fixed), between nodes element and element + 1"}),
        "element_depth": (("time", "element"), area[None, :] / np.diff(x, axis=1),
                          {"units": "m", "long_name": "Lagrangian element depth normal to "
                           "the bed: its area over its current length"}),
        "element_velocity": (("time", "element"), 0.5 * (u[:, 1:] + u[:, :-1]),
                             {"units": "m/s", "long_name": "Lagrangian element velocity "
                              "(the mean of its two nodes')"}),
        "element_pore_pressure_ratio": (("time", "element"), np.asarray(nodes["lam"]),
                                        {"units": "1", "long_name": "Lagrangian element "
                                         "basal pore-pressure ratio"}),
    }


def to_dataset(result, attrs=None) -> xr.Dataset:
    """Build the run dataset: snapshots, hydrographs, gauge outputs; the summary in attrs,
    and ``attrs`` (e.g. :func:`provenance`) beside it.  A Lagrangian run adds its nodes
    and elements (:func:`element_variables`)."""
    gauge = xr.DataArray(result.gauges, dims="gauge",
                         attrs={"units": "m", "long_name": "gauge position downslope of the gate"})
    ds = xr.Dataset(
        {
            "depth": (("time", "x"), result.depth,
                      {"units": "m", "long_name": "flow depth normal to the bed"}),
            "velocity": (("time", "x"), result.velocity,
                         {"units": "m/s", "long_name": "depth-averaged velocity (0 where dry)"}),
            "pore_pressure_ratio": (("time", "x"), result.pore_ratio,
                                    {"units": "1", "long_name":
                                     "basal pore-pressure ratio p_bed / (rho g h cos theta)"}),
            "gauge_depth": (("gauge", "gauge_time"), result.gauge_depth,
                            {"units": "m", "long_name": "flow depth at the gauge (hydrograph)"}),
            "arrival_time": (("gauge",), result.arrival,
                             {"units": "s", "long_name": "first time the gauge depth exceeds "
                              "output.depth_threshold (NaN: never)"}),
            "peak_depth": (("gauge",), result.peak,
                           {"units": "m", "long_name": "largest depth at the gauge over the run"}),
        },
        coords={
            "x": ("x", result.x, {"units": "m", "long_name": "cell centre along the bed "
                                  "(0 at the gate)"}),
            "time": ("time", result.times, {"units": "s", "long_name": "snapshot time"}),
            "gauge": gauge,
            "gauge_time": ("gauge_time", result.gauge_time,
                           {"units": "s", "long_name": "hydrograph sample time"}),
        },
        attrs={k: _attr(v) for k, v in result.summary.items()},
    )
    if result.nodes is not None:
        ds = ds.assign(element_variables(result.nodes))
    ds.attrs.update(attrs or {})
    return ds


def is_zarr_store(path) -> bool:
    """True if ``path`` is a folder holding a zarr store's metadata."""
    p = Path(path)
    return p.is_dir() and any((p / m).exists() for m in ZARR_MARKERS)


def check_out_path(path, key="--out") -> Path:
    """Check, before anything is computed, that the run dataset can be written at ``path``.

    Allowed: a new path in an existing, writable folder, or an existing zarr
    store (overwritten, as :func:`write` does) or empty folder.  Refused
    (:class:`InputError`, exit 2): an existing file, a folder with other
    contents (it would be emptied), a folder that does not exist.
    """
    text = str(path)
    allowed = ("a new path in an existing folder, or an existing zarr store "
               "(overwritten)")
    if not text.strip():
        raise InputError(key, text, allowed, "an empty path")
    p = Path(text)
    if p.exists() or p.is_symlink():
        if not p.is_dir():
            raise InputError(key, text, allowed, "an existing file, not a zarr store")
        if not is_zarr_store(p) and any(p.iterdir()):
            raise InputError(key, text, allowed, "an existing folder that is not a zarr "
                             "store; writing there would delete what it holds")
    parent = p.parent
    if not parent.exists():
        raise InputError(key, text, allowed, f"the folder {parent} does not exist")
    if not parent.is_dir():
        raise InputError(key, text, allowed, f"{parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(key, text, allowed, f"the folder {parent} is not writable")
    return p


def write(result, path, attrs=None) -> None:
    """Write the run dataset to a zarr store at ``path`` (overwritten), with ``attrs``;
    a finished store, so its metadata is consolidated (:mod:`solver.zarrio`)."""
    write_dataset(to_dataset(result, attrs), path, mode="w")
