"""``study.zarr``: created once at its full shape, then filled chunk by chunk.

Layout (docs/interface.md "Study"): dimensions ``sample``, ``gauge`` (and
``gauge_time`` for the hydrographs); one variable per study parameter,
named by its dotted scene key, ``(sample)``; ``arrival_time``,
``peak_depth``, ``reached`` ``(sample, gauge)``; ``status``, ``wall_time``,
``steps``, ``runout`` ``(sample)``; ``gauge_depth (sample, gauge,
gauge_time)``.  Attributes hold the scene (YAML), the SALib problem (JSON),
N, the seed, second_order and the software versions.

The skeleton is written by xarray's own ``to_zarr(compute=False)``: its encoding
(fill values, ``_FillValue``, dimension names) is xarray's, and the outputs of pending
samples are lazy fill values, never written (nor allocated).  Each finished chunk is
then written into the zarr arrays xarray made (:class:`Writer`).

What makes it trustworthy after a kill, a full disk or a damaged file:

* **Atomic creation.**  The full-shape skeleton (every sample ``pending``,
  NaN outputs) is written into a temporary sibling and renamed into place,
  so a store either does not exist or is complete; an interrupted creation
  leaves only a ``*.creating-<pid>`` folder that the next run deletes.
* **Data first, status last.**  Each finished chunk is written into its own
  chunk-aligned region (checked here: zarr does not refuse a misaligned region
  write of a numpy array, it races), ``status`` last, so a chunk whose status
  is not ``pending`` is complete.  zarr writes every chunk file atomically (a
  temporary file renamed over the old one), so a chunk is either the old
  or the new one, never half of each.
* **Checksums.**  Every chunk of every array carries a CRC32C (zarr 3's
  ``crc32c`` codec, after zstd) and every chunk of a finished sample is written
  even where it holds only the fill value, so a missing chunk file is damage,
  never a silent NaN or ``''``.  The attributes that define the study carry a
  SHA-256 (``attrs_sha256``).  :func:`verify` reads everything back and
  names what is damaged; :func:`open_verified` is what ``analyze``,
  ``report`` and ``rerun`` read through (a damaged store is
  :class:`StoreDamaged`, exit 2, with the samples and the command that
  recomputes them).
* **One writer.**  :class:`StoreLock` is an exclusive ``flock`` held by the
  runner for its lifetime; a second runner names the holder and waits.
  The kernel drops a flock when its process dies, so a lock is never stale.
* **Consolidated once finished.**  The work store's metadata is never
  consolidated (``consolidated=False`` / ``use_consolidated=False`` in every
  write and read of it), so region writes cannot leave it stale; the published
  ``study.zarr`` has its metadata consolidated (:mod:`solver.zarrio`), so it
  opens with ``xarray.open_zarr(path)`` without a warning.
"""

from __future__ import annotations

import errno
import fcntl
import hashlib
import json
import os
import shutil
import socket
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import dask.array as da
import numpy as np
import xarray as xr
import zarr
from zarr.codecs import Crc32cCodec, ZstdCodec

from solver.errors import DebrisflowError

# versions and the source hash are solver.provenance's (every store records them)
from solver.provenance import cf_attrs, code_hash
from solver.study.config import scene_key_spec
from solver.zarrio import consolidate, open_dataset

PENDING = "pending"
OK = "ok"
FAILED_PREFIX = "failed: "
#: samples per chunk of the parameter and ``sample`` arrays (a multiple of ``chunk``)
PARAM_CHUNK_SAMPLES = 65536
#: attributes that define what the store holds: covered by ``attrs_sha256``
DEFINING_ATTRS = ("model", "scene", "problem", "N", "seed", "second_order", "outputs", "t_end",
                  "chunk", "runs", "fingerprint")
SAMPLE_VARS = ("arrival_time", "peak_depth", "reached", "gauge_depth", "wall_time", "steps",
               "runout")
#: what an emulator study's store adds to DEFINING_ATTRS (absent from a Saltelli study's,
#: whose attributes, hash and fingerprint are what they were before the emulator):
#: ``method`` (emulator), ``design`` (sobol or lhs), ``design_runs`` (the training runs)
METHOD_ATTRS = ("method", "design", "design_runs")
#: each output of a sample not run yet: dims (after ``sample``), dtype, value, attributes
OUTPUT_VARS = {
    "arrival_time": (("gauge",), np.float64, np.nan, {
        "units": "s", "long_name": "first time the gauge depth exceeds "
        "output.depth_threshold; t_end where never reached (censored)"}),
    "peak_depth": (("gauge",), np.float64, np.nan,
                   {"units": "m", "long_name": "largest depth at the gauge"}),
    "reached": (("gauge",), bool, False,
                {"units": "1", "long_name": "the flow reached the gauge before t_end"}),
    "gauge_depth": (("gauge", "gauge_time"), np.float32, np.nan, {
        "units": "m", "long_name": "flow depth at the gauge (hydrograph, float32)"}),
    "wall_time": ((), np.float64, np.nan,
                  {"units": "s", "long_name": "the solver's wall time for the sample"}),
    # -1 is not the zarr fill value of an integer array (0): these chunks are written
    "steps": ((), np.int64, -1, {"units": "1", "long_name": "time steps of the run (-1: not "
                                 "run)"}),
    "runout": ((), np.float64, np.nan, {"units": "m", "long_name": "farthest point deeper "
                                        "than the threshold at the end (NaN: none)"}),
}
STATUS_ATTRS = {"units": "1", "long_name": "ok, pending, or 'failed: <error>'"}


def fingerprint(model, scene_yaml, problem, N, seed, second_order, chunk, X,
                method="saltelli") -> str:
    """The identity of a study's runs: model, scene, problem, N (the emulator's design
    size), seed, chunking, the solver source and the matrix itself; an emulator study's
    also its method (a Saltelli study's is what it was before the method existed)."""
    h = hashlib.sha256()
    head = [model, scene_yaml, problem, int(N), int(seed), bool(second_order), int(chunk),
            code_hash()]
    if method != "saltelli":
        head.append(str(method))
    h.update(json.dumps(head, sort_keys=True).encode())
    h.update(np.ascontiguousarray(X, dtype=np.float64).tobytes())
    return h.hexdigest()[:24]


def create(path, *, X, problem, N, seed, second_order, scene_yaml, gauges, gauge_time, t_end,
           chunk, outputs, model="debrisflow", study_name="study", extra_attrs=None,
           method="saltelli", design=None):
    """Write the full-shape store at ``path``, every sample pending, atomically.

    The skeleton is built in ``<path>.creating-<pid>`` beside it and renamed to
    ``path`` only when complete; an existing ``path`` is replaced.  Returns the
    study's fingerprint.
    """
    n, D = X.shape
    names = problem["names"]
    assert D == len(names)
    coords = {
        "sample": ("sample", np.arange(n), {"long_name": "sample number (row of the Sobol "
                                             "matrix)", "units": "1"}),
        "gauge": ("gauge", np.asarray(gauges, dtype=float),
                  {"units": "m", "long_name": "gauge position downslope of the gate"}),
        "gauge_time": ("gauge_time", np.asarray(gauge_time, dtype=float),
                       {"units": "s", "long_name": "hydrograph sample time"}),
    }
    ds = xr.Dataset(coords=coords)
    # the outputs are chunked by `chunk` samples (the unit of writing and resuming); the
    # parameters and coordinates, written once, in few large chunks (fewer files)
    big = chunk * max(1, PARAM_CHUNK_SAMPLES // chunk)
    enc = {k: {"chunks": (max(ds.sizes[k], 1),)} for k in ("gauge", "gauge_time")}
    enc["sample"] = {"chunks": (min(big, n),)}
    for j, name in enumerate(names):
        lo, hi = problem["bounds"][j]
        ds[name] = ("sample", np.asarray(X[:, j], dtype=np.float64),
                    {"long_name": f"study parameter {name} (scene key)",
                     "units": units(name), "bounds": [lo, hi]})
        enc[name] = {"chunks": (min(big, n),)}
    for name, (dims, dtype, value, attrs) in OUTPUT_VARS.items():
        shape = (n,) + tuple(ds.sizes[d] for d in dims)
        enc[name] = {"chunks": (min(chunk, n),) + shape[1:]}
        # lazy where the value is the fill value: to_zarr(compute=False) writes no chunk
        # of it; steps' -1 is written (numpy)
        data = np.full(shape, value, dtype=dtype) if name == "steps" else \
            da.full(shape, value, dtype=dtype, chunks=enc[name]["chunks"])
        ds[name] = (("sample",) + dims, data, attrs)
    ds["status"] = ("sample", np.array([PENDING] * n, dtype=object), STATUS_ATTRS)
    enc["status"] = {"chunks": (min(chunk, n),)}
    for v in enc.values():
        v["compressors"] = compressors()

    fp = fingerprint(model, scene_yaml, problem, N, seed, second_order, chunk, X, method)
    # Conventions, title, source, history (this command), versions, code_hash
    attrs = cf_attrs(f"debrisflow Sobol study {study_name}")
    attrs.update({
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
        "fingerprint": fp,
        "complete": 0,
    })
    if method != "saltelli":
        # N is then the design's size; the sample is no Saltelli matrix (no prefix property)
        attrs.update(method=str(method), design=str(design), design_runs=int(n))
    attrs.update(extra_attrs or {})
    attrs["attrs_sha256"] = attrs_hash(attrs)
    ds.attrs = attrs

    path = Path(path)
    tmp = path.with_name(f"{path.name}.creating-{os.getpid()}")
    if tmp.exists():
        shutil.rmtree(tmp)
    # the metadata and the numpy variables are written; the lazy outputs are not (the
    # delayed write returned is dropped: their chunks read as the fill value)
    ds.to_zarr(tmp, mode="w-", compute=False, consolidated=False, zarr_format=3,
               encoding=enc, write_empty_chunks=False)
    if path.exists():
        shutil.rmtree(path)
    os.rename(tmp, path)
    return fp


def _group(path, mode="r"):
    """The zarr group of the (unconsolidated) store at ``path``."""
    return zarr.open_group(str(path), mode=mode, use_consolidated=False)


def read_attrs(path) -> dict:
    """The root attributes of the (unconsolidated) store at ``path``."""
    return dict(_group(path).attrs)


def read_status(path) -> np.ndarray:
    """``status`` of the store at ``path`` as :func:`status_array` gives it (each chunk
    checked against its CRC32C as it is read)."""
    return _strings(_group(path)["status"][...])


def _strings(values) -> np.ndarray:
    """A status array as numpy str (zarr 3 gives numpy's StringDType)."""
    return np.array([str(x) for x in np.asarray(values, dtype=object)], dtype=str)


def compressors():
    # zstd, then a CRC32C of the compressed bytes: a flipped bit is an error on read
    return (ZstdCodec(), Crc32cCodec())


def attrs_hash(attrs: dict) -> str:
    """SHA-256 of the attributes that define a study (:data:`DEFINING_ATTRS`)."""
    keys = DEFINING_ATTRS + tuple(k for k in METHOD_ATTRS if k in attrs)
    blob = json.dumps({k: attrs.get(k) for k in keys}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


def units(name) -> str:
    """The units of a study parameter (a dotted scene key), ``1`` where it has none."""
    if name.endswith("_deg"):
        return "deg"
    u = getattr(scene_key_spec(name), "units", "1")
    return "1" if u in ("-", "") else u




def open_zarr(path, consolidated=None) -> xr.Dataset:
    """Open a zarr store lazily; ``consolidated`` as :func:`solver.zarrio.open_dataset`
    (None: as the store was written; a work store is opened with False)."""
    return open_dataset(path, consolidated)


def chunk_bounds(n: int, chunk: int):
    """[(start, stop)] of the chunks along ``sample``."""
    return [(a, min(a + chunk, n)) for a in range(0, n, chunk)]


def is_done(status) -> np.ndarray:
    """True where a status says the sample was run (``ok`` or ``failed: ...``).

    Anything else -- ``pending``, or the ``''`` a missing status chunk would
    read as -- is not done.
    """
    st = np.asarray(status, dtype=str)
    return (st == OK) | np.char.startswith(st, FAILED_PREFIX)


def pending_chunks(path):
    """Indices of the chunks that are not finished (some sample not done)."""
    g = _group(path)  # opened once for both
    status, chunk = _strings(g["status"][...]), int(g.attrs["chunk"])
    done = is_done(status)
    return [i for i, (a, b) in enumerate(chunk_bounds(status.size, chunk))
            if not np.all(done[a:b])]


class Writer:
    """Writes finished chunks into their regions of a store (one process only).

    Straight into the store's zarr arrays, opened once, each region checked to be aligned
    to the chunks.  Not xarray's ``to_zarr(region=...)``: it lists the group's members and
    opens every array again at each call, twice per chunk (data, then status), which took
    2.1 times as long for a 64-run write (117 ms against 55 ms; the default study makes
    about 100) and made the writes of a 3072-run Ishigami study 16-35 s against 8-10 s
    (measured under load, same window).  The bytes written are the same: xarray writes
    through the same zarr arrays.
    """

    def __init__(self, path):
        self.path = Path(path)
        g = _group(path, "r+")
        # every chunk written even where it equals the fill value (zarr would delete it):
        # a missing chunk file is then always damage (see verify)
        self.arrays = {k: g[k].with_config({"write_empty_chunks": True})
                       for k in SAMPLE_VARS + ("status",)}
        self.n = int(self.arrays["status"].shape[0])
        self.chunk = int(self.arrays["status"].chunks[0])
        for k, a in self.arrays.items():
            if a.chunks[0] != self.chunk:
                raise AssertionError(f"{k}: chunks of {a.chunks[0]} samples, status has "
                                     f"{self.chunk}")

    def write(self, start: int, stop: int, result: dict):
        """Write one finished chunk: data first, ``status`` last.

        An OSError (read-only folder, full disk) is :class:`StoreWriteError`: the
        chunk's status is still ``pending``, so nothing half-written counts.
        """
        check_aligned(start, stop, self.chunk, self.n)
        st = np.array([str(x) for x in result["status"]], dtype=object)
        if st.size != stop - start or not np.all(is_done(st.astype(str))):
            raise AssertionError("a finished chunk must give every sample a status")
        data = {k: np.asarray(result[k]) for k in SAMPLE_VARS}
        for k, v in data.items():
            if v.shape != (stop - start,) + self.arrays[k].shape[1:]:
                raise AssertionError(f"{k}: shape {v.shape} for region [{start}, {stop})")
        self._write(start, stop, {**data, "status": st})

    def reset(self, start: int, stop: int):
        """Make a chunk pending again: status first, then its outputs the fill values."""
        check_aligned(start, stop, self.chunk, self.n)
        m = stop - start
        self._write(start, stop, {"status": np.array([PENDING] * m, dtype=object)})
        self._write(start, stop, {k: np.full((m,) + self.arrays[k].shape[1:], value, dtype)
                                  for k, (_, dtype, value, _) in OUTPUT_VARS.items()})

    def _write(self, start, stop, values: dict):
        """``values`` into samples [start, stop), in their order."""
        try:
            for k, v in values.items():
                self.arrays[k][start:stop] = v
        except OSError as e:
            raise StoreWriteError(self.path, e) from None


def rewrite_inputs(path, names, X):
    """Rewrite the parameter arrays and the ``sample`` coordinate (they are a function
    of the sample matrix ``X``, which the store's fingerprint fixes)."""
    try:
        g = _group(path, "r+")
        for k, v in [("sample", np.arange(X.shape[0]))] + [
                (k, np.asarray(X[:, j], dtype=np.float64)) for j, k in enumerate(names)]:
            g[k].with_config({"write_empty_chunks": True})[:] = v
    except OSError as e:
        raise StoreWriteError(path, e) from None


def check_aligned(start, stop, chunk, n):
    """A region must start on a chunk boundary and end on one (or at the end)."""
    if start % chunk or not start < stop <= n or (stop % chunk and stop != n):
        raise AssertionError(f"region [{start}, {stop}) is not aligned to chunks of {chunk} "
                             f"samples (of {n}): zarr would race on a shared chunk")


def set_attrs(path, **attrs):
    """Update attributes (none of :data:`DEFINING_ATTRS`, whose hash would go stale)."""
    if set(attrs) & set(DEFINING_ATTRS):
        raise AssertionError(f"{sorted(set(attrs) & set(DEFINING_ATTRS))} define the store")
    try:
        # in one write of zarr.json (attrs.update writes it once per key: a stop between
        # two left a store marked complete without its count of failed samples)
        _group(path, "r+").update_attributes(attrs)
    except OSError as e:
        raise StoreWriteError(path, e) from None


class StoreWriteError(OSError):
    """A store could not be written (read-only place, full disk): one clear line."""

    def __init__(self, path, err: OSError):
        self.path, self.err = Path(path), err
        what = err.strerror or str(err)
        where = err.filename or path
        if err.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
            fix = f"make it writable (chmod -R u+w {self.path.parent}) and run the study again"
        elif err.errno in (errno.ENOSPC, errno.EDQUOT):
            fix = "free space there and run the study again"
        else:
            fix = "fix that and run the study again"
        super().__init__(err.errno, f"cannot write the study store {self.path} ({what}: "
                         f"{where}): {fix}; every chunk finished before this one is kept and "
                         "will not be rerun")

    def __str__(self):
        return self.strerror


# ---------------------------------------------------------------------------- verification

@dataclass(frozen=True)
class Damage:
    """One damaged piece of a store: an array's chunk (samples [start, stop)), or attrs."""

    array: str
    chunk: int | None
    start: int | None
    stop: int | None
    reason: str

    def __str__(self):
        where = f"chunk {self.chunk} (samples {self.start}-{self.stop - 1})" \
            if self.chunk is not None and self.start is not None else \
            (f"chunk {self.chunk}" if self.chunk is not None else "")
        return f"{self.array} {where}: {self.reason}".replace("  ", " ")


class StoreDamaged(DebrisflowError):
    """A study store failed verification (exit 2): names what and how to recompute."""

    exit_code = 2

    def __init__(self, path, damage, command):
        self.path, self.damage, self.command = Path(path), list(damage), command
        samples = damaged_samples(self.damage)
        first = "; ".join(str(d) for d in self.damage[:4])
        more = f" (and {len(self.damage) - 4} more)" if len(self.damage) > 4 else ""
        if samples is None:
            what = "the store's layout or attributes are damaged: it cannot be trusted"
        else:
            what = f"samples {format_ranges(samples)} ({len(samples)} samples) are damaged"
        super().__init__(f"{self.path}: damaged store: {what}: {first}{more}. "
                         f"Recompute them with: {command}")


def damaged_samples(damage):
    """Sorted sample numbers covered by the damage, or None if the whole store is."""
    out = set()
    for d in damage:
        if d.start is None:
            return None
        out.update(range(d.start, d.stop))
    return sorted(out)


def format_ranges(nums) -> str:
    """[1, 2, 3, 7] -> '1-3, 7' (at most 8 ranges shown)."""
    rs = []
    for i in nums:
        if rs and rs[-1][1] == i - 1:
            rs[-1][1] = i
        else:
            rs.append([i, i])
    txt = ", ".join(f"{a}-{b}" if b > a else f"{a}" for a, b in rs[:8])
    return txt + (f", ... ({len(rs) - 8} more ranges)" if len(rs) > 8 else "")


def _chunk_file(root: Path, arr, idx) -> Path:
    return root / arr.path / arr.metadata.encode_chunk_key(idx)


def verify(path, samples=None) -> list:
    """Read every chunk of the store back; return the :class:`Damage` found.

    Checks: the defining attributes against ``attrs_sha256``; every array is
    there; every chunk passes its CRC32C; ``status`` holds only ``pending``,
    ``ok`` or ``failed: ...``; and every chunk file exists -- except the output
    chunks of pending samples, which are all fill value and so never written.
    With ``samples`` (an iterable of sample numbers), only the chunks along
    ``sample`` that hold them are read (the arrays without a sample dimension
    always are).
    """
    return _verify(Path(path), samples)


def _verify(root: Path, samples, loaded=None) -> list:
    try:
        g = _group(root)  # the metadata files themselves, not a consolidated copy of them
        attrs = dict(g.attrs)
    except Exception as e:  # noqa: BLE001  (unreadable metadata, not a group, ...)
        return [Damage("zarr.json", None, None, None, f"unreadable: {type(e).__name__}: {e}")]
    out = []
    if "attrs_sha256" not in attrs:
        out.append(Damage("attributes", None, None, None, "no attrs_sha256: written by "
                          "another version, or not a study store"))
    elif attrs_hash(attrs) != attrs["attrs_sha256"]:
        out.append(Damage("attributes", None, None, None, "the study's defining attributes "
                          "do not match their SHA-256"))
    if out:
        return out
    names = json.loads(attrs["problem"])["names"]
    expected = set(names) | set(SAMPLE_VARS) | {"status", "sample", "gauge", "gauge_time"}
    try:
        present = {k for k, _ in g.arrays()}
    except Exception as e:  # noqa: BLE001  (an array's zarr.json unreadable)
        return [Damage("zarr.json", None, None, None, f"unreadable: {type(e).__name__}: {e}")]
    out = [Damage(k, None, None, None, "array missing") for k in sorted(expected - present)]
    if out:
        return out
    sel = None if samples is None else sorted({int(i) for i in samples})
    # status first: which output chunks must exist
    done_blocks = None
    order = ["status"] + sorted(expected - {"status"})
    for k in order:
        arr = g[k]
        by_sample = bool(arr.metadata.dimension_names) and \
            arr.metadata.dimension_names[0] == "sample"
        c0, n0 = arr.chunks[0], arr.shape[0]
        if sel is None or not by_sample:
            blocks = list(range(arr.cdata_shape[0]))
        else:
            blocks = sorted({i // c0 for i in sel if 0 <= i < n0})
        # samples [start, stop) of each block, for the messages
        span = {b: (b * c0, min((b + 1) * c0, n0)) if by_sample else (None, None)
                for b in blocks}
        rest = (0,) * (arr.ndim - 1)
        must = blocks if k not in SAMPLE_VARS else [b for b in blocks if done_blocks.get(b)]
        missing = {b for b in must if not _chunk_file(root, arr, (b,) + rest).exists()}
        out += [Damage(k, b, *span[b], "chunk file missing") for b in sorted(missing)]
        readable = [b for b in blocks if b not in missing]
        values = []
        if loaded is not None and sel is None and k in loaded.variables:
            # already read whole by :func:`load_verified`, every chunk through its CRC32C
            if k == "status":
                v = loaded[k].values
                values = [(b, v[b * c0:(b + 1) * c0]) for b in readable]
        elif readable:
            # one read of the whole selection (fast); block by block only to locate damage
            lo, hi = readable[0], readable[-1] + 1
            try:
                if len(readable) != hi - lo:
                    raise LookupError
                values = [(lo, arr.get_block_selection((slice(lo, hi),) + rest))]
            except Exception:  # noqa: BLE001  (checksum mismatch, bad zstd frame, ...)
                values = []
                for b in readable:
                    try:
                        values.append((b, arr.get_block_selection((b,) + rest)))
                    except Exception as e:  # noqa: BLE001
                        out.append(Damage(k, b, *span[b], f"unreadable ({type(e).__name__}: "
                                          f"{str(e)[:120]})"))
        if k == "status":
            done_blocks = {b: False for b in missing}
            for b0, v in values:
                st = np.array([str(x) for x in np.asarray(v, dtype=object)], dtype=str)
                for b in range(b0, b0 + -(-st.size // c0)):
                    sb = st[(b - b0) * c0:(b - b0 + 1) * c0]
                    bad = ~(is_done(sb) | (sb == PENDING))
                    if np.any(bad):
                        out.append(Damage(k, b, *span[b], f"{int(bad.sum())} invalid status "
                                          f"values (e.g. {sb[bad][0]!r})"))
                    done_blocks[b] = bool(np.all(is_done(sb)))
    return out


def study_recompute_command(path) -> str:
    """The command that recomputes a study store's damaged chunks (and only those)."""
    return ("snakemake -j2 --forcerun simulate (the runner keeps its own copy of every "
            "finished chunk and recomputes only the damaged ones)")


def open_verified(path, samples=None, command=None) -> xr.Dataset:
    """:func:`verify`, then :func:`open_zarr`; :class:`StoreDamaged` if anything is wrong."""
    damage = verify(path, samples)
    if damage:
        raise StoreDamaged(path, damage, command or study_recompute_command(path))
    return open_zarr(path)


def load_verified(path, command=None) -> xr.Dataset:
    """The whole store in memory, verified as :func:`open_verified` verifies it, in one
    read of its chunks instead of two (a verification, then ``.load()``).

    Every chunk is read once, through xarray, and zarr's codec checks each against its
    CRC32C as it decodes it; the rest of :func:`verify` -- the attributes' SHA-256, every
    array there, every chunk file there that must be (a missing one reads as the fill
    value), every status valid -- is checked on what was read, without reading it again.
    If the read itself fails (a checksum, a truncated file), :func:`verify` reads block by
    block to name the damage.  :class:`StoreDamaged` if anything is wrong.
    """
    path = Path(path)
    try:
        ds = open_zarr(path).load()
    except Exception:  # noqa: BLE001  (named by verify, below)
        ds = None
    damage = _verify(path, None, loaded=ds)
    if damage:  # named exactly as verify names it, reading block by block
        damage = verify(path) or damage
        raise StoreDamaged(path, damage, command or study_recompute_command(path))
    if ds is None:  # verify found nothing wrong, yet it could not be read: say why
        return open_zarr(path).load()
    return ds


# ---------------------------------------------------------------------------- one writer

class StoreBusy(RuntimeError):
    """Another live process holds a store's lock."""


def lock_path(store) -> Path:
    store = Path(store)
    return store.with_name(f".{store.name.lstrip('.')}.lock")


class StoreLock:
    """An exclusive ``flock`` on ``<store>.lock`` beside a store, for a writer's lifetime.

    The lock file holds the holder's pid, host, start time and command line, so a
    second writer can say who holds it.  ``timeout`` seconds are waited for the
    holder to finish (0: do not wait), with a line of progress every
    ``say_every`` seconds; then :class:`StoreBusy`.  The kernel releases a flock
    when its holder dies, however it dies: there are no stale locks.  (On NFS,
    flock needs a server with lock support, as Snakemake's own locking does.)
    """

    def __init__(self, store, timeout=120.0, log=None, say_every=10.0, poll=0.2):
        self.path = lock_path(store)
        self.timeout, self.log, self.say_every, self.poll = timeout, log, say_every, poll
        self.fd = None

    def holder(self) -> str:
        try:
            info = json.loads(self.path.read_text() or "{}")
        except (OSError, ValueError):
            return "another process"
        return (f"pid {info.get('pid')} on {info.get('host')}, started {info.get('started')}"
                f" ({info.get('cmd', '')[:120]})")

    def acquire(self):
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as e:
            raise StoreWriteError(self.path, e) from None
        t0 = time.monotonic()
        said = -np.inf
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                waited = time.monotonic() - t0
                if waited >= self.timeout:
                    os.close(fd)
                    raise StoreBusy(
                        f"{self.path.name}: another runner is writing this study ("
                        f"{self.holder()}); waited {waited:.0f} s. Let it finish, or stop it "
                        "(kill PID), then run the study again: finished chunks are kept") from None
                if self.log and waited - said >= self.say_every:
                    said = waited
                    self.log(f"simulate: another runner is writing this study "
                             f"({self.holder()}); waiting for it (up to {self.timeout:g} s)")
                time.sleep(self.poll)
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                                 "started": time.strftime("%Y-%m-%d %H:%M:%S"),
                                 "cmd": " ".join(sys.argv)}).encode())
        self.fd = fd
        return self

    def release(self):
        if self.fd is not None:
            try:
                os.ftruncate(self.fd, 0)
            except OSError:
                pass
            fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = None

    __enter__ = acquire

    def __exit__(self, *exc):
        self.release()


# ---------------------------------------------------------------------------- publishing

def publish(work, out):
    """Make ``out`` a copy of the finished ``work`` store, keeping ``work``.

    Chunk files are hard links (no data copied; zarr replaces a file to write it,
    so a later write to one never shows in the other); the small ``zarr.json``
    metadata files are copied, so attributes written to ``out`` stay there.  The
    copy is built in ``<out>.linking-<pid>``, its metadata consolidated (the work
    store's never is), and renamed into place.
    """
    work, out = Path(work), Path(out)
    tmp = out.with_name(f"{out.name}.linking-{os.getpid()}")
    if tmp.exists():
        shutil.rmtree(tmp)

    def link(src, dst):
        if Path(src).name == "zarr.json" or ".partial" in Path(src).name:
            return shutil.copy2(src, dst)
        try:
            os.link(src, dst)
        except OSError:  # a file system without hard links
            shutil.copy2(src, dst)
        return dst

    try:
        # (.snakemake_timestamp: what an older Snakemake rule with a directory output
        # left in it, adopted as the work store; not a zarr node)
        shutil.copytree(work, tmp, copy_function=link,
                        ignore=shutil.ignore_patterns("*.partial", ".snakemake_timestamp"))
        consolidate(tmp)
        if out.exists():
            shutil.rmtree(out)
        os.rename(tmp, out)
    except OSError as e:
        raise StoreWriteError(out, e) from None


def remove_leftovers(*stores):
    """Delete the ``<store>.creating-*`` / ``<store>.linking-*`` folders an interrupted
    run left beside the given stores."""
    for store in map(Path, stores):
        for pattern in (f"{store.name}.creating-*", f"{store.name}.linking-*"):
            for p in store.parent.glob(pattern):
                shutil.rmtree(p, ignore_errors=True)


def failed_samples(ds) -> list:
    """[(sample, status)] of the failed samples."""
    status = status_array(ds)
    return [(int(i), status[i]) for i in np.nonzero(np.char.startswith(status, "failed"))[0]]


def load_problem(ds) -> dict:
    return json.loads(ds.attrs["problem"])


def status_array(ds) -> np.ndarray:
    """``status`` as a numpy array of str (zarr 3 gives numpy's StringDType)."""
    return _strings(ds["status"].values)
