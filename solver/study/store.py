"""``study.zarr``: created once at its full shape, then filled chunk by chunk.

Layout (INTERFACE.md "Study"): dimensions ``sample``, ``gauge`` (and
``gauge_time`` for the hydrographs); one variable per study parameter,
named by its dotted scene key, ``(sample)``; ``arrival_time``,
``peak_depth``, ``reached`` ``(sample, gauge)``; ``status``, ``wall_time``,
``steps``, ``runout`` ``(sample)``; ``gauge_depth (sample, gauge,
gauge_time)``.  Attributes hold the scene (YAML), the SALib problem (JSON),
N, the seed, second_order and the software versions.

The store is written once with every sample ``pending`` (NaN outputs); each
finished chunk is then written into its own chunk-aligned region (asserted:
zarr does not refuse a misaligned numpy region write, it races), data first
and ``status`` last, so a chunk whose status is not ``pending`` is complete.
A study started again skips those chunks.  Metadata is never consolidated
(``consolidated=False`` throughout), so region writes cannot leave it stale.
"""

from __future__ import annotations

import hashlib
import json
import platform
import warnings
from importlib import metadata
from pathlib import Path

import numpy as np
import xarray as xr

PENDING = "pending"
OK = "ok"
SAMPLE_VARS = ("arrival_time", "peak_depth", "reached", "gauge_depth", "wall_time", "steps",
               "runout")
PACKAGES = ("numpy", "numba", "SALib", "dask", "distributed", "xarray", "zarr", "scipy",
            "debrisflow")


def versions() -> dict:
    out = {"python": platform.python_version()}
    for p in PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = "not installed"
    return out


def code_hash() -> str:
    """A hash of the source that makes a sample's numbers: a resumed study must use the same."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        rel = p.relative_to(root).parts
        if rel[0] == "study" and rel[-1] != "evaluate.py":
            continue  # the study's plumbing does not change a sample's numbers
        h.update(str(p.relative_to(root)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


def fingerprint(model, scene_yaml, problem, N, seed, second_order, chunk, X) -> str:
    h = hashlib.sha256()
    h.update(json.dumps([model, scene_yaml, problem, int(N), int(seed), bool(second_order),
                         int(chunk), code_hash()], sort_keys=True).encode())
    h.update(np.ascontiguousarray(X, dtype=np.float64).tobytes())
    return h.hexdigest()[:24]


def create(path, *, X, problem, N, seed, second_order, scene_yaml, gauges, gauge_time, t_end,
           chunk, outputs, model="debrisflow", study_name="study", extra_attrs=None):
    """Write the full-shape store at ``path`` (overwriting), every sample pending."""
    n, D = X.shape
    ng, nh = len(gauges), len(gauge_time)
    names = problem["names"]
    assert D == len(names)
    data = {}
    for j, name in enumerate(names):
        lo, hi = problem["bounds"][j]
        data[name] = (("sample",), np.asarray(X[:, j], dtype=np.float64),
                      {"long_name": f"study parameter {name} (scene key)",
                       "units": _units(name), "bounds": [lo, hi]})
    data.update({
        "arrival_time": (("sample", "gauge"), np.full((n, ng), np.nan),
                         {"units": "s", "long_name": "first time the gauge depth exceeds "
                          "output.depth_threshold; t_end where never reached (censored)"}),
        "peak_depth": (("sample", "gauge"), np.full((n, ng), np.nan),
                       {"units": "m", "long_name": "largest depth at the gauge"}),
        "reached": (("sample", "gauge"), np.zeros((n, ng), dtype=bool),
                    {"units": "1", "long_name": "the flow reached the gauge before t_end"}),
        "gauge_depth": (("sample", "gauge", "gauge_time"),
                        np.full((n, ng, nh), np.nan, dtype=np.float32),
                        {"units": "m", "long_name": "flow depth at the gauge (hydrograph, "
                         "float32)"}),
        "status": (("sample",), np.array([PENDING] * n, dtype=object),
                   {"units": "1", "long_name": "ok, pending, or 'failed: <error>'"}),
        "wall_time": (("sample",), np.full(n, np.nan),
                      {"units": "s", "long_name": "the solver's wall time for the sample"}),
        "steps": (("sample",), np.full(n, -1, dtype=np.int64),
                  {"units": "1", "long_name": "time steps of the run (-1: not run)"}),
        "runout": (("sample",), np.full(n, np.nan),
                   {"units": "m", "long_name": "farthest point deeper than the threshold at "
                    "the end (NaN: none)"}),
    })
    coords = {
        "sample": ("sample", np.arange(n), {"long_name": "sample number (row of the Sobol "
                                             "matrix)", "units": "1"}),
        "gauge": ("gauge", np.asarray(gauges, dtype=float),
                  {"units": "m", "long_name": "gauge position downslope of the gate"}),
        "gauge_time": ("gauge_time", np.asarray(gauge_time, dtype=float),
                       {"units": "s", "long_name": "hydrograph sample time"}),
    }
    fp = fingerprint(model, scene_yaml, problem, N, seed, second_order, chunk, X)
    attrs = {
        "title": f"debrisflow Sobol study {study_name}",
        "study": study_name,
        "model": model,
        "scene": scene_yaml,
        "problem": json.dumps(problem),
        "N": int(N),
        "seed": int(seed),
        "second_order": int(bool(second_order)),
        "outputs": json.dumps(list(outputs)),
        "t_end": float(t_end),
        "chunk": int(chunk),
        "runs": int(n),
        "versions": json.dumps(versions()),
        "code_hash": code_hash(),
        "fingerprint": fp,
        "complete": 0,
    }
    attrs.update(extra_attrs or {})
    ds = xr.Dataset(data, coords=coords, attrs=attrs)
    enc = {}
    for v in ds.data_vars:
        shape = ds[v].shape
        enc[v] = {"chunks": (min(chunk, n),) + tuple(shape[1:])}
    ds.to_zarr(str(path), mode="w", consolidated=False, encoding=enc)
    return fp


def _units(name):
    if name.endswith("_deg"):
        return "deg"
    from solver.study.config import _schema_spec

    spec = _schema_spec(name)
    u = getattr(spec, "units", "1")
    return "1" if u in ("-", "") else u


def open_zarr(path) -> xr.Dataset:
    """Open a zarr store lazily (unconsolidated); Snakemake's ``.snakemake_timestamp``
    file inside a directory output is not a zarr node and is ignored quietly."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*snakemake_timestamp.*")
        return xr.open_zarr(str(path), consolidated=False)


open_store = open_zarr


def chunk_bounds(n: int, chunk: int):
    """[(start, stop)] of the chunks along ``sample``."""
    return [(a, min(a + chunk, n)) for a in range(0, n, chunk)]


def pending_chunks(path):
    """Indices of the chunks that still hold a pending sample."""
    ds = open_store(path)
    status = status_array(ds)
    chunk = int(ds.attrs["chunk"])
    out = [i for i, (a, b) in enumerate(chunk_bounds(status.size, chunk))
           if np.any(status[a:b] == PENDING)]
    ds.close()
    return out


class Writer:
    """Writes finished chunks into their regions of an open store (one process only).

    Region writes go straight to the zarr arrays (an xarray region write re-reads
    the metadata each time: 3x slower); each region is asserted chunk-aligned.
    """

    def __init__(self, path):
        import zarr

        self.group = zarr.open_group(str(path), mode="r+")
        self.arrays = {k: self.group[k] for k in SAMPLE_VARS + ("status",)}
        self.n = int(self.arrays["status"].shape[0])
        self.chunk = int(self.arrays["status"].chunks[0])
        for k, a in self.arrays.items():
            if a.chunks[0] != self.chunk:
                raise AssertionError(f"{k}: chunks of {a.chunks[0]} samples, status has "
                                     f"{self.chunk}")

    def write(self, start: int, stop: int, result: dict):
        """Write one finished chunk: data first, ``status`` last."""
        check_aligned(start, stop, self.chunk, self.n)
        for k in SAMPLE_VARS:
            v = np.asarray(result[k])
            if v.shape != (stop - start,) + self.arrays[k].shape[1:]:
                raise AssertionError(f"{k}: shape {v.shape} for region [{start}, {stop})")
            self.arrays[k][start:stop] = v
        st = np.array([str(x) for x in result["status"]], dtype=object)
        if st.size != stop - start or np.any(st == PENDING):
            raise AssertionError("a finished chunk must give every sample a status")
        self.arrays["status"][start:stop] = st


def check_aligned(start, stop, chunk, n):
    """A region must start on a chunk boundary and end on one (or at the end)."""
    if start % chunk or not start < stop <= n or (stop % chunk and stop != n):
        raise AssertionError(f"region [{start}, {stop}) is not aligned to chunks of {chunk} "
                             f"samples (of {n}): zarr would race on a shared chunk")


def write_chunk(path, start: int, stop: int, result: dict, chunk: int, n: int):
    """Write one finished chunk into its region (see :class:`Writer`)."""
    w = Writer(path)
    if (w.chunk, w.n) != (chunk, n):
        raise AssertionError(f"the store has chunks of {w.chunk} of {w.n} samples, not "
                             f"{chunk} of {n}")
    w.write(start, stop, result)


def set_attrs(path, **attrs):
    import zarr

    g = zarr.open_group(str(path), mode="r+")
    g.attrs.update(attrs)


def failed_samples(ds) -> list:
    """[(sample, status)] of the failed samples."""
    status = status_array(ds)
    return [(int(i), status[i]) for i in np.nonzero(np.char.startswith(status, "failed"))[0]]


def load_problem(ds) -> dict:
    return json.loads(ds.attrs["problem"])


def status_array(ds) -> np.ndarray:
    """``status`` as a numpy array of str (zarr 3 gives numpy's StringDType)."""
    return np.array([str(s) for s in np.asarray(ds["status"].values, dtype=object)], dtype=str)
