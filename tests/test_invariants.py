"""Invariants that need no stored data: mass, positivity, rest, no creep."""

import numpy as np
import pytest

from solver.kernels.options import SCHEMES
from solver.scene import list_scenes, load_scene
from solver.simulate import run

SCENES = [n for n, _ in list_scenes()]


@pytest.mark.parametrize("name", SCENES)
def test_every_scene_mass_and_positivity(name):
    r = run(load_scene(name), progress=lambda m: None)
    s = r.summary
    assert s["mass"]["relative_error"] < 1e-13, s["mass"]
    assert s["mass"]["clipped"] < 1e-12 * s["mass"]["initial"]
    assert np.all(r.depth >= 0.0)
    assert np.all(np.isfinite(r.depth)) and np.all(np.isfinite(r.velocity))
    assert np.all(r.velocity[r.depth == 0.0] == 0.0)
    lam = r.pore_ratio
    assert np.all((lam >= 0.0) & (lam <= 1.0))


def test_flume_mass_with_outflow():
    s = run(load_scene("usgs-flume-1995"), progress=lambda m: None).summary
    m = s["mass"]
    assert m["outflow"] > 0.5 * m["initial"]  # most of it leaves the 109 m bed
    assert abs(m["final"] + m["outflow"] - m["initial"]) < 1e-13 * m["initial"]


@pytest.mark.slow
@pytest.mark.parametrize("scheme", list(SCHEMES))
def test_stable_heap_exactly_at_rest(scheme):
    """Surface slopes below the friction threshold: the heap does not move at all.

    On the dam break's kernel (pore pressure on, at lam = 0 it changes nothing), which
    every scheme compiles for test_exact.py anyway: a compiled kernel fewer per scheme
    (the heap's own kernel, hll2's, runs in test_every_scene_mass_and_positivity).
    """
    s = load_scene("static-heap", [f"numerics.scheme={scheme}",
                                   "effects=[bed_friction, pore_pressure, earth_pressure]"])
    r = run(s, progress=lambda m: None)
    assert r.summary["steps"] > 1000
    assert np.array_equal(r.depth[-1], r.depth[0])
    assert np.all(r.velocity == 0.0)


def test_unstable_heap_moves():
    """The same heap on a slope steeper than the bed friction angle slides."""
    r = run(load_scene("static-heap", ["bed.slope_deg=32", "numerics.t_end=1.0",
                                       "output.times=[0.0, 1.0]"]), progress=lambda m: None)
    assert np.abs(r.velocity[-1]).max() > 1.0


def test_stopped_deposit_does_not_creep():
    """Run ten times longer than it took to stop: not one bit changes."""
    base = load_scene("surge-runout")
    t_stop = run(base, progress=lambda m: None).summary["t_stop"]
    assert run(base, progress=lambda m: None).summary["stopped"]
    t_end = 10 * t_stop
    s = load_scene("surge-runout", ["numerics.early_stop=false", f"numerics.t_end={t_end}",
                                    f"output.times=[{1.1 * t_stop}, {t_end}]"])
    r = run(s, progress=lambda m: None)
    assert np.all(r.velocity == 0.0)
    assert np.array_equal(r.depth[0], r.depth[1])
    # and the early stop gives the same deposit as stepping on to the end
    e = run(load_scene("surge-runout", [f"numerics.t_end={t_end}", f"output.times=[{t_end}]"]),
            progress=lambda m: None)
    assert np.array_equal(e.depth[-1], r.depth[-1])


@pytest.mark.slow
def test_off_equals_neutral_viscous():
    """viscous off equals viscous on with mu = 0 (and hence mu* = 0), to round-off.

    (The scene's own effects, with and without viscous: the kernels of the other tests.)
    """
    a = run(load_scene("surge-runout", ["effects=[bed_friction, pore_pressure, earth_pressure, "
                                        "curvature]", "material.fluid_viscosity=0"]),
            progress=lambda m: None)
    b = run(load_scene("surge-runout", ["effects=[bed_friction, pore_pressure, earth_pressure, "
                                        "curvature, viscous]", "material.fluid_viscosity=0"]),
            progress=lambda m: None)
    np.testing.assert_allclose(a.depth, b.depth, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.velocity, b.velocity, rtol=0, atol=1e-12)


def test_off_equals_neutral_earth_pressure(monkeypatch):
    """earth_pressure off equals k_a = k_p = 1, to round-off."""
    from solver import schema

    off = run(load_scene("usgs-flume-1995", ["effects=[bed_friction, pore_pressure]"]),
              progress=lambda m: None)
    scene_on = load_scene("usgs-flume-1995", ["effects=[bed_friction, pore_pressure, "
                                              "earth_pressure]"])
    # the scene's k_a, k_p (Material.earth_pressure_k) come from here
    monkeypatch.setattr(schema, "earth_pressure_coefficients", lambda pi, pb: (1.0, 1.0))
    on = run(scene_on, progress=lambda m: None)
    assert on.summary["k_a"] == 1.0
    np.testing.assert_allclose(on.depth, off.depth, rtol=0, atol=1e-10)
    np.testing.assert_allclose(on.arrival, off.arrival, rtol=1e-10)


def test_auto_effects_follow_the_scaling():
    f = load_scene("usgs-flume-1995")
    assert f.effects == ("bed_friction", "pore_pressure", "earth_pressure", "curvature")
    assert f.term_scales["viscous"] < 1e-6 and f.term_scales["longitudinal"] == pytest.approx(0.3)
    assert "viscous" in load_scene("usgs-flume-1995", ["material.fluid_viscosity=50"]).effects
    assert "pore_pressure" not in load_scene("granular-avalanche").effects
    assert "curvature" not in load_scene("dambreak", ["effects=auto"]).effects
    # consolidation: off without a diffusivity, off in the flow frame (the flume), on where
    # t_end / (H^2 / D) >= 0.01 (tests/test_consolidation.py)
    assert "consolidation" not in f.effects and f.term_scales["consolidation"] == 0.0
    assert "consolidation" in load_scene("surge-runout",
                                         ["material.hydraulic_diffusivity=1e-2"]).effects

