"""Hard cases: scenes that break weaker solvers, each run to completion.

Every case is a scene from ``config/scenes`` with ``--set``-style overrides
(CASES below, with what each tests), run with ``numerics.early_stop=false``,
100 snapshots and every scheme of :data:`solver.kernels.options.ALL_SCHEMES` (the
16,000-cell flume: the default scheme only); the 32 corners of the default
study's parameter box (read from ``config/config.yaml``) are cases too.  The
solver's own state is logged after every time step (:func:`per_step`), so the
checks hold at every step, not only at the snapshots (which are interpolated
inside a step):

* ``test_hard_case``: every value finite, the depth >= 0 everywhere at every
  step and snapshot, mass conserved to round-off (``relative_error < 1e-12``
  with the outflow counted, nothing created by clipping), and no creep in the
  output: after the first whole step at rest (that moved no mass) every
  snapshot is that deposit, bitwise, at zero velocity;
* ``test_rest_is_final``: a step that starts and ends with every q = 0 and
  moves no mass is a fixed point for good (what the kernel's early stop relies
  on);
* ``test_no_momentum_in_dry_cells``: a cell at or below ``h_dry`` has q = 0
  after every step (the output hides such momentum: velocity is 0 there);
* ``test_energy_first_step`` and ``test_energy_never_rises``: together, the
  mechanical energy never rises in any step where there is no energy source;
* ``test_lam_in_unit_interval`` (the material-frame cases): lam h in [0, h] in every
  wet cell after every step, and lam never above its largest start value;
* ``test_deposit_ten_times_longer``: deposits stepped on for 10 x the time they
  took to stop do not change a bit, and equal the early-stopped deposit.

Energy.  With a uniform pressure coefficient beta = g cos(th) K (K = k (1 -
lam) + lam one number: k_a = k_p or earth pressure off, and lam uniform) the
model is a shallow-water system whose energy per unit width

    E = sum_i dx [ q_i^2 / (2 h_i) + beta h_i^2 / 2 - g sin(th) x_i h_i ]

(kinetic, hydrostatic pressure, and the potential of gravity along a straight
bed of slope th) can only be dissipated: by friction, viscous drag, shocks and
the scheme's numerical diffusion.  So the check is made only on straight beds
(a bend makes cos th, hence beta, vary in x; the term in beta_x is then a
source) with uniform K (where k jumps between k_a and k_p the longitudinal
stress is not the gradient of a potential, and E can rise in the model itself
where a region compresses while thinning), and only while nothing leaves the
domain (asserted: outflow carries energy).  On a slope, ``- g sin(th) x h`` is
minus the work gravity has done, so "E_kinetic + E_pressure - work of gravity
is non-increasing" is the check there; on the flat there is no source at all.
E is taken after every step from the solver's state: E is convex in (h, q), so
an interpolated snapshot's energy can dip below both ends of its step and
snapshots would show false rises.

Weaknesses found are ``xfail(strict=True)`` with the reason (``KNOWN_SPEED``;
docs/accuracy.md has the reproductions): the cases are not weakened,
and a fix turns the mark into a failure that asks for its removal.

The Lagrangian scheme (``lagrangian``) runs every case and corner too;
its state is nodes that move with the flow and elements of fixed area between
them (:class:`NodeLog` logs it after every step), so each check means this for
a moving mesh:

* never negative: no element inverts (every element's length > 0 after every
  step, so its depth, area over length, is positive); mass to round-off: the
  elements' fixed areas, integrated onto the output grid, with the outflow;
* no creep / rest is final: after the first whole step at rest (every node's
  u = 0 at both ends, no node moved) the nodes never move again, bitwise;
* the speed bound: no node (the front node included) ever moves faster than
  the frictionless dam break allows;
* energy: the scheme is a Hamiltonian system of point masses m_i (half of each
  neighbouring element's area) with the elements' pressure potential
  beta A_j^2 / (2 d_j); E = sum m_i u_i^2 / 2 + sum beta A_j^2 / (2 d_j)
  - g sin(th) sum m_i x_i, which friction, drag and the shock viscosity only
  dissipate, and Heun's time stepping may not raise;
* no momentum in dry cells: skipped (``SKIPPED``): the elements have no dry
  state (each holds its area), and the output's velocity is 0 wherever its
  depth is (``test_hard_case``);
* the 16,000-cell flume: skipped (``SKIPPED``): numerics.cells sets only the
  Lagrangian output grid.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import itertools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import yaml

from solver import lagrangian as lagrangian_driver
from solver import simulate
from solver.bounds import earliest_arrival, speed_bound
from solver.kernels import lagrangian as LK
from solver.kernels import layout as T
from solver.kernels.options import ALL_SCHEMES, DEFAULT_SCHEME, LAGRANGIAN
from solver.kernels.stepper import make_stepper
from solver.scene import load_scene

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parent.parent
SNAPSHOTS = 100          # output.times per run, evenly spaced in (0, t_end]
MASS_TOL = 1e-12         # relative mass error (round-off)
ENERGY_TOL = 1e-13       # per-step energy rise allowed, relative to the energy scale
FLAT = ["bed.slope_deg=0"]

# The compiled kernels the cases run on.  Compiling one choice of effects and scheme
# takes tens of seconds, and effects: auto gave these cases 10 sets of effects (40
# kernels with the four schemes).  A case sets the physics it tests by its inputs; a term
# its inputs make zero is compiled in and computes zero: bed friction (1 - lam) tan(phi)
# at lam = 1, the earth pressure's K = k (1 - lam) + lam = 1 at lam = 1 (the ramp's
# stress carries 1 - lam too), the pore pressure at lam = 0, the curvature's kappa v^2 on
# a straight bed.  So every case runs on one of these five, each with every scheme: 20
# kernels (test_cases_run_on_five_kernels); with surge-runout's deposit (the study's
# effects in the material frame) this file compiles 24, all but three of them also used
# by other test files.
KERNELS = {
    "study": ("bed_friction", "pore_pressure", "earth_pressure", "curvature"),  # the flume's
    "viscous": ("bed_friction", "pore_pressure", "earth_pressure", "curvature", "viscous"),
    "straight": ("bed_friction", "pore_pressure", "earth_pressure"),  # the dam break's
    "draining": ("bed_friction", "pore_pressure", "earth_pressure", "curvature",
                 "consolidation"),
    # the micrometre layer that drains: without its drag hll2 exceeds the speed bound in
    # the first step (0.709 against 0.658 m/s at 0.127 s, measured; not analysed)
    "draining-viscous": ("bed_friction", "pore_pressure", "earth_pressure", "curvature",
                         "consolidation", "viscous"),
}
STUDY, VISCOUS, STRAIGHT, DRAINING = ([f"effects=[{', '.join(KERNELS[k])}]"]
                                      for k in ("study", "viscous", "straight", "draining"))
LIQUEFIED = STRAIGHT + ["pore_pressure.head=1", "pore_pressure.body=1"]
DRY = STUDY + ["pore_pressure.head=0", "pore_pressure.body=0"]   # granular: lam = 0
FLUME = "usgs-flume-1995"
FLUME_45 = ["bed.slope_deg=45", "bed.segments=[{length: 78, slope_deg: 45}, "
            "{bend_radius: 10, slope_deg: 2.5}, {length: 26, slope_deg: 2.5}]"]


@dataclass(frozen=True)
class Case:
    """A hard case: a scene, overrides, what it tests and which checks apply."""

    id: str
    scene: str
    overrides: tuple
    tests: str
    energy: bool = False            # straight bed, uniform beta, no outflow: E never rises
    schemes: tuple = tuple(ALL_SCHEMES)
    snapshots: int = SNAPSHOTS
    alone: bool = False             # a long run: an xdist group of its own (params)


CASES = [
    # -- no friction at all ----------------------------------------------------------------
    Case("liquefied-inviscid-flat", "dambreak",
         tuple(FLAT + LIQUEFIED + ["numerics.t_end=3.0"]),
         "complete liquefaction (lam = 1), mu = 0: no friction and no drag (Ritter dam break)",
         energy=True),
    Case("liquefied-inviscid-35deg", "dambreak", tuple(LIQUEFIED + ["numerics.t_end=2.0"]),
         "complete liquefaction, mu = 0, on 35 deg: a frictionless slide, gravity the only force",
         energy=True),
    Case("liquefied-inviscid-flume", FLUME,
         tuple(STUDY + ["pore_pressure.head=1", "pore_pressure.body=1",
                        "material.fluid_viscosity=0"]),
         "complete liquefaction, mu = 0, down the flume and through the bend"),
    # -- lam near 1 where h -> 0 ---------------------------------------------------------
    Case("lam-near-1-at-front-flume", FLUME,
         ("pore_pressure.head=0.99999", "pore_pressure.body=0.95"),
         "lam = 0.99999 in the front where h -> 0 (friction ~ 1e-5 of normal), 0.95 behind"),
    Case("lam-near-1-uniform-flat", "dambreak",
         tuple(FLAT + ["pore_pressure.head=0.999", "pore_pressure.body=0.999",
                       "material.phi_int_deg=30", "numerics.t_end=3.0"]),
         "lam = 0.999 everywhere, the front included, k_a = k_p: nearly frictionless",
         energy=True),
    # -- phi_bed = phi_int -----------------------------------------------------------------
    Case("phi-bed-eq-int-flat", "dambreak",
         tuple(FLAT + ["material.phi_int_deg=30", "numerics.t_end=3.0"]),
         "phi_bed = phi_int = 30 deg: k_a = k_p (eq. 1c at its discriminant's zero); "
         "the flow stops on the flat", energy=True),
    Case("phi-bed-eq-int-35deg", "dambreak", ("material.phi_int_deg=30", "numerics.t_end=1.5"),
         "phi_bed = phi_int on the 35 deg dam break", energy=True),
    Case("phi-bed-eq-int-flume", FLUME, ("material.phi_int_deg=28",),
         "phi_bed = phi_int = 28 deg on the flume (k_a = k_p = 1.57)"),
    # -- 45 degrees ---------------------------------------------------------------------------
    Case("slope-45deg-dambreak", "dambreak",
         ("bed.slope_deg=45", "material.phi_int_deg=30", "bed.length=80", "numerics.t_end=2.0"),
         "a dam break on 45 deg (k_a = k_p)", energy=True),
    Case("slope-45deg-flume", FLUME, tuple(FLUME_45),
         "a 45 deg chute into the flume's bend and runout: a fast surge decelerates hard"),
    Case("slope-45deg-to-horizontal", "granular-avalanche",
         tuple(DRY + ["bed.slope_deg=45", "bed.segments=[{length: 6, slope_deg: 45}, "
                      "{bend_radius: 2, slope_deg: 0}, {length: 6, slope_deg: 0}]"]),
         "a dry avalanche from 45 deg through a tight bend onto the flat, where it stops"),
    # -- aspect ratio -------------------------------------------------------------------------
    Case("eps-0.001-flume", FLUME, ("release.aspect_ratio=0.001",),
         "eps = 0.001: a 97 m long, 10 cm thin release"),
    Case("eps-0.5-flume", FLUME, ("release.aspect_ratio=0.5",),
         "eps = 0.5: a 4.3 m long, 2.2 m high release, longitudinal stress O(1)"),
    # -- micrometre layers --------------------------------------------------------------------
    Case("micrometre-layer-flat", "dambreak",
         tuple(FLAT + LIQUEFIED + ["release.volume=1.0e-6", "release.aspect_ratio=1.0e-6",
                                   "bed.length=1.0", "numerics.cells=400", "gauges=[0.1]",
                                   "output.depth_threshold=1.0e-7", "numerics.t_end=30.0"]),
         "a 1 um deep, 1 m long liquefied layer collapsing on the flat (1000 h_dry deep)",
         energy=True),
    Case("micrometre-layer-flume", FLUME,
         ("release.volume=2.0e-5", "release.aspect_ratio=1.0e-7", "output.depth_threshold=1.0e-7",
          "material.fluid_viscosity=0"),
         "a 1.4 um deep release sliding down the flume without drag"),
    Case("micrometre-layer-flume-viscous", FLUME,
         ("release.volume=2.0e-5", "release.aspect_ratio=1.0e-7", "output.depth_threshold=1.0e-7"),
         "the same with the flume's pore fluid: drag nu v / h^2 ~ 1e5 1/s holds it (implicit)"),
    # -- viscous where h -> 0 -----------------------------------------------------------------
    Case("viscous-thin-front-10deg", "liquefied-viscous", tuple(VISCOUS),
         "Hunt's limit: lam = 1 mud, drag ~ v / h^2 at a front where h -> 0", energy=True),
    Case("viscous-thin-front-flat", "liquefied-viscous",
         tuple(VISCOUS + ["bed.slope_deg=0", "release.shape=parabola",
                          "release.aspect_ratio=0.02"]),
         "a viscous parabolic cap spreading on the flat, h -> 0 at both edges", energy=True),
    Case("viscous-thin-front-flume", FLUME, ("material.fluid_viscosity=50",),
         "the flume with mu = 50 Pa s: viscous drag on, a front that thins to nothing"),
    # -- shocks at the bend -------------------------------------------------------------------
    Case("surge-into-runout-bend", FLUME, (),
         "the flume itself: the surge decelerates in the bend onto the 2.5 deg pad (a shock)"),
    Case("avalanche-into-runout-bend", "granular-avalanche", tuple(DRY),
         "Savage-Hutter cap from 40 deg into a 2 m bend onto the flat: a standing shock"),
    # -- resolution ---------------------------------------------------------------------------
    Case("cells-16000-flume", FLUME, ("numerics.cells=16000",),
         "the flume on 16,000 cells (dx = 7 mm, ~54,000 steps)",
         schemes=(DEFAULT_SCHEME, LAGRANGIAN),
         snapshots=40, alone=True),
    # -- consolidation (lam relaxing to rho_f / rho, material frame) --------------------------
    Case("consolidation-thin-tail-flume", FLUME,
         ("release.aspect_ratio=0.001", "pore_pressure.frame=material", "pore_pressure.body=0.95",
          "material.hydraulic_diffusivity=1e-3"),
         "lam 0.95 carried by a 10 cm thin release whose tail thins to films and drains "
         "(T_c = h^2 / D from 10 s to microseconds)"),
    Case("consolidation-micrometre-flume", FLUME,
         ("release.volume=2.0e-5", "release.aspect_ratio=1.0e-7", "output.depth_threshold=1.0e-7",
          "pore_pressure.frame=material", "pore_pressure.head=0.99", "pore_pressure.body=0.99",
          "material.hydraulic_diffusivity=1e-3"),
         "a 1.4 um layer, lam 0.99, drained at once (rate dt ~ 1e9), held by its drag"),
    Case("consolidation-stiff-flat", "dambreak",
         tuple(FLAT + DRAINING + ["pore_pressure.frame=material", "pore_pressure.head=0.99",
                       "pore_pressure.body=0.99", "material.hydraulic_diffusivity=1e4",
                       "numerics.t_end=3.0"]),
         "wet/dry fronts on the flat with the largest D allowed: lam -> 0.5 within a step"),
    Case("consolidation-surge-flume", FLUME,
         ("pore_pressure.frame=material", "material.hydraulic_diffusivity=1e-2"),
         "the flume's surge with its dry head carried by the mass, D such that the tail "
         "drains within the run"),
] + [
    # -- volumes from a bucket to a million cubic metres --------------------------------------
    Case(f"volume-{v:g}m3-flume", FLUME, (("release.volume", v),),
         f"{v:g} m3 released on the flume (release {'%.3g' % ((v / 2 / 0.15) ** 0.5)} m long)")
    for v in (0.01, 1.0, 100.0, 1.0e4, 1.0e6)
]
def study_box():
    """The default study's scene, fixed overrides and parameter box, from config/config.yaml.

    Falls back to the box the study had when these cases were written if the file is absent.
    """
    box = {"material.phi_bed_deg": [24.0, 32.0], "material.phi_int_deg": [36.0, 44.0],
           "pore_pressure.head": [0.0, 0.3], "pore_pressure.body": [0.5, 0.95],
           "release.aspect_ratio": [0.1, 0.4]}
    scene, fixed = FLUME, {}
    path = ROOT / "config" / "config.yaml"
    if path.exists():
        study = (yaml.safe_load(path.read_text()) or {}).get("study") or {}
        params = {k: v for k, v in (study.get("parameters") or {}).items() if v is not None}
        box = params or box
        scene = study.get("scene") or scene
        fixed = study.get("scene_overrides") or {}
    return scene, list(fixed.items()), box


CORNER_SCENE, CORNER_FIXED, BOX = study_box()


def corner_case(corner):
    """Corner (0/1 per parameter: low/high bound) of the study box as a Case.

    Run to 1.5 t_end so that the deposits of the slower corners are seen at rest.
    """
    ov = CORNER_FIXED + [(k, float(BOX[k][c])) for k, c in zip(BOX, corner, strict=True)]
    t_end = load_scene(CORNER_SCENE, ov).numerics.t_end
    label = ", ".join(f"{k.split('.')[-1]} {BOX[k][c]:g}" for k, c in zip(BOX, corner, strict=True))
    return Case("corner-" + "".join(map(str, corner)), CORNER_SCENE,
                tuple(ov + [("numerics.t_end", 1.5 * t_end)]),
                f"study-box corner ({label})")


CASES += [corner_case(c) for c in itertools.product(*[(0, 1)] * len(BOX))]
CASE = {c.id: c for c in CASES}

# (case id or "*", scheme, check or "*") -> reason: checks that cannot apply to that
# scheme, each skipped with its reason (never silently)
SKIPPED = {
    ("cells-16000-flume", LAGRANGIAN, "*"):
        "numerics.cells sets only the Lagrangian scheme's output grid; its resolution is "
        "numerics.elements, so this would rerun the 200-element flume",
    ("*", LAGRANGIAN, "dry"):
        "the Lagrangian elements have no dry state: each holds its fixed area at a positive "
        "length; the output's velocity is 0 wherever its depth is 0 (test_hard_case)",
}


def skip_reason(case_id, scheme, check):
    for key in ((case_id, scheme, "*"), ("*", scheme, check), (case_id, scheme, check)):
        if key in SKIPPED:
            return SKIPPED[key]
    return None

# ------------------------------------------------------------------ weaknesses found
# (case id, scheme) -> reason for a check that still fails (KNOWN_SPEED below); each
# becomes xfail(strict=True), and docs/accuracy.md lists them with their reproductions.
# Fixed: hll1 was forward Euler, whose mass flux used q^n while q gained
# dt g sin(th) h, so a frictionless slide gained dt^2 (g sin th)^2 M / 2 each
# step (liquefied-inviscid-35deg, viscous-thin-front-10deg); hll1 is now a
# Hancock step with zero slopes, and the marks turned into XPASS and went.
# Fixed later (the marks were removed when they turned into XPASS):
# one-stage schemes made energy in the first step from rest (every face a rest face);
# hll2-rk2 left momentum in averaged dry cells and its early stop could stop a state
# whose step had moved mass; hll2-vanleer made energy at dry fronts (scheme dropped).


# --------------------------------------------------------------------------- running

@contextlib.contextmanager
def per_step(scene, record):
    """Call ``record(h, q, lam h, t)`` with the solver's state after every time step.

    Hands :func:`solver.simulate.run` a stepper whose ``advance`` is wrapped
    (``simulate.make_stepper``) and makes it call it one step at a time
    (``simulate.CHUNK_STEPS = 1``); ``run`` looks both up when it runs.  The caller
    checks that it saw ``steps + 1`` states
    (the zero-step warm-up call gives the initial state), so a change of that
    plumbing fails loudly instead of checking nothing.
    """
    real = make_stepper(scene.effects, scene.numerics.scheme, scene.pore_pressure.frame)

    def wrapped(*args):
        real.advance(*args)  # (u, w, ..., st_i, st_f): stepper.advance
        u = args[0]
        record(u[T.DEPTH], u[T.MOMENTUM], u[T.TRACER], float(args[-1][T.F_T]))

    old = simulate.CHUNK_STEPS, simulate.make_stepper
    simulate.make_stepper = lambda *a, **k: dataclasses.replace(real, advance=wrapped)
    simulate.CHUNK_STEPS = 1
    try:
        yield
    finally:
        simulate.CHUNK_STEPS, simulate.make_stepper = old


@contextlib.contextmanager
def per_step_lagrangian(scene, record):
    """Call ``record(x, u, area, t)`` with the Lagrangian nodes after every time step.

    The Lagrangian twin of :func:`per_step`: wraps the kernel's ``advance``
    (``solver.kernels.lagrangian.make_lagrangian``, looked up by
    :func:`solver.lagrangian.run_lagrangian` when it runs) and makes it step
    one step at a time (``solver.lagrangian.CHUNK_STEPS = 1``).
    """
    real = LK.make_lagrangian(scene.effects, scene.pore_pressure.frame)

    def wrapped(*args):
        real.advance(*args)  # (lx, le, ..., st_i, st_f): kernels.lagrangian.advance
        record(args[0][LK.L_X], args[0][LK.L_U], args[1][LK.E_AREA],
               float(args[-1][T.F_T]))

    old = lagrangian_driver.CHUNK_STEPS, LK.make_lagrangian
    LK.make_lagrangian = lambda *a, **k: dataclasses.replace(real, advance=wrapped)
    lagrangian_driver.CHUNK_STEPS = 1
    try:
        yield
    finally:
        lagrangian_driver.CHUNK_STEPS, LK.make_lagrangian = old


def energy_model(scene):
    """(beta, g sin th, x, dx) of a straight bed with uniform K; asserts the case allows it."""
    assert not scene.bed.segments, "energy check on a straight bed only"
    p = simulate.Problem(scene)
    assert not p.kappa.any(), "a straight bed has no curvature (its term kappa v^2 is 0)"
    pp = scene.pore_pressure
    if "pore_pressure" in scene.effects:
        assert pp.head == pp.body, "lambda must be uniform"
        lam = pp.head
    else:
        lam = 0.0
    # K = k (1 - lam) + lam: uniform where k is (k_a = k_p) or where lam = 1 (K = 1)
    assert p.k_a == p.k_p or "earth_pressure" not in scene.effects or lam == 1.0, (
        "K must be uniform")
    g = scene.material.gravity
    th = math.radians(scene.bed.slope_deg)
    beta = g * math.cos(th) * (p.k_a * (1.0 - lam) + lam)
    return beta, g * math.sin(th), p.grid.x, p.grid.dx


class StepLog:
    """What the solver's state did, step by step (see :func:`per_step`)."""

    def __init__(self, h_dry, energy=None, speed_bound=None):
        self.h_dry = h_dry
        self.energy = energy
        self.speed_bound = speed_bound  # t -> the largest speed physics allows (m/s)
        self.overspeed = None       # (state, t, speed, bound) of the worst excess
        self.n = 0                  # states seen (the initial one included)
        self.nonfinite = None       # first state with a non-finite value
        self.h_min = math.inf
        self.dry_momentum = 0       # states with q != 0 in a cell with h <= h_dry
        self.dry_q_max = 0.0
        self.prev_rest_h = None     # depth of the previous state if every q was 0
        self.prev_t = 0.0
        self.fixed = None           # (state index, depth, start time) of the first whole
        #                             step at rest that moved no mass: from that time on
        #                             nothing may change
        self.rest_violation = None  # what happened after it, if anything
        self.zero_q_shifts = []     # (state, max dh) of steps with q = 0 at both ends that
        #                             moved mass anyway
        self.tracer_outside = None  # (state, lam h min, max lam h / h) of the first state
        #                             with lam h < 0 or lam h > h in a wet cell
        self.energies, self.scales = [], []

    def __call__(self, h, q, m, t):
        hh, qq = h[2:-2], q[2:-2]
        k = self.n
        self.n += 1
        if self.nonfinite is None and not (np.all(np.isfinite(hh)) and np.all(np.isfinite(qq))):
            self.nonfinite = k
        wet = hh > self.h_dry
        mm = m[2:-2]
        if self.tracer_outside is None and (np.any(mm < 0.0) or np.any(mm[wet] > hh[wet])):
            self.tracer_outside = (k, float(mm.min()), float((mm[wet] / hh[wet]).max()))
        self.h_min = min(self.h_min, float(hh.min()))
        qd = qq[hh <= self.h_dry]
        if qd.any():
            self.dry_momentum += 1
            self.dry_q_max = max(self.dry_q_max, float(np.abs(qd).max()))
        if self.speed_bound is not None:
            wet = hh > self.h_dry
            if wet.any():
                vmax = float(np.abs(qq[wet] / hh[wet]).max())
                bound = self.speed_bound(t)
                if vmax > bound and (self.overspeed is None
                                     or vmax / bound > self.overspeed[2] / self.overspeed[3]):
                    self.overspeed = (k, t, vmax, bound)
        rest = not qq.any()
        if self.fixed is not None:
            if self.rest_violation is None and (not rest or not np.array_equal(hh, self.fixed[1])):
                what = "moved again" if not rest else "changed depth at rest"
                self.rest_violation = (
                    f"state {k} {what} after the whole step {self.fixed[0]} at rest; max depth "
                    f"change {np.abs(hh - self.fixed[1]).max():.3e} m")
        elif rest and self.prev_rest_h is not None:
            if np.array_equal(hh, self.prev_rest_h):
                # A whole step at rest that moved no mass: friction held every cell,
                # the state is final (the kernel's early stop makes the same test).
                self.fixed = (k, hh.copy(), self.prev_t)
            else:
                # q = 0 at both ends, but the step moved mass (SSP-RK2: stage 1 moved,
                # stage 2 stopped, the average of q is 0): motion, not rest.
                self.zero_q_shifts.append((k, float(np.abs(hh - self.prev_rest_h).max())))
        self.prev_rest_h = hh.copy() if rest else None
        self.prev_t = t
        if self.energy is not None:
            beta, gs, x, dx = self.energy
            ke = np.where(hh > 0.0, qq * qq / (2.0 * np.where(hh > 0.0, hh, 1.0)), 0.0)
            pe = 0.5 * beta * hh * hh
            ge = -gs * x * hh
            self.energies.append(dx * float(np.sum(ke + pe + ge)))
            self.scales.append(dx * float(np.sum(ke + pe + np.abs(ge))))


class NodeLog:
    """What the Lagrangian nodes did, step by step (see :func:`per_step_lagrangian`).

    The same fields as :class:`StepLog` where a check reads them, for nodes and
    elements: ``h_min`` is the smallest element length (m; > 0: none inverted),
    ``fixed`` holds the node positions at the first whole step at rest.
    """

    def __init__(self, energy=None, speed_bound=None):
        self.energy = energy
        self.speed_bound = speed_bound
        self.overspeed = None
        self.n = 0
        self.nonfinite = None
        self.h_min = math.inf
        self.dry_momentum = 0
        self.prev_rest_x = None
        self.prev_t = 0.0
        self.fixed = None
        self.rest_violation = None
        self.energies, self.scales = [], []

    def __call__(self, x, u, area, t):
        k = self.n
        self.n += 1
        if self.nonfinite is None and not (np.all(np.isfinite(x)) and np.all(np.isfinite(u))):
            self.nonfinite = k
        d = np.diff(x)
        self.h_min = min(self.h_min, float(d.min()))
        if self.speed_bound is not None:
            vmax = float(np.abs(u).max())
            bound = self.speed_bound(t)
            if vmax > bound and (self.overspeed is None
                                 or vmax / bound > self.overspeed[2] / self.overspeed[3]):
                self.overspeed = (k, t, vmax, bound)
        rest = not u.any()
        if self.fixed is not None:
            if self.rest_violation is None and (not rest or not np.array_equal(x, self.fixed[1])):
                what = "moved again" if not rest else "a node moved at rest"
                self.rest_violation = (
                    f"state {k} {what} after the whole step {self.fixed[0]} at rest; largest "
                    f"node shift {np.abs(x - self.fixed[1]).max():.3e} m")
        elif rest and self.prev_rest_x is not None and np.array_equal(x, self.prev_rest_x):
            self.fixed = (k, x.copy(), self.prev_t)
        self.prev_rest_x = x.copy() if rest else None
        self.prev_t = t
        if self.energy is not None:
            beta, gs = self.energy[:2]
            m = 0.5 * (np.concatenate([[0.0], area]) + np.concatenate([area, [0.0]]))
            ke = 0.5 * m * u * u
            pe = 0.5 * beta * area * area / d
            ge = -gs * m * x
            self.energies.append(float(ke.sum() + pe.sum() + ge.sum()))
            self.scales.append(float(ke.sum() + pe.sum() + np.abs(ge).sum()))

    def deposit_differs(self, r, k):
        """Where snapshot k's nodes differ from the deposit's, or None."""
        xk = r.nodes["x"][k]
        if np.array_equal(xk, self.fixed[1]):
            return None
        return f"nodes moved by up to {np.abs(xk - self.fixed[1]).max():.3e} m"


def times_for(t_end, n):
    return [t_end * (k + 1) / n for k in range(n)]


@functools.cache
def simulate_case(case_id, scheme):
    """Run a case to completion without the early stop, logging every step.

    Cached: the checks of one (case, scheme) share one run.
    """
    c = CASE[case_id]
    base = load_scene(c.scene, list(c.overrides))
    t_end = base.numerics.t_end
    scene = load_scene(c.scene, list(c.overrides) + [
        ("numerics.scheme", scheme), ("numerics.early_stop", False),
        ("output.times", times_for(t_end, c.snapshots))])
    energy = energy_model(scene) if c.energy else None
    if scheme == LAGRANGIAN:
        log = NodeLog(energy, functools.partial(speed_bound, scene))
        steps = per_step_lagrangian
    else:
        log = StepLog(scene.numerics.h_dry, energy, functools.partial(speed_bound, scene))
        steps = per_step
    with steps(scene, log):
        r = simulate.run(scene, progress=lambda m: None)
    assert log.n == r.summary["steps"] + 1, "per-step plumbing changed"
    if c.energy:
        assert r.summary["mass"]["outflow"] == 0.0, "energy check needs a closed domain"
    return r, log


_kernels: dict = {}


def kernel(scene_name, overrides, scheme):
    """The compiled kernel that runs ``scene_name`` with ``overrides`` and ``scheme``.

    It names the tests' xdist group: the tests of one kernel run in one worker process,
    which compiles it once (and the checks of one case share its run: simulate_case).
    """
    key = repr((scene_name, list(overrides), scheme))
    if key not in _kernels:
        s = load_scene(scene_name, list(overrides) + [("numerics.scheme", scheme)])
        frame = s.pore_pressure.frame if "pore_pressure" in s.effects else "flow"
        _kernels[key] = f"{scheme} {'+'.join(sorted(s.effects))} {frame}"
    return _kernels[key]


def params(cases, known=None, only_energy=False, check=None):
    known = known or {}
    out = []
    for c in cases:
        if only_energy and not c.energy:
            continue
        for s in c.schemes:
            marks = []
            if (c.id, s) in known:
                marks = [pytest.mark.xfail(strict=True, reason=known[(c.id, s)])]
            why = skip_reason(c.id, s, check)
            if why:
                marks = [pytest.mark.skip(reason=why)]
            # the tests of one kernel on one worker, which compiles it; a long run beside
            # them on the other (its kernel then loaded from numba's cache)
            group = pytest.mark.xdist_group(c.id if c.alone else kernel(c.scene, c.overrides, s))
            out.append(pytest.param(c.id, s, marks=marks + [group], id=f"{c.id}-{s}"))
    return out


# --------------------------------------------------------------------------- checks

def check_invariants(r, log):
    """Finite, depth >= 0 at every snapshot, mass to round-off, no creep in the output."""
    s = r.summary
    for name, a in (("depth", r.depth), ("velocity", r.velocity),
                    ("pore_pressure_ratio", r.pore_ratio), ("peak", r.peak)):
        assert np.all(np.isfinite(a)), f"non-finite {name}"
    assert np.all(np.isfinite(r.arrival[~np.isnan(r.arrival)]))
    assert np.all(r.depth >= 0.0), f"negative depth, min {r.depth.min():.3e} m"
    assert np.all(r.velocity[r.depth == 0.0] == 0.0)
    assert np.all((r.pore_ratio >= 0.0) & (r.pore_ratio <= 1.0))
    m = s["mass"]
    assert m["relative_error"] < MASS_TOL, m
    assert m["clipped"] <= MASS_TOL * m["initial"], m
    # No creep in the output: after the start of the first whole step at rest that
    # moved no mass, every snapshot is that deposit, bitwise, at zero velocity.  (A
    # snapshot is interpolated inside its step, so one at rest is not enough: a moving
    # film interpolated below h_dry shows zero velocity.  The step log says when the
    # state really came to rest.)
    if log.fixed is not None:
        after = r.times > log.fixed[2]
        assert np.all(r.velocity[after] == 0.0), "moving after it came to rest"
        for k in np.nonzero(after)[0]:
            if isinstance(log, NodeLog):  # the nodes, and so the grid's depth
                assert log.deposit_differs(r, k) is None, (
                    f"the deposit (at rest from t = {log.fixed[2]:.4g} s) changed by t = "
                    f"{r.times[k]:.4g} s: {log.deposit_differs(r, k)}")
                assert np.array_equal(r.depth[k], r.depth[np.nonzero(after)[0][0]])
                continue
            assert np.array_equal(r.depth[k], log.fixed[1]), (
                f"the deposit (at rest from t = {log.fixed[2]:.4g} s) changed by t = "
                f"{r.times[k]:.4g} s, by up to {np.abs(r.depth[k] - log.fixed[1]).max():.3e} m")


def test_cases_run_on_five_kernels():
    """Every case's effects are one of KERNELS: 20 compiled kernels serve every case."""
    for c in CASES:
        effects = load_scene(c.scene, list(c.overrides)).effects
        assert sorted(effects) in [sorted(k) for k in KERNELS.values()], (c.id, effects)


@pytest.mark.parametrize("case_id,scheme", params(CASES))
def test_hard_case(case_id, scheme):
    """Finite, never negative (every step), mass to round-off, no creep in the output.

    Lagrangian: no element inverted in any step (its length, ``h_min`` here, > 0).
    """
    r, log = simulate_case(case_id, scheme)
    assert log.nonfinite is None, f"non-finite state after step {log.nonfinite}"
    if scheme == LAGRANGIAN:
        assert log.h_min > 0.0, f"an element inverted: length {log.h_min:.3e} m"
    assert log.h_min >= 0.0, f"negative depth {log.h_min:.3e} m in some step"
    check_invariants(r, log)


# Found by the bound when it was added.  Fixed (the marks went when they
# passed): a thin cell beside a deep one at a rest face got the deep column's
# pressure without mass (volume-0.01m3: 200.9 m/s after the first step, bound
# 3.34 m/s), a micrometre layer's wave CFL let gravity make
# 67 m/s in one stage (stepper.advance: dt_acc), draining and film cells
# exceeded free fall (stepper.update: the signal-speed cap caught all three), and gauges read
# depth beyond a wet cell's front (volume-10000m3: 2 m reached at 0.016 s,
# bound 0.0218 s; grid.gauge_depth), hll2 films at h ~ 1e-9..1e-8 m that
# sat at the signal-speed cap as it grew by 2 c_film a step (eps-0.001-flume
# 42.51 against 42.36 m/s at 7.62 s, micrometre-layer-flume, volume-0.01m3;
# gone with the update's gravity at the mid-step depth, (h^n + h^(n+1)) / 2,
# the cause in the films not analysed).  Left:
# * volume-1e+06m3: dx = 3.2 m on the 600-cell flume, the 2 m gauge lies in the
#   first cell past the gate, which fills in the first step (dt 0.013 s); the
#   arrival interpolated in that step is 1.4e-6 s against 0.0069 s;
# * volume-10000m3 (hll2-rk2): the front's foot advances a cell per step (2.2 x
#   the wave speed at CFL 0.45); the 2 m gauge's own cell holds 1 cm at 0.0198 s
#   against the bound's 0.0218 s (hll1, hll2 now pass).
_FOOT = "the numerical front runs a cell a step: the 2 m gauge's cell holds 1 cm at 0.0198 s"
_COARSE = "dx = 3.2 m: the 2 m gauge is in the first cell past the gate, filled in step 1"
KNOWN_SPEED: dict = {
    ("volume-10000m3-flume", "hll2-rk2"): _FOOT,
    ("volume-1e+06m3-flume", "hll1"): _COARSE,
    ("volume-1e+06m3-flume", "hll2"): _COARSE,
    ("volume-1e+06m3-flume", "hll2-rk2"): _COARSE,
}


@pytest.mark.parametrize("case_id,scheme", params(CASES, KNOWN_SPEED))
def test_speed_bound(case_id, scheme):
    """No cell with h > h_dry ever moves faster than a frictionless dam break allows.

    solver.bounds.speed_bound: |v0| + 2 c0 + g sin(theta_max) t (before the bound: a
    1 mm sliver beside the gate reached 185 m/s); and no gauge is reached
    before solver.bounds.earliest_arrival.
    """
    r, log = simulate_case(case_id, scheme)
    assert log.overspeed is None, (
        "state {} at t = {:.4g} s: a cell at {:.4g} m/s, the bound is {:.4g} m/s".format(
            *log.overspeed))
    c = CASE[case_id]
    scene = load_scene(c.scene, list(c.overrides))
    for gx, ta in zip(r.gauges, r.arrival, strict=True):
        if not math.isnan(ta):
            assert ta >= earliest_arrival(scene, gx), (gx, ta, earliest_arrival(scene, gx))


@pytest.mark.parametrize("case_id,scheme", params(CASES, check="dry"))
def test_no_momentum_in_dry_cells(case_id, scheme):
    """After every step a dry cell (h <= h_dry) has q = 0 exactly (the kernel's rule)."""
    _, log = simulate_case(case_id, scheme)
    assert log.dry_momentum == 0, (
        f"{log.dry_momentum} of {log.n} states had q != 0 in a dry cell, |q| up to "
        f"{log.dry_q_max:.3e} m2/s")


@pytest.mark.parametrize("case_id,scheme", params(CASES))
def test_rest_is_final(case_id, scheme):
    """A step that starts and ends with every cell at rest and moves no mass is final.

    This is what the early stop relies on (stepper.advance): nothing may change
    after it, ever.  Checked on the solver's own state, step by step, with the
    early stop off.
    """
    _, log = simulate_case(case_id, scheme)
    assert log.rest_violation is None, log.rest_violation


@pytest.mark.parametrize("case_id,scheme", params(
    [c for c in CASES if "pore_pressure.frame=material" in c.overrides]))
def test_lam_in_unit_interval(case_id, scheme):
    """lam carried by the mass (the material frame) stays in [0, 1], and draining never
    raises it above its largest start value.

    Finite volumes: 0 <= lam h <= h in every wet cell after every step.  Lagrangian: each
    element's lam at the 100 snapshots in [min(lam0, lam_h), lam0], never rising (lam is
    each element's own state; consolidation only drains it towards lam_h = rho_f / rho).
    """
    r, log = simulate_case(case_id, scheme)
    c = CASE[case_id]
    scene = load_scene(c.scene, list(c.overrides))
    assert scene.pore_pressure.frame == "material" and "pore_pressure" in scene.effects
    if scheme == LAGRANGIAN:
        lam = r.nodes["lam"]
        lam0, lam_h = lam[0], scene.material.lam_hydrostatic
        assert np.all(lam >= np.minimum(lam0, lam_h) - 1e-15) and np.all(lam <= lam0 + 1e-15)
        assert np.all(np.diff(lam, axis=0) <= 0.0)  # it only drains
    else:
        assert log.tracer_outside is None, (
            "state {}: lam h down to {:.3e} m, lam up to {:.6g}".format(*log.tracer_outside))
    assert np.all((r.pore_ratio >= 0.0) & (r.pore_ratio <= 1.0))
    assert r.pore_ratio.max() <= max(scene.pore_pressure.lam_max, 0.0) + 1e-12


# Found when the Lagrangian scheme joined the suite (measured): Heun's two
# explicit stages on the elements' pressure potential beta A^2 / (2 d), which is convex
# in the element length d, make energy where nothing dissipates (the shock viscosity acts
# only where nodes close in; friction and drag only where the case has them): in the first
# step from rest, where the front node of the dam break jumps (4.65e-5 of the energy
# scale; 3.1e-5 with friction on the flat, 2.4e-6 on 35 deg), and in every step of the
# frictionless collapses (up to 3.3e-5 of the scale a step; 5e-7 on 35 deg).  An
# energy-stable time integration of the nodes would be the fix.
_HEUN = ("Heun's explicit stages raise the elements' convex pressure energy where nothing "
         "dissipates: up to 4.65e-5 of the energy scale in a step (measured)")
KNOWN_ENERGY_FIRST = {(c, LAGRANGIAN): _HEUN for c in (
    "liquefied-inviscid-flat", "liquefied-inviscid-35deg", "lam-near-1-uniform-flat",
    "phi-bed-eq-int-flat", "micrometre-layer-flat")}
KNOWN_ENERGY = {(c, LAGRANGIAN): _HEUN for c in (
    "liquefied-inviscid-flat", "liquefied-inviscid-35deg", "lam-near-1-uniform-flat",
    "micrometre-layer-flat")}


@pytest.mark.parametrize("case_id,scheme", params(CASES, KNOWN_ENERGY_FIRST, only_energy=True))
def test_energy_first_step(case_id, scheme):
    """The first step from rest makes no energy (straight bed, uniform K, no source)."""
    _, log = simulate_case(case_id, scheme)
    E, scale = log.energies, max(log.scales)
    assert E[1] - E[0] <= ENERGY_TOL * scale, (
        f"energy rose by {(E[1] - E[0]) / scale:.2e} of its scale in the first step")


@pytest.mark.parametrize("case_id,scheme", params(CASES, KNOWN_ENERGY, only_energy=True))
def test_energy_never_rises(case_id, scheme):
    """Every later step dissipates or keeps the energy (with test_energy_first_step: all)."""
    _, log = simulate_case(case_id, scheme)
    E, scale = np.array(log.energies), max(log.scales)
    dE = np.diff(E)[1:]
    up = np.nonzero(dE > ENERGY_TOL * scale)[0]
    assert up.size == 0, (
        f"energy rose in {up.size} of {dE.size} steps, first at step {up[0] + 2}, by up to "
        f"{dE.max() / scale:.2e} of its scale")
    assert E[-1] < E[0]  # and something was dissipated


# --------------------------------------------------------------------------- deposits

DEPOSITS = {  # id -> (scene, overrides)
    "surge-runout": ("surge-runout", ()),
    # given 10 s to stop, not the scene's 6 (and a snapshot at the end, after the stop):
    # hll2-rk2's last moving cell comes to rest at 5.95 s with the explicit ramp and at
    # 6.58 s with its implicit step (measured); what is checked is the rest after the
    # stop, not when it comes
    "granular-avalanche": ("granular-avalanche", tuple(DRY) + (("numerics.t_end", 10.0),
                                                              ("output.times", [10.0]))),
    "avalanche-45deg": ("granular-avalanche", CASE["slope-45deg-to-horizontal"].overrides),
    # less liquefied than the paper's run: a deposit on the runout pad
    "flume-body-0.5": (FLUME, ("pore_pressure.body=0.5",)),
}


@pytest.mark.parametrize("deposit,scheme", [
    pytest.param(d, s, id=f"{d}-{s}", marks=pytest.mark.xdist_group(kernel(*DEPOSITS[d], s)))
    for d in DEPOSITS for s in ALL_SCHEMES])
def test_deposit_ten_times_longer(deposit, scheme):
    """A deposit stepped on for ten times as long as it took to stop: not one bit changes.

    The early-stopped run's deposit must also equal the one stepped on to the end
    (the early stop claims a fixed point).
    """
    scene_name, overrides = DEPOSITS[deposit]
    ov = list(overrides) + [("numerics.scheme", scheme), ("numerics.early_stop", True)]
    first = simulate.run(load_scene(scene_name, ov), progress=lambda m: None)
    s = first.summary
    assert s["stopped"], f"did not stop within t_end = {s['t_end']} s"
    t_stop = s["t_stop"]
    t_end = 10.0 * t_stop
    # snapshots strictly after the stop (one at t_stop itself may be interpolated
    # inside the step that ends there)
    times = [t_stop * (1.0 + 9.0 * (k + 1) / 20) for k in range(20)]
    times[-1] = t_end
    long = simulate.run(load_scene(scene_name, list(overrides) + [
        ("numerics.scheme", scheme), ("numerics.early_stop", False),
        ("numerics.t_end", t_end), ("output.times", times)]), progress=lambda m: None)
    # stepped on to the end (a deposit of films at or below h_dry has no wave speed, and
    # then one step may cover it all)
    assert long.summary["status"] == "ok" and long.summary["t_stop"] == t_end
    assert np.all(long.velocity == 0.0)
    for k in range(len(times)):
        assert np.array_equal(long.depth[k], first.depth[-1]), (
            f"deposit differs from the early-stopped one at t = {times[k]:.4g} s by up to "
            f"{np.abs(long.depth[k] - first.depth[-1]).max():.3e} m")
    assert long.summary["mass"]["relative_error"] < MASS_TOL


# ------------------------------------------------------------- smooth in every input
# A Sobol study reads noise between neighbouring inputs as sensitivity.
# Each study input is swept with steps of 1/200 of its study range around a
# few points of the box (the precursor's aspect ratios among them), with every
# scheme at the default resolution; the largest second difference of each
# output along a sweep must be at most 1 % of the output's mean, and no
# arrival may beat solver.bounds.earliest_arrival.
SWEEP_POINTS = 7
SMOOTH_TOL = 0.01
SWEEPS = [("release.aspect_ratio", 0.17312769712880255), ("release.aspect_ratio", 0.1731),
          ("release.aspect_ratio", 0.3), ("material.phi_bed_deg", 28.0),
          ("material.phi_bed_deg", 25.0), ("material.phi_int_deg", 42.0),
          ("material.phi_int_deg", 38.0), ("pore_pressure.head", 0.0),
          ("pore_pressure.head", 0.2), ("pore_pressure.body", 0.9),
          ("pore_pressure.body", 0.6)]


# Found when the Lagrangian scheme joined the sweeps (measured, 200 elements):
# its peak depths at the gauges jitter along the inputs, second differences 1.15-2.31 % of
# the mean (release.aspect_ratio at 0.3 1.15 %, phi_bed at 28 and 25 deg 1.30 % and
# 1.55 %, phi_int at 42 deg 2.08 %, head at 0 2.27 %, body at 0.9 and 0.6 1.60 % and
# 2.31 %), the arrivals smooth.  Not the gauge's reading: the peak of the depth averaged
# over 0.1-0.5 m around the gauge jitters as much (phi_int at 42 deg, 33 m: 2.07-2.05 %;
# body at 0.6, 2 m: 1.9-1.4 %; measured), so it is in the solution, where the surge's head
# is a shock, the scheme's known weakness (Tai et al. 2002); the cause is not analysed
# further.  A study with this scheme would read that jitter as sensitivity.
_JITTER = ("the Lagrangian peak depths jitter by 1.15-2.31 % along the input (in the solution "
           "at the surge's head, not the gauge's reading; measured)")
KNOWN_ROUGH = {(k, x0, LAGRANGIAN): _JITTER for k, x0 in (
    ("release.aspect_ratio", 0.3), ("material.phi_bed_deg", 28.0),
    ("material.phi_bed_deg", 25.0), ("material.phi_int_deg", 42.0),
    ("pore_pressure.head", 0.0), ("pore_pressure.body", 0.9), ("pore_pressure.body", 0.6))}


def sweep_params():
    out = []
    for key, x0 in SWEEPS:
        for s in ALL_SCHEMES:
            why = KNOWN_ROUGH.get((key, x0, s))
            marks = [pytest.mark.xfail(strict=True, reason=why)] if why else []
            group = pytest.mark.xdist_group(kernel(CORNER_SCENE, tuple(CORNER_FIXED), s))
            out.append(pytest.param(key, x0, s, id=f"{key}={x0:g}-{s}", marks=marks + [group]))
    return out


@pytest.mark.parametrize("key,x0,scheme", sweep_params())
def test_outputs_smooth_in_inputs(key, x0, scheme):
    lo, hi = BOX.get(key, {"release.aspect_ratio": [0.1, 0.4]}.get(key, [0.0, 1.0]))
    step = (hi - lo) / 200.0
    start = min(max(x0 - step * (SWEEP_POINTS // 2), lo), hi - step * (SWEEP_POINTS - 1))
    arr, peak = [], []
    for j in range(SWEEP_POINTS):
        v = float(start + j * step)
        scene = load_scene(CORNER_SCENE, CORNER_FIXED + [(key, v), ("numerics.scheme", scheme)])
        r = simulate.run(scene, progress=lambda m: None)
        for gx, ta in zip(r.gauges, r.arrival, strict=True):
            assert math.isnan(ta) or ta >= earliest_arrival(scene, gx), (key, v, gx, ta)
        arr.append(r.arrival)
        peak.append(r.peak)
    for name, y in (("arrival_time", np.array(arr)), ("peak_depth", np.array(peak))):
        for k in range(y.shape[1]):
            col = y[:, k]
            assert np.all(np.isfinite(col)), (name, k, col)
            d2 = np.abs(col[2:] - 2 * col[1:-1] + col[:-2]).max() / abs(col.mean())
            assert d2 <= SMOOTH_TOL, (f"{name} at gauge {k}: second difference {100 * d2:.3g} % "
                                      f"of the mean along {key} from {start:g} by {step:g}: "
                                      f"{np.round(col, 5)}")
