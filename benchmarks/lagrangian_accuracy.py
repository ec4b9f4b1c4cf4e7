"""Work and precision of the Lagrangian scheme beside hll2, and how it depends on nu_a.

    python benchmarks/lagrangian_accuracy.py [--cells 200,400,800,1600]
        [--out-work docs/figures/work_precision_schemes.png]
        [--out-nu docs/figures/lagrangian_nu_a.png]

Two figures, each with a table printed beside it:

* work-precision: error against the solver's wall time for ``hll2`` and
  ``lagrangian`` (elements = cells), from :func:`solver.accuracy.accuracy_study`:
  the dam break against its exact solution (L1 depth error / mass) and the
  flume against ``hll2`` at 8 x the finest resolution (arrival-time error, max
  over the gauges, s; peak-depth error, max, relative);
* the nu_a sweep: the artificial viscosity nu_a (in units of L sqrt(g L), L the
  release length; Tai et al. 2001 used 0.01-0.03) against the dam break's L1
  error at 400 elements and the flume's arrival times and peak depths at 2, 33
  and 67 m at the default 200 elements.

Wall times are the median of the repeats (``solver.accuracy``); on a machine
that does other work at the same time they are upper bounds.
"""

from __future__ import annotations

import argparse
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from solver.accuracy import accuracy_study
from solver.accuracy.solutions import exact_solution_for, l1_error
from solver.scene import load_scene
from solver.simulate import run

SCHEMES = ["hll2", "lagrangian"]
NU_A = [0.0, 0.001, 0.003, 0.01, 0.02, 0.03]
QUIET = lambda m: None  # noqa: E731


def say(msg):
    print(msg, file=sys.stderr, flush=True)


def work_precision(cells):
    """The two accuracy studies (dam break exact, flume reference)."""
    kw = dict(cells=cells, schemes=SCHEMES, progress=say, min_repeats=3, max_repeats=5,
              budget=15.0)
    return accuracy_study("dambreak", **kw), accuracy_study("usgs-flume-1995", **kw)


def plot_work(dam, flume, out):
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.4))
    panels = [(dam, "l1_error", "dam break: L1 depth error / mass (-)"),
              (flume, "arrival_error_max", "flume: arrival error, max over gauges (s)"),
              (flume, "peak_error_max", "flume: peak-depth error, max (relative)")]
    for ax, (st, col, label) in zip(axes, panels, strict=True):
        for s in SCHEMES:
            rows = [r for r in st.rows if r.scheme == s]
            w = [1e3 * r.wall_time for r in rows]
            e = [r.errors[col] for r in rows]
            ax.loglog(w, e, "o-", label=s)
            for r, wi, ei in zip(rows, w, e, strict=True):
                ax.annotate(str(r.cells), (wi, ei), textcoords="offset points",
                            xytext=(4, 4), fontsize=7)
        ax.set_xlabel("solver wall time (ms)")
        ax.set_ylabel(label)
        ax.grid(True, which="both", lw=0.3)
        ax.legend(fontsize=8)
    axes[0].set_title("against the exact solution", fontsize=9)
    axes[1].set_title(f"against {flume.meta['reference_short']}", fontsize=9)
    axes[2].set_title("points: cells (= elements)", fontsize=9)
    fig.suptitle("Work and precision: hll2 and lagrangian (elements = cells)")
    fig.tight_layout()
    os.makedirs(os.path.dirname(out) or ".", exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)


def print_work(dam, flume):
    print("work-precision (wall: median solver time, ms)")
    print(f"{'scheme':11s} {'cells':>6s} {'wall ms':>9s} {'dam L1/mass':>12s} "
          f"{'flume wall ms':>13s} {'arr err s':>10s} {'peak err %':>10s}")
    for s in SCHEMES:
        d = [r for r in dam.rows if r.scheme == s]
        f = [r for r in flume.rows if r.scheme == s]
        for a, b in zip(d, f, strict=True):
            print(f"{s:11s} {a.cells:6d} {1e3 * a.wall_time:9.2f} {a.errors['l1_error']:12.5f} "
                  f"{1e3 * b.wall_time:13.2f} {b.errors['arrival_error_max']:10.4f} "
                  f"{100 * b.errors['peak_error_max']:10.2f}")


def nu_sweep():
    """(nu_a, dam-break L1 at 400 elements, flume arrivals (s), flume peaks (m)) per nu_a."""
    ex = exact_solution_for(load_scene("dambreak"))
    out = []
    for nu in NU_A:
        lag = ["numerics.scheme=lagrangian", f"numerics.artificial_viscosity={nu}"]
        d = run(load_scene("dambreak", lag + ["numerics.elements=400", "numerics.cells=400",
                                              f"numerics.t_end={ex.t}",
                                              f"output.times=[{ex.t}]"]), progress=QUIET)
        f = run(load_scene("usgs-flume-1995", lag), progress=QUIET)
        out.append((nu, l1_error(d, ex), list(f.arrival), list(f.peak), f.gauges))
        say(f"nu_a {nu:g}: dam break L1 {out[-1][1]:.4f}, flume arrivals {f.arrival}, "
            f"peaks {f.peak}")
    ref = run(load_scene("usgs-flume-1995", []), progress=QUIET)
    return out, ref


def plot_nu(sweep, ref, out):
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
    nu = [s[0] for s in sweep]
    x = [max(v, 3e-4) for v in nu]  # nu_a = 0 drawn at the left edge of the log axis
    axes[0].semilogx(x, [s[1] for s in sweep], "o-")
    axes[0].set_ylabel("dam break: L1 depth error / mass (-), 400 elements")
    gauges = sweep[0][4]
    for k, g in enumerate(gauges):
        axes[1].semilogx(x, [s[2][k] - ref.arrival[k] for s in sweep], "o-", label=f"{g:g} m")
        line, = axes[2].semilogx(x, [s[3][k] for s in sweep], "o-", label=f"{g:g} m")
        axes[2].axhline(ref.peak[k], color=line.get_color(), ls=":", lw=1)
    axes[1].axhline(0.0, color="0.5", lw=0.8)
    axes[1].set_ylabel("flume: arrival time - hll2's (s)")
    axes[2].set_ylabel("flume: peak depth (m)")
    for ax in axes:
        ax.set_xlabel("nu_a / (L sqrt(g L))  (0 drawn at 3e-4)")
        ax.grid(True, which="both", lw=0.3)
    axes[1].legend(title="gauge (hll2: 600 cells)", fontsize=8)
    axes[2].legend(title="gauge (dotted: hll2, 600 cells)", fontsize=8)
    fig.suptitle("The Lagrangian scheme's artificial viscosity nu_a (flume: 200 elements)")
    fig.tight_layout()
    os.makedirs(os.path.dirname(out) or ".", exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)


def print_nu(sweep, ref):
    print("nu_a sweep (dam break 400 elements; flume 200 elements; hll2 600 cells below)")
    g = sweep[0][4]
    head = " ".join(f"{'arr ' + format(x, 'g') + ' m':>9s}" for x in g)
    head2 = " ".join(f"{'peak ' + format(x, 'g') + ' m':>10s}" for x in g)
    print(f"{'nu_a':>6s} {'dam L1':>8s} {head} {head2}")
    for nu, e, a, p, _ in sweep:
        print(f"{nu:6g} {e:8.4f} " + " ".join(f"{v:9.3f}" for v in a) + " "
              + " ".join(f"{v:10.3f}" for v in p))
    print(f"{'hll2':>6s} {'':8s} " + " ".join(f"{v:9.3f}" for v in ref.arrival) + " "
          + " ".join(f"{v:10.3f}" for v in ref.peak))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", default="200,400,800,1600")
    ap.add_argument("--out-work", default="docs/figures/work_precision_schemes.png")
    ap.add_argument("--out-nu", default="docs/figures/lagrangian_nu_a.png")
    a = ap.parse_args(argv)
    cells = [int(c) for c in a.cells.split(",")]
    dam, flume = work_precision(cells)
    plot_work(dam, flume, a.out_work)
    print_work(dam, flume)
    print(f"wrote {a.out_work}")
    sweep, ref = nu_sweep()
    plot_nu(sweep, ref, a.out_nu)
    print_nu(sweep, ref)
    print(f"wrote {a.out_nu}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
