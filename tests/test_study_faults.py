"""Faults a study must survive: interrupted at any point, killed, run twice at
once, its store damaged, its folder read-only or full.  Each test names the guarantee the
docs/study.md states ("Resume, dying workers, the same numbers", "A damaged store")."""

import contextlib
import errno
import json
import multiprocessing
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import matplotlib.text
import numpy as np
import psutil
import pytest
from zarr.storage import LocalStore

from solver.cli import main
from solver.study import figures as F
from solver.study import store as S
from solver.study.analyze import analyze_store
from solver.study.analyze import main as analyze
from solver.study.config import resolved_scene, validate_config
from solver.study.evaluate import run_chunk
from solver.study.report import main as report
from solver.study.runner import simulate
from solver.study.sample import write_csv
from solver.study.testing import local_client, prepared, tiny_config

pytestmark = [pytest.mark.timeout(300), pytest.mark.slow]
NUMBERS = ("arrival_time", "peak_depth", "reached", "gauge_depth", "steps", "runout")


class Boom(Exception):
    """An interruption injected at one exact store write."""


@contextlib.contextmanager
def fail_at(k, exc=None):
    """The ``k``-th write to any local zarr store raises ``exc`` (default Boom).

    Yields a dict whose ``"writes"`` counts the writes seen (k = 0: never fail).
    """
    orig = LocalStore._set
    seen = {"writes": 0}

    async def _set(self, key, value, exclusive=False):
        seen["writes"] += 1
        if seen["writes"] == k:
            raise exc if exc is not None else Boom(f"write {k} ({key})")
        return await orig(self, key, value, exclusive=exclusive)

    LocalStore._set = _set
    try:
        yield seen
    finally:
        LocalStore._set = orig


def quiet(msg):
    pass


@pytest.fixture(scope="module")
def client1():
    with local_client(1) as client:
        yield client


@pytest.fixture(scope="module")
def ish():
    """An Ishigami study of 96 runs in 12 chunks (no solver: fast)."""
    spec, X = prepared(tiny_config(N=8, chunk=8))
    spec = dict(spec, model="ishigami", scene_yaml="")
    X = np.random.default_rng(3).uniform(-np.pi, np.pi, size=X.shape)
    return spec, X, run_chunk("ishigami", "", spec["problem"]["names"], X)


def assert_same(store, ref, names=None, X=None):
    ds = S.open_verified(store).load()
    for k in NUMBERS:
        a, b = ds[k].values, np.asarray(ref[k])
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), k
    assert list(S.status_array(ds)) == list(ref["status"])
    if names is not None:
        for j, k in enumerate(names):
            assert np.array_equal(ds[k].values, X[:, j]), k
    return ds


def done_chunks_match(work, ref):
    """Every chunk the store calls done holds exactly the reference's numbers."""
    ds = S.open_zarr(work).load()
    status = S.status_array(ds)
    done = S.is_done(status)
    c = int(ds.attrs["chunk"])
    for a, b in S.chunk_bounds(status.size, c):
        if np.all(done[a:b]):
            for k in NUMBERS:
                v, r = ds[k].values[a:b], np.asarray(ref[k])[a:b]
                assert np.array_equal(v, r, equal_nan=v.dtype.kind == "f"), (k, a)
    return int(done.sum())


# ------------------------------------------------------------- 1. interrupted at any point

def _writes(spec, X, folder, client):
    with fail_at(0) as seen:
        S.create(folder / "count.zarr", X=X, problem=spec["problem"], N=spec["N"],
                 seed=spec["seed"], second_order=spec["second_order"], scene_yaml="",
                 gauges=[0.0], gauge_time=[0.0], t_end=float("nan"), chunk=spec["chunk"],
                 outputs=spec["outputs"], model="ishigami", extra_attrs={"sessions": "[]"})
    n_create = seen["writes"]
    with fail_at(0) as seen:
        simulate(spec, X, folder / "all.zarr", client=client, log=quiet)
    return n_create, seen["writes"]


def test_interrupted_at_every_store_write_resumes_to_the_same_numbers(tmp_path, ish,
                                                                      client1):
    """Creation and every chunk write, interrupted at each of their store writes in turn:
    no half-made store is ever taken for a study, no chunk called done holds other
    numbers, and the resumed study stores exactly the uninterrupted numbers."""
    spec, X, ref = ish
    n_create, n_all = _writes(spec, X, tmp_path, client1)
    assert 10 < n_create < n_all
    # every 4th write of the creation (~80 writes) and every 9th of the chunks and the end
    # (each point once: a repeated one would find its folder's study already finished)
    points = sorted({*range(1, n_create + 1, 4), n_create, *range(n_create + 1, n_all + 1, 9),
                     n_all})
    for k in points:
        d = tmp_path / f"k{k}"
        out, work = d / "study.zarr", d / ".study.zarr.partial"
        with fail_at(k), pytest.raises(Boom):
            simulate(spec, X, out, client=client1, log=quiet)
        assert not out.exists(), k
        if k <= n_create:  # during creation: no store yet, only a leftover to delete
            assert not work.exists(), k
        else:
            assert S.verify(work) == [], k  # every chunk file is whole (atomic writes)
            done_chunks_match(work, ref)
        logs = []
        simulate(spec, X, out, client=client1, log=logs.append)
        assert_same(out, ref, spec["problem"]["names"], X)
        assert not list(d.glob("*.creating-*")) and not list(d.glob("*.linking-*")), k


KILLER = """
import os, signal, sys, json
import numpy as np
from zarr.storage import LocalStore
from solver.study.runner import simulate
from solver.study.sample import read_csv
k = int(sys.argv[1])
orig = LocalStore._set
seen = [0]
async def _set(self, key, value, exclusive=False):
    seen[0] += 1
    if seen[0] == k:
        os.kill(os.getpid(), signal.SIGKILL)   # no finally block runs
    return await orig(self, key, value, exclusive=exclusive)
LocalStore._set = _set
if __name__ == "__main__":
    spec = json.load(open(sys.argv[2]))
    names, X = read_csv(sys.argv[3])
    simulate(spec, X, sys.argv[4], workers=1)
"""


def _write_inputs(folder, spec, X):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "study.json").write_text(json.dumps(spec))
    write_csv(folder / "samples.csv", spec["problem"], X)
    return folder / "study.json", folder / "samples.csv"


def test_sigkill_at_chosen_writes_resumes(tmp_path, ish, client1):
    """A real SIGKILL (no cleanup at all) at writes in creation, in the chunks and at the
    end: the next run resumes and stores the same numbers."""
    spec, X, ref = ish
    n_create, n_all = _writes(spec, X, tmp_path, client1)
    (tmp_path / "killer.py").write_text(KILLER)
    for k in (2, n_create // 2, n_create, n_create + 5, (n_create + n_all) // 2, n_all - 1):
        d = tmp_path / f"kill{k}"
        specf, csv = _write_inputs(d, spec, X)
        r = subprocess.run([sys.executable, str(tmp_path / "killer.py"), str(k), str(specf),
                            str(csv), str(d / "study.zarr")], capture_output=True, text=True,
                           timeout=120)
        assert r.returncode == -signal.SIGKILL, r.stderr[-2000:]
        simulate(spec, X, d / "study.zarr", client=client1, log=quiet)
        assert_same(d / "study.zarr", ref, spec["problem"]["names"], X)


def test_a_deleted_status_chunk_is_not_taken_as_done(tmp_path, ish, client1):
    spec, X, ref = ish
    out = tmp_path / "study.zarr"
    simulate(spec, X, out, client=client1, log=quiet)
    work = tmp_path / ".study.zarr.partial"
    os.remove(work / "status" / "c" / "5")
    assert 5 in S.pending_chunks(work)  # '' is not a status: the chunk is not done
    assert [d.array for d in S.verify(work)] == ["status"]
    logs = []
    stats = simulate(spec, X, out, client=client1, log=logs.append)
    assert stats["runs"] == 8 and any("samples 40-47 will be recomputed" in m for m in logs)
    assert_same(out, ref)


# ------------------------------------------------------------- 2. one runner at a time

def _runner(spec_file, csv, out, *extra):
    return [sys.executable, "-m", "solver.study.runner", "--spec", str(spec_file),
            "--samples", str(csv), "--out", str(out), "--workers", "1", *map(str, extra)]


def test_a_second_runner_names_the_holder_and_gives_up(tmp_path, ish):
    spec, X, _ = ish
    specf, csv = _write_inputs(tmp_path, spec, X)
    out = tmp_path / "study.zarr"
    with S.StoreLock(tmp_path / ".study.zarr.partial", timeout=0):
        r = subprocess.run(_runner(specf, csv, out, "--lock-timeout", "0"),
                           capture_output=True, text=True, timeout=120)
    assert r.returncode == 1, r.stderr
    assert "another runner is writing this study" in r.stderr
    assert f"pid {os.getpid()}" in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()


def test_a_second_runner_waits_for_the_first(tmp_path, ish):
    spec, X, ref = ish
    specf, csv = _write_inputs(tmp_path, spec, X)
    out = tmp_path / "study.zarr"
    lock = S.StoreLock(tmp_path / ".study.zarr.partial", timeout=0).acquire()
    p = subprocess.Popen(_runner(specf, csv, out, "--lock-timeout", "200"),
                         stderr=subprocess.PIPE, text=True)
    try:
        for line in p.stderr:  # wait on the runner's own word, not on a clock
            if "waiting for it" in line:
                break
        assert p.poll() is None
    finally:
        lock.release()
    rest = p.stderr.read()
    assert p.wait(timeout=120) == 0, rest
    assert_same(out, ref)


def _descendants(pid):
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def test_the_runner_ends_itself_and_its_workers_when_its_parent_dies(tmp_path):
    """--watch-pid (what the Snakemake rule passes): kill -9 of the watched process stops
    the runner and its dask workers; the finished chunks are kept and resume."""
    spec, X = prepared(tiny_config(N=32, chunk=8))  # 384 real runs, 48 chunks
    specf, csv = _write_inputs(tmp_path, spec, X)
    out, work = tmp_path / "study.zarr", tmp_path / ".study.zarr.partial"
    parent = subprocess.Popen(["sleep", "600"])
    p = subprocess.Popen(_runner(specf, csv, out, "--watch-pid", parent.pid),
                         stderr=subprocess.PIPE, text=True)
    try:
        for line in p.stderr:  # progress lines come after chunks are written
            if "runs (" in line and "runs/s" in line:
                break
        runner = psutil.Process(p.pid)
        runner.suspend()  # frozen mid-study: it cannot finish before its parent dies
        assert S.pending_chunks(work), "the study finished before its parent was killed"
        kids = _descendants(p.pid)
        assert kids, "the runner has no worker processes"
        parent.kill()
        parent.wait()
        runner.resume()
        rest = p.stderr.read()
        assert p.wait(timeout=120) == 143, rest
    finally:
        if p.poll() is None:
            p.kill()
        parent.kill()
    assert "has ended: stopping" in rest and "Traceback" not in rest
    gone, alive = psutil.wait_procs(kids, timeout=60)
    assert not alive, f"orphans left: {alive}"
    left = S.pending_chunks(work)
    assert 0 < len(left) < 48
    assert S.verify(work) == []


# ------------------------------------------------------------- 3. a damaged store

@pytest.fixture(scope="module")
def finished(tmp_path_factory, client1):
    """A finished 96-run flume study (200 cells)."""
    folder = tmp_path_factory.mktemp("finished")
    spec, X = prepared(tiny_config(N=8, chunk=8))
    simulate(spec, X, folder / "study.zarr", client=client1, log=quiet)
    return folder, spec, X


def _copy(finished, tmp_path):
    folder, spec, X = finished
    shutil.copytree(folder, tmp_path / "s", symlinks=True)
    return tmp_path / "s" / "study.zarr", spec, X


def _flip(path, at=7):
    b = bytearray(path.read_bytes())
    b[min(at, len(b) - 1)] ^= 0x01
    path.write_bytes(bytes(b))


DAMAGE = {
    "deleted peak_depth chunk": (lambda s: os.remove(s / "peak_depth" / "c" / "1" / "0"),
                                 "peak_depth chunk 1 (samples 8-15): chunk file missing",
                                 "8-15"),
    "random bytes in a chunk": (lambda s: (s / "gauge_depth" / "c" / "2" / "0" / "0")
                                .write_bytes(os.urandom(300)),
                                "gauge_depth chunk 2 (samples 16-23): unreadable", "16-23"),
    "one flipped byte in a parameter chunk": (
        lambda s: _flip(s / "material.phi_bed_deg" / "c" / "0", 20),
        "material.phi_bed_deg chunk 0 (samples 0-95): unreadable", "0-95"),
    "deleted status chunk": (lambda s: os.remove(s / "status" / "c" / "3"),
                             "status chunk 3 (samples 24-31): chunk file missing", "24-31"),
    "truncated status chunk": (lambda s: (s / "status" / "c" / "0").write_bytes(b""),
                               "status chunk 0 (samples 0-7): unreadable", "0-7"),
}


def _children():
    """The pids of this process's live multiprocessing children (the module's dask worker
    among them)."""
    return {c.pid for c in multiprocessing.active_children()}


@pytest.mark.parametrize("case", list(DAMAGE))
def test_analyze_and_report_refuse_a_damaged_store_naming_samples_and_command(
        case, finished, tmp_path, capsys):
    store, _, _ = _copy(finished, tmp_path)
    damage, words, samples = DAMAGE[case]
    damage(store)
    before = _children()
    assert analyze(["--study", str(store), "--out", str(tmp_path / "sobol.zarr")]) == 2
    err = capsys.readouterr().err
    assert words in err and f"samples {samples}" in err, err
    assert "snakemake -j2 --forcerun simulate" in err and "Traceback" not in err
    assert not (tmp_path / "sobol.zarr").exists()
    assert report(["--study", str(store), "--sobol", str(tmp_path / "x.zarr"), "--out",
                   str(tmp_path / "r.html")]) == 2
    assert words in capsys.readouterr().err and not (tmp_path / "r.html").exists()
    assert _children() == before


def test_every_text_of_every_report_figure_lies_inside_it(finished, tmp_path):
    """Titles, labels and tick labels are not clipped by the figure's edge: the layout
    (tight_layout, then no engine left for savefig to run again) keeps them all in."""
    store, _, _ = _copy(finished, tmp_path)
    analyze_store(store, tmp_path / "sobol.zarr", num_resamples=20)
    ds, sob = S.load_verified(store), S.open_zarr(tmp_path / "sobol.zarr").load()
    plt = F._plt()
    figs = {"indices": F.fig_indices(sob), "s2": F.fig_s2(sob),
            "scatter": F.fig_scatter(ds, "arrival_time"), "envelope": F.fig_envelope(ds),
            "convergence": F.fig_convergence(sob), "runstats": F.fig_runstats(ds)}
    for name, fig in figs.items():
        fig.canvas.draw()
        r = fig.canvas.get_renderer()
        # the union of what was drawn (matplotlib's own: tick labels outside an axis' view
        # are not drawn, and not in it), in inches, against the figure's size
        drawn, size = fig.get_tightbbox(r), fig.get_size_inches()
        assert (drawn.x0 >= -0.01 and drawn.y0 >= -0.01 and drawn.x1 <= size[0] + 0.01
                and drawn.y1 <= size[1] + 0.01), (name, drawn, size)
        n = sum(1 for t in fig.findobj(matplotlib.text.Text) if t.get_text())
        assert n > 10, name  # there are texts to keep in
        plt.close(fig)


def test_tampered_attributes_are_damage(finished, tmp_path, capsys):
    store, _, _ = _copy(finished, tmp_path)
    meta = json.loads((store / "zarr.json").read_text())
    meta["attributes"]["scene"] = meta["attributes"]["scene"].replace("phi_bed_deg: 28",
                                                                      "phi_bed_deg: 29")
    (store / "zarr.json").write_text(json.dumps(meta))
    assert analyze(["--study", str(store), "--out", str(tmp_path / "o.zarr")]) == 2
    assert "defining attributes do not match" in capsys.readouterr().err


@pytest.mark.parametrize("case", ["random bytes in a chunk", "deleted peak_depth chunk"])
def test_rerun_of_a_damaged_sample_exits_2(case, finished, tmp_path, capsys):
    store, _, _ = _copy(finished, tmp_path)
    damage, words, _ = DAMAGE[case]
    damage(store)
    sample = 17 if "random" in case else 9
    assert main(["rerun", str(store), str(sample)]) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err
    assert main(["rerun", str(store), "40"]) == 0  # an intact sample still reruns exactly


@pytest.mark.parametrize("case", list(DAMAGE))
def test_resume_recomputes_only_the_damaged_chunks(case, finished, tmp_path, client1):
    """Damage in the work store (a copy of the published one, sharing its chunk files):
    the next run verifies, recomputes only the damaged chunks (none for a parameter:
    parameters are a function of the sample matrix) and stores the same numbers."""
    store, spec, X = _copy(finished, tmp_path)
    work = store.parent / ".study.zarr.partial"
    ref = S.open_zarr(store).load()
    damage, _, samples = DAMAGE[case]
    damage(work)
    logs = []
    stats = simulate(spec, X, store, client=client1, log=logs.append)
    expect = 0 if "parameter" in case else 8
    assert stats["runs"] == expect, logs
    ds = S.open_verified(store).load()
    for k in NUMBERS + tuple(spec["problem"]["names"]):
        assert np.array_equal(ds[k].values, ref[k].values,
                              equal_nan=ds[k].dtype.kind == "f"), k


# ------------------------------------------------------------- 7. writable places, full disk

@contextlib.contextmanager
def read_only(path):
    """Make ``path`` (a folder, recursively) unwritable, even for root where possible."""
    path = Path(path)
    if os.geteuid() != 0:
        subprocess.run(["chmod", "-R", "a-w", str(path)], check=True)
        try:
            yield
        finally:
            subprocess.run(["chmod", "-R", "u+w", str(path)], check=True)
        return
    r = subprocess.run(["chattr", "-R", "+i", str(path)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"root here cannot make a folder read-only (chattr: {r.stderr.strip()})")
    try:
        yield
    finally:
        subprocess.run(["chattr", "-R", "-i", str(path)], check=True)


def test_read_only_results_folder_is_one_clear_line(tmp_path, ish):
    spec, X, _ = ish
    specf, csv = _write_inputs(tmp_path / "in", spec, X)
    (tmp_path / "results").mkdir()
    with read_only(tmp_path / "results"):
        r = subprocess.run(_runner(specf, csv, tmp_path / "results" / "s" / "study.zarr"),
                           capture_output=True, text=True, timeout=120)
    assert r.returncode == 1, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "cannot write the study store" in lines[0], r.stderr
    assert "Traceback" not in r.stderr


def test_read_only_partial_store_then_resume_bit_for_bit(tmp_path, ish, client1):
    spec, X, ref = ish
    specf, csv = _write_inputs(tmp_path, spec, X)
    out, work = tmp_path / "study.zarr", tmp_path / ".study.zarr.partial"

    def stop(chunks):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        simulate(spec, X, out, client=client1, log=quiet, on_task=stop)
    before = len(S.pending_chunks(work))
    with read_only(work):
        r = subprocess.run(_runner(specf, csv, out), capture_output=True, text=True,
                           timeout=120)
    assert r.returncode == 1, r.stderr
    assert "cannot write the study store" in r.stderr and "Traceback" not in r.stderr
    assert len(S.pending_chunks(work)) == before  # nothing lost, nothing half-done
    simulate(spec, X, out, client=client1, log=quiet)
    assert_same(out, ref)


def test_study_folder_made_read_only_mid_study(tmp_path):
    """The folder turns read-only while chunks are being written: the runner stops with
    one line naming the place and the fix; afterwards the study resumes bit for bit."""
    spec, X = prepared(tiny_config(N=1024, chunk=8))  # 12,288 Ishigami runs, 1,536 chunks
    spec = dict(spec, model="ishigami", scene_yaml="")
    X = np.random.default_rng(5).uniform(-np.pi, np.pi, size=X.shape)
    ref = run_chunk("ishigami", "", spec["problem"]["names"], X)
    specf, csv = _write_inputs(tmp_path / "in", spec, X)
    folder = tmp_path / "study"
    folder.mkdir()
    out, work = folder / "study.zarr", folder / ".study.zarr.partial"
    p = subprocess.Popen(_runner(specf, csv, out), stderr=subprocess.PIPE, text=True)
    lines = []
    try:
        for line in p.stderr:
            lines.append(line)
            if "runs (" in line and "runs/s" in line:
                break
        runner = psutil.Process(p.pid)
        runner.suspend()  # frozen mid-study while its folder turns read-only
        assert S.pending_chunks(work), "the study finished before the folder was read-only"
        with read_only(folder):
            runner.resume()
            rest = p.stderr.read()
            rc = p.wait(timeout=200)
    finally:
        if p.poll() is None:
            p.kill()
    assert rc == 1, "".join(lines) + rest
    assert "cannot write the study store" in rest and "Traceback" not in rest, rest
    assert S.verify(work) == []
    done_chunks_match(work, ref)
    simulate(spec, X, out, workers=1, log=quiet)
    assert_same(out, ref)


def test_full_disk_mid_study_then_resume(tmp_path, ish, client1):
    spec, X, ref = ish
    n_create, n_all = _writes(spec, X, tmp_path, client1)
    out = tmp_path / "full" / "study.zarr"
    full = OSError(errno.ENOSPC, "No space left on device")
    with fail_at(n_create + 20, full), pytest.raises(S.StoreWriteError) as e:
        simulate(spec, X, out, client=client1, log=quiet)
    assert "No space left on device" in str(e.value) and "free space" in str(e.value)
    work = out.parent / ".study.zarr.partial"
    assert S.verify(work) == []
    simulate(spec, X, out, client=client1, log=quiet)
    assert_same(out, ref)


def test_rerun_says_when_the_scene_file_now_differs(tmp_path, client1, capsys):
    """A study follows its scene; a rerun reruns the stored scene exactly, and says when
    the scene file has changed since."""
    scene = tmp_path / "my-flume.yaml"
    cfg = tiny_config(N=8, chunk=8)
    src, _ = resolved_scene(validate_config(cfg))
    scene.write_text(src.to_yaml())
    cfg["study"]["scene"] = str(scene)
    spec, X = prepared(cfg)
    store = tmp_path / "study.zarr"
    simulate(spec, X, store, client=client1, log=quiet)
    assert main(["rerun", str(store), "3"]) == 0
    assert "differs" not in capsys.readouterr().err
    scene.write_text(scene.read_text().replace("density: 2000.0", "density: 2100.0"))
    assert main(["rerun", str(store), "3"]) == 0  # still exact: the stored scene is rerun
    err = capsys.readouterr().err
    assert "now differs" in err and "material.density" in err and "2100" in err, err
