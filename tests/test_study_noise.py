"""The numerical noise of a study: the share estimator, the noise set,
failed and censored noise runs, the runs outside physical bounds, and what the report says.
No dask and no clock here: the end-to-end path is in tests/test_study_snakemake.py."""

import json
import re

import numpy as np
import pytest

from solver.bounds import earliest_arrival
from solver.study import noise as N
from solver.study import store as S
from solver.study.analyze import NoiseMismatch, analyze_dataset, analyze_store
from solver.study.evaluate import gauge_layout, run_chunk, scene_for
from solver.study.report import (
    bounds_section,
    build_report,
    dominant_sentences,
    estimator_note,
    noise_section,
)
from solver.study.sample import sample
from solver.study.testing import prepared, tiny_config

pytestmark = pytest.mark.slow

BOUNDS = [[24.0, 32.0], [0.0, 0.3], [0.1, 0.4]]


def _box(M, seed=1):
    rng = np.random.default_rng(seed)
    lo, hi = np.array(BOUNDS).T
    return lo + (hi - lo) * rng.random((M, 3))


def smooth(X):
    return np.sin(X[:, 0] / 8.0) + X[:, 1] ** 2 + np.exp(X[:, 2])


# ------------------------------------------------------------------------- the estimator

def test_a_smooth_function_has_no_numerical_share():
    X = _box(256)
    Xp, sign = N.perturb(X, BOUNDS, 1e-9, seed=3)
    study = smooth(_box(4096, seed=2))
    share = N.noise_share(smooth(X), smooth(Xp), study)
    assert 0.0 <= share < 1e-14
    lo, hi = N.noise_share_interval(smooth(X), smooth(Xp), study, seed=3)
    assert hi < 1e-14


@pytest.mark.parametrize("sigma", [0.02, 0.1])
def test_known_additive_noise_gives_its_share_within_sampling_error(sigma):
    rng = np.random.default_rng(11)
    M = 400
    X = _box(M)
    Xp, _ = N.perturb(X, BOUNDS, 1e-9, seed=5)
    Xs = _box(8192, seed=4)
    study = smooth(Xs) + sigma * rng.standard_normal(len(Xs))
    base = smooth(X) + sigma * rng.standard_normal(M)
    pert = smooth(Xp) + sigma * rng.standard_normal(M)
    truth = sigma ** 2 / np.var(study)
    share = N.noise_share(base, pert, study)
    se = truth * np.sqrt(2.0 / (M - 1))  # the sampling error of a Gaussian variance
    assert abs(share - truth) < 3 * se, (share, truth, se)
    lo, hi = N.noise_share_interval(base, pert, study, num_resamples=400, seed=5)
    assert lo < truth < hi
    assert lo < share < hi


def test_share_is_nan_without_pairs_or_variance():
    assert np.isnan(N.noise_share([1.0], [1.0], [0.0, 1.0]))
    assert np.isnan(N.noise_share([1.0, 2.0], [1.0, 2.0], [3.0, 3.0]))
    # non-finite pairs are left out, not propagated
    assert N.noise_share([1.0, 2.0, np.nan], [1.0, 2.0, 5.0], [0.0, 1.0]) == 0.0


def test_perturbation_is_relative_seeded_and_stays_in_the_box():
    X = _box(64)
    X[0] = [24.0, 0.0, 0.4]  # at the bounds, and an input of exactly 0
    Xp, sign = N.perturb(X, BOUNDS, 1e-9, seed=9)
    Xq, _ = N.perturb(X, BOUNDS, 1e-9, seed=9)
    assert np.array_equal(Xp, Xq)
    assert not np.array_equal(Xp, N.perturb(X, BOUNDS, 1e-9, seed=10)[0])
    lo, hi = np.array(BOUNDS).T
    assert np.all((Xp >= lo) & (Xp <= hi))
    rel = np.abs(Xp[1:] - X[1:]) / np.abs(X[1:])
    assert np.allclose(rel, 1e-9, rtol=1e-6)
    assert Xp[0, 0] > 24.0 and Xp[0, 2] < 0.4  # inward at a bound
    assert np.isclose(Xp[0, 1], 0.3e-9)  # 0 moved by the step times the range
    assert set(np.unique(sign)) == {-1.0, 1.0}


def test_noise_rows_are_the_first_a_rows():
    assert list(N.noise_rows(8, 5, True, 4)) == [0, 12, 24, 36]
    assert list(N.noise_rows(8, 5, False, 100)) == [7 * i for i in range(8)]  # at most N


# ------------------------------------------------------------ fabricated studies and noise

def _debrisflow_store(path, N_=8):
    spec, X = prepared(tiny_config(N=N_))
    gauges, gtime, t_end = gauge_layout(spec["scene_yaml"])
    S.create(path, X=X, problem=spec["problem"], N=spec["N"], seed=spec["seed"],
             second_order=True, scene_yaml=spec["scene_yaml"], gauges=gauges,
             gauge_time=gtime[:5], t_end=t_end, chunk=spec["chunk"], outputs=spec["outputs"])
    ds = S.open_zarr(path).load()
    n = ds.sizes["sample"]
    ds["status"].values[:] = "ok"
    ds["reached"].values[:] = True
    ds["arrival_time"].values[:] = np.tile([1.0, 4.0, 6.0], (n, 1))
    ds["peak_depth"].values[:] = 0.5
    ds["gauge_depth"].values[:] = 0.1
    return ds, spec, X


def test_out_of_bounds_lists_an_impossible_arrival_with_its_rerun_command(tmp_path):
    ds, spec, X = _debrisflow_store(tmp_path / "study.zarr")
    assert N.out_of_bounds(ds, "results/tiny/study.zarr") == []
    ds["arrival_time"].values[3, 0] = 0.02  # a precursor: ~90 m/s to 2 m
    ds["peak_depth"].values[5, 1] = np.nan
    ds["gauge_depth"].values[7, 2, 1] = -1e-3
    ds["reached"].values[9, 2] = False
    ds["arrival_time"].values[9, 2] = 8.0  # censored: never an arrival to bound
    v = N.out_of_bounds(ds, "results/tiny/study.zarr")
    assert [(d["sample"], d["gauge"], d["what"]) for d in v] == [
        (3, 2.0, "arrival_time"), (5, 33.0, "peak_depth"),
        (7, 67.0, "gauge_depth (hydrograph minimum)")]
    a = v[0]
    assert a["value"] == 0.02 and a["command"] == "debrisflow rerun results/tiny/study.zarr 3"
    t_min = earliest_arrival(scene_for(spec["scene_yaml"], spec["problem"]["names"], X[3]), 2.0)
    assert 0.1 < t_min < 1.0 and f"{t_min:.4g}" in a["bound"]
    page = bounds_section(v, "results/tiny/study.zarr")
    assert "debrisflow rerun results/tiny/study.zarr 3" in page and "0.02" in page
    # in pieces (as the report checks it, one per process), the same list in the same order
    # (compared by repr: a NaN value is not equal to itself)
    for k in (2, 3, 7):
        parts = np.array_split(np.arange(ds.sizes["sample"]), k)
        assert repr([d for p in parts for d in N.out_of_bounds(ds, "results/tiny/study.zarr",
                                                               p)]) == repr(v)
    assert N.out_of_bounds(ds, "results/tiny/study.zarr", [4, 6, 8]) == []
    assert [d["sample"] for d in N.out_of_bounds(ds, "results/tiny/study.zarr", [7])] == [7]


def _noise_from(sds, rows, base, pert, status=None, reached_p=None, minus=None):
    """A noise dataset from given base and perturbed outputs (dicts of (M, G) arrays)."""
    M = len(rows)
    names = S.load_problem(sds)["names"]
    Xb = np.stack([sds[n].values[rows] for n in names], axis=1)
    G = sds.sizes["gauge"]

    def res(v, st, reached):
        return {"arrival_time": v["arrival_time"], "peak_depth": v["peak_depth"],
                "reached": np.ones((M, G), bool) if reached is None else reached,
                "wall_time": np.full(M, 0.01), "status": st or ["ok"] * M}

    return N.noise_dataset(sds, np.asarray(rows), Xb, Xb * (1 + 1e-9), np.ones_like(Xb),
                           res(base, None, None), res(pert, status, reached_p),
                           relative_step=1e-9, seed=7, wall=1.5, workers=2,
                           Xm=None if minus is None else Xb * (1 - 1e-9),
                           rm=None if minus is None else res(minus, None, None))


def test_failed_and_censored_noise_runs_are_recorded_not_dropped(tmp_path):
    sds, _, _ = _debrisflow_store(tmp_path / "study.zarr")
    rng = np.random.default_rng(1)
    sds["arrival_time"].values[:] += rng.random(sds["arrival_time"].shape)
    rows = N.noise_rows(8, 5, True, 8)
    base = {o: sds[o].values[rows].copy() for o in ("arrival_time", "peak_depth")}
    pert = {o: v.copy() for o, v in base.items()}
    status = ["ok"] * 8
    status[2] = "failed: SimulationError: negative depth at t = 1.2 s"
    pert["arrival_time"][2] = np.nan
    reached = np.ones((8, 3), bool)
    reached[4, 2] = False  # one run of pair 4 never reached 67 m: censored at t_end
    pert["arrival_time"][4, 2] = 8.0
    nds = _noise_from(sds, rows, base, pert, status, reached)
    r = N.shares(nds, sds, ["arrival_time", "peak_depth"])
    assert int(r["noise_failed"]) == 1
    assert r["noise_pairs_used"].tolist() == [[7, 7, 7], [7, 7, 7]]
    assert r["noise_censored"].tolist() == [0, 0, 1]
    assert r["noise_censored_mixed"].tolist() == [0, 0, 1]
    assert r["noise_share"][0, 2] > 0 and r["noise_share"][0, 0] == 0.0
    # written and read back with its checksums; the failed run is listed in the report
    N.write_store(nds, tmp_path / "noise.zarr")
    back = S.open_zarr(tmp_path / "noise.zarr").load()
    assert list(N._status(back, "perturbed_status")) == status
    sob = analyze_dataset(sds, num_resamples=20, noise=back)
    assert int(sob["noise_failed"].values) == 1 and sob.attrs["noise_samples"] == 8
    page = noise_section(sob, back)
    assert "1 of 8 noise pairs had a failed run" in page
    assert "SimulationError: negative depth" in page and "1 at 67 m" in page


def test_noise_of_another_study_is_refused(tmp_path):
    sds, _, _ = _debrisflow_store(tmp_path / "study.zarr")
    rows = N.noise_rows(8, 5, True, 4)
    base = {o: sds[o].values[rows] for o in ("arrival_time", "peak_depth")}
    nds = _noise_from(sds, rows, base, base)
    nds.attrs["study_fingerprint"] = "another"
    with pytest.raises(NoiseMismatch, match="another study"):
        analyze_dataset(sds, num_resamples=20, noise=nds)


def test_noise_runs_already_stored_for_the_study_are_not_rerun(tmp_path):
    """Rule noise runs after the study; a noise store of this study with these settings
    is kept (as a finished chunk is), anything else is redone."""
    sds, _, _ = _debrisflow_store(tmp_path / "study.zarr")
    sds.attrs["fingerprint"] = "this-study"
    rows = N.noise_rows(8, 5, True, 4)
    base = {o: sds[o].values[rows] for o in ("arrival_time", "peak_depth")}
    nds = _noise_from(sds, rows, base, base)
    nds.attrs["study_fingerprint"] = "this-study"
    path = tmp_path / "noise.zarr"
    same = dict(samples=4, relative_step=1e-9, method="pair", seed=7)
    assert N.stale_reason(path, sds, **same) == "none yet"
    N.write_store(nds, path)
    assert N.stale_reason(path, sds, **same) is None
    for change, what in ((dict(samples=3), "M"), (dict(relative_step=1e-3), "relative_step"),
                         (dict(method="second_difference"), "method"), (dict(seed=8), "seed")):
        assert N.stale_reason(path, sds, **{**same, **change}).startswith(f"its {what} "), what
    sds.attrs["fingerprint"] = "another-study"  # re-sampled, or the solver changed
    assert N.stale_reason(path, sds, **same).startswith("its study_fingerprint ")
    sds.attrs["fingerprint"] = "this-study"
    chunk = next(p for p in (path / "base_arrival_time" / "c").rglob("*") if p.is_file())
    b = bytearray(chunk.read_bytes())
    b[len(b) // 2] ^= 0x01  # a flipped bit: read back through its CRC32C, so redone
    chunk.write_bytes(bytes(b))
    assert N.stale_reason(path, sds, **same).startswith("unreadable (")


def _ishigami_study(path, N_=16):
    """A complete Ishigami study store (no solver, no dask)."""
    spec, X = prepared(tiny_config(N=N_, chunk=16))
    prob = {"num_vars": 5, "names": spec["problem"]["names"],
            "bounds": [[-np.pi, np.pi]] * 5}
    X = sample(prob, N_, True, 3)
    S.create(path, X=X, problem=prob, N=N_, seed=3, second_order=True, scene_yaml="",
             gauges=[0.0], gauge_time=[0.0], t_end=float("nan"), chunk=16,
             outputs=["arrival_time", "peak_depth"], model="ishigami",
             extra_attrs={"sessions": "[]"})
    w = S.Writer(path)
    for a, b in S.chunk_bounds(X.shape[0], 16):
        w.write(a, b, run_chunk("ishigami", "", prob["names"], X[a:b]))
    return S.open_verified(path).load()


def test_report_shows_the_share_and_warns_above_one_percent(tmp_path):
    sds = _ishigami_study(tmp_path / "study.zarr")
    rows = N.noise_rows(16, 5, True, 16)
    rng = np.random.default_rng(2)
    base = {o: sds[o].values[rows] for o in ("arrival_time", "peak_depth")}
    sd = np.sqrt(0.05 * np.var(sds["arrival_time"].values))  # 5% of the variance
    pert = {"arrival_time": base["arrival_time"] + sd * np.sqrt(2) * rng.standard_normal(
        (16, 1)), "peak_depth": base["peak_depth"].copy()}
    N.write_store(_noise_from(sds, rows, base, pert), tmp_path / "noise.zarr")
    sob = analyze_store(tmp_path / "study.zarr", tmp_path / "sobol.zarr", num_resamples=20,
                        noise_path=tmp_path / "noise.zarr")
    sh = sob["noise_share"].values
    assert sh.shape == (2, 1) and sh[0, 0] > 0.01 and sh[1, 0] == 0.0
    assert sob["noise_share"].attrs["units"] == "1"
    # sobol.zarr says where it came from
    assert json.loads(sob.attrs["versions"])["SALib"] and sob.attrs["code_hash"]
    assert sob.attrs["Conventions"].startswith("CF-") and sob.attrs["history"]
    assert "numerical share" in sob["noise_share"].attrs["long_name"]
    out = build_report(tmp_path / "study.zarr", tmp_path / "sobol.zarr",
                       tmp_path / "report.html", base=False,
                       noise_path=tmp_path / "noise.zarr")
    page = out.read_text()
    assert "Numerical noise" in page and "numerical share of variance" in page
    assert "<b>Warning:</b>" in page and "of the variance of the arrival time at 0 m is " \
        "numerical noise" in page
    assert page.count("WARNING: above 1%") == 5  # the index table, beside each parameter
    assert "0%" in page  # the peak depth: not a bit of noise
    assert "Every run is within physical bounds" in page
    assert "16 extra runs" not in page and "32 extra runs, 1.5 s wall" in page


def test_one_sentence_per_output_names_the_dominant_inputs(tmp_path):
    sds = _ishigami_study(tmp_path / "study.zarr", N_=64)
    sob = analyze_dataset(sds, num_resamples=50)
    s = dominant_sentences(sob)
    assert len(s) == 2 and all(t.endswith(".") and not re.search(r"\.\s", t) for t in s)
    # Ishigami: x2 (ST 0.44) and x1 (0.56) dominate, x3 (0.24) too; x4, x5 play no part
    p = list(map(str, sob["parameter"].values))
    for t in s:
        assert t.startswith(("The arrival time is dominated at 0 m by",
                             "The peak depth is dominated at 0 m by"))
        assert p[0] in t and p[1] in t and p[3] not in t and p[4] not in t
        assert "ST 0." in t and "±" in t
    note = estimator_note(sob)
    assert "estimator noise" in note and "read the intervals" in note
    assert "S1 &le; ST" in note


# -------------------------------------------------------- the second-difference stencil

def test_second_difference_cancels_the_smooth_change_of_a_larger_step():
    X = _box(256)
    Xp, Xm, sign = N.stencil(X, BOUNDS, 5e-3, seed=3)
    lo, hi = np.array(BOUNDS).T
    assert np.all((Xp >= lo) & (Xp <= hi) & (Xm >= lo) & (Xm <= hi))
    assert np.allclose(Xp - X, X - Xm)  # symmetric about the study sample
    assert np.array_equal(sign, N.perturb(X, BOUNDS, 5e-3, seed=3)[1])
    study = smooth(_box(4096, seed=2))
    pair = N.noise_share(smooth(X), smooth(Xp), study)
    second = N.noise_share(smooth(X), smooth(Xp), study, minus=smooth(Xm))
    assert pair > 1e-6  # a step of 5e-3 is seen by the pair as "noise" ...
    assert second < 1e-3 * pair  # ... and cancelled by the second difference
    # at a bound the step is shortened, never out of the box
    Xb = np.array([[24.0, 0.15, 0.4]])
    p, m, _ = N.stencil(Xb, BOUNDS, 5e-3, seed=1)
    assert np.all(p[0, [0, 2]] == Xb[0, [0, 2]]) and np.all(m[0, [0, 2]] == Xb[0, [0, 2]])


def test_second_difference_gives_a_known_noise_share():
    rng = np.random.default_rng(12)
    M, sigma = 400, 0.05
    X = _box(M)
    Xp, Xm, _ = N.stencil(X, BOUNDS, 5e-3, seed=5)
    Xs = _box(8192, seed=4)
    study = smooth(Xs) + sigma * rng.standard_normal(len(Xs))
    runs = [smooth(x) + sigma * rng.standard_normal(M) for x in (X, Xp, Xm)]
    truth = sigma ** 2 / np.var(study)
    share = N.noise_share(*runs[:2], study, minus=runs[2])
    assert abs(share - truth) < 3 * truth * np.sqrt(2.0 / (M - 1)), (share, truth)
    lo, hi = N.noise_share_interval(*runs[:2], study, minus=runs[2], seed=5)
    assert lo < truth < hi


def test_a_second_difference_noise_store_is_analysed_with_its_third_run(tmp_path):
    sds, _, _ = _debrisflow_store(tmp_path / "study.zarr")
    sds["peak_depth"].values[:] += np.random.default_rng(3).random(sds["peak_depth"].shape)
    rows = N.noise_rows(8, 5, True, 8)
    base = {o: sds[o].values[rows].copy() for o in ("arrival_time", "peak_depth")}
    pert = {o: v + 0.1 * np.arange(8)[:, None] for o, v in base.items()}  # linear: cancelled
    minus = {o: v - 0.1 * np.arange(8)[:, None] for o, v in base.items()}
    minus["peak_depth"][3, 1] += 0.3  # one noisy run
    nds = _noise_from(sds, rows, base, pert, minus=minus)
    assert nds.attrs["method"] == "second_difference" and nds.attrs["runs"] == 24
    N.write_store(nds, tmp_path / "noise.zarr")
    sob = analyze_dataset(sds, num_resamples=20, noise=S.open_zarr(tmp_path / "noise.zarr"))
    sh = sob["noise_share"].values
    assert np.all(np.isnan(sh[0]))  # the arrival is the same in every run: no variance
    assert np.allclose(sh[1, [0, 2]], 0.0, atol=1e-20)
    d = np.zeros(8)
    d[3] = 0.3
    assert np.isclose(sh[1, 1], np.var(d, ddof=1) / 6 / np.var(sds["peak_depth"].values[:, 1]))
