"""study.method: emulator -- Ishigami through the emulator path against its exact
indices, determinism for a seed, every config error, and the Saltelli study unchanged."""

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
import yaml

from solver.errors import InputError
from solver.study import noise as N
from solver.study import store as S
from solver.study.analyze import (
    StudyIncomplete,
    analyze_dataset,
    emulator_settings,
    write_finished,
)
from solver.study.config import DEFAULT_CONFIG, check_study, validate_config
from solver.study.emulator import emulator_indices
from solver.study.evaluate import ishigami, ishigami_indices
from solver.study.report import build_report
from solver.study.runner import simulate
from solver.study.sample import design, make_matrix, sample, sample_step, study_spec
from solver.study.testing import local_client, prepared, tiny_config

ISHIGAMI = {"num_vars": 3, "names": ["x1", "x2", "x3"], "bounds": [[-np.pi, np.pi]] * 3}
#: the stated budget: 256 runs of a scrambled Sobol design (Q2 about 0.95 there; at 64 runs
#: Q2 is about 0.6 and the intervals of x2's ST miss the exact value: the test below)
BUDGET = 256
SETTINGS = dict(emulator_settings(), runs=BUDGET, restarts=1, paths=100, mc_samples=256)


def quiet(_msg):
    pass


@pytest.fixture(scope="module")
def client1():
    with local_client(1) as client:
        yield client


def ishigami_spec(runs=BUDGET, seed=3, design_kind="sobol"):
    spec = {"name": "ish-emu", "model": "ishigami", "scene": "", "scene_overrides": {},
            "scene_file": None, "scene_sha256": None, "scene_yaml": "",
            "problem": json.loads(json.dumps(ISHIGAMI)), "N": runs, "seed": seed,
            "second_order": True, "outputs": ["arrival_time", "peak_depth"], "chunk": 16,
            "bootstrap": 100, "conf_level": 0.95, "dask": {},
            "method": "emulator", "design": design_kind,
            "emulator": dict(SETTINGS, runs=runs, design=design_kind)}
    return spec, make_matrix(spec)


@pytest.fixture(scope="module")
def ish_emu(tmp_path_factory, client1):
    """An Ishigami emulator study through the runner (dask, study.zarr) and analyze."""
    spec, X = ishigami_spec()
    path = tmp_path_factory.mktemp("emu") / "study.zarr"
    simulate(spec, X, path, client=client1, log=quiet)
    ds = S.load_verified(path)
    ds.attrs["_path"] = str(path)  # for the report's test (not written anywhere)
    sob = analyze_dataset(ds, num_resamples=100, conf_level=0.95, emulator=spec["emulator"])
    return spec, X, ds, sob
@pytest.mark.slow
def test_ishigami_indices_within_their_intervals_at_256_runs(ish_emu):
    spec, X, ds, sob = ish_emu
    exact = ishigami_indices()
    assert ds.attrs["method"] == "emulator" and int(ds.attrs["design_runs"]) == BUDGET
    assert np.array_equal(ds["x1"].values, X[:, 0])
    for o in range(2):  # both outputs carry the Ishigami function
        assert sob["Q2"].values[o, 0] > 0.9
        for k in ("S1", "ST"):
            lo, hi = sob[f"{k}_low"].values[o, 0], sob[f"{k}_high"].values[o, 0]
            assert np.all((lo <= exact[k]) & (exact[k] <= hi)), (k, lo, exact[k], hi)
            assert np.allclose(sob[f"{k}_conf"].values[o, 0], (hi - lo) / 2)
            assert np.all(sob[f"{k}_conf"].values[o, 0] < 0.2)
        for i, j in [(0, 1), (0, 2), (1, 2)]:
            lo, hi = sob["S2_low"].values[o, 0, i, j], sob["S2_high"].values[o, 0, i, j]
            assert lo <= exact["S2"][i, j] <= hi, (i, j, lo, exact["S2"][i, j], hi)
    # RMSE in the output's units, consistent with Q2 and the variance
    q2, rmse, var = (sob[k].values[0, 0] for k in ("Q2", "RMSE", "variance"))
    assert np.isclose(1 - rmse ** 2 / var, q2, rtol=1e-9)
@pytest.mark.slow
def test_sobol_zarr_has_the_saltelli_variables_and_dims(ish_emu, tmp_path):
    *_, sob = ish_emu
    for k in ("S1", "S1_conf", "ST", "ST_conf"):
        assert sob[k].dims == ("output", "gauge", "parameter")
    for k in ("S2", "S2_conf"):
        assert sob[k].dims == ("output", "gauge", "parameter", "parameter_2")
    assert sob["Q2"].dims == sob["RMSE"].dims == ("output", "gauge")
    assert sob["ST_convergence"].dims[0] == "n_train"
    assert list(sob["n_train"].values) == [16, 32, 64, 128, 256]
    write_finished(sob, tmp_path / "sobol.zarr")
    back = S.open_zarr(tmp_path / "sobol.zarr").load()
    assert np.array_equal(back["ST"].values, sob["ST"].values)
    assert back.attrs["study_method"] == "emulator"
@pytest.mark.slow
def test_the_small_budget_is_flagged_by_cross_validation():
    """At 64 runs the emulator misses: CV says so (Q2 < 0.9), which is what the report
    warns about; the exact ST of x2 then lies outside its interval."""
    X = design(dict(ISHIGAMI), 64, 3)
    r = emulator_indices(ISHIGAMI, X, ishigami(X), second_order=False,
                         settings=dict(SETTINGS, runs=64), seed=3, bootstrap=50,
                         conf_level=0.95)
    assert r["Q2"] < 0.9
    exact = ishigami_indices()["ST"][1]
    assert not r["ST_low"][1] <= exact <= r["ST_high"][1]
@pytest.mark.slow
def test_the_same_seed_gives_the_same_numbers_and_another_seed_others():
    X = design(dict(ISHIGAMI), 32, 5)
    assert np.array_equal(X, design(dict(ISHIGAMI), 32, 5))
    assert not np.array_equal(X, design(dict(ISHIGAMI), 32, 6))
    st = dict(SETTINGS, runs=32, paths=20, mc_samples=32, restarts=1)
    args = dict(second_order=True, settings=st, bootstrap=20, conf_level=0.95)
    a = emulator_indices(ISHIGAMI, X, ishigami(X), seed=5, **args)
    b = emulator_indices(ISHIGAMI, X, ishigami(X), seed=5, **args)
    c = emulator_indices(ISHIGAMI, X, ishigami(X), seed=6, **args)
    for k in ("S1", "ST", "S1_conf", "ST_low", "S2", "Q2", "RMSE"):
        assert np.array_equal(a[k], b[k], equal_nan=True), k
    assert not np.array_equal(a["ST"], c["ST"])


def test_design_maps_through_the_distributions_and_lhs_is_latin():
    prob = {"num_vars": 2, "names": ["a", "b"], "bounds": [[1.0, 100.0], [0.0, 1.0]],
            "distributions": [{"dist": "log_uniform", "low": 1.0, "high": 100.0},
                              {"dist": "uniform", "low": 0.0, "high": 1.0}]}
    X = design(dict(prob), 1024, 2)
    assert np.all((X[:, 0] >= 1) & (X[:, 0] <= 100))
    assert abs(np.mean(np.log10(X[:, 0])) - 1.0) < 0.01  # log10 uniform on [0, 2]
    L = design(dict(ISHIGAMI), 10, 2, "lhs")
    cells = np.floor((L + np.pi) / (2 * np.pi) * 10).astype(int)
    assert all(sorted(cells[:, j]) == list(range(10)) for j in range(3))  # one per stratum
    with pytest.raises(ValueError, match="power of two"):
        design(dict(ISHIGAMI), 12, 2, "sobol")
@pytest.mark.slow
def test_a_constant_output_has_undefined_indices():
    X = design(dict(ISHIGAMI), 32, 5)
    r = emulator_indices(ISHIGAMI, X, np.ones(32), second_order=True,
                         settings=dict(SETTINGS, runs=32), seed=5, bootstrap=10,
                         conf_level=0.95)
    assert r["constant"] and np.all(np.isnan(r["ST"])) and np.isnan(r["Q2"])


# ------------------------------------------------------------------------ config errors

def _cfg(**em):
    c = tiny_config()
    c["study"]["method"] = "emulator"
    c["study"]["emulator"] = em
    return c


@pytest.mark.parametrize("study, key, words", [
    ({"method": "emul"}, "study.method", "one of: saltelli, emulator"),
    ({"method": "Emulator"}, "study.method", "one of: saltelli, emulator"),
    ({"method": None}, "study.method", "one of"),
    ({"emulator": {"runs": 100}}, "study.emulator.runs", "a power of two"),
    ({"emulator": {"runs": 64.0}}, "study.emulator.runs", "an integer"),
    ({"emulator": {"runs": "1e3"}}, "study.emulator.runs", "an integer"),
    ({"emulator": {"runs": True}}, "study.emulator.runs", "an integer"),
    ({"emulator": {"runs": 4}}, "study.emulator.runs", ">= 8"),
    ({"emulator": {"runs": 8192}}, "study.emulator.runs", "<= 4096"),
    ({"emulator": {"runs": 16}}, "study.emulator.runs", "at least 20"),
    ({"emulator": {"runs": 32, "folds": 20}}, "study.emulator.runs", "at least 40"),
    ({"emulator": {"design": "random"}}, "study.emulator.design", "sobol, lhs"),
    ({"emulator": {"kernel": "exponential"}}, "study.emulator.kernel", "matern52"),
    ({"emulator": {"paths": 5}}, "study.emulator.paths", ">= 10"),
    ({"emulator": {"paths": 100.0}}, "study.emulator.paths", "an integer"),
    ({"emulator": {"mc_samples": 100}}, "study.emulator.mc_samples", "a power of two"),
    ({"emulator": {"mc_samples": 1024}}, "study.emulator.mc_samples", "at most 512"),
    ({"emulator": {"mc_samples": 8}}, "study.emulator.mc_samples", ">= 16"),
    ({"emulator": {"folds": 1}}, "study.emulator.folds", ">= 2"),
    ({"emulator": {"restarts": -1}}, "study.emulator.restarts", ">= 0"),
    ({"emulator": {"seed": 3}}, "study.emulator.seed", "the keys of study.emulator"),
    ({"emulator": [256]}, "study.emulator", "a mapping"),
])
def test_every_emulator_config_error_names_its_key(study, key, words):
    c = tiny_config()
    c["study"]["method"] = "emulator"
    c["study"].update(study)
    with pytest.raises(InputError) as e:
        check_study(validate_config(c))
    msg = str(e.value)
    assert msg.startswith(f"config {key}: got "), msg
    assert words in msg, msg


def test_lhs_takes_any_number_of_runs_and_the_defaults_fill_in():
    c = validate_config(_cfg(runs=100, design="lhs"))
    check_study(c)
    assert c["study"]["emulator"] == dict(emulator_settings(), runs=100, design="lhs")
    spec = study_spec(c)
    assert spec["N"] == 100 and spec["method"] == "emulator"
    assert make_matrix(spec).shape == (100, 5)


def test_a_default_study_is_saltelli_and_its_spec_has_no_emulator_keys():
    c = validate_config(tiny_config())
    assert c["study"]["method"] == "saltelli"
    spec = study_spec(c)
    assert "method" not in spec and "emulator" not in spec
    assert np.array_equal(make_matrix(spec), sample(spec["problem"], 8, True, 7))


# ------------------------------------------------------------------ saltelli unchanged
# What the default (Saltelli) method wrote before the emulator method was added, pinned as
# digests: the default config's samples.csv, its study.json but for the resolved scene
# (which the solver's scene code makes), the store fingerprint of its inputs, and the
# sobol.zarr of a small Ishigami study (every variable and attribute but provenance).
SALTELLI_SAMPLES_SHA256 = "efaae7787d9e1a82473080d14ead3f49a9c2a18b8dab97f3ba990b5d49a64f0d"
SALTELLI_SPEC_KEYS = ["name", "model", "scene", "scene_overrides", "scene_file", "scene_sha256",
                      "scene_yaml", "problem", "N", "seed", "second_order", "outputs", "chunk",
                      "bootstrap", "conf_level", "dask"]
SALTELLI_SPEC_SHA256 = "830e3e9a2bdbbfb22e8f4ca74d38f7041235326f6584e9c86a7623007d2236ed"
SALTELLI_FINGERPRINT = "e9436f1b26d9e8f1ae66f3d5"
SALTELLI_SOBOL_SHA256 = "3293d9e86c31eec361ee5a21326c921a0e470696384bc0e81d1ab6fc4c8e7d65"


def dataset_digest(ds, skip_attrs=("history", "versions", "code_hash", "source")):
    """SHA-256 of every variable of ``ds`` (name, dims, kind, shape, the values' bytes) and
    its attributes but ``skip_attrs``: equal digests are equal datasets, bit for bit."""
    h = hashlib.sha256()
    for k in sorted(map(str, ds.variables)):
        vals = ds[k].values
        data = (json.dumps([str(x) for x in vals.ravel()]).encode() if vals.dtype.kind in "OUS"
                else np.ascontiguousarray(vals).tobytes())
        h.update(json.dumps([k, list(ds[k].dims), vals.dtype.kind, list(vals.shape)]).encode())
        h.update(data)
    attrs = {k: v for k, v in ds.attrs.items() if k not in skip_attrs}
    h.update(json.dumps(attrs, sort_keys=True, default=str).encode())
    return h.hexdigest()


@pytest.mark.slow
def test_saltelli_samples_spec_and_fingerprint_are_as_before(tmp_path, monkeypatch):
    """The default method's sample step writes the samples.csv it always wrote, byte for
    byte, and the same study.json but for the resolved scene; the store's fingerprint of
    those inputs is the one it always was (the solver's source hash aside)."""
    cfg = yaml.safe_load(DEFAULT_CONFIG.read_text())
    cfg["study"].pop("method")  # the key did not exist before the emulator
    monkeypatch.chdir(Path(__file__).resolve().parents[1])  # this checkout's scene file
    X = sample_step(validate_config(cfg), tmp_path / "samples.csv", tmp_path / "study.json")
    got = hashlib.sha256((tmp_path / "samples.csv").read_bytes()).hexdigest()
    assert got == SALTELLI_SAMPLES_SHA256
    sp = json.loads((tmp_path / "study.json").read_text())
    assert list(sp) == SALTELLI_SPEC_KEYS
    rest = {k: v for k, v in sp.items() if k not in ("scene_yaml", "scene_sha256", "scene_file")}
    assert hashlib.sha256(json.dumps(rest, sort_keys=True).encode()).hexdigest() == \
        SALTELLI_SPEC_SHA256
    monkeypatch.setattr(S, "code_hash", lambda: "the same solver")
    assert S.fingerprint("debrisflow", "the same scene", sp["problem"], sp["N"], sp["seed"],
                         sp["second_order"], sp["chunk"], X) == SALTELLI_FINGERPRINT


# ------------------------------------------------------------ failed runs, noise, report
@pytest.mark.slow
def test_failed_runs_stop_the_emulator_as_they_stop_saltelli(ish_emu):
    spec, X, ds, _ = ish_emu
    bad = ds.copy(deep=True)
    status = bad["status"].values.astype(object)
    status[5] = "failed: SimulationError: a test"
    bad["status"] = ("sample", status)
    with pytest.raises(StudyIncomplete, match=r"1 of 256 samples failed \(samples 5\)"):
        analyze_dataset(bad, emulator=spec["emulator"])


def test_noise_runs_take_the_designs_first_points():
    assert list(N.noise_rows(32, 5, True, 4, "emulator")) == [0, 1, 2, 3]
    assert list(N.noise_rows(8, 5, True, 100, "emulator")) == list(range(8))  # at most N
    assert list(N.noise_rows(8, 5, True, 4)) == [0, 12, 24, 36]  # Saltelli: the A rows
@pytest.mark.slow
def test_report_shows_method_budget_cv_table_and_warns_below_q2_09(ish_emu, tmp_path):
    spec, X, ds, sob = ish_emu
    study = tmp_path / "study.zarr"
    shutil.copytree(ds.attrs["_path"], study)
    low = sob.copy(deep=True)
    q2 = low["Q2"].values.copy()
    q2[1, 0] = 0.5  # as a model with a sharp feature would give
    low["Q2"] = (("output", "gauge"), q2, dict(sob["Q2"].attrs))
    write_finished(low, tmp_path / "sobol.zarr")
    out = build_report(study, tmp_path / "sobol.zarr", tmp_path / "report.html", base=False)
    page = out.read_text()
    assert "The emulator and its validation" in page and "256 solver runs" in page
    assert "Q2 (1)" in page and "WARNING: Q2 &lt; 0.9" in page
    assert "cross-validated Q2 0.500" in page
    assert "Indices against the training runs" in page
    assert "Convergence with N" not in page


@pytest.mark.slow
def test_saltelli_sobol_zarr_is_as_before(tmp_path, client1):
    """A small Saltelli study's sobol.zarr: every variable the same as before the emulator
    method, bit for bit, and the same attributes but for provenance."""
    spec, X = prepared(tiny_config(N=16, chunk=16))
    spec = dict(spec, model="ishigami", scene_yaml="")
    X = sample(json.loads(json.dumps(ISHIGAMI)), 16, True, 7)
    spec["problem"] = json.loads(json.dumps(ISHIGAMI))
    simulate(spec, X, tmp_path / "study.zarr", client=client1, log=quiet)
    ours = analyze_dataset(S.load_verified(tmp_path / "study.zarr"), num_resamples=50)
    write_finished(ours, tmp_path / "ours.zarr")
    a = xr.open_zarr(tmp_path / "ours.zarr", consolidated=True).load()
    assert dataset_digest(a) == SALTELLI_SOBOL_SHA256
