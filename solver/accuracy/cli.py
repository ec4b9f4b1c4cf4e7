"""``debrisflow accuracy``: its arguments, checked before anything runs, and the command."""

from __future__ import annotations

import re
import sys
from pathlib import Path

from solver.accuracy.outputs import format_table, write_outputs
from solver.accuracy.settings import (
    DEFAULT_CELLS,
    DEFAULT_OUT,
    MAX_CELLS,
    MIN_CELLS,
    REFERENCE_FACTOR,
)
from solver.accuracy.solutions import exact_solution_for
from solver.accuracy.study import accuracy_study
from solver.errors import InputError
from solver.kernels.options import ALL_SCHEMES
from solver.scene import load_scene
from solver.schema import check_plain_name


def parse_cells(text) -> list:
    """``"100,200,400"`` -> [100, 200, 400] (sorted, distinct); InputError if bad.

    Each value must be an integer of at least MIN_CELLS (the schema's bound);
    None gives :data:`DEFAULT_CELLS`.
    """
    if text is None:
        return list(DEFAULT_CELLS)
    allowed = (f"comma-separated integers >= {MIN_CELLS}, e.g. 100,200,400 "
               f"(the reference runs {REFERENCE_FACTOR}x the largest; at most "
               f"{MAX_CELLS:,} cells in all)")
    items = [s.strip() for s in str(text).split(",")]
    if not items or any(not re.fullmatch(r"\d+", s) for s in items):
        raise InputError("--cells", text, allowed)
    vals = sorted(set(int(s) for s in items))
    if vals[0] < MIN_CELLS or vals[-1] > MAX_CELLS:
        raise InputError("--cells", text, allowed)
    return vals


def parse_schemes(text) -> list:
    """``"hll1,hll2"`` -> ["hll1", "hll2"] (order kept, distinct); InputError if unknown."""
    if text is None:
        return list(ALL_SCHEMES)
    allowed = "comma-separated scheme names from: " + ", ".join(ALL_SCHEMES)
    items = [s.strip() for s in str(text).split(",")]
    out = []
    for s in items:
        if s not in ALL_SCHEMES:
            raise InputError("--schemes", text, allowed,
                             f"unknown scheme {s!r}" if s else "an empty name")
        if s not in out:
            out.append(s)
    return out


def accuracy_cli(scene, cells=None, schemes=None, out=None, overrides=None) -> int:
    """``debrisflow accuracy SCENE [--cells ..] [--schemes ..] [--out DIR] [--set K=V]``.

    Checks every input before computing (InputError, exit 2), runs
    :func:`accuracy_study`, prints the table on stdout (progress on stderr)
    and writes accuracy.csv / .json / .png into ``out`` (default
    ``results/accuracy-cli/<scene name>/``, :data:`~solver.accuracy.settings.DEFAULT_OUT`:
    not the workflow's ``results/accuracy/``).  Returns 0.
    """
    cell_list = parse_cells(cells)
    scheme_list = parse_schemes(schemes)
    overrides = list(overrides or ())
    base = load_scene(scene, overrides)  # bad scene or --set: InputError now
    name = base.name
    if exact_solution_for(base) is None and REFERENCE_FACTOR * cell_list[-1] > MAX_CELLS:
        raise InputError("--cells", cells, f"a largest value of at most "
                         f"{MAX_CELLS // REFERENCE_FACTOR:,} (the reference runs "
                         f"{REFERENCE_FACTOR}x it)")
    if not out:
        # the default folder is named after the scene: a plain name, never a path
        try:
            check_plain_name("name", name)
        except InputError as e:
            raise InputError("name", name, e.allowed, f"the default --out is "
                             f"{DEFAULT_OUT}/<scene name>; rename the scene or give --out"
                             ) from None
    out_dir = Path(out) if out else Path(DEFAULT_OUT) / name
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError("--out", str(out_dir), "a folder that can be created and written",
                         str(e)) from None
    study = accuracy_study(scene, cell_list, scheme_list, overrides)
    paths = write_outputs(study, out_dir)
    print(format_table(study))
    for p in paths.values():
        print(f"wrote {p}", file=sys.stderr)
    return 0
