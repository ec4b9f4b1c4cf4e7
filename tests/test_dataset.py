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
    """The resolved scene, the --set as given, versions, the code hash and CF-style
    Conventions / history / source: a --set such as material.phi_bed_deg=30 leaves a trace."""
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


def test_lagrangian_run_dataset_stores_nodes_and_elements(tmp_path, capsys):
    """A Lagrangian run's dataset holds its nodes and elements at the snapshot
    times, with units; they round-trip bit for bit, and the elements' mass equals the
    grid's at every snapshot. A finite-volume run has no such variables."""
    out = tmp_path / "lag.zarr"
    sets = ["numerics.scheme=lagrangian", "numerics.elements=100", "numerics.t_end=4",
            "output.times=[0, 2, 4]", "pore_pressure.frame=flow"]
    assert main(["run", "usgs-flume-1995", "--out", str(out)]
                + [a for s in sets for a in ("--set", s)]) == 0
    capsys.readouterr()
    ds = xr.open_zarr(out, consolidated=False)
    units = {"node_x": "m", "node_velocity": "m/s", "element_area": "m2",
             "element_depth": "m", "element_velocity": "m/s",
             "element_pore_pressure_ratio": "1"}
    for v, u in units.items():
        assert ds[v].attrs["units"] == u and ds[v].attrs["long_name"]
    assert ds.node_x.dims == ("time", "node") and ds.node_x.shape == (3, 101)
    assert ds.element_depth.dims == ("time", "element") and ds.element_depth.shape == (3, 100)
    r = run(load_scene("usgs-flume-1995", sets), progress=lambda m: None)
    np.testing.assert_array_equal(ds.node_x.values, r.nodes["x"])
    np.testing.assert_array_equal(ds.node_velocity.values, r.nodes["velocity"])
    np.testing.assert_array_equal(ds.element_area.values, r.nodes["area"])
    np.testing.assert_array_equal(ds.element_pore_pressure_ratio.values, r.nodes["lam"])
    x = ds.node_x.values
    assert np.all(np.diff(x, axis=1) > 0) and x[2, -1] > x[0, -1] + 10  # it flowed
    dx = float(ds.x[1] - ds.x[0])
    mass0 = float(ds.element_area.sum())
    for k in range(3):
        m_el = float((ds.element_depth[k] * np.diff(x[k])).sum())
        assert m_el == pytest.approx(mass0, rel=1e-13)
        assert float(ds.depth[k].sum()) * dx == pytest.approx(m_el, rel=1e-13)
    lam = ds.element_pore_pressure_ratio.values  # the flow frame: dry head, 0.9 body
    assert lam[:, -1].max() < 0.1 and lam[:, 0].min() == pytest.approx(0.9)
    fv = tmp_path / "fv.zarr"
    assert main(["run", "dambreak", "--set", "numerics.cells=100", "--out", str(fv)]) == 0
    assert not set(units) & set(xr.open_zarr(fv, consolidated=False).variables)
