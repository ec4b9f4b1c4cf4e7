"""The time stepper of Iverson's (1997) eq. (1), built for one scene's effects and scheme.

The equations (Iverson 1997, eq. 1, doi:10.1029/97RG00426), for the depth h
normal to the bed, the momentum q = h v and, in the material frame, the
pore-pressure tracer lam h, on a bed of slope th(x) and curvature kappa(x):

    h_t      + (h v)_x     = 0
    (h v)_t  + (h v^2)_x   = - g cos(th) h [k ((1 - lam) h)_x + (lam h)_x]    longitudinal stress
                             + g sin(th) h                                      gravity
                             - g_n (1 - lam) tan(phi_bed) h sgn(v)              Coulomb friction
                             - nu v / h                                         viscous drag
    (lam h)_t + (lam h v)_x = - (pi^2/4) D / h^2 (lam h - lam_hyd h)            consolidation
                                                         (an excess over lam_hyd only)

with g_n = g cos(th) + kappa v^2, nu = v_f (m + 2) mu / rho and k between the
active and passive coefficients k_a, k_p by the strain rate v_x (eq. 1c; a
ramp over EP_RATE, physics.earth_k).  In the flow frame lam is a profile laid
over the flow's extent; in the material frame it is carried, lam = (lam h) / h.
The stress splits, with beta = g cos(th) (k (1 - lam) + lam), into a pressure
gradient beta (h^2 / 2)_x and a source -g cos(th) (1 - k) h^2 lam_x.

The semi-discrete system (LeVeque 2002, Finite Volume Methods for Hyperbolic
Problems: finite volumes, limiters, approximate Riemann solvers, source terms):
cell averages H_i, Q_i, M_i (= lam h) of cells of width dx; face i lies
between cells i - 1 and i, and each cell reads its west face i and its east
face i + 1 (the code's names in brackets):

    dH_i/dt = -(FH_{i+1} - FH_i) / dx                                 [fhs, row W_FH]
    dQ_i/dt = -[(FA_{i+1} - FA_i) + beta_i (PW_{i+1} - PW_i)] / dx    [fad W_FADV, pws W_PW,
                                                                       beta W_BETA]
              + g sin(th_i) H_i                                       [gravity: new_momenta]
              - g cos(th_i) (1 - k_i) H_i^2 lam_x,i                   [src; k W_K, dlam W_DLAM
                                                                       = lam_x 2 dx]
              + ramp_i                                                [ramp: the stress's
                                                                       response to v_x]
              + R_i                                                   [resistance: friction,
                                                                       drag]
    dM_i/dt = -(FM_{i+1} - FM_i) / dx - C_i                           [fms W_FM; C_i: drain]

where (FH, FA, PW) is the HLL flux (Harten, Lax & van Leer 1983;
``physics.hll_face``) split into an advective part and a pressure weight, so
that each cell multiplies the pressure difference by its own beta_i (the
earth-pressure coefficient multiplies the gradient and is not differentiated),
on the face values of a minmod-limited linear reconstruction (``face_values``:
``reconstruct``, or the Hancock predictor ``predict``); FM = FH lam_face.
Between two cells at rest the face carries no mass and no numerical diffusion
(``physics.rest_face``).  A speed cap (``resist``) bounds |v| by the fastest
signal that can reach the cell, |v| + 2 sqrt(beta h) of the neighbours plus
what gravity and the source add over the stage.

In time (the scheme, options.SCHEMES): one MUSCL-Hancock stage (van Leer
1984, doi:10.1137/0905001; ``hll1`` with zero slopes, the default ``hll2``),
its sources at the mid-step depth (H^n + H^{n+1}) / 2; or two stages of SSP-RK2
(Shu & Osher 1988, doi:10.1016/0021-9991(88)90177-5; ``hll2-rk2``).  In every
stage: the explicit fluxes and sources (``new_depths``, ``new_momenta``), then
the ramp by linearised backward Euler (:mod:`solver.kernels.ramp`), then
friction and drag, implicit and last, so that they see every other force
(``resist_all``, ``resistance``).  Consolidation is a Lie splitting after each
step: the exact exponential over dt at each cell's depth (``drain``,
``physics.consolidate``), moving no mass and no momentum.

How the code is laid out.  :func:`make_stepper` is a factory: the effects a
scene calls for, its scheme, its pore-pressure frame and whether it has a
gate become frozen booleans (a :class:`Choice`) captured by the functions the
factories below define, so ``if VISCOUS:`` tests a compile-time constant and
numba drops the branch that is not taken: an effect that is off is not in the
compiled code (tests/test_kernels.py reads the LLVM IR).  The code that runs
is the code below; nothing is generated.  The factories, in the order a stage
calls them:

* :func:`make_resistance`: friction, drag and the speed cap of one cell;
* :func:`make_cells`: the cells' velocity, lam, beta, k and signal speeds
  (``cell_coefficients``), a new state's tally, and consolidation;
* :func:`make_gate`: the gate's opening and the blend of its face with a wall;
* :func:`make_faces`: the face values and fluxes;
* :func:`make_update`: the new depths and momenta of a stage;
* :func:`make_stages`: a stage (``sweep``) and the two-stage average;
* :func:`make_entry_points`: ``coefficients`` and ``advance``, the time loop;
* the gauges, hydrographs and snapshots, which depend on no choice, are
  :mod:`solver.kernels.record`'s, compiled and cached once for every choice.

Details of the discretisation:

* The material-frame tracer moves with the mass flux, lam at each face from
  the same limited reconstruction as the depth (``lam_face``).
* The gate (``release.gate``, switch ``GATE``): the face at x = 0 (c.gate_face)
  is a blend of the open face and a wall by the opening fraction f(t)
  (``gate_fraction``): its mass and tracer fluxes are f times the open
  face's, and each of its two cells sees the momentum flux f (open) +
  (1 - f) (its own reflective wall: the HLL flux against its mirror state,
  which carries no mass).  The open face's values stay in the face rows,
  which both cells read; each cell's difference to its blend is a row of
  its own (W_GATE, 0 but at the two gate cells) that the momentum update
  subtracts (``gate_blend``).  f is taken at mid-step for the one-stage
  Hancock step (in both stages of its two-stage step from rest) and at
  each stage's time, t and t + dt, for SSP-RK2.  With f = 1 nothing is
  changed, so a gate open from t = 0 is the run without one, to the bit;
  the early stop waits until the gate is fully open.  Without a gate the
  switch is off and none of this is compiled.
* Curvature (``physics.normal_acceleration``) enters the normal stress of
  the friction only, not the pressure's g cos(th) (the model's limits).
* A one-stage scheme takes a step from complete rest with two stages (Heun):
  from rest every face is a rest face, so one stage would accelerate cells
  without moving mass.
* Only cells within two of the wet region are updated.  A one-stage step
  writes its result into a spare state, which then swaps with the state
  (no pass copies it back); what the next step needs of a new state (wet
  range, largest depth, whether anything moves) is tallied right after it
  is made (``checked_tally``, ``wet_summary``).

How the pieces are compiled, and why (numba 0.68, measured): the two entry
points, ``advance`` and ``coefficients`` of the returned :class:`Stepper`,
are ``njit(cache=True)`` closures; numba's cache key holds a closure's
bytecode and the pickled values it captures, so each choice has its own
cached machine code that a new process (a dask worker) loads.  The pieces
they call are ``register_jitable`` closures, compiled into their caller: an
njit closure that captured another njit closure never hit the cache (a
dispatcher pickles with a per-process uuid), and first-class function
arguments recompile in every process.  For the same reason the pieces reach
module-level numba functions through their module (``physics.minmod``,
``record.observe``), which pickles by name.  numba's cache does not follow
calls into other files, so :data:`SOURCE_DIGEST`, a hash of every kernel
source file, is captured by the entry points: an edit of any of them is a
new key.

How a stage runs, and why (measured): as passes over the wet range, each a
loop that writes rows of the work array and carries nothing from one cell to
the next, so that LLVM vectorises it: the cells' velocity and pore-pressure
ratio (``cell_state``), their coefficients and signal speeds (``cell_terms``),
the face values (``face_values``), the face fluxes (``face_fluxes``), the new
depths and momenta (``new_depths``, ``new_momenta``), the ramp's implicit step
run by run and friction (``resist_all``), and the new state's flags.  What
keeps a loop scalar is kept out of it: a running maximum (``physics.largest``,
a vectorised maxnum reduction, is taken apart), a sum's chain of dependent
additions (``wet_mass`` adds in four chains, ``physics.mass_sum``), an early
exit (the scans for the wet range and for a bad cell), and any call: the
per-cell pieces (``point``) and the point-wise plug-ins (:mod:`physics`)
are inlined by LLVM, and min, max and sqrt are compare-and-select and LLVM
intrinsics (``physics.fmin``, ``fmax``, ``sqrt``: numba's builtins are calls).
Every cell's arithmetic is the IEEE value of the expressions as written
(fast-math nsz only: physics.FASTMATH), so a change of layout that computes
the same expressions gives the same outputs to the bit
(benchmarks/kernel_bits.py checks that); benchmarks/bare_kernel.py compares
the speed with a bare MUSCL-Hancock kernel.
"""
from __future__ import annotations

import hashlib
import math
from collections import namedtuple
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

from numba import njit
from numba.extending import register_jitable

from solver.kernels import grid, physics, ramp, record
from solver.kernels.layout import (
    B_COS,
    B_KAPPA,
    B_SIN,
    B_X,
    DEPTH,
    EXTENT_FRACTION,
    F_CLIP,
    F_DT,
    F_OUT,
    F_T,
    I_CELLS,
    I_FAIL,
    I_HI,
    I_LO,
    I_STATUS,
    I_STEPS,
    MOMENTUM,
    ST_EMPTY,
    ST_FAILED,
    ST_STEPS,
    ST_STOPPED,
    ST_TIME,
    STAGE_NEGATIVE,
    STAGE_NONFINITE,
    STAGE_OK,
    TRACER,
    W_BETA,
    W_C,
    W_CS,
    W_DLAM,
    W_EPA,
    W_FADV,
    W_FH,
    W_FM,
    W_GATE,
    W_H1,
    W_H2,
    W_HE,
    W_HW,
    W_K,
    W_LAM,
    W_M1,
    W_M2,
    W_PW,
    W_Q1,
    W_Q2,
    W_S,
    W_V,
    W_VCAP,
    W_VE,
    W_VW,
)
from solver.kernels.options import EFFECTS, FRAMES, SCHEMES

K_NEIGHBOUR = 1.0e-2      # a neighbour thinner than this fraction does not set k (ramp to 2x)
NEG_TOL = 1.0e-14         # negative depths above -NEG_TOL * max h are round-off
MAX_HALVINGS = 20         # a step whose stage gives a negative depth is halved at most this often

#: the entry points' compile options; the pieces take the same, less the cache
JIT = physics.JIT
PIECE = {k: v for k, v in JIT.items() if k not in ("cache", "nogil")}
piece = register_jitable(**PIECE)


def named(fn, tag: str):
    """``fn`` with ``tag`` (a kernel's choice of effects, scheme, frame) appended to its name.

    numba names a compiled function's symbol after its qualified name and a
    counter of the process that compiled it.  Every choice's closures have
    the same qualified names, so machine code cached by two processes could
    carry the same symbol for different code, and loaded into one process
    one choice's entry point then called another's pieces (found by the
    Lagrangian kernel's tests: liquefied-viscous, cached alone, ran without
    its drag once a dam break's kernel was loaded beside it, arriving at 2 m
    at 1.30 s instead of 4.23 s; the finite-volume kernels, named the same
    way, failed six tests on a long-used cache and passed on a fresh one).
    With the tag each choice's symbols, and its cache files, are its own.
    """
    fn.__qualname__ = fn.__qualname__ + tag
    fn.__name__ = fn.__name__ + tag
    return fn


def choice_tag(*names) -> str:
    """The tag (:func:`named`) of a kernel built for ``names`` (effects, scheme, frame)."""
    return "__" + "_".join(str(n).replace("-", "_") for n in names)


#: a per-cell piece (called in a pass's loop, on plain floats): compiled as a piece is;
#: LLVM inlines it into the loop (physics says why numba does not)
point = piece


#: the two decorators as the tagged ones (decorators) call them
_as_piece = piece
_as_point = point


def decorators(tag: str):
    """(piece, point, entry_point): the decorators of one choice's functions, each of which
    also names the function after the choice (:func:`named`)."""

    def tagged_piece(fn):
        return _as_piece(named(fn, tag))

    def tagged_point(fn):
        return _as_point(named(fn, tag))

    def entry_point(fn):
        return njit(**JIT)(named(fn, tag))

    return tagged_piece, tagged_point, entry_point

_HERE = Path(__file__).resolve().parent
#: every file whose code is compiled into a stepper (see the module header)
SOURCE_DIGEST = hashlib.sha256(b"".join(
    (_HERE / f).read_bytes() for f in ("stepper.py", "physics.py", "ramp.py", "grid.py",
                                       "layout.py", "record.py"))).hexdigest()[:16]


@dataclass(frozen=True)
class Stepper:
    """The compiled time stepper for one (effects, scheme, frame).

    ``advance`` and ``coefficients`` are the compiled entry points (see
    :func:`make_stepper`); ``fill_ghosts`` and ``gauge_depth`` are the
    switch-free pieces of :mod:`solver.kernels.grid`.
    """

    effects: frozenset
    scheme: str
    frame: str
    advance: object
    coefficients: object
    gate: bool = False
    fill_ghosts: object = grid.fill_ghosts
    gauge_depth: object = grid.gauge_depth


#: a kernel's choice as the constants its functions test (frozen: numba folds them), and
#: the tag its functions are named with (:func:`named`)
Choice = namedtuple("Choice", [
    "bed_friction", "pore_pressure", "earth_pressure", "viscous", "curvature",
    "second_order",    # limited-linear reconstruction (else piecewise constant)
    "hancock",         # one MUSCL-Hancock stage; else SSP-RK2
    "material_frame", "flow_frame",  # where lam lives (with pore pressure only)
    "consolidation",   # (material frame only: checked_choice)
    "gate",            # the face at x = 0 is a gate that opens (release.gate)
    "tag",
])


def choice(effects: frozenset, scheme: str, frame: str, gate: bool) -> Choice:
    """The :class:`Choice` of a checked (effects, scheme, frame, gate)."""
    pore = "pore_pressure" in effects
    second_order, integrator = SCHEMES[scheme]
    material = pore and frame == "material"
    # (a kernel without a gate keeps the tag, and so the names and code, it had before)
    tag = choice_tag(*sorted(effects), scheme, frame, *(("gate",) if gate else ()))
    return Choice(bed_friction="bed_friction" in effects, pore_pressure=pore,
                  earth_pressure="earth_pressure" in effects, viscous="viscous" in effects,
                  curvature="curvature" in effects, second_order=second_order,
                  hancock=integrator == "hancock", material_frame=material,
                  flow_frame=pore and not material,
                  consolidation="consolidation" in effects and material, gate=bool(gate),
                  tag=tag)


_made: dict = {}

def checked_choice(effects, frame: str) -> tuple:
    """(frozenset of effects, frame) after checking the names; the frame is "flow"
    without pore pressure (it then changes nothing), so one compiled kernel serves both."""
    effects = frozenset(effects)
    unknown = effects.difference(EFFECTS)
    if unknown:
        raise ValueError(f"unknown effects {sorted(unknown)}; allowed: {list(EFFECTS)}")
    if frame not in FRAMES:
        raise ValueError(f"unknown pore-pressure frame {frame!r}; allowed: {list(FRAMES)}")
    if "consolidation" in effects and not ("pore_pressure" in effects and frame == "material"):
        # lam evolves only where the mass carries it (the scene says so first: schema)
        raise ValueError("consolidation needs pore_pressure in the material frame")
    return effects, (frame if "pore_pressure" in effects else "flow")


def make_stepper(effects, scheme: str, frame: str = "flow", gate: bool = False) -> Stepper:
    """The time stepper that computes exactly ``effects`` with ``scheme``.

    Parameters
    ----------
    effects : iterable of str
        Names from :data:`solver.kernels.options.EFFECTS`.
    scheme : str
        A key of :data:`solver.kernels.options.SCHEMES`.
    frame : str
        The pore-pressure frame, ``"flow"`` or ``"material"`` (ignored without
        ``pore_pressure``).
    gate : bool
        Whether the scene has a gate (``release.gate``) that the face at
        ``Constants.gate_face`` blends with a wall; its own compiled kernel.

    Returns
    -------
    Stepper
        Made once per process for each choice; numba compiles it on first use
        or loads it from its cache.
    """
    if scheme not in SCHEMES:
        raise ValueError(f"unknown scheme {scheme!r}; allowed: {list(SCHEMES)}")
    effects, frame = checked_choice(effects, frame)
    key = (effects, scheme, frame, bool(gate))
    if key not in _made:
        _made[key] = _build(*key)
    return _made[key]


def make_resistance(ch: Choice, point):
    """Friction, drag and the speed cap of one cell (the implicit, last part of a stage)."""
    BED_FRICTION = ch.bed_friction
    PORE_PRESSURE = ch.pore_pressure
    VISCOUS = ch.viscous
    CURVATURE = ch.curvature

    @point
    def basal_friction(v, lam, cos_t, kappa, g, tan_phi):
        """Coulomb friction's deceleration per unit depth, g_n (1 - lam) tan(phi_bed) (m/s2)."""
        if CURVATURE:
            gn = physics.normal_acceleration(g, cos_t, kappa, v)
        else:
            gn = g * cos_t
        if PORE_PRESSURE:
            return gn * (1.0 - lam) * tan_phi
        return gn * tan_phi

    @point
    def resistance(qs, h, dt, v, lam, cos_t, kappa, g, tan_phi, nu):
        """Momentum after friction and drag over dt, both implicit (physics.coulomb, viscous_drag).

        ``qs`` is the momentum from every other force, ``h`` the depth it
        divides by (1 for a velocity), ``v`` and ``lam`` the cell's velocity
        and pore-pressure ratio at the step's start, ``nu`` the viscous
        coefficient (m2/s; for a velocity, divided by h^2).
        """
        qq = qs
        if BED_FRICTION:
            qq = physics.coulomb(qq, h, dt, basal_friction(v, lam, cos_t, kappa, g, tan_phi))
        if VISCOUS:
            qq = physics.viscous_drag(qq, h, dt, nu)
        return qq

    @point
    def resist(qs, hn, vcap, v, lam, cos_t, kappa, c, dt):
        """Momentum (m2/s) of a cell of new depth hn after friction, drag and the speed cap.

        qs is its momentum from every other force of the stage; vcap its speed
        cap (m/s, update); v, lam its velocity and pore-pressure ratio at the
        stage's start, cos_t and kappa its bed.  0 in a cell at or below h_dry.
        """
        qq = resistance(qs, hn, dt, v, lam, cos_t, kappa, c.g, c.tan_phi, c.nu)
        if abs(qq) > vcap * hn:
            qq = vcap * hn if qq > 0.0 else -vcap * hn
        return 0.0 if hn <= c.h_dry else qq

    return SimpleNamespace(resistance=resistance, resist=resist)


def make_cells(ch: Choice, piece, point):
    """The cells' coefficients, a new state's tally, and consolidation."""
    PORE_PRESSURE = ch.pore_pressure
    EARTH_PRESSURE = ch.earth_pressure
    HANCOCK = ch.hancock
    FLOW_FRAME = ch.flow_frame

    @point
    def frame_lam(h, lh, x, i, x_front, inv_length, c):
        """The pore-pressure ratio lam of cell i in the scene's frame.

        Flow frame: the profile over the extent whose front is x_front and
        whose inverse length is inv_length (physics.flow_frame_profile).
        Material frame: carried by the mass, lam = (lam h) / h.
        """
        if FLOW_FRAME:
            s = (x_front - x[i]) * inv_length
            s = physics.fmin(physics.fmax(s, 0.0), 1.0)
            return physics.flow_frame_lambda(s, c.lam_head, c.lam_body, c.head_fraction,
                                             c.ramp_fraction)
        if h[i] > c.h_dry:
            return physics.fmin(physics.fmax(lh[i] / h[i], 0.0), 1.0)
        return 0.0

    @piece
    def wet_mass(h, a, b):
        """The sum of the depths of cells a..b (m) where the flow-frame extent needs it, else 0.

        physics.mass_sum, one fixed order (also for a new state,
        :func:`wet_summary`), so the extent (physics.flow_frame_extent) sees the
        same number whichever pass computed it.
        """
        if FLOW_FRAME:
            return physics.mass_sum(h, a, b)
        return 0.0

    @piece
    def cell_state(h, q, lh, v, lam, x, c, lo, hi, x_front, inv_length):
        """Velocity (row W_V) and pore-pressure ratio (W_LAM) of cells lo..hi.

        A pass of its own, with no value carried from cell to cell, so that
        LLVM vectorises it (as every pass below that writes a row).
        """
        h_dry = c.h_dry
        for i in range(lo, hi + 1):
            grid.assume(i >= 0)
            v[i] = physics.desingularise(h[i], q[i], h_dry)
            if PORE_PRESSURE:
                lam[i] = frame_lam(h, lh, x, i, x_front, inv_length, c)

    @piece
    def cell_terms(h, v, lam, beta, kk, dlam, epa, csig, cspeed, cos_t, c, lo, hi, inv2dx):
        """Pressure coefficient, earth-pressure terms and signal speeds of cells lo+1..hi-1.

        Rows W_BETA, W_K, W_DLAM, W_EPA; the signal speed |v| + 2 sqrt(beta h)
        for the update's speed cap (W_C) and, with the Hancock step, the cell
        speed |v| + sqrt(beta h) (W_CS) whose largest value sets dt.
        """
        h_dry = c.h_dry
        g = c.g
        for i in range(lo + 1, hi):
            grid.assume(i >= 1)
            hc = h[i]
            vc = v[i]
            if EARTH_PRESSURE:
                # the strain rate from the neighbours, each weighted by its depth
                wl = physics.neighbour_weight(h[i - 1], hc, K_NEIGHBOUR, h_dry)
                wr = physics.neighbour_weight(h[i + 1], hc, K_NEIGHBOUR, h_dry)
                dvl = (vc - v[i - 1]) * wl
                dvr = (v[i + 1] - vc) * wr
                if PORE_PRESSURE:
                    # lam_x 2 dx for the pore-pressure source (predictor and
                    # update), with the same weights
                    lc = lam[i]
                    dl = (lc - lam[i - 1]) * wl + (lam[i + 1] - lc) * wr
                    dlam[i] = dl if hc > h_dry else 0.0
                k = physics.earth_k((dvl + dvr) * inv2dx, physics.EP_RATE, c.k_a, c.k_p)
                kk[i] = k
                if PORE_PRESSURE:
                    bc = g * cos_t[i] * (k * (1.0 - lam[i]) + lam[i])
                    solid = 1.0 - lam[i]
                else:
                    bc = g * cos_t[i] * k
                    solid = 1.0
                # Inside the ramp the stress g cos(th) (1 - lam) k h^2 / 2 grows with
                # the compression rate -v_x: a diffusion of v that the explicit step
                # cannot take at the Courant step (solver.kernels.ramp), weighted by a
                # window continuous in the strain rate and 0 at rest (ramp_window).
                psi = physics.ramp_window((dvl + dvr) * inv2dx, physics.EP_RATE)
                ea = 0.5 * g * cos_t[i] * solid * hc * hc * (c.k_p - c.k_a) / physics.EP_RATE * psi
                epa[i] = ea if psi > 0.0 else 0.0
            else:
                bc = g * cos_t[i]
            beta[i] = bc
            # one sqrt per cell for the wave speed and the speed cap (h >= 0:
            # a stage clips negative depths to 0)
            ci = physics.sqrt(bc * hc)
            csig[i] = abs(vc) + 2.0 * ci
            if HANCOCK:
                cspeed[i] = abs(vc) + ci

    @piece
    def cell_coefficients(h, q, lh, w, bed, c, a, b, mass):
        """Velocity, pore-pressure ratio and pressure coefficient of cells a-2..b+2.

        Also each cell's signal speed |v| + 2 sqrt(beta h) (row W_C, cells
        a-1..b+1) for the update's speed cap.  ``mass`` is the state's
        :func:`wet_mass` over a..b (which the pass that made the state
        tallied).  Returns the largest cell speed |v| + sqrt(beta h) (m/s) with
        the Hancock step (which needs it before the fluxes), else 0.
        """
        x = bed[B_X]
        lo = a - 2
        hi = b + 2
        x_front = 0.0
        inv_length = 0.0
        if FLOW_FRAME:
            # Pore pressure laid over the flow's current extent (Iverson 1997, flume
            # run; physics.flow_frame_profile, the same arithmetic).
            x_tail, x_front = physics.flow_frame_extent(h, x, a, b, mass, EXTENT_FRACTION)
            inv_length = 1.0 / max(x_front - x_tail, x[3] - x[2])
        grid.assume(lo >= 0)  # a >= 2 (see grid.assume)
        cell_state(h, q, lh, w[W_V], w[W_LAM], x, c, lo, hi, x_front, inv_length)
        cspeed = w[W_CS]
        cell_terms(h, w[W_V], w[W_LAM], w[W_BETA], w[W_K], w[W_DLAM], w[W_EPA], w[W_C], cspeed,
                   bed[B_COS], c, lo, hi, 0.5 / (x[3] - x[2]))
        # the largest in a pass of its own: a running maximum keeps LLVM from
        # vectorising the loop it is in
        if HANCOCK:
            return physics.largest(cspeed, lo + 1, hi - 1)
        return 0.0

    @point
    def empty_tally(a, b):
        """The summary (:func:`checked_tally`) of no cells of the range a..b."""
        return False, False, b + 1, a - 1, 0.0, 0.0

    @piece
    def wet_summary(hn, a, b):
        """(lo, hi, h_scale, mass) of a new state's depths hn over cells a..b.

        The first and last wet cells (h > 0; b + 1 and a - 1 if none: the wet
        range grows by at most one cell a step, CFL <= 1), the largest depth
        (m) and the :func:`wet_mass` (m), which the next step needs.
        """
        lo = b + 1
        for i in range(a, b + 1):
            if hn[i] > 0.0:
                lo = i
                break
        hi = a - 1
        for i in range(b, lo - 1, -1):
            if hn[i] > 0.0:
                hi = i
                break
        return lo, hi, physics.largest(hn, a, b), wet_mass(hn, a, b)

    @piece
    def checked_tally(h, hn, qn, a, b):
        """(first non-finite cell or -1, the summary of the new state hn, qn over a..b).

        A new state's summary is what the next step needs: (moving, changed,
        lo, hi, h_scale, mass): whether any cell moves, whether any depth
        changed from h, and :func:`wet_summary`; :func:`empty_tally` after a
        non-finite cell.  The flags in one pass that LLVM vectorises; the cell
        at fault is looked for only if there is one.
        """
        bad = False
        changed = False
        moving = False
        for i in range(a, b + 1):
            grid.assume(i >= 2)
            hh = hn[i]
            qq = qn[i]
            finite = (abs(qq) < 1.0e300) & (hh < 1.0e300)
            bad |= not finite
            changed |= hh != h[i]
            moving |= qq != 0.0
        if bad:
            for i in range(a, b + 1):
                if not (abs(qn[i]) < 1.0e300 and hn[i] < 1.0e300):
                    return i, empty_tally(a, b)
        lo, hi, h_scale, mass = wet_summary(hn, a, b)
        return -1, (moving, changed, lo, hi, h_scale, mass)

    @piece
    def drain(h, lh, a, b, c, dt):
        """Consolidation over the step on cells a..b of the new state (lh in place).

        The excess of each wet cell's lam over hydrostatic relaxes at its own
        depth by the exact solution over dt (physics.consolidate), after the
        step's fluxes: a splitting that leaves mass and momentum as they are.
        Returns whether any tracer changed (a state whose lam still relaxes is
        not at rest for good: the early stop waits for it).
        """
        changed = False
        h_dry = c.h_dry
        for i in range(a, b + 1):
            grid.assume(i >= 2)
            hh = h[i]
            if hh > h_dry:
                old = lh[i]
                new = physics.consolidate(old, hh, c.lam_hydrostatic, c.consolidation_rate, dt)
                lh[i] = new
                changed |= new != old
        return changed

    return SimpleNamespace(wet_mass=wet_mass, cell_coefficients=cell_coefficients,
                           empty_tally=empty_tally, wet_summary=wet_summary,
                           checked_tally=checked_tally, drain=drain)


def make_gate(ch: Choice, piece, point):
    """The gate's opening fraction and the blend of its face with a wall (called only with GATE)."""
    MATERIAL_FRAME = ch.material_frame

    @point
    def gate_fraction(t, c):
        """The gate's opening fraction f at time t (s) (called only with GATE).

        clip((t - start) / duration, 0, 1), a jump at start for a duration of
        0; exactly 1 once the gate is open.
        """
        if c.gate_duration > 0.0:
            return physics.fmin(physics.fmax((t - c.gate_start) / c.gate_duration, 0.0), 1.0)
        return 1.0 if t >= c.gate_start else 0.0

    @piece
    def gate_blend(w, c, a, b, fg):
        """The gate's face (c.gate_face) as f = fg of the open face and 1 - f of a wall.

        The mass and tracer fluxes become f times the open face's.  The open
        face's momentum flux stays in fad and pws, which both cells read; each
        gate cell's correction to its blend, (1 - f) (its wall's flux less the
        open one's, with its own beta), goes into its gcorr (row W_GATE), which
        new_momenta subtracts: the upslope cell's wall is the HLL flux against
        its mirror state (hl, -vl), the downslope cell's against (hr, -vr);
        neither moves mass.  The face's wave speed is the largest of the three
        (a wave reflected at a closed gate sets dt).  Nothing changes at f = 1.
        """
        beta = w[W_BETA]
        hw = w[W_HW]
        vw = w[W_VW]
        he = w[W_HE]
        ve = w[W_VE]
        fhs = w[W_FH]
        fad = w[W_FADV]
        pws = w[W_PW]
        fms = w[W_FM]
        fspeed = w[W_S]
        gcorr = w[W_GATE]
        g = c.gate_face
        gcorr[g - 1] = 0.0
        gcorr[g] = 0.0
        if fg >= 1.0 or g < a or g > b + 1:
            return
        h_dry = c.h_dry
        hl = he[g - 1]
        vl = ve[g - 1]
        hr = hw[g]
        vr = vw[g]
        _, fal, pwl, sl = physics.hll_face(hl, vl, hl, -vl, beta[g - 1], h_dry)
        _, far, pwr, sr = physics.hll_face(hr, -vr, hr, vr, beta[g], h_dry)
        shut = 1.0 - fg
        fa = fad[g]
        pw = pws[g]
        # cell g - 1 has the face on its east (its update subtracts the east flux),
        # cell g on its west (it adds the west flux)
        gcorr[g - 1] = shut * ((fal - fa) + beta[g - 1] * (pwl - pw))
        gcorr[g] = -shut * ((far - fa) + beta[g] * (pwr - pw))
        fhs[g] = fg * fhs[g]
        if MATERIAL_FRAME:
            fms[g] = fg * fms[g]
        fspeed[g] = physics.fmax(physics.fmax(fspeed[g], sl), sr)

    return SimpleNamespace(gate_fraction=gate_fraction, gate_blend=gate_blend)


def make_faces(ch: Choice, piece, point, res, gate):
    """The face values (reconstruction or Hancock predictor) and the face fluxes."""
    PORE_PRESSURE = ch.pore_pressure
    EARTH_PRESSURE = ch.earth_pressure
    SECOND_ORDER = ch.second_order
    HANCOCK = ch.hancock
    MATERIAL_FRAME = ch.material_frame
    GATE = ch.gate
    resistance = res.resistance
    gate_blend = gate.gate_blend

    @point
    def slope(d_minus, d_plus):
        """The limited slope (per cell) from the differences to the two neighbours."""
        if SECOND_ORDER:
            return physics.minmod(d_minus, d_plus)
        return 0.0

    @point
    def reconstruct(h, v, i, h_dry):
        """Limited-linear depth and velocity at the west and east faces of cell i.

        Face depths lie between neighbouring cell depths, so they are never
        negative; velocity slopes ignore dry neighbours.
        """
        sh = slope(h[i] - h[i - 1], h[i + 1] - h[i])
        if h[i] > h_dry:
            dl = v[i] - v[i - 1] if h[i - 1] > h_dry else 0.0
            dr = v[i + 1] - v[i] if h[i + 1] > h_dry else 0.0
            sv = slope(dl, dr)
            return h[i] - 0.5 * sh, v[i] - 0.5 * sv, h[i] + 0.5 * sh, v[i] + 0.5 * sv
        return h[i] - 0.5 * sh, 0.0, h[i] + 0.5 * sh, 0.0

    @point
    def predict(h, v, beta, lam, kk, dlam, sin_t, cos_t, kappa, c, i, hdt, hdx):
        """MUSCL-Hancock: face values of cell i advanced by half a step.

        The primitive equations h_t = -(v h_x + h v_x), v_t = -(v v_x + beta h_x)
        - g cos(th) (1 - k) h lam_x + g sin(th) move the limited-linear face
        values by hdt = dt / 2 (the lam_x term, with earth and pore pressure, is
        the update's cell source divided by h, with the same gradient); friction
        and drag act on the predicted velocity as in the update (a projection),
        so a cell that friction holds predicts no motion.  If a predicted face
        depth would be negative the cell falls back to first order.
        """
        h_dry = c.h_dry
        sh = slope(h[i] - h[i - 1], h[i + 1] - h[i])
        hc = h[i]
        if hc <= h_dry:
            return hc - 0.5 * sh, 0.0, hc + 0.5 * sh, 0.0
        vc = v[i]
        dl = vc - v[i - 1] if h[i - 1] > h_dry else 0.0
        dr = v[i + 1] - vc if h[i + 1] > h_dry else 0.0
        sv = slope(dl, dr)
        hs = hc - hdx * (vc * sh + hc * sv)
        vs = vc - hdx * (vc * sv + beta[i] * sh) + hdt * c.g * sin_t[i]
        if EARTH_PRESSURE and PORE_PRESSURE:
            vs -= hdx * c.g * cos_t[i] * (1.0 - kk[i]) * hc * 0.5 * dlam[i]
        vs = resistance(vs, 1.0, hdt, vc, lam[i], cos_t[i], kappa[i],
                        c.g, c.tan_phi, c.nu / (hc * hc))
        hw = hs - 0.5 * sh
        he = hs + 0.5 * sh
        if hw < 0.0 or he < 0.0:
            return hc, vc, hc, vc
        return hw, vs - 0.5 * sv, he, vs + 0.5 * sv

    @point
    def lam_face(h, v, lam, i, side, h_dry, hdx):
        """The tracer's ratio lam at the east (side 1) or west (side -1) face of cell i.

        The same limited-linear reconstruction as the depth (dry neighbours give
        no slope, as for the velocity), moved half a step by lam_t = -v lam_x
        in the Hancock step (hdx = dt / (2 dx); 0 for SSP-RK2): with |v| dt <= dx
        the value lies between the cell's and its neighbour's, so in [0, 1], and
        a dry head stays dry as long as its own cells are dry.
        """
        lc = lam[i]
        dl = lc - lam[i - 1] if h[i - 1] > h_dry else 0.0
        dr = lam[i + 1] - lc if h[i + 1] > h_dry else 0.0
        face = lc + slope(dl, dr) * (0.5 * side - hdx * v[i])
        return lc if h[i] <= h_dry else face

    @point
    def cell_faces(h, v, beta, lam, kk, dlam, sin_t, cos_t, kappa, c, i, hdt, hdx):
        """Depth and velocity at the west and east faces of cell i (predict or reconstruct)."""
        if HANCOCK:
            return predict(h, v, beta, lam, kk, dlam, sin_t, cos_t, kappa, c, i, hdt, hdx)
        return reconstruct(h, v, i, c.h_dry)

    @piece
    def face_values(h, w, bed, c, a, b, hdt, hdx):
        """Depth and velocity at the west (rows W_HW, W_VW) and east (W_HE, W_VE) faces of
        cells a-1..b+1, from the cells' coefficients in w; hdt = dt / 2, hdx = dt / (2 dx)."""
        v = w[W_V]
        beta = w[W_BETA]
        lam = w[W_LAM]
        kk = w[W_K]
        dlam = w[W_DLAM]
        hw = w[W_HW]
        vw = w[W_VW]
        he = w[W_HE]
        ve = w[W_VE]
        sin_t = bed[B_SIN]
        cos_t = bed[B_COS]
        kappa = bed[B_KAPPA]
        for i in range(a - 1, b + 2):
            grid.assume(i >= 1)
            hw_, vw_, he_, ve_ = cell_faces(h, v, beta, lam, kk, dlam, sin_t, cos_t, kappa, c, i,
                                            hdt, hdx)
            hw[i] = hw_
            vw[i] = vw_
            he[i] = he_
            ve[i] = ve_

    @piece
    def face_fluxes(h, q, w, c, a, b, lhdx, fg):
        """The fluxes at faces a..b+1 (rows W_FH, W_FADV, W_PW, W_FM); returns the largest speed.

        Face f lies between cells f - 1 and f; between two cells at rest
        physics.rest_face, else physics.hll_face.  Face 2 is the upslope wall:
        nothing crosses it.  With a gate, its face is then blended with a wall
        by its opening fraction fg (gate_blend, into row W_GATE).  The face
        values are face_values', the cells' coefficients cell_coefficients'
        (both in w); lhdx moves the tracer's face values (lam_face).
        """
        v = w[W_V]
        lam = w[W_LAM]
        beta = w[W_BETA]
        hw = w[W_HW]
        vw = w[W_VW]
        he = w[W_HE]
        ve = w[W_VE]
        fhs = w[W_FH]
        fad = w[W_FADV]
        pws = w[W_PW]
        fms = w[W_FM]
        fspeed = w[W_S]
        h_dry = c.h_dry
        for f in range(a, b + 2):
            grid.assume(f >= 2)  # a >= 2, the first real cell (see grid.assume)
            hl = he[f - 1]
            vl = ve[f - 1]
            hr = hw[f]
            vr = vw[f]
            bf = physics.fmax(beta[f - 1], beta[f])
            if q[f - 1] == 0.0 and q[f] == 0.0:
                fh, fa, pw, s = physics.rest_face(hl, hr, bf, h_dry)
            else:
                fh, fa, pw, s = physics.hll_face(hl, vl, hr, vr, bf, h_dry)
            fhs[f] = fh
            fad[f] = fa
            pws[f] = pw
            fspeed[f] = s
            if MATERIAL_FRAME:
                if fh > 0.0:
                    fms[f] = fh * lam_face(h, v, lam, f - 1, 1.0, h_dry, lhdx)
                else:
                    fms[f] = fh * lam_face(h, v, lam, f, -1.0, h_dry, lhdx)
        if GATE:
            # one face, after the loop: the loop itself stays as it is (and vectorised)
            gate_blend(w, c, a, b, fg)
        if a == 2:
            fhs[2] = 0.0
            if MATERIAL_FRAME:
                fms[2] = 0.0
        return physics.largest(fspeed, a, b + 1)

    return SimpleNamespace(face_values=face_values, face_fluxes=face_fluxes)


def make_update(ch: Choice, piece, res):
    """A stage's new depths and momenta (the explicit fluxes and sources), and its friction."""
    PORE_PRESSURE = ch.pore_pressure
    EARTH_PRESSURE = ch.earth_pressure
    SECOND_ORDER = ch.second_order
    HANCOCK = ch.hancock
    MATERIAL_FRAME = ch.material_frame
    GATE = ch.gate
    resist = res.resist

    @piece
    def new_depths(h, fhs, hn, a, b, r, neg):
        """The stage's depths of cells a..b into hn; returns (last cell updated, clipped depth).

        Round-off negatives (above ``neg``) are set to 0 and their depth summed
        (m); at a depth below ``neg`` (the step was too long) the update stops:
        the last cell updated is the one before it.
        """
        negative = False
        for i in range(a, b + 1):
            grid.assume(i >= 2)
            hh = h[i] - r * (fhs[i + 1] - fhs[i])
            hn[i] = hh
            negative |= hh < 0.0
        clipped = 0.0
        if not negative:
            return b, clipped
        for i in range(a, b + 1):
            grid.assume(i >= 2)
            hh = hn[i]
            if hh < 0.0:
                if hh < neg:
                    return i - 1, clipped
                clipped -= hh
                hn[i] = 0.0
        return b, clipped

    @piece
    def new_momenta(h, q, lh, hn, qn, lhn, w, bed, c, a, e, dt, r):
        """The stage's momenta of cells a..e into qn (and the tracer into lhn).

        The explicit fluxes and sources; then, without earth pressure,
        friction, drag and the speed cap (:func:`resist`), which act last.  With
        earth pressure they wait for the ramp's implicit step, and qn holds the
        momentum before them and vcaps (row W_VCAP) the speed caps.

        (h, q, lh) is the stage's start, (hn, qn, lhn) its result (hn from
        :func:`new_depths`); w holds the cells' coefficients (cell_coefficients)
        and the face fluxes (face_fluxes), bed the bed's rows; r = dt / dx.
        """
        v = w[W_V]
        lam = w[W_LAM]
        beta = w[W_BETA]
        kk = w[W_K]
        dlam = w[W_DLAM]
        csig = w[W_C]
        vcaps = w[W_VCAP]
        fad = w[W_FADV]
        pws = w[W_PW]
        fms = w[W_FM]
        gcorr = w[W_GATE]
        sin_t = bed[B_SIN]
        cos_t = bed[B_COS]
        kappa = bed[B_KAPPA]
        h_dry = c.h_dry
        g = c.g
        half_inv_dx = 1.0 / (2.0 * c.dx)
        for i in range(a, e + 1):
            grid.assume(i >= 2)
            hi_ = hn[i]
            if HANCOCK and SECOND_ORDER:
                # The one-stage MUSCL-Hancock step takes the sources' depth at
                # mid-step, (h^n + h^(n+1)) / 2 (the trapezoid; h^(n+1) needs no
                # source): with h^n, gravity's g sin th h was first order in time
                # (measured on a smooth hump on 20 deg, tests/test_order.py).
                hm = 0.5 * (h[i] + hi_)
            else:
                hm = h[i]
            qs = (q[i] - r * ((fad[i + 1] - fad[i]) + beta[i] * (pws[i + 1] - pws[i]))
                  + dt * g * sin_t[i] * hm)
            if GATE:
                # each gate cell's own blend of the gate face (gate_blend); 0 elsewhere,
                # read in every cell so that the loop stays free of branches
                qs -= r * gcorr[i]
            acc_i = g * abs(sin_t[i])
            if EARTH_PRESSURE and PORE_PRESSURE:
                # The part of the longitudinal stress from the pore-pressure gradient
                # that the face pressure (with lam fixed per cell) does not carry.
                src = g * cos_t[i] * (1.0 - kk[i]) * hm * dlam[i] * half_inv_dx
                if h[i] > h_dry:
                    qs -= dt * src * hm
                    acc_i += abs(src)
            # No cell may move faster than the fastest signal that can reach it:
            # |v| <= max over i-1..i+1 of (|v_j| + 2 sqrt(beta_j h_j)) at the stage's
            # start (row W_C), plus what gravity and the pore-pressure source add in
            # dt (the dam-break front speed v + 2c: Ritter 1892; the bound of the
            # region {u + 2c <= M} that the shallow-water equations keep).  It acts
            # only where a cell's depth comes from a tiny difference of mass fluxes
            # while its momentum gets a full update (a draining tail or a film at a
            # front: 2.3 m/s beyond free fall was measured in a 1.6e-9 m cell):
            # a cap on q = h v, mass untouched, kinetic energy only lowered,
            # continuous in the state.
            cj = physics.fmax(physics.fmax(physics.fmax(0.0, csig[i - 1]), csig[i]), csig[i + 1])
            vcap = dt * acc_i + cj
            if EARTH_PRESSURE:
                # friction and drag wait for the ramp's implicit step
                qn[i] = qs
                vcaps[i] = vcap
            else:
                qn[i] = resist(qs, hi_, vcap, v[i], lam[i], cos_t[i], kappa[i], c, dt)
            if MATERIAL_FRAME:
                lhs = lh[i] - r * (fms[i + 1] - fms[i])
                lhn[i] = physics.fmin(physics.fmax(lhs, 0.0), hi_)

    @piece
    def resist_all(hn, qn, w, bed, c, a, b, dt):
        """Friction, drag and the speed cap on cells a..b, after the ramp's implicit step."""
        v = w[W_V]
        lam = w[W_LAM]
        vcaps = w[W_VCAP]
        cos_t = bed[B_COS]
        kappa = bed[B_KAPPA]
        for i in range(a, b + 1):
            grid.assume(i >= 2)
            qn[i] = resist(qn[i], hn[i], vcaps[i], v[i], lam[i], cos_t[i], kappa[i], c, dt)

    return SimpleNamespace(new_depths=new_depths, new_momenta=new_momenta, resist_all=resist_all)


def make_stages(ch: Choice, piece, cells, face_pieces, update_pieces):
    """A stage of the scheme (sweep: fluxes, update, or both) and the two-stage average."""
    EARTH_PRESSURE = ch.earth_pressure
    HANCOCK = ch.hancock
    MATERIAL_FRAME = ch.material_frame
    cell_coefficients = cells.cell_coefficients
    empty_tally = cells.empty_tally
    wet_summary = cells.wet_summary
    checked_tally = cells.checked_tally
    face_values = face_pieces.face_values
    face_fluxes = face_pieces.face_fluxes
    new_depths = update_pieces.new_depths
    new_momenta = update_pieces.new_momenta
    resist_all = update_pieces.resist_all

    def make_sweep(FLUX, UPDATE):
        """A stage's passes over cells a..b: the face fluxes (FLUX), the update (UPDATE), or both.

        SSP-RK2's first stage needs its face speeds for dt before any update,
        so it takes the two apart; every other stage takes both at once.
        """

        @piece
        def sweep(h, q, lh, hn, qn, lhn, w, bed, c, a, b, dt, h_scale, fg):
            """Face fluxes of cells a..b and/or one forward-Euler stage into (hn, qn, lhn).

            ``fg`` is the gate's opening fraction for the stage's fluxes (1 without a gate).

            The fluxes come from the cell coefficients in w (cell_coefficients)
            and are left in rows W_FH, W_FADV, W_PW (and W_FM).  The update:
            the explicit fluxes and sources give each cell's new depth and its
            momentum before resistance; with earth pressure the ramp's stress
            is then taken implicitly, run by run of coupled cells
            (solver.kernels.ramp), and then friction, drag and the speed cap
            (resist), which act last, per cell.  Friction comes last so that it
            sees every force of the stage: a cell the forces do not move stays
            exactly at rest, and a resting cell beside a moving one is treated
            as the friction law says, not cut out of the stress (a cut switched
            on and off between neighbouring inputs).  The update stops at the
            first bad cell.

            Returns
            -------
            smax : float
                The largest face speed (m/s); 0 without FLUX.
            code : int
                STAGE_OK, STAGE_NEGATIVE (a negative depth: the caller halves dt)
                or STAGE_NONFINITE; STAGE_OK without UPDATE.
            cell : int
                The first bad cell (ghosted index), -1 if none.
            clipped : float
                Depth (m) set to 0 from round-off negatives, summed over cells.
            summary : tuple
                The new state's summary over a..b (:func:`checked_tally`; empty without
                UPDATE, or after a bad cell).
            """
            fhs = w[W_FH]
            # 0.5 r is exactly (0.5 dt) / dx (a power of 2)
            r = dt / c.dx
            smax = 0.0
            if FLUX:
                face_values(h, w, bed, c, a, b, 0.5 * dt, 0.5 * r)
                # the tracer's face values move half a step with the Hancock step only
                smax = face_fluxes(h, q, w, c, a, b, 0.5 * r if HANCOCK else 0.0, fg)
            if not UPDATE:
                return smax, STAGE_OK, -1, 0.0, empty_tally(a, b)
            e, clipped = new_depths(h, fhs, hn, a, b, r, -NEG_TOL * h_scale)
            new_momenta(h, q, lh, hn, qn, lhn, w, bed, c, a, e, dt, r)
            if EARTH_PRESSURE:
                if e < b:
                    return smax, STAGE_NEGATIVE, e + 1, clipped, empty_tally(a, b)
                # The ramp's implicit step, run by run of coupled cells (ramp.run_end).
                r2 = dt / (c.dx * c.dx)
                epa = w[W_EPA]
                s = a
                while s <= b:
                    en = s
                    if epa[s] > 0.0:  # (most cells are outside the ramp's window)
                        en = ramp.run_end(hn, w, s, b, c.h_dry)
                        if en > s:
                            ramp.ramp_run(hn, qn, w, s, en, r2)
                    s = en + 1
                resist_all(hn, qn, w, bed, c, a, b, dt)
            bad, summary = checked_tally(h, hn, qn, a, e)
            if bad >= 0:
                return smax, STAGE_NONFINITE, bad, clipped, summary
            if e < b:
                return smax, STAGE_NEGATIVE, e + 1, clipped, empty_tally(a, b)
            return smax, STAGE_OK, -1, clipped, summary

        return sweep

    fluxes = make_sweep(True, False)       # SSP-RK2's first stage, before its dt
    update = make_sweep(False, True)       # ... and its update, once dt is known
    flux_update = make_sweep(True, True)   # every other stage

    @piece
    def faces(h, q, lh, w, bed, c, a, b, dt, mass, fg):
        """Cell coefficients and face fluxes for cells a..b; returns the max face speed."""
        cell_coefficients(h, q, lh, w, bed, c, a, b, mass)
        return fluxes(h, q, lh, h, q, lh, w, bed, c, a, b, dt, 0.0, fg)[0]

    @piece
    def average(h, q, lh, hn, qn, lhn, q2, a, b, h_dry):
        """The two-stage step's result, (start + stage 2) / 2, into (h, q, lh); returns its summary.

        (SSP-RK2, and a one-stage scheme's step from rest: Shu & Osher's last
        stage.)  q2 is stage 1's momentum.
        """
        changed = False
        moving = False
        for i in range(a, b + 1):
            grid.assume(i >= 2)
            h_old = h[i]
            hh = 0.5 * (h[i] + hn[i])
            # Friction stopped the cell in both stages, the first of them
            # a whole step from q^n: it stops within this step.  (Averaging
            # would only halve q each step and never reach 0.)  An averaged
            # depth at or below h_dry is dry and carries no momentum.
            if (q2[i] == 0.0 and qn[i] == 0.0) or hh <= h_dry:
                qq = 0.0
            else:
                qq = 0.5 * (q[i] + qn[i])
            if MATERIAL_FRAME:
                lh[i] = 0.5 * (lh[i] + lhn[i])
            h[i] = hh
            q[i] = qq
            changed |= hh != h_old
            moving |= qq != 0.0
        lo, hi, h_scale, mass = wet_summary(h, a, b)
        return moving, changed, lo, hi, h_scale, mass

    return SimpleNamespace(update=update, flux_update=flux_update, faces=faces, average=average)


def make_entry_points(ch: Choice, entry_point, cells, gate, stages):
    """The compiled entry points: ``coefficients`` and the time loop ``advance``."""
    HANCOCK = ch.hancock
    CONSOLIDATION = ch.consolidation
    GATE = ch.gate
    DIGEST = SOURCE_DIGEST
    wet_mass = cells.wet_mass
    cell_coefficients = cells.cell_coefficients
    empty_tally = cells.empty_tally
    drain = cells.drain
    gate_fraction = gate.gate_fraction
    update = stages.update
    flux_update = stages.flux_update
    faces = stages.faces
    average = stages.average

    @entry_point
    def coefficients(u, w, bed, c, a, b):
        """The cell coefficients of cells a-2..b+2 of state u into w (W_V, W_LAM, W_BETA, ...).

        What :func:`solver.simulate.Problem.lambda_field` reads the
        pore-pressure ratio from.  Returns the largest cell speed (m/s) with
        the Hancock step, else 0.
        """
        DIGEST  # noqa: B018  (in the cache key: see the module header)
        h = u[DEPTH]
        return cell_coefficients(h, u[MOMENTUM], u[TRACER], w, bed, c, a, b, wet_mass(h, a, b))

    @entry_point
    def advance(u, w, bed, c, t_stop, max_steps, gauge_i, gauge_w, gst, hyd, snap_t, snap,
                st_i, st_f):
        """Advance the state u in place from st_f[F_T] to t_stop.

        Parameters
        ----------
        u : ndarray (NVAR, n + 4)
            Depth (m), momentum (m2/s) and pore-pressure tracer lam h (m) in rows
            DEPTH, MOMENTUM, TRACER, with two ghost cells at each end.
        w : ndarray (NWORK, n + 4)
            Work rows (solver.kernels.layout).
        bed : ndarray (NBED, n + 4)
            Cell centres (m), bed slope sine and cosine, curvature (1/m).
        c : Constants
            The scene's numbers (solver.kernels.layout.Constants).
        t_stop : float
            End time of this call (s).
        max_steps : int
            Step budget of this call.
        gauge_i, gauge_w : ndarray (n_gauges,)
            Gauge cell (ghosted, the cell that holds the gauge) and the gauge's
            offset from its centre in cells (grid.gauge_depth).
        gst : ndarray (NGAUGE, n_gauges)
            Arrival times (s, NaN until reached), peak depths (m), the depths at
            the last step and a buffer (rows G_*).
        hyd : ndarray (n_gauges, n_samples)
            Hydrographs (m), filled up to the current time.
        snap_t, snap : ndarray
            Snapshot times (s, sorted) and the state at them, (NVAR, n_snap, n + 4),
            zero where dry.
        st_i, st_f : ndarray
            Integer and float status (slots I_* and F_*), read and written.
        """
        DIGEST  # noqa: B018  (in the cache key: see the module header)
        n = u.shape[1] - 4
        dx = c.dx
        cfl = c.cfl
        h_dry = c.h_dry
        # The state (h, q, lh) and a spare state (h2, q2, lh2), into which a
        # one-stage step writes its result; the two then swap, so no pass copies
        # a result back.  The spare is zero at every cell outside the range the
        # next step writes (record.clear_outside keeps it so), so after the swap it
        # holds the whole new state; u gets the state back at the end.
        h = u[DEPTH]
        q = u[MOMENTUM]
        lh = u[TRACER]
        h2 = w[W_H2]
        q2 = w[W_Q2]
        lh2 = w[W_M2]
        # (loops, not slice assignments: numba compiles a slice assignment's
        # broadcasting and its error messages, seconds of every first compile)
        for i in range(n + 4):
            h2[i] = h[i]
            q2[i] = q[i]
            lh2[i] = lh[i]
        swapped = False
        hn = w[W_H1]
        qn = w[W_Q1]
        lhn = w[W_M1]
        t = st_f[F_T]
        lo = st_i[I_LO]
        hi = st_i[I_HI]
        steps = 0
        cells = 0
        status = ST_TIME
        at_rest = True
        h_scale = 0.0
        s_prev = 0.0
        for i in range(max(2, lo - 2), min(n + 1, hi + 2) + 1):
            if q[i] != 0.0:
                at_rest = False
            h_scale = max(h_scale, h[i])
        mass = wet_mass(h, max(2, lo - 2), min(n + 1, hi + 2))
        # Gravity alone moves material by (g sin th) dt^2 / 2 in a step, whatever
        # the wave speeds: a layer micrometres deep has c ~ 4 mm/s, so the wave
        # CFL allowed dt ~ 15 s from rest, gravity made 70 m/s in one stage and the
        # step fell to negative depths and halvings (a micrometre layer on the flume).
        # So dt is also at most sqrt(cfl dx / a_max), a_max = g max |sin th|: then a
        # step moves nothing by more than cfl dx through gravity.  Inactive in
        # ordinary runs (the flume: 0.13 s against ~0.008 s from the waves).
        acc = 0.0
        for i in range(2, n + 2):
            acc = max(acc, c.g * abs(bed[B_SIN, i]))
        dt_acc = math.sqrt(cfl * dx / acc) if acc > 0.0 else math.inf
        while t < t_stop:
            if steps >= max_steps:
                status = ST_STEPS
                break
            a = max(2, lo - 2)
            b = min(n + 1, hi + 2)
            grid.fill_ghosts(h, q, lh, n)
            if HANCOCK:
                # The predictor needs dt before the fluxes: estimate it from the cell
                # speeds and the last step's face speeds, and redo the fluxes if the
                # estimate was far off.  Fluxes and update are one call (flux_update);
                # the update is thrown away if the fluxes are redone or the step ends
                # below.
                cmax = cell_coefficients(h, q, lh, w, bed, c, a, b, mass)
                sest = max(cmax, s_prev)
                dt = t_stop - t if sest <= 0.0 else min(cfl * dx / sest, dt_acc, t_stop - t)
                # the gate's opening at mid-step (every stage of a one-stage scheme's step);
                # without a gate, 1 and no call (the code is the code without the switch)
                fg = 1.0
                if GATE:
                    fg = gate_fraction(t + 0.5 * dt, c)
                smax, code, bad, clip, summary = flux_update(h, q, lh, h2, q2, lh2, w, bed, c,
                                                             a, b, dt, h_scale, fg)
                if smax * dt > 1.5 * cfl * dx:
                    dt = min(cfl * dx / smax, dt_acc)
                    if GATE:
                        fg = gate_fraction(t + 0.5 * dt, c)
                    smax, code, bad, clip, summary = flux_update(h, q, lh, h2, q2, lh2, w, bed,
                                                                 c, a, b, dt, h_scale, fg)
                s_prev = smax
            else:
                # SSP-RK2's first stage: the gate's opening at the step's start
                fg = 1.0
                if GATE:
                    fg = gate_fraction(t, c)
                smax = faces(h, q, lh, w, bed, c, a, b, 0.0, mass, fg)
                code = STAGE_OK
                bad = -1
                clip = 0.0
                summary = empty_tally(a, b)
                if smax <= 0.0:
                    dt = t_stop - t
                else:
                    dt = min(cfl * dx / smax, dt_acc, t_stop - t)
            if not (smax < 1.0e300):
                st_i[I_FAIL] = a
                status = ST_FAILED
                break
            # a state behind a gate that is not yet fully open is not final: the early
            # stops below wait for it
            gate_open = True
            if GATE:
                gate_open = gate_fraction(t, c) >= 1.0
            if smax <= 0.0 and c.early_stop and gate_open:
                # Every face has both sides at or below h_dry: no wave can move
                # anything, ever; the state is final (only dry films are left).
                status = ST_STOPPED
                break
            # One-stage schemes take a step from complete rest with two stages
            # (Heun): from rest every face is a rest face, so a single stage would
            # accelerate cells without moving mass (energy up by O(dt^2)); the
            # second stage moves it.  Rest that friction holds stays exact.
            two = (not HANCOCK) or at_rest
            out = 0.0
            tries = 0
            while True:
                if HANCOCK and tries > 0:
                    if GATE:
                        fg = gate_fraction(t + 0.5 * dt, c)
                    _, code, bad, clip, summary = flux_update(h, q, lh, h2, q2, lh2, w, bed, c,
                                                              a, b, dt, h_scale, fg)
                elif not HANCOCK:
                    # SSP-RK2's first stage: its fluxes do not depend on dt
                    _, code, bad, clip, summary = update(h, q, lh, h2, q2, lh2, w, bed, c, a, b,
                                                         dt, h_scale, fg)
                out = w[W_FH, n + 2] if b == n + 1 else 0.0
                if code == STAGE_OK and two:
                    # The two cells beside the range on each side are dry (or
                    # ghosts); give stage 2 their values.
                    for i in (a - 2, a - 1, b + 1, b + 2):
                        h2[i] = h[i]
                        q2[i] = q[i]
                        lh2[i] = lh[i]
                    grid.fill_ghosts(h2, q2, lh2, n)
                    cell_coefficients(h2, q2, lh2, w, bed, c, a, b, summary[5])
                    # stage 2: SSP-RK2's at t + dt; the one-stage scheme's Heun step from
                    # rest keeps its mid-step opening
                    f2 = fg
                    if GATE and not HANCOCK:
                        f2 = gate_fraction(t + dt, c)
                    _, code, bad, clip2, _ = flux_update(h2, q2, lh2, hn, qn, lhn, w, bed, c, a,
                                                         b, dt, h_scale, f2)
                    clip = 0.5 * (clip + clip2)
                    if b == n + 1:
                        out = 0.5 * (out + w[W_FH, n + 2])
                if code == STAGE_NEGATIVE and tries < MAX_HALVINGS:
                    # A negative depth: the wave-speed estimate was too small.
                    dt *= 0.5
                    tries += 1
                    continue
                break
            if code != STAGE_OK:
                st_i[I_FAIL] = bad
                status = ST_FAILED
                break
            t_new = t + dt
            # The step's result becomes the state: the average of the start and
            # stage 2 in place with two stages, else the swap with the spare.
            record.keep_snapshot_starts(h, q, lh, a, b, t_new, snap_t, snap, st_i)
            if two:
                summary = average(h, q, lh, hn, qn, lhn, q2, a, b, h_dry)
            else:
                h, h2 = h2, h
                q, q2 = q2, q
                lh, lh2 = lh2, lh
                swapped = not swapped
                # the ghost cells as the step found them (observe reads them)
                for i in (0, 1, n + 2, n + 3):
                    h[i] = h2[i]
                    q[i] = q2[i]
                    lh[i] = lh2[i]
            moving, changed, nlo, nhi, h_scale, mass = summary
            drained = False
            if CONSOLIDATION:
                drained = drain(h, lh, a, b, c, dt)
            st_f[F_OUT] += dt * out
            st_f[F_CLIP] += dx * clip
            st_f[F_DT] = dt
            steps += 1
            cells += b - a + 1
            record.observe(h, q, lh, t, dt, a, b, gauge_i, gauge_w, gst, hyd, c.hyd_dt,
                           c.threshold, snap_t, snap, st_i)
            t = t_new
            if nhi < nlo:
                status = ST_EMPTY
                lo = 2
                hi = 2
                break
            lo = nlo
            hi = nhi
            # the spare (the state before the step, or stage 1) is zero outside the
            # range the next step writes
            record.clear_outside(h2, q2, lh2, a, b, max(2, lo - 2), min(n + 1, hi + 2))
            if (c.early_stop and at_rest and not moving and not changed and not drained
                    and gate_open):
                # This step started and ended with every cell at rest and moved no
                # mass (and, with consolidation, changed no lam): friction held
                # every cell, and the next step would repeat it exactly.  The
                # state is final.  (With a gate: only if it was fully open over
                # the whole step, gate_open at its start, which every stage's
                # opening is at or after.)
                status = ST_STOPPED
                break
            at_rest = not moving
        if swapped:
            for i in range(n + 4):
                u[DEPTH, i] = h[i]
                u[MOMENTUM, i] = q[i]
                u[TRACER, i] = lh[i]
        st_f[F_T] = t
        st_i[I_STEPS] = steps
        st_i[I_CELLS] = cells
        st_i[I_STATUS] = status
        st_i[I_LO] = lo
        st_i[I_HI] = hi

    return coefficients, advance


def _build(effects: frozenset, scheme: str, frame: str, gate: bool = False) -> Stepper:
    ch = choice(effects, scheme, frame, gate)
    piece, point, entry_point = decorators(ch.tag)
    res = make_resistance(ch, point)
    cells = make_cells(ch, piece, point)
    gates = make_gate(ch, piece, point)
    faces = make_faces(ch, piece, point, res, gates)
    update = make_update(ch, piece, res)
    stages = make_stages(ch, piece, cells, faces, update)
    coefficients, advance = make_entry_points(ch, entry_point, cells, gates, stages)
    return Stepper(effects, scheme, frame, advance, coefficients, gate=ch.gate)
