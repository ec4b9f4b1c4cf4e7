"""The gate (``release.gate``): the face at x = 0 opens from ``start`` over
``duration``; while it opens the flow through it is limited by the opening fraction.

Each test can fail: the hold test if the closed gate leaked anything (f = 1 always moves
the release onto the bed); the open-at-zero test if the gate's code changed anything at
f = 1; the opening test if the flux were not limited (the ungated run's volume) or not
scaled by the opening (a longer opening passes less); the early-stop test if the at-rest
stop ended the run behind the closed gate.
"""

import numpy as np
import pytest
import yaml

from solver.errors import InputError
from solver.kernels.options import FRAMES, SCHEMES
from solver.scene import load_scene
from solver.simulate import run

FLUME = "usgs-flume-1995"
# D-Claw's flume setup (docs/model.md, "The gate")
MEASURED = "release.gate={start: 0.2, duration: 0.55}"
SMALL = ["numerics.cells=200"]


def quiet(scene):
    return run(scene, progress=lambda m: None)


def on_bed(r, dx):
    """Volume per unit width (m2) on the bed (x > 0) at each snapshot."""
    return r.depth[:, r.x > 0.0].sum(axis=1) * dx


def assert_mass(s, tol=1e-13):
    m = s["mass"]
    assert m["relative_error"] < tol, m
    assert m["clipped"] < 1e-12 * m["initial"], m


@pytest.mark.parametrize("scheme", list(SCHEMES))
def test_closed_gate_holds_the_release(scheme):
    """A gate that opens after t_end: nothing reaches the bed, to the bit; mass conserved."""
    sc = load_scene(FLUME, SMALL + [f"numerics.scheme={scheme}", "numerics.t_end=3",
                                    "output.times=[0.5, 1, 2, 3]",
                                    "release.gate={start: 1000, duration: 1}"])
    r = quiet(sc)
    s = r.summary
    bed = r.x > 0.0
    assert np.all(r.depth[:, bed] == 0.0) and np.all(r.velocity[:, bed] == 0.0)
    assert np.all(r.gauge_depth == 0.0) and all(g["arrival_time"] is None for g in s["gauges"])
    assert s["mass"]["outflow"] == 0.0
    assert_mass(s)
    # the release did move (it slumps against the gate): the test holds something that flows
    assert not np.array_equal(r.depth[-1], r.depth[0])
    assert s["t_stop"] == 3.0 and s["status"] == "ok"


@pytest.mark.parametrize("frame", FRAMES)
@pytest.mark.parametrize("scheme", list(SCHEMES))
def test_gate_open_at_zero_is_no_gate(scheme, frame):
    """{start: 0, duration: 0}: open from the start, the run without a gate to the bit."""
    ov = SMALL + [f"numerics.scheme={scheme}", f"pore_pressure.frame={frame}",
                  "numerics.t_end=4", "output.times=[0.25, 0.5, 1, 2, 4]"]
    a = quiet(load_scene(FLUME, ov))
    b = quiet(load_scene(FLUME, ov + ["release.gate={start: 0, duration: 0}"]))
    for k in ("depth", "velocity", "pore_ratio", "gauge_depth", "arrival", "peak"):
        assert np.array_equal(getattr(a, k), getattr(b, k), equal_nan=True), k
    for k in ("steps", "status", "t_stop", "mass"):
        assert a.summary[k] == b.summary[k], k


def test_opening_limits_the_flow():
    """While it opens, less passes than without the gate, and less the slower it opens."""
    # (0.15 s: a snapshot is interpolated within its step, and a step that ends after
    # 0.2 s has its mid-step opening above 0: the steps here are ~0.01 s)
    times = [0.15, 0.3, 0.4, 0.5, 0.6, 0.75, 1.0]
    ov = SMALL + ["numerics.t_end=1.5", f"output.times={times}"]
    free = quiet(load_scene(FLUME, ov))
    dx = load_scene(FLUME, ov).grid().dx
    passed = {}
    arrival = {}
    for duration in (0.3, 0.55, 1.0):
        r = quiet(load_scene(FLUME, ov + [f"release.gate={{start: 0.2, duration: {duration}}}"]))
        assert_mass(r.summary)
        passed[duration] = on_bed(r, dx)
        arrival[duration] = r.summary["gauges"][0]["arrival_time"]
    v_free = on_bed(free, dx)
    assert v_free[0] > 0.0                      # without the gate the flow is out by 0.15 s
    for d, v in passed.items():
        assert v[0] == 0.0, d                   # nothing passes before the gate opens
        assert np.all(v[1:] < v_free[1:]), (d, v, v_free)
        assert arrival[d] > 0.2 and arrival[d] > free.summary["gauges"][0]["arrival_time"]
    # a slower opening passes less by each time during the openings (0.3 to 0.5 s)
    assert np.all(passed[0.3][1:4] > passed[0.55][1:4])
    assert np.all(passed[0.55][1:4] > passed[1.0][1:4])
    assert arrival[0.3] < arrival[0.55] < arrival[1.0]


@pytest.mark.parametrize("scheme", list(SCHEMES))
def test_gated_mass_and_positivity(scheme):
    sc = load_scene(FLUME, SMALL + [f"numerics.scheme={scheme}", MEASURED])
    r = quiet(sc)
    assert_mass(r.summary)
    assert r.summary["mass"]["outflow"] > 0.5 * r.summary["mass"]["initial"]
    assert np.all(r.depth >= 0.0)
    assert np.all(np.isfinite(r.depth)) and np.all(np.isfinite(r.velocity))
    assert np.all((r.pore_ratio >= 0.0) & (r.pore_ratio <= 1.0))


def test_flume_with_the_measured_gate():
    """The flume at its own resolution with the measured opening: later at 2 m than 0.41 s."""
    free = quiet(load_scene(FLUME))
    sc = load_scene(FLUME, [MEASURED])
    r = quiet(sc)
    s = r.summary
    assert_mass(s)
    assert np.all(np.isfinite(r.depth)) and np.all(r.depth >= 0.0)
    t2 = s["gauges"][0]["arrival_time"]
    assert t2 > 0.41 and t2 > free.summary["gauges"][0]["arrival_time"] + 0.2
    assert all(g["arrival_time"] is not None for g in s["gauges"])
    # the shipped scene is the flume with this override, and nothing else
    shipped = load_scene("usgs-flume-1995-gate")
    a, b = shipped.to_dict(), sc.to_dict()
    for d in (a, b):
        d.pop("name"), d.pop("description")
    assert a == b


def test_early_stop_waits_for_the_gate():
    """A heap at rest behind a closed gate on a flat bed is not final: it flows once it opens."""
    scene = {
        "name": "gated-heap", "effects": ["bed_friction", "pore_pressure", "earth_pressure",
                                          "curvature"],
        "bed": {"slope_deg": 0.0, "length": 10.0},
        "material": {"phi_bed_deg": 30.0, "phi_int_deg": 35.0},
        "release": {"shape": "wedge", "volume": 1.0, "width": 1.0, "aspect_ratio": 0.1,
                    "gate": {"start": 1.0, "duration": 0.0}},
        "gauges": [0.5],
        "numerics": {"cells": 200, "t_end": 4.0},
        "output": {"times": [0.0, 0.5, 0.99, 4.0], "depth_threshold": 0.001},
    }
    sc = load_scene(scene)
    assert sc.numerics.early_stop
    r = quiet(sc)
    s = r.summary
    bed = r.x > 0.0
    # at rest behind the gate until it opens, to the bit
    assert np.array_equal(r.depth[1], r.depth[0]) and np.array_equal(r.depth[2], r.depth[0])
    # (the wall holds the cell at the gate: with the open face's pressure alone it would move)
    assert np.all(r.velocity[:3] == 0.0)
    assert np.all(r.depth[:3, bed] == 0.0)
    # ... and not stopped then: after the opening it flows onto the bed
    assert s["t_stop"] > 1.0
    assert r.depth[-1, bed].sum() > 0.0 and s["gauges"][0]["arrival_time"] > 1.0
    assert_mass(s)
    # and once the deposit is at rest with the gate open, the early stop does end the run
    assert s["status"] == "stopped" and s["t_stop"] < 4.0


def test_gate_round_trips():
    """to_dict, YAML, --set of the mapping, of a sub-key and null."""
    sc = load_scene(FLUME, [MEASURED])
    assert sc.release.gate.start == 0.2 and sc.release.gate.duration == 0.55
    d = yaml.safe_load(sc.to_yaml())
    assert d["release"]["gate"] == {"start": 0.2, "duration": 0.55}
    assert load_scene(d).spec == sc.spec
    shipped = load_scene("usgs-flume-1995-gate")
    assert shipped.release.gate == sc.release.gate
    moved = load_scene("usgs-flume-1995-gate", ["release.gate.start=0.3"])
    assert (moved.release.gate.start, moved.release.gate.duration) == (0.3, 0.55)
    assert load_scene("usgs-flume-1995-gate", ["release.gate=null"]).release.gate is None
    both = load_scene(FLUME, ["release.gate.start=0.1", "release.gate.duration=0"])
    assert (both.release.gate.start, both.release.gate.duration) == (0.1, 0.0)
    assert load_scene(FLUME).release.gate is None
    assert load_scene(FLUME).to_dict()["release"]["gate"] is None


@pytest.mark.parametrize("overrides,words", [
    (["release.gate.start=0.2"], ["release.gate.duration", "required"]),
    (["release.gate={start: 0.2, duration: 0.5, speed: 1}"], ["release.gate.speed",
                                                               "unknown key"]),
    (["release.gate={start: -0.1, duration: 0.5}"], ["release.gate.start", "-0.1", "[0, "]),
    (["release.gate={start: 0.2, duration: -1}"], ["release.gate.duration", "-1"]),
    (["release.gate={start: true, duration: 0.5}"], ["release.gate.start", "True"]),
    (["release.gate={start: soon, duration: 0.5}"], ["release.gate.start", "'soon'",
                                                       "a number"]),
    (["release.gate={start: .nan, duration: 0.5}"], ["release.gate.start", "finite"]),
    (["release.gate=open"], ["release.gate", "'open'", "null", "{start: s, duration: s}"]),
    (["release.gate=[0.2, 0.5]"], ["release.gate", "a mapping"]),
    (["release.gate=true"], ["release.gate", "True", "a mapping"]),
    (["release.gate={start: 0.2, duration: 0.5}", "release.shape=rectangle"],
     ["release.gate", "release.shape", "'wedge'", "'rectangle'"]),
    (["release.gate={start: 0.2, duration: 0.5}", "numerics.scheme=lagrangian"],
     ["release.gate", "'lagrangian'", "finite-volume"]),
])
def test_gate_input_errors(overrides, words):
    with pytest.raises(InputError) as e:
        load_scene(FLUME, overrides)
    msg = str(e.value)
    for w in words:
        assert w in msg, (w, msg)

