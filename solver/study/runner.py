"""Step 2: run the study's pending chunks on dask and gather them into ``study.zarr``.

The client (this process) submits one task per pending chunk of samples
(:func:`solver.study.evaluate.run_chunk`), and as each finishes writes its
chunk-aligned region of the store, printing progress.  Only this process
writes, so there is no write race; a chunk is marked done (its ``status``)
only after its data is in the store.  Hence:

* an interrupted study, started again, redoes only the chunks still pending
  (the work store's fingerprint -- scene, problem, N, seed, chunking, sample
  matrix, solver code -- must match, or it is started afresh);
* a worker that dies mid-study loses only the chunk it was running: dask's
  scheduler gives it to another worker (a local cluster's nanny also restarts
  the dead worker), and every finished chunk is already on disk;
* the numbers do not depend on the number of workers or their order (each
  sample is its own deterministic run).

Faults (docs/study.md, "Resume, dying workers, the same numbers"):

* The work happens in ``.study.zarr.partial`` beside ``study.zarr``, created
  atomically (:func:`solver.study.store.create`), and is *kept* when the study
  is done: ``study.zarr`` is published from it as hard links
  (:func:`solver.study.store.publish`).  A build system that deletes
  ``study.zarr`` to rerun the job (``--rerun-incomplete``, ``--forcerun``)
  therefore deletes no finished run: the rerun republishes in seconds.
* Every resume verifies the work store's checksums first
  (:func:`solver.study.store.verify`); a damaged chunk is made pending again
  and recomputed, and only it.
* One runner at a time: an exclusive lock (:class:`solver.study.store.StoreLock`)
  is held for the runner's whole life; a second one names the holder and
  waits for it (``--lock-timeout``).
* ``--watch-pid PID`` (the Snakemake rule passes its own process): when that
  process dies, even by ``kill -9``, the runner stops its cluster and exits
  within a second instead of writing on as an orphan.
* A store that cannot be written (read-only folder, full disk) is one line
  naming the place and the fix; what was finished is kept.

The cluster (:mod:`solver.study.cluster`): a :class:`distributed.LocalCluster` of
``workers`` processes with ``threads_per_worker`` threads each and single-threaded
numeric libraries, or, with ``scheduler_address``, an existing cluster (``dask
scheduler`` + ``dask worker``, dask-jobqueue, ...).  The matrix it runs is rule
``sample``'s (``samples.csv`` and ``study.json``); the noise runs are rule ``noise``'s
(:mod:`solver.study.noise`).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from solver.study import store as S
from solver.study.cluster import (
    Stopped,
    add_cluster_arguments,
    connect,
    each_result,
    stop_on_signals,
)
from solver.study.evaluate import gauge_layout, warm_up
from solver.study.progress import Progress, stderr
from solver.study.sample import read_csv

_stderr = stderr


#: the largest task, in runs: big enough that dask's per-task cost is ~0.1% of it
MAX_TASK_RUNS = 64


def task_groups(pending, workers: int, chunk: int, max_runs: int = MAX_TASK_RUNS):
    """Group pending chunk indices into tasks of consecutive chunks, large first.

    Guided self-scheduling: each task takes about 1/(2 workers) of what is left
    (at most ``max_runs`` runs, at least one chunk), so the study ends on small
    tasks and no worker idles long while another finishes a big one.
    """
    cap = max(1, max_runs // chunk)
    runs = []  # maximal runs of consecutive chunks
    for i in pending:
        if runs and runs[-1][-1] == i - 1:
            runs[-1].append(i)
        else:
            runs.append([i])
    flat = [c for r in runs for c in r]
    groups = []
    k = 0
    while k < len(flat):
        left = len(flat) - k
        size = max(1, min(cap, left // (2 * max(workers, 1))))
        g = [flat[k]]
        while len(g) < size and k + len(g) < len(flat) and flat[k + len(g)] == g[-1] + 1:
            g.append(flat[k + len(g)])
        groups.append(g)
        k += len(g)
    return groups


def run_pending(path, client, *, model, scene_yaml, names, X, chunk, log=_stderr,
                on_task=None) -> dict:
    """Run the pending chunks of the store at ``path``; write each as it finishes.

    ``on_task(chunks)`` is called after each task's chunks are written (tests
    use it to interrupt).  Returns run statistics of this session.
    """

    n = X.shape[0]
    bounds = S.chunk_bounds(n, chunk)
    pending = S.pending_chunks(path)
    done_runs = n - sum(bounds[i][1] - bounds[i][0] for i in pending)
    if not pending:
        log(f"simulate: all {n} runs already in {path}")
        return {"runs": 0, "wall": 0.0, "solver_time": 0.0, "workers": 0, "warm_up": 0.0}
    if done_runs:
        log(f"simulate: resuming: {done_runs}/{n} runs already done, "
            f"{len(pending)} of {len(bounds)} chunks to go")
    t_w = time.perf_counter()
    warm = client.run(warm_up, model, scene_yaml)
    t_warm = time.perf_counter() - t_w
    nworkers = len(warm)
    attrs = S.read_attrs(path)
    want, want_v = attrs.get("code_hash"), json.loads(attrs.get("versions", "{}"))
    for addr, w in warm.items():
        if want and w["code_hash"] != want:
            raise RuntimeError(
                f"simulate: worker {addr} runs solver code {w['code_hash']}, the study was "
                f"started with {want}: the solver's source changed (or the worker has another "
                "install); the numbers would not be one study's. Run the study again to start "
                "afresh with the current code")
        diff = {k: (want_v.get(k), v) for k, v in w["versions"].items()
                if k != "python" and want_v.get(k) not in (None, v)}
        if diff:
            raise RuntimeError(f"simulate: worker {addr} has other software versions than the "
                               f"study: {diff}")
    log(f"simulate: {nworkers} workers warmed up in {t_warm:.2f} s "
        f"(kernel loaded in each)")
    prog = Progress(n, done_runs, log=log)
    t0 = time.perf_counter()
    tasks = []
    for g in task_groups(pending, nworkers, chunk):
        tasks.append((g, bounds[g[0]][0], bounds[g[-1]][1]))
    writer = S.Writer(path)
    solver_time = 0.0
    errors = []
    write_time = 0.0
    # closing(): an exception here (a write error, Ctrl-C, on_task) closes the
    # generator at once, which cancels the tasks left
    with contextlib.closing(each_result(client, tasks, model, scene_yaml, names, X,
                                        "runs")) as results:
        for g, a, b, res in results:
            if isinstance(res, BaseException):  # KilledWorker after repeated deaths, ...
                errors.append((g, b - a, f"{type(res).__name__}: {res}"))
                log(f"simulate: samples {a}-{b - 1} did not finish: "
                    f"{type(res).__name__}: {res}")
                continue
            tw = time.perf_counter()
            writer.write(a, b, res)
            write_time += time.perf_counter() - tw
            solver_time += float(np.nansum(res["wall_time"]))
            prog.update(b - a)
            if on_task is not None:
                on_task(list(g))
    wall = time.perf_counter() - t0
    ran = sum(bounds[i][1] - bounds[i][0] for i in pending) - sum(e[1] for e in errors)
    if errors:
        raise RuntimeError(
            f"simulate: {sum(e[1] for e in errors)} runs did not finish (first: chunks "
            f"{errors[0][0]}: {errors[0][2]}); the finished ones are kept in {path}: run the "
            "study again (snakemake -j2) to redo only the unfinished chunks")
    return {"runs": ran, "wall": wall, "solver_time": solver_time, "workers": nworkers,
            "warm_up": t_warm, "write_time": write_time,
            "runs_per_s": ran / wall if wall > 0 else None}


def _open_work(work, fp, X, names, log):
    """Whether the work store at ``work`` can be resumed; repair what is damaged.

    Returns False (start afresh) for a store of another study setup or one whose
    layout or attributes are damaged; otherwise makes every damaged chunk
    pending again (its parameters rewritten from ``X``) and returns True.
    """
    if not (work / "zarr.json").exists():
        return False
    try:
        same = S.read_attrs(work).get("fingerprint") == fp
    except Exception:  # noqa: BLE001  (unreadable metadata)
        same = False
    if not same:
        log(f"simulate: {work} is from another study setup (or unreadable): starting afresh")
        return False
    damage = S.verify(work)
    if not damage:
        return True
    inputs = set(names) | {"sample"}
    if any(d.start is None and d.array not in inputs for d in damage):
        log(f"simulate: {work}: {'; '.join(map(str, damage[:3]))}: starting afresh")
        return False
    log(f"simulate: {work}: damaged: {'; '.join(map(str, damage[:3]))}"
        + (f" (and {len(damage) - 3} more)" if len(damage) > 3 else ""))
    if any(d.array in inputs for d in damage):
        S.rewrite_inputs(work, names, X)  # a function of X: rewritten, nothing rerun
        log("simulate: the parameter values were rewritten from the sample matrix")
    outs = [d for d in damage if d.array not in inputs]
    if outs:
        w = S.Writer(work)
        blocks = sorted({i // w.chunk for d in outs for i in range(d.start, d.stop)})
        for b in blocks:
            w.reset(b * w.chunk, min((b + 1) * w.chunk, w.n))
        bad = sorted({i for b in blocks for i in range(b * w.chunk, min((b + 1) * w.chunk,
                                                                         w.n))})
        log(f"simulate: samples {S.format_ranges(bad)} will be recomputed")
    return True


def simulate(spec: dict, X: np.ndarray, out, *, workers=2, threads_per_worker=1,
             scheduler_address=None, log=_stderr, client=None, work=None, on_task=None,
             lock_timeout=120.0, dashboard=None):
    """Run the whole study into ``out`` (``study.zarr``), resuming a partial one.

    The work happens in ``work`` (default ``<out's folder>/.<out's name>.partial``),
    under an exclusive lock; once every chunk is done, ``out`` is published from it
    (hard links) and ``work`` is kept, so a build system that deletes ``out`` never
    deletes finished samples.

    ``client``: a dask client to use (not closed here); without one, a cluster
    (:func:`solver.study.cluster.connect`: a local one of ``workers``, or the one at
    ``scheduler_address``) is connected for the pending chunks and closed here.
    """
    out = Path(out)
    work = Path(work) if work else out.parent / f".{out.name}.partial"
    model = spec.get("model", "debrisflow")
    prob = spec["problem"]
    names = prob["names"]
    chunk = int(spec["chunk"])
    N, seed, so = int(spec["N"]), int(spec["seed"]), bool(spec["second_order"])
    scene_yaml = spec["scene_yaml"]
    method = spec.get("method", "saltelli")
    fp = S.fingerprint(model, scene_yaml, prob, N, seed, so, chunk, X, method)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise S.StoreWriteError(out, e) from None
    with S.StoreLock(work, timeout=lock_timeout, log=log):
        S.remove_leftovers(work, out)
        if not (work / "zarr.json").exists() and (out / "zarr.json").exists():
            # a published study whose work store was deleted: adopt it (verified below)
            try:
                os.rename(out, work)
                # what an older workflow's directory() output left inside the store
                (work / ".snakemake_timestamp").unlink(missing_ok=True)
                log(f"simulate: no work store beside {out}: resuming from it")
            except OSError as e:
                raise S.StoreWriteError(work, e) from None
        resume = _open_work(work, fp, X, names, log)
        if not resume:
            if model == "ishigami":
                gauges, gtime, t_end = np.array([0.0]), np.array([0.0]), float("nan")
            else:
                gauges, gtime, t_end = gauge_layout(scene_yaml)
            try:
                S.create(work, X=X, problem=prob, N=N, seed=seed, second_order=so,
                         scene_yaml=scene_yaml, gauges=gauges, gauge_time=gtime, t_end=t_end,
                         chunk=chunk,
                         outputs=spec.get("outputs", ["arrival_time", "peak_depth"]),
                         model=model, study_name=spec.get("name", "study"),
                         method=method, design=spec.get("design"),
                         extra_attrs={"sessions": "[]",
                                      # where the scene came from: rerun says if it drifted
                                      "scene_file": spec.get("scene_file") or "",
                                      "scene_overrides": json.dumps(
                                          spec.get("scene_overrides") or {})})
            except OSError as e:
                raise S.StoreWriteError(work, e) from None
            what = (f"the emulator's {spec.get('design')} design" if method != "saltelli"
                    else f"{N} x {X.shape[0] // N}")
            log(f"simulate: {X.shape[0]} runs ({what}) in chunks of {chunk}, store {work}")
        if out.exists():  # a stale output (the job is rerun): it is about to be replaced
            shutil.rmtree(out)
        pending = S.pending_chunks(work)
        args = {"model": model, "scene_yaml": scene_yaml, "names": names, "X": X,
                "chunk": chunk, "log": log, "on_task": on_task}
        if client is not None or not pending:
            stats = run_pending(work, client, **args)
        else:
            with connect(workers, threads_per_worker, scheduler_address, log=log,
                         dashboard=dashboard) as own:
                stats = run_pending(work, own, **args)
        sessions = json.loads(S.read_attrs(work).get("sessions", "[]"))
        status = S.read_status(work)
        if stats["runs"]:
            sessions.append({k: stats[k] for k in ("runs", "wall", "solver_time", "workers",
                                                   "warm_up", "runs_per_s")})
        nfail = int(np.sum(np.char.startswith(status, "failed")))
        S.set_attrs(work, sessions=json.dumps(sessions), complete=1, failed=nfail)
        S.publish(work, out)
    if stats["runs"]:
        log(f"simulate: {stats['runs']} runs in {stats['wall']:.1f} s wall "
            f"({stats['runs_per_s']:.1f} runs/s on {stats['workers']} workers; solver time "
            f"{stats['solver_time']:.1f} s); {nfail} failed; wrote {out}")
    else:
        log(f"simulate: wrote {out} from the finished runs in {work} (nothing to rerun)")
    if nfail:
        log(f"simulate: {nfail} sample(s) failed (recorded in status); the analysis will stop "
            "and name them")
    return stats


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m solver.study.runner",
                                description="run a study's samples on dask into study.zarr")
    p.add_argument("--spec", required=True, help="study.json, written by the sample step")
    p.add_argument("--samples", required=True, help="samples.csv, written by the sample step")
    p.add_argument("--out", required=True, help="the study.zarr to write")
    add_cluster_arguments(p)
    p.add_argument("--lock-timeout", type=float, default=120.0,
                   help="seconds to wait for another runner of the same study to finish")
    a = p.parse_args(argv)
    stop_on_signals(a.watch_pid)
    try:
        spec = json.loads(Path(a.spec).read_text())
        names, X = read_csv(a.samples)
        if names != spec["problem"]["names"]:
            _stderr(f"simulate: {a.samples}: columns {names} do not match {a.spec}")
            return 2
        simulate(spec, X, a.out, workers=a.workers, threads_per_worker=a.threads_per_worker,
                 scheduler_address=a.scheduler_address or None, dashboard=a.dashboard or None,
                 lock_timeout=a.lock_timeout, log=_stderr)
    except (KeyboardInterrupt, Stopped) as e:
        why = "interrupted" if isinstance(e, KeyboardInterrupt) else f"stopped ({e})"
        _stderr(f"simulate: {why}; every finished chunk is kept in the work store beside "
                f"{a.out}: run the study again to resume")
        return 130 if isinstance(e, KeyboardInterrupt) else 143
    except (S.StoreBusy, S.StoreWriteError, S.StoreDamaged) as e:
        _stderr(f"simulate: {e}")
        return 2 if isinstance(e, S.StoreDamaged) else 1
    except RuntimeError as e:  # tasks that did not finish, workers of another install
        _stderr(str(e))
        return 1
    except OSError as e:  # the spec or samples unreadable, no room for the cluster's files
        _stderr(f"simulate: {e.strerror or e}: {e.filename or ''}; the finished chunks are "
                "kept: fix that and run the study again")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
