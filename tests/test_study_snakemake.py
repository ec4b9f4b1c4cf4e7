"""`snakemake -j2` end to end in a temporary folder: report in a real browser, one
sample's run dataset, and an interrupted study that resumes to the same numbers."""

import base64
import contextlib
import importlib.resources
import io
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import warnings
import zipfile
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import psutil
import pytest
import xarray as xr
import yaml
import zarr

from solver.study import markers
from solver.study import store as S
from solver.study.evaluate import run_chunk
from solver.study.testing import prepared, tiny_config
from solver.zarrio import is_consolidated

pytestmark = [pytest.mark.timeout(400), pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[1]
SNAKEMAKE = str(Path(sys.executable).parent / "snakemake")


def snakemake(folder, cfgfile, *targets, **kw):
    cmd = [SNAKEMAKE, *targets, "-j2", "--snakefile", str(ROOT / "Snakefile"), "--directory",
           str(folder), "--configfile", str(cfgfile)]
    kw.setdefault("timeout", 300)
    return subprocess.run(cmd, capture_output=True, text=True, **kw)


def write_cfg(folder, cfg):
    p = Path(folder) / "cfg.yaml"
    p.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return p


@pytest.fixture(scope="module")
def e2e(tmp_path_factory):
    folder = tmp_path_factory.mktemp("e2e")
    # t_end 6 s: the slowest surges have not reached the 67 m gauge yet (censored)
    cfg = tiny_config(N=8, chunk=16, scene_overrides={"numerics.cells": 200,
                                                      "numerics.t_end": 6.0,
                                                      "output.times": [1.0]})
    cf = write_cfg(folder, cfg)
    t0 = time.perf_counter()
    r = snakemake(folder, cf)
    assert r.returncode == 0, r.stderr[-4000:]
    return {"folder": folder, "cfg": cf, "out": folder / "results" / "tiny",
            "stderr": r.stderr, "wall": time.perf_counter() - t0}


def test_study_outputs(e2e):
    out = e2e["out"]
    for f in ("report.html", "study.zarr", "sobol.zarr", "noise.zarr", "samples.csv",
              "study.json", "figures/indices.png", "logs/sample.log", "logs/simulate.log",
              "logs/noise.log", "logs/analyze.log", "logs/report.log"):
        assert (out / f).exists(), f
    ds = S.open_zarr(out / "study.zarr").load()
    assert ds.sizes["sample"] == 96 and ds.sizes["gauge"] == 3
    assert set(S.status_array(ds)) == {"ok"}
    t_end = 6.0
    reached = ds["reached"].values
    assert np.all(reached[:, 0]) and not np.all(reached[:, 2])  # some never reach 67 m
    assert np.all(ds["arrival_time"].values[~reached] == t_end)   # censored at t_end
    sob = S.open_zarr(out / "sobol.zarr").load()
    for v in ("S1", "S1_conf", "ST", "ST_conf"):
        assert sob[v].dims == ("output", "gauge", "parameter")
        assert np.all(np.isfinite(sob[v].values))
    for v in ("S2", "S2_conf"):
        assert sob[v].dims == ("output", "gauge", "parameter", "parameter_2")
    assert list(sob["output"].values) == ["arrival_time", "peak_depth"]
    assert int(sob["censored"].values[2]) == int((~reached[:, 2]).sum()) > 0
    # each step its own rule, with its own log and benchmark
    for rule in ("sample", "simulate", "noise", "analyze", "report"):
        assert (out / "benchmarks" / f"{rule}.tsv").is_file(), rule
    analyze_log = (out / "logs" / "analyze.log").read_text()
    assert "never reached it (arrival censored at t_end = 6 s)" in analyze_log
    sim_log = (out / "logs" / "simulate.log").read_text()
    assert re.search(r"simulate: 96/96 runs \(100%\), [\d.]+ runs/s", sim_log)
    # the numerical noise: 6 samples run twice, its cost in the log, its share stored
    # beside the indices and shown in the report
    noise_log = (out / "logs" / "noise.log").read_text()
    assert re.search(r"noise: 12/12 runs \(100%\), [\d.]+ runs/s, elapsed \w+, ETA", noise_log)
    assert re.search(r"noise: 12 runs in [\d.]+ s wall", noise_log)
    nz = S.open_zarr(out / "noise.zarr").load()
    assert nz.sizes["pair"] == 6 and list(nz["sample"].values) == [12 * i for i in range(6)]
    assert bool(np.all(nz["base_equal"].values))  # the base reruns equal the study's values
    assert nz.attrs["study_fingerprint"] == ds.attrs["fingerprint"]
    assert sob["noise_share"].dims == ("output", "gauge")
    assert sob["noise_share"].attrs["units"] == "1"
    assert np.all(np.isfinite(sob["noise_share"].values)) and sob.attrs["noise_samples"] == 6
    assert "numerical noise share of arrival_time at 2 m" in analyze_log
    page = (out / "report.html").read_text()
    assert "Numerical noise" in page and "numerical share of variance" in page
    assert "Runs outside physical bounds" in page and "is dominated at 2 m by" in page


def test_the_matrix_and_the_indices_asked_for_together(e2e, tmp_path):
    """samples.csv and sobol.zarr.done, asked for together (each has one rule that makes
    it): rule sample forced to run again rewrites the same matrix byte for byte, and the
    steps after it recompute no run and write the same indices bit for bit."""
    out = e2e["out"]
    keep = tmp_path / "before"
    keep.mkdir()
    for f in ("samples.csv", "study.json"):
        shutil.copy(out / f, keep / f)
    shutil.copytree(out / "sobol.zarr", keep / "sobol.zarr")
    r = snakemake(e2e["folder"], e2e["cfg"], "results/tiny/samples.csv",
                  "results/tiny/sobol.zarr.done", "--forcerun", "sample")
    assert r.returncode == 0, r.stderr[-3000:]
    jobs = re.findall(r"^(?:local)?rule (\w+):", r.stderr + r.stdout, re.M)
    assert sorted(jobs) == ["analyze", "noise", "sample", "simulate"], jobs
    for f in ("samples.csv", "study.json"):
        assert (out / f).read_bytes() == (keep / f).read_bytes(), f
    assert "nothing to rerun" in (out / "logs" / "simulate.log").read_text()
    assert "nothing to rerun" in (out / "logs" / "noise.log").read_text()
    a = xr.open_zarr(out / "sobol.zarr", consolidated=True).load()
    b = xr.open_zarr(keep / "sobol.zarr", consolidated=True).load()
    assert set(a.data_vars) == set(b.data_vars)
    for v in a.data_vars:
        assert np.array_equal(a[v].values, b[v].values, equal_nan=a[v].dtype.kind == "f"), v


def test_report_is_self_contained(e2e):
    page = (e2e["out"] / "report.html").read_text()
    refs = re.findall(r"""(?:src|href)\s*=\s*['"]([^'"]*)['"]""", page)
    assert refs
    for ref in refs:
        assert ref.startswith("data:image/png;base64,") or ref.startswith("#"), ref[:80]
    assert "url(" not in page and "@import" not in page
    assert page.count("<img ") == 7
    assert "never reached" in page and "runs/s" in page


def _chromium():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        p = shutil.which(name)
        if p:
            return p
    return None


@pytest.mark.skipif(_chromium() is None,
                    reason="chromium is not installed (apt-get install -y chromium)")
def _page_check(page, tmp_path, width):
    """The report's own check (solver/data/report.js) as chromium runs it in a window
    ``width`` px wide: {attribute: value} of the page's body."""
    cmd = [_chromium(), "--headless", "--no-sandbox", "--disable-gpu",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           "--no-first-run", f"--user-data-dir={tmp_path / 'profile'}",
           "--host-resolver-rules=MAP * ~NOTFOUND",  # nothing outside this machine loads
           f"--window-size={width},2000", "--hide-scrollbars",
           "--virtual-time-budget=15000", "--dump-dom", page.as_uri()]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    body = re.search(r"<body([^>]*)>", r.stdout)
    got = dict(re.findall(r'data-([a-z-]+)="([^"]*)"', body.group(1) if body else ""))
    assert "figures-loaded" in got, "the page's check script did not run: " + r.stdout[:500]
    return got, cmd


@pytest.mark.skipif(_chromium() is None,
                    reason="chromium is not installed (apt-get install -y chromium)")
def test_the_page_check_finds_blank_clipped_and_too_wide(tmp_path):
    """The check the report test relies on can fail: a blank figure, a figure wider than
    the window and a table wider than the window are each counted."""
    matplotlib.use("Agg")
    def uri(fig):
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=50)
        plt.close(fig)
        return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()

    fig = plt.figure(figsize=(4, 3))
    fig.gca().plot([0, 1], [1, 0])
    drawn = uri(fig)
    blank = uri(plt.figure(figsize=(4, 3)))  # white throughout
    js = importlib.resources.files("solver").joinpath("data/report.js").read_text()
    page = tmp_path / "bad.html"
    page.write_text(
        f"<html><body style='margin:0'><img src='{drawn}' style='max-width:100%'>"
        f"<img src='{blank}' style='max-width:100%'>"
        f"<img src='{drawn}' style='width:1500px;max-width:none'>"
        "<table style='width:2000px'><tr><td>x</td></tr></table>"
        f"<script>{js}</script></body></html>")
    got, _ = _page_check(page, tmp_path, 800)
    assert got["figures-loaded"] == "3/3"
    assert got["figures-blank"] == "1" and got["figures-clipped"] == "1", got
    assert int(got["page-overflow"]) >= 1000, got


@pytest.mark.skipif(_chromium() is None,
                    reason="chromium is not installed (apt-get install -y chromium)")
def test_report_in_a_headless_browser(e2e, tmp_path):
    """At 1400 and 800 px every figure loads, none is blank, none is cut off by
    the window's edge, and nothing makes the page wider than the window."""
    page = e2e["out"] / "report.html"
    for width in (1400, 800):
        got, cmd = _page_check(page, tmp_path, width)
        assert got["figures-loaded"] == "7/7", (width, got)
        assert got["figures-blank"] == "0" and got["figures-clipped"] == "0", (width, got)
        assert got["page-overflow"] == "0", (width, got)
    shot = tmp_path / "report.png"
    r = subprocess.run(cmd[:-2] + ["--window-size=1200,2400", f"--screenshot={shot}",
                                   page.as_uri()], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and shot.stat().st_size > 10_000


def test_one_samples_run_dataset_target(e2e):
    r = snakemake(e2e["folder"], e2e["cfg"], "results/tiny/samples/sample_3.json")
    assert r.returncode == 0, r.stderr[-3000:]
    run = S.open_zarr(e2e["out"] / "samples" / "sample_3.zarr")
    assert {"depth", "velocity", "pore_pressure_ratio", "gauge_depth"} <= set(run.data_vars)
    summary = json.loads((e2e["out"] / "samples" / "sample_3.json").read_text())
    ds = S.open_zarr(e2e["out"] / "study.zarr")
    assert [g["peak_depth"] for g in summary["gauges"]] == list(ds["peak_depth"].values[3])
    np.testing.assert_array_equal(run["peak_depth"].values, ds["peak_depth"].values[3])


def open_warning_free(store):
    """Open ``store`` as a user would -- xarray's ``open_zarr`` and zarr's ``open_group``
    with their defaults, and zarr's listing of the files themselves -- with every warning
    an error."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with xr.open_zarr(store) as ds:  # the default consolidated=None
            ds.load()
        g = zarr.open_group(str(store), mode="r")
        members = dict(g.members())
        # the files, not the consolidated copy (a stray file is a ZarrUserWarning here)
        assert dict(zarr.open_group(str(store), mode="r", use_consolidated=False).members()
                    ).keys() == members.keys()
    return members


def test_stores_open_without_warnings(e2e, tmp_path):
    """study.zarr, noise.zarr, sobol.zarr, a sample's run dataset and the run.zarr
    of `debrisflow run --out` are consolidated, open without a warning, and hold no
    Snakemake .snakemake_timestamp (the rules mark a finished store with <store>.done
    beside it instead of a directory() output)."""
    out = e2e["out"]
    r = snakemake(e2e["folder"], e2e["cfg"], "results/tiny/samples/sample_5.json")
    assert r.returncode == 0, r.stderr[-3000:]
    run = tmp_path / "run.zarr"
    r = subprocess.run([sys.executable, "-m", "solver", "run", "dambreak", "--set",
                        "numerics.cells=100", "--out", str(run)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    stores = {"study": out / "study.zarr", "noise": out / "noise.zarr",
              "sobol": out / "sobol.zarr", "sample": out / "samples" / "sample_5.zarr",
              "run": run}
    for name, store in stores.items():
        assert [p.name for p in store.rglob(".snakemake*")] == [], name
        assert is_consolidated(store), name
        members = open_warning_free(store)
        assert {"study": "status", "noise": "base_equal", "sobol": "S1", "sample": "depth",
                "run": "depth"}[name] in members, name
    for k in ("study", "noise", "sobol"):  # each marker names its store as written
        assert markers.is_current(out / f"{k}.zarr.done", out / f"{k}.zarr"), k
    # a marker whose store was deleted by hand goes when the workflow is read: the store's
    # rule runs again (without it, `snakemake sobol.zarr.done` would have nothing to do)
    shutil.move(out / "sobol.zarr", tmp_path / "sobol.zarr")
    r = snakemake(e2e["folder"], e2e["cfg"], "results/tiny/sobol.zarr.done", "-n")
    shutil.move(tmp_path / "sobol.zarr", out / "sobol.zarr")
    assert r.returncode == 0 and "analyze" in r.stdout, r.stdout[-2000:]
    r = snakemake(e2e["folder"], e2e["cfg"], "results/tiny/sobol.zarr.done")
    assert r.returncode == 0, r.stderr[-3000:]
    open_warning_free(out / "sobol.zarr")


def _runner_process(pid):
    """The study runner (a Python process, not the shell that started it) under ``pid``."""
    for q in psutil.Process(pid).children(recursive=True):
        with contextlib.suppress(psutil.Error):
            cmd = q.cmdline()
            if "-m" in cmd and "solver.study.runner" in cmd and "python" in Path(cmd[0]).name:
                return q
    return None


def freeze_runner_mid_study(work, pid, total_chunks, chunks_done=3):
    """Wait until the runner under ``pid`` has written at least ``chunks_done`` chunks but
    not all, and return it *suspended* (SIGSTOP) in that state.

    The runner is suspended before each look at the store, so the state seen is the state
    it is frozen in: the test then interrupts a study that is certainly mid-run, however
    fast or slow the machine (a study can finish in seconds on an idle one)."""
    deadline = time.monotonic() + 240  # a guard against a hang, not a wait for an instant
    while time.monotonic() < deadline:
        runner = _runner_process(pid)
        if runner is not None and (work / "zarr.json").exists():
            runner.suspend()
            done = total_chunks - len(S.pending_chunks(work))
            if chunks_done <= done < total_chunks:
                return runner, done
            runner.resume()
            assert done < total_chunks, "the study finished between two looks"
        time.sleep(0.02)
    raise AssertionError("the runner never wrote its first chunks")


def _start_and_wait_for_chunks(tmp_path, name, chunks_done=3):
    """Start `snakemake -j2` on a 384-run study in its own session; return with its runner
    suspended after at least ``chunks_done`` of its 48 chunks (the work store appears only
    once complete: it is created aside and renamed into place)."""
    cfg = tiny_config(name=name, N=32, chunk=8)   # 384 runs in 48 chunks
    cf = write_cfg(tmp_path, cfg)
    cmd = [SNAKEMAKE, "-j2", "--snakefile", str(ROOT / "Snakefile"), "--directory",
           str(tmp_path), "--configfile", str(cf)]
    work = tmp_path / "results" / name / ".study.zarr.partial"
    log = open(tmp_path / f"{name}.log", "w")
    # Ctrl-C must mean Ctrl-C even where this test runs with SIGINT ignored (a CI started
    # with nohup or `&` inherits SIG_IGN, and Python then never raises KeyboardInterrupt)
    p = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        runner, done = freeze_runner_mid_study(work, p.pid, 48, chunks_done)
    except BaseException:
        os.killpg(p.pid, signal.SIGKILL)
        p.wait()
        log.close()
        raise
    log.close()
    return cfg, cmd, work, p, runner


def _same_as_reference(cfg, store):
    spec, X = prepared(cfg)
    ref = run_chunk("debrisflow", spec["scene_yaml"], spec["problem"]["names"], X)
    ds = S.open_verified(store).load()
    for k in ("arrival_time", "peak_depth", "reached", "gauge_depth", "steps"):
        assert np.array_equal(ds[k].values, ref[k]), k


def test_killed_study_resumes_to_the_same_numbers(tmp_path):
    cfg, cmd, work, p, runner = _start_and_wait_for_chunks(tmp_path, "resume")
    try:
        os.killpg(p.pid, signal.SIGINT)  # Ctrl-C: snakemake, the simulate job, its workers
        runner.resume()  # it meets the pending SIGINT first thing
        p.wait(timeout=120)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    first = (tmp_path / "resume.log").read_text()[-3000:]
    assert p.returncode != 0, first
    assert not (tmp_path / "results" / "resume" / "study.zarr").exists(), first
    left = S.pending_chunks(work)
    assert 0 < len(left) < 48, f"finished chunks survive the interruption ({len(left)} " \
        f"pending)\n{first}"
    assert S.verify(work) == [], first
    r = subprocess.run(cmd[:1] + ["results/resume/study.zarr.done"] + cmd[1:],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, first + "\n----- resumed:\n" + r.stderr[-3000:]
    log = (tmp_path / "results" / "resume" / "logs" / "simulate.log").read_text()
    assert re.search(rf"resuming: {8 * (48 - len(left))}/384 runs already done, "
                     rf"{len(left)} of 48 chunks to go", log), log
    _same_as_reference(cfg, tmp_path / "results" / "resume" / "study.zarr")
    assert S.verify(work) == []  # kept beside study.zarr, for the next rerun of the job


def test_after_kill_9_every_command_a_user_is_told_works_as_typed(tmp_path):
    """kill -9 of Snakemake alone, mid-study: the runner (watching Snakemake's pid), tee
    and the dask workers end by themselves. Then the commands a user is told to type, as
    typed, without -j/--cores: Snakemake's own recovery (`snakemake --unlock`), a dry run,
    the lint, the rule graph; the rerun keeps every finished run, and once the study is
    done `snakemake --report study-report.zip` packs its report; a forced rerun of the
    simulate job recomputes nothing."""
    cfg, cmd, work, p, runner = _start_and_wait_for_chunks(tmp_path, "kill9")
    procs = psutil.Process(p.pid).children(recursive=True)
    assert runner in procs
    try:
        os.kill(p.pid, signal.SIGKILL)  # Snakemake only, not its process group
        p.wait(timeout=60)
        runner.resume()  # it finds its parent gone and stops
        gone, alive = psutil.wait_procs(procs, timeout=90)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(p.pid, signal.SIGKILL)
    assert not alive, f"orphans still running: {[q.cmdline() for q in alive]}"
    done_at_kill = 48 - len(S.pending_chunks(work))
    assert S.verify(work) == []
    first = (tmp_path / "results" / "kill9" / "logs" / "simulate.log").read_text()
    assert "has ended: stopping" in first, first[-2000:]

    # as a user types them: in the study's folder, the config given, no -j
    typed = [SNAKEMAKE, "--snakefile", str(ROOT / "Snakefile"), "--configfile",
             str(tmp_path / "cfg.yaml")]

    def user(*args, timeout=120):
        return subprocess.run(typed + list(args), capture_output=True, text=True,
                              timeout=timeout, cwd=tmp_path)

    r = user("-j2")  # the study again: Snakemake finds its lock and says how to lift it
    assert r.returncode != 0 and "--unlock" in r.stderr + r.stdout, r.stderr[-2000:]
    r = user("--unlock")
    assert r.returncode == 0, r.stderr[-2000:]
    r = user("-n")
    assert r.returncode == 0 and "simulate" in r.stdout, (r.stdout + r.stderr)[-2000:]
    r = user("--lint")
    assert r.returncode == 0, (r.stdout + r.stderr)[-2000:]
    r = user("--rulegraph")
    assert r.returncode == 0, r.stderr[-2000:]
    edges = set(re.findall(r"^\s*(\d+) -> (\d+)", r.stdout, re.M))
    names = dict(re.findall(r'^\s*(\d+)\[label = "(\w+)"', r.stdout, re.M))
    assert {(names[a], names[b]) for a, b in edges} >= {
        ("sample", "simulate"), ("simulate", "noise"), ("simulate", "analyze"),
        ("noise", "analyze"), ("analyze", "report"), ("report", "all")}, r.stdout
    r = user("-j2", timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    log = (tmp_path / "results" / "kill9" / "logs" / "simulate.log").read_text()
    assert f"resuming: {8 * done_at_kill}/384 runs already done" in log, log
    store = tmp_path / "results" / "kill9" / "study.zarr"
    _same_as_reference(cfg, store)
    r = user("--report", "study-report.zip", timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    with zipfile.ZipFile(tmp_path / "study-report.zip") as z:
        assert any(n.endswith("report.html") for n in z.namelist()), z.namelist()
    # the job forced to run again (the runner deletes study.zarr first): nothing recomputed
    r = user("-j2", "--forcerun", "simulate", timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    log = (tmp_path / "results" / "kill9" / "logs" / "simulate.log").read_text()
    assert "all 384 runs already in" in log and "nothing to rerun" in log, log
    assert not re.search(r"\d+ runs in [\d.]+ s wall", log), log
    _same_as_reference(cfg, store)
