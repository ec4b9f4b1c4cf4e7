"""Point-wise physics plug-ins called by the time stepper.

Each function works on plain floats (or fills one array) and is compiled by
numba; the stepper (:mod:`solver.kernels.stepper`) calls only the plug-ins
for the effects a scene calls for.  Plug-ins of one family share one
signature:

* the slope limiter :func:`minmod` of the second-order schemes (a first-order
  scheme takes no slope: the stepper's ``slope``);
* the face flux :func:`hll_face` (HLL, Harten, Lax & van Leer 1983,
  doi:10.1137/1025002) split into an advective part and a pressure weight so
  that each cell can multiply the pressure gradient by its own coefficient
  (Iverson 1997, eq. 1b: the earth-pressure coefficient multiplies the
  gradient and is not differentiated);
* the resistance: :func:`coulomb`, Coulomb friction as a projection (it can
  stop a flow but never reverse it), with the bed-normal acceleration
  :func:`normal_acceleration` of a curved bed, and :func:`viscous_drag`, the
  implicit viscous drag ``nu q / h^2`` (stable as h -> 0);
* the earth-pressure coefficient :func:`earth_k` and the weights of the
  ramp's implicit step and of gradients beside thin cells;
* the flow-frame pore-pressure profile :func:`flow_frame_profile`;
* consolidation, the material frame's lam relaxing towards hydrostatic at
  Terzaghi's slowest rate: :func:`consolidate`;
* and what lets the stepper's loops vectorise (:mod:`solver.kernels.stepper`,
  "How a stage runs"): :func:`sqrt`, :func:`fmin`, :func:`fmax` and
  :func:`maxnum` in place of numba's calls, and :func:`largest` for a maximum.

All quantities are SI: depth h (m), velocity v (m/s), momentum q = h v (m2/s).
"""

import math

from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

# Fast-math: only nsz (the sign of a zero may be ignored).  Not nnan/ninf (a
# blow-up must stay visible as NaN/inf); not contract/reassoc: with those,
# whether LLVM fuses or reorders an expression depends on inlining, and a
# kernel compiled afresh gave last-bit different results from the same kernel
# loaded from numba's cache (measured), which would break `debrisflow rerun`'s
# exact reproduction; not arcp/afn: with them, whether a division became a
# multiplication by a reciprocal depended on the code around it (measured:
# adding a counter to SSP-RK2's update loop moved the flume's outputs by up to
# 1.2e-12), so an edit that computes nothing new changed results.  With nsz
# alone every result is the IEEE value of the expression as written.
FASTMATH = {"nsz"}
JIT = dict(cache=True, error_model="numpy", fastmath=FASTMATH, nogil=True)
# numba inlines only the two face fluxes (POINT: inline="always") into their callers:
# its inliner types every inlined function again inside each caller, and the stepper's
# pieces nest (face_values > cell_faces > predict > resistance > basal_friction), so
# the flume kernel's first compile took 42-46 s with every piece and plug-in inlined by
# numba and 26-29 s this way (CPU s, a loaded machine; benchmarks/compile_time.py).
# LLVM inlines the rest into the loops that call them; it left hll_face a call in the
# face-flux loop, which cost about 3 % of the flume's run time (measured, loaded).
POINT = dict(JIT, inline="always")


@intrinsic
def sqrt(typingctx, x):
    """The square root as LLVM's ``llvm.sqrt.f64`` (correctly rounded, as ``math.sqrt``).

    numba makes ``math.sqrt`` a call of the C library's ``sqrt``, which may set
    errno, so LLVM does not vectorise a loop that calls it; the intrinsic gives
    the same IEEE value (NaN for a negative argument) and vectorises.
    """
    if x != types.float64:
        return None

    def codegen(context, builder, sig, args):
        fn = builder.module.declare_intrinsic("llvm.sqrt", [ir.DoubleType()])
        return builder.call(fn, args)

    return types.float64(types.float64), codegen


def _select(pick_b):
    """An intrinsic (a, b) -> b if ``pick_b(b, a)`` else a, on two float64."""

    def make(typingctx, a, b):
        if a != types.float64 or b != types.float64:
            return None

        def codegen(context, builder, sig, args):
            x, y = args
            return builder.select(pick_b(builder, y, x), y, x)

        return types.float64(types.float64, types.float64), codegen

    return make


#: ``max(a, b)`` exactly as Python and numba's builtin compute it: b if b > a, else a.
#: numba compiles its builtin as a function of its own, and a call in a loop keeps LLVM
#: from vectorising the loop; this is a compare and a select in place.
fmax = intrinsic(_select(lambda builder, y, x: builder.fcmp_ordered(">", y, x)))
#: ``min(a, b)`` exactly as Python and numba's builtin compute it: b if b < a, else a.
fmin = intrinsic(_select(lambda builder, y, x: builder.fcmp_ordered("<", y, x)))


@intrinsic
def maxnum(typingctx, a, b):
    """The larger of two floats, a NaN passed over: LLVM's ``llvm.maxnum.f64``.

    Unlike a comparison, which LLVM may not reorder (NaNs), a running maxnum
    is a reduction that it vectorises (:func:`largest`).
    """
    if a != types.float64 or b != types.float64:
        return None

    def codegen(context, builder, sig, args):
        d = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.maxnum", [d], fnty=ir.FunctionType(d, [d, d]))
        return builder.call(fn, args)

    return types.float64(types.float64, types.float64), codegen


@njit(**JIT)
def largest(x, a, b):
    """The largest of 0 and x[a..b], NaNs passed over (m), as a running ``fmax`` from 0 gives it.

    For the non-negative numbers it takes (speeds, depths) the order of a
    maximum does not matter, only (with fast-math's nsz) the sign of a zero
    result, which no caller looks at; so it is a :func:`maxnum` reduction,
    which LLVM vectorises (a running fmax kept the stepper's loops scalar).
    """
    m = 0.0
    for i in range(a, b + 1):
        m = maxnum(m, x[i])
    return m


@njit(**JIT)
def mass_sum(h, a, b):
    """The sum of h[a..b] (m), in four interleaved partial sums added at the end.

    One fixed order, so every caller (the time stepper's passes, the initial
    flow-frame profile) gets the same number for the same state.  A single
    running sum is a chain of dependent additions that LLVM may not reorder
    (no fast-math ``reassoc``): 0.53 us for the flume's 622 cells against
    0.14 us with four chains (benchmarks/mass_sum.py; it is taken once a step).
    """
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    s3 = 0.0
    i = a
    while i + 3 <= b:
        s0 += h[i]
        s1 += h[i + 1]
        s2 += h[i + 2]
        s3 += h[i + 3]
        i += 4
    while i <= b:
        s0 += h[i]
        i += 1
    return (s0 + s1) + (s2 + s3)


@njit(**JIT)
def minmod(a, b):
    """Minmod limiter: the smaller slope if both agree in sign, else 0."""
    if a * b <= 0.0:
        return 0.0
    if abs(a) < abs(b):
        return a
    return b


@njit(**JIT)
def desingularise(h, q, h_dry):
    """Velocity q / h, zero where the cell is dry (h <= h_dry)."""
    if h <= h_dry:
        return 0.0
    return q / h


#: the compressive strain rate (1/s) over which k goes from k_a to k_p.  A
#: regularisation of eq. (1c)'s switch: measured on the flume (600 cells,
#: aspect ratio 0.170-0.180), 0.1 1/s left second differences of the peaks of
#: 0.45 % of their mean (k still flips within a step in the dry head, where
#: K = k), 0.5 1/s 0.12 %, 2 1/s 0.15 %; 0.5 against 0.1 1/s moves the
#: arrivals at 2 / 33 / 67 m by +0.03 / +0.05 / +0.03 s (a model choice: the
#: passive state is mobilised over a finite compression rate)
EP_RATE = 0.5


@njit(**JIT)
def earth_k(vx, rate, k_a, k_p):
    """Earth-pressure coefficient from the longitudinal strain rate vx = dv/dx (1/s).

    Extending flow and the state at rest (vx >= 0) take the active k_a;
    compressing flow takes the passive k_p once -vx exceeds ``rate``, with a
    linear ramp between.  The ramp makes k a continuous function of the state:
    a sign switch made every cell whose neighbours' velocities crossed flip k
    by a factor of up to 10 in one step, and a run's outputs then jumped between
    neighbouring inputs; a noise-level vx moves k by a noise level.
    """
    w = -vx / rate
    if w <= 0.0:
        return k_a
    if w >= 1.0:
        return k_p
    return k_a + (k_p - k_a) * w


EP_ONSET = 0.25  # the implicit ramp step's window rises and falls over this part of the ramp


@njit(**JIT)
def ramp_window(vx, rate):
    """Weight (0..1) of a cell in the earth-pressure ramp's implicit step.

    The ramp's stress responds to the strain rate only for 0 < -vx < rate
    (earth_k); the implicit step (solver.kernels.ramp) takes
    that response with this weight: 0 at rest, in extension (vx >= 0) and
    beyond the ramp (k = k_p), rising to 1 over the ramp's first EP_ONSET and
    falling to 0 over its last.  Continuous, so the coupling never switches
    on or off at once (a switch made outputs jump between neighbouring
    inputs); 0 at rest, so a deposit's rest does not depend on the time step
    (a state at rest has vx = 0 in every cell); 0 where k does not respond,
    so no cell is coupled that the physics does not couple (a window one
    ramp width wider moved the flume's 33 m peak at 6400 cells from 0.504 to
    0.460 m against 0.559 m at a small step, docs/accuracy.md).
    """
    w = -vx / rate
    return fmax(fmin(fmin(w / EP_ONSET, 1.0), (1.0 - w) / EP_ONSET), 0.0)


@njit(**JIT)
def neighbour_weight(hn, hc, fraction, h_dry):
    """Weight (0..1) of a neighbour of depth ``hn`` in a gradient of a cell of depth ``hc``.

    0 for a neighbour at most ``fraction`` of the cell's depth (or dry), 1 from
    twice that, linear between: a nearly dry neighbour does not set a deep
    cell's gradient, and a neighbour that fills up enters it continuously.
    """
    d = fmax(fraction * hc, h_dry)
    # branch-free, so that the stepper's pass over the cells vectorises (a
    # division is then cheap); the fast paths it once had gave the same values
    r = hn / d - 1.0
    return fmin(fmax(r, 0.0), 1.0)


@njit(**POINT)
def hll_face(hl, vl, hr, vr, beta, h_dry):
    """HLL flux at one face, split for a non-conservative pressure term.

    The momentum flux seen by a cell with pressure coefficient ``beta_c``
    (m/s2) is ``fadv + beta_c * pw``.  Wave speeds use ``beta``, the larger of
    the two cells' coefficients.

    Parameters
    ----------
    hl, vl, hr, vr : float
        Reconstructed depth (m) and velocity (m/s) left and right of the face.
    beta : float
        Pressure coefficient g cos(theta) K for the wave speeds (m/s2).
    h_dry : float
        Depth (m) at or below which a side counts as dry.

    Returns
    -------
    fh : float
        Mass flux (m2/s).
    fadv : float
        Advective momentum flux and numerical diffusion (m3/s2).
    pw : float
        Pressure weight, an average of h^2 / 2 (m2).
    smax : float
        Largest wave speed magnitude (m/s).
    """
    wet_l = hl > h_dry
    wet_r = hr > h_dry
    if not wet_l and not wet_r:
        return 0.0, 0.0, 0.0, 0.0
    cl = sqrt(beta * hl) if wet_l else 0.0
    cr = sqrt(beta * hr) if wet_r else 0.0
    if not wet_r:
        sl = vl - cl
        sr = vl + 2.0 * cl
    elif not wet_l:
        sl = vr - 2.0 * cr
        sr = vr + cr
    else:
        sl = fmin(vl - cl, vr - cr)
        sr = fmax(vl + cl, vr + cr)
    smax = fmax(abs(sl), abs(sr))
    ql = hl * vl
    qr = hr * vr
    if sl >= 0.0:
        return ql, ql * vl, 0.5 * hl * hl, smax
    if sr <= 0.0:
        return qr, qr * vr, 0.5 * hr * hr, smax
    inv = 1.0 / (sr - sl)
    fh = (sr * ql - sl * qr + sl * sr * (hr - hl)) * inv
    fadv = (sr * ql * vl - sl * qr * vr + sl * sr * (qr - ql)) * inv
    pw = 0.5 * (sr * hl * hl - sl * hr * hr) * inv
    return fh, fadv, pw, smax


@njit(**POINT)
def rest_face(hl, hr, beta, h_dry):
    """Face between two cells at rest: no mass flux, no numerical diffusion.

    A plain HLL flux diffuses mass even at v = 0, so a heap that friction
    holds would creep; between two resting cells only the pressure acts
    (the idea of D-Claw's Riemann solver, George & Iverson 2014,
    doi:10.1098/rspa.2013.0819).
    """
    hmax = fmax(hl, hr)
    if hmax <= h_dry:
        return 0.0, 0.0, 0.0, 0.0
    return 0.0, 0.0, 0.25 * (hl * hl + hr * hr), 2.0 * sqrt(beta * hmax)


@njit(**JIT)
def normal_acceleration(g, cos_t, kappa, v):
    """The bed-normal acceleration g cos(th) + kappa v^2 on a curved bed (m/s2), never below 0.

    The centripetal acceleration of flow along a bed of curvature kappa =
    -d(theta)/dx adds to the normal stress, and with it to Coulomb friction
    (Savage & Hutter 1991; Iverson 1997, eq. 1: g_n).
    """
    return fmax(g * cos_t + kappa * v * v, 0.0)


@njit(**JIT)
def coulomb(qs, h, dt, tau):
    """Coulomb friction over dt as a projection: ``sign(q*) max(0, |q*| - dt tau h)``.

    Friction stops a flow but never reverses it, and a cell whose driving
    force is below the friction threshold stays exactly at rest.

    Parameters
    ----------
    qs : float
        Momentum after every other force of the stage (m2/s); a velocity with h = 1.
    h : float
        Depth after the update (m), > 0.
    dt : float
        Time step (s).
    tau : float
        Friction deceleration per unit depth, g_n (1 - lam) tan(phi_bed) (m/s2).
    """
    a = abs(qs) - dt * tau * h
    if a <= 0.0:
        return 0.0
    if qs < 0.0:
        a = -a
    return a


@njit(**JIT)
def viscous_drag(q, h, dt, nu):
    """Implicit viscous drag ``nu q / h^2`` over dt: ``q / (1 + dt nu / h^2)``.

    Backward Euler, so stable as h -> 0 (a thin film is slowed, never
    reversed).  ``nu`` is v_f (m + 2) mu / rho (m2/s), Iverson 1997, eq. 1b.
    """
    return q / (1.0 + dt * nu / (h * h))


@njit(**JIT)
def consolidate(lh, h, lam_h, rate, dt):
    """The tracer lam h of a cell of depth h after dt of consolidation (m).

    Depth-averaged consolidation of a layer drained at its surface and
    impermeable at its base (Terzaghi 1943; Iverson 1997, eq. 2,
    doi:10.1029/97RG00426; depth-averaged pore pressure as in Iverson &
    Denlinger 2001, doi:10.1029/2000JB900329): the excess of lam over its
    hydrostatic value lam_h = rho_f / rho decays at the rate of the slowest
    mode of the diffusion equation, (pi^2 / 4) D / h^2, with D = k / (mu C)
    the hydraulic diffusivity.  Over dt, at the cell's depth, the exact
    solution of d(lam)/dt = -(pi^2 / 4) D / h^2 (lam - lam_h):

        lam h  <-  lam h - (lam h - lam_h h) (1 - exp(-(pi^2 / 4) D dt / h^2)),

    written with ``expm1`` so that a vanishing D changes nothing, to the bit
    (the second term is then below half an ulp of lam h).  Unconditionally
    stable, and the result lies between lam_h h and lam h, so lam stays in
    [lam_h, lam] within [0, 1].  Only an excess relaxes: a lam at or below
    lam_h is returned as it is (the model's lam = 0 head is the coarse,
    unsaturated front, Iverson 1997, which no pore fluid drains into; the
    suction of a dilating mixture, George & Iverson 2014, is not modelled).

    Parameters
    ----------
    lh : float
        The tracer lam h (m), in [0, h].
    h : float
        Depth (m), > 0.
    lam_h : float
        Hydrostatic lam, rho_f / rho (-).
    rate : float
        (pi^2 / 4) D (m2/s), > 0.
    dt : float
        Time step (s).
    """
    excess = lh - lam_h * h
    if excess > 0.0:
        return lh - excess * -math.expm1(-rate * dt / (h * h))
    return lh


@njit(**JIT)
def flow_frame_lambda(s, head, body, head_fraction, ramp_fraction):
    """Pore-pressure ratio at fractional distance ``s`` behind the front.

    ``s = 0`` at the flow front, ``s = 1`` at its tail: ``head`` in the leading
    ``head_fraction``, a linear ramp over ``ramp_fraction``, ``body`` behind.
    """
    if s <= head_fraction:
        return head
    if s < head_fraction + ramp_fraction:
        return head + (body - head) * (s - head_fraction) / ramp_fraction
    return body


@njit(**JIT)
def flow_frame_extent(h, x, a, b, mass, extent_fraction):
    """The flow's current extent (x_tail, x_front) (m) for :func:`flow_frame_profile`.

    ``mass`` is :func:`mass_sum` of h[a..b] (the caller may have taken it in
    another pass).  The extent runs from the tail, behind which lies
    ``extent_fraction`` of the mass in cells a..b, to the front, ahead of
    which lies as much; both ends are found inside a cell, with the mass
    spread evenly over it.
    """
    dxc = x[3] - x[2]
    if mass <= 0.0:
        return x[a] - 0.5 * dxc, x[b] + 0.5 * dxc
    part = extent_fraction * mass
    acc = 0.0
    x_tail = x[b] + 0.5 * dxc
    for i in range(a, b + 1):
        if acc + h[i] > part:
            x_tail = x[i] - 0.5 * dxc + dxc * (part - acc) / h[i]
            break
        acc += h[i]
    acc = 0.0
    x_front = x[a] - 0.5 * dxc
    for i in range(b, a - 1, -1):
        if acc + h[i] > part:
            x_front = x[i] + 0.5 * dxc - dxc * (part - acc) / h[i]
            break
        acc += h[i]
    return x_tail, x_front


@njit(**JIT)
def flow_frame_profile(h, x, a, b, lo, hi, head, body, head_fraction, ramp_fraction, h_dry,
                       extent_fraction, lam):
    """Lay the flow-frame pore-pressure profile over the flow's current extent.

    The extent (:func:`flow_frame_extent`) runs from the tail, behind which
    lies ``extent_fraction`` of the mass in cells a..b, to the front, ahead of
    which lies as much; lam is written for cells lo..hi (Iverson 1997, the
    flume calculation: head, ramp and body re-applied as the flow elongates).
    Both ends are found inside a cell, with the mass spread evenly over it, so
    they move continuously with the state.  (Issue 8: the extent taken from
    whole cells above a depth threshold jumped by a cell, and by many where a
    thin film left in the hopper crossed the threshold unevenly, and with it
    lam in every cell; the outputs jumped between neighbouring inputs.)  The
    time stepper does the same in its own loops (solver.kernels.stepper).
    """
    x_tail, x_front = flow_frame_extent(h, x, a, b, mass_sum(h, a, b), extent_fraction)
    inv_length = 1.0 / max(x_front - x_tail, x[3] - x[2])
    for i in range(lo, hi + 1):
        s = (x_front - x[i]) * inv_length
        lam[i] = flow_frame_lambda(min(max(s, 0.0), 1.0), head, body, head_fraction,
                                   ramp_fraction)
