"""Sobol indices from a Gaussian-process emulator (``study.method: emulator``).

One Gaussian process per output and gauge is fitted to the study's design runs
(scikit-learn's :class:`~sklearn.gaussian_process.GaussianProcessRegressor`: an
anisotropic Matern or squared-exponential covariance times a constant, plus a fitted
white-noise term that takes the solver's numerical noise, hyperparameters by maximum
marginal likelihood with seeded restarts).  Its indices carry two uncertainties, as
Le Gratiet, Cannamela & Iooss (2014), "A Bayesian approach for global sensitivity
analysis of (expensive) computer models with Gaussian process metamodels", SIAM/ASA
J. Uncertainty Quantification 2, 336-363, doi:10.1137/130926869, separate them:

- the **emulator's**: ``paths`` sample paths of the posterior process (the noise-free
  latent function), drawn *jointly* on a Saltelli pick-freeze design of base size
  ``mc_samples`` (the same scrambled Sobol sample and inverse CDFs as the Saltelli
  method, :func:`solver.study.sample.sample`), so each path is one plausible model;
- the **Monte Carlo** part: a bootstrap of that design's base points
  (``study.bootstrap`` resamples), per path.

Per path and resample the indices are Saltelli's (2010) S1 and Jansen's ST, the
estimators ``SALib.analyze.sobol`` uses, and Saltelli's (2002) S2.  The value
reported is the mean over the paths of each path's index on the whole design; the
interval is the ``conf_level`` quantile interval of all path x resample values
(``_low``/``_high``), and ``_conf`` its half-width, as the Saltelli method's
``_conf`` is a half-width.  ``_sd_emulator`` and ``_sd_mc`` say which part
dominates (the spread over paths; the mean bootstrap spread within a path).

What this does not include: the error of the hyperparameters (fixed at their
maximum-likelihood values; a full Bayesian treatment would widen the intervals a
little at small budgets) and a misfit of the covariance family itself (a process
that is smooth where the model has a kink or jump is confidently wrong there).  The
k-fold cross-validation (:func:`cross_validate`: Q2 and RMSE in the output's units)
is what shows the latter; the report warns where Q2 < 0.9.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
from scipy.linalg import solve_triangular
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process import kernels as K
from sklearn.model_selection import KFold

from solver.study import store as S
from solver.study.config import OUTPUTS
from solver.study.progress import each_output_at_each_gauge
from solver.study.sample import sample

#: Q2 below this: the report and the log warn that the emulator does not follow the output
Q2_WARN = 0.9
#: kernels by their config names: (scikit-learn class, its keyword)
KERNELS = {"matern52": ("Matern", {"nu": 2.5}), "matern32": ("Matern", {"nu": 1.5}),
           "rbf": ("RBF", {})}


def unit_inputs(problem: dict, X) -> np.ndarray:
    """The inputs on the unit cube the process is fitted in: (x - low) / (high - low)
    per parameter, and for a log-uniform one the same on log x (the scale it was
    sampled on, where its length scale is one number)."""
    X = np.asarray(X, dtype=float)
    dists = problem.get("distributions") or [{"dist": "uniform"}] * problem["num_vars"]
    Z = np.empty_like(X)
    for j, ((lo, hi), d) in enumerate(zip(problem["bounds"], dists, strict=False)):
        if d["dist"] == "log_uniform":
            Z[:, j] = (np.log(X[:, j]) - np.log(lo)) / (np.log(hi) - np.log(lo))
        else:
            Z[:, j] = (X[:, j] - lo) / (hi - lo)
    return Z


def make_kernel(name: str, D: int):
    """constant x (Matern nu 5/2 | 3/2 | RBF, one length scale per input) + white noise.

    Bounds in unit-cube lengths: 0.01 (a feature a hundredth of the range) to 100 (flat
    along that input); the white-noise level relative to the output's variance (the
    process is fitted to the standardised output) from 1e-10 to 0.1."""
    cls, kw = KERNELS[name]
    shape = getattr(K, cls)(length_scale=np.full(D, 0.5), length_scale_bounds=(1e-2, 1e2), **kw)
    return (K.ConstantKernel(1.0, (1e-3, 1e3)) * shape
            + K.WhiteKernel(1e-4, noise_level_bounds=(1e-10, 1e-1)))


def fit(Z, y, *, kernel="matern52", restarts=3, seed=1, start=None):
    """The fitted GaussianProcessRegressor of ``y`` on unit inputs ``Z``.

    ``start``: a fitted kernel to start the optimiser from (the cross-validation's folds
    start from the whole fit, then optimise again: each fold's hyperparameters are its
    own, so the CV error includes their estimation)."""
    gp = GaussianProcessRegressor(kernel=start if start is not None
                                  else make_kernel(kernel, Z.shape[1]),
                                  normalize_y=True, n_restarts_optimizer=int(restarts),
                                  random_state=int(seed))
    with warnings.catch_warnings():
        # a length scale at its bound of 100 is an input the output does not depend on:
        # the right answer, not a failure
        warnings.simplefilter("ignore", ConvergenceWarning)
        gp.fit(Z, y)
    return gp


def latent_posterior(gp, Zs):
    """Mean (M,) and covariance (M, M) of the noise-free latent process at ``Zs``, in the
    output's units: the fitted kernel without its white-noise term (the solver's noise
    is not part of the function whose indices are wanted)."""
    k_f = gp.kernel_.k1  # constant x covariance; k2 is the white noise
    Ks = k_f(Zs, gp.X_train_)
    mean = Ks @ gp.alpha_
    v = solve_triangular(gp.L_, Ks.T, lower=True, check_finite=False)
    cov = k_f(Zs) - v.T @ v
    s = np.atleast_1d(gp._y_train_std)[0]
    return mean * s + np.atleast_1d(gp._y_train_mean)[0], cov * s * s


def sample_paths(mean, cov, paths: int, rng) -> np.ndarray:
    """``paths`` joint draws (M, paths) of the normal (mean, cov): Cholesky with the
    smallest jitter on the diagonal that makes it succeed (the posterior covariance is
    positive semi-definite, and nearly singular where points lie close)."""
    M = mean.size
    scale = max(float(np.mean(np.diag(cov))), 1e-300)
    for jitter in (1e-12, 1e-10, 1e-8, 1e-6, 1e-4):
        try:
            L = np.linalg.cholesky(cov + np.eye(M) * jitter * scale)
            break
        except np.linalg.LinAlgError:
            continue
    else:  # the eigen-decomposition, clipped at 0: always works, slower
        w, V = np.linalg.eigh(cov)
        L = V * np.sqrt(np.clip(w, 0.0, None))
    return mean[:, None] + L @ rng.standard_normal((M, int(paths)))


def split_saltelli(Y, D: int, second_order: bool):
    """(A, AB, BA, B) of outputs in SALib's Saltelli row order; ``Y`` (rows, ...): each
    base point's rows A, AB_1..AB_D, [BA_1..BA_D,] B (SALib.analyze.sobol's layout)."""
    per = 2 * D + 2 if second_order else D + 2
    Y = Y.reshape((-1, per) + Y.shape[1:])
    A, B = Y[:, 0], Y[:, per - 1]
    AB = Y[:, 1:D + 1]
    BA = Y[:, D + 1:2 * D + 1] if second_order else None
    return A, AB, BA, B


def saltelli_indices(A, AB, BA, B, second_order: bool):
    """S1 (Saltelli 2010), ST (Jansen 1999) and S2 (Saltelli 2002) as SALib computes them,
    vectorised over trailing axes: A, B (N, ...), AB, BA (N, D, ...); the variance that of
    A and B together.  Returns S1, ST (D, ...) and S2 (D, D, ...) (NaN off the upper
    triangle)."""
    var = np.var(np.concatenate([A, B], axis=0), axis=0)
    d = AB - A[:, None]
    S1 = np.mean(B[:, None] * d, axis=0) / var
    ST = 0.5 * np.mean(d * d, axis=0) / var
    D = AB.shape[1]
    S2 = np.full((D, D) + S1.shape[1:], np.nan)
    if second_order:
        AB_B = np.mean(A * B, axis=0)
        for j in range(D):
            for k in range(j + 1, D):
                Vjk = np.mean(BA[:, j] * AB[:, k], axis=0) - AB_B
                S2[j, k] = Vjk / var - S1[j] - S1[k]
    return S1, ST, S2


def path_indices(Ypaths, D: int, second_order: bool, *, bootstrap: int, conf_level: float,
                 rng) -> dict:
    """The indices of posterior paths ``Ypaths`` (design rows, paths) and their interval.

    Value: the mean over paths of each path's index on the whole design.  Interval:
    quantiles of every path x bootstrap-resample value (a resample draws the design's
    base points with replacement, the same draw for every path)."""
    # centred on each path's mean first, as SALib.analyze.sobol standardises Y: the
    # estimators' expectations do not change, but B (AB - A) no longer carries the mean
    # (an arrival of 3 s that varies by 0.3 s made S1's spread ten times its value)
    Yc = Ypaths - np.mean(Ypaths, axis=0)
    A, AB, BA, B = split_saltelli(Yc, D, second_order)
    full = saltelli_indices(A, AB, BA, B, second_order)
    n = A.shape[0]
    boots = {k: [] for k in ("S1", "ST", "S2")}
    for _ in range(int(bootstrap)):
        r = rng.integers(0, n, n)
        got = saltelli_indices(A[r], AB[r], None if BA is None else BA[r], B[r], second_order)
        for k, v in zip(("S1", "ST", "S2"), got, strict=False):
            boots[k].append(v)
    q = (0.5 - conf_level / 2, 0.5 + conf_level / 2)
    out = {}
    for k, v in zip(("S1", "ST", "S2"), full, strict=False):
        allv = np.stack(boots[k], axis=-1)  # (..., paths, bootstrap)
        lo, hi = np.quantile(allv, q, axis=(-2, -1))
        out[k] = np.mean(v, axis=-1)
        out[f"{k}_low"], out[f"{k}_high"] = lo, hi
        out[f"{k}_conf"] = (hi - lo) / 2
        out[f"{k}_sd_emulator"] = np.std(v, axis=-1)
        out[f"{k}_sd_mc"] = np.mean(np.std(allv, axis=-1), axis=-1)
    return out


def cross_validate(Z, y, gp, *, folds: int, seed: int, restarts: int = 0) -> dict:
    """k-fold cross-validation of the emulator of ``y``: Q2 = 1 - sum of squared
    prediction errors / sum of squares about the mean (1: perfect; 0: no better than
    the mean), and the RMSE of the predictions (the output's units), over all folds.

    Each fold is fitted afresh (its hyperparameters optimised from the whole fit's),
    so the error includes their estimation; folds are seeded by ``seed``."""
    pred = np.empty_like(y, dtype=float)
    for train, test in KFold(n_splits=int(folds), shuffle=True,
                             random_state=int(seed)).split(Z):
        g = fit(Z[train], y[train], restarts=restarts, seed=seed, start=gp.kernel_)
        pred[test] = g.predict(Z[test])
    err = y - pred
    ss = float(np.sum((y - np.mean(y)) ** 2))
    return {"Q2": 1.0 - float(np.sum(err ** 2)) / ss if ss > 0 else np.nan,
            "RMSE": float(np.sqrt(np.mean(err ** 2))), "prediction": pred}


def emulator_indices(problem: dict, X, y, *, second_order: bool, settings: dict, seed: int,
                     bootstrap: int, conf_level: float, Xmc=None) -> dict:
    """Fit, validate and analyse one output: S1, ST, S2 with ``_conf``, ``_low``,
    ``_high``, ``_sd_emulator``, ``_sd_mc``, and Q2, RMSE, ``constant``.

    ``settings``: the config's ``study.emulator``; ``Xmc``: the pick-freeze design (made
    here from ``problem``, ``mc_samples`` and ``seed`` if not given)."""
    D = problem["num_vars"]
    y = np.asarray(y, dtype=float)
    if not np.all(np.isfinite(y)):
        raise ValueError(f"{int(np.sum(~np.isfinite(y)))} non-finite outputs: the emulator "
                         "would be fitted to wrong numbers")
    nan1, nan2 = np.full(D, np.nan), np.full((D, D), np.nan)
    if np.ptp(y) == 0.0:
        out = {f"{k}{s}": (nan2 if k == "S2" else nan1).copy() for k in ("S1", "ST", "S2")
               for s in ("", "_conf", "_low", "_high", "_sd_emulator", "_sd_mc")}
        out.update(Q2=np.nan, RMSE=0.0, constant=True)
        return out
    if Xmc is None:
        Xmc = sample(dict(problem), int(settings["mc_samples"]), second_order, seed)
    Z = unit_inputs(problem, X)
    gp = fit(Z, y, kernel=settings["kernel"], restarts=settings["restarts"], seed=seed)
    cv = cross_validate(Z, y, gp, folds=settings["folds"], seed=seed)
    mean, cov = latent_posterior(gp, unit_inputs(problem, Xmc))
    rng = np.random.default_rng(seed)
    Yp = sample_paths(mean, cov, settings["paths"], rng)
    out = path_indices(Yp, D, second_order, bootstrap=bootstrap, conf_level=conf_level,
                       rng=rng)
    out.update(Q2=cv["Q2"], RMSE=cv["RMSE"], constant=False, kernel=str(gp.kernel_))
    return out


def analyze_emulator(ds, settings: dict, *, num_resamples=200, conf_level=0.95, log=None,
                     convergence=True) -> dict:
    """Every output and gauge of an emulator study dataset ``ds`` (finished, checked by
    the caller): the arrays of ``sobol.zarr``, by name, with their dims.

    With a Sobol design (nested) and ``convergence``, the indices are also computed from
    the design's first n = 16, 32, ... runs (each a balanced design of its own: no extra
    run), with ``paths`` // 4 paths and no restarts (the trend, not the final answer)."""
    prob = S.load_problem(ds)
    names = prob["names"]
    D = len(names)
    so = bool(int(ds.attrs["second_order"]))
    seed = int(ds.attrs["seed"])
    outputs = json.loads(ds.attrs["outputs"])
    gauges = ds["gauge"].values
    nout, G = len(outputs), gauges.size
    X = np.stack([ds[n].values for n in names], axis=1).astype(float)
    runs = X.shape[0]
    Xmc = sample(dict(prob), int(settings["mc_samples"]), so, seed)
    keys1 = [f"{k}{s}" for k in ("S1", "ST") for s in ("", "_conf", "_low", "_high",
                                                        "_sd_emulator", "_sd_mc")]
    keys2 = [f"S2{s}" for s in ("", "_conf", "_low", "_high", "_sd_emulator", "_sd_mc")]
    res = {k: np.full((nout, G, D), np.nan) for k in keys1}
    res.update({k: np.full((nout, G, D, D), np.nan) for k in keys2})
    q2, rmse = np.full((nout, G), np.nan), np.full((nout, G), np.nan)
    constant = np.zeros((nout, G), dtype=bool)
    variance = np.zeros((nout, G))
    kernels = {}
    nested = ds.attrs.get("design") == "sobol" and convergence
    sizes = [n for n in (2 ** k for k in range(4, 20)) if 4 * D <= n < runs] + [runs] \
        if nested else []
    sizes = sizes if len(sizes) > 1 else []  # one point is no trend
    conv = {k: np.full((len(sizes), nout, G, D), np.nan)
            for k in ("S1", "S1_conf", "ST", "ST_conf")}
    def describe(out, gauge):
        return (f"emulator of {out} at gauge {gauge:g} m",
                f": fit on {runs} runs, {settings['folds']}-fold CV, {settings['paths']} "
                f"paths x {num_resamples} resamples")

    for o, out, g, y in each_output_at_each_gauge(ds, outputs, log, describe):
        r = emulator_indices(prob, X, y, second_order=so, settings=settings, seed=seed,
                             bootstrap=num_resamples, conf_level=conf_level, Xmc=Xmc)
        for kk in res:
            res[kk][o, g] = r[kk]
        q2[o, g], rmse[o, g], constant[o, g] = r["Q2"], r["RMSE"], r["constant"]
        variance[o, g] = float(np.var(y))
        kernels[f"{out}@{gauges[g]:g}"] = r.get("kernel", "")
        if log and not r["constant"]:
            warn = "  WARNING: Q2 < 0.9" if r["Q2"] < Q2_WARN else ""
            log(f"analyze:   cross-validated Q2 {r['Q2']:.3f}, RMSE {r['RMSE']:.3g} "
                f"{OUTPUTS.get(out, '1')}{warn}")
        small = dict(settings, paths=max(10, int(settings["paths"]) // 4), restarts=0)
        for c, n in enumerate(sizes):
            rc = r if n == runs else emulator_indices(
                prob, X[:n], y[:n], second_order=so, settings=small, seed=seed,
                bootstrap=max(10, num_resamples // 4), conf_level=conf_level, Xmc=Xmc)
            for kk in conv:
                conv[kk][c, o, g] = rc[kk]
    return {"res": res, "Q2": q2, "RMSE": rmse, "constant": constant, "variance": variance,
            "kernels": kernels, "sizes": sizes, "conv": conv}
