"""Where a stored number came from: software versions, a hash of the solver source, and
CF-style ``Conventions`` / ``history`` / ``source`` attributes for every store we write
(the run dataset, ``study.zarr``, ``sobol.zarr``), so that each says how to make it again.

The CF conventions (https://cfconventions.org, section 2.6.2) ask for ``history``: one
line per program that made or changed the file, newest last, with its time and command.
"""

from __future__ import annotations

import hashlib
import json
import platform
import shlex
import sys
import time
from importlib import metadata
from pathlib import Path

#: the packages whose versions a stored number depends on
PACKAGES = ("numpy", "numba", "SALib", "dask", "distributed", "xarray", "zarr", "scipy",
            "debrisflow")
#: the CF version the attribute names follow
CONVENTIONS = "CF-1.10"


def versions() -> dict:
    """{package: version} of :data:`PACKAGES` and Python ("not installed" where absent)."""
    out = {"python": platform.python_version()}
    for p in PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = "not installed"
    return out


def code_hash() -> str:
    """A hash of the source that makes a run's numbers: a resumed study must use the same.

    Every ``*.py`` of the package except the study's plumbing (which does not
    change a sample's numbers; ``study/evaluate.py``, which runs a sample, counts).
    """
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        rel = p.relative_to(root).parts
        if rel[0] == "study" and rel[-1] != "evaluate.py":
            continue
        h.update(str(p.relative_to(root)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


def command_line(argv=None) -> str:
    """The command that is running, as a shell would show it (``debrisflow run ...``)."""
    argv = list(sys.argv if argv is None else argv)
    if argv and Path(argv[0]).name in ("__main__.py", "cli.py"):
        argv[0] = "debrisflow"
    elif argv:
        argv[0] = Path(argv[0]).name
    return shlex.join(argv)


def cf_attrs(title: str, command: str | None = None) -> dict:
    """``Conventions``, ``title``, ``source``, ``history`` (one line: UTC time and command),
    ``versions`` (JSON) and ``code_hash`` for a store written now."""
    v, h = versions(), code_hash()  # the hash reads every source file: once
    stamp = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    return {"Conventions": CONVENTIONS, "title": title,
            "source": f"debrisflow {v['debrisflow']} (Iverson 1997 surge model, "
                      f"doi:10.1029/97WR00146); code hash {h}",
            "history": f"{stamp} {command or command_line()}",
            "versions": json.dumps(v, sort_keys=True), "code_hash": h}
