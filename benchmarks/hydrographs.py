"""Hydrograph panels and a run table shared by the flume benchmarks.

``flume_schemes.py`` and ``flume_variants.py`` each run the flume scene a few
ways and draw one panel per gauge: :func:`panels` draws them, :func:`print_runs`
prints each run's steps, solver wall time (ms), arrivals (s) and peaks (m).  A
script imports this module from its own folder (Python puts a script's folder
first on its path).
"""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def panels(runs: dict, styles: dict, title: str, out: str, *, t_max: float = 8.0,
           marks=None, decimals: int = 3, figsize=(9, 8)):
    """One panel per gauge: depth against time of every run in ``runs`` (label -> Result).

    ``styles`` maps a label to its line style; ``marks(ax, gauge)``, if given, adds to a
    panel (e.g. measured values) before its legend is drawn.  Writes the PNG ``out``.
    """
    gauges = next(iter(runs.values())).gauges
    fig, axes = plt.subplots(len(gauges), 1, figsize=figsize, sharex=True)
    for k, (ax, g) in enumerate(zip(axes, gauges, strict=True)):
        for name, r in runs.items():
            ax.plot(r.gauge_time, r.gauge_depth[k],
                    label=f"{name}: arrival {r.arrival[k]:.{decimals}f} s, "
                          f"peak {r.peak[k]:.{decimals}f} m", **styles[name])
        if marks is not None:
            marks(ax, float(g))
        ax.set_ylabel("flow depth (m)")
        ax.set_title(f"gauge {g:g} m below the gate", fontsize=9)
        ax.legend(fontsize=7.5 if marks is None else 6.8, loc="upper right")
        ax.grid(True, lw=0.3)
    axes[-1].set_xlim(0, t_max)
    axes[-1].set_xlabel("time since release (s)")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    os.makedirs(os.path.dirname(out) or ".", exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)


def print_runs(runs: dict, width: int = 34) -> None:
    """Each run's steps, solver wall time (ms), arrivals (s) and peaks (m) at every gauge."""
    gauges = next(iter(runs.values())).gauges
    print(f"{'run':{width}s} {'steps':>7s} {'wall ms':>9s}  arrivals (s) / peaks (m) at "
          + ", ".join(f"{g:g}" for g in gauges) + " m")
    for name, r in runs.items():
        s = r.summary
        print(f"{name:{width}s} {s['steps']:7d} {1e3 * s['wall_time']:9.2f}  "
              + " ".join(f"{v:6.3f}" for v in r.arrival) + " / "
              + " ".join(f"{v:5.3f}" for v in r.peak))
