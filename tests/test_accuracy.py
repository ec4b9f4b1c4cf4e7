"""`debrisflow accuracy`: the error/cost table, its files, bad input, and convergence.

Kept small (coarse grids, two or three resolutions) so the module runs in well
under a minute; the kernels it runs are the flume's and the dam break's, which other
modules compile too.  The workflow's study is `snakemake -j2 accuracy_all`, every scheme
`debrisflow accuracy SCENE` (docs/accuracy.md).
"""

import csv
import json
import math
import statistics
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from solver import accuracy as acc
from solver.accuracy.settings import (
    CONVERGENCE_FROM,
    DEFAULT_OUT,
    WORKFLOW_CELLS,
    WORKFLOW_OUT,
    WORKFLOW_SCHEMES,
)
from solver.cli import main
from solver.errors import InputError
from solver.kernels.options import SCHEMES
from solver.scene import load_scene
from solver.simulate import run
from solver.study.report import (
    accuracy_section,
    convergence_warnings,
    resolution_notes,
    resolution_section,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def read_csv(path):
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return rows


def test_cli_dambreak_writes_csv_json_png(tmp_path, capsys):
    """The exact-solution scene: one row per scheme and resolution, L1 columns, a PNG."""
    out = tmp_path / "db"
    assert main(["accuracy", "dambreak", "--cells", "200,100", "--schemes", "hll1,hll2",
                 "--out", str(out)]) == 0
    cap = capsys.readouterr()
    rows = read_csv(out / "accuracy.csv")
    cols = list(rows[0].keys())
    for c in ("scheme", "cells", "wall_time", "l1_error", "order_l1", "reference"):
        assert c in cols, cols
    assert [(r["scheme"], int(r["cells"])) for r in rows] == [
        ("hll1", 100), ("hll1", 200), ("hll2", 100), ("hll2", 200)]  # cells sorted
    for r in rows:
        assert float(r["wall_time"]) > 0 and float(r["l1_error"]) > 0
        assert "exact" in r["reference"] and "t = 1.5 s" in r["reference"]
    assert rows[0]["order_l1"] == "" and float(rows[1]["order_l1"]) > 0  # none for the first
    assert (out / "accuracy.png").read_bytes()[:8] == PNG_MAGIC
    meta = json.loads((out / "accuracy.json").read_text())
    assert meta["mode"] == "exact" and meta["exact"]["t"] == 1.5
    # the command that makes the same table, for the report's "Reproduce"
    assert meta["command"] == "debrisflow accuracy dambreak --cells 100,200 --schemes hll1,hll2"
    for r in meta["rows"]:  # wall_time is the median of the repeats it records
        assert len(r["wall_times"]) >= acc.MIN_REPEATS
        assert r["wall_time"] == pytest.approx(statistics.median(r["wall_times"]), rel=1e-12)
    # the table is printed with units; progress goes to stderr as runs finish
    assert "L1 err/mass (-)" in cap.out and "wall (ms)" in cap.out and "dx (m)" in cap.out
    assert "order (-)" in cap.out
    assert cap.err.count("cells: wall") == 4


def test_cli_reference_scene_per_gauge_columns(tmp_path, capsys):
    """No exact solution: errors per gauge against an 8x finer run, a max over gauges."""
    out = tmp_path / "flume"
    assert main(["accuracy", "usgs-flume-1995", "--cells", "20,40", "--schemes", "hll2",
                 "--set", "numerics.t_end=8", "--set", "output.times=[1.0, 5.0]",
                 "--out", str(out)]) == 0
    cap = capsys.readouterr()
    rows = read_csv(out / "accuracy.csv")
    cols = list(rows[0].keys())
    gauges = ["2m", "33m", "67m"]
    for g in gauges:
        assert f"arrival_error_{g}" in cols and f"peak_error_{g}" in cols
    for c in ("scheme", "cells", "wall_time", "arrival_error_max", "peak_error_max",
              "order_arrival", "order_peak"):
        assert c in cols
    assert len(rows) == 2
    for r in rows:
        assert r["reference"] == f"hll2 at {8 * 40} cells (8x finest)"
        per = [float(r[f"arrival_error_{g}"]) for g in gauges]
        assert float(r["arrival_error_max"]) == max(per)
        per = [float(r[f"peak_error_{g}"]) for g in gauges]
        assert float(r["peak_error_max"]) == max(per)
    meta = json.loads((out / "accuracy.json").read_text())
    assert meta["mode"] == "reference" and meta["reference"]["cells"] == 320
    assert meta["command"] == ("debrisflow accuracy usgs-flume-1995 --cells 20,40 --schemes hll2 "
                               "--set numerics.t_end=8 --set 'output.times=[1.0, 5.0]'")
    assert meta["reference_check"]["cells"] == 160
    # the time-step check: the finest run at cfl / 8 (dx refined alone shows no dt error)
    tsc = meta["time_step_check"]
    assert tsc["cells"] == 40 and tsc["cfl"] == 0.45 and tsc["cfl_fine"] == 0.45 / 8
    assert len(tsc["arrival_error"]) == len(tsc["peak_error"]) == 3
    assert "time-step change of hll2 at 40 cells" in cap.out
    # convergence verdicts: fewer than two resolutions from 400 cells on: undecided
    assert meta["convergence_from"] == 400
    assert all(e["falls"] is None for e in meta["convergence"]["hll2"].values())
    assert set(meta["convergence"]["hll2"]) == {f"{k}_error_{g}" for k in ("arrival", "peak")
                                                for g in gauges}
    assert meta["units"]["arrival_error_max"] == "s"
    assert (out / "accuracy.png").read_bytes()[:8] == PNG_MAGIC
    assert "reference run" in cap.err and "arr max (s)" in cap.out and "peak max (%)" in cap.out
    # the study report shows it: the plot embedded, a row per scheme and resolution
    sec = accuracy_section(out)
    assert sec.count("data:image/png;base64,") == 1 and "src='http" not in sec
    assert sec.count("<tr>") == 1 + len(rows) and "arrival error, max (s)" in sec
    assert "Reproduce: <code>debrisflow accuracy " in sec


@pytest.mark.parametrize("args,words", [
    (["--cells", "abc"], ["--cells", "'abc'", "integers"]),
    (["--cells", "100,2.5"], ["--cells", "2.5"]),
    (["--cells", "5,100"], ["--cells", ">= 10"]),
    (["--cells", ""], ["--cells"]),
    (["--cells", "100,-200"], ["--cells"]),
    (["--schemes", "weno"], ["--schemes", "weno", "hll1"]),
    (["--schemes", "hll2,foo"], ["--schemes", "foo"]),
    (["--schemes", "hll2,"], ["--schemes", "empty"]),
    (["--set", "material.phi_bed_deg=abc"], ["material.phi_bed_deg", "abc"]),
])
def test_bad_input_exit_2_before_computing(args, words, tmp_path, capsys):
    out = tmp_path / "never"
    assert main(["accuracy", "dambreak", "--out", str(out)] + args) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "cells: wall" not in err
    for w in words:
        assert w in err, (w, err)
    assert not (out / "accuracy.csv").exists()


def test_reference_too_fine_is_bad_input(tmp_path, capsys):
    """The reference runs 8x the finest: beyond the schema's cell limit is refused up front."""
    with pytest.raises(InputError) as e:
        acc.accuracy_study("usgs-flume-1995", cells=[1_000_000], schemes=["hll1"],
                           progress=lambda m: None)
    assert e.value.key == "--cells"
    out = tmp_path / "never"
    assert main(["accuracy", "usgs-flume-1995", "--cells", "300000", "--out", str(out)]) == 2
    assert "250,000" in capsys.readouterr().err and not out.exists()


def test_dambreak_errors_decrease_with_resolution():
    """Every scheme converges to the exact Mangeney solution, second order ahead of first.

    A dry front and the rarefaction's kinks hold every scheme to first order in
    L1 (tests/test_exact.py); measured finest-pair orders 0.7 (hll1) and
    0.97-1.01 (second-order schemes).
    """
    st = acc.accuracy_study("dambreak", cells=[100, 200, 400], progress=lambda m: None,
                            min_repeats=1, max_repeats=1)
    assert st.mode == "exact"
    by = {s: [r for r in st.rows if r.scheme == s] for s in SCHEMES}
    for s, rows in by.items():
        e = [r.errors["l1_error"] for r in rows]
        assert e[0] > e[1] > e[2], (s, e)
        order = rows[-1].orders["order_l1"]
        second = SCHEMES[s][0]
        assert order > (0.9 if second else 0.6), (s, e, order)
        assert all(r.wall_time > 0 for r in rows)
    for s, rows in by.items():
        if SCHEMES[s][0]:
            assert rows[-1].errors["l1_error"] < by["hll1"][-1].errors["l1_error"]
    # and the Lagrangian scheme, in the default schemes: first order (measured
    # 1.0 at 200-400 elements), below hll2's error at each resolution (measured)
    lag = [r for r in st.rows if r.scheme == "lagrangian"]
    e = [r.errors["l1_error"] for r in lag]
    assert [r.cells for r in lag] == [100, 200, 400] and e[0] > e[1] > e[2], e
    assert lag[-1].orders["order_l1"] > 0.8, e
    assert all(a < b for a, b in zip(e, [r.errors["l1_error"] for r in by["hll2"]], strict=True)), e


def test_exact_solution_for_dambreak_only():
    ex = acc.exact_solution_for(load_scene("dambreak"))
    assert ex is not None and ex.t == 1.5
    p = ex.params
    # K = k_a (1 - lam) + lam with k_a(40, 30) = 0.82 and lam = 0.3
    assert p["K"] == pytest.approx(0.82 * 0.7 + 0.3, abs=0.01)
    assert p["a"] == pytest.approx(9.81 * (math.sin(math.radians(35))
                                           - math.cos(math.radians(35)) * 0.7
                                           * math.tan(math.radians(30))))
    assert ex.t_valid == pytest.approx(p["L0"] / (2 * p["c0"]))
    assert acc.exact_solution_for(load_scene("usgs-flume-1995")) is None
    for ov in (["pore_pressure.body=0.5"],                     # lam not uniform
               ["release.shape=parabola"],                     # not a dam
               ["release.velocity=1.0"],                       # not from rest
               ["material.phi_bed_deg=48", "material.phi_int_deg=50"],  # a < 0: friction wins
               ["effects=[bed_friction, pore_pressure, earth_pressure, viscous]"],
               ["bed.length=null", "bed.segments=[{length: 10, slope_deg: 35}, "
                "{bend_radius: 5, slope_deg: 10}, {length: 20, slope_deg: 10}]"]):
        assert acc.exact_solution_for(load_scene("dambreak", ov)) is None, ov
    # Ritter: flat, frictionless
    r = acc.exact_solution_for(load_scene("dambreak", ["bed.slope_deg=0", "effects=[]"]))
    assert r.name == "Ritter dam break" and r.params["K"] == 1.0 and r.params["a"] == 0.0
    # t_end past the validity window: compare at 0.9 of it instead
    late = acc.exact_solution_for(load_scene("dambreak", ["numerics.t_end=10"]))
    assert late.t == pytest.approx(0.9 * late.t_valid) and late.t < 10


def test_l1_error_zero_for_the_exact_depth():
    """l1_error measures only the valid region, relative to the mass."""
    s = load_scene("dambreak")
    ex = acc.exact_solution_for(s)
    x = s.grid().x
    h = ex.depth(x, ex.t)
    fake = SimpleNamespace(x=x, times=np.array([ex.t]), depth=h[None, :],
                           summary={"mass": {"initial": s.release_height * s.release_length}})
    assert acc.l1_error(fake, ex) == 0.0
    # a bump of area A inside the valid region gives A / mass
    sel = np.nonzero(ex.valid(x, ex.t))[0]
    bump = h.copy()
    bump[sel[len(sel) // 2]] += 0.1
    fake.depth = bump[None, :]
    dx = x[1] - x[0]
    assert acc.l1_error(fake, ex) == pytest.approx(0.1 * dx / (s.release_height
                                                               * s.release_length))
    # outside the valid region (behind the back's rarefaction) it does not count
    bad = h.copy()
    bad[~ex.valid(x, ex.t)] += 1.0
    fake.depth = bad[None, :]
    assert acc.l1_error(fake, ex) == 0.0


def test_gauge_errors_and_orders():
    nan, inf = math.nan, math.inf
    ea, ep = acc.gauge_errors([1.0, nan, nan, 2.0], [0.5, 0.0, 0.2, 0.4],
                              [1.5, nan, 3.0, nan], [0.4, 0.0, 0.3, 0.0])
    assert ea[0] == 0.5 and math.isnan(ea[1]) and ea[2] == inf and ea[3] == inf
    assert ep[0] == pytest.approx(0.25) and math.isnan(ep[1])
    assert ep[2] == pytest.approx(1 / 3) and ep[3] == inf
    assert acc.nanmax(ea) == inf and acc.nanmax([nan, 1.0]) == 1.0
    assert math.isnan(acc.nanmax([nan]))
    o = acc.observed_orders([100, 200, 400], [0.4, 0.1, 0.1])
    assert math.isnan(o[0]) and o[1] == pytest.approx(2.0) and o[2] == 0.0
    assert math.isnan(acc.observed_orders([1, 2], [0.0, 0.1])[1])
    assert acc.parse_cells(" 400,100,200,100") == [100, 200, 400]
    assert acc.parse_cells(None) == list(acc.DEFAULT_CELLS)
    assert acc.parse_schemes(None) == [*SCHEMES, "lagrangian"]
    assert acc.parse_schemes("hll2,hll1,hll2") == ["hll2", "hll1"]


def _synthetic_study(errors, cells=(400, 800, 1600), scheme="hll2", dt_peak=0.002):
    """An AccuracyStudy of one gauge at 10 m with the given peak errors (arrivals fall)."""
    rows = [acc.Row(scheme=scheme, cells=c, dx=100.0 / c, steps=c, wall_time=1e-3 * c,
                    wall_times=[1e-3 * c], arrival=[1.0], peak=[0.5],
                    errors={"arrival_error_10m": 0.1 / c, "peak_error_10m": e,
                            "arrival_error_max": 0.1 / c, "peak_error_max": e},
                    orders={"order_arrival": math.nan, "order_peak": math.nan})
            for c, e in zip(cells, errors, strict=True)]
    meta = {"mode": "reference", "reference": {"scheme": scheme, "cells": 8 * cells[-1],
                                               "wall_time": 1.0, "arrival_time": [1.0],
                                               "peak_depth": [0.5]},
            "reference_check": {"cells": 4 * cells[-1], "arrival_error": [1e-5],
                                "peak_error": [1e-4]},
            "time_step_check": {"cells": cells[-1], "cfl": 0.45, "cfl_fine": 0.45 / 8,
                                "arrival_time_fine": [1.0], "peak_depth_fine": [0.5],
                                "arrival_error": [0.03], "peak_error": [dt_peak]},
            "reference_short": "synthetic", "timing": "synthetic",
            "units": {}}
    st = acc.AccuracyStudy(scene="flumelike", mode="reference", reference="synthetic",
                           gauges=[10.0], schemes=[scheme], cells=list(cells), rows=rows,
                           error_kinds=[("peak_error_max", "order_peak", "peak (relative)")],
                           meta=meta)
    meta["convergence"] = acc.convergence(st)
    return st


@pytest.mark.parametrize("errors,falls", [
    ([0.04, 0.02, 0.01], True),
    ([0.055, 0.009, 0.022], False),           # the flume's hll2 peak at 33 m, once
    ([0.02, 0.02, 0.01], False),              # not falling is not converging
    ([0.04, math.inf, 0.01], False),          # a missed arrival at 800 cells
    ([math.nan, math.nan, math.nan], None),   # no gauge reached: nothing to converge
])
def test_convergence_verdict(errors, falls):
    st = _synthetic_study(errors)
    e = st.meta["convergence"]["hll2"]["peak_error_10m"]
    assert e["falls"] is falls and e["cells"] == [400, 800, 1600]
    assert e["reference_error"] == 1e-4 and e["time_step_change"] == 0.002
    assert st.meta["convergence"]["hll2"]["arrival_error_10m"]["falls"] is True
    bad = acc.not_converging(st.meta["convergence"], "hll2")
    assert [c for c, _ in bad] == (["peak_error_10m"] if falls is False else [])
    # resolutions below CONVERGENCE_FROM do not count
    low = _synthetic_study(errors, cells=(100, 200, 400))
    assert low.meta["convergence"]["hll2"]["peak_error_10m"]["falls"] is None


def test_time_step_limited_names_outputs_above_one_percent():
    st = _synthetic_study([0.04, 0.02, 0.01], dt_peak=0.02)
    doc = dict(st.meta, gauges=st.gauges)
    # arrival 0.03 s of 1.0 s (3%) and peak 2%: both named; 0.2% is not
    assert acc.time_step_limited(doc) == [("arrival_error_10m", 0.03), ("peak_error_10m", 0.02)]
    doc["time_step_check"] = dict(doc["time_step_check"], arrival_error=[0.005],
                                  peak_error=[0.002])
    assert acc.time_step_limited(doc) == []
    assert "change by more than 1% when cfl is divided by 8" in acc.format_table(st)


def test_report_names_outputs_that_do_not_converge(tmp_path):
    """The study's report says which of its outputs does not converge, for its own scene
    and scheme only."""
    st = _synthetic_study([0.055, 0.009, 0.022], dt_peak=0.02)
    out = tmp_path / "flumelike"
    acc.write_outputs(st, out)
    w = convergence_warnings(out, "hll2")
    assert any("peak depth at 10 m (hll2) does not converge monotonically" in t
               and "5.5 / 0.9 / 2.2 %" in t and "400 / 800 / 1600 cells" in t for t in w), w
    assert any("changes by 2 % at 1600 cells when the Courant number" in t for t in w), w
    assert convergence_warnings(out, "hll1") == []
    ds = SimpleNamespace(attrs={"scene": "name: flumelike\nnumerics: {scheme: hll2, "
                                         "cells: 600}\n"})
    notes = resolution_notes(ds, [out])
    assert notes == w
    sec = resolution_section(ds, [out])
    assert sec.count("<li>") == len(w) and sec.count("at 600 cells") == 1
    other = SimpleNamespace(attrs={"scene": "name: other\nnumerics: {scheme: hll2}\n"})
    assert resolution_notes(other, [out]) == [] and resolution_section(other, [out]) == ""
    assert "does not converge monotonically" in accuracy_section(out)


def _flume(scheme, cfl, cells=400):
    return run(load_scene("usgs-flume-1995", [("numerics.scheme", scheme),
                                                  ("numerics.cells", cells),
                                                  ("numerics.cfl", cfl)]),
                   progress=lambda m: None)


def _largest_difference(a, b):
    arr = max(abs(x - y) / y for x, y in zip(a.arrival, b.arrival, strict=True))
    peak = max(abs(x - y) / y for x, y in zip(a.peak, b.peak, strict=True))
    return max(arr, peak)


def test_second_order_schemes_agree_at_a_small_time_step():
    """hll2 and hll2-rk2 share their spatial discretisation: as dt -> 0 both tend to the
    same semi-discrete solution. At cfl 0.03 on the flume (400 cells) their arrivals and
    peaks agree within 0.5% (measured 0.2%; 0.15% at 800 cells). (Agreement is consistency,
    not accuracy.)"""
    assert _largest_difference(_flume("hll2", 0.03), _flume("hll2-rk2", 0.03)) < 0.005


@pytest.mark.xfail(strict=True, reason="measured with the ramp's implicit step: at cfl 0.45 "
                   "hll2 and hll2-rk2 differ by 6.6% (the 2 m arrival, 400 cells; 6.4% at 800) "
                   "and by 9% in the 33/67 m peaks at 6400 cells; with k = 1 or lam uniform "
                   "they agree: the k jump across the bore (docs/accuracy.md)")
def test_second_order_schemes_agree_at_the_default_time_step():
    assert _largest_difference(_flume("hll2", 0.45), _flume("hll2-rk2", 0.45)) < 0.01


def test_cli_by_hand_leaves_the_workflows_accuracy_files_alone(tmp_path, monkeypatch, capsys):
    """`debrisflow accuracy SCENE` without --out writes results/accuracy-cli/SCENE/, not the
    workflow's results/accuracy/SCENE/ (the report's inputs: rewriting them would make the
    next `snakemake -n` redo the report)."""
    monkeypatch.chdir(tmp_path)
    theirs = tmp_path / WORKFLOW_OUT / "dambreak"
    theirs.mkdir(parents=True)
    before = {}
    for ext in ("csv", "png", "json"):
        (theirs / f"accuracy.{ext}").write_text(f"the workflow's {ext}\n")
        before[ext] = (theirs / f"accuracy.{ext}").stat().st_mtime_ns
    assert main(["accuracy", "dambreak", "--cells", "100,200", "--schemes", "hll2"]) == 0
    assert "wrote results/accuracy-cli/dambreak/accuracy.csv" in capsys.readouterr().err
    assert DEFAULT_OUT == "results/accuracy-cli"
    mine = tmp_path / DEFAULT_OUT / "dambreak"
    assert [int(r["cells"]) for r in read_csv(mine / "accuracy.csv")] == [100, 200]
    assert (mine / "accuracy.png").read_bytes()[:8] == PNG_MAGIC
    for ext, mtime in before.items():
        f = theirs / f"accuracy.{ext}"
        assert f.read_text() == f"the workflow's {ext}\n" and f.stat().st_mtime_ns == mtime
    assert sorted(p.name for p in theirs.iterdir()) == ["accuracy.csv", "accuracy.json",
                                                         "accuracy.png"]


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_the_workflow_gives_its_own_accuracy_folder(tmp_path):
    """The accuracy rule passes --out results/accuracy/SCENE explicitly (a dry run's
    commands), so its files do not depend on the command's default, and its own cells and
    schemes (settings.WORKFLOW_CELLS, WORKFLOW_SCHEMES), at least two of them from
    CONVERGENCE_FROM on so that every output's verdict is decided."""
    assert sum(c >= CONVERGENCE_FROM for c in WORKFLOW_CELLS) >= 2
    root = Path(__file__).resolve().parents[1]
    (tmp_path / "config").symlink_to(root / "config")
    r = subprocess.run([str(Path(sys.executable).parent / "snakemake"), "accuracy_all", "-n",
                        "-p", "-j1", "--snakefile", str(root / "Snakefile"), "--directory",
                        str(tmp_path)], capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stderr[-3000:]
    out = r.stdout + r.stderr
    cells, schemes = ",".join(map(str, WORKFLOW_CELLS)), ",".join(WORKFLOW_SCHEMES)
    for scene in ("dambreak", "usgs-flume-1995"):
        assert (f"python -m solver accuracy {scene} --cells {cells} --schemes {schemes} --out "
                f"results/accuracy/{scene} 2>&1 | tee results/accuracy/{scene}/accuracy.log"
                ) in out, out[-3000:]
