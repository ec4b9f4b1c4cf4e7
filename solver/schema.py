"""The scene schema: the one source of truth for scene keys, types, ranges, units.

Every key a scene may hold is declared here with its type, its allowed range,
its default (``REQUIRED`` where there is none) and its units.  :func:`validate`
checks a parsed scene against it once, before anything is computed, and
raises :class:`~solver.errors.InputError` naming the key, the value and what is
allowed.  Unknown keys are errors, not ignored.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

from solver.errors import InputError
from solver.kernels.options import DEFAULT_SCHEME, EFFECTS, FRAMES, SCHEMES

REQUIRED = object()


@dataclass(frozen=True)
class Num:
    """A real number in [lo, hi] (or open at an end)."""

    default: Any
    units: str
    doc: str
    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False
    integer: bool = False

    def allowed(self) -> str:
        kind = "an integer" if self.integer else "a number"
        lo = "(" if self.lo_open else "["
        hi = ")" if self.hi_open else "]"
        u = f" {self.units}" if self.units not in ("", "-") else ""
        return f"{kind} in {lo}{self.lo:g}, {self.hi:g}{hi}{u}"

    def check(self, key, value):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(key, value, self.allowed())
        try:
            v = float(value)
        except OverflowError:  # an int beyond the floats
            raise InputError(key, value, self.allowed(), "not a finite number") from None
        if self.integer and not isinstance(value, int) and not v.is_integer():
            raise InputError(key, value, self.allowed())
        if not math.isfinite(v):
            raise InputError(key, value, self.allowed(), "not a finite number")
        bad_lo = v <= self.lo if self.lo_open else v < self.lo
        bad_hi = v >= self.hi if self.hi_open else v > self.hi
        if bad_lo or bad_hi:
            raise InputError(key, value, self.allowed())
        return int(v) if self.integer else v


@dataclass(frozen=True)
class Choice:
    default: Any
    options: tuple
    doc: str
    units: str = "-"

    def allowed(self):
        return "one of " + ", ".join(repr(o) for o in self.options)

    def check(self, key, value):
        if value not in self.options:
            raise InputError(key, value, self.allowed())
        return value


@dataclass(frozen=True)
class Text:
    default: Any
    doc: str
    units: str = "-"
    max_len: int = 1000

    def allowed(self):
        return f"a string of at most {self.max_len} characters"

    def check(self, key, value):
        if not isinstance(value, str) or len(value) > self.max_len:
            raise InputError(key, value, self.allowed())
        return value


#: a scene name is one plain path component: results go to results/accuracy-cli/<name>/
PLAIN_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+-]{0,99}")
PLAIN_NAME_ALLOWED = ("a plain name: 1-100 of the letters A-Z a-z, digits, '_', '-', '+', '.', "
                      "not starting with '.', '-' or '+' (no '/', no '..')")


def check_plain_name(key, value):
    """``value`` if it is a plain name (:data:`PLAIN_NAME`), else :class:`InputError`."""
    if not isinstance(value, str) or not PLAIN_NAME.fullmatch(value):
        raise InputError(key, value, PLAIN_NAME_ALLOWED)
    return value


@dataclass(frozen=True)
class Name:
    default: Any
    doc: str
    units: str = "-"

    def allowed(self):
        return PLAIN_NAME_ALLOWED

    def check(self, key, value):
        return check_plain_name(key, value)


@dataclass(frozen=True)
class Flag:
    default: Any
    doc: str
    units: str = "-"

    def allowed(self):
        return "true or false"

    def check(self, key, value):
        if not isinstance(value, bool):
            raise InputError(key, value, self.allowed())
        return value


@dataclass(frozen=True)
class NumList:
    default: Any
    item: Num
    doc: str
    min_len: int = 0

    @property
    def units(self):
        return self.item.units

    def allowed(self):
        return f"a list of at least {self.min_len} values, each {self.item.allowed()}"

    def check(self, key, value):
        if not isinstance(value, (list, tuple)) or len(value) < self.min_len:
            raise InputError(key, value, self.allowed())
        return [self.item.check(f"{key}[{i}]", v) for i, v in enumerate(value)]


ANGLE_BED = dict(lo=0.0, hi=90.0, hi_open=True)

# Physical ranges.  The model is 1-D and depth-averaged; these bounds are what
# it can mean from a laboratory flume to a valley, with a wide margin on both
# sides, and they keep every derived quantity (the release's length and
# height, cell sizes, wave speeds) finite and resolvable in double precision.
# A value outside them is an input error (exit 2), not a run that ends in a
# traceback or in NaN.
#: lengths along the bed (m): 1 mm (a bench-top chute) to 1000 km, beyond the
#: longest lahar runouts (~300 km)
LENGTH = dict(lo=1.0e-3, hi=1.0e6)
#: the release (and the bed from the back of the release to its end) may not
#: be longer than this (m): see LENGTH; the release's height H = eps L may not
#: exceed MAX_RELEASE_HEIGHT (m), 10 km (higher than any mountain's relief)
MAX_DOMAIN_LENGTH = 1.0e6
MAX_RELEASE_HEIGHT = 1.0e4

SEGMENT = {
    "length": Num(None, "m", "length of a straight segment", **LENGTH),
    "bend_radius": Num(None, "m", "radius of a circular bend to slope_deg", **LENGTH),
    "slope_deg": Num(REQUIRED, "deg", "slope of the segment (at the end of a bend)",
                     lo=-45.0, hi=80.0),
}

SCHEMA = {
    "name": Name(None, "scene name (a plain name); defaults to the file name"),
    "description": Text("", "one line"),
    "effects": None,  # "auto" or a list of effect names: checked in validate()
    "bed": {
        "slope_deg": Num(REQUIRED, "deg", "slope under the release and of the first segment",
                         lo=-45.0, hi=80.0),
        "segments": None,  # list of SEGMENT dicts: checked in validate()
        "length": Num(None, "m", "bed length downslope of the gate when there are no segments",
                      **LENGTH),
    },
    "material": {
        "phi_bed_deg": Num(REQUIRED, "deg", "bed friction angle", **ANGLE_BED),
        "phi_int_deg": Num(REQUIRED, "deg", "internal friction angle", lo=0.0, hi=90.0,
                           lo_open=True, hi_open=True),
        # from dry snow (~100) to far denser than any rock (~3000)
        "density": Num(2000.0, "kg/m3", "bulk density", lo=100.0, hi=1.0e4),
        # water 1e-3; muddy pore fluid 0.1-1; 1e4 Pa s: a stiff clay paste
        "fluid_viscosity": Num(0.001, "Pa s", "pore-fluid viscosity", lo=0.0, hi=1.0e4),
        "fluid_fraction": Num(0.3, "-", "volume fraction of pore fluid v_f", lo=0.0, hi=1.0),
        # m = 1 in the paper; m -> large is plug flow
        "profile_m": Num(1.0, "-", "velocity-profile shape m (the drag is v_f (m + 2) mu v / h^2)",
                         lo=0.0, hi=100.0),
        # from Ceres (0.28) to 10 g
        "gravity": Num(9.81, "m/s2", "gravitational acceleration", lo=0.1, hi=100.0),
    },
    "pore_pressure": {
        "frame": Choice("flow", FRAMES,
                        "flow: laid over the flow's current extent; material: carried by the mass"),
        "head": Num(0.0, "-", "lambda in the leading head_fraction", lo=0.0, hi=1.0),
        "body": Num(0.0, "-", "lambda behind the ramp", lo=0.0, hi=1.0),
        "head_fraction": Num(0.05, "-", "fraction of the flow length at the head value",
                             lo=0.0, hi=1.0),
        "ramp_fraction": Num(0.35, "-", "fraction over which lambda ramps to the body value",
                             lo=0.0, hi=1.0),
    },
    "release": {
        "shape": Choice("wedge", ("wedge", "rectangle", "parabola"), "shape of the static mass"),
        # 1 mm3 (a droplet of slurry on a bench) to 100 km3, beyond the largest known
        # volcanic debris avalanches (Mount Shasta, ~26 km3)
        "volume": Num(REQUIRED, "m3", "released volume", lo=1.0e-9, hi=1.0e11),
        # a 1 mm laboratory channel to a 10 km wide valley floor
        "width": Num(REQUIRED, "m", "channel width", lo=1.0e-3, hi=1.0e4),
        # with volume and width these fix the release's length and height, which
        # are checked too (MAX_DOMAIN_LENGTH, MAX_RELEASE_HEIGHT, numerics.h_dry)
        "aspect_ratio": Num(REQUIRED, "-", "epsilon = H / L of the release", lo=1.0e-9, hi=10.0),
        # the fastest rock avalanches reach about 100 m/s
        "velocity": Num(0.0, "m/s", "initial velocity of the release (0: released from rest)",
                        lo=-100.0, hi=100.0),
    },
    "gauges": NumList([], Num(None, "m", "gauge position"), "gauges, m downslope of the gate"),
    "numerics": {
        "scheme": Choice(DEFAULT_SCHEME, tuple(SCHEMES), "finite-volume scheme"),
        "cells": Num(600, "-", "grid cells over the whole bed", lo=10, hi=2_000_000,
                     integer=True),
        "cfl": Num(0.45, "-", "Courant number", lo=0.0, hi=1.0, lo_open=True),
        # 1e6 s (11.6 days): any surge is long at rest; the memory the run's
        # arrays need is checked too (solver.simulate.check_memory)
        "t_end": Num(REQUIRED, "s", "simulated time", lo=0.0, lo_open=True, hi=1.0e6),
        "h_dry": Num(1.0e-9, "m", "depth at or below which a cell is dry", lo=0.0, lo_open=True,
                     hi=1.0e-3),
        "early_stop": Flag(True, "end the run once every cell is at rest for good"),
    },
    "output": {
        "times": NumList([], Num(None, "s", "snapshot time", lo=0.0), "snapshot times, s"),
        "depth_threshold": Num(0.01, "m", "depth whose first crossing at a gauge is the arrival",
                               lo=0.0, lo_open=True, hi=1.0e3),
        # 1 us (far below any time step; samples are interpolated) to 1e6 s; the
        # number of samples, t_end / hydrograph_dt per gauge, is checked with the memory
        "hydrograph_dt": Num(0.05, "s", "sampling interval of the stored hydrographs",
                             lo=1.0e-6, hi=1.0e6),
    },
}


def _walk(schema, data, prefix, out):
    if not isinstance(data, dict):
        raise InputError(prefix.rstrip(".") or "scene", data, "a mapping of keys")
    for key in data:
        if key not in schema:
            allowed = ", ".join(sorted(schema))
            raise InputError(f"{prefix}{key}", data[key], f"a known key under "
                             f"'{prefix.rstrip('.') or 'the scene'}': {allowed}",
                             "unknown key")
    for key, spec in schema.items():
        full = f"{prefix}{key}"
        if spec is None:
            if key in data:
                out[key] = data[key]
            continue
        if isinstance(spec, dict):
            sub = {}
            _walk(spec, data.get(key, {}) if data.get(key) is not None else {}, full + ".", sub)
            out[key] = sub
            continue
        if key in data and data[key] is not None:
            out[key] = spec.check(full, data[key])
        elif spec.default is REQUIRED:
            raise InputError(full, data.get(key), spec.allowed(), "required")
        else:
            out[key] = spec.default


def _segments(raw, key="bed.segments"):
    if raw is None:
        return []
    if not isinstance(raw, list):
        raise InputError(key, raw, "a list of {length, slope_deg} or {bend_radius, slope_deg}")
    out = []
    for i, seg in enumerate(raw):
        k = f"{key}[{i}]"
        if not isinstance(seg, dict):
            raise InputError(k, seg, "a mapping {length, slope_deg} or {bend_radius, slope_deg}")
        s = {}
        _walk(SEGMENT, seg, k + ".", s)
        if (s["length"] is None) == (s["bend_radius"] is None):
            raise InputError(k, seg, "exactly one of 'length' or 'bend_radius'")
        out.append(s)
    return out


def validate(data: dict) -> dict:
    """Check a parsed scene against :data:`SCHEMA`; return it with defaults filled in.

    Raises
    ------
    InputError
        On any unknown key, wrong type, non-finite or out-of-range value, or
        inconsistent combination, naming the key, the value and what is allowed.
    """
    out: dict = {}
    _walk(SCHEMA, data, "", out)
    out["bed"]["segments"] = _segments(out["bed"].get("segments"))
    eff = out.get("effects", "auto")
    if eff is None:
        eff = "auto"
    if eff != "auto":
        if not isinstance(eff, list) or not all(isinstance(e, str) for e in eff):
            raise InputError("effects", eff, f"'auto' or a list of names from {list(EFFECTS)}")
        for e in eff:
            if e not in EFFECTS:
                raise InputError("effects", e, f"'auto' or names from {list(EFFECTS)}",
                                 "unknown effect")
        eff = [e for e in EFFECTS if e in eff]
    out["effects"] = eff
    bed = out["bed"]
    if not bed["segments"] and bed["length"] is None:
        raise InputError("bed.length", None, "a length in m (0, inf) when bed.segments is empty",
                         "the bed needs an end")
    if bed["segments"] and bed["length"] is not None:
        raise InputError("bed.length", bed["length"], "no bed.length when bed.segments is given",
                         "the segments already fix the length")
    pp = out["pore_pressure"]
    if pp["head_fraction"] + pp["ramp_fraction"] > 1.0:
        raise InputError("pore_pressure.ramp_fraction", pp["ramp_fraction"],
                         f"at most 1 - head_fraction = {1 - pp['head_fraction']:g}",
                         "head and ramp together cannot exceed the flow length")
    num = out["numerics"]
    for i, t in enumerate(out["output"]["times"]):
        if t > num["t_end"]:
            raise InputError(f"output.times[{i}]", t, f"a time in [0, {num['t_end']:g}] s "
                             "(numerics.t_end)")
    return out


def check_friction_angles(material: dict, earth_on: bool):
    """Eq. (1c) is undefined when phi_bed > phi_int: an error when k is needed."""
    if earth_on and material["phi_bed_deg"] > material["phi_int_deg"]:
        raise InputError(
            "material.phi_bed_deg", material["phi_bed_deg"],
            f"at most material.phi_int_deg = {material['phi_int_deg']:g} deg",
            "eq. (1c) for k_a/k_p has no real value when phi_bed > phi_int; "
            "turn earth_pressure off to run without it")
