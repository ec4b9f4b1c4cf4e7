"""``python -m solver.study STEP ...``: the study's steps outside Snakemake.

    python -m solver.study sample   [--configfile C.yaml] [--out results/<study>]
    python -m solver.study simulate --spec S.json --samples X.csv --out study.zarr [...]
    python -m solver.study noise    --study study.zarr --out noise.zarr [...]
    python -m solver.study analyze  --study study.zarr --out sobol.zarr [--noise noise.zarr]
    python -m solver.study report   --study study.zarr --sobol sobol.zarr --out report.html

Each step but ``sample`` is the command of its Snakemake rule (``python -m
solver.study.runner``, ``.noise``, ``.analyze``, ``.report``); ``sample`` here reads the
config file itself, where the rule passes the validated sections.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from solver.errors import InputError
from solver.study.config import load_config
from solver.study.sample import sample_step

#: the module of each step after sampling (imported only when asked for: each brings
#: its own libraries, dask, SALib, matplotlib, which the others do not need)
STEPS = {"simulate": "solver.study.runner", "noise": "solver.study.noise",
         "analyze": "solver.study.analyze", "report": "solver.study.report"}


def _sample(argv):
    p = argparse.ArgumentParser(prog="python -m solver.study sample")
    p.add_argument("--configfile", default=None, help="default: config/config.yaml")
    p.add_argument("--out", default=None, help="folder (default results/<study>)")
    a = p.parse_args(argv)
    try:
        cfg = load_config(a.configfile)
    except InputError as e:
        print(f"config error: {e}", file=sys.stderr)
        return e.exit_code
    out = a.out or f"results/{cfg['study']['name']}"
    sample_step(cfg, f"{out}/samples.csv", f"{out}/study.json",
                log=lambda m: print(m, file=sys.stderr))
    return 0


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in ("sample", *STEPS):
        print(__doc__, file=sys.stderr)
        return 2
    step, rest = argv[0], argv[1:]
    if step == "sample":
        return _sample(rest)
    return importlib.import_module(STEPS[step]).main(rest)


if __name__ == "__main__":
    sys.exit(main())
