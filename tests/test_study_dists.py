"""Distributions of study parameters: uniform (the default, today's
samples bit for bit), log-uniform, normal truncated to its bounds, triangular.

The marginals are checked on the points of the scrambled Sobol sequence (the A and B
rows of the Saltelli matrix: N = 4096 gives 8192 points) against scipy's CDF of the
distribution the config names, with the 95% Kolmogorov-Smirnov critical value of
independent draws, 1.36 / sqrt(n): a low-discrepancy sequence lands far inside it, and
each test also shows that the wrong distribution (the uniform of the same bounds) is
refused by the same criterion, so it can fail.
"""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from SALib.sample import sobol
from scipy import stats

from solver.errors import InputError
from solver.study import config as C
from solver.study import store as S
from solver.study.analyze import sobol_indices
from solver.study.noise import perturb, stencil
from solver.study.report import parameter_table
from solver.study.sample import sample, study_spec
from solver.study.testing import DEFAULT_PARAMETERS, prepared, tiny_config

ROOT = Path(__file__).resolve().parents[1]
SNAKEMAKE = str(Path(sys.executable).parent / "snakemake")
K = "material.phi_bed_deg"
N_MARGINAL = 4096


def checked(cfg):
    cfg = C.validate_config(cfg)
    C.check_study(cfg)
    return cfg


def with_param(value, key=K, parameters=None):
    cfg = tiny_config(parameters=parameters)
    cfg["study"]["parameters"][key] = value
    return cfg


def points(prob, N=N_MARGINAL, seed=11):
    """The A and B rows of the Saltelli matrix: 2 N points of the Sobol sequence."""
    X = sample(prob, N, True, seed)
    per = 2 * prob["num_vars"] + 2
    return np.concatenate([X[0::per], X[per - 1::per]])


def ks_bound(n):
    return 1.36 / math.sqrt(n)


# -- uniform: today's samples ------------------------------------------------------------

def test_uniform_default_is_todays_problem_and_matrix():
    """[low, high] and {dist: uniform, low, high} give the problem and the matrix SALib
    gave before distributions existed (its plain `bounds`, no `dists`), bit for bit."""
    cfg = C.load_config()  # the default study: five uniform parameters
    prob = C.problem(cfg)
    assert set(prob) == {"num_vars", "names", "bounds"}
    plain = {"num_vars": 5, "names": list(cfg["study"]["parameters"]),
             "bounds": [[24.0, 32.0], [36.0, 44.0], [0.0, 0.3], [0.5, 0.95], [0.1, 0.4]]}
    assert prob == plain
    N, seed = 64, cfg["study"]["seed"]
    today = sobol.sample(dict(plain), N, calc_second_order=True, scramble=True, seed=seed)
    X = sample(prob, N, True, seed)
    assert X.tobytes() == today.tobytes()
    # the mapping form of the same uniform bounds: the same problem, the same matrix
    mapped = C.load_config(overrides={"study": {"parameters": {
        k: {"dist": "uniform", "low": lo, "high": hi}
        for k, (lo, hi) in DEFAULT_PARAMETERS.items()}}})
    assert C.problem(mapped) == plain
    assert sample(C.problem(mapped), N, True, seed).tobytes() == today.tobytes()
    # and study.json's problem, as the sample step writes it, is today's too
    spec = study_spec(mapped)
    sample(spec["problem"], N, True, seed)
    assert spec["problem"] == dict(plain, sample_scaled=True)


def test_a_uniform_column_is_the_same_whatever_the_others_are():
    """Distributions map each column alone: a uniform parameter's samples in a study with
    non-uniform ones are the all-uniform study's numbers, bit for bit."""
    base = prepared(tiny_config())[1]
    mixed = prepared(with_param({"dist": "normal", "mean": 28.0, "sd": 1.5,
                                 "low": 24.0, "high": 32.0}))[1]
    assert mixed[:, 1:].tobytes() == base[:, 1:].tobytes()
    assert not np.array_equal(mixed[:, 0], base[:, 0])


# -- the marginals ---------------------------------------------------------------------

def _problem(dist):
    return C.problem(checked(with_param(dist)))


def test_log_uniform_marginal():
    # four decades, as a hydraulic diffusivity's range would be (no scene key takes such
    # a range yet: a later pore-pressure effect may add one), so the problem directly
    d = {"dist": "log_uniform", "low": 1e-6, "high": 1e-2}
    prob = {"num_vars": 2, "names": ["a", "b"], "bounds": [[1e-6, 1e-2], [0.0, 1.0]],
            "distributions": [d, {"dist": "uniform", "low": 0.0, "high": 1.0}]}
    x = points(prob)[:, 0]
    assert np.all((x >= 1e-6) & (x <= 1e-2))
    u = (np.log10(x) + 6) / 4  # log of the samples, uniform in [0, 1]
    ks = stats.kstest(u, "uniform").statistic
    assert ks < ks_bound(x.size) / 10, ks  # far inside: quasi-random points
    # each decade holds a quarter of the samples; a uniform of the same bounds would put
    # 90% into the top decade
    counts = np.histogram(np.log10(x), bins=[-6, -5, -4, -3, -2])[0] / x.size
    np.testing.assert_allclose(counts, 0.25, atol=0.005)
    wrong = stats.kstest((x - 1e-6) / (1e-2 - 1e-6), "uniform").statistic
    assert wrong > ks_bound(x.size), wrong


def test_normal_is_truncated_to_its_bounds_with_the_right_mean_and_sd():
    # asymmetric truncation: the truncated mean and sd differ from the normal's own
    d = {"dist": "normal", "mean": 28.0, "sd": 3.0, "low": 24.0, "high": 30.0}
    x = points(_problem(d))[:, 0]
    n = x.size
    assert np.all((x >= 24.0) & (x <= 30.0))
    a, b = (24.0 - 28.0) / 3.0, (30.0 - 28.0) / 3.0
    exact = stats.truncnorm(a, b, loc=28.0, scale=3.0)
    # to sampling error at n = 8192 (three standard errors of independent draws)
    se_mean = exact.std() / math.sqrt(n)
    kurtosis = float(exact.stats(moments="k"))  # excess: var(s) = (k + 2) var / (4 n)
    se_sd = exact.std() * math.sqrt((kurtosis + 2) / (4 * n))
    assert abs(x.mean() - exact.mean()) < 3 * se_mean, (x.mean(), exact.mean())
    assert abs(x.std() - exact.std()) < 3 * se_sd, (x.std(), exact.std())
    # the untruncated normal's mean and sd would be many standard errors away
    assert abs(exact.mean() - 28.0) > 30 * se_mean and abs(exact.std() - 3.0) > 30 * se_sd
    assert stats.kstest(x, exact.cdf).statistic < ks_bound(n) / 10
    assert stats.kstest(x, stats.uniform(24.0, 6.0).cdf).statistic > ks_bound(n)


def test_triangular_marginal():
    d = {"dist": "triangular", "low": 24.0, "mode": 26.0, "high": 32.0}
    x = points(_problem(d))[:, 0]
    n = x.size
    assert np.all((x >= 24.0) & (x <= 32.0))
    exact = stats.triang((26.0 - 24.0) / 8.0, loc=24.0, scale=8.0)
    assert abs(x.mean() - (24.0 + 26.0 + 32.0) / 3) < 3 * exact.std() / math.sqrt(n)
    assert stats.kstest(x, exact.cdf).statistic < ks_bound(n) / 10
    assert stats.kstest(x, stats.uniform(24.0, 8.0).cdf).statistic > ks_bound(n)
    # mode at low: the density falls from low to high
    d0 = dict(d, mode=24.0)
    x0 = points(_problem(d0))[:, 0]
    assert stats.kstest(x0, stats.triang(0.0, loc=24.0, scale=8.0).cdf).statistic \
        < ks_bound(n) / 10


def test_each_column_is_its_distributions_inverse_cdf_of_the_unit_sample():
    """SALib's parameterisation (triang's c, truncnorm's order of arguments) checked
    against scipy's own inverse CDFs of the same unit-cube points."""
    params = {"material.phi_bed_deg": {"dist": "normal", "mean": 27.0, "sd": 2.0,
                                       "low": 24.0, "high": 32.0},
              "material.phi_int_deg": {"dist": "triangular", "low": 36.0, "mode": 41.0,
                                       "high": 44.0},
              "release.volume": {"dist": "log_uniform", "low": 2.0, "high": 40.0},
              "pore_pressure.body": [0.5, 0.95]}
    prob = C.problem(checked(tiny_config(parameters=params)))
    assert prob["bounds"] == [[24.0, 32.0], [36.0, 44.0], [2.0, 40.0], [0.5, 0.95]]
    assert [d["dist"] for d in prob["distributions"]] == ["normal", "triangular",
                                                          "log_uniform", "uniform"]
    sp = C.salib_problem(prob)
    assert sp["dists"] == ["truncnorm", "triang", "logunif", "unif"]
    assert sp["bounds"] == [[24.0, 32.0, 27.0, 2.0], [36.0, 44.0, 5.0 / 8.0], [2.0, 40.0],
                            [0.5, 0.95]]
    unit = {"num_vars": 4, "names": list("abcd"), "bounds": [[0.0, 1.0]] * 4}
    U = sample(unit, 64, True, 5)
    X = sample(prob, 64, True, 5)
    ppf = [stats.truncnorm(-1.5, 2.5, loc=27.0, scale=2.0).ppf,
           stats.triang(5.0 / 8.0, loc=36.0, scale=8.0).ppf,
           stats.loguniform(2.0, 40.0).ppf, lambda q: 0.5 + 0.45 * q]
    for j, f in enumerate(ppf):
        np.testing.assert_allclose(X[:, j], f(U[:, j]), rtol=1e-12, atol=0)
    assert np.all(X >= np.array(prob["bounds"])[:, 0])
    assert np.all(X <= np.array(prob["bounds"])[:, 1])


def test_sampling_is_seeded_and_deterministic_with_the_prefix_property():
    prob = _problem({"dist": "log_uniform", "low": 24.0, "high": 32.0})
    a, b = sample(prob, 32, True, 3), sample(prob, 32, True, 3)
    assert a.tobytes() == b.tobytes()
    assert not np.array_equal(a, sample(prob, 32, True, 4))
    assert sample(prob, 8, True, 3).tobytes() == a[:8 * 12].tobytes()


def test_sample_refuses_a_value_far_outside_its_bounds():
    """The clip of an inverse CDF's round-off is not a place to hide a wrong sample."""
    prob = _problem({"dist": "normal", "mean": 28.0, "sd": 1.0, "low": 24.0, "high": 32.0})
    sample(prob, 8, True, 1)
    broken = json.loads(json.dumps(prob))
    broken["bounds"][0] = [26.0, 30.0]  # the box no longer that of the distribution
    with pytest.raises(ValueError, match="leaves"):
        sample(broken, 64, True, 1)


# -- the config's refusals ---------------------------------------------------------------

def refusal(cfg) -> str:
    with pytest.raises(InputError) as e:
        checked(cfg)
    msg = str(e.value)
    assert "\n" not in msg and "Traceback" not in msg
    return msg


NORMAL = {"dist": "normal", "mean": 28.0, "sd": 1.5, "low": 24.0, "high": 32.0}
P = f"config study.parameters.{K}"


@pytest.mark.parametrize("value,start,allowed", [
    ({"dist": "beta", "low": 24.0, "high": 32.0}, f"{P}.dist: got 'beta'",
     "one of: uniform, log_uniform, normal, triangular"),
    ({"dist": 3, "low": 24.0, "high": 32.0}, f"{P}.dist: got 3",
     "one of: uniform, log_uniform, normal, triangular"),
    ({"low": 24.0, "high": 32.0}, f"{P}.dist: got nothing", "one of: uniform"),
    ({"dist": "normal", "mean": 28.0, "low": 24.0, "high": 32.0}, f"{P}.sd: got nothing",
     "a number > 0"),
    ({"dist": "triangular", "low": 24.0, "high": 32.0}, f"{P}.mode: got nothing",
     "a number"),
    ({"dist": "log_uniform", "low": 24.0}, f"{P}.high: got nothing", "a number"),
    (dict(NORMAL, mode=30.0), f"{P}.mode: got 30.0",
     "the keys of a normal distribution (truncated to [low, high]): dist, mean, sd, low, high"),
    ({"dist": "uniform", "low": 24.0, "high": 32.0, "sd": 1.0}, f"{P}.sd: got 1.0",
     "the keys of a uniform distribution: dist, low, high"),
    ({"dist": "uniform", "low": 24.0, "high": 32.0, "bounds": [1, 2]},
     f"{P}.bounds: got [1, 2]", "the keys of a uniform distribution"),
    (dict(NORMAL, low=32.0, high=24.0), f"{P}: got ", "low < high (got low 32, high 24)"),
    (dict(NORMAL, low=28.0, high=28.0), f"{P}: got ", "low < high"),
    ({"dist": "uniform", "low": 30.0, "high": 26.0}, f"{P}: got ", "low < high"),
    (dict(NORMAL, sd=0.0), f"{P}.sd: got 0.0", "a number > 0"),
    (dict(NORMAL, sd=-1.5), f"{P}.sd: got -1.5", "a number > 0"),
    (dict(NORMAL, sd=float("nan")), f"{P}.sd: got nan", "a finite number"),
    (dict(NORMAL, sd=float("inf")), f"{P}.sd: got inf", "a finite number"),
    (dict(NORMAL, mean=float("nan")), f"{P}.mean: got nan", "a finite number"),
    (dict(NORMAL, mean=33.0), f"{P}.mean: got 33.0", "a mean within [low, high] = [24, 32]"),
    (dict(NORMAL, mean=23.0), f"{P}.mean: got 23.0", "a mean within [low, high]"),
    ({"dist": "triangular", "low": 24.0, "mode": 23.0, "high": 32.0},
     f"{P}.mode: got 23.0", "low <= mode < high = [24, 32)"),
    ({"dist": "triangular", "low": 24.0, "mode": 33.0, "high": 32.0},
     f"{P}.mode: got 33.0", "low <= mode < high"),
    ({"dist": "triangular", "low": 24.0, "mode": 32.0, "high": 32.0},
     f"{P}.mode: got 32.0", "SALib's triangular takes the peak as a fraction"),
    # wrong types: PyYAML reads 1e3 as a string; true is not a number; nor a list
    (dict(NORMAL, sd="1e3"), f"{P}.sd: got '1e3'", "a number > 0"),
    (dict(NORMAL, mean=True), f"{P}.mean: got True", "a number"),
    (dict(NORMAL, low=[24.0]), f"{P}.low: got [24.0]", "a number"),
    (dict(NORMAL, high=None), f"{P}.high: got None", "a number"),
    ({"dist": "triangular", "low": 24.0, "mode": "26", "high": 32.0},
     f"{P}.mode: got '26'", "a number (the peak of the triangle, low <= mode < high)"),
])
def test_config_errors_name_key_value_and_what_is_allowed(value, start, allowed):
    msg = refusal(with_param(value))
    assert msg.startswith(start), msg
    assert f"allowed: {allowed}" in msg or allowed in msg.split("allowed: ", 1)[1], msg


@pytest.mark.parametrize("low", [0.0, -1e-3])
def test_log_uniform_needs_a_positive_low(low):
    # release.volume: the scene allows 1e-9 m3 and up, so only the distribution refuses 0
    msg = refusal(with_param({"dist": "log_uniform", "low": low, "high": 20.0},
                             key="release.volume"))
    assert msg.startswith(f"config study.parameters.release.volume.low: got {low!r}; "
                          "allowed: a number > 0"), msg
    assert "logarithm" in msg


def test_triangular_below_zero_is_refused_as_salib_would():
    with pytest.raises(InputError) as e:
        C.check_distribution("config study.parameters.x", {"dist": "triangular", "low": -5.0,
                                                          "mode": -3.0, "high": -1.0})
    assert str(e.value).startswith("config study.parameters.x.high: got -1.0; allowed: "
                                   "high >= 0")


def test_a_yaml_1e3_from_the_strict_loader_is_a_number(tmp_path):
    """PyYAML (Snakemake's reading of the default config) reads 1e3 as a string, refused
    above; a --configfile's parameters come from the strict loader, where it is 1000."""
    text = ("study:\n  name: d\n  parameters:\n    release.volume: "
            "{dist: log_uniform, low: 1e0, high: 2e1}\n")
    assert isinstance(yaml.safe_load(text)["study"]["parameters"]["release.volume"]["low"],
                      str)
    f = tmp_path / "c.yaml"
    f.write_text(text)
    got = C.read_yaml(f, "--configfile")["study"]["parameters"]["release.volume"]
    assert got == {"dist": "log_uniform", "low": 1.0, "high": 20.0}


def test_the_box_of_a_distribution_meets_the_scenes_rules():
    """Every distribution is bounded, so every corner of its [low, high] is checked
    against the scene's own rules, as bounds always were."""
    msg = refusal(with_param({"dist": "normal", "mean": 0.9, "sd": 0.05, "low": 0.5,
                              "high": 1.2}, key="pore_pressure.body"))
    assert msg.startswith("config study.parameters.pore_pressure.body") and "[0, 1]" in msg
    msg = refusal(with_param({"dist": "triangular", "low": 24.0, "mode": 30.0,
                              "high": 38.0}))
    assert "overlap" in msg and "phi_int" in msg
    # a normal's box, not its mean +- a few sd, is what must fit: this one fits
    checked(with_param({"dist": "normal", "mean": 31.5, "sd": 5.0, "low": 24.0,
                        "high": 32.0}))


def test_problem_and_study_spec_carry_the_distributions():
    cfg = checked(with_param(NORMAL))
    spec = study_spec(cfg)
    prob = json.loads(json.dumps(spec["problem"]))  # as study.json holds it
    assert prob["bounds"][0] == [24.0, 32.0]
    assert prob["distributions"][0] == {"dist": "normal", "mean": 28.0, "sd": 1.5,
                                        "low": 24.0, "high": 32.0}
    assert prob["distributions"][1] == {"dist": "uniform", "low": 36.0, "high": 44.0}
    # the normalised config keeps the mapping (floats, a fixed key order) for the rules
    assert list(cfg["study"]["parameters"][K]) == ["dist", "mean", "sd", "low", "high"]
    # the matrix from study.json's problem is the one the sample step made
    X = sample(spec["problem"], 8, True, 7)
    assert sample(prob, 8, True, 7).tobytes() == X.tobytes()


def test_the_schema_and_the_code_name_the_same_distributions():
    """The schema says which distributions and keys there are; the code that maps them to
    SALib's must know each (a name added to one and not the other fails here)."""
    node = C.load_schema()["$defs"]["distribution"]
    assert node["properties"]["dist"]["enum"] == list(C.SALIB_DISTS) == list(C.DIST_WORDS)
    assert set(node["properties"]) == set(C.DIST_KEYS)
    thens = {b["if"]["properties"]["dist"]["const"]: b["then"] for b in node["allOf"]}
    assert list(thens) == list(C.SALIB_DISTS)
    for d, then in thens.items():
        assert set(then["required"]) | {"dist"} == set(then["properties"]), d
        assert {"low", "high"} <= set(then["required"]), d  # every distribution is bounded


@pytest.mark.slow
def test_snakemake_refuses_a_bad_distribution_before_any_job(tmp_path):
    cfg = with_param(dict(NORMAL, sd=-1.5))
    cf = tmp_path / "cfg.yaml"
    cf.write_text(yaml.safe_dump(cfg, sort_keys=False))
    r = subprocess.run([SNAKEMAKE, "-n", "-j2", "--snakefile", str(ROOT / "Snakefile"),
                        "--directory", str(tmp_path), "--configfile", str(cf)],
                       capture_output=True, text=True, timeout=120)
    err = r.stdout + r.stderr
    assert r.returncode != 0
    assert f"{P}.sd: got -1.5; allowed: a number > 0" in err, err[-2000:]
    assert "nothing was run" in err and "Traceback" not in err
    assert not (tmp_path / "results").exists()


# -- the noise step, the analysis, the report --------------------------------------------

def test_noise_moves_stay_within_every_distributions_bounds():
    params = {"material.phi_bed_deg": dict(NORMAL, sd=4.0),
              "release.volume": {"dist": "log_uniform", "low": 1e-3, "high": 20.0},
              "pore_pressure.body": {"dist": "triangular", "low": 0.5, "mode": 0.95,
                                     "high": 0.99}}
    spec, X = prepared(tiny_config(N=64, parameters=params))
    b = np.array(spec["problem"]["bounds"])
    for step in (1e-9, 5e-3, 0.05):
        Xp, _ = perturb(X, spec["problem"]["bounds"], step, 7)
        P_, M_, _ = stencil(X, spec["problem"]["bounds"], step, 7)
        for Y in (Xp, P_, M_):
            assert np.all(Y >= b[:, 0]) and np.all(Y <= b[:, 1])
        # relative: a log-uniform input 1e-3 moves by 1e-3 step, not a share of its range
        j = 1
        small = X[:, j] < 1e-2
        assert np.any(small)
        np.testing.assert_allclose(np.abs(Xp[small, j] - X[small, j]),
                                   step * X[small, j], rtol=1e-6)


def test_analysis_of_a_non_uniform_problem_against_exact_indices():
    """Y = sum a_i x_i: S1_i = ST_i = a_i^2 var(x_i) / sum a_j^2 var(x_j), with the
    variances of the distributions. SALib's analyze takes the stored problem as it is."""
    dists = [{"dist": "log_uniform", "low": 1.0, "high": 100.0},
             {"dist": "normal", "mean": 5.0, "sd": 2.0, "low": 0.0, "high": 8.0},
             {"dist": "triangular", "low": 0.0, "mode": 2.0, "high": 10.0}]
    prob = {"num_vars": 3, "names": ["a", "b", "c"],
            "bounds": [[d["low"], d["high"]] for d in dists], "distributions": dists}
    var = np.array([stats.loguniform(1.0, 100.0).var(),
                    stats.truncnorm(-2.5, 1.5, loc=5.0, scale=2.0).var(),
                    stats.triang(0.2, loc=0.0, scale=10.0).var()])
    a = np.array([0.2, 4.0, 3.0])
    exact = a ** 2 * var / np.sum(a ** 2 * var)
    N = 2048
    X = sample(prob, N, True, 3)
    r = sobol_indices(json.loads(json.dumps(prob)), X @ a, N=N, second_order=True, seed=3)
    for k in ("S1", "ST"):
        assert np.all(np.abs(r[k] - exact) <= r[f"{k}_conf"]), (k, r[k], exact)
    # uniform inputs over the same bounds would give other indices, outside the intervals
    var_u = np.array([(d["high"] - d["low"]) ** 2 / 12 for d in dists])
    uniform = a ** 2 * var_u / np.sum(a ** 2 * var_u)
    assert np.any(np.abs(r["ST"] - uniform) > 3 * r["ST_conf"])
    assert np.max(np.abs(r["ST"] - exact)) < 0.1 * np.max(np.abs(uniform - exact))


def test_the_reports_parameter_table_shows_each_distribution_with_units():
    params = {"material.phi_bed_deg": NORMAL,
              "release.volume": {"dist": "log_uniform", "low": 2.0, "high": 20.0},
              "material.phi_int_deg": {"dist": "triangular", "low": 36.0, "mode": 40.0,
                                       "high": 44.0},
              "pore_pressure.body": [0.5, 0.95]}
    page = parameter_table(C.problem(checked(tiny_config(parameters=params))))
    assert ("normal, mean 28 deg, sd 1.5 deg (before truncation), truncated to [low, high]"
            in page)
    assert "log-uniform" in page and "triangular, mode 40 deg" in page
    assert "<td class='l'>uniform</td><td>0.5</td><td>0.95</td><td>1</td>" in page
    assert "m3" in page and "narrower distribution" in page
    # an all-uniform study: the same table, every row uniform, no note
    plain = parameter_table(C.problem(checked(tiny_config())))
    assert plain.count(">uniform<") == 5 and "narrower" not in plain


# -- end to end --------------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.timeout(600)
def test_a_small_study_with_distributions_end_to_end(tmp_path):
    """`snakemake -j2` of a 4-parameter study (N = 8: 80 runs, 12 noise runs), three of
    them non-uniform: the problem in study.json and study.zarr, the samples within their
    bounds, finite indices, the report's table, and a rerun of a sample reproducing it."""
    params = {"material.phi_bed_deg": NORMAL,
              "release.volume": {"dist": "log_uniform", "low": 3.0, "high": 30.0},
              "pore_pressure.body": {"dist": "triangular", "low": 0.5, "mode": 0.9,
                                     "high": 0.95},
              "pore_pressure.head": [0.0, 0.3]}
    cfg = tiny_config(name="dists", N=8, parameters=params,
                      scene_overrides={"numerics.cells": 200, "numerics.t_end": 6.0,
                                       "output.times": [1.0]})
    cf = tmp_path / "cfg.yaml"
    cf.write_text(yaml.safe_dump(cfg, sort_keys=False))
    r = subprocess.run([SNAKEMAKE, "-j2", "--snakefile", str(ROOT / "Snakefile"),
                        "--directory", str(tmp_path), "--configfile", str(cf)],
                       capture_output=True, text=True, timeout=540)
    assert r.returncode == 0, r.stderr[-4000:]
    out = tmp_path / "results" / "dists"
    spec = json.loads((out / "study.json").read_text())
    expected, X = prepared(cfg)
    assert spec["problem"] == json.loads(json.dumps(expected["problem"]))
    assert [d["dist"] for d in spec["problem"]["distributions"]] == [
        "normal", "log_uniform", "triangular", "uniform"]
    ds = S.open_zarr(out / "study.zarr").load()
    assert S.load_problem(ds) == spec["problem"]
    assert ds.sizes["sample"] == 80 and set(S.status_array(ds)) == {"ok"}
    for j, name in enumerate(spec["problem"]["names"]):
        np.testing.assert_array_equal(ds[name].values, X[:, j])
        lo, hi = spec["problem"]["bounds"][j]
        assert np.all((ds[name].values >= lo) & (ds[name].values <= hi))
    sob = S.open_zarr(out / "sobol.zarr").load()
    assert np.all(np.isfinite(sob["ST"].values))
    nz = S.open_zarr(out / "noise.zarr").load()
    assert bool(np.all(nz["base_equal"].values))
    page = (out / "report.html").read_text()
    assert "normal, mean 28 deg, sd 1.5 deg" in page and "log-uniform" in page
    assert "triangular, mode 0.9" in page
    rr = subprocess.run([sys.executable, "-m", "solver", "rerun", str(out / "study.zarr"), "5",
                         "--json"], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert rr.returncode == 0, rr.stderr[-2000:]
    assert json.loads(rr.stdout)["gauges"][0]["peak_depth"] == float(ds["peak_depth"].values[5, 0])
