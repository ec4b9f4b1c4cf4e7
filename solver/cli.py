"""The ``debrisflow`` command (docs/interface.md): run, scenes, rerun, accuracy.

Exit codes: 0 success, 2 bad input (named before any computing), 3 a run
that failed numerically, 4 a rerun that did not reproduce the stored values.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from solver.errors import DebrisflowError, InputError
from solver.scene import list_scenes, load_scene

# The commands import what only they need where they run: numba and the kernels
# (solver.simulate), xarray (solver.dataset, the study's rerun) and matplotlib (the
# accuracy study) take seconds to import together, which `debrisflow --help`,
# `debrisflow scenes` and a bad argument should not wait for (`python -X importtime`).


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's usage errors are bad input: exit 2
        self.print_usage(sys.stderr)
        print(f"debrisflow: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _json_safe(obj):
    """The summary as JSON allows it: every non-finite number -> null (docs/interface.md)."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    return obj


def _print_summary(summary, as_json):
    if as_json:
        print(json.dumps(_json_safe(summary)))
        return
    s = summary
    print(f"scene {s['scene']}: scheme {s['scheme']}, {s['cells']} cells, {s['steps']} steps, "
          f"t_end {s['t_end']:g} s, wall {s['wall_time'] * 1e3:.1f} ms "
          f"({s['cell_updates_per_second']:.3g} cell-updates/s)")
    print("effects: " + ", ".join(s["effects"]) if s["effects"] else "effects: none")
    for e, why in s["effects_reason"].items():
        print(f"  {e:15s} {'on ' if e in s['effects'] else 'off'}  {why}")
    for gg in s["gauges"]:
        at = "never reached" if gg["arrival_time"] is None else f"{gg['arrival_time']:.3f} s"
        print(f"gauge {gg['x']:7.2f} m: arrival {at}, peak depth {gg['peak_depth']:.4f} m")
    ro = "none" if s["runout"] is None else f"{s['runout']:.2f} m"
    st = f"stopped at t = {s['t_stop']:.2f} s" if s["stopped"] else s["status"]
    m = s["mass"]
    print(f"runout {ro}; {st}; mass {m['initial']:.6g} m2 initial, {m['final']:.6g} m2 final, "
          f"{m['outflow']:.6g} m2 out, relative error {m['relative_error']:.2e}")


def cmd_run(args):
    scene = load_scene(args.scene, args.set)
    if args.out is not None:
        # xarray: only a run that writes its dataset imports it
        from solver import dataset  # noqa: PLC0415

        dataset.check_out_path(args.out)  # before anything is computed
    # numba (see the imports above): once the input is known to be good
    from solver.simulate import run  # noqa: PLC0415

    result = run(scene)
    if args.out is not None:
        dataset.write(result, args.out, dataset.provenance(scene, args.set))
        print(f"wrote {args.out}", file=sys.stderr)
    _print_summary(result.summary, args.json)
    return 0


def cmd_scenes(args):
    for name, desc in list_scenes():
        print(f"{name:24s} {desc}")
    return 0


def cmd_rerun(args):
    # zarr, xarray and numba: see the imports above
    from solver.dataset import check_out_path  # noqa: PLC0415
    from solver.study.rerun import rerun  # noqa: PLC0415

    if args.out is not None:
        check_out_path(args.out)
        if Path(args.out).resolve() == Path(args.store).resolve():
            raise InputError("--out", args.out, "a path other than STUDY.zarr",
                             "it would overwrite the study store")
    summary = rerun(args.store, args.sample, out=args.out)
    _print_summary(summary, args.json)
    return 0


def cmd_accuracy(args):
    from solver.accuracy import accuracy_cli  # noqa: PLC0415  (matplotlib: see above)

    return accuracy_cli(args.scene, cells=args.cells, schemes=args.schemes, out=args.out,
                        overrides=args.set)


def build_parser():
    p = _Parser(prog="debrisflow", description="Iverson (1997) debris-flow surges")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    r = sub.add_parser("run", help="run one scene")
    r.add_argument("scene", help="a YAML file or a scene name from `debrisflow scenes`")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a dotted scene key; the value is parsed as YAML")
    r.add_argument("--out", help="write the run dataset to this zarr store")
    r.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    r.set_defaults(func=cmd_run)
    s = sub.add_parser("scenes", help="list the named scenes (shipped with the package)")
    s.set_defaults(func=cmd_scenes)
    rr = sub.add_parser("rerun", help="rerun one sample of a finished study")
    rr.add_argument("store", help="the study's study.zarr")
    rr.add_argument("sample", type=int, help="sample number")
    rr.add_argument("--out", help="write the run dataset to this zarr store")
    rr.add_argument("--json", action="store_true")
    rr.set_defaults(func=cmd_rerun)
    a = sub.add_parser("accuracy", help="error and wall time per scheme and resolution")
    a.add_argument("scene")
    a.add_argument("--cells", help="comma-separated cell counts, e.g. 200,400,800")
    a.add_argument("--schemes", help="comma-separated scheme names")
    a.add_argument("--out", help="folder for accuracy.csv, accuracy.json and accuracy.png "
                   "(default results/accuracy-cli/SCENE; the workflow's are in "
                   "results/accuracy/SCENE)")
    a.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    a.set_defaults(func=cmd_accuracy)
    return p


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except DebrisflowError as e:
        print(f"debrisflow: error: {e}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        print("debrisflow: interrupted", file=sys.stderr)
        return 130


def console():
    """The ``debrisflow`` command (``[project.scripts]``): exits with :func:`main`'s code."""
    sys.exit(main())


if __name__ == "__main__":
    sys.exit(main())
