"""The run dataset (INTERFACE.md): a :class:`~solver.simulate.Result` as xarray / zarr."""

from __future__ import annotations

import json

import numpy as np
import xarray as xr


def _attr(v):
    if isinstance(v, (dict, list)):
        return json.dumps(v)
    if v is None:
        return "null"
    if isinstance(v, bool):
        return int(v)
    return v


def to_dataset(result) -> xr.Dataset:
    """Build the run dataset: snapshots, hydrographs, gauge outputs; summary in attrs."""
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
    return ds


def write(result, path) -> None:
    """Write the run dataset to a zarr store at ``path`` (overwritten)."""
    ds = to_dataset(result)
    ds.to_zarr(str(path), mode="w", consolidated=False)


def summary_from_attrs(attrs: dict) -> dict:
    out = {}
    for k, v in attrs.items():
        if isinstance(v, str) and v[:1] in "[{" or v == "null":
            try:
                out[k] = json.loads(v)
                continue
            except ValueError:
                pass
        out[k] = v.item() if isinstance(v, np.generic) else v
    return out
