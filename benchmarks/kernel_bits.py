"""Whether the finite-volume kernel's outputs are the same to the bit: record, then compare.

A refactor of the kernels (solver/kernels/) must not move a single bit of any
output.  ``record`` runs a set of small cases that together take every
branch of the kernel (each shipped scene; each scheme; the gate; consolidation;
the flow and the material frame; viscous drag; the earth-pressure ramp; subsets
of the effects, as the tests use them) and saves every output array (depth,
velocity and pore-pressure snapshots, hydrographs, arrivals, peaks) and the
step and cell counts to one .npz; ``compare`` runs the same cases with the code
as it is now and asserts that every array is byte-equal (NaNs in the same
places) and every count is equal.

    PYTHONPATH=. python benchmarks/kernel_bits.py record  REF.npz     (on the code before)
    PYTHONPATH=. python benchmarks/kernel_bits.py compare REF.npz [-k NAME]   (after)
    PYTHONPATH=. python benchmarks/kernel_bits.py list

Keep the reference outside git: it is the output of one version of the code.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np

from solver.kernels.options import DEFAULT_SCHEME, SCHEMES
from solver.scene import load_scene
from solver.simulate import run

FLUME = ["numerics.cells=200", "numerics.t_end=6", "output.times=[0.5, 1, 3, 6]"]
SHORT = {  # scene -> overrides that keep it small and short
    "dambreak": ["numerics.cells=300", "numerics.t_end=1", "output.times=[0.5, 1]"],
    "granular-avalanche": ["numerics.cells=250", "numerics.t_end=3",
                           "output.times=[0.5, 1, 3]"],
    "liquefied-viscous": ["numerics.cells=200", "numerics.t_end=2", "output.times=[0, 1, 2]"],
    "static-heap": ["numerics.cells=150", "numerics.t_end=1", "output.times=[0, 1]"],
    "surge-runout": ["numerics.cells=250", "numerics.t_end=12",
                     "output.times=[2, 5, 12]"],
    "usgs-flume-1995": FLUME,
    "usgs-flume-1995-gate": FLUME,
}


def cases():
    """(name, scene, overrides): every shipped scene with every scheme, then the branches
    the scenes do not take with their own effects."""
    out = []
    # the default scheme first (a stopped record has the cases that matter most)
    for scheme in sorted(SCHEMES, key=lambda s: (s != DEFAULT_SCHEME, s)):
        for scene, ov in SHORT.items():
            out.append((f"{scene}/{scheme}", scene, ov + [f"numerics.scheme={scheme}"]))
    surge = SHORT["surge-runout"]
    for scheme in SCHEMES:
        # consolidation (material frame only), a drainage fast enough to act in the run
        out.append((f"surge-runout+consolidation/{scheme}", "surge-runout",
                    surge + [f"numerics.scheme={scheme}",
                             "effects=[bed_friction, pore_pressure, earth_pressure, curvature,"
                             " viscous, consolidation]",
                             "material.hydraulic_diffusivity=1e-2",
                             "material.fluid_viscosity=0.5"]))
    # the flume with every effect (viscous drag too)
    out.append(("usgs-flume-1995+all/hll2", "usgs-flume-1995",
                FLUME + ["numerics.scheme=hll2", "material.fluid_viscosity=0.5",
                         "effects=[bed_friction, pore_pressure, earth_pressure, curvature,"
                         " viscous]"]))
    # effect subsets the kernel tests compile (tests/test_kernels.py EFFECT_SETS, IR_CASES)
    subsets = [[], ["pore_pressure"], ["bed_friction", "pore_pressure"]]
    for eff in subsets:
        tag = "+".join(eff) or "none"
        out.append((f"surge-runout[{tag}]/hll2", "surge-runout",
                    surge + ["numerics.scheme=hll2", f"effects=[{', '.join(eff)}]",
                             "material.fluid_viscosity=0.5"]))
    out.append(("surge-runout[viscous]/hll1", "surge-runout",
                surge + ["numerics.scheme=hll1", "effects=[viscous]",
                         "material.fluid_viscosity=0.5"]))
    out.append(("surge-runout[bed_friction+curvature+earth_pressure]/hll2-rk2", "surge-runout",
                surge + ["numerics.scheme=hll2-rk2",
                         "effects=[bed_friction, curvature, earth_pressure]"]))
    out.append(("surge-runout[pore_pressure+consolidation]/hll2-rk2", "surge-runout",
                surge + ["numerics.scheme=hll2-rk2", "effects=[pore_pressure, consolidation]",
                         "material.hydraulic_diffusivity=1e-3"]))
    # the gate with a duration of 0 (a jump), and with the material frame
    for scheme in SCHEMES:
        out.append((f"usgs-flume-1995-gate+jump/{scheme}", "usgs-flume-1995-gate",
                    FLUME + [f"numerics.scheme={scheme}", "release.gate.duration=0"]))
    out.append(("usgs-flume-1995-gate+material/hll2", "usgs-flume-1995-gate",
                FLUME + ["numerics.scheme=hll2", "pore_pressure.frame=material"]))
    out.append(("usgs-flume-1995-gate[bed_friction]/hll2-rk2", "usgs-flume-1995-gate",
                FLUME + ["numerics.scheme=hll2-rk2", "effects=[bed_friction]"]))
    # the Lagrangian scheme (its kernel calls the same point-wise plug-ins, solver.kernels.physics)
    for scene in ("granular-avalanche", "surge-runout", "usgs-flume-1995", "liquefied-viscous"):
        out.append((f"{scene}/lagrangian", scene, SHORT[scene] + ["numerics.scheme=lagrangian"]))
    out.append(("surge-runout+consolidation/lagrangian", "surge-runout",
                surge + ["numerics.scheme=lagrangian",
                         "effects=[bed_friction, pore_pressure, earth_pressure, curvature,"
                         " viscous, consolidation]",
                         "material.hydraulic_diffusivity=1e-2", "material.fluid_viscosity=0.5"]))
    return out


def outputs(scene, overrides):
    """Every output array of one run, and its counts."""
    r = run(load_scene(scene, overrides), progress=lambda m: None)
    s = r.summary
    arrays = {"depth": r.depth, "velocity": r.velocity, "pore_ratio": r.pore_ratio,
              "gauge_depth": r.gauge_depth, "arrival": r.arrival, "peak": r.peak,
              "counts": np.array([s["steps"], s["cells"]], dtype=np.int64),
              **{f"nodes_{k}": v for k, v in (r.nodes or {}).items()},
              "mass": np.array([s["mass"]["final"], s["mass"]["outflow"], s["mass"]["clipped"],
                                s["t_stop"]])}
    return arrays


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mode", choices=("record", "compare", "list"))
    ap.add_argument("path", nargs="?", help="the reference (.npz; not for list)")
    ap.add_argument("-k", action="append", default=[],
                    help="only the cases whose name contains this (repeat: any of them)")
    a = ap.parse_args(argv)
    todo = [c for c in cases() if not a.k or any(k in c[0] for k in a.k)]
    if a.mode == "list":
        for name, scene, ov in todo:
            print(name, scene, ov)
        return 0
    if not a.path:
        ap.error(f"{a.mode} needs the reference's path (.npz)")
    ref = None
    saved = {}
    if a.mode == "compare":
        with np.load(a.path) as f:
            ref = dict(f)
    elif os.path.exists(a.path):  # resume: keep what an earlier record saved
        with np.load(a.path) as f:
            saved = dict(f)
    bad = []
    missing = 0
    t0 = time.perf_counter()
    for name, scene, ov in todo:
        t1 = time.perf_counter()
        if ref is None and f"{name}:counts" in saved:
            continue
        if ref is not None and f"{name}:counts" not in ref:
            print(f"{name:62s} not in the reference", flush=True)
            missing += 1
            continue
        got = outputs(scene, ov)
        for key, arr in got.items():
            full = f"{name}:{key}"
            if ref is None:
                saved[full] = arr
                continue
            want = ref[full]
            same = (want.dtype == arr.dtype and want.shape == arr.shape
                    and want.tobytes() == arr.tobytes())
            if not same:
                bad.append(full)
        if ref is None:  # saved after every case, so that a stopped record keeps them
            os.makedirs(os.path.dirname(os.path.abspath(a.path)), exist_ok=True)
            np.savez(a.path + ".tmp.npz", **saved)
            os.replace(a.path + ".tmp.npz", a.path)
        status = "recorded" if ref is None else ("same" if not any(
            b.startswith(name + ":") for b in bad) else "DIFFERENT")
        print(f"{name:62s} {status:9s} steps {int(got['counts'][0]):6d} "
              f"({time.perf_counter() - t1:5.1f} s)", flush=True)
    if ref is None:
        print(f"recorded {len(todo)} cases in {time.perf_counter() - t0:.0f} s into {a.path}")
        return 0
    if bad:
        print(f"{len(bad)} arrays differ: {bad[:20]}")
        return 1
    print(f"all {len(todo) - missing} cases compared the same to the bit"
          f"{f' ({missing} not in the reference)' if missing else ''} "
          f"({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
