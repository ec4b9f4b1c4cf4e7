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

Faults (README "What is guaranteed"):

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

The cluster: a :class:`distributed.LocalCluster` of ``workers`` processes
with ``threads_per_worker`` threads each and single-threaded numeric
libraries, or, with ``scheduler_address``, an existing cluster (``dask
scheduler`` + ``dask worker``, dask-jobqueue, ...).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import os
import shutil
import signal
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np

from solver.study import store as S
from solver.study.evaluate import SINGLE_THREAD_ENV, gauge_layout, run_chunk, warm_up
from solver.teardown import freeze


def fmt_duration(s: float) -> str:
    if not np.isfinite(s):
        return "?"
    s = int(round(s))
    if s < 60:
        return f"{s}s"
    if s < 3600:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s // 3600}h{(s % 3600) // 60:02d}m"


def _stderr(msg):
    print(msg, file=sys.stderr, flush=True)


class Progress:
    """'simulate: 384/1536 runs (25%), 12.3 runs/s, ETA 1m40s' as chunks finish."""

    def __init__(self, total, done, log=_stderr, every=1.0, label="simulate"):
        self.total, self.done0, self.done = total, done, done
        self.log, self.every, self.label = log, every, label
        self.t0 = time.perf_counter()
        self.last = -np.inf

    def update(self, n, force=False):
        self.done += n
        now = time.perf_counter()
        if not force and now - self.last < self.every and self.done < self.total:
            return
        self.last = now
        el = now - self.t0
        rate = (self.done - self.done0) / el if el > 0 else float("nan")
        eta = (self.total - self.done) / rate if rate > 0 else float("nan")
        self.log(f"{self.label}: {self.done}/{self.total} runs "
                 f"({100 * self.done / self.total:.0f}%), {rate:.1f} runs/s, "
                 f"elapsed {fmt_duration(el)}, ETA {fmt_duration(eta)}")


def make_client(workers=2, threads_per_worker=1, scheduler_address=None, log=_stderr,
                dashboard=None):
    """(client, cluster or None): a local process cluster, or the one at the address.

    ``dashboard`` ([HOST]:PORT, config ``dask.dashboard``) serves the local cluster's
    dashboard there (None: none); the log names its link, and an external cluster's.
    """
    from distributed import Client, LocalCluster

    if scheduler_address:
        client = Client(scheduler_address, timeout="30s")
        n = len(client.scheduler_info(n_workers=-1)["workers"])
        log(f"simulate: using the dask cluster at {scheduler_address} ({n} workers)")
        _log_dashboard(client, log)
        return client, None
    t0 = time.perf_counter()
    cluster = LocalCluster(n_workers=workers, threads_per_worker=threads_per_worker,
                           processes=True, dashboard_address=dashboard,
                           env=dict(SINGLE_THREAD_ENV), silence_logs=logging.ERROR)
    client = Client(cluster)
    log(f"simulate: local dask cluster of {workers} worker processes x "
        f"{threads_per_worker} thread(s) started in {time.perf_counter() - t0:.2f} s")
    if dashboard:
        _log_dashboard(client, log)
    return client, cluster


def _log_dashboard(client, log):
    try:
        link = client.dashboard_link
    except Exception:  # noqa: BLE001  (a scheduler without a dashboard)
        link = None
    if link:
        log(f"simulate: dask dashboard at {link}")


class Cluster:
    """The one dask client of a runner process, shared by the study's runs and the noise
    runs (issue 9: the noise rule started a second local cluster and warmed its workers
    again, 3-4 s of a 768-run study).

    :meth:`start` begins starting it in a background thread -- the local cluster's
    processes, then each worker's warm-up (:func:`solver.study.evaluate.warm_up`: the
    kernel loaded from the numba cache) -- so that this overlaps the store's creation in
    the main thread; :meth:`get` waits for it (or starts it there, if :meth:`start` was
    not called) and returns the client; :meth:`close` closes what was started, whatever
    happened.  An error while starting is raised by :meth:`get`, in the main thread.
    """

    def __init__(self, workers=2, threads_per_worker=1, scheduler_address=None, log=_stderr,
                 dashboard=None):
        self.args = (workers, threads_per_worker, scheduler_address)
        self.log, self.dashboard = log, dashboard
        self.client = self.cluster = self.error = None
        self.thread = None
        self.lock = threading.Lock()
        # what starting it had to say, said when the cluster is used (a study that stops
        # before, e.g. on a read-only folder, says only why)
        self.said = []

    def _say(self, msg):
        self.said.append(msg)

    def _make(self, warm=None):
        try:
            if not self.dashboard:
                # no dashboard asked for: where the scheduler's HTTP server listens is no
                # one's business (dask warns when its default port is taken)
                warnings.filterwarnings("ignore", message=r"Port \d+ is already in use",
                                        category=UserWarning)
            client, cluster = make_client(*self.args, log=self._say, dashboard=self.dashboard)
            with self.lock:
                self.client, self.cluster = client, cluster
            if warm is not None:
                t0 = time.perf_counter()
                n = len(client.run(warm_up, *warm))
                self._say(f"simulate: {n} workers warmed up in {time.perf_counter() - t0:.2f} s "
                          "(kernel loaded in each), while the store was prepared")
                if cluster is not None:
                    # this runner's own worker processes, their imports done: the garbage
                    # collector leaves those objects alone from now on, and the workers'
                    # exit does not search them (solver/teardown.py)
                    client.run(freeze)
        except BaseException as e:  # noqa: BLE001  (raised again by get, in the main thread)
            self.error = e

    def start(self, model=None, scene_yaml=None):
        """Start the cluster (and warm its workers for ``model``, ``scene_yaml``) in the
        background."""
        if self.thread is None and self.client is None:
            warm = (model, scene_yaml) if model is not None else None
            self.thread = threading.Thread(target=self._make, args=(warm,),
                                           name="start-cluster", daemon=True)
            self.thread.start()

    def get(self):
        """The client, once the cluster is up."""
        if self.thread is not None:
            self.thread.join()
        elif self.client is None:
            self._make()
        for msg in self.said:
            self.log(msg)
        self.said = []
        if self.error is not None:
            err, self.error = self.error, None
            raise err
        return self.client

    def close_soon(self):
        """Begin closing (its workers' shutdown takes ~0.7 s) in the background, once the
        runs are gathered, while the main thread writes their store; :meth:`close` waits."""
        if self.thread is not None:
            self.thread.join()
        self.thread = threading.Thread(target=self.close, name="close-cluster", daemon=True)
        self.thread.start()

    def close(self, quiet=False):
        """Close the client and the local cluster (``quiet``: stopping early, so the
        scheduler's complaints about the tasks of a closing client are not shown)."""
        if self.thread is not None and self.thread is not threading.current_thread():
            self.thread.join()
        with self.lock:
            client, cluster = self.client, self.cluster
            self.client = self.cluster = None
        if quiet and client is not None:
            logging.getLogger("distributed").setLevel(logging.CRITICAL + 1)
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()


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


def each_result(client, tasks, model, scene_yaml, names, X, label):
    """Submit one ``run_chunk`` per ``(tag, a, b)`` in ``tasks`` (rows ``X[a:b]``); yield
    ``(tag, a, b, result)`` in the order they finish, ``result`` being the exception
    where a task failed (a worker lost after its retries): the caller records it.

    Stopping early (Ctrl-C, a write error, the parent gone, the caller's own
    exception) cancels every task left, so that closing the cluster leaves no
    task to report on (no scheduler tracebacks).
    """
    from distributed import as_completed

    futures = {}
    for tag, a, b in tasks:
        f = client.submit(run_chunk, model, scene_yaml, list(names), X[a:b], pure=False,
                          key=f"{label}-{a:06d}-{b:06d}-{time.time_ns()}")
        futures[f] = (tag, a, b)
    try:
        for fut in as_completed(list(futures)):
            tag, a, b = futures[fut]
            try:
                res = fut.result()
            except Exception as e:  # noqa: BLE001  (recorded by the caller)
                res = e
            fut.release()
            yield tag, a, b, res
    except BaseException:
        try:
            client.cancel(list(futures), force=True)
        except Exception:  # noqa: BLE001  (a cluster already gone)
            pass
        raise


def run_pending(path, client, *, model, scene_yaml, names, X, chunk, log=_stderr,
                on_task=None, meanwhile=None) -> dict:
    """Run the pending chunks of the store at ``path``; write each as it finishes.

    ``on_task(chunks)`` is called after each task's chunks are written (tests
    use it to interrupt).  ``meanwhile()`` runs in a daemon thread once the tasks are
    submitted (the runner imports there what its noise step needs, while the workers run).
    Returns run statistics of this session.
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
    if meanwhile is not None:
        threading.Thread(target=meanwhile, name="meanwhile", daemon=True).start()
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


class Stopped(BaseException):
    """The runner was told to stop (SIGTERM, or the watched parent died).

    A BaseException, like KeyboardInterrupt, so no ``except Exception`` swallows it.
    """


def _on_sigterm(signum, frame):
    raise Stopped(f"signal {signum}")


def _proc_start(pid: int):
    """The start time of ``pid`` (clock ticks since boot), or None if it is gone."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        return int(stat[stat.rindex(")") + 2:].split()[19])
    except (OSError, ValueError, IndexError):
        try:
            os.kill(pid, 0)  # no /proc: at least tell whether the pid exists
            return -1
        except ProcessLookupError:
            return None
        except PermissionError:
            return -1


def watch_parent(pid: int, log=_stderr, every: float = 0.5):
    """Start a daemon thread that stops this process (SIGTERM) when ``pid`` dies.

    A pid is compared with its start time, so a reused pid is not mistaken for
    the parent.  Returns the thread.
    """
    start = _proc_start(pid)
    if start is None:
        raise SystemExit(f"simulate: --watch-pid {pid}: no such process")

    def watch():
        while True:
            time.sleep(every)
            now = _proc_start(pid)
            if now is None or (start != -1 and now != start):
                log(f"simulate: the process that started this runner (pid {pid}) has ended: "
                    "stopping; the finished chunks are kept, and running the study again "
                    "resumes from them")
                os.kill(os.getpid(), signal.SIGTERM)
                return

    t = threading.Thread(target=watch, name="watch-parent", daemon=True)
    t.start()
    return t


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
             lock_timeout=120.0, dashboard=None, cluster=None, meanwhile=None):
    """Run the whole study into ``out`` (``study.zarr``), resuming a partial one.

    The work happens in ``work`` (default ``<out's folder>/.<out's name>.partial``),
    under an exclusive lock; once every chunk is done, ``out`` is published from it
    (hard links) and ``work`` is kept, so a build system that deletes ``out`` never
    deletes finished samples.

    ``client``: a dask client to use (not closed here); ``cluster``: a :class:`Cluster`
    to take it from if any chunk is pending (the caller closes it, and may have started
    it already); neither: a local cluster of ``workers`` is started for the pending
    chunks and closed here.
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
                # what a Snakemake of before issue 10 left in its directory output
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
        own = client is None and cluster is None
        pool = Cluster(workers, threads_per_worker, scheduler_address, log=log,
                       dashboard=dashboard) if own else cluster
        stats = None
        try:
            if client is None and S.pending_chunks(work):
                client = pool.get()
            stats = run_pending(work, client, model=model, scene_yaml=scene_yaml, names=names,
                                X=X, chunk=chunk, log=log, on_task=on_task,
                                meanwhile=meanwhile)
        finally:
            if own:
                # stopping early (stats None): the reason is already said in one line; the
                # in-process scheduler's complaints about tasks of a closing client are
                # not the user's business
                pool.close(quiet=stats is None)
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


def add_cluster_arguments(p: argparse.ArgumentParser, watch_help: str) -> None:
    """The dask cluster's options of a command that runs on one (this one and
    ``python -m solver.study.noise``): ``--workers``, ``--threads-per-worker``,
    ``--scheduler-address``, ``--dashboard``, ``--watch-pid`` (``watch_help``)."""
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--threads-per-worker", type=int, default=1)
    p.add_argument("--scheduler-address", default=None)
    p.add_argument("--dashboard", default=None,
                   help="[HOST]:PORT for the local cluster's dask dashboard (needs bokeh)")
    p.add_argument("--watch-pid", type=int, default=None, help=watch_help)


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m solver.study.runner",
                                description="run a study's samples on dask into study.zarr")
    p.add_argument("--spec", required=True, help="study.json written by the sample step "
                   "(with --study: written here, once the runs are done)")
    p.add_argument("--samples", required=True, help="samples.csv written by the sample step "
                   "(with --study: written here, once the runs are done)")
    p.add_argument("--study", default=None, help="the config's study section (JSON, "
                   "validated: solver.study.config.validate_config): sample here first, as "
                   "`python -m solver.study.sample` does, while the cluster starts")
    p.add_argument("--dask", default="{}", help="with --study: the config's dask section "
                   "(JSON)")
    p.add_argument("--out", required=True, help="the study.zarr to write")
    add_cluster_arguments(p, "stop (keeping finished chunks) when this process ends")
    p.add_argument("--lock-timeout", type=float, default=120.0,
                   help="seconds to wait for another runner of the same study to finish")
    g = p.add_argument_group("noise", "then the study's numerical noise (solver.study.noise) "
                             "on the same dask cluster, into --noise-out")
    g.add_argument("--noise-out", default=None, help="the noise.zarr to write (default: none)")
    g.add_argument("--noise-samples", type=int, default=None, help="study samples rerun (M)")
    g.add_argument("--noise-relative-step", type=float, default=None)
    g.add_argument("--noise-method", default="pair", choices=("pair", "second_difference"),
                   help="pair or second_difference (solver.study.noise.METHODS)")
    g.add_argument("--noise-log", default=None,
                   help="also write the noise lines to this file (they go to stderr too)")
    a = p.parse_args(argv)
    from solver.study.sample import read_csv

    signal.signal(signal.SIGTERM, _on_sigterm)
    if a.watch_pid:
        watch_parent(a.watch_pid)
    pool = Cluster(a.workers, a.threads_per_worker, a.scheduler_address or None,
                   dashboard=a.dashboard or None)
    finished = False
    try:
        pending = _has_pending(a.out)
        if a.study is not None:
            # the study's spec (its scene, read) first, then the cluster starts and its
            # workers warm up while the matrix is sampled (SALib's and scipy.stats' import,
            # ~1 s) and the store is prepared: no sample job before this one (issue 9)
            from solver.study.sample import sample_matrix, study_spec

            spec = study_spec({"study": json.loads(a.study), "dask": json.loads(a.dask)})
            if pending:
                pool.start(spec.get("model", "debrisflow"), spec["scene_yaml"])
            X = sample_matrix(spec, log=_stderr)  # as the CSV holds it (repr: exact)
            spec = json.loads(json.dumps(spec))  # as study.json holds it
            names = spec["problem"]["names"]
        else:
            spec = json.loads(Path(a.spec).read_text())
            names, X = read_csv(a.samples)
            if names != spec["problem"]["names"]:
                _stderr(f"simulate: {a.samples}: columns {names} do not match {a.spec}")
                return 2
        if pending:
            # the cluster starts and its workers warm up while the store is prepared (with
            # --study it started before the sampling: start does nothing the second time)
            pool.start(spec.get("model", "debrisflow"), spec["scene_yaml"])
        # the noise step's xarray (0.4 s to import, its first Dataset 0.4 s more, for the
        # dask.array it imports) is imported while the study's runs keep the workers busy,
        # not after them, when the workers would wait for it (issue 9); the study itself
        # is written without it (solver.study.store.write_skeleton)
        simulate(spec, X, a.out, lock_timeout=a.lock_timeout, log=_stderr, cluster=pool,
                 meanwhile=_import_noise_step if a.noise_out else None)
        if a.noise_out:
            _noise(a, pool)
        if a.study is not None:  # last: a study stopped before leaves no half-made outputs
            from solver.study.sample import write_sample

            write_sample(spec, X, a.samples, a.spec)
        finished = True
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
    finally:
        pool.close(quiet=not finished)
    return 0


def _import_noise_step():
    """Import what the noise step needs (xarray, and the dask.array that xarray's first
    Dataset imports)."""
    try:
        import xarray as xr

        import solver.study.noise  # noqa: F401

        xr.Dataset({"x": ("x", np.zeros(1))})
    except Exception:  # noqa: BLE001  (the noise step imports them again and says why)
        pass


def _has_pending(out) -> bool:
    """Whether the study at ``out`` (its work store beside it) may have runs to make: a
    cheap guess, to start the cluster early; :func:`simulate` decides."""
    work = Path(out).parent / f".{Path(out).name}.partial"
    try:
        return not (work / "zarr.json").exists() or bool(S.pending_chunks(work))
    except Exception:  # noqa: BLE001  (an unreadable store: simulate says what it is)
        return True


def _noise(a, pool):
    """The noise runs of the finished study (``--noise-*``) on the runner's cluster."""
    from solver.study.noise import DEFAULT_RELATIVE_STEP, DEFAULT_SAMPLES, noise_step

    fh = open(a.noise_log, "w") if a.noise_log else None

    def log(msg):
        msg = msg.replace("simulate:", "noise:")
        _stderr(msg)
        if fh is not None:
            print(msg, file=fh, flush=True)

    try:
        noise_step(a.out, a.noise_out, client=pool.get, log=log, after_runs=pool.close_soon,
                   samples=DEFAULT_SAMPLES if a.noise_samples is None else a.noise_samples,
                   relative_step=DEFAULT_RELATIVE_STEP if a.noise_relative_step is None
                   else a.noise_relative_step, method=a.noise_method)
    finally:
        if fh is not None:
            fh.close()


if __name__ == "__main__":
    from solver.teardown import quick_exit

    quick_exit(main())
