"""What the Snakefile's rule files call (``workflow/rules/*.smk``), kept out of them: a rule
file that defines functions is a ``snakemake --lint`` finding ("Mixed rules and
functions in same snakefile"), and code here is importable and tested.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path


def job_environment(environ=None, source=None) -> dict:
    """Set up the environment the rules' shell commands run in, and return it.

    The commands call plain ``python`` (``python -m solver ...``), not a path from outside
    the rule (a lint finding, and a param holding it would rerun every job when the path
    changes). Without ``--use-conda`` that ``python`` must be the one running Snakemake,
    whose environment has the project: its folder goes first on ``PATH`` (as activating it
    would). With ``--use-conda`` the rule's environment (``workflow/envs/debrisflow.yaml``)
    is activated in the job's shell, in front of it. ``DEBRISFLOW_SOURCE`` is the checkout
    that environment's post-deploy script installs (``source``: the Snakefile's folder).
    """
    env = os.environ if environ is None else environ
    bindir = str(Path(sys.executable).parent)
    path = env.get("PATH", "")
    if path.split(os.pathsep)[0] != bindir:
        env["PATH"] = bindir + (os.pathsep + path if path else "")
    if source is not None:
        env["DEBRISFLOW_SOURCE"] = str(Path(source).resolve())
    return env


def config_error(e):
    """A config error for Snakemake: one line that leads with the key, the value and what
    is allowed, and no traceback."""
    from snakemake.exceptions import WorkflowError

    return WorkflowError(f"{e}\n(config error: nothing was run; fix config/config.yaml or "
                         "the --configfile)")


def workflow_ended() -> None:
    """The Snakefile's ``onsuccess`` and ``onerror``: the jobs are done, so Snakemake's
    leftover scheduler timer is cancelled (:func:`drop_scheduler_timers`, 1.0 s) and its
    exit skips the last garbage searches over its imports (:func:`solver.teardown.freeze`,
    0.35 s)."""
    from solver.teardown import freeze

    drop_scheduler_timers()
    freeze()


def drop_scheduler_timers() -> int:
    """Cancel Snakemake's pending rescheduling timers, once its workflow is done; return
    how many were cancelled.

    After each round that starts jobs, Snakemake's job scheduler (9.x,
    ``JobScheduler._schedule_reevalutation``) starts a ``threading.Timer`` of its rate
    limiter's timespan (``--max-jobs-per-timespan``, default ``100/1s``) to wake itself
    again.  The timer is not a daemon thread, so the process waits for the last one
    before it exits: the study's last round starts rule ``all``, which is done in
    milliseconds, and Snakemake then idled 1.0 s before exiting (measured, issue 9; the
    timespan cannot be set below 1 s: its syntax takes whole seconds, and ``ms`` is read
    as minutes).  Called from the Snakefile's ``onsuccess`` and ``onerror``, when there is
    nothing left to schedule; a timer that already fired, or any other thread, is left
    alone.
    """
    import threading

    n = 0
    for t in threading.enumerate():
        fn = getattr(t, "function", None)
        if isinstance(t, threading.Timer) and "_schedule_reevalutation" in getattr(
                fn, "__qualname__", ""):
            t.cancel()
            n += 1
    return n
