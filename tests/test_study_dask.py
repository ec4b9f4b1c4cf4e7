"""The dask fan-out: identical numbers with 1 or 2 workers, resume, a dying worker, rerun."""

import json
import logging
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
import zarr
from distributed import Client, LocalCluster

from solver.errors import InputError, RerunMismatch, SimulationError
from solver.study import evaluate
from solver.study import store as S
from solver.study.evaluate import SINGLE_THREAD_ENV, run_chunk
from solver.study.rerun import rerun
from solver.study.runner import simulate
from solver.study.testing import prepared, tiny_config

pytestmark = [pytest.mark.timeout(300), pytest.mark.slow]
NUMBERS = ("arrival_time", "peak_depth", "reached", "gauge_depth", "steps", "runout")


@pytest.fixture(scope="module")
def tiny():
    # chunks of 8 runs: 12 chunks, so a study can be interrupted between them
    return prepared(tiny_config(N=8, chunk=8))


@pytest.fixture(scope="module")
def reference(tiny):
    """Every sample run in this process, one by one: what any study must store."""
    spec, X = tiny
    return run_chunk("debrisflow", spec["scene_yaml"], spec["problem"]["names"], X)


def _cluster(n):
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address=None, env=dict(SINGLE_THREAD_ENV),
                           silence_logs=logging.ERROR)
    return cluster, Client(cluster)


@pytest.fixture(scope="module")
def client2():
    cluster, client = _cluster(2)
    yield client
    client.close()
    cluster.close()


def assert_same(store, ref):
    ds = S.open_zarr(store).load()
    for k in NUMBERS:
        a, b = ds[k].values, np.asarray(ref[k])
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), k
    assert list(S.status_array(ds)) == list(ref["status"])
    return ds


def test_reference_is_sane(tiny, reference):
    spec, X = tiny
    assert X.shape == (96, 5)
    assert set(reference["status"]) == {"ok"}
    arr = reference["arrival_time"]
    assert np.all(np.isfinite(arr)) and np.all((arr >= 0) & (arr <= 8.0))
    assert np.all(arr[:, 0] < arr[:, 1])  # gauge 2 m before 33 m


def test_two_workers_and_one_worker_store_identical_numbers(tmp_path, tiny, reference,
                                                            client2):
    spec, X = tiny
    simulate(spec, X, tmp_path / "two.zarr", client=client2)
    ds = assert_same(tmp_path / "two.zarr", reference)
    # the layout of docs/interface.md
    for name in spec["problem"]["names"]:
        assert ds[name].dims == ("sample",) and np.array_equal(ds[name].values,
                                                              X[:, spec["problem"]["names"]
                                                                .index(name)])
    for k in ("arrival_time", "peak_depth", "reached"):
        assert ds[k].dims == ("sample", "gauge")
    assert ds["status"].dims == ("sample",) and ds["wall_time"].dims == ("sample",)
    assert ds["arrival_time"].attrs["units"] == "s" and ds["peak_depth"].attrs["units"] == "m"
    for a in ("scene", "problem", "N", "seed", "second_order", "versions"):
        assert a in ds.attrs
    assert ds.attrs["N"] == 8 and ds.attrs["seed"] == 7
    assert "numba" in ds.attrs["versions"] and "SALib" in ds.attrs["versions"]
    cluster, client1 = _cluster(1)
    try:
        simulate(spec, X, tmp_path / "one.zarr", client=client1)
    finally:
        client1.close()
        cluster.close()
    assert_same(tmp_path / "one.zarr", reference)


def test_interrupted_study_resumes_only_unfinished_chunks(tmp_path, tiny, reference, client2):
    spec, X = tiny
    out = tmp_path / "study.zarr"
    work = tmp_path / ".study.zarr.partial"
    written = []

    def stop_after_three(chunks):
        written.extend(chunks)
        if len(written) >= 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        simulate(spec, X, out, client=client2, on_task=stop_after_three)
    assert not out.exists() and work.exists()
    pending = S.pending_chunks(work)
    assert 0 < len(pending) == 12 - len(written) and not set(pending) & set(written)
    logs = []
    stats = simulate(spec, X, out, client=client2, log=logs.append)
    assert stats["runs"] == 8 * len(pending)
    assert any(f"resuming: {8 * len(written)}/96 runs already done" in m for m in logs)
    ds = assert_same(out, reference)
    assert len(__import__("json").loads(ds.attrs["sessions"])) == 1
    # the work store is kept beside the published one (a build system that deletes
    # study.zarr to rerun the job deletes no finished run), chunk files shared as hard links
    assert S.verify(work) == [] and S.verify(out) == []
    f = "peak_depth/c/0/0"
    assert (out / f).stat().st_ino == (work / f).stat().st_ino
    shutil.rmtree(out)
    logs = []
    assert simulate(spec, X, out, client=client2, log=logs.append)["runs"] == 0
    assert_same(out, reference)


def test_changed_study_does_not_resume_a_foreign_partial_store(tmp_path, tiny, client2):
    spec, X = tiny

    def stop(chunks):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        simulate(spec, X, tmp_path / "s.zarr", client=client2, on_task=stop)
    other = dict(spec, seed=8)
    logs = []
    simulate(other, X, tmp_path / "s.zarr", client=client2, log=logs.append)
    assert any("starting afresh" in m for m in logs)


def test_a_worker_that_dies_mid_study_loses_no_finished_sample(tmp_path, tiny, reference):
    spec, X = tiny
    cluster, client = _cluster(2)
    try:
        pids = client.run(os.getpid)
        killed = []

        def kill_one(chunks):
            if not killed:
                pid = sorted(pids.values())[0]
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)

        simulate(spec, X, tmp_path / "study.zarr", client=client, on_task=kill_one)
        assert killed
        assert killed[0] not in client.run(os.getpid).values()  # it really died
    finally:
        client.close()
        cluster.close()
    assert_same(tmp_path / "study.zarr", reference)


def test_failed_sample_is_recorded_not_dropped(monkeypatch, tiny):
    spec, X = tiny
    real = evaluate.run  # the solver's run, as the chunk calls it

    names = spec["problem"]["names"]

    def flaky(scene, progress=None):
        if [getattr(getattr(scene, k.split(".")[0]), k.split(".")[1]) for k in names] \
                == list(X[2]):
            raise SimulationError("the solution became non-finite at t = 0.5 s, x = 3 m")
        return real(scene, progress)

    monkeypatch.setattr(evaluate, "run", flaky)
    r = run_chunk("debrisflow", spec["scene_yaml"], spec["problem"]["names"], X[:4])
    assert r["status"][2].startswith("failed: SimulationError: the solution became non-finite")
    assert [s for i, s in enumerate(r["status"]) if i != 2] == ["ok"] * 3
    assert np.all(np.isnan(r["arrival_time"][2])) and not r["reached"][2].any()
    bad = X[:1].copy()
    bad[0, 3] = 1.5  # pore_pressure.body > 1: the scene refuses it
    r = run_chunk("debrisflow", spec["scene_yaml"], spec["problem"]["names"], bad)
    assert r["status"][0].startswith("failed: InputError: pore_pressure.body")


@pytest.fixture(scope="module")
def finished(tmp_path_factory, tiny, client2):
    spec, X = tiny
    out = tmp_path_factory.mktemp("fin") / "study.zarr"
    simulate(spec, X, out, client=client2)
    return out


def _debrisflow(*args):
    exe = Path(sys.executable).parent / "debrisflow"
    return subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True,
                          timeout=120)


def test_rerun_reproduces_a_sample_exactly(finished, tmp_path):
    summary = rerun(finished, 17, out=tmp_path / "s17.zarr", log=lambda m: None)
    ds = S.open_zarr(finished)
    assert [g["peak_depth"] for g in summary["gauges"]] == list(ds["peak_depth"].values[17])
    run_ds = xr.open_zarr(tmp_path / "s17.zarr", consolidated=False)
    assert {"depth", "velocity", "gauge_depth"} <= set(run_ds.data_vars)
    r = _debrisflow("rerun", finished, 5, "--json")
    assert r.returncode == 0, r.stderr
    assert "reproduces the stored arrival times and peak depths exactly" in r.stderr
    assert json.loads(r.stdout)["scene"] == "usgs-flume-1995"


def test_rerun_mismatch_and_bad_input(finished, tmp_path):
    bad = tmp_path / "tampered.zarr"
    shutil.copytree(finished, bad)
    g = zarr.open_group(str(bad), mode="r+")
    g["peak_depth"][4, 1] = g["peak_depth"][4, 1] + 1e-12
    with pytest.raises(RerunMismatch, match="gauge 33 m peak depth"):
        rerun(bad, 4, log=lambda m: None)
    assert _debrisflow("rerun", bad, 4).returncode == 4
    assert _debrisflow("rerun", bad, 3).returncode == 0
    with pytest.raises(InputError, match="sample number"):
        rerun(finished, 96, log=lambda m: None)
    r = _debrisflow("rerun", finished, 1000)
    assert r.returncode == 2 and "SAMPLE" in r.stderr
    r = _debrisflow("rerun", tmp_path / "nope.zarr", 1)
    assert r.returncode == 2 and "no such store" in r.stderr
