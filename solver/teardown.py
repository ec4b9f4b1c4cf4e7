"""Ending a process without the interpreter's last searches for garbage.

At exit CPython clears every module and then runs the cyclic garbage collector over
every object still alive, to free memory that the operating system takes back anyway.
For the study's processes that is most of their import: measured (issue 9), a process
that imported what the report job imports (xarray, zarr, SALib with scipy.stats,
matplotlib) took 0.37 s to exit, 0.045 s after :func:`gc.freeze`, which moves every
object alive into a permanent generation that the collector skips; the runner took
0.45-0.75 s, Snakemake itself 0.35-0.4 s.

Nothing else changes: ``atexit`` handlers still run, files are closed and the standard
streams flushed as before, objects are still freed when their last reference goes.
Only objects that are garbage in a reference cycle at exit are left to the operating
system, so this is called where the process's work is done and every file it wrote is
closed (:func:`quick_exit`, the ``python -m`` entry points), not in a library function
that a test or a user's script calls.
"""

from __future__ import annotations

import gc
import sys


def freeze() -> None:
    """Keep the collector off every object alive now (:func:`gc.freeze`): for a
    process whose work is done (Snakemake's ``onsuccess``), or one whose imports are
    done and live as long as it does (a dask worker after its warm-up)."""
    gc.freeze()


def quick_exit(code=0):
    """``sys.exit(code)`` after :func:`freeze`: a ``python -m`` entry point's last line,
    ``quick_exit(main())``."""
    freeze()
    sys.exit(code)
