"""``python -m solver.study STEP ...``: the study's steps outside Snakemake.

    python -m solver.study sample   [--configfile C.yaml] [--out results/<study>]
    python -m solver.study simulate --spec S.json --samples X.csv --out study.zarr [...]
    python -m solver.study analyze  --study study.zarr --out sobol.zarr
    python -m solver.study report   --study study.zarr --sobol sobol.zarr --out report.html
"""

from __future__ import annotations

import argparse
import sys


def _sample(argv):
    from solver.errors import InputError
    from solver.study.config import load_config
    from solver.study.sample import sample_step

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
    steps = ("sample", "simulate", "analyze", "report")
    if not argv or argv[0] not in steps:
        print(__doc__, file=sys.stderr)
        return 2
    step, rest = argv[0], argv[1:]
    if step == "sample":
        return _sample(rest)
    if step == "simulate":
        from solver.study.runner import main as m
    elif step == "analyze":
        from solver.study.analyze import main as m
    else:
        from solver.study.report import main as m
    return m(rest)


if __name__ == "__main__":
    from solver.teardown import quick_exit

    quick_exit(main())
