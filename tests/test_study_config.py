"""The study config: schema, defaults and the scene-rule checks, before anything runs."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from solver.errors import InputError
from solver.study import config as C
from solver.study.testing import tiny_config

ROOT = Path(__file__).resolve().parents[1]


def checked(cfg):
    cfg = C.validate_config(cfg)
    C.check_study(cfg)
    return cfg


def test_default_config_is_valid_and_matches_interface():
    cfg = C.load_config()
    st = cfg["study"]
    assert st["name"] == "flume-sobol" and st["scene"] == "usgs-flume-1995"
    assert st["samples"] & (st["samples"] - 1) == 0
    assert list(st["parameters"]) == ["material.phi_bed_deg", "material.phi_int_deg",
                                      "pore_pressure.head", "pore_pressure.body",
                                      "release.aspect_ratio"]
    assert st["outputs"] == ["arrival_time", "peak_depth"]
    assert cfg["dask"] == {"workers": 2, "threads_per_worker": 1, "scheduler_address": None,
                           "dashboard": None}
    prob = C.problem(cfg)
    assert prob["num_vars"] == 5 and prob["bounds"][0] == [24.0, 32.0]


def test_defaults_filled():
    cfg = tiny_config()
    del cfg["dask"]
    for k in ("second_order", "seed", "outputs", "chunk", "bootstrap", "conf_level"):
        del cfg["study"][k]
    out = checked(cfg)
    assert out["dask"] == {"workers": 2, "threads_per_worker": 1, "scheduler_address": None,
                           "dashboard": None}
    assert out["study"]["seed"] == 42 and out["study"]["second_order"] is True
    assert out["study"]["outputs"] == ["arrival_time", "peak_depth"]


def _bad(mutate):
    cfg = tiny_config()
    mutate(cfg)
    with pytest.raises(InputError) as e:
        checked(cfg)
    return str(e.value)


def test_phi_bed_range_reaching_phi_int_range():
    def m(c):
        c["study"]["parameters"]["material.phi_bed_deg"] = [24.0, 38.0]
    msg = _bad(m)
    assert "material.phi_bed_deg" in msg and "phi_int" in msg and "overlap" in msg


def test_phi_bed_range_above_fixed_phi_int():
    def m(c):
        del c["study"]["parameters"]["material.phi_int_deg"]
        c["study"]["parameters"]["material.phi_bed_deg"] = [30.0, 45.0]  # scene phi_int 42
    assert "material.phi_bed_deg" in _bad(m)


@pytest.mark.parametrize("key,bounds", [("pore_pressure.body", [0.5, 1.2]),
                                        ("pore_pressure.head", [-0.1, 0.3])])
def test_lambda_outside_0_1(key, bounds):
    def m(c):
        c["study"]["parameters"][key] = bounds
    msg = _bad(m)
    assert key in msg and "[0, 1]" in msg


def test_not_a_scene_key():
    def m(c):
        c["study"]["parameters"]["material.friction"] = [0.1, 0.2]
    msg = _bad(m)
    assert "material.friction" in msg and "not a scene key" in msg


@pytest.mark.parametrize("key", ["release.shape", "numerics.cells", "gauges", "material"])
def test_not_a_real_valued_key(key):
    def m(c):
        c["study"]["parameters"][key] = [1.0, 2.0]
    assert key in _bad(m)


def test_low_not_below_high():
    def m(c):
        c["study"]["parameters"]["release.aspect_ratio"] = [0.4, 0.1]
    assert "low < high" in _bad(m)


def test_samples_power_of_two():
    def m(c):
        c["study"]["samples"] = 100
    assert "power of two" in _bad(m)


def test_schema_errors():
    for mutate, word in [
        (lambda c: c["study"].__setitem__("seed", 0), "seed"),
        (lambda c: c["study"].__setitem__("outputs", ["runout_speed"]), "outputs"),
        (lambda c: c["study"].__setitem__("typo", 1), "typo"),
        (lambda c: c["dask"].__setitem__("workers", 0), "workers"),
        (lambda c: c["study"]["parameters"].__setitem__("material.phi_bed_deg", [24.0]),
         "phi_bed"),
    ]:
        assert word in _bad(mutate)


def test_bad_scene_override():
    def m(c):
        c["study"]["scene_overrides"] = {"numerics.cfl": 3.0}
    assert "numerics.cfl" in _bad(m)


def test_a_sampled_key_the_base_scene_needs_is_asked_for_by_name():
    """A study that lists consolidation and samples the diffusivity, with no base value:
    the base scene is refused naming the key, and the message says where its value goes
    (config/examples/diffusivity.yaml gives one); with it the study is valid."""
    def m(c):
        c["study"]["scene_overrides"] = {
            "effects": ["bed_friction", "pore_pressure", "consolidation"],
            "pore_pressure.frame": "material"}
        c["study"]["parameters"]["material.hydraulic_diffusivity"] = {
            "dist": "log_uniform", "low": 1.0e-3, "high": 0.3}
    msg = _bad(m)
    assert "material.hydraulic_diffusivity: got None" in msg
    assert "it is a study parameter" in msg and "study.scene_overrides" in msg
    cfg = tiny_config()
    m(cfg)
    cfg["study"]["scene_overrides"]["material.hydraulic_diffusivity"] = 0.01
    assert "material.hydraulic_diffusivity" in checked(cfg)["study"]["parameters"]


def test_null_drops_parameter_and_merge_replaces_parameters():
    cfg = tiny_config()
    cfg["study"]["parameters"]["pore_pressure.head"] = None
    out = checked(cfg)
    assert "pore_pressure.head" not in out["study"]["parameters"]
    merged = C.merge(tiny_config(), {"study": {"parameters": {"release.aspect_ratio":
                                                              [0.2, 0.3]}, "samples": 16}})
    assert merged["study"]["parameters"] == {"release.aspect_ratio": [0.2, 0.3]}
    assert merged["study"]["samples"] == 16 and merged["study"]["seed"] == 7


def _snakemake_dry(tmp_path, cfg):
    cf = tmp_path / "cfg.yaml"
    cf.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return subprocess.run(
        [str(Path(sys.executable).parent / "snakemake"), "-n", "-j2", "--snakefile",
         str(ROOT / "Snakefile"), "--directory", str(tmp_path), "--configfile", str(cf)],
        check=False, capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("addr", ["8787", "host", ":99999", "a b:80", ":"])
def test_dashboard_address_refused(addr):
    with pytest.raises(InputError) as e:
        C.check_dashboard(addr)
    msg = str(e.value)
    assert "dask.dashboard" in msg and addr in msg
    assert "':8787'" in msg  # what is allowed


def test_dashboard_needs_bokeh(monkeypatch):
    """Asked for without bokeh installed: a config error naming the key and the fix,
    before anything runs (not a traceback from dask after the sample step)."""
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "bokeh" else real(name, *a))
    with pytest.raises(InputError) as e:
        C.check_dashboard(":8787")
    assert "dask.dashboard" in str(e.value) and "debrisflow[dashboard]" in str(e.value)
    C.check_dashboard(None)  # off: nothing needed


def test_dashboard_reaches_the_local_cluster_and_its_link_is_logged(monkeypatch):
    from solver.study import cluster

    seen = {}

    class FakeCluster:
        def __init__(self, **kw):
            seen.update(kw)

    class FakeClient:
        dashboard_link = "http://127.0.0.1:8787/status"

        def __init__(self, cluster):
            pass

    monkeypatch.setattr(cluster, "LocalCluster", FakeCluster)
    monkeypatch.setattr(cluster, "Client", FakeClient)
    logs = []
    cluster.make_client(2, 1, None, log=logs.append, dashboard=":8787")
    assert seen["dashboard_address"] == ":8787"
    assert any("dashboard at http://127.0.0.1:8787/status" in m for m in logs)
    seen.clear()
    logs.clear()
    cluster.make_client(2, 1, None, log=logs.append)
    assert seen["dashboard_address"] is None and not any("dashboard" in m for m in logs)


@pytest.mark.slow
def test_snakemake_refuses_bad_config_before_any_job(tmp_path):
    cfg = tiny_config()
    cfg["study"]["parameters"]["material.phi_bed_deg"] = [30.0, 40.0]
    r = _snakemake_dry(tmp_path, cfg)
    assert r.returncode != 0
    err = r.stdout + r.stderr
    assert "config error" in err and "material.phi_bed_deg" in err and "nothing was run" in err
    assert not (tmp_path / "results").exists()


@pytest.mark.slow
def test_snakemake_schema_error(tmp_path):
    cfg = tiny_config()
    cfg["study"]["samples"] = "many"
    r = _snakemake_dry(tmp_path, cfg)
    assert r.returncode != 0 and "samples" in (r.stdout + r.stderr)


def test_a_configfile_that_changes_the_study_must_name_it():
    """A --configfile with study keys but no study.name would write its results
    over the default study's (results/flume-sobol/): refused, naming the file and keys."""
    C.check_own_name({"dask.yaml": {"dask": {"workers": 1}}}, "flume-sobol")  # same study
    C.check_own_name({"a.yaml": {"study": {"samples": 8}},
                      "b.yaml": {"study": {"name": "mine"}}}, "mine")  # named by another
    with pytest.raises(InputError) as e:
        C.check_own_name({"my.yaml": {"study": {"samples": 8, "seed": 3}}}, "flume-sobol")
    msg = str(e.value)
    assert msg.startswith("study.name: got 'not given'; allowed: a name of its own in "
                          "--configfile my.yaml, which changes study.samples, study.seed")
    assert "results/flume-sobol/" in msg


@pytest.mark.slow
def test_snakemake_refuses_a_configfile_without_its_own_name(tmp_path):
    (tmp_path / "config").mkdir()
    (tmp_path / "config" / "config.yaml").write_text((ROOT / "config" / "config.yaml").read_text())
    cfg = tiny_config()
    del cfg["study"]["name"]
    r = _snakemake_dry(tmp_path, cfg)
    err = r.stdout + r.stderr
    assert r.returncode != 0 and "study.name: got 'not given'" in err, err
    assert "results/flume-sobol/" in err and "nothing was run" in err and "Traceback" not in err
    assert not (tmp_path / "results").exists()


@pytest.mark.slow
def test_snakemake_configfile_parameters_replace_defaults(tmp_path):
    # config/config.yaml (five parameters) is merged with MY.yaml key by key, except that
    # MY.yaml's study.parameters replaces the set: here a 1-D study of 8 x 3 runs
    (tmp_path / "config").mkdir()
    (tmp_path / "config" / "config.yaml").write_text((ROOT / "config" / "config.yaml").read_text())
    cf = tmp_path / "my.yaml"
    cf.write_text(yaml.safe_dump({"study": {"name": "one", "samples": 8,
                                            "parameters": {"release.aspect_ratio": [0.1, 0.4]}}}))
    r = subprocess.run(
        [str(Path(sys.executable).parent / "snakemake"), "results/one/samples.csv", "-j1",
         "--snakefile", str(ROOT / "Snakefile"), "--directory", str(tmp_path),
         "--configfile", str(cf)], check=False, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    spec = json.loads((tmp_path / "results" / "one" / "study.json").read_text())
    assert spec["problem"]["names"] == ["release.aspect_ratio"]
    assert spec["seed"] == 42 and spec["scene"] == "usgs-flume-1995"  # from config.yaml
    lines = (tmp_path / "results" / "one" / "samples.csv").read_text().splitlines()
    assert lines[0] == "sample,release.aspect_ratio" and len(lines) == 1 + 8 * 4


def test_what_snakemake_imports_is_light():
    """The config check (in Snakemake's own process, each time it reads the workflow, before
    any job) loads the scene at every corner of the study box without numba, and the rule
    files' imports bring in none of numba, xarray, dask or scipy."""
    code = (
        "import sys, json\n"
        "from solver.study import config as C\n"
        f"cfg = C.validate_config(json.loads({json.dumps(tiny_config())!r}))\n"
        "C.check_study(cfg)\n"
        "C.scene_identity(cfg)\n"
        "import solver.accuracy.settings, solver.study.rules, solver.study.markers\n"
        "print(json.dumps(sorted(m for m in ('numba', 'xarray', 'dask', 'scipy', "
        "'distributed') if m in sys.modules)))\n")
    r = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True,
                       timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == []
