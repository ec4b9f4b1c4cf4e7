"""Scenes that the exact-solution tests of both schemes share (test_exact.py,
test_lagrangian.py)."""

import math

from solver.scene import load_scene


def long_layer(overrides):
    """A long thin uniform layer (4 m3 over 60 m of bed), the rigid slide's and the stop's."""
    base = ["release.shape=rectangle", "release.volume=4.0", "release.width=1.0",
            "release.aspect_ratio=0.0025", "bed.length=60", "numerics.cells=1000",
            "gauges=[]", "material.fluid_viscosity=0", "numerics.early_stop=false"]
    return load_scene("dambreak", base + overrides)


def stopping_layer(overrides=()):
    """A layer at v0 onto a slope it cannot slide down: (scene, v0, th2, mu, d).

    v0 (m/s), the slope th2 (deg), mu = tan(phi_bed) and the deceleration
    d = g (mu cos th2 - sin th2) (m/s2); snapshots every 0.01 s to 3 s.
    """
    v0, th2 = 5.0, 5.0
    times = [round(0.01 * i, 2) for i in range(1, 301)]
    # (pore pressure on at lam = 0, where it changes nothing: the dam break's kernel, which
    # both schemes compile for their other tests)
    s = long_layer([f"bed.slope_deg={th2}", "pore_pressure.head=0", "pore_pressure.body=0",
                    "effects=[bed_friction, pore_pressure, earth_pressure]",
                    "material.phi_bed_deg=20", f"release.velocity={v0}",
                    "numerics.t_end=3.0", f"output.times={times}", *overrides])
    mu = math.tan(math.radians(20))
    d = 9.81 * (mu * math.cos(math.radians(th2)) - math.sin(math.radians(th2)))
    return s, v0, th2, mu, d
