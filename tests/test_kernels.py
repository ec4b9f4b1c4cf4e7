"""Each numba kernel against the slow NumPy reference (tests/reference.py)."""

import math

import numpy as np
import pytest

import reference as ref
from solver.earth import earth_pressure_coefficients
from solver.kernels import physics as ph
from solver.kernels import template as T
from solver.kernels.build import SCHEMES, render
from solver.scene import load_scene
from solver.simulate import Problem

ALL = ["bed_friction", "pore_pressure", "earth_pressure", "viscous", "curvature"]
EFFECT_SETS = [[], ["bed_friction"], ["pore_pressure"], ["earth_pressure"],
               ["bed_friction", "pore_pressure", "earth_pressure"], ALL]


def random_state(n, seed, h_dry):
    rng = np.random.default_rng(seed)
    h = np.zeros(n + 4)
    h[2:-2] = rng.uniform(0.0, 0.5, n)
    # dry cells, nearly dry cells just above and just below the dry depth
    h[2:-2][rng.random(n) < 0.15] = 0.0
    h[2:-2][rng.random(n) < 0.1] = 10 * h_dry
    h[2:-2][rng.random(n) < 0.05] = 0.5 * h_dry
    h[2:6] = 0.0  # a dry stretch at the wall end
    v = rng.uniform(-3.0, 3.0, n + 4)
    v[rng.random(n + 4) < 0.2] = 0.0  # cells at rest
    q = np.where(h > h_dry, h * v, 0.0)
    lam = rng.uniform(0.0, 1.0, n + 4)
    m = h * lam
    return h, q, m


def params(p, scheme, effects, frame):
    order2, lim, stepper = SCHEMES[scheme]
    return dict(hancock=stepper == "hancock", g=p.g, dx=p.grid.dx, h_dry=p.h_dry, cfl=p.cfl, k_a=p.k_a, k_p=p.k_p,
                tan_phi=p.tan_phi, nu=p.nu, lam=p.lam, cos_t=p.cos_t, sin_t=p.sin_t,
                kappa=p.kappa, order2=order2, limiter=lim, frame=frame,
                pore="pore_pressure" in effects, earth="earth_pressure" in effects,
                friction="bed_friction" in effects, viscous="viscous" in effects,
                curvature="curvature" in effects)


def one_step(p, h, q, m):  # noqa: D103  (one kernel step from a given state)
    w = p.new_work()
    ng = 1
    st_i = np.zeros(T.NI, dtype=np.int64)
    st_f = np.zeros(T.NF)
    wet = np.nonzero(h[2:-2] > 0)[0]
    st_i[T.I_LO], st_i[T.I_HI] = wet[0] + 2, wet[-1] + 2
    st_i[T.I_HYD] = 1
    hyd = np.zeros((ng, 1))
    p.kernel.advance(h, q, m, w, p.x, p.sin_t, p.cos_t, p.kappa, p.grid.dx, p.g, p.tan_phi,
                     p.k_a, p.k_p, p.nu, *p.lam, p.h_dry, p.cfl, 1e9, 1, 0,
                     np.array([10], dtype=np.int64), np.zeros(1), 0.01, np.full(1, np.nan),
                     np.zeros(1), np.zeros(1), np.zeros(1), 1.0, hyd, np.zeros(0),
                     np.zeros((0, p.n + 4)), np.zeros((0, p.n + 4)), np.zeros((0, p.n + 4)),
                     st_i, st_f)
    return st_f[T.F_DT], st_i


# Every scheme with every effect, and every effect set with the default scheme
# (each combination is a kernel numba compiles, a few seconds each).
CASES = ([(s, ALL, "flow") for s in SCHEMES] + [("hll1", ALL, "material")]
         + [("hll2", e, "flow") for e in EFFECT_SETS[:-1]]
         + [("hll2", ALL, "material"), ("hll2-rk2", ALL, "material")])


@pytest.mark.parametrize("scheme,effects,frame", CASES,
                         ids=lambda c: c if isinstance(c, str) else "+".join(c) or "none")
@pytest.mark.slow
def test_step_matches_numpy_reference(scheme, effects, frame):
    scene = load_scene("surge-runout", [f"numerics.scheme={scheme}", f"effects={effects}",
                                        f"pore_pressure.frame={frame}", "numerics.cells=120",
                                        "material.fluid_viscosity=0.5"])
    p = Problem(scene)
    h, q, m = random_state(p.n, seed=len(effects) + 7 * len(scheme), h_dry=p.h_dry)
    P = params(p, scheme, effects, frame)
    wet = np.nonzero(h[2:-2] > 0)[0]
    a, b = max(2, wet[0] + 2 - 2), min(p.n + 1, wet[-1] + 2 + 2)
    he, qe, me, dte = ref.step(h, q, m, p.x, P, a, b)
    hk, qk, mk = h.copy(), q.copy(), m.copy()
    dtk, st = one_step(p, hk, qk, mk)
    assert st[T.I_STATUS] != T.ST_FAILED
    assert dtk == pytest.approx(dte, rel=1e-12)
    s = slice(2, -2)
    np.testing.assert_allclose(hk[s], he[s], rtol=1e-11, atol=1e-14)
    np.testing.assert_allclose(qk[s], qe[s], rtol=1e-10, atol=1e-13)
    if frame == "material":
        np.testing.assert_allclose(mk[s], me[s], rtol=1e-11, atol=1e-14)
    assert np.all(hk[s] >= 0.0)
    # a dry cell (h <= h_dry) never carries momentum
    assert np.all(qk[s][hk[s] <= p.h_dry] == 0.0)


def test_effects_not_compiled_in():
    """An effect that is off is cut out of the kernel source, not multiplied by zero."""
    src = render([], "hll2")
    for word in ("resist(", "tan_phi *", "kappa[i] * v", "earth_k(", "flow_frame_lambda(",
                 "nu = nu_c", "fms["):
        assert word not in src, word
    full = render(ALL, "hll2", "material")
    for word in ("resist(", "kappa[i] * v", "earth_k(", "nu = nu_c", "fms["):
        assert word in full, word
    assert "minmod(h[i]" in render([], "hll2")
    assert "LIMITER(" not in render([], "hll2") and "vanleer(" not in render([], "hll2")
    assert "always_two = False" in render([], "hll1") and "always_two = True" in render([], "hll2-rk2")
    assert "zero(h[i]" in render([], "hll1")
    assert "predict(" in render([], "hll2") and "predict(" not in render([], "hll2-rk2")


@pytest.mark.parametrize("phi_int,phi_bed,ka,kp", [(45, 25, 0.50, 5.5), (40, 30, 0.82, 4.0),
                                                   (35, 30, 1.01, 2.9), (30, 30, 1.67, 1.67)])
def test_table1_earth_pressure(phi_int, phi_bed, ka, kp):
    """Iverson (1997) Table 1."""
    k_a, k_p = earth_pressure_coefficients(phi_int, phi_bed)
    assert round(k_a, 2) == pytest.approx(ka, abs=0.006)
    assert round(k_p, 1 if kp > 2 else 2) == pytest.approx(kp, abs=0.06)
    assert k_a <= k_p


def test_earth_k_ignores_noise():
    # k is a continuous ramp in the strain rate (1/s): a noise-level rate moves it by noise
    r = ph.EP_RATE
    assert ph.earth_k(0.0, r, 0.5, 5.0) == 0.5  # at rest: active, as documented
    assert ph.earth_k(1.0, r, 0.5, 5.0) == 0.5  # extending
    assert abs(ph.earth_k(-1e-13, r, 0.5, 5.0) - 0.5) < 1e-11
    assert ph.earth_k(-r, r, 0.5, 5.0) == 5.0 and ph.earth_k(-10 * r, r, 0.5, 5.0) == 5.0
    assert ph.earth_k(-0.5 * r, r, 0.5, 5.0) == pytest.approx(2.75)


def test_resist_projection_never_reverses():
    rng = np.random.default_rng(3)
    for _ in range(2000):
        qs, h, dt, tau, nu = rng.normal(0, 1), rng.uniform(1e-9, 1), rng.uniform(1e-5, 0.1), \
            rng.uniform(0, 10), rng.uniform(0, 1)
        r = ph.resist(qs, h, dt, tau, nu)
        assert r * qs >= 0.0 and abs(r) <= abs(qs)
        expect = 0.0 if abs(qs) <= dt * tau * h else \
            math.copysign(abs(qs) - dt * tau * h, qs) / (1 + dt * nu / h ** 2)
        assert r == pytest.approx(expect, rel=1e-12, abs=1e-300)


def test_hll_face_against_formula_and_dry_sides():
    rng = np.random.default_rng(4)
    for _ in range(500):
        hl, hr = rng.uniform(0, 1, 2)
        vl, vr = rng.uniform(-4, 4, 2)
        beta = rng.uniform(1, 10)
        fh, fa, pw, s = ph.hll_face(hl, vl, hr, vr, beta, 1e-9)
        cl, cr = math.sqrt(beta * hl), math.sqrt(beta * hr)
        sl, sr = min(vl - cl, vr - cr), max(vl + cl, vr + cr)
        FL = np.array([hl * vl, hl * vl * vl, 0.5 * hl * hl])
        FR = np.array([hr * vr, hr * vr * vr, 0.5 * hr * hr])
        UL = np.array([hl, hl * vl, 0.0])
        UR = np.array([hr, hr * vr, 0.0])
        if sl >= 0:
            F = FL
        elif sr <= 0:
            F = FR
        else:
            F = (sr * FL - sl * FR + sl * sr * (UR - UL)) / (sr - sl)
        np.testing.assert_allclose([fh, fa, pw], F, rtol=1e-12, atol=1e-14)
    # a dry right side: the front speed is v + 2c and mass flows out of the wet side
    fh, _, _, s = ph.hll_face(0.5, 1.0, 0.0, 0.0, 9.81, 1e-9)
    assert s == pytest.approx(1.0 + 2 * math.sqrt(9.81 * 0.5)) and fh > 0
    assert ph.hll_face(0.0, 0.0, 0.0, 0.0, 9.81, 1e-9) == (0.0, 0.0, 0.0, 0.0)


def test_rest_face_moves_no_mass():
    fh, fa, pw, s = ph.rest_face(0.3, 0.1, 9.81, 1e-9)
    assert fh == 0.0 and fa == 0.0 and pw == pytest.approx(0.25 * (0.09 + 0.01))


def test_thin_cell_beside_deep_one_from_rest():
    """Issue 8: a 3.5e-7 m cell beside a 2.7 cm one reached 201 m/s in the first step.

    From rest the pressure of a deep neighbour must not drive a thin cell faster
    than the deep column's dam-break front (v + 2c); the first step of the
    0.01 m3 flume release is checked against that, with the reference too.
    """
    scene = load_scene("usgs-flume-1995", ["release.volume=0.01", "numerics.scheme=hll1"])
    p = Problem(scene)
    h, q, m = p.initial_state()
    thin = np.nonzero((h[2:-2] > 0) & (h[2:-2] < 1e-5))[0]
    assert thin.size  # the sliver is there
    c = 2.0 * math.sqrt(p.g * h.max())
    dtk, st = one_step(p, h, q, m)
    wet = h > p.h_dry
    v = np.abs(q[wet] / h[wet])
    assert v.max() <= c + p.g * dtk, (v.max(), c)


def test_flow_frame_lambda_profile():
    f = lambda s: ph.flow_frame_lambda(s, 0.0, 0.9, 0.05, 0.35)  # noqa: E731
    assert f(0.0) == 0.0 and f(0.05) == 0.0
    assert f(0.225) == pytest.approx(0.45)
    assert f(0.4) == pytest.approx(0.9) and f(1.0) == 0.9


@pytest.mark.parametrize("name", ["zero", "minmod", "vanleer", "mc"])
def test_limiters_against_reference(name):
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=1000), rng.normal(size=1000)
    a[:50] = 0.0
    fn = getattr(ph, name)
    got = np.array([fn(x, y) for x, y in zip(a, b)])
    np.testing.assert_allclose(got, ref.limiter(name, a, b), rtol=1e-14, atol=0)


@pytest.mark.parametrize("scheme", ["hll1", "hll2"])
def test_step_from_rest_matches_reference(scheme):
    """From complete rest a one-stage scheme takes a two-stage step: mass moves at once."""
    scene = load_scene("dambreak", [f"numerics.scheme={scheme}", "numerics.cells=120"])
    p = Problem(scene)
    h, q, m = p.initial_state()
    assert not np.any(q)
    P = params(p, scheme, scene.effects, "flow")
    wet = np.nonzero(h[2:-2] > 0)[0]
    a, b = max(2, wet[0]), min(p.n + 1, wet[-1] + 4)
    he, qe, me, dte = ref.step(h, q, m, p.x, P, a, b)
    hk, qk, mk = h.copy(), q.copy(), m.copy()
    dtk, st = one_step(p, hk, qk, mk)
    assert dtk == pytest.approx(dte, rel=1e-12)
    np.testing.assert_allclose(hk[2:-2], he[2:-2], rtol=1e-11, atol=1e-14)
    np.testing.assert_allclose(qk[2:-2], qe[2:-2], rtol=1e-10, atol=1e-13)
    assert not np.array_equal(hk, h)  # the first step moved mass


@pytest.mark.slow
def test_fresh_compile_equals_cached_kernel(tmp_path):
    """A kernel compiled afresh and the same kernel loaded from the cache agree to the bit.

    (With the fast-math flags contract/reassoc they did not, which broke exact reruns
    of study samples between workers that compiled and processes that loaded.)
    """
    import os
    import subprocess
    import sys

    code = ("import json; from solver.scene import load_scene; from solver.simulate import run; "
            "r = run(load_scene('usgs-flume-1995', ['material.phi_bed_deg=26.3', "
            "'pore_pressure.body=0.77', 'numerics.cells=300']), progress=lambda m: None); "
            "print(json.dumps([r.arrival.tolist(), r.peak.tolist(), r.depth.sum()]))")
    env = dict(os.environ, DEBRISFLOW_CACHE_DIR=str(tmp_path), NUMBA_CACHE_DIR=str(tmp_path / "nb"))
    runs = [subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                           check=True).stdout for _ in range(2)]
    assert any(tmp_path.glob("kernels/*.py"))  # the first run compiled into the fresh cache
    assert runs[0] == runs[1]
