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

A parameter is ``[low, high]`` (uniform) or a distribution's mapping (``dist``:
uniform, log_uniform, normal truncated to [low, high], triangular; the schema's
``$defs.distribution`` says which keys each takes, :func:`check_distribution` what the
schema cannot).  Every distribution is bounded, so its box is what the corners check;
:func:`problem` stores the distributions beside the bounds and :func:`salib_problem`
makes SALib's ``dists`` of them.

Every refusal is an :class:`~solver.errors.InputError` whose message leads
with the dotted config key, the value given (shortened) and what is allowed
(for schema errors: from the schema, the single source of truth), so that
Snakemake stops with one line before any job.  The
study's scene is read with strict UTF-8 and identified by the hash of its
resolved content (:func:`scene_sha256`), which the ``sample`` rule carries as
a param: editing the scene reruns every step;
:func:`scene_file_drift` tells ``debrisflow rerun`` when the scene file now
differs from the scene a study stored.
"""

from __future__ import annotations

import asyncio
import copy
import hashlib
import importlib.util
import itertools
import math
import re
import socket
from importlib import resources
from pathlib import Path

import jsonschema
import yaml

from solver import effects as fx
from solver.errors import InputError, short_repr
from solver.scene import load_scene, read_yaml_file, resolve_scene_path
from solver.schema import SCHEMA, Num

#: the schema and the default study: package data (``solver/data``), which a
#: checkout's ``workflow/schemas/config.schema.yaml`` and ``config/config.yaml`` link to
DATA = Path(str(resources.files("solver") / "data"))
SCHEMA_PATH = DATA / "config.schema.yaml"
DEFAULT_CONFIG = DATA / "config.yaml"
#: the outputs a study can analyse, with their units
OUTPUTS = {"arrival_time": "s", "peak_depth": "m"}
#: the share of an output's variance that is numerical noise above which the report warns
WARN_SHARE = 0.01
#: corners checked exhaustively up to this many parameters (2^D scene loads)
MAX_CORNER_D = 10
#: the most runs (rows of the Saltelli matrix, N (2D + 2) or N (D + 2)) a study may have:
#: 2^20 = 1,048,576 runs, about 3.7 h at 79 runs/s on 2 cores; the sample matrix is then
#: 8 D MB, and N = 2^16 with the default five parameters (786,432 runs) is the largest N
MAX_RUNS = 2**20
#: the most memory the hydrographs of every run may take (runs x gauges x hydrograph
#: points x 4 bytes: study.zarr's gauge_depth, allocated whole when the store is created):
#: 4 GiB, 3.8 GB for the default scene at N = 2^16
MAX_HYDROGRAPH_BYTES = 4 * 2**30
#: scheduler address schemes dask's distributed connects to over TCP
ADDRESS_SCHEMES = ("tcp", "tls", "ws", "wss")
#: seconds to wait for the scheduler to answer, before any job
CONNECT_TIMEOUT = 2.5
#: config values longer than this are shortened in messages
SHOW_CHARS = 60


def load_schema() -> dict:
    if not SCHEMA_PATH.exists():
        raise InputError("config schema", str(SCHEMA_PATH), "the file of the project's workflow/",
                         "run from a clone of the project")
    return yaml.safe_load(SCHEMA_PATH.read_text())


def _deref(node):
    """``node`` with a local ``$ref`` (``#/$defs/...``) replaced by what it names."""
    while isinstance(node, dict) and isinstance(node.get("$ref"), str) \
            and node["$ref"].startswith("#/"):
        target = load_schema()
        for part in node["$ref"][2:].split("/"):
            target = target[part]
        node = target
    return node


def _fill_defaults(schema: dict, inst):
    """Fill ``default`` values from the schema's ``properties`` (recursively)."""
    if not isinstance(inst, dict):
        return
    for key, sub in schema.get("properties", {}).items():
        if key not in inst and "default" in sub:
            inst[key] = copy.deepcopy(sub["default"])
        if key in inst:
            _fill_defaults(sub, inst[key])


class _Shown:
    """Shows as ``text`` in a message (e.g. ``got nothing`` for a missing key)."""

    def __init__(self, text):
        self.text = text

    def __repr__(self):
        return self.text


def shown(value) -> _Shown:
    """``value`` for a message of our own: its repr, shortened if long and never built in
    full (:func:`solver.errors.short_repr`; an InputError shortens its value itself)."""
    return _Shown(short_repr(value, SHOW_CHARS))


def _strict_validator():
    """Draft 2020-12, except that ``type: integer`` refuses floats such as 8.0 (jsonschema
    counts a float with an integral value as an integer) and booleans."""
    base = jsonschema.Draft202012Validator
    checker = base.TYPE_CHECKER.redefine(
        "integer", lambda _c, inst: isinstance(inst, int) and not isinstance(inst, bool))
    return jsonschema.validators.extend(base, type_checker=checker)


_TYPE_WORDS = {"integer": "an integer", "number": "a number", "string": "a string",
               "boolean": "true or false", "object": "a mapping", "array": "a list",
               "null": "null"}


def _describe(node: dict) -> str:
    """What a schema node allows, in words (one line)."""
    node = _deref(node)
    if not isinstance(node, dict):
        return "nothing" if node is False else "anything"
    if "title" in node:  # a node that says what it is in words of its own
        return " ".join(str(node["title"]).split())
    if "enum" in node:
        return "one of: " + ", ".join(str(v) for v in node["enum"])
    for alt in ("oneOf", "anyOf"):
        if alt in node:
            forms = [_describe(sub) for sub in node[alt]]
            # "; or" before the last of three or more, whose words may hold an "or" each
            last = "; or " if len(forms) > 2 else " or "
            return last.join([" or ".join(forms[:-1]), forms[-1]]) if len(forms) > 1 \
                else forms[0]
    types = node.get("type")
    types = [types] if isinstance(types, str) else list(types or [])
    if types == ["array"] and "items" in node:
        n_lo, n_hi = node.get("minItems"), node.get("maxItems")
        items = _describe(node["items"])
        if n_lo is not None and n_lo == n_hi:
            text = f"a list of {n_lo} items, each {items}"
        else:
            text = f"a list, each item {items}"
            if n_lo:
                text += f", at least {n_lo}"
            if n_hi is not None:
                text += f", at most {n_hi}"
        if node.get("uniqueItems"):
            text += ", no repeats"
        return text
    if types == ["object"]:
        props = node.get("properties")
        if props and node.get("additionalProperties") is False:
            return "a mapping with the keys " + ", ".join(props)
        extra = node.get("additionalProperties")
        if isinstance(extra, dict):
            return f"a mapping of dotted scene keys to {_describe(extra)}"
        return "a mapping"
    text = " or ".join(_TYPE_WORDS.get(t, t) for t in types) if types else "a value"
    limits = [f"{op} {node[k]}" for k, op in (("minimum", ">="), ("exclusiveMinimum", ">"),
                                               ("exclusiveMaximum", "<"), ("maximum", "<="))
              if k in node]
    if limits:
        text += " " + " and ".join(limits)
    if node.get("minLength") == 1:
        text = "a non-empty string" if types == ["string"] else text
    if "pattern" in node:
        text += f" matching {node['pattern']}"
    return text


def _allowed(node: dict) -> str:
    node = _deref(node)
    desc = " ".join(str(node.get("description", "")).split()) if isinstance(node, dict) else ""
    text = _describe(node)
    return f"{text} ({desc})" if desc else text


def _dotted(path) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


def schema_error(e) -> InputError:
    """One jsonschema ValidationError as an InputError: the dotted key, the value given
    (shortened) and what the schema allows, in one line (not a dump of the schema)."""
    path = list(e.absolute_path)
    node, value, why = e.schema, e.instance, None
    if e.validator in ("anyOf", "oneOf") and isinstance(e.instance, dict) and e.context:
        # a mapping where a mapping is one of the forms allowed (a study parameter's
        # distribution): what is wrong inside it, not that no form fits
        forms = e.validator_value
        inner = [c for c in e.context
                 if _deref(forms[c.relative_schema_path[0]]).get("type") == "object"]
        if inner:
            return schema_error(min(inner, key=lambda c: [str(p) for p in c.absolute_path]))
    if e.validator == "additionalProperties" and isinstance(e.instance, dict):
        known = list(e.schema.get("properties", {}))
        extra = [k for k in e.instance if k not in known]
        if extra:
            where = _dotted(path) or "the config"
            what = e.schema.get("title") or where
            path.append(extra[0])
            return InputError(f"config {_dotted(path)}", e.instance[extra[0]],
                              f"the keys of {what}: " + ", ".join(map(str, known)),
                              f"not a key of {what}")
    if e.validator == "required" and isinstance(e.instance, dict):
        missing = [k for k in e.validator_value if k not in e.instance]
        if missing:
            path.append(missing[0])
            node = e.schema.get("properties", {}).get(missing[0], {})
            return InputError(f"config {_dotted(path)}", _Shown("nothing"),
                              _allowed(node), "a required key")
    if e.validator == "propertyNames":
        why = "not a dotted scene key"
        value = e.instance
    elif e.validator in ("minProperties", "minItems", "maxItems", "uniqueItems"):
        why = e.message if len(e.message) <= SHOW_CHARS else None
        if why is None:
            why = {"minProperties": "too few keys", "minItems": "too few items",
                   "maxItems": "too many items", "uniqueItems": "an item is repeated"}[
                       e.validator]
    return InputError(f"config {_dotted(path) or '(the whole config)'}", value,
                      _allowed(node), why)


def validate_config(config: dict) -> dict:
    """Validate ``config`` against the schema (filling defaults); raise InputError.

    Returns a new dict; parameters set to ``null`` (dropped by a later config
    file) are removed.  Integer keys refuse floats (``samples: 8.0``).
    """
    cfg = copy.deepcopy(config) if config is not None else {}
    schema = load_schema()
    _fill_defaults(schema, cfg)
    v = _strict_validator()(schema)
    errors = sorted(v.iter_errors(cfg), key=lambda e: [str(p) for p in e.absolute_path])
    if errors:
        raise schema_error(errors[0])
    return normalise(cfg)


def normalise(cfg: dict) -> dict:
    """Drop ``null`` parameters and make bounds and distribution parameters floats (after
    schema validation): ``[low, high]`` stays a list, a distribution a mapping with its
    keys in the order of :data:`DIST_KEYS` (:func:`normal_parameter`)."""
    cfg = copy.deepcopy(cfg)
    st = cfg["study"]
    st["parameters"] = {k: normal_parameter(b) for k, b in st["parameters"].items()
                        if b is not None}
    if not st["parameters"]:
        raise InputError("config study.parameters", {}, "at least one dotted scene key with "
                         "[low, high] bounds", "every parameter was dropped (null)")
    cfg.setdefault("dask", {})
    return cfg


# ------------------------------------------------------------------ parameter distributions

#: a study parameter's distributions (the schema's ``$defs.distribution``, which says
#: which keys each takes) -> SALib's name for it (``SALib.util._nonuniform_scale_samples``,
#: SALib 1.6). A normal is SALib's ``truncnorm``: truncated to [low, high], so that every
#: sample lies in the box whose corners :func:`check_study` checks against the scene.
SALIB_DISTS = {"uniform": "unif", "log_uniform": "logunif", "normal": "truncnorm",
               "triangular": "triang"}
#: the keys of a distribution's mapping, in the order the normalised config keeps them
DIST_KEYS = ("dist", "mean", "sd", "low", "mode", "high")
#: what each distribution is, in words (messages and the report)
DIST_WORDS = {"uniform": "a uniform distribution", "log_uniform": "a log-uniform distribution",
              "normal": "a normal distribution truncated to [low, high]",
              "triangular": "a triangular distribution"}


def normal_parameter(value):
    """A schema-valid parameter value with its numbers as floats: ``[low, high]`` or a
    distribution's mapping (keys in :data:`DIST_KEYS` order)."""
    if isinstance(value, dict):
        return {k: (value[k] if k == "dist" else float(value[k]))
                for k in DIST_KEYS if k in value}
    return [float(value[0]), float(value[1])]


def parameter_box(value) -> list:
    """``[low, high]`` of a normalised parameter value, whatever its distribution: the
    bounds every sample lies within (a normal is truncated to them)."""
    if isinstance(value, dict):
        return [value["low"], value["high"]]
    return [value[0], value[1]]


def parameter_distribution(value) -> dict:
    """A normalised parameter value as a distribution's mapping (``[low, high]`` is
    ``{"dist": "uniform", "low": low, "high": high}``)."""
    if isinstance(value, dict):
        return dict(value)
    return {"dist": "uniform", "low": value[0], "high": value[1]}


def check_distribution(key: str, value) -> None:
    """What the schema cannot say about a parameter's bounds and distribution; InputError
    naming the dotted key (``key``, e.g. ``config study.parameters.material.phi_bed_deg``,
    and its ``.low``/``.mode``/... for one number), the value and what is allowed.

    Every number finite; low < high; a log-uniform's low > 0 (its logarithm is uniform);
    a normal's mean within [low, high] (it is truncated to them: a mean outside would pile
    the samples at one bound); a triangular's low <= mode < high and high >= 0 (SALib
    1.6's ``triang`` takes the peak as a fraction c = (mode - low) / (high - low) of the
    width with 0 <= c < 1, and refuses an upper bound below 0).
    """
    if not isinstance(value, dict):  # [low, high], uniform: today's form and message
        lo, hi = value
        if not lo < hi:
            raise InputError(key, [lo, hi], "[low, high] with low < high")
        return
    d = value["dist"]
    for k, v in value.items():
        if k != "dist" and not math.isfinite(v):
            raise InputError(f"{key}.{k}", v, f"a finite number (the {k} of {DIST_WORDS[d]})")
    lo, hi = value["low"], value["high"]
    if not lo < hi:
        raise InputError(key, value, f"low < high (got low {lo:g}, high {hi:g})")
    if d == "log_uniform" and not lo > 0:
        raise InputError(f"{key}.low", lo, "low > 0 (the logarithm of a log-uniform value is "
                         "uniform, so both bounds must be positive)")
    if d == "normal" and not lo <= value["mean"] <= hi:
        raise InputError(f"{key}.mean", value["mean"],
                         f"a mean within [low, high] = [{lo:g}, {hi:g}] (the normal is "
                         "truncated to them)")
    if d == "triangular":
        if not lo <= value["mode"] < hi:
            raise InputError(f"{key}.mode", value["mode"],
                             f"low <= mode < high = [{lo:g}, {hi:g}) (SALib's triangular "
                             "takes the peak as a fraction of the width in [0, 1))")
        if hi < 0:
            raise InputError(f"{key}.high", hi, "high >= 0 for a triangular distribution "
                             "(SALib 1.6's triangular refuses an upper bound below 0)")


def salib_problem(problem: dict) -> dict:
    """The problem SALib samples: ``problem`` itself where every parameter is uniform
    (SALib scales the unit cube to ``bounds``, as every study before distributions did),
    else a new problem with SALib's ``dists`` and, as SALib parameterises each,
    ``bounds``: ``unif`` and ``logunif`` [low, high], ``truncnorm`` [low, high, mean, sd],
    ``triang`` [low, high, c] with the peak at c = (mode - low) / (high - low).

    The stored problem keeps ``bounds`` = [low, high] for every parameter (the box, as
    ``study.zarr``'s parameter attributes and the noise step read it) and the
    distributions in the config's words (``distributions``), from which this is built."""
    dists = problem.get("distributions")
    if dists is None:
        return problem
    out = {k: v for k, v in problem.items() if k != "distributions"}
    out["dists"] = [SALIB_DISTS[d["dist"]] for d in dists]
    bounds = []
    for d in dists:
        lo, hi = d["low"], d["high"]
        if d["dist"] == "normal":
            bounds.append([lo, hi, d["mean"], d["sd"]])
        elif d["dist"] == "triangular":
            bounds.append([lo, hi, (d["mode"] - lo) / (hi - lo)])
        else:
            bounds.append([lo, hi])
    out["bounds"] = bounds
    return out


def load_config(path=None, overrides=None) -> dict:
    """Read a config file (default ``config/config.yaml``), merge ``overrides``
    (a dict, recursively, except that ``study.parameters`` given in the
    overrides replaces the whole set), validate, check the bounds."""
    p = Path(path) if path else DEFAULT_CONFIG
    cfg = read_yaml(p, "--configfile") or {}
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


def scene_key_spec(key: str):
    """The spec of a dotted scene key in :data:`solver.schema.SCHEMA` (a mapping for a
    section), or None if the scene has no such key."""
    node = SCHEMA
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def scene_file(scene: str) -> Path:
    """The file of a study's ``study.scene`` (a scene name or a YAML file), absolute."""
    try:
        return resolve_scene_path(str(scene)).resolve()
    except InputError as e:
        raise InputError("config study.scene", scene, e.allowed, e.why) from None


def read_yaml(path, key):
    """A YAML file from a user, every failure an InputError naming ``key`` and the file:
    :func:`solver.scene.read_yaml_file` (strict UTF-8, no duplicate keys, limited alias
    expansion, at most 1 MiB)."""
    path = Path(path)
    try:
        return read_yaml_file(path, key)
    except InputError as e:
        if str(e.key).startswith(key):
            raise
        # a key inside the file (e.g. a duplicate): name the config key and the file too
        raise InputError(f"{key} ({path}): {e.key}", e.value, e.allowed, e.why) from None


def read_scene_file(path, key="config study.scene"):
    """A scene file's mapping (see :func:`_read_yaml`); errors name ``key`` and the file."""
    path = Path(path)
    data = read_yaml(path, key)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise InputError(key, str(path), "a YAML mapping of scene keys",
                         f"the file holds a {type(data).__name__}")
    if data.get("name") is None:
        data["name"] = path.stem  # as solver.scene.load_scene names a scene file
    return data


def _resolve(scene, overrides=()):
    """(Scene, its file) of a scene name or file with overrides (validated)."""
    path = scene_file(scene)
    return load_scene(read_scene_file(path), list(overrides)), path


def resolved_scene(cfg: dict):
    """(the study's scene with ``study.scene_overrides`` applied, the scene file)."""
    st = cfg["study"]
    ov = st.get("scene_overrides") or {}
    bad = [k for k in ov if not isinstance(k, str)]
    if bad:
        raise InputError(f"config study.scene_overrides.{bad[0]}", ov[bad[0]],
                         "dotted scene keys such as numerics.cells", "not a dotted scene key")
    try:
        return _resolve(st["scene"], ov.items())
    except InputError as e:
        if str(e.key).startswith("config "):
            raise
        if e.key in ov:
            where = f"config study.scene_overrides.{e.key}"
        elif e.key == "--set" and e.value in ov:  # a malformed dotted key
            where = "config study.scene_overrides"
        else:
            top = str(e.key).split(".")[0].split("[")[0]
            hit = [k for k in ov if str(k).split(".")[0] == top]
            where = (f"config study.scene_overrides.{hit[0]}: {e.key}" if hit
                     else f"config study.scene / scene_overrides: {e.key}")
        why = e.why
        if e.value is None and e.key in (st.get("parameters") or {}):
            # a sampled key that the scene needs (e.g. the diffusivity once consolidation is
            # listed): each sample has its value, but the base scene (the report's base run,
            # the corners' checks) is a scene of its own
            hint = ("it is a study parameter, and the study's base scene needs a value too: "
                    "give one in study.scene_overrides")
            why = f"{why}; {hint}" if why else hint
        raise InputError(where, e.value, e.allowed, why) from None


def scene_sha256(scene_yaml: str) -> str:
    """The hash of a resolved scene (its YAML as the study stores it)."""
    return hashlib.sha256(scene_yaml.encode()).hexdigest()


def scene_identity(cfg: dict) -> dict:
    """``{"file": absolute path of the scene file, "sha256": hash of the resolved scene}``:
    what the ``sample`` rule depends on, so that a study follows its scene."""
    scene, path = resolved_scene(cfg)
    return {"file": str(path), "sha256": scene_sha256(scene.to_yaml())}


def check_samples(N, D: int, second_order: bool) -> None:
    """``study.samples``: an integer power of two with at most MAX_RUNS runs."""
    key = "config study.samples"
    runs_word = "N (2D + 2)" if second_order else "N (D + 2)"
    per = n_runs(1, D, second_order)  # runs per base sample
    n_max = 1 << max(0, (MAX_RUNS // per).bit_length() - 1)
    allowed = (f"an integer power of two from 2 to {n_max:,} (runs = {runs_word} = {per} N "
               f"here, at most {MAX_RUNS:,})")
    if isinstance(N, bool) or not isinstance(N, int):
        raise InputError(key, N, allowed, f"a {type(N).__name__}, not an integer")
    if N < 2 or not _power_of_two(N):
        raise InputError(key, N, allowed,
                         "Sobol sequences keep their balance properties only at powers of two")
    if N * per > MAX_RUNS:
        raise InputError(key, N, allowed, f"that is {N * per:,} runs")


#: the most points the emulator's posterior paths are drawn on jointly (mc_samples (2D + 2)
#: with second order): their covariance matrix is points^2 x 8 bytes, 0.5 GiB at 8192
MAX_PATH_POINTS = 8192


def study_runs(st: dict) -> int:
    """The solver runs of a validated ``study`` section: N (2D + 2) (or N (D + 2)) for
    the Saltelli method, ``emulator.runs`` for the emulator."""
    if st.get("method", "saltelli") == "emulator":
        return int(st["emulator"]["runs"])
    return n_runs(st["samples"], len(st["parameters"]), st["second_order"])


def _power_of_two(n) -> bool:
    return isinstance(n, int) and not isinstance(n, bool) and n >= 1 and not n & (n - 1)


def check_emulator(em: dict, D: int, second_order: bool) -> None:
    """``study.emulator`` beyond the schema (which gives every key its type and range):
    InputError naming the dotted key, the value and what is allowed.

    A Sobol design of a power of two runs (scipy's scrambled Sobol points keep their
    balance only there, and its prefixes of 2^k points are the nested designs of the
    indices against the training size); at least 4 D runs (a Gaussian process with one
    length scale per input needs several points per input to fit them) and two per fold
    (each fold's test set and a training set larger than D); ``mc_samples`` a power of two
    whose pick-freeze design has at most :data:`MAX_PATH_POINTS` points (the paths are
    drawn jointly: a points x points covariance)."""
    runs, design = em["runs"], em.get("design", "sobol")
    if design == "sobol" and not _power_of_two(runs):
        raise InputError("config study.emulator.runs", runs,
                         "a power of two from 8 to 4096 with study.emulator.design sobol (or "
                         "design lhs for any number)",
                         "scrambled Sobol points keep their balance only at powers of two")
    need = max(4 * D, 2 * em.get("folds", 5))
    if runs < need:
        raise InputError("config study.emulator.runs", runs,
                         f"at least {need} runs here (4 per study parameter, D = {D}, and 2 per "
                         f"cross-validation fold, study.emulator.folds = {em.get('folds', 5)})",
                         "too few runs to fit one length scale per input and validate it")
    mc = em.get("mc_samples", 256)
    per = n_runs(1, D, second_order)  # runs per base sample
    if not _power_of_two(mc):
        raise InputError("config study.emulator.mc_samples", mc,
                         "a power of two from 16 to 4096 (the base size of the Saltelli design "
                         "the posterior paths are drawn on)", "Sobol points keep their balance "
                         "only at powers of two")
    if mc * per > MAX_PATH_POINTS:
        top = 1 << ((MAX_PATH_POINTS // per).bit_length() - 1)
        raise InputError("config study.emulator.mc_samples", mc,
                         f"at most {top} here ({per} points per base sample with D = {D}, "
                         f"second order {second_order}: at most {MAX_PATH_POINTS} points)",
                         f"{mc * per:,} points: their joint covariance would take "
                         f"{(mc * per) ** 2 * 8 / 2**30:.1f} GiB")


def check_dask(cfg: dict) -> None:
    """``dask``: the form of ``scheduler_address`` (its reachability is
    :func:`check_scheduler_reachable`, checked before any job)."""
    addr = (cfg.get("dask") or {}).get("scheduler_address")
    if addr is not None:
        parse_scheduler_address(addr)


_HOST = re.compile(r"^(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9]([A-Za-z0-9.-]*[A-Za-z0-9])?)$")
ADDRESS_ALLOWED = ("an address of a running dask scheduler, SCHEME://HOST:PORT with SCHEME one "
                   f"of {', '.join(ADDRESS_SCHEMES)} and PORT 1-65535 (e.g. tcp://head:8786), "
                   "or null for a local cluster")


def parse_scheduler_address(addr):
    """(scheme, host, port) of ``dask.scheduler_address``; InputError if malformed.

    ``HOST:PORT`` without a scheme is TCP, as for dask."""
    key = "config dask.scheduler_address"
    if not isinstance(addr, str):
        raise InputError(key, addr, ADDRESS_ALLOWED)
    text = addr.strip()
    scheme, sep, rest = text.partition("://")
    if not sep:
        scheme, rest = "tcp", text
    if scheme not in ADDRESS_SCHEMES:
        raise InputError(key, addr, ADDRESS_ALLOWED, f"unknown scheme {scheme!r}")
    host, colon, port = rest.rstrip("/").rpartition(":")
    if not colon or not host:
        raise InputError(key, addr, ADDRESS_ALLOWED, "no :PORT")
    if not _HOST.match(host):
        raise InputError(key, addr, ADDRESS_ALLOWED, f"{host!r} is not a host name")
    if not port.isdigit() or not 1 <= int(port) <= 65535:
        raise InputError(key, addr, ADDRESS_ALLOWED,
                         f"port {port!r} is not a number in 1-65535")
    return scheme, host.strip("[]"), int(port)


DASHBOARD_ALLOWED = "null, or HOST:PORT or :PORT (e.g. ':8787'; ':0' picks a free port)"


def check_dashboard(addr) -> None:
    """``dask.dashboard`` is null, or [HOST]:PORT with bokeh installed; else InputError."""
    if addr is None:
        return
    host, sep, port = str(addr).rpartition(":")
    if not sep or not port.isdigit() or not 0 <= int(port) <= 65535 or " " in host:
        raise InputError("config dask.dashboard", addr, DASHBOARD_ALLOWED,
                         "not [HOST]:PORT with PORT 0-65535")
    if importlib.util.find_spec("bokeh") is None:
        raise InputError("config dask.dashboard", addr, DASHBOARD_ALLOWED,
                         "dask's dashboard needs bokeh, which is not installed: "
                         "pip install 'debrisflow[dashboard]', or set dask.dashboard: null")


def check_scheduler_reachable(addr, timeout: float = CONNECT_TIMEOUT) -> None:
    """A dask scheduler answers at ``addr``, or InputError saying why not.

    dask's own connection (``distributed.comm.connect``: it retries for ``timeout`` s, with
    the dask config's TLS settings, as the runner's client connects), then the server's
    ``identity``, which must be a scheduler's.  dask waits for a peer's handshake without a
    limit, so the whole is given ``2 * timeout`` s.  Not ``distributed.Client(addr,
    timeout=1)``: against a port that accepts but never speaks it waited past a minute
    (measured), and this runs while Snakemake reads the workflow, before any job."""
    _, host, _ = parse_scheduler_address(addr)
    try:
        reply = asyncio.run(asyncio.wait_for(_identity(addr.strip(), timeout), 2 * timeout))
    except Exception as e:  # noqa: BLE001  (each said in words by _unreachable)
        raise InputError("config dask.scheduler_address", addr, ADDRESS_ALLOWED,
                         _unreachable(e, host, timeout)) from None
    kind = reply.get("type") if isinstance(reply, dict) else None
    if kind != "Scheduler":
        raise InputError("config dask.scheduler_address", addr, ADDRESS_ALLOWED,
                         f"a dask {kind or 'peer'} answers there, not a scheduler")


async def _identity(addr: str, timeout: float):
    """The ``identity`` the dask server at ``addr`` replies."""
    # distributed takes 3 s to import (measured under load), paid only where a scheduler
    # address is given: the Snakefile imports this module whenever it is read
    from distributed.comm import connect  # noqa: PLC0415
    from distributed.security import Security  # noqa: PLC0415

    comm = await connect(addr, timeout=timeout, **Security().get_connection_args("client"))
    try:
        await comm.write({"op": "identity", "reply": True})
        return await comm.read()
    finally:
        comm.abort()


def _unreachable(e: Exception, host: str, timeout: float) -> str:
    """Why dask could not talk to a scheduler, in words (dask's error and its causes)."""
    chain = [e]
    while (chain[-1].__cause__ or chain[-1].__context__) is not None and len(chain) < 16:
        chain.append(chain[-1].__cause__ or chain[-1].__context__)

    # loaded by _identity, whose error this is
    from distributed.comm.core import CommClosedError  # noqa: PLC0415

    def has(*types):
        return any(isinstance(x, types) for x in chain)

    if isinstance(e, OSError) and str(e).startswith("Timed out trying to connect"):
        why = f"no dask scheduler answered within {timeout:g} s"
        if has(ConnectionRefusedError):
            return f"{why}: nothing listens there, connection refused"
        if has(ConnectionResetError, BrokenPipeError, CommClosedError):
            # dask retried, and every connection was closed at once: a peer, but not dask
            return ("something listens there, but closed the connection without a dask "
                    "handshake")
        if has(socket.gaierror):
            return f"{why}: the host {host!r} is not known"
        return why
    if has(ConnectionResetError, BrokenPipeError):
        return "something listens there, but closed the connection without a dask handshake"
    if isinstance(e, TimeoutError):
        return f"something listens there, but sent no dask handshake within {2 * timeout:g} s"
    if isinstance(e, TypeError) and "ssl" in str(e).lower():
        return ("a tls:// scheduler needs dask's TLS settings (distributed.comm.tls in the "
                "dask config), which are not set")
    return "something listens there, but it is not a dask scheduler (it sent no dask message)"


def _check_scene_for_study(scene, cfg: dict) -> None:
    """The resolved scene has what the study measures: gauges, and hydrographs that fit."""
    st = cfg["study"]
    ov = st.get("scene_overrides") or {}
    gauges = scene.gauges
    where = ("config study.scene_overrides.gauges" if "gauges" in ov
             else f"config study.scene ({st['scene']}) gauges")
    if len(gauges) == 0:
        raise InputError(where, list(gauges),
                         "at least one gauge position (m downslope of the gate)",
                         "the study's outputs (" + ", ".join(st["outputs"])
                         + ") are measured at the gauges")
    runs = study_runs(st)
    nh = scene.spec.hydrograph_samples
    need = runs * len(gauges) * nh * 4
    if need > MAX_HYDROGRAPH_BYTES:
        raise InputError(
            "config study.emulator.runs" if st.get("method") == "emulator"
            else "config study.samples",
            st["emulator"]["runs"] if st.get("method") == "emulator" else st["samples"],
            f"a study whose hydrographs (runs x gauges x hydrograph points x 4 bytes) take "
            f"at most {MAX_HYDROGRAPH_BYTES / 2**30:g} GiB",
            f"{runs:,} runs x {len(gauges)} gauges x {nh} points = {need / 2**30:.1f} GiB; "
            "fewer samples, a larger output.hydrograph_dt or a shorter numerics.t_end")


def check_own_name(configfiles: dict, name: str):
    """A ``--configfile`` that changes the study must name it.

    ``configfiles``: each ``--configfile`` path -> its parsed mapping, in the
    order given; ``name``: the merged study name.  Without a ``study.name`` of its
    own, a file that sets any other ``study`` key would inherit the default's
    name and its results would replace the default study's in
    ``results/<name>/``: refused, before anything runs.  A file that changes
    only ``dask`` settings runs the same study and needs no name.
    """
    named = any(isinstance(c, dict) and isinstance(c.get("study"), dict)
                and "name" in c["study"] for c in configfiles.values())
    if named:
        return
    for path, c in configfiles.items():
        st = c.get("study") if isinstance(c, dict) else None
        keys = sorted(k for k in st if k != "name") if isinstance(st, dict) else []
        if keys:
            raise InputError("study.name", "not given",
                             f"a name of its own in --configfile {path}, which changes "
                             + ", ".join(f"study.{k}" for k in keys),
                             f"without one its results would replace results/{name}/")


def check_study(cfg: dict):
    """Check the study's settings and its parameter bounds against the scene's rules;
    raise InputError.  Returns the study's base scene.

    Nothing is run: every check is a scene load (validation only).
    """
    st = cfg["study"]
    if st.get("method", "saltelli") == "emulator":
        check_emulator(st.get("emulator") or {}, len(st["parameters"]),
                       st.get("second_order", True))
    else:
        check_samples(st["samples"], len(st["parameters"]), st.get("second_order", True))
    check_dask(cfg)
    scene = resolved_scene(cfg)[0]
    _check_scene_for_study(scene, cfg)
    data = scene.to_dict()
    given = st["parameters"]
    for key, value in given.items():
        where = f"config study.parameters.{key}"
        spec = scene_key_spec(key)
        if spec is None or isinstance(spec, dict):
            raise InputError(where, value, "a dotted scene key naming a number, e.g. "
                             "material.phi_bed_deg", "not a scene key")
        if not isinstance(spec, Num) or spec.integer:
            raise InputError(where, value, "a real-valued scene key (a number, not an "
                             "integer, a list or a choice)", "cannot be sampled continuously")
        check_distribution(where, value)
    # the box of every distribution: what the scene's rules are checked against
    params = {k: parameter_box(v) for k, v in given.items()}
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
        ov = [(k, params[k][c]) for k, c in zip(names, corner, strict=True)]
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
    return scene


def _check_friction_ranges(scene, params):
    """phi_bed's range must lie below phi_int's wherever a sample computes earth pressure
    (:func:`solver.effects.earth_pressure_on` with the lowest head or body lambda any
    sample can have; :func:`solver.effects.check_friction_angles`)."""
    pp = scene.pore_pressure
    lam_min = min(min(params.get(f"pore_pressure.{k}", [getattr(pp, k)] * 2))
                  for k in ("head", "body"))
    if fx.earth_pressure_on(scene.spec.effects, lam_min):
        fx.check_friction_angles(
            params.get("material.phi_bed_deg", [scene.material.phi_bed_deg] * 2),
            params.get("material.phi_int_deg", [scene.material.phi_int_deg] * 2),
            key="config study.parameters.material.phi_bed_deg")


def problem(cfg: dict) -> dict:
    """The SALib problem: names (dotted scene keys) and bounds, in config order.

    ``bounds`` is every parameter's [low, high]; where any parameter is not uniform,
    ``distributions`` holds each one's mapping (:func:`parameter_distribution`, uniform
    ones included) and :func:`salib_problem` turns it into SALib's ``dists``.  A study
    of uniform parameters only, in either form, has today's problem exactly (no
    ``distributions``): the same samples, the same fingerprint."""
    params = cfg["study"]["parameters"]
    out = {"num_vars": len(params), "names": list(params),
           "bounds": [list(map(float, parameter_box(b))) for b in params.values()]}
    dists = [parameter_distribution(b) for b in params.values()]
    if any(d["dist"] != "uniform" for d in dists):
        out["distributions"] = dists
    return out


def n_runs(N: int, D: int, second_order: bool) -> int:
    """Rows of the Saltelli matrix: N (2D + 2) with second order, N (D + 2) without."""
    return N * (2 * D + 2) if second_order else N * (D + 2)


def _flat(d, prefix=""):
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            out.update(_flat(v, key + "."))
        else:
            out[key] = v
    return out


def scene_file_drift(stored_scene_yaml: str, scene, overrides=None) -> str | None:
    """One line saying how the scene file now differs from a study's stored scene, or None.

    ``stored_scene_yaml`` is the resolved scene a study stored (``study.zarr``'s ``scene``
    attribute, study.json's ``scene_yaml``); ``scene`` the scene name or file it came
    from (study.json's ``scene_file``, else ``scene``); ``overrides`` the study's
    ``scene_overrides`` (a dict), applied to the file as the study did.  The file's
    scene is resolved the same way (defaults filled in) and compared key by key, so a
    comment or a default written out does not count as a difference.
    """
    try:
        now, path = _resolve(scene, (overrides or {}).items())
    except InputError as e:
        return (f"the scene file {scene} no longer makes a valid scene ({e}); the rerun "
                "uses the study's stored scene")
    old = yaml.safe_load(stored_scene_yaml) or {}
    new = yaml.safe_load(now.to_yaml()) or {}
    a, b = _flat(old), _flat(new)
    unset = _Shown("(unset)")

    def show(d, k):
        return shown(d[k]) if k in d else unset

    diffs = [f"{k} {show(a, k)!r} -> {show(b, k)!r}"
             for k in list(a) + [k for k in b if k not in a]
             if k not in a or k not in b or a[k] != b[k]]
    if not diffs:
        return None
    more = f" and {len(diffs) - 5} more" if len(diffs) > 5 else ""
    return (f"the scene file {path} now differs from the study's stored scene: "
            + "; ".join(diffs[:5]) + more + " (the rerun uses the stored scene)")


def study_scene_drift(spec: dict, stored_scene_yaml: str | None = None) -> str | None:
    """:func:`scene_file_drift` for a study's spec (its ``study.json``)."""
    scene = spec.get("scene_file") or spec.get("scene")
    if not scene or spec.get("model", "debrisflow") != "debrisflow":
        return None
    return scene_file_drift(stored_scene_yaml if stored_scene_yaml is not None
                            else spec["scene_yaml"], scene, spec.get("scene_overrides"))
