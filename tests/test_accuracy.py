"""`debrisflow accuracy`: the error/cost table, its files, bad input, and convergence.

Kept small (coarse grids, two or three resolutions) so the module runs in well
under a minute; the full study is `snakemake accuracy_all` (docs/accuracy.md).
"""

import csv
import json
import math
import statistics
from types import SimpleNamespace

import numpy as np
import pytest

from solver import accuracy as acc
from solver.cli import main
from solver.errors import InputError
from solver.kernels.build import SCHEMES
from solver.scene import load_scene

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
    assert meta["reference_check"]["cells"] == 160
    assert meta["units"]["arrival_error_max"] == "s"
    assert (out / "accuracy.png").read_bytes()[:8] == PNG_MAGIC
    assert "reference run" in cap.err and "arr max (s)" in cap.out and "peak max (%)" in cap.out
    # the study report shows it: the plot embedded, a row per scheme and resolution
    from solver.study.report import accuracy_section
    sec = accuracy_section(out)
    assert sec.count("data:image/png;base64,") == 1 and "src='http" not in sec
    assert sec.count("<tr>") == 1 + len(rows) and "arrival error, max (s)" in sec
    assert "debrisflow accuracy flume" in sec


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
    assert acc.parse_schemes(None) == list(SCHEMES)
    assert acc.parse_schemes("hll2,hll1,hll2") == ["hll2", "hll1"]
