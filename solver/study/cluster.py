"""The dask cluster of a step that runs the solver (simulate, noise), and how it stops.

* :func:`connect`: a :class:`distributed.LocalCluster` of worker processes with
  single-threaded numeric libraries, or the existing cluster at ``scheduler_address``
  (``dask scheduler`` + ``dask worker``, dask-jobqueue, ...), closed after;
* :func:`each_result`: one task per slice of the matrix, the results as they finish, the
  tasks left cancelled when the caller stops early;
* :func:`watch_parent` and :func:`on_sigterm`: a step stops (keeping what it finished)
  when it is told to (SIGTERM) or when the process that started it dies, even by
  ``kill -9``: Snakemake's job never runs on as an orphan.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import signal
import threading
import time
import warnings
from pathlib import Path

from distributed import Client, LocalCluster, as_completed

from solver.study.evaluate import SINGLE_THREAD_ENV, run_chunk
from solver.study.progress import stderr


class Stopped(BaseException):
    """The step was told to stop (SIGTERM, or the watched parent died).

    A BaseException, like KeyboardInterrupt: it is raised by the signal handler wherever
    the main thread is, and there :func:`each_result` records any ``Exception`` of a task
    as that task's failure; a stop must end the step, not be recorded as a failed run.
    """


def on_sigterm(signum, frame):
    """The steps' SIGTERM handler: raise :class:`Stopped`."""
    raise Stopped(f"signal {signum}")


def make_client(workers=2, threads_per_worker=1, scheduler_address=None, log=stderr,
                dashboard=None, label="simulate"):
    """(client, cluster or None): a local process cluster, or the one at the address.

    ``dashboard`` ([HOST]:PORT, config ``dask.dashboard``) serves the local cluster's
    dashboard there (None: none); the log names its link, and an external cluster's.
    An external scheduler that does not answer within 30 s is an ``OSError`` (dask's
    own timeout).
    """
    if scheduler_address:
        client = Client(scheduler_address, timeout="30s")
        n = len(client.scheduler_info(n_workers=-1)["workers"])
        log(f"{label}: using the dask cluster at {scheduler_address} ({n} workers)")
        _log_dashboard(client, log, label)
        return client, None
    if not dashboard:
        # no dashboard asked for: where the scheduler's HTTP server listens is no one's
        # business (dask warns when its default port is taken)
        warnings.filterwarnings("ignore", message=r"Port \d+ is already in use",
                                category=UserWarning)
    t0 = time.perf_counter()
    cluster = LocalCluster(n_workers=workers, threads_per_worker=threads_per_worker,
                           processes=True, dashboard_address=dashboard,
                           env=dict(SINGLE_THREAD_ENV), silence_logs=logging.ERROR)
    client = Client(cluster)
    log(f"{label}: local dask cluster of {workers} worker processes x "
        f"{threads_per_worker} thread(s) started in {time.perf_counter() - t0:.2f} s")
    if dashboard:
        _log_dashboard(client, log, label)
    return client, cluster


def _log_dashboard(client, log, label):
    try:
        link = client.dashboard_link
    except Exception:  # noqa: BLE001  (a scheduler without a dashboard)
        link = None
    if link:
        log(f"{label}: dask dashboard at {link}")


@contextlib.contextmanager
def connect(workers=2, threads_per_worker=1, scheduler_address=None, log=stderr,
            dashboard=None, label="simulate"):
    """A dask client (:func:`make_client`) for the ``with`` block, closed after with its
    local cluster.  Stopping early (an exception), the scheduler's complaints about the
    tasks of a closing client are not shown: the reason is already said in one line."""
    client, cluster = make_client(workers, threads_per_worker, scheduler_address, log=log,
                                  dashboard=dashboard, label=label)
    ok = False
    try:
        yield client
        ok = True
    finally:
        if not ok:
            logging.getLogger("distributed").setLevel(logging.CRITICAL + 1)
        client.close()
        if cluster is not None:
            cluster.close()


def each_result(client, tasks, model, scene_yaml, names, X, label):
    """Submit one ``run_chunk`` per ``(tag, a, b)`` in ``tasks`` (rows ``X[a:b]``); yield
    ``(tag, a, b, result)`` in the order they finish, ``result`` being the exception
    where a task failed (a worker lost after its retries): the caller records it.

    Stopping early (Ctrl-C, a write error, the parent gone, the caller's own
    exception) cancels every task left, so that closing the cluster leaves no
    task to report on (no scheduler tracebacks).
    """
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


def watch_parent(pid: int, log=stderr, every: float = 0.5, label="simulate"):
    """Start a daemon thread that stops this process (SIGTERM) when ``pid`` dies.

    A pid is compared with its start time, so a reused pid is not mistaken for
    the parent.  Returns the thread.
    """
    start = _proc_start(pid)
    if start is None:
        raise SystemExit(f"{label}: --watch-pid {pid}: no such process")

    def watch():
        while True:
            time.sleep(every)
            now = _proc_start(pid)
            if now is None or (start != -1 and now != start):
                log(f"{label}: the process that started this step (pid {pid}) has ended: "
                    "stopping; the finished runs are kept, and running the study again "
                    "resumes from them")
                os.kill(os.getpid(), signal.SIGTERM)
                return

    t = threading.Thread(target=watch, name="watch-parent", daemon=True)
    t.start()
    return t


def add_cluster_arguments(p: argparse.ArgumentParser) -> None:
    """The dask cluster's options of a step that runs on one (``python -m
    solver.study.runner`` and ``python -m solver.study.noise``): ``--workers``,
    ``--threads-per-worker``, ``--scheduler-address``, ``--dashboard``, ``--watch-pid``."""
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--threads-per-worker", type=int, default=1)
    p.add_argument("--scheduler-address", default=None)
    p.add_argument("--dashboard", default=None,
                   help="[HOST]:PORT for the local cluster's dask dashboard (needs bokeh)")
    p.add_argument("--watch-pid", type=int, default=None,
                   help="stop (keeping finished runs) when this process ends (the "
                   "Snakemake rule passes Snakemake's own pid)")


def stop_on_signals(watch_pid=None, label="simulate") -> None:
    """A step's start: SIGTERM raises :class:`Stopped`, and so does the end of
    ``watch_pid`` (:func:`watch_parent`)."""
    signal.signal(signal.SIGTERM, on_sigterm)
    if watch_pid:
        watch_parent(watch_pid, label=label)
