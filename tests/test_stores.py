"""The study store: its skeleton written by xarray's own to_zarr, its chunks region by
region; finished stores are consolidated and open without warnings; the work store never
is consolidated; Snakemake's markers sit beside the stores, not in them.

The same through a real `snakemake -j2` run: tests/test_study_snakemake.py
(test_stores_open_without_warnings)."""

import json
import warnings

import numpy as np
import pytest
import xarray as xr
import zarr

from solver.cli import main
from solver.study import markers
from solver.study import store as S
from solver.study.evaluate import run_chunk
from solver.study.runner import simulate
from solver.study.testing import prepared, tiny_config
from solver.zarrio import is_consolidated, open_dataset, write_dataset


def open_quietly(store):
    """Open ``store`` with xarray's and zarr's defaults, and list its files, every warning
    an error; return its arrays' names."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with xr.open_zarr(store) as ds:  # consolidated=None: xarray's guess
            ds.load()
        names = set(dict(zarr.open_group(str(store), mode="r").members()))
        assert set(dict(zarr.open_group(str(store), mode="r", use_consolidated=False)
                        .members())) == names
    return names


def test_run_dataset_is_consolidated(tmp_path, capsys):
    out = tmp_path / "run.zarr"
    assert main(["run", "dambreak", "--set", "numerics.cells=100", "--out", str(out)]) == 0
    assert is_consolidated(out)
    assert {"depth", "velocity", "arrival_time"} <= open_quietly(out)
    # written again over itself (--out an existing store): still consolidated, same arrays
    assert main(["run", "dambreak", "--set", "numerics.cells=100", "--out", str(out)]) == 0
    assert is_consolidated(out) and "depth" in open_quietly(out)


def test_open_dataset_says_consolidated_explicitly(tmp_path):
    ds = xr.Dataset({"a": ("x", np.arange(3.0))})
    ds.to_zarr(tmp_path / "plain.zarr", consolidated=False)
    assert not is_consolidated(tmp_path / "plain.zarr")
    assert not is_consolidated(tmp_path / "nothing.zarr")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # xarray's guess warns on an unconsolidated store
        assert open_dataset(tmp_path / "plain.zarr")["a"].values.tolist() == [0.0, 1.0, 2.0]
    with pytest.raises(ValueError, match="Consolidated metadata requested"):
        open_dataset(tmp_path / "plain.zarr", consolidated=True)


@pytest.fixture(scope="module")
def client():
    import logging

    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                           dashboard_address=None, silence_logs=logging.ERROR)
    c = Client(cluster)
    yield c
    c.close()
    cluster.close()


@pytest.fixture(scope="module")
def ish():
    """An Ishigami study of 96 runs (no solver: fast)."""
    spec, X = prepared(tiny_config(N=8, chunk=16))
    spec = dict(spec, model="ishigami", scene_yaml="")
    X = np.random.default_rng(3).uniform(-np.pi, np.pi, size=X.shape)
    return spec, X, run_chunk("ishigami", "", spec["problem"]["names"], X)


def test_published_study_is_consolidated_and_the_work_store_is_not(tmp_path, ish, client):
    spec, X, ref = ish
    out, work = tmp_path / "study.zarr", tmp_path / ".study.zarr.partial"
    simulate(spec, X, out, client=client, log=lambda m: None)
    assert is_consolidated(out) and not is_consolidated(work)
    assert {"status", "arrival_time", "peak_depth"} <= open_quietly(out)
    meta = json.loads((out / "zarr.json").read_text())
    assert meta["attributes"]["complete"] == 1  # the attributes as finally set
    assert set(meta["consolidated_metadata"]["metadata"]) >= {"status", "arrival_time"}
    ds = S.open_verified(out).load()
    assert np.array_equal(ds["peak_depth"].values, ref["peak_depth"], equal_nan=True)

    # a published study without its work store is adopted as the work store: its attributes
    # are written unconsolidated there, and published consolidated again; the marker an
    # older Snakemake rule (a directory output) left in the store is not carried along
    import shutil

    shutil.rmtree(work)
    (out / ".snakemake_timestamp").write_text("")
    logs = []
    stats = simulate(spec, X, out, client=client, log=logs.append)
    assert stats["runs"] == 0 and any("resuming from it" in m for m in logs), logs
    assert not is_consolidated(work) and is_consolidated(out)
    assert not (out / ".snakemake_timestamp").exists()
    assert not (work / ".snakemake_timestamp").exists()
    open_quietly(out)
    assert S.verify(out) == []


def test_noise_and_sobol_stores_are_written_consolidated_and_whole(tmp_path):
    from solver.study.analyze import write_finished
    from solver.study.noise import write_store

    ds = xr.Dataset({"S1": (("output", "parameter"), np.ones((2, 3)))},
                    coords={"output": np.array(["arrival_time", "peak_depth"], dtype=object)},
                    attrs={"N": 8})
    for write, name in ((write_finished, "sobol.zarr"), (write_store, "noise.zarr")):
        p = tmp_path / name
        p.mkdir()
        (p / ".snakemake_timestamp").write_text("")  # what a directory() output held
        write(ds, p)
        assert is_consolidated(p) and not (p / ".snakemake_timestamp").exists(), name
        assert open_quietly(p) == {"S1", "output"}, name
        assert [q.name for q in tmp_path.glob(f".{name}.creating-*")] == [], name


def test_a_marker_names_its_store_as_written(tmp_path):
    """A marker holds the hash of its store's metadata (an empty one would look unchanged
    to Snakemake, which compares checksums); one whose store is gone or was written anew
    is dropped when the workflow is read; so is a sample summary without its dataset."""
    store = tmp_path / "sobol.zarr"
    done = tmp_path / markers.marker("sobol.zarr")
    assert done.name == "sobol.zarr.done"
    with pytest.raises(SystemExit, match="not a zarr store"):
        markers.write(store, done)
    assert not done.exists()
    ds = xr.Dataset({"S1": ("x", np.arange(3.0))}, attrs={"history": "first"})
    write_dataset(ds, store, mode="w")
    assert markers.main([str(store), str(done)]) == 0
    first = done.read_text()
    assert json.loads(first)["zarr_json_sha256"] == markers.store_digest(store)
    assert markers.drop_stale([(done, store)]) == [] and done.exists()
    write_dataset(ds.assign_attrs(history="second"), store, mode="w")  # written anew
    assert markers.drop_stale([(done, store)]) == [str(done)] and not done.exists()
    markers.write(store, done)
    assert done.read_text() != first
    import shutil

    shutil.rmtree(store)  # deleted by hand
    assert markers.drop_stale([(done, store)]) == [str(done)] and not done.exists()
    done.write_text("")  # an empty marker (touch) names nothing
    assert markers.drop_stale([(done, store)]) == [str(done)]
    assert markers.drop_stale([(done, store)]) == []  # none: nothing to drop

    samples = tmp_path / "samples"
    samples.mkdir()
    (samples / "sample_3.json").write_text("{}")
    (samples / "sample_4.json").write_text("{}")
    write_dataset(ds, samples / "sample_4.zarr", mode="w")
    assert markers.drop_orphan_summaries(samples) == [str(samples / "sample_3.json")]
    assert (samples / "sample_4.json").exists()
    assert markers.drop_orphan_summaries(tmp_path / "no-such-folder") == []


def _chunk_files(store, name):
    """The chunk files of one array of a zarr 3 store."""
    return sorted(p for p in (store / name / "c").rglob("*") if p.is_file())


def _create(path, X, spec, model, chunk):
    from solver.study.evaluate import gauge_layout

    g, gt, te = gauge_layout(spec["scene_yaml"]) if model == "debrisflow" else (
        np.array([0.0]), np.array([0.0]), float("nan"))
    return S.create(path, X=X, problem=spec["problem"], N=spec["N"], seed=spec["seed"],
                    second_order=True, scene_yaml=spec["scene_yaml"], gauges=g,
                    gauge_time=gt, t_end=te, chunk=chunk,
                    outputs=["arrival_time", "peak_depth"], model=model)


@pytest.mark.parametrize("model", ["debrisflow", "ishigami"])
def test_a_new_study_store_is_every_sample_pending(tmp_path, model):
    """store.create writes its skeleton with xarray's to_zarr(compute=False): every sample
    pending, its outputs the fill values (NaN; False for reached; -1 for steps) with no
    chunk file written for them (but for steps' -1, which is not zarr's fill value 0), the
    parameters and coordinates written, units on every variable, and the outputs in chunks
    of `chunk` samples, the unit the runner writes and resumes by."""
    spec, X = prepared(tiny_config(N=8, chunk=8))
    spec = dict(spec, scene_yaml="") if model == "ishigami" else spec
    path, n = tmp_path / "study.zarr", X.shape[0]
    fp = _create(path, X, spec, model, chunk=8)
    assert not is_consolidated(path)
    attrs = S.read_attrs(path)
    assert attrs["fingerprint"] == fp and attrs["runs"] == n and attrs["complete"] == 0
    assert attrs["attrs_sha256"] == S.attrs_hash(attrs)
    ds = S.open_zarr(path).load()
    assert S.status_array(ds).tolist() == [S.PENDING] * n == S.read_status(path).tolist()
    for k in ("arrival_time", "peak_depth", "gauge_depth", "wall_time", "runout"):
        assert np.all(np.isnan(ds[k].values)), k
        assert _chunk_files(path, k) == [], k
    assert not ds["reached"].values.any() and _chunk_files(path, "reached") == []
    assert np.all(ds["steps"].values == -1) and len(_chunk_files(path, "steps")) == n // 8
    assert ds["gauge_depth"].dtype == np.float32 and ds["steps"].dtype == np.int64
    assert ds["arrival_time"].dims == ("sample", "gauge")
    assert ds["gauge_depth"].dims == ("sample", "gauge", "gauge_time")
    for j, name in enumerate(spec["problem"]["names"]):
        assert np.array_equal(ds[name].values, X[:, j]), name
        assert ds[name].attrs["bounds"] == spec["problem"]["bounds"][j]
        assert ds[name].encoding["chunks"] == (n,)  # one chunk of up to 65536 samples
    assert ds["material.phi_bed_deg"].attrs["units"] == "deg"
    assert ds["release.aspect_ratio"].attrs["units"] == "1"
    assert all("units" in ds[k].attrs for k in ds.variables)
    assert np.array_equal(ds["sample"].values, np.arange(n))
    for k in S.SAMPLE_VARS + ("status",):
        assert ds[k].encoding["chunks"] == (8,) + ds[k].shape[1:], k
    assert S.pending_chunks(path) == list(range(n // 8))
    assert S.verify(path) == []
    # created again over itself: replaced atomically, no temporary folder left
    _create(path, X, spec, model, chunk=8)
    assert [p.name for p in tmp_path.iterdir()] == ["study.zarr"]


def test_finished_chunks_are_region_writes_aligned_to_the_chunks(tmp_path, ish):
    """The runner's path (Writer.write, chunk by chunk): a region that is not aligned to the
    store's chunks is refused (zarr would race on the shared chunk); every chunk of a
    finished sample is written, even one that holds only the fill value; the attributes
    stay; a chunk made pending again (Writer.reset) reads as never run."""
    spec, X, ref = ish
    path, n = tmp_path / "study.zarr", X.shape[0]
    fp = _create(path, X, spec, "ishigami", chunk=16)
    w = S.Writer(path)
    assert (w.chunk, w.n) == (16, n)

    def rows(a, b):
        return {k: v[a:b] for k, v in ref.items()}

    for a, b in ((10, 42), (0, 8), (16, 40)):
        with pytest.raises(AssertionError, match="aligned"):
            w.write(a, b, rows(a, b))
    with pytest.raises(AssertionError, match="every sample a status"):
        w.write(0, 16, dict(rows(0, 16), status=[S.PENDING] * 16))
    assert S.pending_chunks(path) == list(range(n // 16))  # nothing was written
    res = {k: np.array(v) for k, v in ref.items()}
    res["reached"][:16] = False  # a chunk of the fill value alone: written all the same
    res["status"] = np.array([str(x) for x in res["status"]], dtype=object)
    res["status"][3] = "failed: a test"
    for a, b in S.chunk_bounds(n, 16):
        w.write(a, b, {k: v[a:b] for k, v in res.items()})
    ds = S.open_zarr(path).load()
    for k in S.SAMPLE_VARS:
        assert np.array_equal(ds[k].values, res[k], equal_nan=True), k
        assert len(_chunk_files(path, k)) == n // 16, k
    assert S.failed_samples(ds) == [(3, "failed: a test")]
    assert S.pending_chunks(path) == [] and S.verify(path) == []
    attrs = S.read_attrs(path)
    assert attrs["fingerprint"] == fp and attrs["attrs_sha256"] == S.attrs_hash(attrs)

    w.reset(16, 32)
    ds = S.open_zarr(path).load()
    assert S.pending_chunks(path) == [1] and S.verify(path) == []
    assert set(S.status_array(ds)[16:32]) == {S.PENDING}
    assert np.all(np.isnan(ds["peak_depth"].values[16:32]))
    assert not ds["reached"].values[16:32].any() and np.all(ds["steps"].values[16:32] == -1)
    assert np.array_equal(ds["peak_depth"].values[32:], res["peak_depth"][32:])

    # the parameters, damaged, are rewritten from the sample matrix
    (path / spec["problem"]["names"][0] / "c" / "0").write_bytes(b"damaged")
    assert [d.array for d in S.verify(path)] == [spec["problem"]["names"][0]]
    S.rewrite_inputs(path, spec["problem"]["names"], X)
    assert S.verify(path) == []
    assert np.array_equal(S.open_zarr(path)[spec["problem"]["names"][0]].values, X[:, 0])
