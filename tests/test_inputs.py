"""Bad input: exit 2, a message naming the key, the value and what is allowed; no traceback."""

import math
import subprocess
import sys

import pytest
import yaml

from solver.cli import main
from solver.scene import load_scene

CASES = [
    # (overrides, words the message must contain)
    (["foo=1"], ["foo", "unknown key"]),
    (["material.colour=1"], ["material.colour", "unknown key"]),
    (["material.phi_bed_deg=abc"], ["material.phi_bed_deg", "'abc'", "a number"]),
    (["material.phi_bed_deg=.nan"], ["material.phi_bed_deg", "nan", "finite"]),
    (["material.density=.inf"], ["material.density", "inf", "finite"]),
    (["material.phi_bed_deg=95"], ["material.phi_bed_deg", "95", "[0, 90)"]),
    (["material.phi_bed_deg=-1"], ["material.phi_bed_deg", "-1"]),
    (["material.phi_bed_deg=44"], ["material.phi_bed_deg", "44", "phi_int", "(1c)"]),
    (["pore_pressure.body=1.2"], ["pore_pressure.body", "1.2", "[0, 1]"]),
    (["pore_pressure.head=-0.1"], ["pore_pressure.head", "-0.1", "[0, 1]"]),
    (["pore_pressure.frame=lagrangian"], ["pore_pressure.frame", "lagrangian", "'flow'"]),
    (["pore_pressure.ramp_fraction=0.99"], ["pore_pressure.ramp_fraction", "0.99"]),
    (["release.volume=0"], ["release.volume", "0", "[1e-09, 1e+11] m3"]),
    (["release.volume=-3"], ["release.volume", "-3"]),
    (["release.shape=cone"], ["release.shape", "cone", "'wedge'"]),
    (["release.aspect_ratio=0"], ["release.aspect_ratio", "0"]),
    # the gate: null or {start: s, duration: s}, both >= 0, a wedge, finite volumes
    (["release.gate.start=0.2"], ["release.gate.duration", "required"]),
    (["release.gate={start: 0.2, duration: 0.5, width: 1}"], ["release.gate.width",
                                                               "unknown key", "duration, start"]),
    (["release.gate={start: -0.2, duration: 0.5}"], ["release.gate.start", "-0.2",
                                                      "[0, 1e+06] s"]),
    (["release.gate={start: 0.2, duration: -0.5}"], ["release.gate.duration", "-0.5"]),
    (["release.gate={start: 0.2, duration: yes}"], ["release.gate.duration", "True",
                                                     "a number"]),
    (["release.gate={start: soon, duration: 0.5}"], ["release.gate.start", "'soon'"]),
    (["release.gate=open"], ["release.gate", "'open'", "null", "a mapping {start: s, "
                                                                 "duration: s}"]),
    (["release.gate=0.2"], ["release.gate", "0.2", "a mapping"]),
    (["release.gate={start: 0.2, duration: 0.5}", "release.shape=parabola"],
     ["release.gate", "release.shape", "'wedge'", "'parabola'"]),
    (["release.gate={start: 0.2, duration: 0.5}", "numerics.scheme=lagrangian"],
     ["release.gate", "numerics.scheme", "'lagrangian'", "'hll2'"]),
    (["numerics.cells=0"], ["numerics.cells", "0", "integer"]),
    (["numerics.cells=10.5"], ["numerics.cells", "10.5", "integer"]),
    (["numerics.cfl=0"], ["numerics.cfl", "0", "(0, 1]"]),
    (["numerics.cfl=1.5"], ["numerics.cfl", "1.5"]),
    (["numerics.t_end=0"], ["numerics.t_end", "0"]),
    (["numerics.t_end=-1"], ["numerics.t_end", "-1"]),
    (["numerics.scheme=weno"], ["numerics.scheme", "weno", "'hll2'"]),
    (["effects=[bed_friction, magic]"], ["effects", "magic", "unknown effect"]),
    (["effects=7"], ["effects", "7"]),
    (["gauges=[500.0]"], ["gauges[0]", "500", "m"]),
    (["gauges=oops"], ["gauges", "oops"]),
    (["output.times=[30]"], ["output.times[0]", "30", "t_end"]),
    (["bed.segments=[{length: 3}]"], ["bed.segments[0].slope_deg", "required"]),
    (["bed.segments=[{length: 3, bend_radius: 2, slope_deg: 3}]"], ["bed.segments[0]",
                                                                   "exactly one"]),
    (["bed.length=10"], ["bed.length", "10", "segments"]),
    (["material=3"], ["material", "3", "mapping"]),
    (["numerics.early_stop=maybe"], ["numerics.early_stop", "maybe", "true or false"]),
    (["material.phi_bed_deg=[unclosed"], ["--set material.phi_bed_deg", "YAML"]),
    # a key given twice: refused, naming both, not the last silently winning
    (["material.phi_bed_deg=30", "material.phi_bed_deg=26"],
     ["--set", "material.phi_bed_deg=26", "each scene key once",
      "also set by --set material.phi_bed_deg=30"]),
    # a key and the mapping that holds it, in either order: one would replace the other
    (["release.gate.start=0.25", "release.gate={start: 0.2, duration: 0.55}"],
     ["--set", "release.gate={start: 0.2, duration: 0.55}", "not both a key and the mapping",
      "also set by --set release.gate.start=0.25"]),
    (["material={phi_bed_deg: 28, phi_int_deg: 42}", "material.phi_bed_deg=30"],
     ["--set", "material.phi_bed_deg=30", "also set by --set material={phi_bed_deg: 28"]),
]


@pytest.mark.parametrize("overrides,words", CASES, ids=[c[0][0] for c in CASES])
def test_bad_override_exit_2(overrides, words, capsys):
    args = ["run", "usgs-flume-1995"]
    for o in overrides:
        args += ["--set", o]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    for w in words:
        assert w in err, (w, err)


def test_broken_yaml_file(tmp_path, capsys):
    p = tmp_path / "bad.yaml"
    p.write_text("bed: {slope_deg: 30\nmaterial: [\n")
    assert main(["run", str(p)]) == 2
    err = capsys.readouterr().err
    assert "YAML" in err and "line" in err


def test_missing_file_and_scene(capsys):
    assert main(["run", "/nonexistent/scene.yaml"]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["run", "no-such-scene"]) == 2
    err = capsys.readouterr().err
    assert "no-such-scene" in err and "usgs-flume-1995" in err


def test_missing_required_key(tmp_path, capsys):
    p = tmp_path / "s.yaml"
    p.write_text("bed: {slope_deg: 30, length: 10}\nmaterial: {phi_bed_deg: 20, phi_int_deg: 30}\n"
                 "release: {volume: 1, width: 1}\nnumerics: {t_end: 1}\n")
    assert main(["run", str(p)]) == 2
    assert "release.aspect_ratio" in capsys.readouterr().err


def test_bad_set_syntax(capsys):
    assert main(["run", "dambreak", "--set", "novalue"]) == 2
    assert "KEY=VALUE" in capsys.readouterr().err


def test_cli_process_no_traceback():
    """The installed program itself: exit 2, one clear line, nothing computed."""
    p = subprocess.run([sys.executable, "-m", "solver", "run", "usgs-flume-1995", "--set",
                        "pore_pressure.body=2", "--json"], capture_output=True, text=True)
    assert p.returncode == 2
    assert p.stdout == ""
    assert "pore_pressure.body: got 2; allowed: a number in [0, 1]" in p.stderr
    assert "Traceback" not in p.stderr


def test_numerical_failure_exit_3(monkeypatch, capsys):
    """A failed run exits 3 and says when and where."""
    import numpy as np

    from solver import simulate

    orig = simulate.Problem.initial_state

    def poisoned(self):
        u = orig(self)
        h, q = u[simulate.T.DEPTH], u[simulate.T.MOMENTUM]
        q[h > 0.5 * h.max()] = np.nan  # a NaN momentum in the release
        return u

    monkeypatch.setattr(simulate.Problem, "initial_state", poisoned)
    assert main(["run", "dambreak"]) == 3
    err = capsys.readouterr().err
    assert "non-finite" in err and "t = " in err and "x = " in err


def test_json_is_one_object(capsys):
    import json

    assert main(["run", "static-heap", "--json", "--set", "numerics.t_end=0.5",
                 "--set", "output.times=[0.5]"]) == 0
    out = capsys.readouterr().out
    d = json.loads(out)
    for key in ("scene", "effects", "term_scales", "gauges", "runout", "stopped", "mass",
                "scheme", "cells", "steps", "t_end", "wall_time", "cell_updates_per_second"):
        assert key in d
    assert d["gauges"][0]["arrival_time"] is None


def test_scene_is_typed_and_frozen():
    """A loaded scene is a frozen dataclass tree; its YAML loads back to the same scene."""
    import dataclasses

    from solver.schema import SCHEMA, Material, SceneSpec

    s = load_scene("usgs-flume-1995", ["material.phi_bed_deg=29.5", "gauges=[2, 33]"])
    assert isinstance(s.spec, SceneSpec) and isinstance(s.material, Material)
    assert s.material.phi_bed_deg == 29.5 and s.gauges == (2.0, 33.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.material.phi_bed_deg = 30.0
    # the schema is read off the dataclasses: the same keys, in the same order
    assert list(SCHEMA) == [f.name for f in dataclasses.fields(SceneSpec)]
    assert list(SCHEMA["material"]) == [f.name for f in dataclasses.fields(Material)]
    again = load_scene(yaml.safe_load(s.to_yaml()))
    assert again.spec == s.spec
    # derived quantities, once
    assert s.material.tan_phi_bed == pytest.approx(math.tan(math.radians(29.5)))
    assert s.spec.hydrograph_samples == 401  # t = 0, 0.05, ..., 20 s
