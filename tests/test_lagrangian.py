"""The Lagrangian scheme (numerics.scheme: lagrangian, issue 11) against exact solutions."""

import math

import numpy as np
import pytest

from solver.accuracy.solutions import exact_solution_for, l1_error
from solver.exact import slide_acceleration
from solver.scene import load_scene
from solver.simulate import run

LAG = ["numerics.scheme=lagrangian"]


def dambreak_error(elements):
    s0 = load_scene("dambreak", LAG + [f"numerics.elements={elements}",
                                       "numerics.artificial_viscosity=0"])
    ex = exact_solution_for(s0)
    s = load_scene("dambreak", LAG + [f"numerics.elements={elements}",
                                      "numerics.artificial_viscosity=0",
                                      f"numerics.t_end={ex.t}", f"output.times=[{ex.t}]"])
    return l1_error(run(s, progress=lambda m: None), ex)


@pytest.mark.slow
def test_dambreak_converges_to_the_generalised_mangeney_solution():
    """Friction, lam = 0.3 and k_a on 35 deg: the L1 error falls at first order."""
    e = [dambreak_error(n) for n in (100, 200, 400)]
    assert e[2] < 0.004  # 0.25 % of the mass at 400 elements (measured)
    orders = [math.log2(e[k] / e[k + 1]) for k in range(2)]
    assert min(orders) > 0.8, (e, orders)


def long_layer(overrides):
    base = ["release.shape=rectangle", "release.volume=4.0", "release.width=1.0",
            "release.aspect_ratio=0.0025", "bed.length=60", "numerics.cells=1000",
            "gauges=[]", "material.fluid_viscosity=0", "numerics.early_stop=false"]
    return load_scene("dambreak", LAG + base + overrides)


def test_rigid_slide_acceleration():
    """The interior of an unstable uniform layer slides at a = g sin th - g cos th (1 - lam) tan phi."""
    s = long_layer(["numerics.t_end=1.0", "output.times=[0.5, 1.0]"])
    r = run(s, progress=lambda m: None)
    a = slide_acceleration(math.radians(35), 0.7 * math.tan(math.radians(30)))
    u = r.nodes["velocity"]
    n = u.shape[1]
    mid = slice(n // 4, 3 * n // 4)
    for k, t in enumerate(r.times):
        np.testing.assert_allclose(u[k, mid], a * t, rtol=1e-10)


def test_static_heap_stays_exactly_at_rest():
    """A heap below its friction threshold does not move at all: every node, to the bit."""
    r = run(load_scene("static-heap", LAG), progress=lambda m: None)
    x = r.nodes["x"]
    assert np.array_equal(x[-1], x[0]) and not np.any(r.nodes["velocity"])
    assert np.array_equal(r.depth[-1], r.depth[0])


def test_mass_is_exact_on_the_output_grid():
    """The elements' areas are fixed; integrated onto the grid they give the same mass."""
    r = run(load_scene("usgs-flume-1995", LAG + ["numerics.elements=100", "numerics.t_end=4",
                                                  "output.times=[0, 2, 4]"]),
            progress=lambda m: None)
    m = r.summary["mass"]
    assert m["relative_error"] < 1e-13
    dx = r.x[1] - r.x[0]
    for k in range(r.times.size):
        assert r.depth[k].sum() * dx == pytest.approx(m["initial"], rel=1e-13)


CROSS = ["granular-avalanche", "--set", "numerics.scheme=lagrangian", "--set",
         "numerics.elements=20", "--set", "numerics.cfl=0.99"]


def test_crossing_nodes_end_the_run_with_exit_3_saying_when_and_where():
    """A step too long for the elements (cfl 0.99 on the dry cap: at the default cfl the
    same run ends normally) lets two nodes cross; the program exits 3, names the element,
    the time and the place, and prints no summary and no traceback."""
    import re
    import subprocess
    import sys

    ok = run(load_scene("granular-avalanche", LAG + ["numerics.elements=20"]),
             progress=lambda m: None)
    assert ok.summary["t_end"] > 0
    p = subprocess.run([sys.executable, "-m", "solver", "run", *CROSS, "--json"],
                       capture_output=True, text=True)
    assert p.returncode == 3, p.stderr
    assert p.stdout == ""
    assert "Traceback" not in p.stderr
    m = re.search(r"elements crossed \(element (\d+) inverted\) at t = ([0-9.e+-]+) s, "
                  r"x = ([0-9.e+-]+) m, after (\d+) steps", p.stderr)
    assert m, p.stderr
    j, t, x = int(m.group(1)), float(m.group(2)), float(m.group(3))
    s = load_scene("granular-avalanche", LAG)
    assert 0 <= j < 20 and 0 < t < s.numerics.t_end
    assert -s.release_length <= x <= s.bed_end  # a place on the bed
    assert p.stderr.count("\n") == 1  # one line
