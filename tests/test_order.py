"""Observed order of accuracy on smooth problems (no dry front, no shock).

A hump on a layer that covers the whole bed, flat, with earth pressure
(phi_int = phi_bed, so k = k_a = k_p = 1.67 everywhere: k != 1 and smooth)
and pore pressure whose ratio varies along x: the longitudinal stress's
cell source -g cos th (1 - k) h dlam/dx then acts everywhere.  Errors are
L1 against the same scheme at 16x the finest resolution, the fine solution
averaged onto each coarse grid; the time is short, so the waves stay smooth
and far from the ends.
"""

import math

import drive
import numpy as np
import pytest

from solver.kernels import layout as T
from solver.scene import load_scene
from solver.simulate import Problem

pytestmark = pytest.mark.slow

T_END = 1.0
PHI = 30.0  # phi_int = phi_bed: k_a = k_p = 1.67
X_C, WIDTH, H0, AMP = 40.0, 6.0, 0.5, 0.4


def smooth_problem(scheme, cells, frame="flow", slope=0.0):
    # flow frame with head_fraction 0 and ramp_fraction 1: lam rises linearly
    # from 0.2 at the front to 0.8 at the tail of the (whole-bed) extent
    s = load_scene("dambreak", [f"numerics.scheme={scheme}", f"numerics.cells={cells}",
                                f"bed.slope_deg={slope}", "bed.length=80",
                                "effects=[pore_pressure, earth_pressure]",
                                f"material.phi_int_deg={PHI}", f"material.phi_bed_deg={PHI}",
                                f"pore_pressure.frame={frame}", "pore_pressure.head=0.2",
                                "pore_pressure.body=0.8", "pore_pressure.head_fraction=0",
                                "pore_pressure.ramp_fraction=1", "gauges=[]",
                                f"numerics.t_end={T_END}", "output.times=[]"])
    return Problem(s)


def hump(x):
    return H0 + AMP * np.exp(-((x - X_C) / WIDTH) ** 2)


def cell_average(f, x, dx):
    """Three-point Gauss average of f over the cells centred at x."""
    r = math.sqrt(0.6) * 0.5 * dx
    return (5 * f(x - r) + 8 * f(x) + 5 * f(x + r)) / 18.0


def evolve(p, lam0=None):
    """Depth on the real cells at T_END, from the hump at rest."""
    n = p.n
    dx = p.grid.dx
    h = np.zeros(n + 4)
    q = np.zeros(n + 4)
    m = np.zeros(n + 4)
    x0 = p.x[2] - 0.5 * dx  # the bed's upslope end
    xs = x0 + dx * (np.arange(n) + 0.5)
    h[2:-2] = cell_average(hump, xs, dx)
    if lam0 is not None:
        m[2:-2] = cell_average(lambda x: hump(x) * lam0(x), xs, dx)
    _, st_i, st_f = drive.advance(p, h, q, m, T_END, 10 ** 7)
    assert st_i[T.I_STATUS] == T.ST_TIME and st_f[T.F_T] == pytest.approx(T_END)
    return x0, dx, h[2:-2].copy(), m[2:-2].copy()


def errors(scheme, cells, ratio=16, frame="flow", lam0=None, slope=0.0):
    """L1 errors (m2) of the depth and of the tracer lam h in the middle of the bed:
    ([depth errors], [tracer errors]), one of each per resolution in ``cells``."""
    fine = evolve(smooth_problem(scheme, cells[-1] * ratio, frame, slope), lam0)
    out = {2: [], 3: []}
    for c in cells:
        coarse = evolve(smooth_problem(scheme, c, frame, slope), lam0)
        x0, dx = coarse[:2]
        assert x0 == pytest.approx(fine[0], abs=1e-12)
        r = fine[2].size // c
        xs = x0 + dx * (np.arange(c) + 0.5)
        sel = np.abs(xs - X_C) < 25.0  # the ends (a wall, an outflow) stay out
        for k in out:  # 2: the depth, 3: the tracer
            ref = fine[k].reshape(c, r).mean(axis=1)
            out[k].append(float(np.sum(np.abs(coarse[k] - ref)[sel]) * dx))
    return out[2], out[3]


def lam_step(x):
    """A smooth rise of the material's lam across the hump: 0.1 ahead, 0.9 behind."""
    return 0.5 - 0.4 * np.tanh((x - X_C) / WIDTH)


# (scheme, frame, slope): observed L1 orders at 100/200/400/800 cells against
# 8x 800, measured, depth h / tracer lam h:
#   hll2 material 0 deg: 1.85 1.96 1.94 / 1.97 1.98 1.88; without the
#     predictor's dlam/dx source: 1.21 1.11 1.11 (h)
#   hll2-rk2 material 0 deg: 1.71 1.89 1.92 / 1.85 1.93 1.92
#   hll2 flow 20 deg: 1.84 1.81 1.93; with gravity at h^n in the update
#     (before this test): 0.94 0.99 1.02
ORDER_CASES = [("hll2", "material", 0.0), ("hll2-rk2", "material", 0.0), ("hll2", "flow", 20.0)]


@pytest.mark.parametrize("scheme,frame,slope", ORDER_CASES)
def test_second_order_with_pore_pressure_gradient(scheme, frame, slope):
    """Observed order near 2 where the source -g cos th (1 - k) h dlam/dx acts."""
    lam0 = lam_step if frame == "material" else None
    errs, em = errors(scheme, (100, 200, 400), ratio=16, frame=frame, lam0=lam0, slope=slope)
    orders = [math.log2(errs[i] / errs[i + 1]) for i in range(len(errs) - 1)]
    assert min(orders) > 1.7 and orders[-1] > 1.8, (errs, orders)
    if frame == "material":
        # the tracer lam h: second order too (the limited reconstruction of lam), from
        # the same runs
        om = [math.log2(em[i] / em[i + 1]) for i in range(len(em) - 1)]
        assert min(om) > 1.7, (em, om)


@pytest.mark.parametrize("scheme", ["hll2", "hll2-rk2"])
def test_material_frame_keeps_its_dry_head(scheme):
    """The flume surge with lam carried by the mass keeps its dry head over 60 m.

    The leading 5% of the mass (counted from the front) keeps lam < 0.05 once
    the front (0.1% of the mass ahead of it) has passed 60 m below the gate.
    Measured at 600 cells, front at 61-62 m: max lam 0.024 (hll2) and 0.028
    (hll2-rk2) over the leading 5% by mass, 0.006-0.008 over the leading 5% of the
    length; the first-order upwind tracer gave 0.28 and 0.34 (hll1, first order
    by design, 0.21).
    """
    times = [round(0.1 * i, 1) for i in range(40, 81)]
    s = load_scene("usgs-flume-1995", ["pore_pressure.frame=material", "pore_pressure.head=0",
                                       f"numerics.scheme={scheme}", "numerics.t_end=8",
                                       f"output.times={times}"])
    from solver.simulate import run
    r = run(s, progress=lambda m: None)
    done = False
    for k in range(r.times.size):
        h, lam = r.depth[k], r.pore_ratio[k]
        assert np.all((lam >= 0.0) & (lam <= 1.0))
        ahead = np.cumsum(h[::-1])[::-1]  # mass at and ahead of each cell
        front = r.x[np.nonzero(ahead > 1e-3 * h.sum())[0][-1]]
        if front < 60.0:
            continue
        lead = (ahead <= 0.05 * h.sum()) & (h > 0.0)
        assert lead.sum() >= 10
        assert lam[lead].max() < 0.05, (r.times[k], front, lam[lead].max())
        done = True
        break
    assert done, "the front did not reach 60 m"
