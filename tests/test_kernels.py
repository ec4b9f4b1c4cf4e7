"""Each numba kernel against the slow NumPy reference (tests/reference.py)."""

import json
import math
import os
import subprocess
import sys

import drive
import numpy as np
import pytest
import reference as ref
from hypothesis import given
from hypothesis import strategies as st

from solver.earth import earth_pressure_coefficients
from solver.kernels import layout as T
from solver.kernels import physics as ph
from solver.kernels.options import SCHEMES
from solver.scene import load_scene
from solver.simulate import Problem

ALL = ["bed_friction", "pore_pressure", "earth_pressure", "viscous", "curvature"]
EFFECT_SETS = [[], ["bed_friction"], ["pore_pressure"], ["earth_pressure"],
               ["bed_friction", "pore_pressure", "earth_pressure"], ALL]


@st.composite
def nearly_dry_states(draw, n, h_dry):
    """(h, q, lh) with ghost cells: dry cells, cells just below, at and above h_dry, deep
    cells beside them, cells at rest, a dry stretch at the wall and one wet cell at least."""
    depth = st.one_of(st.sampled_from([0.0, 0.5 * h_dry, h_dry, 10.0 * h_dry]),
                      st.floats(0.0, 0.5))
    h = np.zeros(n + 4)
    h[2:-2] = draw(st.lists(depth, min_size=n, max_size=n))
    h[2:6] = 0.0
    k = draw(st.integers(6, n + 1))
    h[k] = max(h[k], draw(st.floats(1.0e-3, 0.5)))
    v = np.array(draw(st.lists(st.one_of(st.just(0.0), st.floats(-3.0, 3.0)),
                               min_size=n + 4, max_size=n + 4)))
    lam = np.array(draw(st.lists(st.floats(0.0, 1.0), min_size=n + 4, max_size=n + 4)))
    q = np.where(h > h_dry, h * v, 0.0)
    return h, q, h * lam


def params(p, scheme, effects, frame):
    order2, integrator = SCHEMES[scheme]
    lim = "minmod" if order2 else "zero"
    return dict(hancock=integrator == "hancock", g=p.g, dx=p.grid.dx, h_dry=p.h_dry, cfl=p.cfl,
                k_a=p.k_a, k_p=p.k_p, tan_phi=p.tan_phi, nu=p.nu, lam=p.lam, cos_t=p.cos_t,
                sin_t=p.sin_t, kappa=p.kappa, order2=order2, limiter=lim, frame=frame,
                pore="pore_pressure" in effects, earth="earth_pressure" in effects,
                friction="bed_friction" in effects, viscous="viscous" in effects,
                curvature="curvature" in effects, consolidation="consolidation" in effects,
                rate=p.consolidation_rate, lam_h=p.lam_hydrostatic)


def one_step(p, h, q, m):
    _, st_i, st_f = drive.advance(p, h, q, m, 1e9, 1)
    return st_f[T.F_DT], st_i


# Every scheme with every effect, and every effect set with the default scheme
# (each combination is a kernel numba compiles, a few seconds each).
CASES = ([(s, ALL, "flow") for s in SCHEMES] + [("hll1", ALL, "material")]
         + [("hll2", e, "flow") for e in EFFECT_SETS[:-1]]
         + [("hll2", ALL, "material"), ("hll2-rk2", ALL, "material")]
         + [("hll2", ALL + ["consolidation"], "material"),
            ("hll2-rk2", ALL + ["consolidation"], "material")])


_problems: dict = {}


def problem(scheme, effects, frame):
    """The Problem of the reference comparison's scene for one kernel (made once)."""
    key = (scheme, tuple(effects), frame)
    if key not in _problems:
        _problems[key] = Problem(load_scene("surge-runout", [
            f"numerics.scheme={scheme}", f"effects={effects}", f"pore_pressure.frame={frame}",
            "numerics.cells=60", "material.fluid_viscosity=0.5",
            # consolidation's D where it is on (rate dt / h^2 from 1e-6 to far above 1)
            "material.hydraulic_diffusivity=1e-2"]))
    return _problems[key]


@pytest.mark.parametrize("scheme,effects,frame", CASES,
                         ids=lambda c: c if isinstance(c, str) else "+".join(c) or "none")
@pytest.mark.slow
@given(data=st.data())
def test_step_matches_numpy_reference(scheme, effects, frame, data):
    """One step of the compiled kernel equals the NumPy reference on any nearly dry state."""
    p = problem(scheme, effects, frame)
    h, q, lh = data.draw(nearly_dry_states(p.n, p.h_dry), label="state")
    P = params(p, scheme, effects, frame)
    wet = np.nonzero(h[2:-2] > 0)[0]
    a, b = max(2, wet[0] + 2 - 2), min(p.n + 1, wet[-1] + 2 + 2)
    he, qe, me, dte = ref.step(h, q, lh, p.x, P, a, b)
    hk, qk, mk = h.copy(), q.copy(), lh.copy()
    dtk, st_i = one_step(p, hk, qk, mk)
    assert st_i[T.I_STATUS] != T.ST_FAILED
    assert dtk == pytest.approx(dte, rel=1e-12)
    s = slice(2, -2)
    np.testing.assert_allclose(hk[s], he[s], rtol=1e-11, atol=1e-14)
    np.testing.assert_allclose(qk[s], qe[s], rtol=1e-10, atol=1e-13)
    if frame == "material":
        np.testing.assert_allclose(mk[s], me[s], rtol=1e-11, atol=1e-14)
    assert np.all(hk[s] >= 0.0)
    # a dry cell (h <= h_dry) never carries momentum
    assert np.all(qk[s][hk[s] <= p.h_dry] == 0.0)


# What only each effect or scheme calls: a piece of the stepper or a plug-in.  numba
# inlines none of them (solver.kernels.physics says why), and with LLVM's optimisation
# off (NUMBA_OPT=0) LLVM inlines none either, so the compiled module holds every
# function the kernel calls, and only those numba kept after it dropped the branches of
# the effects that are off.
OWNED = {
    "bed_friction": ["physics7coulomb", "basal_friction"],
    "viscous": ["physics12viscous_drag"],
    "curvature": ["physics19normal_acceleration"],
    "earth_pressure": ["physics7earth_k", "physics11ramp_window", "physics16neighbour_weight",
                       "ramp7run_end", "ramp8ramp_run"],
    "flow_frame": ["physics17flow_frame_extent", "physics17flow_frame_lambda",
                   "physics8mass_sum"],
    "material_frame": ["lam_face"],
    "consolidation": ["physics11consolidate", "drain"],
    "hancock": ["predict"],
    "rk2": ["reconstruct"],
    "gate": ["gate_blend", "gate_fraction"],
}
# every effect, frame, gate and integrator both on and off, in four compiles (each ~16 s):
# nothing, first order; all five effects, flow frame, SSP-RK2; all with consolidation, the
# material frame and the gate, Hancock
IR_CASES = [([], "hll2", "flow", False), (["viscous"], "hll1", "flow", False),
            (ALL, "hll2-rk2", "flow", False), (ALL + ["consolidation"], "hll2", "material", True)]
IR_SCRIPT = """
import json, re, sys
from solver.scene import load_scene
from solver.simulate import run
from solver.kernels.stepper import make_stepper
out = []
for eff, scheme, frame, gate in json.loads(sys.argv[1]):
    ov = [("effects", eff), ("numerics.scheme", scheme), ("pore_pressure.frame", frame),
          ("numerics.t_end", 0.05), ("output.times", [0.05]), ("material.fluid_viscosity", 0.5),
          ("material.hydraulic_diffusivity", 1e-3)]
    if gate:
        ov.append(("release.gate", {"start": 0.01, "duration": 0.02}))
    run(load_scene("surge-runout", ov), progress=lambda m: None)
    adv = make_stepper(eff, scheme, frame, gate=gate).advance
    ir = adv.inspect_llvm(adv.signatures[0])
    out.append(sorted(set(re.findall(r'(?:define|declare)[^@]*@"?([^"(]+)', ir))))
print(json.dumps(out))
"""


@pytest.mark.slow
def test_effects_not_compiled_in(tmp_path):
    """An effect that is off is not in the compiled kernel: its functions are not in the IR.

    Read from the LLVM IR of the whole compiled stepper, compiled afresh without
    optimisation (see OWNED), for
    effect sets and schemes that switch each effect both ways.
    """
    env = dict(os.environ, NUMBA_OPT="0", NUMBA_CACHE_DIR=str(tmp_path))
    res = subprocess.run([sys.executable, "-c", IR_SCRIPT, json.dumps(IR_CASES)], env=env,
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-3000:]
    for (effects, scheme, frame, gate), names in zip(IR_CASES, json.loads(res.stdout), strict=True):
        pore = "pore_pressure" in effects
        on = set(effects) | {"hancock" if SCHEMES[scheme][1] == "hancock" else "rk2"}
        if gate:
            on.add("gate")
        if pore:
            on.add("material_frame" if frame == "material" else "flow_frame")
        if "bed_friction" not in effects:
            on.discard("curvature")  # curvature acts through friction's normal stress only
        ours = [n for n in names if "solver7kernels" in n]
        # (every kernel calls desingularise; numba inlines the face fluxes: physics.POINT)
        assert any("advance" in n for n in ours) and any("desingularise" in n for n in ours)
        for what, marks in OWNED.items():
            for mark in marks:
                found = any(mark in n for n in ours)
                assert found == (what in on), (effects, scheme, frame, what, mark, found)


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
    """Coulomb friction then drag: never reverses, never speeds up, the closed form."""
    rng = np.random.default_rng(3)
    for _ in range(2000):
        qs, h, dt, tau, nu = rng.normal(0, 1), rng.uniform(1e-9, 1), rng.uniform(1e-5, 0.1), \
            rng.uniform(0, 10), rng.uniform(0, 1)
        r = ph.viscous_drag(ph.coulomb(qs, h, dt, tau), h, dt, nu)
        assert r * qs >= 0.0 and abs(r) <= abs(qs)
        expect = 0.0 if abs(qs) <= dt * tau * h else \
            math.copysign(abs(qs) - dt * tau * h, qs) / (1 + dt * nu / h ** 2)
        assert r == pytest.approx(expect, rel=1e-12, abs=1e-300)
    assert ph.coulomb(0.3, 0.5, 0.01, 0.0) == 0.3 and ph.viscous_drag(0.3, 0.5, 0.01, 0.0) == 0.3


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


def test_minmod_against_reference():
    """The second-order schemes' limiter (the only one: the schemes of options.SCHEMES)."""
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=1000), rng.normal(size=1000)
    a[:50] = 0.0
    got = np.array([ph.minmod(x, y) for x, y in zip(a, b, strict=True)])
    np.testing.assert_allclose(got, ref.limiter("minmod", a, b), rtol=1e-14, atol=0)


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
    """A kernel compiled afresh and the same kernel loaded from the cache agree to the bit,
    and only the run that compiles says so.

    (With the fast-math flags contract/reassoc they did not agree, which broke exact
    reruns of study samples between workers that compiled and processes that loaded.)
    The first process, on an empty numba cache, prints the progress line of the compile
    to stderr (the run's default progress); the second, which loads the kernel from the
    cache, prints none.
    """
    code = ("import json; from solver.scene import load_scene; from solver.simulate import run; "
            "from solver.kernels.stepper import make_stepper; "
            "s = load_scene('usgs-flume-1995', ['material.phi_bed_deg=26.3', "
            "'pore_pressure.body=0.77', 'numerics.cells=300']); "
            "r = run(s); "
            "st = make_stepper(s.effects, 'hll2', 'flow').advance.stats; "
            "print(json.dumps([sum(st.cache_hits.values()), sum(st.cache_misses.values())])); "
            "print(json.dumps([r.arrival.tolist(), r.peak.tolist(), r.depth.sum()]))")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    runs = [subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                           check=True) for _ in range(2)]
    out = [r.stdout.splitlines() for r in runs]
    assert out[0][0] == "[0, 1]"  # the first process compiled the kernel into the fresh cache
    assert out[1][0] == "[1, 0]"  # the second loaded it
    assert out[0][1] == out[1][1]
    line = ("compiling the kernel for effects bed_friction, pore_pressure, earth_pressure, "
            "curvature (hll2), once; about ")
    assert runs[0].stderr.count(line) == 1, runs[0].stderr[-2000:]
    assert "compiling" not in runs[1].stderr, runs[1].stderr[-2000:]
