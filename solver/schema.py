"""The scene schema: the one source of truth for scene keys, types, ranges, units.

Every key a scene may hold is declared here with its type, its allowed range,
its default (``REQUIRED`` where there is none) and its units.  :func:`validate`
checks a parsed scene against it once, before anything is computed, and
raises :class:`~solver.errors.InputError` naming the key, the value and what is
allowed.  Unknown keys are errors, not ignored.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field, fields
from typing import Any

from solver.earth import earth_pressure_coefficients
from solver.errors import InputError
from solver.kernels.options import ALL_SCHEMES, DEFAULT_SCHEME, EFFECTS, FRAMES, LAGRANGIAN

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

#: the hydraulic diffusivity D = k / (mu C) a scene may give (m2/s): above 0 (D = 0 is
#: no drainage: leave consolidation off), at most 1e4, beyond clean gravel (k ~ 1e-8 m2,
#: C ~ 1e-8 1/Pa, water: D ~ 1e3); Iverson (1997, eq. 2) puts debris at k 1e-14 to
#: 1e-9 m2 and C 1e-5 to 1e-4 1/Pa, D 1e-7 to 1e-1 m2/s with water
MAX_DIFFUSIVITY = 1.0e4
#: the pore fluid's density (kg/m3): from light oils (~700) to the densest muddy slurries
#: (~2000) with a margin; at most the bulk density where consolidation needs it
FLUID_DENSITY = dict(lo=500.0, hi=3000.0)


def key(spec):
    """A scene key: a dataclass field whose metadata holds its spec (type, range, units,
    default)."""
    return field(metadata={"spec": spec})


def section(cls):
    """A scene section: a field holding another of the dataclasses below."""
    return field(metadata={"section": cls})


# The scene, typed and frozen.  These dataclasses are the schema: each field's spec
# says what a scene may hold there; :data:`SCHEMA` is read off them, :func:`validate`
# checks a parsed scene against it and :func:`typed` builds the frozen scene that
# every consumer reads by attribute.  Quantities that follow from one section are
# its properties, written once here.

@dataclass(frozen=True)
class Segment:
    """One piece of the bed downslope of the gate: straight, or a circular bend."""

    length: float | None = key(Num(None, "m", "length of a straight segment", **LENGTH))
    bend_radius: float | None = key(Num(None, "m", "radius of a circular bend to slope_deg",
                                        **LENGTH))
    slope_deg: float = key(Num(REQUIRED, "deg", "slope of the segment (at the end of a bend)",
                               lo=-45.0, hi=80.0))


@dataclass(frozen=True)
class Bed:
    """The bed: its slope under the release, then segments, or a straight length."""

    slope_deg: float = key(Num(REQUIRED, "deg", "slope under the release and of the first "
                               "segment", lo=-45.0, hi=80.0))
    segments: tuple = key(None)  # of Segment; checked in validate()
    length: float | None = key(Num(None, "m", "bed length downslope of the gate when there "
                                   "are no segments", **LENGTH))

    @property
    def profile(self) -> list:
        """[(x_start, x_end, theta_start, theta_end)] (m, rad) downslope of the gate.

        Straight segments have theta_start == theta_end; bends vary linearly.
        """
        out = []
        x = 0.0
        th = math.radians(self.slope_deg)
        for seg in self.segments:
            th1 = math.radians(seg.slope_deg)
            if seg.length is not None:
                L = seg.length
                out.append((x, x + L, th1, th1))
            else:
                L = seg.bend_radius * abs(th1 - th)
                if L > 0:
                    out.append((x, x + L, th, th1))
            x += L
            th = th1
        return out

    @property
    def end(self) -> float:
        """The bed's end, m downslope of the gate."""
        prof = self.profile
        return prof[-1][1] if prof else self.length

    @property
    def has_bend(self) -> bool:
        return any(t0 != t1 for _, _, t0, t1 in self.profile)


@dataclass(frozen=True)
class Material:
    """The debris and its pore fluid (Iverson 1997, Table 1)."""

    phi_bed_deg: float = key(Num(REQUIRED, "deg", "bed friction angle", **ANGLE_BED))
    phi_int_deg: float = key(Num(REQUIRED, "deg", "internal friction angle", lo=0.0, hi=90.0,
                                 lo_open=True, hi_open=True))
    # from dry snow (~100) to far denser than any rock (~3000)
    density: float = key(Num(2000.0, "kg/m3", "bulk density", lo=100.0, hi=1.0e4))
    # water 1e-3; muddy pore fluid 0.1-1; 1e4 Pa s: a stiff clay paste
    fluid_viscosity: float = key(Num(0.001, "Pa s", "pore-fluid viscosity", lo=0.0, hi=1.0e4))
    fluid_fraction: float = key(Num(0.3, "-", "volume fraction of pore fluid v_f",
                                    lo=0.0, hi=1.0))
    # m = 1 in the paper; m -> large is plug flow
    profile_m: float = key(Num(1.0, "-", "velocity-profile shape m (the drag is "
                               "v_f (m + 2) mu v / h^2)", lo=0.0, hi=100.0))
    # from Ceres (0.28) to 10 g
    gravity: float = key(Num(9.81, "m/s2", "gravitational acceleration", lo=0.1, hi=100.0))
    # consolidation (effect "consolidation"): measured material properties, no default
    # for D (a scene without it runs the seed's model, lam fixed in the material)
    hydraulic_diffusivity: float | None = key(Num(
        None, "m2/s", "hydraulic diffusivity D = k / (mu C) of the debris (k permeability, "
        "mu pore-fluid viscosity, C compressibility); consolidation only",
        lo=0.0, lo_open=True, hi=MAX_DIFFUSIVITY))
    fluid_density: float = key(Num(1000.0, "kg/m3", "pore-fluid density rho_f (hydrostatic "
                                   "lam = rho_f / density); consolidation only",
                                   **FLUID_DENSITY))

    @property
    def tan_phi_bed(self) -> float:
        """tan(phi_bed) (-)."""
        return math.tan(math.radians(self.phi_bed_deg))

    @property
    def earth_pressure_k(self) -> tuple:
        """(k_a, k_p), the active and passive coefficients of eq. (1c) (:mod:`solver.earth`)."""
        return earth_pressure_coefficients(self.phi_int_deg, self.phi_bed_deg)

    @property
    def consolidation_rate(self) -> float:
        """(pi^2 / 4) D (m2/s): the excess pore pressure of a layer h deep drained at its
        surface decays at this over h^2 (Terzaghi's slowest mode; 0 without D)."""
        D = self.hydraulic_diffusivity
        return 0.25 * math.pi * math.pi * D if D is not None else 0.0

    @property
    def lam_hydrostatic(self) -> float:
        """lam of hydrostatic pore pressure, rho_f / rho (-): p_bed = rho_f g h cos th over
        the total normal stress rho g h cos th (Iverson 1997; Iverson & Denlinger 2001)."""
        return self.fluid_density / self.density

    @property
    def viscous_coefficient(self) -> float:
        """v_f (m + 2) mu / rho (m2/s): the drag is this times v / h^2 (Iverson 1997, eq. 1b)."""
        return self.fluid_fraction * (self.profile_m + 2.0) * self.fluid_viscosity / self.density


@dataclass(frozen=True)
class PorePressure:
    """The basal pore-pressure ratio lam = p_bed / (rho g h cos th): its profile and frame."""

    frame: str = key(Choice("flow", FRAMES, "flow: laid over the flow's current extent; "
                            "material: carried by the mass"))
    head: float = key(Num(0.0, "-", "lambda in the leading head_fraction", lo=0.0, hi=1.0))
    body: float = key(Num(0.0, "-", "lambda behind the ramp", lo=0.0, hi=1.0))
    head_fraction: float = key(Num(0.05, "-", "fraction of the flow length at the head value",
                                   lo=0.0, hi=1.0))
    ramp_fraction: float = key(Num(0.35, "-", "fraction over which lambda ramps to the body "
                                   "value", lo=0.0, hi=1.0))

    @property
    def lam_min(self) -> float:
        return min(self.head, self.body)

    @property
    def lam_max(self) -> float:
        return max(self.head, self.body)


@dataclass(frozen=True)
class Gate:
    """The headgate at x = 0 (``release.gate``), opening linearly from ``start`` over ``duration``.

    Its opening fraction f(t) = clip((t - start) / duration, 0, 1) (a jump from 0 to 1 at
    ``start`` for a duration of 0) scales the flow through the face at x = 0; the rest,
    1 - f, is a wall (solver.kernels.stepper, "The gate").
    """

    # the range of numerics.t_end: a gate that opens after the run's end holds the release
    start: float = key(Num(REQUIRED, "s", "time after release at which the gate starts to open",
                           lo=0.0, hi=1.0e6))
    duration: float = key(Num(REQUIRED, "s", "time the gate takes to open fully (0: at once)",
                              lo=0.0, hi=1.0e6))


#: what ``release.gate`` may be
GATE_ALLOWED = "null (no gate: the release is free at t = 0) or a mapping {start: s, duration: s}"


#: the release shape's area over its bounding rectangle's (L H)
SHAPE_FACTOR = {"rectangle": 1.0, "wedge": 0.5, "parabola": 2.0 / 3.0}


@dataclass(frozen=True)
class Release:
    """The static mass behind the gate at t = 0."""

    shape: str = key(Choice("wedge", tuple(SHAPE_FACTOR), "shape of the static mass"))
    # 1 mm3 (a droplet of slurry on a bench) to 100 km3, beyond the largest known
    # volcanic debris avalanches (Mount Shasta, ~26 km3)
    volume: float = key(Num(REQUIRED, "m3", "released volume", lo=1.0e-9, hi=1.0e11))
    # a 1 mm laboratory channel to a 10 km wide valley floor
    width: float = key(Num(REQUIRED, "m", "channel width", lo=1.0e-3, hi=1.0e4))
    # with volume and width these fix the release's length and height, which
    # are checked too (MAX_DOMAIN_LENGTH, MAX_RELEASE_HEIGHT, numerics.h_dry)
    aspect_ratio: float = key(Num(REQUIRED, "-", "epsilon = H / L of the release",
                                  lo=1.0e-9, hi=10.0))
    # the fastest rock avalanches reach about 100 m/s
    velocity: float = key(Num(0.0, "m/s", "initial velocity of the release (0: released from "
                              "rest)", lo=-100.0, hi=100.0))
    # null (the seed's instantaneous release) or a Gate; checked in validate()
    gate: Gate | None = key(None)

    def size(self, aspect_ratio: float | None = None) -> tuple:
        """(length L, height H) in m from the volume, width and eps = H / L.

        ``aspect_ratio`` replaces the release's own eps (the grid is laid for
        reference ratios, SceneSpec.grid_layout).
        """
        eps = self.aspect_ratio if aspect_ratio is None else aspect_ratio
        L = math.sqrt(self.volume / self.width / (SHAPE_FACTOR[self.shape] * eps))
        return L, eps * L


@dataclass(frozen=True)
class Numerics:
    """How the equations are solved."""

    scheme: str = key(Choice(DEFAULT_SCHEME, ALL_SCHEMES, "scheme: a finite-volume one, or "
                             "lagrangian (Savage and Hutter's moving elements)"))
    cells: int = key(Num(600, "-", "grid cells over the whole bed", lo=10, hi=2_000_000,
                         integer=True))
    cfl: float = key(Num(0.45, "-", "Courant number", lo=0.0, hi=1.0, lo_open=True))
    # 1e6 s (11.6 days): any surge is long at rest; the memory the run's
    # arrays need is checked too (solver.memory.check_memory)
    t_end: float = key(Num(REQUIRED, "s", "simulated time", lo=0.0, lo_open=True, hi=1.0e6))
    h_dry: float = key(Num(1.0e-9, "m", "depth at or below which a cell is dry", lo=0.0,
                           lo_open=True, hi=1.0e-3))
    early_stop: bool = key(Flag(True, "end the run once every cell is at rest for good"))
    # the Lagrangian scheme's elements over the release (its output goes onto the grid of
    # numerics.cells cells) and its artificial viscosity nu_a, in units of L sqrt(g L)
    # with L the release's length (Tai et al. 2001: 0.01-0.03)
    elements: int = key(Num(200, "-", "lagrangian: elements of fixed mass over the release",
                            lo=4, hi=1_000_000, integer=True))
    # 0 by default: the shock viscosity (solver.kernels.lagrangian) keeps it stable, and a
    # fixed nu_a converges to a viscous flow, not the model (the dam break: 12-14 % L1
    # error at 0.02, measured); kept for the literature's sweep
    artificial_viscosity: float = key(Num(0.0, "-", "lagrangian: artificial viscosity nu_a "
                                          "/ (L sqrt(g L)), L the release length",
                                          lo=0.0, hi=1.0))


@dataclass(frozen=True)
class Output:
    """What a run writes out besides its summary."""

    times: tuple = key(NumList([], Num(None, "s", "snapshot time", lo=0.0), "snapshot times, s"))
    depth_threshold: float = key(Num(0.01, "m", "depth whose first crossing at a gauge is the "
                                     "arrival", lo=0.0, lo_open=True, hi=1.0e3))
    # 1 us (far below any time step; samples are interpolated) to 1e6 s; the
    # number of samples, t_end / hydrograph_dt per gauge, is checked with the memory
    hydrograph_dt: float = key(Num(0.05, "s", "sampling interval of the stored hydrographs",
                                   lo=1.0e-6, hi=1.0e6))


#: the aspect ratio of the release that sets the cell size (the flume heap's
#: eps ~ 0.3, Iverson 1997): the grid of a scene at this ratio is the grid of
#: numerics.cells cells over release and bed that the project always used
REF_ASPECT = 0.3
#: the smallest aspect ratio whose wedge the fixed domain behind
#: the gate covers (the default study's lowest, config/config.yaml): between
#: it and any larger ratio the grid, its back wall included, does not change
COVER_ASPECT = 0.1


@dataclass(frozen=True)
class SceneSpec:
    """A whole scene, validated: what docs/interface.md calls the scene keys."""

    name: str | None = key(Name(None, "scene name (a plain name); defaults to the file name"))
    description: str = key(Text("", "one line"))
    effects: object = key(None)  # "auto" or a tuple of effect names: checked in validate()
    bed: Bed = section(Bed)
    material: Material = section(Material)
    pore_pressure: PorePressure = section(PorePressure)
    release: Release = section(Release)
    gauges: tuple = key(NumList([], Num(None, "m", "gauge position"),
                                "gauges, m downslope of the gate"))
    numerics: Numerics = section(Numerics)
    output: Output = section(Output)

    @property
    def hydrograph_samples(self) -> int:
        """Samples per stored hydrograph: t = 0, hydrograph_dt, ... up to t_end."""
        return math.floor(self.numerics.t_end / self.output.hydrograph_dt + 1e-9) + 1

    def grid_layout(self) -> tuple:
        """(cells behind the gate, cells on the bed, dx in m) of the scene's grid.

        A grid laid from the release's back wall moves its faces relative to
        the gate and the gauges whenever the release changes, and the cell
        that straddles the gate then holds a sliver of the release beside its
        full depth (a 1 mm sliver beside 1.26 m at aspect ratio
        0.17312769712880255 produced a 185 m/s film and a 0.024 s arrival at
        2 m).  So the grid is anchored at the bed: a face at the gate,
        ``n_b`` cells of ``dx = bed.end / n_b`` on the bed, and ``n_r`` cells
        behind the gate with the back wall at ``-n_r dx``.  ``n_b`` is
        ``numerics.cells`` less the cells a release of the same volume, width
        and shape at :data:`REF_ASPECT` would take, so ``dx`` depends on the
        bed, those and ``numerics.cells``, never on ``release.aspect_ratio``.

        A wedge is 0 deep at its back and, on a slope, drains away from it, so
        the wall need not touch it: the domain behind the gate is fixed, long
        enough for the release at :data:`COVER_ASPECT` (or for the release
        itself if that is longer), and the release is integrated onto its
        cells wherever its back falls.  (With the wall one cell behind the
        release's back, the wall moved by a cell where ``ceil(L / dx)``
        changed, and the outputs jumped there: the 67 m peak by 0.9 % between
        aspect ratios 0.1785 and 0.179.)  A rectangle's back is a face of full
        depth, and a parabolic heap's back edge is held by its wall (with a gap
        of less than a cell behind it, the static heap's edge moved, measured):
        for them the grid is still laid from the wall at the release's back,
        ``numerics.cells`` cells over release and bed, returned as
        ``(None, cells, dx)``; they are not swept by the default study.
        """
        n = int(self.numerics.cells)
        rel, bed_end = self.release, self.bed.end
        release_length = rel.size()[0]
        if rel.shape != "wedge":
            # the wall exactly at the release's back: the n cells over release and bed
            return None, n, (release_length + bed_end) / n
        l_ref = rel.size(REF_ASPECT)[0]
        n_ref = int(round(n * l_ref / (l_ref + bed_end)))
        n_b = max(1, n - min(max(n_ref, 1), n - 1))
        dx = bed_end / n_b
        length = max(release_length, rel.size(COVER_ASPECT)[0])
        n_r = max(1, int(math.ceil(length / dx * (1.0 - 1e-12))))
        return n_r, n_b, dx

    @property
    def grid_cells(self) -> int:
        """The number of cells of the scene's grid (:meth:`grid_layout`): ``numerics.cells``,
        plus, for a wedge, the cells its fixed domain behind the gate adds."""
        n_r, n_b, _ = self.grid_layout()
        return n_b if n_r is None else n_r + n_b

    def to_dict(self) -> dict:
        """The scene as plain YAML-able data (lists, not tuples), keys in schema order."""
        return _plain(self)


def _plain(obj):
    if dataclasses.is_dataclass(obj):
        return {f.name: _plain(getattr(obj, f.name)) for f in fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj


def _specs(cls) -> dict:
    return {f.name: _specs(f.metadata["section"]) if "section" in f.metadata
            else f.metadata["spec"] for f in fields(cls)}


#: every key a scene may hold, with its spec, read off the dataclasses (nested dicts)
SCHEMA = _specs(SceneSpec)
SEGMENT = _specs(Segment)
GATE = _specs(Gate)


def typed(data: dict, cls=SceneSpec):
    """The frozen :class:`SceneSpec` of a scene dict that :func:`validate` returned."""
    kw = {}
    for f in fields(cls):
        v = data[f.name]
        if "section" in f.metadata:
            v = typed(v, f.metadata["section"])
        elif cls is Bed and f.name == "segments":
            v = tuple(typed(s, Segment) for s in v)
        elif cls is Release and f.name == "gate":
            v = None if v is None else typed(v, Gate)
        elif isinstance(v, list):
            v = tuple(v)
        kw[f.name] = v
    return cls(**kw)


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


def _gate(raw, key="release.gate"):
    """``release.gate`` checked: None, or {start, duration} in s (both required, both >= 0)."""
    if raw is None:
        return None
    if not isinstance(raw, dict):
        raise InputError(key, raw, GATE_ALLOWED)
    out = {}
    _walk(GATE, raw, key + ".", out)
    return out


def check_gate(out: dict):
    """What a gate needs of the rest of a scene dict (validate's), else InputError.

    The finite-volume grid has a face at the gate (x = 0) only for a wedge
    (SceneSpec.grid_layout: a rectangle's or parabola's grid is laid from the wall at
    its back, and x = 0 then falls inside a cell); the Lagrangian scheme's moving
    elements have no fixed face to close.
    """
    gate = out["release"]["gate"]
    if gate is None:
        return
    shape = out["release"]["shape"]
    if shape != "wedge":
        raise InputError("release.gate", gate, "null (no gate) unless release.shape is 'wedge'",
                         f"release.shape is {shape!r}: its grid is laid from the wall at the "
                         "release's back and has no face at the gate (x = 0)")
    if out["numerics"]["scheme"] == LAGRANGIAN:
        raise InputError("release.gate", gate, "null (no gate) with numerics.scheme "
                         f"{LAGRANGIAN!r}; a gate needs a finite-volume scheme "
                         f"({', '.join(repr(s) for s in ALL_SCHEMES if s != LAGRANGIAN)})",
                         "the Lagrangian scheme's moving elements have no face at the gate to "
                         "close")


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
    out["release"]["gate"] = _gate(out["release"].get("gate"))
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
    if "consolidation" in eff:
        check_consolidation(out, "listed in effects")
    check_gate(out)
    num = out["numerics"]
    for i, t in enumerate(out["output"]["times"]):
        if t > num["t_end"]:
            raise InputError(f"output.times[{i}]", t, f"a time in [0, {num['t_end']:g}] s "
                             "(numerics.t_end)")
    return out


def check_consolidation(out: dict, why: str):
    """What the consolidation effect needs of a scene dict (validate's), else InputError.

    lam must be a state the mass carries (the flow frame lays a prescribed
    profile over the flow's extent at every step, so there is no lam to
    relax), pore pressure must be on, the diffusivity given, and the
    hydrostatic lam rho_f / rho at most 1.  ``out["effects"]`` is a list: the
    scene's own, or the one ``effects: auto`` chose (:mod:`solver.effects`).
    """
    eff, pp, mat = out["effects"], out["pore_pressure"], out["material"]
    if "pore_pressure" not in eff:
        raise InputError("effects", eff, "a list with pore_pressure when it has consolidation",
                         f"consolidation ({why}) relaxes lam, which pore_pressure carries")
    if pp["frame"] != "material":
        raise InputError("pore_pressure.frame", pp["frame"], "'material' when effects include "
                         "consolidation", f"consolidation ({why}) relaxes the lam the mass "
                         "carries; the flow frame re-lays a prescribed profile every step")
    if mat["hydraulic_diffusivity"] is None:
        spec = SCHEMA["material"]["hydraulic_diffusivity"]
        raise InputError("material.hydraulic_diffusivity", None, spec.allowed(),
                         f"required when effects include consolidation ({why})")
    if mat["fluid_density"] > mat["density"]:
        raise InputError("material.fluid_density", mat["fluid_density"],
                         f"at most material.density = {mat['density']:g} kg/m3 with "
                         "consolidation", f"consolidation ({why}) needs the hydrostatic lam "
                         "rho_f / rho at most 1")

