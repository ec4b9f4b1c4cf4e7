"""Point-wise physics plug-ins called by the generated time-stepping kernels.

Each function works on plain floats and is compiled by numba; the generated
kernel (see :mod:`solver.kernels.template`) calls only the plug-ins for the
effects a scene calls for.  Plug-ins of one family share one signature so the
kernel generator can pick them by name:

* limiters ``limiter(d_minus, d_plus) -> slope``: :func:`zero` (first order),
  :func:`minmod`, :func:`vanleer`, :func:`mc`;
* the face flux :func:`hll_face` (HLL, Harten, Lax & van Leer 1983,
  doi:10.1137/1025002) split into an advective part and a pressure weight so
  that each cell can multiply the pressure gradient by its own coefficient
  (Iverson 1997, eq. 1b: the earth-pressure coefficient multiplies the
  gradient and is not differentiated);
* the resistance :func:`resist`: Coulomb friction as a projection (it can stop
  a flow but never reverse it) together with the implicit viscous drag
  ``nu q / h^2`` (stable as h -> 0).

All quantities are SI: depth h (m), velocity v (m/s), momentum q = h v (m2/s).
"""

import math

from numba import njit

# Fast-math flags without nnan/ninf (a blow-up must stay visible as NaN/inf)
# and without contract/reassoc: with those, whether LLVM fuses or reorders an
# expression depends on inlining, and a kernel compiled afresh gave last-bit
# different results from the same kernel loaded from numba's cache (measured),
# which would break `debrisflow rerun`'s exact reproduction.
FASTMATH = {"nsz", "arcp", "afn"}
JIT = dict(cache=True, error_model="numpy", fastmath=FASTMATH, nogil=True)


@njit(**JIT)
def zero(a, b):
    """No slope: piecewise-constant (first-order) reconstruction."""
    return 0.0


@njit(**JIT)
def minmod(a, b):
    """Minmod limiter: the smaller slope if both agree in sign, else 0."""
    if a * b <= 0.0:
        return 0.0
    if abs(a) < abs(b):
        return a
    return b


@njit(**JIT)
def vanleer(a, b):
    """Van Leer's harmonic limiter."""
    if a * b <= 0.0:
        return 0.0
    return 2.0 * a * b / (a + b)


@njit(**JIT)
def mc(a, b):
    """Monotonised-central limiter (van Leer 1977)."""
    if a * b <= 0.0:
        return 0.0
    c = 0.5 * (a + b)
    s = 2.0 * a if abs(a) < abs(b) else 2.0 * b
    return c if abs(c) < abs(s) else s


@njit(**JIT)
def desingularise(h, q, h_dry):
    """Velocity q / h, zero where the cell is dry (h <= h_dry)."""
    if h <= h_dry:
        return 0.0
    return q / h


@njit(**JIT)
def earth_k(dv, tol, k_a, k_p):
    """Earth-pressure coefficient from the sign of the velocity difference.

    Compressing flow (dv < -tol) takes the passive k_p; extending flow and the
    indeterminate state at rest (|dv| <= tol) take the active k_a.
    """
    if dv < -tol:
        return k_p
    return k_a


@njit(**JIT)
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
    cl = math.sqrt(beta * hl) if wet_l else 0.0
    cr = math.sqrt(beta * hr) if wet_r else 0.0
    if not wet_r:
        sl = vl - cl
        sr = vl + 2.0 * cl
    elif not wet_l:
        sl = vr - 2.0 * cr
        sr = vr + cr
    else:
        sl = min(vl - cl, vr - cr)
        sr = max(vl + cl, vr + cr)
    smax = max(abs(sl), abs(sr))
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


@njit(**JIT)
def rest_face(hl, hr, beta, h_dry):
    """Face between two cells at rest: no mass flux, no numerical diffusion.

    A plain HLL flux diffuses mass even at v = 0, so a heap that friction
    holds would creep; between two resting cells only the pressure acts
    (the idea of D-Claw's Riemann solver, George & Iverson 2014,
    doi:10.1098/rspa.2013.0819).
    """
    hmax = max(hl, hr)
    if hmax <= h_dry:
        return 0.0, 0.0, 0.0, 0.0
    return 0.0, 0.0, 0.25 * (hl * hl + hr * hr), 2.0 * math.sqrt(beta * hmax)


@njit(**JIT)
def resist(qs, h, dt, tau, nu):
    """Implicit Coulomb friction and viscous drag on one cell.

    Solves ``q (1 + dt nu / h^2) = q* - dt tau h sign(q*)`` with the Coulomb
    part as a projection, ``max(0, |q*| - dt tau h)``: friction stops a flow
    but never reverses it, and a cell whose driving force is below the
    friction threshold stays exactly at rest.

    Parameters
    ----------
    qs : float
        Momentum after the explicit update (m2/s).
    h : float
        Depth after the update (m), > 0.
    dt : float
        Time step (s).
    tau : float
        Friction deceleration per unit depth, g_n (1 - lam) tan(phi_bed) (m/s2).
    nu : float
        Viscous coefficient v_f (m + 2) mu / rho (m2/s); 0 for no drag.
    """
    a = abs(qs) - dt * tau * h
    if a <= 0.0:
        return 0.0
    if qs < 0.0:
        a = -a
    return a / (1.0 + dt * nu / (h * h))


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
def flow_frame_profile(h, x, a, b, lo, hi, head, body, head_fraction, ramp_fraction, h_dry,
                       extent_fraction, lam):
    """Lay the flow-frame pore-pressure profile over the flow's current extent.

    The extent is where h exceeds ``extent_fraction`` of the largest depth in
    cells a..b; lam is written for cells lo..hi (Iverson 1997, the flume
    calculation: head, ramp and body re-applied as the flow elongates).
    """
    hmax = 0.0
    for i in range(a, b + 1):
        hmax = max(hmax, h[i])
    h_ext = max(extent_fraction * hmax, h_dry)
    i_tail = b
    i_front = a
    for i in range(a, b + 1):
        if h[i] > h_ext:
            i_tail = min(i_tail, i)
            i_front = max(i_front, i)
    dxc = x[3] - x[2]
    x_front = x[i_front] + 0.5 * dxc
    inv_length = 1.0 / max(x_front - (x[i_tail] - 0.5 * dxc), dxc)
    for i in range(lo, hi + 1):
        s = (x_front - x[i]) * inv_length
        lam[i] = flow_frame_lambda(min(max(s, 0.0), 1.0), head, body, head_fraction,
                                   ramp_fraction)
