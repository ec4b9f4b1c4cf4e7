"""Small studies and a loopback dask cluster, for the tests and the benchmark."""

from __future__ import annotations

import contextlib
import json
import logging
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from distributed import Client, LocalCluster

from solver.study.config import check_study, validate_config
from solver.study.evaluate import SINGLE_THREAD_ENV
from solver.study.sample import sample, study_spec

#: a scene small enough for tests: 200 cells, 8 s (the flume surge reaches 67 m by ~7 s)
TINY_SCENE = {"numerics.cells": 200, "numerics.t_end": 8.0, "output.times": [1.0, 4.0]}

DEFAULT_PARAMETERS = {
    "material.phi_bed_deg": [24.0, 32.0],
    "material.phi_int_deg": [36.0, 44.0],
    "pore_pressure.head": [0.0, 0.3],
    "pore_pressure.body": [0.5, 0.95],
    "release.aspect_ratio": [0.1, 0.4],
}


def tiny_config(name="tiny", N=8, chunk=16, seed=7, workers=2, scene_overrides=None,
                parameters=None, second_order=True, bootstrap=50, address=None,
                accuracy_in_report=False, noise_samples=6) -> dict:
    """A complete study config (as config/config.yaml would hold it)."""
    return {
        "study": {
            "name": name, "scene": "usgs-flume-1995",
            "scene_overrides": dict(TINY_SCENE if scene_overrides is None else scene_overrides),
            "samples": N, "second_order": second_order, "seed": seed,
            "parameters": dict(parameters or DEFAULT_PARAMETERS),
            "outputs": ["arrival_time", "peak_depth"], "chunk": chunk, "bootstrap": bootstrap,
            "conf_level": 0.95, "accuracy_in_report": accuracy_in_report,
            # a small noise set (2 x noise_samples runs), so test studies stay fast; 6, a
            # number no test uses for study.samples (tests edit the dumped text by value)
            "noise": {"samples": noise_samples, "relative_step": 1e-9, "method": "pair"},
        },
        "dask": {"workers": workers, "threads_per_worker": 1, "scheduler_address": address},
    }


def prepared(cfg: dict):
    """(spec, X) of a config: validated, checked and sampled."""
    cfg = validate_config(cfg)
    check_study(cfg)
    spec = study_spec(cfg)
    return spec, sample(spec["problem"], spec["N"], spec["second_order"], spec["seed"])


def _bin(name):
    cand = Path(sys.executable).parent / name
    return str(cand) if cand.exists() else name


@contextlib.contextmanager
def loopback_cluster(workers=2, folder=None, timeout=60.0):
    """A real ``dask scheduler`` and ``dask worker`` processes on 127.0.0.1.

    Yields the scheduler address; stops every process it started (by its pid).
    """
    tmp = Path(folder or tempfile.mkdtemp(prefix="dask-loopback-"))
    sfile = tmp / "scheduler.json"
    env = dict(os.environ, **SINGLE_THREAD_ENV)
    logs = []
    procs = []
    try:
        log = open(tmp / "scheduler.log", "w")
        logs.append(log)
        procs.append(subprocess.Popen(
            [_bin("dask"), "scheduler", "--host", "127.0.0.1", "--port", "0",
             "--no-dashboard", "--scheduler-file", str(sfile)],
            stdout=log, stderr=subprocess.STDOUT, env=env))
        t0 = time.time()
        while not sfile.exists() or not sfile.read_text().strip():
            if time.time() - t0 > timeout or procs[0].poll() is not None:
                raise RuntimeError("dask scheduler did not start: "
                                   + (tmp / "scheduler.log").read_text())
            time.sleep(0.1)
        address = json.loads(sfile.read_text())["address"]
        for i in range(workers):
            log = open(tmp / f"worker{i}.log", "w")
            logs.append(log)
            procs.append(subprocess.Popen(
                [_bin("dask"), "worker", address, "--nworkers", "1", "--nthreads", "1",
                 "--host", "127.0.0.1", "--no-dashboard", "--name", f"loopback-{i}"],
                stdout=log, stderr=subprocess.STDOUT, env=env))
        with Client(address, timeout="30s") as c:
            c.wait_for_workers(workers, timeout=timeout)
        yield address
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for f in logs:
            f.close()


@contextlib.contextmanager
def local_client(workers=1):
    """A dask client of a local cluster of ``workers`` single-threaded worker processes, as
    the runner starts one (:data:`solver.study.evaluate.SINGLE_THREAD_ENV`), closed after."""
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address=None, env=dict(SINGLE_THREAD_ENV),
                           silence_logs=logging.ERROR)
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()
