"""Hostile scene and command-line input.

Every case: exit 2, stderr names the key, the value given (shortened if long)
and what is allowed, no traceback, a short message, nothing computed.  The
``no_compute`` fixture makes any simulation, accuracy study or kernel build
an error, so "before any computing" is asserted, not timed.
"""

import json
import subprocess
import sys

import pytest

import solver.accuracy.cli
import solver.accuracy.study
import solver.simulate
from solver.cli import main
from solver.errors import ECHO_LIMIT, InputError, short_repr
from solver.memory import check_memory, run_bytes
from solver.scene import (
    MAX_SCENE_BYTES,
    MAX_YAML_ALIASES,
    MAX_YAML_NODES,
    list_scenes,
    load_scene,
    load_yaml_text,
    read_yaml_file,
)

MAX_ERR = 1200  # characters: every message here is one line of a few hundred

# A small straight-bed scene whose line numbers the duplicate-key cases use.
SCENE = """name: hostile
bed:
  slope_deg: 35.0
  length: 40.0
material:
  phi_bed_deg: 30.0
  phi_int_deg: 40.0
release:
  shape: rectangle
  volume: 20.0
  width: 1.0
  aspect_ratio: 0.05
numerics:
  t_end: 1.0
"""

SEGMENTS = """bed:
  slope_deg: 31.0
  segments:
    - {length: 78.0, slope_deg: 31.0}
    - {bend_radius: 10.0, slope_deg: 2.5, slope_deg: 3.5}
    - {length: 26.0, slope_deg: 2.5}
material: {phi_bed_deg: 28.0, phi_int_deg: 42.0}
release: {volume: 9.4, width: 2.0, aspect_ratio: 0.3}
numerics: {t_end: 1.0}
"""


def _computed(*a, **k):
    raise AssertionError("computing started before the input was refused")


@pytest.fixture
def no_compute(monkeypatch):
    # (the accuracy study imports solver.simulate.run when it is called)
    monkeypatch.setattr(solver.simulate, "run", _computed)
    # where the accuracy CLI looks it up (solver/accuracy/cli.py)
    monkeypatch.setattr(solver.accuracy.cli, "accuracy_study", _computed)
    monkeypatch.setattr(solver.simulate, "make_stepper", _computed)


def refused(argv, words, capsys):
    """main(argv) exits 2 with one short message holding every word; returns stderr."""
    assert main(argv) == 2
    cap = capsys.readouterr()
    err = cap.err
    assert cap.out == ""
    assert "Traceback" not in err
    assert len(err) < MAX_ERR, (len(err), err[:300])
    for w in words:
        assert w in err, (w, err)
    return err


def bomb(levels, key="bomb"):
    """A "billion laughs" document: ``levels`` levels of 9 aliases each."""
    lines = ['  a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for i in range(1, levels):
        lines.append(f"  a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]")
    return f"{key}:\n" + "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- scene files

def _latin1():
    return SCENE.replace("name: hostile", "name: hostile\ndescription: caf\xe9").encode("latin-1")


FILE_CASES = [
    # (id, file bytes, words the message must contain)
    ("dup-top-level-block", (SCENE + "numerics:\n  cells: 200\n").encode(),
     ["numerics", "duplicate key", "line 13", "line 15"]),
    ("dup-nested-key", SCENE.replace("  phi_int_deg: 40.0\n",
                                     "  phi_int_deg: 40.0\n  phi_bed_deg: 20.0\n").encode(),
     ["material.phi_bed_deg", "duplicate key", "line 6", "line 8"]),
    ("dup-in-segment-flow-map", SEGMENTS.encode(),
     ["bed.segments[1].slope_deg", "duplicate key", "line 5"]),
    ("dup-top-level-scalar", (SCENE + "name: other\n").encode(),
     ["name", "duplicate key", "line 1", "line 15"]),
    ("non-utf8-latin1", _latin1(), ["SCENE", "UTF-8", "0xe9", "line 2"]),
    ("binary", bytes(range(256)) * 16, ["SCENE", "UTF-8", "0x80"]),
    ("utf16", SCENE.encode("utf-16"), ["SCENE", "UTF-8", "0xff"]),
    ("nul-bytes", SCENE.encode() + b"\x00\x00\x00", ["SCENE", "YAML"]),
    ("over-1MiB", (SCENE + "#" + "x" * MAX_SCENE_BYTES + "\n").encode(),
     ["SCENE", f"{MAX_SCENE_BYTES:,} bytes", "larger"]),
    ("alias-bomb-4-levels-unknown-key", (SCENE + bomb(4)).encode(),
     ["bomb", "unknown key", "(4 items)"]),
    ("alias-bomb-6-levels", (SCENE + bomb(6)).encode(), ["bomb", f"{MAX_YAML_NODES:,}"]),
    ("alias-bomb-8-levels", (SCENE + bomb(8)).encode(), ["bomb", f"{MAX_YAML_NODES:,}"]),
    ("alias-bomb-9-levels", (SCENE + bomb(9)).encode(), ["bomb", f"{MAX_YAML_NODES:,}"]),
    ("alias-bomb-12-levels", (SCENE + bomb(12)).encode(), ["bomb", f"{MAX_YAML_NODES:,}"]),
    ("alias-bomb-in-known-key", SCENE.replace("numerics:\n  t_end: 1.0\n",
                                              bomb(9, "numerics")).encode(),
     ["numerics", f"{MAX_YAML_NODES:,}"]),
    ("too-many-aliases", (SCENE + "a: &x 1\nb: [" + ", ".join(["*x"] * (MAX_YAML_ALIASES + 1))
                          + "]\n").encode(), ["alias", f"{MAX_YAML_ALIASES:,}"]),
    ("recursive-alias", (SCENE + "loop: &l [*l]\n").encode(), ["loop", "recursive"]),
    ("nested-5000-deep", (SCENE + "deep: " + "[" * 5000 + "]" * 5000 + "\n").encode(),
     ["SCENE", "nested"]),
    ("int-of-5000-digits", SCENE.replace("volume: 20.0", "volume: " + "1" * 5000).encode(),
     ["SCENE", "YAML", "digits"]),
    ("int-of-400-digits", SCENE.replace("volume: 20.0", "volume: " + "1" * 400).encode(),
     ["release.volume", "finite", "..."]),
    ("half-MB-string-unknown-key", (SCENE + 'colour: "' + "x" * 500_000 + '"\n').encode(),
     ["colour", "unknown key", "(500,000 characters)"]),
    ("half-MB-key", (SCENE + "? " + "k" * 500_000 + "\n: 1\n").encode(),
     ["kkkk", "unknown key", "(500,000 characters)"]),
]


@pytest.mark.parametrize("data,words", [c[1:] for c in FILE_CASES], ids=[c[0] for c in FILE_CASES])
def test_hostile_scene_file(data, words, tmp_path, capsys, no_compute):
    p = tmp_path / "scene.yaml"
    p.write_bytes(data)
    refused(["run", str(p)], words, capsys)


def test_dev_zero(capsys, no_compute):
    """Reading stops at the byte cap (it read until MemoryError)."""
    refused(["run", "/dev/zero"], ["SCENE", "/dev/zero", "larger"], capsys)


def test_alias_bomb_process():
    """The installed program: a 9-level bomb is one short line, exit 2 (it ran 60 s)."""
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        path = f"{d}/bomb.yaml"
        with open(path, "w") as f:
            f.write(SCENE + bomb(9))
        p = subprocess.run([sys.executable, "-m", "solver", "run", path, "--json"],
                           capture_output=True, text=True)
    assert p.returncode == 2 and p.stdout == ""
    assert "Traceback" not in p.stderr and len(p.stderr) < MAX_ERR
    assert "bomb" in p.stderr


def test_merge_keys_may_be_overridden(tmp_path, quiet):
    """A ``<<`` merge is not a duplicate: YAML lets the mapping's own key win."""
    text = SCENE.replace("material:\n  phi_bed_deg: 30.0\n  phi_int_deg: 40.0\n",
                         "base: &m {phi_bed_deg: 20.0, phi_int_deg: 40.0}\n"
                         "material:\n  <<: *m\n  phi_bed_deg: 30.0\n")
    data = load_yaml_text(text, "test")
    assert data["material"] == {"phi_bed_deg": 30.0, "phi_int_deg": 40.0}


def test_loader_is_reusable(tmp_path):
    """read_yaml_file / load_yaml_text: the loader for other YAML from users (study config)."""
    p = tmp_path / "c.yaml"
    p.write_text("study:\n  seed: 1\n  seed: 2\n")
    with pytest.raises(InputError) as e:
        read_yaml_file(p, "config")
    assert "study.seed" in str(e.value) and "line 2" in str(e.value) and "line 3" in str(e.value)
    assert "config" in str(e.value)
    p.write_text("a: 1\n")
    assert read_yaml_file(p, "config") == {"a": 1}


def test_shipped_scenes_still_load():
    names = [n for n, _ in list_scenes()]
    assert "usgs-flume-1995" in names and all(d for _, d in list_scenes())
    for n in names:
        load_scene(n)


# --------------------------------------------------------------------------- --set values

SET_CASES = [
    ("dup-in-set-mapping", "material={phi_bed_deg: 30, phi_int_deg: 40, phi_bed_deg: 20}",
     ["material.phi_bed_deg", "duplicate key", "column 2", "column 36", "--set material"]),
    ("dup-in-set-list", "bed.segments=[{length: 3, slope_deg: 3, length: 4}]",
     ["bed.segments[0].length", "duplicate key"]),
    ("alias-bomb-in-set", "material.colour=" + bomb(9, "x").replace("\n", " ")
     .replace("x:   a0:", "{a0:").replace("]   a", "], a").rstrip() + "}",
     ["--set material.colour", f"{MAX_YAML_NODES:,}"]),
    ("recursive-alias-in-set", "material.density=&a [*a]", ["material.density", "recursive"]),
    ("nested-in-set", "material.density=" + "[" * 3000, ["--set material.density", "nested"]),
    ("int-5000-digits-in-set", "material.density=" + "9" * 5000, ["--set material.density",
                                                                  "digits"]),
    ("5MB-string-in-set", "colour=" + "x" * 5_000_000, ["--set colour", "(5,000,000 characters)"]),
    ("half-MB-string-in-set", "material.phi_bed_deg=" + "y" * 500_000,
     ["material.phi_bed_deg", "(500,000 characters)", "a number"]),
    ("long-dotted-key", "a" * 300_000 + "=1", ["aaaa", "unknown key", "characters)"]),
    ("python-tag", "material.density=!!python/object/apply:os.system [echo hi]",
     ["--set material.density", "YAML"]),
    ("binary-tag", "material.density=!!binary aGVsbG8=", ["material.density", "b'hello'",
                                                         "a number"]),
]


@pytest.mark.parametrize("item,words", [c[1:] for c in SET_CASES], ids=[c[0] for c in SET_CASES])
def test_hostile_set(item, words, capsys, no_compute):
    refused(["run", "usgs-flume-1995", "--set", item], words, capsys)


# --------------------------------------------------------------------------- extreme values

EXTREME_CASES = [
    # each of these gave a traceback or a NaN run before
    (["release.volume=5.0e-324"], ["release.volume", "5e-324", "[1e-09, 1e+11] m3"]),
    (["release.volume=1.0e-300"], ["release.volume", "1e-300", "[1e-09, 1e+11] m3"]),
    (["release.volume=1.0e+308"], ["release.volume", "1e+308", "[1e-09, 1e+11] m3"]),
    (["release.width=1.0e+308"], ["release.width", "1e+308", "[0.001, 10000] m"]),
    (["release.width=1.0e-300"], ["release.width", "1e-300", "[0.001, 10000] m"]),
    (["bed.segments=[{length: 1.0e+308, slope_deg: 31}]"],
     ["bed.segments[0].length", "1e+308", "[0.001, 1e+06] m"]),
    (["bed.segments=[{length: 10, slope_deg: 31}, {bend_radius: 1.0e+308, slope_deg: 2.5}]"],
     ["bed.segments[1].bend_radius", "1e+308", "[0.001, 1e+06] m"]),
    # what several keys in range make together
    (["release.volume=1.0e+11", "release.width=0.001", "release.aspect_ratio=1.0e-9"],
     ["release.volume", "1e+11", "at most 1e+06 m long", "release.aspect_ratio"]),
    (["release.volume=1.0e+11", "release.width=1000", "release.aspect_ratio=10"],
     ["release.volume", "at most 10000 m high"]),
    (["release.volume=1.0e-9", "release.width=1000"],
     ["release.volume", "1e-09", "numerics.h_dry", "numerics.cells"]),
    (["bed.segments=[{length: 10, slope_deg: 31}, {bend_radius: 1.0e+6, slope_deg: -40}]"],
     ["bed.segments", "at most 1e+06 m long", "1.24e+06 m"]),
    # every other physical key has a range too
    (["release.velocity=1.0e+300"], ["release.velocity", "1e+300", "[-100, 100] m/s"]),
    (["release.aspect_ratio=1.0e-300"], ["release.aspect_ratio", "1e-300", "[1e-09, 10]"]),
    (["material.gravity=1.0e-300"], ["material.gravity", "1e-300", "[0.1, 100] m/s2"]),
    (["material.density=1.0e+300"], ["material.density", "1e+300", "[100, 10000] kg/m3"]),
    (["material.fluid_viscosity=1.0e+300"], ["material.fluid_viscosity", "[0, 10000] Pa s"]),
    (["material.profile_m=1.0e+300"], ["material.profile_m", "[0, 100]"]),
    (["output.depth_threshold=1.0e+300"], ["output.depth_threshold", "(0, 1000] m"]),
    (["release.gate={start: 1.0e+308, duration: 0.5}"], ["release.gate.start", "1e+308",
                                                          "[0, 1e+06] s"]),
    (["release.gate={start: 0.2, duration: .inf}"], ["release.gate.duration", "inf",
                                                      "finite"]),
    (["description=" + "d" * 2000], ["description", "at most 1000 characters",
                                     "(2,000 characters)"]),
]


@pytest.mark.parametrize("overrides,words", EXTREME_CASES,
                         ids=[c[0][-1][:48] for c in EXTREME_CASES])
def test_extreme_value(overrides, words, capsys, no_compute):
    args = ["run", "usgs-flume-1995"]
    for o in overrides:
        args += ["--set", o]
    refused(args, words, capsys)


def test_extreme_bed_length(capsys, no_compute):
    refused(["run", "dambreak", "--set", "bed.length=1.0e+308"],
            ["bed.length", "1e+308", "[0.001, 1e+06] m"], capsys)


def test_study_box_and_test_scenes_valid():
    """The corners of the default study's box stay valid (the study's inputs must not change)."""
    import itertools
    box = {"material.phi_bed_deg": (24.0, 32.0), "material.phi_int_deg": (36.0, 44.0),
           "pore_pressure.head": (0.0, 0.3), "pore_pressure.body": (0.5, 0.95),
           "release.aspect_ratio": (0.1, 0.4)}
    for corner in itertools.product(*box.values()):
        load_scene("usgs-flume-1995", list(zip(box, corner, strict=True)))
    # the extremes the hard cases run: a bucket to a million m3, micrometre layers
    for v in (0.01, 1.0e6):
        load_scene("usgs-flume-1995", [("release.volume", v)])
    load_scene("usgs-flume-1995", ["release.volume=2.0e-5", "release.aspect_ratio=1.0e-7",
                                   "output.depth_threshold=1.0e-7"])
    load_scene("dambreak", ["release.volume=1.0e-6", "release.aspect_ratio=1.0e-6",
                            "bed.length=1.0", "numerics.cells=400", "gauges=[0.1]"])


# --------------------------------------------------------------------------- sizes

SIZE_CASES = [
    (["numerics.t_end=1.0e+12"], ["numerics.t_end", "(0, 1e+06] s"]),
    (["output.hydrograph_dt=1.0e-9"], ["output.hydrograph_dt", "1e-09", "[1e-06, 1e+06] s"]),
    (["numerics.t_end=1.0e+5", "output.hydrograph_dt=1.0e-4"],
     ["numerics.t_end, output.hydrograph_dt", "GiB", "hydrograph samples"]),
    (["numerics.t_end=1.0e+4", "output.hydrograph_dt=1.0e-6"],
     ["numerics.t_end, output.hydrograph_dt", "needs 298 GiB"]),
    (["gauges=[" + ", ".join(["50.0"] * 2000) + "]", "numerics.t_end=1.0e+5"],
     ["numerics.t_end, output.hydrograph_dt", "2000 gauges", "GiB"]),
    (["numerics.cells=2000000", "numerics.t_end=20",
      "output.times=[" + ", ".join(["1.0"] * 400) + "]"],
     ["output.times, numerics.cells", "400 snapshots x 2000000 cells", "GiB"]),
]


@pytest.mark.parametrize("overrides,words", SIZE_CASES, ids=[c[0][0][:40] for c in SIZE_CASES])
def test_run_too_large(overrides, words, capsys, no_compute):
    args = ["run", "usgs-flume-1995"]
    for o in overrides:
        args += ["--set", o]
    refused(args, words, capsys)


def test_memory_estimate():
    """The estimate counts the arrays run() allocates; the shipped scenes need little."""
    d = load_scene("usgs-flume-1995").spec
    parts = run_bytes(d)
    # the cells the grid really has: numerics.cells = 600 plus the fixed domain behind
    # the gate that covers the release at the study's lowest aspect ratio (SceneSpec.grid_layout)
    n, nt, ng = d.grid_cells, 5, 3
    assert n >= 600
    assert parts["hydrographs"] == 8 * (ng + 1) * (20.0 / 0.05 + 1)
    assert parts["snapshots"] == 8 * nt * (3 * (n + 4) + 5 * n)
    assert sum(parts.values()) < 2 ** 20
    with pytest.raises(InputError) as e:
        check_memory(d, limit=1000)
    assert "GiB" in str(e.value)
    for name, _ in list_scenes():
        assert sum(run_bytes(load_scene(name).spec).values()) < 2 ** 26


# --------------------------------------------------------------------------- --out

QUICK = ["--set", "numerics.t_end=0.2", "--set", "output.times=[0.2]"]


def _out_cases(tmp):
    (tmp / "afile").write_text("x")
    (tmp / "folder").mkdir()
    (tmp / "folder" / "precious.txt").write_text("keep me")
    return [
        (str(tmp / "nodir" / "deeper" / "run.zarr"), ["--out", "does not exist"]),
        (str(tmp / "afile"), ["--out", "an existing file"]),
        (str(tmp / "folder"), ["--out", "not a zarr store"]),
        (str(tmp / "afile" / "run.zarr"), ["--out", "not a folder"]),
        ("", ["--out", "empty path"]),
    ]


@pytest.mark.parametrize("k", range(5), ids=["missing-folder", "existing-file", "non-zarr-folder",
                                             "parent-is-file", "empty"])
def test_out_checked_first(k, tmp_path, capsys, no_compute):
    out, words = _out_cases(tmp_path)[k]
    refused(["run", "static-heap", "--out", out] + QUICK, words, capsys)
    assert (tmp_path / "folder" / "precious.txt").read_text() == "keep me"


def test_out_overwrites_a_zarr_store_and_fills_an_empty_folder(tmp_path, capsys):
    import xarray as xr
    out = tmp_path / "run.zarr"
    assert main(["run", "static-heap", "--out", str(out)] + QUICK) == 0
    assert main(["run", "static-heap", "--out", str(out)] + QUICK) == 0
    (tmp_path / "empty").mkdir()
    assert main(["run", "static-heap", "--out", str(tmp_path / "empty")] + QUICK) == 0
    assert "depth" in xr.open_zarr(str(out), consolidated=False)


def test_rerun_out_not_the_study_store(tmp_path, capsys):
    store = tmp_path / "study.zarr"
    store.mkdir()
    (store / "zarr.json").write_text("{}")
    refused(["rerun", str(store), "0", "--out", str(store)], ["--out", "study store"], capsys)


# --------------------------------------------------------------------------- accuracy names

NAME_CASES = [
    ("dotdot-path", "../../../../elsewhere/x"),
    ("slash", "a/b"),
    ("absolute", "/tmp/x"),
    ("empty", ""),
    ("dotdot", ".."),
    ("hidden", ".hidden"),
    ("option-like", "-rf"),
    ("backslash", "a\\b"),
    ("newline", "a\nb"),
]


@pytest.mark.parametrize("name", [c[1] for c in NAME_CASES], ids=[c[0] for c in NAME_CASES])
def test_accuracy_scene_name_must_be_plain(name, tmp_path, monkeypatch, capsys, no_compute):
    monkeypatch.chdir(tmp_path)
    p = tmp_path / "s.yaml"
    p.write_text(SCENE.replace("name: hostile", f"name: {short_repr(name)}"))
    refused(["accuracy", str(p), "--cells", "100", "--schemes", "hll1"], ["name", "plain name"],
            capsys)
    assert not (tmp_path / "results").exists()
    assert list(tmp_path.parent.glob("elsewhere")) == []


def test_accuracy_default_name_from_file_stem(tmp_path, monkeypatch, capsys, no_compute):
    """A nameless scene is named after its file; '..' (from '...yaml') is no folder name."""
    monkeypatch.chdir(tmp_path)
    p = tmp_path / "...yaml"
    p.write_text(SCENE.replace("name: hostile\n", ""))
    refused(["accuracy", str(p), "--cells", "100", "--schemes", "hll1"],
            ["name", "'..'", "--out"], capsys)
    assert not (tmp_path / "results").exists()


def test_short_repr():
    assert short_repr("abc") == "'abc'" and short_repr(2) == "2"
    s = short_repr("x" * 5_000_000)
    assert len(s) < ECHO_LIMIT + 40 and s.endswith("... (5,000,000 characters)")
    assert len(short_repr([list(range(1000))] * 1000)) < ECHO_LIMIT + 40


@pytest.mark.parametrize("text,value", [("1e1", 10.0), ("9.4e0", 9.4), ("-2.5E-1", -0.25),
                                        ("1E+1", 10.0)])
def test_exponent_floats_are_numbers_as_in_yaml_1_2(text, value, capsys):
    """PyYAML (YAML 1.1) reads 1e1 as the string '1e1'; a scene value is a number."""
    from solver.scene import load_yaml_text

    assert load_yaml_text(f"v: {text}")["v"] == value
    if value > 0:
        assert main(["run", "usgs-flume-1995", "--set", f"release.volume={text}",
                     "--set", "numerics.cells=50", "--set", "numerics.t_end=0.1",
                     "--set", "output.times=[]", "--json"]) == 0
        summary = json.loads(capsys.readouterr().out)
        assert summary["mass"]["initial"] == pytest.approx(value / 2.0)
