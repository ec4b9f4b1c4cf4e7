"""Exact solutions: dam breaks, rigid slides, stopping, Hunt's viscous limit."""

import math

import numpy as np
import pytest
from layers import long_layer, stopping_layer

from solver.earth import earth_pressure_coefficients
from solver.exact import (
    dambreak_depth,
    dambreak_velocity,
    hunt_velocity,
    slide_acceleration,
    stopping_distance,
)
from solver.scene import load_scene
from solver.simulate import run


def dambreak_error(scene, t, K, theta, tan_eff):
    """L1 depth error relative to the mass, where the finite reservoir matches."""
    r = run(scene, progress=lambda m: None)
    h0, L0 = scene.release_height, scene.release_length
    gc = 9.81 * math.cos(theta)
    a = 9.81 * math.sin(theta) - gc * tan_eff
    c0 = math.sqrt(K * gc * h0)
    assert t < L0 / (2 * c0)
    k = list(r.times).index(t)
    he = dambreak_depth(r.x, t, h0, theta, K, tan_eff)
    # the back's rarefaction has not reached these cells yet
    sel = (r.x - 0.5 * a * t * t) > -L0 + c0 * t
    dx = r.x[1] - r.x[0]
    return float(np.sum(np.abs(r.depth[k] - he)[sel]) * dx / (h0 * L0)), r


# scheme: (largest depth L1 error at 1000 cells, smallest observed order; the same of
# the momentum).  The dry front and the rarefaction's kinks hold a second-order scheme to
# first order in L1; the first-order scheme smears the kinks further (depth orders 0.55
# then 0.70 measured).  Momentum measured 4.6e-3 / 0.68, 1.5e-3 / 1.30, 2.1e-3 / 1.13.
DAMBREAK = {"hll1": (5e-3, 0.65, 6e-3, 0.55), "hll2": (2.0e-3, 0.95, 2.0e-3, 1.1),
            "hll2-rk2": (2.2e-3, 0.95, 2.8e-3, 1.0)}


@pytest.mark.parametrize("scheme", list(DAMBREAK))
def test_dambreak_mangeney_generalised(scheme):
    """Coulomb friction, lam = 0.3 and k_a: the generalised Mangeney et al. (2000) solution.

    The depth, and the momentum h v against the exact h and v: L1 over the valid region
    (relative to h0 L0, and h0 L0 c0), converging with resolution (one run of each
    resolution serves both).
    """
    max_err, min_order, max_q_err, min_q_order = DAMBREAK[scheme]
    lam, theta = 0.3, math.radians(35)
    k_a, _ = earth_pressure_coefficients(40.0, 30.0)
    K = k_a * (1 - lam) + lam
    tan_eff = (1 - lam) * math.tan(math.radians(30))
    errs, q_errs = [], []
    for cells in (250, 500, 1000):
        s = load_scene("dambreak", [f"numerics.cells={cells}", f"numerics.scheme={scheme}"])
        e, r = dambreak_error(s, 1.0, K, theta, tan_eff)
        assert r.summary["mass"]["relative_error"] < 1e-13
        errs.append(e)
        t = 1.0
        k = list(r.times).index(t)
        h0, L0 = s.release_height, s.release_length
        gc = 9.81 * math.cos(theta)
        a = 9.81 * math.sin(theta) - gc * tan_eff
        c0 = math.sqrt(K * gc * h0)
        qe = (dambreak_depth(r.x, t, h0, theta, K, tan_eff)
              * dambreak_velocity(r.x, t, h0, theta, K, tan_eff))
        sel = (r.x - 0.5 * a * t * t) > -L0 + c0 * t
        dx = r.x[1] - r.x[0]
        q = r.depth[k] * r.velocity[k]
        q_errs.append(float(np.sum(np.abs(q - qe)[sel]) * dx / (h0 * L0 * c0)))
    orders = [math.log2(errs[i] / errs[i + 1]) for i in range(2)]
    # A dry front and the rarefaction's kinks limit any scheme to first order in L1.
    assert errs[-1] < max_err, errs
    assert orders[-1] > min_order, (errs, orders)  # the finest pair: nearest asymptotic
    assert q_errs[-1] < max_q_err, q_errs
    assert math.log2(q_errs[1] / q_errs[2]) > min_q_order, q_errs


def test_ritter():
    """th = 0, no friction, K = 1: Ritter (1892)."""
    errs = []
    for cells in (250, 500, 1000):
        s = load_scene("dambreak", [f"numerics.cells={cells}", "bed.slope_deg=0", "effects=[]"])
        e, _ = dambreak_error(s, 1.0, 1.0, 0.0, 0.0)
        errs.append(e)
    assert errs[-1] < 2e-3
    assert math.log2(errs[0] / errs[-1]) / 2 > 0.9, errs


def test_rigid_slide_acceleration():
    """An unstable uniform layer slides at a = g sin th - g cos th (1 - lam) tan phi_bed."""
    s = long_layer(["numerics.t_end=1.0", "output.times=[0.5, 1.0]"])
    r = run(s, progress=lambda m: None)
    a = slide_acceleration(math.radians(35), 0.7 * math.tan(math.radians(30)))
    mid = np.abs(r.x + 20.0) < 5.0
    for k, t in enumerate(r.times):
        np.testing.assert_allclose(r.velocity[k][mid], a * t, rtol=1e-10)


def test_stopping_distance():
    """A layer at v0 onto a slope it cannot slide down stops after v0^2 / (2 g (mu cos - sin))."""
    s, v0, th2, mu, d = stopping_layer()
    r = run(s, progress=lambda m: None)
    t_stop = v0 / d
    j = np.argmin(np.abs(r.x + 20.0))
    v = r.velocity[:, j]
    t = r.times
    # the interior decelerates uniformly, v = v0 - d t, and stops for good at t = v0 / d;
    # snapshots inside the step that stops it are interpolated in time, so leave
    # out one step, at most cfl dx / sqrt(g cos th k_a h) near the stop
    k_a = earth_pressure_coefficients(40.0, 20.0)[0]
    step = 0.45 * (r.x[1] - r.x[0]) / math.sqrt(9.81 * math.cos(math.radians(th2)) * k_a
                                                 * s.release_height)
    moving = t < t_stop - step
    np.testing.assert_allclose(v[moving], v0 - d * t[moving], rtol=1e-9, atol=1e-9)
    assert np.all(v[t > t_stop + step] == 0.0)
    dist = np.trapezoid(np.concatenate([[v0], v]), np.concatenate([[0.0], t]))
    assert dist == pytest.approx(stopping_distance(v0, math.radians(th2), mu), rel=2e-3)


@pytest.mark.slow
def test_hunt_terminal_velocity():
    """lam = 1, viscous: a uniform layer tends to v = rho g sin th h^2 / (v_f (m+2) mu)."""
    s = load_scene("liquefied-viscous", ["output.times=[0.3, 1.0, 4.0]"])
    assert s.effects == ("pore_pressure", "viscous")
    r = run(s, progress=lambda m: None)
    m = s.material
    h = s.release_height
    vt = hunt_velocity(h, math.radians(10), m.fluid_viscosity, m.density, m.fluid_fraction,
                       m.profile_m)
    nu = m.fluid_fraction * (m.profile_m + 2) * m.fluid_viscosity / m.density
    tau = h * h / nu  # the relaxation time, 0.3 s
    j = np.argmin(np.abs(r.x + s.release_length / 2))  # mid-layer, still uniform at 4 s
    v = r.velocity[:, j]
    assert np.all(np.diff(v) > 0) and np.all(v < vt)  # a monotone approach from below
    # after 13 relaxation times: the fixed point of the implicit drag, exact
    assert v[-1] == pytest.approx(vt, rel=1e-5)
    assert r.depth[-1, j] == pytest.approx(h, rel=1e-12)
    assert v[0] == pytest.approx(vt * (1 - math.exp(-0.3 / tau)), rel=0.1)
