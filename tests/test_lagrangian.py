"""The Lagrangian scheme (numerics.scheme: lagrangian) against exact solutions."""

import math

import layers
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
    return layers.long_layer(LAG + overrides)


def test_rigid_slide_acceleration():
    """The interior of an unstable uniform layer slides at
    a = g sin th - g cos th (1 - lam) tan phi."""
    s = long_layer(["numerics.t_end=1.0", "output.times=[0.5, 1.0]"])
    r = run(s, progress=lambda m: None)
    a = slide_acceleration(math.radians(35), 0.7 * math.tan(math.radians(30)))
    u = r.nodes["velocity"]
    n = u.shape[1]
    mid = slice(n // 4, 3 * n // 4)
    for k, t in enumerate(r.times):
        np.testing.assert_allclose(u[k, mid], a * t, rtol=1e-10)


def test_static_heap_stays_exactly_at_rest():
    """A heap below its friction threshold does not move at all: every node, to the bit.

    (On the dam break's kernel: pore pressure on, at the heap's lam = 0 it changes
    nothing; a compiled kernel fewer.)
    """
    r = run(load_scene("static-heap", LAG + ["effects=[bed_friction, pore_pressure, "
                                             "earth_pressure]"]), progress=lambda m: None)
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


# (with the flume's effects: pore pressure at the avalanche's lam = 0 changes nothing, and
# the Lagrangian kernel of those effects is compiled for the other tests anyway)
FLUME_EFFECTS = "effects=[bed_friction, pore_pressure, earth_pressure, curvature]"
CROSS = ["granular-avalanche", "--set", "numerics.scheme=lagrangian", "--set",
         "numerics.elements=20", "--set", "numerics.cfl=0.99", "--set", FLUME_EFFECTS]


def test_crossing_nodes_end_the_run_with_exit_3_saying_when_and_where():
    """A step too long for the elements (cfl 0.99 on the dry cap: at the default cfl the
    same run ends normally) lets two nodes cross; the program exits 3, names the element,
    the time and the place, and prints no summary and no traceback."""
    import re
    import subprocess
    import sys

    ok = run(load_scene("granular-avalanche", LAG + ["numerics.elements=20", FLUME_EFFECTS]),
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


def test_viscous_layer_with_artificial_viscosity_does_not_pile_at_the_wall():
    """liquefied-viscous with nu_a = 0.02: the tail runs back to the upslope wall. When the
    viscosity held the end nodes' velocities fixed (no reaction), the pile at the wall grew
    to 300 m depth from 0.05 m and dt fell to 1e-7 s (3.4 million steps by t = 0.77 s,
    measured); with no flux through a free end it takes 94 steps to 6 s (measured) and no
    element deepens, and the front reaches the 2 m gauge with hll2's (4.145 s, measured)."""
    sets = ["numerics.scheme=lagrangian", "numerics.artificial_viscosity=0.02",
            "output.times=[0.5, 1, 2, 4, 6]"]
    s = load_scene("liquefied-viscous", sets)
    r = run(s, progress=lambda m: None)
    assert r.summary["t_stop"] == 6.0 and r.summary["steps"] < 1000
    x = r.nodes["x"]
    h = r.nodes["area"][None, :] / np.diff(x, axis=1)
    assert h.max() < 1.01 * s.release_height
    ref = run(load_scene("liquefied-viscous", []), progress=lambda m: None)
    assert r.arrival[0] == pytest.approx(ref.arrival[0], rel=0.02)


ORDER_SCRIPT = """
import sys
from solver.scene import load_scene
from solver.simulate import run
for name in sys.argv[1:]:
    s = load_scene(name, ["numerics.scheme=lagrangian", "numerics.elements=50"])
    print(name, repr(float(run(s, progress=lambda m: None).arrival[0])))
"""


@pytest.mark.slow
def test_cached_kernels_of_two_choices_in_one_process_stay_apart(tmp_path):
    """The stepper for liquefied-viscous cached by one process, loaded by another that has
    just compiled the dam break's: it must still be its own code (before, numba's symbols
    of the two choices coincided and it ran without its drag: 1.30 s at 2 m, not 4.23 s)."""
    import os
    import subprocess
    import sys

    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"))

    def arrivals(*scenes):
        p = subprocess.run([sys.executable, "-c", ORDER_SCRIPT, *scenes], env=env,
                           capture_output=True, text=True, check=True)
        return dict(line.split() for line in p.stdout.splitlines())

    alone = arrivals("liquefied-viscous")  # compiled and cached
    after = arrivals("dambreak", "liquefied-viscous")  # the first compiled, this loaded
    assert after["liquefied-viscous"] == alone["liquefied-viscous"]
    assert float(alone["liquefied-viscous"]) > 2 * float(after["dambreak"])  # drag slows it


def test_flow_frame_extent_is_the_finite_volumes():
    """The flow frame lays lam over the extent that holds all but EXTENT_FRACTION of the
    mass at each end, as the finite volumes do (before, the elements used their end nodes,
    and the flume's Lagrangian arrivals at 33 and 67 m ran 0.09 and 0.12 s ahead of hll2's
    at 12,800 cells with 3,200 elements, measured; now 0.03 and 0.05 s)."""
    from solver.kernels import physics
    from solver.kernels.layout import EXTENT_FRACTION
    from solver.lagrangian import flow_extent

    r = run(load_scene("usgs-flume-1995", LAG + ["numerics.t_end=4", "output.times=[2, 4]",
                                                  "numerics.cells=2000"]),
            progress=lambda m: None)
    dx = r.x[1] - r.x[0]
    for k in range(2):
        h = r.depth[k]
        mine = flow_extent(r.nodes["x"][k], r.nodes["area"])
        fv = physics.flow_frame_extent(h, r.x, 0, h.size - 1, float(h.sum()), EXTENT_FRACTION)
        assert mine[0] == pytest.approx(fv[0], abs=dx) and mine[1] == pytest.approx(fv[1], abs=dx)
        assert mine[1] < r.nodes["x"][k][-1]  # the front node's thin tip is left out


def test_a_study_can_name_the_scheme():
    """study.scene_overrides numerics.scheme: lagrangian reaches every run of the study:
    a chunk's outputs are the Lagrangian runs of its rows, not hll2's (checked end to end
    with snakemake on N = 4, 48 runs, and a rerun, by hand: docs/accuracy.md, "The
    Lagrangian scheme beside hll2")."""
    import yaml

    from solver.study.evaluate import run_chunk, scene_for
    from solver.study.testing import prepared, tiny_config

    ov = {"numerics.scheme": "lagrangian", "numerics.elements": 60, "numerics.t_end": 8.0,
          "output.times": [4.0]}
    spec, X = prepared(tiny_config(N=4, scene_overrides=ov))
    names = spec["problem"]["names"]
    out = run_chunk("debrisflow", spec["scene_yaml"], names, X[:2])
    assert list(out["status"]) == ["ok", "ok"]
    for i in range(2):
        s = scene_for(spec["scene_yaml"], names, X[i])
        assert s.numerics.scheme == "lagrangian" and s.numerics.elements == 60
        mine = run(s, progress=lambda m: None)
        np.testing.assert_array_equal(out["arrival_time"][i], mine.arrival)
        fv = run(load_scene(yaml.safe_load(spec["scene_yaml"]),
                            [(k, float(v)) for k, v in zip(names, X[i], strict=True)]
                            + [("numerics.scheme", "hll2")]), progress=lambda m: None)
        assert not np.array_equal(fv.arrival, mine.arrival)


def test_stopping_distance():
    """A layer at v0 onto a slope it cannot slide down: its interior nodes decelerate at
    d = g (mu cos th - sin th), stop for good at v0 / d, after v0^2 / (2 d)."""
    from solver.exact import stopping_distance

    s, v0, th2, mu, d = layers.stopping_layer(LAG)
    r = run(s, progress=lambda m: None)
    t_stop = v0 / d
    x, u = r.nodes["x"], r.nodes["velocity"]
    j = x.shape[1] // 2
    t = r.times
    step = r.summary["t_stop"] / r.summary["steps"] * 4  # a few steps around the stop
    moving = t < t_stop - step
    np.testing.assert_allclose(u[moving, j], v0 - d * t[moving], rtol=1e-9, atol=1e-9)
    assert np.all(u[t > t_stop + step, j] == 0.0)
    x0 = initial_node(s, j)
    assert x[-1, j] - x0 == pytest.approx(stopping_distance(v0, math.radians(th2), mu),
                                          rel=2e-3)


def initial_node(scene, j):
    from solver.lagrangian import initial_elements

    return float(initial_elements(scene, scene.numerics.elements)[0][j])


@pytest.mark.slow
def test_hunt_terminal_velocity():
    """lam = 1, viscous: the middle of the layer tends to v = rho g sin th h^2 / (v_f (m+2) mu)
    from below, monotonically, at the depth it started with."""
    from solver.exact import hunt_velocity

    s = load_scene("liquefied-viscous", LAG + ["output.times=[0.3, 1.0, 4.0]"])
    assert s.effects == ("pore_pressure", "viscous")
    r = run(s, progress=lambda m: None)
    m = s.material
    h = s.release_height
    vt = hunt_velocity(h, math.radians(10), m.fluid_viscosity, m.density, m.fluid_fraction,
                       m.profile_m)
    nu = m.fluid_fraction * (m.profile_m + 2) * m.fluid_viscosity / m.density
    tau = h * h / nu  # the relaxation time, 0.3 s
    n = r.nodes["x"].shape[1]
    v = r.nodes["velocity"][:, n // 2]
    assert np.all(np.diff(v) > 0) and np.all(v < vt)
    # vt is the fixed point of each implicit-drag stage, but Heun's mean of the step's
    # start and its second stage relaxes at (1 + a^2) / 2 = 0.84 a step with
    # a = 1 / (1 + dt / tau) at dt = 0.064 s (exp(-dt / tau) = 0.81): 62 steps leave
    # 2e-5 (measured 1.8e-5), where the finite volumes' one stage leaves 1e-6
    assert v[-1] == pytest.approx(vt, rel=5e-5)
    depth = r.nodes["area"][n // 2] / np.diff(r.nodes["x"][-1])[n // 2]
    assert depth == pytest.approx(h, rel=1e-12)
    # early on, the same slow relaxation: at 0.3 s (one tau) 12 % below the exact
    # vt (1 - exp(-t / tau)) at cfl 0.45 (measured 0.285 against 0.323 m/s), and the
    # gap closes with dt (cfl 0.1: predicted 2.7 %)
    exact = vt * (1 - math.exp(-0.3 / tau))
    assert v[0] == pytest.approx(exact, rel=0.15) and v[0] < exact
    fine = run(load_scene("liquefied-viscous", LAG + ["output.times=[0.3]", "numerics.t_end=0.3",
                                                      "numerics.cfl=0.1"]),
               progress=lambda m: None)
    assert fine.nodes["velocity"][0, n // 2] == pytest.approx(exact, rel=0.04)
