"""What the Snakefile's rule files call (``workflow/rules/*.smk``), kept out of them: a rule
file that defines functions is a ``snakemake --lint`` finding ("Mixed rules and
functions in same snakefile"), and code here is importable and tested.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from snakemake.exceptions import WorkflowError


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
    return WorkflowError(f"{e}\n(config error: nothing was run; fix config/config.yaml or "
                         "the --configfile)")
