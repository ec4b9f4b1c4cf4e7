"""The run dataset (`--out RUN.zarr`) and the seeded regressions."""

import json
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from solver.cli import main
from solver.scene import load_scene
from solver.simulate import run

DATA = Path(__file__).parent / "data"
REGRESSION_SCENES = {  # scene -> overrides; regenerate with tests/make_regression.py
    "usgs-flume-1995": ["numerics.cells=300"],
    "surge-runout": ["numerics.cells=300"],
    "granular-avalanche": ["numerics.cells=300"],
}


def test_run_dataset_layout(tmp_path, capsys):
    out = tmp_path / "run.zarr"
    assert main(["run", "usgs-flume-1995", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    ds = xr.open_zarr(out, consolidated=False)
    assert set(ds.coords) >= {"x", "time", "gauge", "gauge_time"}
    for v, dims in {"depth": ("time", "x"), "velocity": ("time", "x"),
                    "pore_pressure_ratio": ("time", "x"), "gauge_depth": ("gauge", "gauge_time"),
                    "arrival_time": ("gauge",), "peak_depth": ("gauge",)}.items():
        assert ds[v].dims == dims
        assert ds[v].attrs["units"] and ds[v].attrs["long_name"]
    for c in ("x", "time", "gauge", "gauge_time"):
        assert ds[c].attrs["units"] in ("m", "s")
    np.testing.assert_array_equal(ds.time.values, [1.0, 2.0, 5.0, 10.0, 20.0])
    assert int(((ds.depth == 0) & (ds.velocity != 0)).sum()) == 0
    assert ds.attrs["scene"] == "usgs-flume-1995"
    assert json.loads(ds.attrs["gauges"]) == summary["gauges"]
    arr = [g["arrival_time"] for g in summary["gauges"]]
    np.testing.assert_array_equal(ds.arrival_time.values, arr)
    # hydrograph peak equals the per-step peak to within the sampling
    assert np.all(ds.gauge_depth.max("gauge_time").values <= ds.peak_depth.values + 1e-15)


def test_run_dataset_records_where_it_came_from(tmp_path, capsys):
    """Issue 10: the resolved scene, the --set as given, versions, the code hash and CF-style
    Conventions / history / source; before, --set material.phi_bed_deg=30 left no trace."""
    import yaml

    from solver.provenance import code_hash, versions

    out = tmp_path / "run.zarr"
    assert main(["run", "usgs-flume-1995", "--set", "material.phi_bed_deg=30",
                 "--set", "numerics.cells=100", "--out", str(out)]) == 0
    capsys.readouterr()
    a = xr.open_zarr(out, consolidated=False).attrs
    scene = yaml.safe_load(a["scene_yaml"])
    assert scene["material"]["phi_bed_deg"] == 30.0 and scene["numerics"]["cells"] == 100
    assert scene["numerics"]["scheme"] == "hll2"  # resolved: defaults filled in
    assert json.loads(a["overrides"]) == ["material.phi_bed_deg=30", "numerics.cells=100"]
    assert json.loads(a["versions"]) == versions() and a["code_hash"] == code_hash()
    assert a["Conventions"].startswith("CF-") and a["source"].startswith("debrisflow ")
    stamp, command = a["history"].split(" ", 1)
    assert stamp.endswith("Z") and "T" in stamp
    assert a["title"] == "debrisflow run of scene usgs-flume-1995"
    # the stored scene reproduces the run
    again = run(load_scene(scene), progress=lambda m: None)
    np.testing.assert_array_equal(again.peak, xr.open_zarr(out, consolidated=False)
                                  .peak_depth.values)


@pytest.mark.parametrize("name", list(REGRESSION_SCENES))
def test_seeded_regression_l1(name):
    ref = np.load(DATA / f"regression_{name}.npz")
    r = run(load_scene(name, REGRESSION_SCENES[name]), progress=lambda m: None)
    dx = r.x[1] - r.x[0]
    for k in range(r.times.size):
        l1 = np.abs(r.depth[k] - ref["depth"][k]).sum() * dx
        assert l1 <= 1e-10 * ref["depth"][k].sum() * dx + 1e-14, (name, r.times[k], l1)
    np.testing.assert_allclose(r.peak, ref["peak"], rtol=1e-10)
    np.testing.assert_allclose(r.arrival, ref["arrival"], rtol=1e-10)
