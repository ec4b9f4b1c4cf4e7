"""The study config: schema, defaults, and the scene-rule checks of the bounds.

The schema is ``workflow/schemas/config.schema.yaml``; Snakemake validates the
config against it once (``workflow/rules/common.smk``), and :func:`load_config`
does the same for use outside Snakemake.  :func:`check_study` then checks the
parameter bounds against the scene's own rules *before any run*: every bound
corner is loaded as a scene override with :func:`solver.scene.load_scene`, so
a bound the solver would refuse gets the solver's own message, prefixed with
the study key that set it.  A ``material.phi_bed_deg`` range that reaches into
the ``material.phi_int_deg`` range is an error too: some samples would have
phi_bed > phi_int, where eq. (1c) has no earth-pressure coefficient.
"""

from __future__ import annotations

import copy
import itertools
import json
from pathlib import Path

import yaml

from solver.errors import InputError

ROOT = Path(__file__).resolve().parents[2]
SCHEMA_PATH = ROOT / "workflow" / "schemas" / "config.schema.yaml"
DEFAULT_CONFIG = ROOT / "config" / "config.yaml"
#: the outputs a study can analyse, with their units
OUTPUTS = {"arrival_time": "s", "peak_depth": "m"}
#: corners checked exhaustively up to this many parameters (2^D scene loads)
MAX_CORNER_D = 10


def load_schema() -> dict:
    if not SCHEMA_PATH.exists():
        raise InputError("config schema", str(SCHEMA_PATH), "the file of the project's workflow/",
                         "run from a clone of the project")
    return yaml.safe_load(SCHEMA_PATH.read_text())


def _fill_defaults(schema: dict, inst):
    """Fill ``default`` values from the schema's ``properties`` (recursively)."""
    if not isinstance(inst, dict):
        return
    for key, sub in schema.get("properties", {}).items():
        if key not in inst and "default" in sub:
            inst[key] = copy.deepcopy(sub["default"])
        if key in inst:
            _fill_defaults(sub, inst[key])


def validate_config(config: dict) -> dict:
    """Validate ``config`` against the schema (filling defaults); raise InputError.

    Returns a new dict; parameters set to ``null`` (dropped by a later config
    file) are removed.
    """
    import jsonschema

    cfg = copy.deepcopy(config) if config is not None else {}
    schema = load_schema()
    _fill_defaults(schema, cfg)
    v = jsonschema.Draft202012Validator(schema)
    errors = sorted(v.iter_errors(cfg), key=lambda e: list(e.absolute_path))
    if errors:
        e = errors[0]
        key = ".".join(str(p) for p in e.absolute_path) or "config"
        raise InputError(f"config {key}", e.instance, e.schema.get("description", e.message),
                         e.message)
    return normalise(cfg)


def normalise(cfg: dict) -> dict:
    """Drop ``null`` parameters and make bounds floats (after schema validation)."""
    cfg = copy.deepcopy(cfg)
    st = cfg["study"]
    st["parameters"] = {k: [float(b[0]), float(b[1])] for k, b in st["parameters"].items()
                        if b is not None}
    if not st["parameters"]:
        raise InputError("config study.parameters", {}, "at least one dotted scene key with "
                         "[low, high] bounds", "every parameter was dropped (null)")
    cfg.setdefault("dask", {})
    return cfg


def load_config(path=None, overrides=None) -> dict:
    """Read a config file (default ``config/config.yaml``), merge ``overrides``
    (a dict, recursively, except that ``study.parameters`` given in the
    overrides replaces the whole set), validate, check the bounds."""
    p = Path(path) if path else DEFAULT_CONFIG
    try:
        cfg = yaml.safe_load(p.read_text()) or {}
    except OSError as e:
        raise InputError("--configfile", str(p), "a readable YAML file", str(e)) from None
    if overrides:
        cfg = merge(cfg, overrides)
    cfg = validate_config(cfg)
    check_study(cfg)
    return cfg


def merge(base: dict, over: dict) -> dict:
    """Recursive merge like Snakemake's, but a given ``study.parameters`` replaces."""
    out = copy.deepcopy(base)

    def rec(a, b, path):
        for k, v in b.items():
            if (isinstance(v, dict) and isinstance(a.get(k), dict)
                    and path + (k,) != ("study", "parameters")):
                rec(a[k], v, path + (k,))
            else:
                a[k] = copy.deepcopy(v)

    rec(out, over, ())
    return out


def _schema_spec(key: str):
    from solver.schema import SCHEMA

    node = SCHEMA
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def base_scene(cfg: dict):
    """The study's scene with ``study.scene_overrides`` applied (validated)."""
    from solver.scene import load_scene

    st = cfg["study"]
    ov = list((st.get("scene_overrides") or {}).items())
    try:
        return load_scene(st["scene"], ov)
    except InputError as e:
        raise InputError(f"config study.scene / scene_overrides: {e.key}", e.value, e.allowed,
                         e.why) from None


def check_study(cfg: dict) -> None:
    """Check the study's parameter bounds against the scene's rules; raise InputError.

    Nothing is run: every check is a scene load (validation only).
    """
    from solver.schema import Num
    from solver.scene import load_scene

    st = cfg["study"]
    N = st["samples"]
    if N < 2 or N & (N - 1):
        raise InputError("config study.samples", N, "a power of two >= 2 (e.g. 64, 128, 256)",
                         "Sobol sequences keep their balance properties only at powers of two")
    scene = base_scene(cfg)
    data = scene.data
    params = st["parameters"]
    for key, (lo, hi) in params.items():
        where = f"config study.parameters.{key}"
        spec = _schema_spec(key)
        if spec is None or isinstance(spec, dict):
            raise InputError(where, [lo, hi], "a dotted scene key naming a number, e.g. "
                             "material.phi_bed_deg", "not a scene key")
        if not isinstance(spec, Num) or spec.integer:
            raise InputError(where, [lo, hi], "a real-valued scene key (a number, not an "
                             "integer, a list or a choice)", "cannot be sampled continuously")
        if not lo < hi:
            raise InputError(where, [lo, hi], "[low, high] with low < high")
    _check_friction_ranges(scene, params)
    names = list(params)
    # every corner of the box (or, for many parameters, each bound alone and the two
    # all-low / all-high corners): the solver's own checks, with its messages
    if len(names) <= MAX_CORNER_D:
        corners = itertools.product(*[(0, 1)] * len(names))
    else:
        corners = [tuple([0] * len(names)), tuple([1] * len(names))]
        corners += [tuple(int(i == j) * s for j in range(len(names)))
                    for i in range(len(names)) for s in (0, 1)]
    for corner in corners:
        ov = [(k, params[k][c]) for k, c in zip(names, corner)]
        try:
            load_scene(data, ov)
        except InputError as e:
            bad = e.key if e.key in params else None
            if bad is None:
                raise InputError(f"config study.parameters (corner {dict(ov)}): {e.key}",
                                 e.value, e.allowed, e.why) from None
            raise InputError(f"config study.parameters.{bad}", params[bad],
                             f"bounds within: {e.allowed}",
                             f"the bound {e.value!r} is refused by the scene"
                             + (f": {e.why}" if e.why else "")) from None


def _check_friction_ranges(scene, params):
    """phi_bed's range must lie below phi_int's where earth pressure is computed."""
    data = scene.data
    if data["effects"] != "auto" and "earth_pressure" not in data["effects"]:
        return
    if data["effects"] == "auto":
        # earth pressure is on unless lambda = 1 everywhere; check with the
        # lowest head/body lambda any sample can have
        lam_min = min(min(params.get(f"pore_pressure.{k}", [data["pore_pressure"][k]] * 2))
                      for k in ("head", "body"))
        if lam_min >= 1.0:
            return
    pb = params.get("material.phi_bed_deg", [data["material"]["phi_bed_deg"]] * 2)
    pi = params.get("material.phi_int_deg", [data["material"]["phi_int_deg"]] * 2)
    if pb[1] > pi[0]:
        raise InputError(
            "config study.parameters.material.phi_bed_deg", pb,
            f"a range whose high end is at most the low end of material.phi_int_deg "
            f"({pi[0]:g} deg)",
            f"the ranges overlap: some samples would have phi_bed > phi_int, where eq. (1c) "
            f"has no earth-pressure coefficient (phi_int range {pi} deg)")


def problem(cfg: dict) -> dict:
    """The SALib problem: names (dotted scene keys) and bounds, in config order."""
    params = cfg["study"]["parameters"]
    return {"num_vars": len(params), "names": list(params),
            "bounds": [list(map(float, b)) for b in params.values()]}


def problem_json(prob: dict) -> str:
    return json.dumps(prob, sort_keys=True)


def n_runs(N: int, D: int, second_order: bool) -> int:
    """Rows of the Saltelli matrix: N (2D + 2) with second order, N (D + 2) without."""
    return N * (2 * D + 2) if second_order else N * (D + 2)
