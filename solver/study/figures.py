"""The study report's figures (matplotlib, PNG): the Sobol indices with their intervals
per output and gauge, the second-order indices, each output against each parameter, the
hydrograph envelope of all samples at each gauge with the base scene, the convergence of
the indices as N grows (free, from the Sobol prefix property), and the run statistics.
:func:`png` turns one into the ``data:`` URI the page embeds (and writes the file)."""

from __future__ import annotations

import base64
import io
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import yaml

from solver.scene import load_scene
from solver.simulate import run
from solver.study import store as S
from solver.study.config import OUTPUTS, WARN_SHARE

LABELS = {"arrival_time": "arrival time", "peak_depth": "peak depth"}


def pct(x) -> str:
    """A share as a percentage with sensible digits (1.2e-15 -> '1.2e-13%')."""
    if not np.isfinite(x):
        return "n/a"
    p = 100.0 * float(x)
    if p == 0.0:
        return "0%"
    if abs(p) >= 0.1:
        return f"{p:.2f}%"
    return f"{p:.2g}%"


def units_of(name):
    return S.units(name)


def _plt():
    # drawn to files, never to a window (a pyplot with no figure open switches backend)
    matplotlib.use("Agg")
    # no automatic layout engine from a user's matplotlibrc: each figure is laid out once
    # (:func:`_tight`)
    plt.rcParams.update({"font.size": 9, "axes.titlesize": 9, "figure.dpi": 100,
                         "figure.autolayout": False, "figure.constrained_layout.use": False})
    return plt


def _tight(fig):
    """``fig`` laid out once by ``tight_layout``, with no layout engine left on it.

    ``tight_layout`` leaves a placeholder engine behind, and ``savefig`` draws a figure
    that has an engine twice (once to lay it out): without it, once (the 15-panel scatter
    figure saved in 0.73 s instead of 0.98 s)."""
    fig.tight_layout()
    fig.set_layout_engine(None)
    return fig


def _short(name):
    return name.split(".")[-1]


def _coords(sob):
    """The outputs, gauges and parameters of a sobol.zarr, as lists of strings."""
    return tuple(list(map(str, sob[c].values)) for c in ("output", "gauge", "parameter"))


def fig_indices(sob):
    plt = _plt()
    outs, gauges, params = _coords(sob)
    nout, G, D = len(outs), len(gauges), len(params)
    fig, axes = plt.subplots(nout, G, figsize=(3.4 * G, 2.8 * nout), squeeze=False, sharey=True)
    x = np.arange(D)
    for o in range(nout):
        for g in range(G):
            ax = axes[o, g]
            if bool(sob["constant"].values[o, g]):
                ax.text(0.5, 0.5, "constant output:\nindices undefined", ha="center",
                        va="center", transform=ax.transAxes)
            ax.bar(x - 0.18, sob["S1"].values[o, g], 0.36, yerr=sob["S1_conf"].values[o, g],
                   capsize=2, label="S1 (first order)", color="#4477aa")
            ax.bar(x + 0.18, sob["ST"].values[o, g], 0.36, yerr=sob["ST_conf"].values[o, g],
                   capsize=2, label="ST (total)", color="#ee6677")
            ax.axhline(0, color="k", lw=0.5)
            ax.set_xticks(x, [_short(p) for p in params], rotation=30, ha="right")
            title = f"{LABELS.get(outs[o], outs[o])}, gauge {float(gauges[g]):g} m"
            if "noise_share" in sob:
                sh = float(sob["noise_share"].values[o, g])
                title += f"\nnumerical noise {pct(sh)} of variance"
                if sh > WARN_SHARE:
                    ax.set_title(title, color="#aa0000")
                else:
                    ax.set_title(title)
            else:
                ax.set_title(title)
            if g == 0:
                ax.set_ylabel("Sobol index (1)")
    axes[0, 0].legend(loc="upper left", fontsize=7)
    if sob.attrs.get("study_method") == "emulator":
        fig.suptitle(f"Sobol indices of the emulator with {100 * float(sob.attrs['conf_level']):g}%"
                     f" intervals over its posterior paths ({sob.attrs['runs']} runs)")
    else:
        fig.suptitle(f"Sobol indices with {100 * float(sob.attrs['conf_level']):g}% bootstrap "
                     f"intervals (N = {sob.attrs['N']})")
    return _tight(fig)


def fig_s2(sob):
    """S2 per output and gauge: a diverging scale symmetric about 0 and fitted to the
    largest |S2| of the study (a fixed -0.1..0.5 made every cell of a study whose S2 are all
    below 0.07 look alike), with each value and its interval written in its cell."""
    plt = _plt()
    outs, gauges, params = _coords(sob)
    nout, G, D = len(outs), len(gauges), len(params)
    S2 = sob["S2"].values
    finite = np.abs(S2[np.isfinite(S2)])
    vmax = max(float(finite.max()) if finite.size else 0.0, 0.01)
    # inches per matrix cell: room for two lines of 6.5 pt text, and a whole figure narrow
    # enough (10.4 in, 1040 px, for 5 inputs and 3 gauges) that a page 760-1200 px wide
    # shows that text at 7-9 px (at 1.17 in a cell it was 19 in wide: 4 px at 800 px)
    cell = 0.6
    fig = plt.figure(figsize=(cell * D * G + 1.4, cell * D * nout + 0.9))
    # the colour bar in a column of its own, so that tight_layout lays the figure out in
    # one pass (constrained layout, which makes room for a bar taken from the axes, cost
    # 1.0-1.2 s against 0.70-0.77 s)
    grid = fig.add_gridspec(nout, G + 1, width_ratios=[1] * G + [0.06])
    axes = np.array([[fig.add_subplot(grid[o, g]) for g in range(G)] for o in range(nout)])
    for o in range(nout):
        for g in range(G):
            ax = axes[o, g]
            m = S2[o, g]
            c = sob["S2_conf"].values[o, g]
            im = ax.imshow(np.where(np.isfinite(m), m, np.nan), vmin=-vmax, vmax=vmax,
                           cmap="RdBu_r")
            for i in range(D):
                for j in range(D):
                    if np.isfinite(m[i, j]):
                        # dark text on the pale middle of the scale, white on its ends
                        col = "w" if abs(m[i, j]) > 0.6 * vmax else "k"
                        ax.text(j, i, f"{m[i, j]:.3f}\n±{c[i, j]:.3f}", ha="center",
                                va="center", fontsize=6.5, color=col)
            ax.set_xticks(range(D), [_short(p) for p in params], rotation=45, ha="right",
                          fontsize=7)
            ax.set_yticks(range(D), [_short(p) for p in params], fontsize=7)
            ax.set_title(f"S2 {LABELS.get(outs[o], outs[o])}, {float(gauges[g]):g} m",
                         fontsize=8)
    fig.colorbar(im, cax=fig.add_subplot(grid[:, G]),
                 label=f"second-order index (1), scale ±{vmax:.2g}")
    return _tight(fig)


def fig_scatter(ds, output):
    plt = _plt()
    prob = S.load_problem(ds)
    names = prob["names"]
    # a log-uniform input (a diffusivity over decades) on a log axis, as it was sampled
    dists = prob.get("distributions") or [{"dist": "uniform"}] * len(names)
    gauges = ds["gauge"].values
    G, D = gauges.size, len(names)
    Y = ds[output].values
    reached = ds["reached"].values
    u = OUTPUTS.get(output, "1")
    fig, axes = plt.subplots(G, D, figsize=(2.3 * D, 2.0 * G), squeeze=False, sharex="col",
                             sharey="row")  # a column is one parameter: its ticks once
    for g in range(G):
        for j, name in enumerate(names):
            ax = axes[g, j]
            xv = ds[name].values
            # only an arrival is censored where the flow never reached the gauge; a peak
            # depth there is the largest depth that did reach it (below the threshold)
            r = reached[:, g] if output == "arrival_time" else np.ones(len(xv), bool)
            ax.plot(xv[r], Y[r, g], ".", ms=1.5, alpha=0.5, color="#4477aa")
            if np.any(~r):
                ax.plot(xv[~r], Y[~r, g], "x", ms=2.5, color="#cc3311",
                        label="never reached (censored)")
            if dists[j].get("dist") == "log_uniform":
                ax.set_xscale("log")
            if g == G - 1:
                ax.set_xlabel(f"{_short(name)} ({units_of(name)})")
            if j == 0:
                ax.set_ylabel(f"{LABELS.get(output, output)} ({u})\nat {gauges[g]:g} m")
    fig.suptitle(f"{LABELS.get(output, output)} against each parameter "
                 f"({ds.sizes['sample']} runs)")
    return _tight(fig)


def base_run(ds):
    """The base scene (no study parameter changed) run once: its hydrographs."""
    return run(load_scene(yaml.safe_load(ds.attrs["scene"])), progress=lambda m: None)


def fig_envelope(ds, base=None):
    plt = _plt()
    gauges = ds["gauge"].values
    t = ds["gauge_time"].values
    H = ds["gauge_depth"].values  # (sample, gauge, time)
    G = gauges.size
    fig, axes = plt.subplots(1, G, figsize=(3.6 * G, 3.0), squeeze=False, sharey=True)
    for g in range(G):
        ax = axes[0, g]
        h = H[:, g, :].astype(float)
        ok = np.all(np.isfinite(h), axis=1)
        h = h[ok]
        if h.size:
            lo, p5, p50, p95, hi = np.percentile(h, [0, 5, 50, 95, 100], axis=0)
            ax.fill_between(t, lo, hi, color="#bbccee", label="all samples (min-max)")
            ax.fill_between(t, p5, p95, color="#6699cc", label="5-95%")
            ax.plot(t, p50, color="#224488", lw=1, label="median")
        if base is not None:
            ax.plot(base.gauge_time, base.gauge_depth[g], color="#cc3311", lw=1.2,
                    label="base scene")
        ax.set_xlabel("time (s)")
        ax.set_title(f"gauge {gauges[g]:g} m ({int(ok.sum())} samples)")
        if g == 0:
            ax.set_ylabel("flow depth (m)")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("hydrograph envelope of all samples")
    return _tight(fig)


def fig_convergence(sob):
    plt = _plt()
    outs, gauges, params = _coords(sob)
    nout, G, D = len(outs), len(gauges), len(params)
    emu = "n_train" in sob.coords  # an emulator's: fitted to the first n runs of its design
    n = sob["n_train" if emu else "n_base"].values
    fig, axes = plt.subplots(nout, G, figsize=(3.4 * G, 2.7 * nout), squeeze=False, sharex=True,
                             sharey=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for o in range(nout):
        for g in range(G):
            ax = axes[o, g]
            for j in range(D):
                st = sob["ST_convergence"].values[:, o, g, j]
                cf = sob["ST_conf_convergence"].values[:, o, g, j]
                s1 = sob["S1_convergence"].values[:, o, g, j]
                c = colors[j % len(colors)]
                ax.plot(n, st, "-o", ms=2.5, color=c, label=f"ST {_short(params[j])}")
                ax.fill_between(n, st - cf, st + cf, color=c, alpha=0.15)
                ax.plot(n, s1, ":", color=c, lw=0.9)
            ax.set_xscale("log", base=2)
            ax.set_title(f"{LABELS.get(outs[o], outs[o])}, gauge {float(gauges[g]):g} m")
            if o == nout - 1:
                ax.set_xlabel("training runs (the design's first n)" if emu
                              else "base sample count N (runs = N (2D+2))")
            if g == 0:
                ax.set_ylabel("index (1)")
    axes[0, -1].legend(fontsize=6, loc="upper right")
    fig.suptitle("ST (solid, with interval) and S1 (dotted) of an emulator fitted to the "
                 "design's first n runs" if emu else
                 "convergence: ST (solid, with interval) and S1 (dotted) from the first "
                 "N (2D+2) runs")
    return _tight(fig)


def fig_runstats(ds):
    plt = _plt()
    wall = ds["wall_time"].values * 1e3
    steps = ds["steps"].values
    fig, axes = plt.subplots(1, 2, figsize=(8, 2.8))
    ok = np.isfinite(wall)
    axes[0].hist(wall[ok], bins=40, color="#4477aa")
    axes[0].set_xlabel("solver wall time per run (ms)")
    axes[0].set_ylabel("runs")
    axes[1].plot(steps[ok], wall[ok], ".", ms=2, alpha=0.5)
    axes[1].set_xlabel("time steps per run")
    axes[1].set_ylabel("solver wall time (ms)")
    fig.suptitle("run statistics")
    return _tight(fig)


def png(fig, path=None) -> str:
    """The figure as a base64 PNG ``data:`` URI (and written to ``path`` if given); closes it."""
    plt = _plt()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    data = buf.getvalue()
    if path is not None:
        Path(path).write_bytes(data)
    return "data:image/png;base64," + base64.b64encode(data).decode("ascii")
