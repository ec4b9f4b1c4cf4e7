"""The flume scene's hydrographs at the three gauges and its depth profiles.

    python benchmarks/flume_figure.py [--out docs/figures/flume.png] [--set KEY=VALUE ...]

Writes one PNG with two panels: depth against time at each gauge (2, 33 and
67 m below the gate, as recorded in the USGS flume run of 24 July 1995), and
the depth along the bed at a few times.
"""

import argparse
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from solver.scene import load_scene
from solver.simulate import run


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/figures/flume.png")
    ap.add_argument("--set", action="append", default=[])
    a = ap.parse_args(argv)
    scene = load_scene("usgs-flume-1995", a.set + ["output.times=[0, 1, 2, 4, 6, 8]"])
    r = run(scene)
    s = r.summary
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 7))
    for k, gx in enumerate(r.gauges):
        at = s["gauges"][k]["arrival_time"]
        lab = f"x = {gx:g} m: arrival {at:.2f} s, peak {s['gauges'][k]['peak_depth']:.2f} m" \
            if at is not None else f"x = {gx:g} m: never reached"
        ax1.plot(r.gauge_time, r.gauge_depth[k], label=lab)
    ax1.set_xlim(0, 10)
    ax1.set_xlabel("time since release (s)")
    ax1.set_ylabel("flow depth (m)")
    ax1.set_title(f"{scene.name}: hydrographs ({s['scheme']}, {s['cells']} cells, "
                  f"{s['wall_time'] * 1e3:.0f} ms solver time)")
    ax1.legend()
    for k, t in enumerate(r.times):
        ax2.plot(r.x, r.depth[k], label=f"t = {t:g} s")
    for gx in r.gauges:
        ax2.axvline(gx, color="0.7", lw=0.8, ls=":")
    ax2.set_xlabel("distance downslope of the gate (m)")
    ax2.set_ylabel("flow depth (m)")
    ax2.legend(ncol=3, fontsize=8)
    fig.tight_layout()
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    fig.savefig(a.out, dpi=110)
    print(f"wrote {a.out}")
    for g in s["gauges"]:
        print(f"gauge {g['x']:5.1f} m: arrival {g['arrival_time']} s, peak {g['peak_depth']:.3f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
