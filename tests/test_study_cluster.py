"""Beyond one machine: the study on an existing dask cluster (real processes on loopback)."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from distributed import Client

from solver.study import store as S
from solver.study.evaluate import run_chunk
from solver.study.runner import simulate
from solver.study.testing import loopback_cluster, prepared, tiny_config

pytestmark = [pytest.mark.timeout(300), pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[1]


def test_study_on_a_loopback_scheduler_and_workers(tmp_path):
    cfg = tiny_config(N=8, chunk=16)
    spec, X = prepared(cfg)
    ref = run_chunk("debrisflow", spec["scene_yaml"], spec["problem"]["names"], X)
    with loopback_cluster(workers=2, folder=tmp_path) as address:
        assert address.startswith("tcp://127.0.0.1:")
        logs = []
        stats = simulate(spec, X, tmp_path / "study.zarr", scheduler_address=address,
                         log=logs.append)
        assert stats["workers"] == 2 and stats["runs"] == 96
        assert any(f"using the dask cluster at {address} (2 workers)" in m for m in logs)
        ds = S.open_zarr(tmp_path / "study.zarr").load()
        for k in ("arrival_time", "peak_depth", "reached", "gauge_depth"):
            assert np.array_equal(ds[k].values, ref[k]), k

        # the same study through Snakemake with dask.scheduler_address set: the
        # simulate job takes one Snakemake core (the workers are the cluster's)
        cfg2 = tiny_config(name="remote", N=8, chunk=16, address=address)
        cf = tmp_path / "remote.yaml"
        cf.write_text(yaml.safe_dump(cfg2, sort_keys=False))
        r = subprocess.run(
            [str(Path(sys.executable).parent / "snakemake"), "results/remote/study.zarr.done",
             "-j2", "--snakefile", str(ROOT / "Snakefile"), "--directory", str(tmp_path),
             "--configfile", str(cf)], capture_output=True, text=True, timeout=240)
        assert r.returncode == 0, r.stderr[-3000:]
        log = (tmp_path / "results" / "remote" / "logs" / "simulate.log").read_text()
        assert f"using the dask cluster at {address}" in log
        ds2 = S.open_zarr(tmp_path / "results" / "remote" / "study.zarr").load()
        assert np.array_equal(ds2["peak_depth"].values, ref["peak_depth"])
    # every process the context started is gone
    with pytest.raises(OSError):
        Client(address, timeout="2s")
