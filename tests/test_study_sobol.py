"""Sample -> evaluate -> analyze: Ishigami against its analytic indices, and the traps."""

import numpy as np
import pytest

from solver.study import store as S
from solver.study.analyze import (
    StudyIncomplete,
    analyze_dataset,
    check_complete,
    convergence_sizes,
    sobol_indices,
)
from solver.study.analyze import main as analyze
from solver.study.config import n_runs
from solver.study.evaluate import ishigami, ishigami_indices, run_chunk
from solver.study.sample import prefix, read_csv, sample, write_csv

ISHIGAMI = {"num_vars": 3, "names": ["x1", "x2", "x3"],
            "bounds": [[-np.pi, np.pi]] * 3}


def test_ishigami_indices_within_their_intervals():
    N = 2048
    X = sample(ISHIGAMI, N, True, seed=3)
    Y = run_chunk("ishigami", "", ISHIGAMI["names"], X)["peak_depth"][:, 0]  # evaluate step
    assert np.array_equal(Y, ishigami(X))
    r = sobol_indices(ISHIGAMI, Y, N=N, second_order=True, seed=3, num_resamples=200)
    exact = ishigami_indices()
    for k in ("S1", "ST"):
        err = np.abs(r[k] - exact[k])
        assert np.all(err <= r[f"{k}_conf"]), (k, r[k], exact[k], r[f"{k}_conf"])
        assert np.all(r[f"{k}_conf"] < 0.1)
    for i, j in [(0, 1), (0, 2), (1, 2)]:
        assert abs(r["S2"][i, j] - exact["S2"][i, j]) <= r["S2_conf"][i, j]
    assert not r["constant"]


def test_prefix_property():
    prob = {"num_vars": 5, "names": list("abcde"), "bounds": [[0, 1]] * 5}
    for so in (True, False):
        big = sample(prob, 64, so, seed=42)
        for n in (2, 8, 32):
            small = sample(prob, n, so, seed=42)
            assert np.array_equal(prefix(big, n, 5, so), small)
            assert small.shape == (n_runs(n, 5, so), 5)
    # a different seed is a different sample
    assert not np.array_equal(sample(prob, 8, True, seed=1), sample(prob, 8, True, seed=2))
    assert convergence_sizes(256) == [8, 16, 32, 64, 128, 256]


def test_sample_is_seeded_and_csv_round_trips_exactly(tmp_path):
    prob = {"num_vars": 2, "names": ["material.phi_bed_deg", "release.aspect_ratio"],
            "bounds": [[24, 32], [0.1, 0.4]]}
    X = sample(prob, 16, True, seed=5)
    assert np.array_equal(X, sample(prob, 16, True, seed=5))
    assert np.all((X[:, 0] >= 24) & (X[:, 0] <= 32))
    write_csv(tmp_path / "s.csv", prob, X)
    names, X2 = read_csv(tmp_path / "s.csv")
    assert names == prob["names"] and np.array_equal(X, X2)
    with pytest.raises(ValueError, match="power of two"):
        sample(prob, 12, True, seed=5)


def test_analysis_refuses_nan_and_seed_zero():
    X = sample(ISHIGAMI, 64, True, seed=3)
    Y = ishigami(X)
    Y[5] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        sobol_indices(ISHIGAMI, Y, N=64, second_order=True, seed=3)
    with pytest.raises(ValueError, match="seed"):
        sobol_indices(ISHIGAMI, ishigami(X), N=64, second_order=True, seed=0)
    with pytest.raises(ValueError, match="rows"):
        sobol_indices(ISHIGAMI, ishigami(X)[:-1], N=64, second_order=True, seed=3)


def test_constant_output_has_undefined_indices():
    r = sobol_indices(ISHIGAMI, np.full(64 * 8, 20.0), N=64, second_order=True, seed=3)
    assert r["constant"] and np.all(np.isnan(r["S1"])) and np.all(np.isnan(r["ST"]))


def _fake_store(tmp_path, status=None, reached=None, N=16):
    """A finished 'study' of the Ishigami function in a real study store."""
    X = sample(ISHIGAMI, N, True, seed=4)
    path = tmp_path / "study.zarr"
    n = X.shape[0]
    S.create(path, X=X, problem=ISHIGAMI, N=N, seed=4, second_order=True, scene_yaml="",
             gauges=[1.0, 2.0], gauge_time=[0.0], t_end=10.0, chunk=32,
             outputs=["arrival_time", "peak_depth"], model="ishigami")
    y = ishigami(X)
    res = {"arrival_time": np.stack([y, np.minimum(y + 5, 10.0)], 1),
           "peak_depth": np.stack([y, 2 * y], 1),
           "reached": np.ones((n, 2), bool) if reached is None else reached,
           "gauge_depth": np.zeros((n, 2, 1), np.float32), "wall_time": np.full(n, 0.01),
           "steps": np.ones(n, np.int64), "runout": np.zeros(n),
           "status": ["ok"] * n if status is None else status}
    w = S.Writer(path)
    for a, b in S.chunk_bounds(n, 32):
        w.write(a, b, {k: v[a:b] for k, v in res.items()})
    return path, X


def test_store_analysis_and_censoring(tmp_path):
    n = 16 * 8
    reached = np.ones((n, 2), bool)
    reached[::7, 1] = False
    path, X = _fake_store(tmp_path, reached=reached)
    ds = S.open_zarr(path).load()
    res = analyze_dataset(ds, num_resamples=50)
    assert res["S1"].dims == ("output", "gauge", "parameter")
    assert res["S2"].dims == ("output", "gauge", "parameter", "parameter_2")
    assert res.sizes == {"output": 2, "gauge": 2, "parameter": 3, "parameter_2": 3,
                         "n_base": 2}
    assert list(res["censored"].values) == [0, int((~reached[:, 1]).sum())]
    direct = sobol_indices(ISHIGAMI, ishigami(X), N=16, second_order=True, seed=4,
                           num_resamples=50)
    assert np.array_equal(res["S1"].values[1, 0], direct["S1"])  # same path, same numbers
    for v in ("S1", "S1_conf", "ST", "ST_conf"):
        assert np.all(np.isfinite(res[v].values))
        assert res[v].attrs["units"] == "1"


def test_failed_samples_stop_the_analysis_naming_them(tmp_path):
    n = 16 * 8
    status = ["ok"] * n
    status[3] = "failed: SimulationError: the solution became non-finite at t = 1 s"
    status[70] = "failed: InputError: x"
    path, _ = _fake_store(tmp_path, status=status)
    ds = S.open_zarr(path).load()
    with pytest.raises(StudyIncomplete) as e:
        analyze_dataset(ds, store_path="results/s/study.zarr")
    msg = str(e.value)
    assert "2 of 128 samples failed" in msg and "samples 3, 70" in msg
    assert "debrisflow rerun results/s/study.zarr 3" in msg and "non-finite" in msg
    assert e.value.exit_code == 3


def test_failed_samples_stop_the_analyze_step(tmp_path, capsys):
    """Rule analyze's command: failed samples stop it (exit 3, the samples and the rerun
    named, no traceback), with no indices written."""
    n = 16 * 8
    status = ["ok"] * n
    status[5] = "failed: SimulationError: the solution became non-finite at t = 2 s"
    path, _ = _fake_store(tmp_path, status=status)
    assert analyze(["--study", str(path), "--out", str(tmp_path / "sobol.zarr")]) == 3
    err = capsys.readouterr().err
    assert "1 of 128 samples failed" in err and f"debrisflow rerun {path} 5" in err, err
    assert "Traceback" not in err
    assert not (tmp_path / "sobol.zarr").exists()


def test_pending_samples_stop_the_analysis(tmp_path):
    X = sample(ISHIGAMI, 8, True, seed=4)
    S.create(tmp_path / "p.zarr", X=X, problem=ISHIGAMI, N=8, seed=4, second_order=True,
             scene_yaml="", gauges=[1.0], gauge_time=[0.0], t_end=1.0, chunk=16,
             outputs=["peak_depth"], model="ishigami")
    with pytest.raises(StudyIncomplete, match="never run"):
        check_complete(S.open_zarr(tmp_path / "p.zarr"))


def test_misaligned_region_write_is_refused(tmp_path):
    path, X = _fake_store(tmp_path)
    res = run_chunk("ishigami", "", ISHIGAMI["names"], X[10:42])
    w = S.Writer(path)
    with pytest.raises(AssertionError, match="aligned"):
        w.write(10, 42, res)
    with pytest.raises(AssertionError, match="aligned"):
        w.write(0, 16, run_chunk("ishigami", "", ISHIGAMI["names"], X[:16]))
