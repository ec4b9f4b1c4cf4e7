"""The flume's hydrographs at 2, 33 and 67 m: the seed's model, the gate, and consolidation.

    python benchmarks/flume_variants.py [--out docs/figures/flume_variants.png] [--cells 600]

One panel per gauge of the USGS flume run of 24 July 1995,
the depth against time from

* the seed's model (``usgs-flume-1995``: lam laid over the flow's extent, the
  gate gone at t = 0);
* the same with the gate opening as measured (``release.gate``: from 0.2 s,
  fully open at 0.75 s);
* with the gate, lam carried by the material (``pore_pressure.frame:
  material``) and not drained, so that the change of frame and the drainage
  show apart;
* with the gate, lam carried by the material and drained (effect
  ``consolidation``) at D = 0.01 and 0.1 m2/s, the hydraulic diffusivity of
  the flume's sand-gravel in its body and at the base of its release
  (docs/model.md, "The flume's diffusivity, from the literature");

and the measured mean flow thickness of the sand-gravel flows on the flume's
smooth bed at 2, 32 and 66 m (the aggregate of Iverson et al. 2010,
doi:10.1029/2009JF001514, as distributed with D-Claw's flume setup,
github.com/dlgeorge/flume, ``GateRelease1/gaugeplotting/SG_smooth_all_data.txt``):
its arrival at 1 cm and its peak, as markers (:data:`MEASURED`).  No value is
fitted to these.  Prints each run's arrivals (s), peaks (m), steps and solver
wall time (ms).
"""

from __future__ import annotations

import argparse
import sys

from hydrographs import panels, print_runs

from solver.scene import load_scene
from solver.simulate import run

QUIET = lambda m: None  # noqa: E731

#: the USGS flume's gate: its doors start to open about 0.2 s after release and are fully
#: open at about 0.75 s (D-Claw's flume setup, github.com/dlgeorge/flume)
GATE = ["release.gate={start: 0.2, duration: 0.55}"]
MATERIAL = ["pore_pressure.frame=material"]


def drained(D):
    """Overrides for lam carried by the material and drained at diffusivity D (m2/s).

    The pore fluid's density is D-Claw's for the flume (1100 kg/m3, the source of the two
    diffusivities), so lam drains towards 1100 / 2000 = 0.55.
    """
    return MATERIAL + [f"material.hydraulic_diffusivity={D}", "material.fluid_density=1100",
                       "effects=[bed_friction, pore_pressure, earth_pressure, curvature, "
                       "consolidation]"]


#: label -> (scene overrides, line style)
VARIANTS = {
    "seed: lam over the flow's extent, no gate": ([], dict(color="0.2", lw=1.8)),
    "+ gate (opens 0.2-0.75 s)": (GATE, dict(color="C0", lw=1.6)),
    "+ gate, lam carried, not drained": (GATE + MATERIAL, dict(color="C2", lw=1.2, ls="--")),
    "+ gate, lam carried, drained, D = 0.01 m2/s": (GATE + drained(0.01),
                                                     dict(color="C1", lw=1.6)),
    "+ gate, lam carried, drained, D = 0.1 m2/s": (GATE + drained(0.1),
                                                    dict(color="C3", lw=1.6)),
}

#: measured mean flow thickness, sand-gravel on the smooth bed (see the module's docstring):
#: gauge (m, the scene's) -> (cross-section x (m), arrival at 1 cm (s), peak (m), its time (s)).
#: The arrival is the first sample from which the mean thickness stays at or above 0.01 m for
#: 0.05 s; times are as the file gives them ("time since gate release"; D-Claw's plotting
#: script shifts its sand-gravel-mud records by -0.2 s, and this file's zero may be the
#: release's trigger, not the doors' first motion). At 66 m the flow comes in surges on a
#: 0.08-0.10 m plateau, so the peak's time is loosely defined.
MEASURED = {2.0: (2.0, 0.9085, 0.6136, 1.8385),
            33.0: (32.0, 3.54, 0.1739, 4.50),
            67.0: (66.0, 6.04, 0.1158, 8.87)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/figures/flume_variants.png")
    ap.add_argument("--cells", type=int, default=600)
    a = ap.parse_args(argv)
    runs = {}
    for name, (ov, _) in VARIANTS.items():
        print(f"running: {name}", flush=True)
        runs[name] = run(load_scene("usgs-flume-1995", ov + [f"numerics.cells={a.cells}"]),
                         progress=QUIET)

    def measured(ax, g):
        if g in MEASURED:
            xm, t_arr, h_pk, t_pk = MEASURED[g]
            ax.plot([t_arr], [0.01], "kv", ms=7,
                    label=f"measured at {xm:g} m: arrival (1 cm) {t_arr:.2f} s")
            ax.plot([t_pk], [h_pk], "k*", ms=10,
                    label=f"measured at {xm:g} m: peak {h_pk:.2f} m at {t_pk:.2f} s")

    panels(runs, {name: style for name, (_, style) in VARIANTS.items()},
           f"usgs-flume-1995 (hll2, {a.cells} cells): the seed's model, the gate, and drained "
           "pore pressure", a.out, t_max=12.0, marks=measured, decimals=2, figsize=(9.5, 9.5))
    print_runs(runs, width=46)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
