"""The consolidation effect: lam relaxing towards hydrostatic at Terzaghi's slowest rate.

Model (solver.kernels.physics.consolidate): the excess of the material's lam
over lam_h = rho_f / rho decays at (pi^2 / 4) D / h^2 at each cell's depth,
taken by the exact exponential over each step.  Checked here: a uniform layer
at rest against the exact solution, D -> 0 equal to the material frame bit for
bit, mass, ``effects: auto``'s choice and its numbers, and the input errors
(lam in [0, 1] after every step on hard cases: tests/test_hard_cases.py).
"""

import math
import subprocess
import sys

import drive
import numpy as np
import pytest

from solver import dataset
from solver.errors import InputError
from solver.kernels import layout as T
from solver.scene import load_scene
from solver.simulate import Problem, run

# Every run here has these effects, or OFF: each is one compiled kernel per scheme, and
# a compile takes tens of seconds (the curvature's term, kappa v^2, is 0 on a straight
# bed, so the flat and straight scenes need no kernel of their own): 6 kernels in all
ON = ["bed_friction", "pore_pressure", "earth_pressure", "curvature", "consolidation"]
OFF = ON[:-1]
#: surge-runout with a body above hydrostatic (lam_h = 1000 / 2000 = 0.5), so there is an
#: excess to relax (its own body, 0.4, is below it and would not change)
WET = ["pore_pressure.body=0.9"]


def quiet(msg):
    pass


# ------------------------------------------------------------- the exact solution

def test_uniform_layer_at_rest_relaxes_as_the_exact_exponential():
    """A uniform layer at rest on a flat bed: lam(t) = lam_h + (lam0 - lam_h) exp(-r t).

    r = (pi^2 / 4) D / h^2.  Every cell and the open end's ghosts hold the same
    depth, so no force acts and the state stays at rest to the bit; the step's
    exact exponential then composes to the exact solution, and the error is
    round-off (observed: below 1e-15; asserted 1e-14).
    """
    D, lam0, h0 = 2.0e-3, 0.95, 0.2
    scene = load_scene("dambreak", ["bed.slope_deg=0", "bed.length=10", "numerics.cells=50",
                                    "gauges=[]",
                                    "pore_pressure.frame=material", f"effects={ON}",
                                    f"material.hydraulic_diffusivity={D}"])
    p = Problem(scene)
    n = p.n
    h = np.full(n + 4, h0)
    q = np.zeros(n + 4)
    lh = lam0 * h
    lam_h = scene.material.lam_hydrostatic
    rate = 0.25 * math.pi ** 2 * D / h0 ** 2
    t, errors = 0.0, []
    for interval in (1.0, 4.0, 10.0, 30.0, 60.0):
        _, st_i, st_f = drive.advance(p, h, q, lh, interval, 10 ** 6)
        assert st_i[T.I_STATUS] == T.ST_TIME and abs(st_f[T.F_T] - interval) < 1e-12
        t += st_f[T.F_T]
        exact = lam_h + (lam0 - lam_h) * math.exp(-rate * t)
        lam = lh[2:-2] / h[2:-2]
        errors.append(np.abs(lam - exact).max())
        assert np.all(h == h0) and np.all(q == 0.0)  # at rest, to the bit
    assert max(errors) < 1.0e-14, errors
    # and it did relax: 0.45 of excess at the start, 105 s = 6.5 e-folding times later
    assert lam[0] - lam_h < 0.01 * (lam0 - lam_h)


HEAP = ["pore_pressure.frame=material", "pore_pressure.head=0.6", "pore_pressure.body=0.6",
        "release.aspect_ratio=0.02", f"effects={ON}", "material.hydraulic_diffusivity=1e-3"]


@pytest.mark.parametrize("scheme", ["hll2", "lagrangian"])
def test_heap_at_rest_drains_as_the_exact_exponential(scheme):
    """A heap that friction holds (static-heap, lam 0.6): not one bit of depth moves, and
    each cell's (element's) lam follows lam_h + (0.6 - lam_h) exp(-(pi^2/4) D t / h^2).

    Draining lowers lam, which only raises friction, so rest stays rest.  At t = 0 and
    at t_end, where a step ends, the error is round-off (observed 2.3e-14 of the initial
    excess with hll2, 1.9e-14 lagrangian; asserted 1e-13); a snapshot inside a step is
    the linear interpolation between its ends (observed at most 8.2e-6 at 1 and 3 s;
    asserted 1e-4).
    """
    times = [0.0, 1.0, 3.0, 10.0]
    scene = load_scene("static-heap", HEAP + [f"numerics.scheme={scheme}",
                                              f"output.times={times}"])
    r = run(scene, quiet)
    assert np.array_equal(r.depth[-1], r.depth[0]) and np.all(r.velocity == 0.0)
    lam_h = scene.material.lam_hydrostatic
    rate = scene.material.consolidation_rate
    if scheme == "lagrangian":
        h = r.nodes["area"] / np.diff(r.nodes["x"][0])
        lam = r.nodes["lam"]
    else:
        wet = r.depth[0] > scene.numerics.h_dry
        h, lam = r.depth[0][wet], r.pore_ratio[:, wet]
    for k, t in enumerate(times):
        exact = lam_h + (0.6 - lam_h) * np.exp(-rate * t / h ** 2)
        err = np.abs(lam[k] - exact).max() / (0.6 - lam_h)
        assert err < (1e-13 if t in (0.0, times[-1]) else 1e-4), (t, err)
    assert lam[-1].min() < 0.55  # it drained: the thin edges to lam_h, the middle by ...


def test_below_hydrostatic_is_left_alone():
    """lam at or below rho_f / rho does not change (no fluid drains into a dry head)."""
    from solver.kernels.physics import consolidate

    for lam in (0.0, 0.3, 0.5):
        assert consolidate(lam * 0.1, 0.1, 0.5, 1.0e3, 1.0) == lam * 0.1
    # above it: the exact exponential, and never below lam_h (the stiff limit)
    assert consolidate(0.09, 0.1, 0.5, 1.0e9, 1.0) == pytest.approx(0.05, rel=1e-15)
    r = 0.25 * math.pi ** 2 * 1e-3
    assert consolidate(0.09, 0.1, 0.5, r, 2.0) == pytest.approx(
        0.1 * (0.5 + 0.4 * math.exp(-r * 2.0 / 0.01)), rel=1e-15)


# ------------------------------------------------------------------ D -> 0

def _variables(result, scene):
    ds = dataset.to_dataset(result, {})
    return {k: ds[k].values for k in ds.data_vars}


@pytest.mark.parametrize("scheme", ["hll2", "hll2-rk2", "lagrangian"])
def test_vanishing_diffusivity_is_the_material_frame_bit_for_bit(scheme):
    """D = 1e-300 m2/s: every variable of the run dataset equals the run without the effect."""
    base = WET + [f"numerics.scheme={scheme}", "output.times=[1, 2, 3, 5, 8, 12]"]
    off = load_scene("surge-runout", base + [f"effects={OFF}"])
    on = load_scene("surge-runout", base + [f"effects={ON}",
                                            "material.hydraulic_diffusivity=1e-300"])
    a, b = run(off, quiet), run(on, quiet)
    assert "consolidation" in b.summary["effects"]
    va, vb = _variables(a, off), _variables(b, on)
    assert va.keys() == vb.keys() and "pore_pressure_ratio" in va
    for k in va:
        assert np.array_equal(va[k], vb[k], equal_nan=True), k
    assert a.summary["steps"] == b.summary["steps"] and a.summary["t_stop"] == b.summary["t_stop"]
    # the test sees lam: the body's 0.9 is carried, and relaxes with a real D
    assert a.pore_ratio.max() == pytest.approx(0.9, abs=1e-3)


# lam in [0, 1] after every step on hard cases (a 10 cm thin tail, a micrometre layer,
# wet/dry fronts at the largest D, the flume's surge), with mass to round-off:
# tests/test_hard_cases.py, its consolidation cases (test_lam_in_unit_interval)


def test_mass_conserved_and_lam_falls():
    """surge-runout with D = 1e-2 m2/s: mass exact, the body's lam falls towards 0.5."""
    r = run(load_scene("surge-runout", WET + [f"effects={ON}",
                                              "material.hydraulic_diffusivity=1e-2"]), quiet)
    m = r.summary["mass"]
    assert m["relative_error"] < 1e-13, m
    top = r.pore_ratio.max(axis=1)
    assert np.all(np.diff(top) < 0.0) and top[-1] < 0.51 and top[-1] >= 0.5, top


# --------------------------------------------------------------- effects: auto

def test_auto_turns_it_on_by_the_consolidation_time():
    """On where t_end / (H^2 / D) >= 0.01 (H the release height), with the numbers."""
    on = load_scene("surge-runout", ["material.hydraulic_diffusivity=1e-2"])
    H, t_end = on.release_height, on.numerics.t_end
    assert "consolidation" in on.effects
    assert on.term_scales["consolidation"] == pytest.approx(t_end * 1e-2 / H ** 2)
    assert ">= 0.01" in on.reasons["consolidation"]
    assert f"{H * H / 1e-2:.3g} s" in on.reasons["consolidation"]
    # 100 times slower: t_end / T_c = 0.0033 < 0.01
    off = load_scene("surge-runout", ["material.hydraulic_diffusivity=1e-4"])
    assert "consolidation" not in off.effects and "< 0.01" in off.reasons["consolidation"]
    # the seed's flume (flow frame) and a scene without D run the seed's model
    flume = load_scene("usgs-flume-1995", ["material.hydraulic_diffusivity=1e-2"])
    assert "consolidation" not in flume.effects and "flow" in flume.reasons["consolidation"]
    plain = load_scene("surge-runout")
    assert "consolidation" not in plain.effects
    assert plain.reasons["consolidation"] == "material.hydraulic_diffusivity is not given"
    assert plain.term_scales["consolidation"] == 0.0
    # field scale: a 10 m deep release of 1e6 m3 with a sandy D of 1e-3 m2/s, 600 s
    field = load_scene("surge-runout", ["release.volume=1e6", "release.width=50",
                                        "release.aspect_ratio=0.05", "bed.segments=[{length: "
                                        "2000, slope_deg: 30}]", "numerics.t_end=600",
                                        "output.times=[600]",
                                        "material.hydraulic_diffusivity=1e-3"])
    assert field.release_height > 10 and "consolidation" not in field.effects


def test_summary_reports_reason_and_scale():
    s = run(load_scene("surge-runout", WET + ["material.hydraulic_diffusivity=0.1",
                                              "numerics.t_end=1", "output.times=[1]"]),
            quiet).summary
    assert "consolidation" in s["effects"]
    assert s["term_scales"]["consolidation"] > 0.01
    assert "T_c = H^2 / D" in s["effects_reason"]["consolidation"]


# ------------------------------------------------------------------- input errors

D_KEY = "material.hydraulic_diffusivity"
ERRORS = [
    ([f"{D_KEY}=-1e-3"], D_KEY, "-0.001", "(0, 10000] m2/s"),
    ([f"{D_KEY}=0"], D_KEY, "0", "(0, 10000] m2/s"),
    ([f"{D_KEY}=abc"], D_KEY, "'abc'", "(0, 10000] m2/s"),
    ([f"{D_KEY}=.inf"], D_KEY, "inf", "(0, 10000] m2/s"),
    ([f"{D_KEY}=1e5"], D_KEY, "100000", "(0, 10000] m2/s"),
    ([f"effects={ON}"], D_KEY, "None", "required when effects include consolidation"),
    ([f"effects={ON}", f"{D_KEY}=1e-3", "pore_pressure.frame=flow"], "pore_pressure.frame",
     "'flow'", "'material' when effects include consolidation"),
    (["effects=[bed_friction, consolidation]", f"{D_KEY}=1e-3"], "effects",
     "consolidation", "a list with pore_pressure"),
    ([f"effects={ON}", f"{D_KEY}=1e-3", "material.fluid_density=2500"],
     "material.fluid_density", "2500", "at most material.density = 2000 kg/m3"),
    (["material.fluid_density=100"], "material.fluid_density", "100", "[500, 3000] kg/m3"),
    # chosen by auto where rho_f > rho: refused, not dropped
    ([f"{D_KEY}=1e-2", "material.fluid_density=2500"], "material.fluid_density", "2500",
     "chosen by effects: auto"),
]


@pytest.mark.parametrize("overrides,key,value,allowed", ERRORS,
                         ids=[f"{e[1]}={e[2]}" for e in ERRORS])
def test_input_errors_name_key_value_and_allowed(overrides, key, value, allowed):
    with pytest.raises(InputError) as e:
        load_scene("surge-runout", overrides)
    msg = str(e.value)
    assert msg.startswith(f"{key}: got "), msg
    assert value in msg and allowed in msg, msg


def test_cli_refuses_bad_diffusivity_with_exit_2():
    res = subprocess.run([sys.executable, "-m", "solver", "run", "surge-runout", "--set",
                          f"{D_KEY}=-1"], capture_output=True, text=True)
    assert res.returncode == 2, res.stderr
    assert D_KEY in res.stderr and "-1" in res.stderr and "(0, 10000] m2/s" in res.stderr
