"""Template of the time-stepping kernel (Iverson 1997, eq. 1).

This file is not imported as it is: :func:`solver.kernels.build.build_kernel`
renders it for one set of effects and one scheme, keeping only the blocks
between ``# @if EXPR`` / ``# @else`` / ``# @end`` markers whose EXPR holds,
writes the result to the kernel cache and imports it, so an effect a scene
does not call for is not in the compiled code at all.  The names usable in
EXPR are the effect names (``bed_friction``, ``pore_pressure``,
``earth_pressure``, ``viscous``, ``curvature``), ``order2``,
``frame_material`` and ``frame_flow``; ``LIMITER`` is replaced by the
scheme's limiter.

Discretisation (finite volumes on a uniform grid along the bed, two ghost
cells at each end; index i = 2 .. n+1 are the real cells):

* HLL face fluxes (:func:`hll_face`) on reconstructed depth and velocity,
  piecewise constant (first order) or limited-linear (MUSCL) at second
  order, in one MUSCL-Hancock stage (van Leer 1984, doi:10.1137/0905001; the
  default) or two stages of SSP-RK2 (Shu & Osher 1988,
  doi:10.1016/0021-9991(88)90177-5).
* The longitudinal stress -g cos(th) h [k d/dx((1 - lam) h) + d/dx(lam h)]
  with k multiplying the gradient: each cell multiplies the difference of its
  two faces' pressure weights by its own beta = g cos(th) (k (1 - lam) + lam);
  the rest of the term, -g cos(th) (1 - k) h^2 dlam/dx, is a cell source
  (lam_x from :func:`coefficients`, row W_DLAM), in the Hancock predictor too;
  the one-stage MUSCL-Hancock update takes the sources' depth at mid-step.
* The material-frame tracer lam h moves with the mass flux, lam at each face
  from the same limited reconstruction as the depth (:func:`lam_face`).
* Faces between two cells at rest (q = 0 exactly on both sides) carry no mass
  and no numerical diffusion (:func:`rest_face`), so a heap that friction
  holds stays exactly at rest.
* Inside the earth-pressure ramp (k between k_a and k_p) the stress's
  response to the strain rate, a stiff diffusion of v, by linearised
  backward Euler in every stage, tridiagonal solves
  (:func:`earth_pressure_implicit`, solved over each run of coupled cells),
  before friction.
* Gravity explicit; Coulomb friction and viscous drag implicit in every stage
  (:func:`resist`), after every other force of the stage.
* Only cells within two of the wet region are updated.
"""

import math

import numpy as np
from numba import njit

from solver.kernels.physics import (  # noqa: F401  (the limiters are picked by name)
    JIT,
    desingularise,
    EP_RATE,
    earth_k,
    flow_frame_profile,
    hll_face,
    mc,
    minmod,
    neighbour_weight,
    ramp_window,
    resist,
    rest_face,
    vanleer,
    zero,
)

# Rows of the work array w[NWORK, n + 4] that the caller allocates.
W_V = 0      # velocity (m/s)
W_LAM = 1    # pore-pressure ratio (-)
W_BETA = 2   # pressure coefficient g cos(th) K (m/s2)
W_K = 3      # earth-pressure coefficient (-)
W_FH = 4     # mass flux at face i (between cells i-1 and i) (m2/s)
W_FADV = 5   # advective momentum flux (m3/s2)
W_PW = 6     # pressure weight (m2)
W_FM = 7     # tracer flux lam * h v (m2/s)
W_S = 8      # wave speed at face (m/s)
W_H1 = 9     # stage state
W_Q1 = 10
W_M1 = 11
W_H2 = 12
W_Q2 = 13
W_M2 = 14
W_DLAM = 15  # the neighbour-weighted lam differences of cell i, (lam_x) 2 dx (-)
W_EPA = 16   # the earth-pressure ramp's stress per unit strain rate, d(sigma)/d(-v_x) (m4/s)
W_TA = 17    # the implicit ramp step's tridiagonal system: sub-diagonal,
W_TB = 18    # diagonal,
W_TC = 19    # super-diagonal
W_TR = 20    # right-hand side, then solution
W_VCAP = 21  # the speed cap of cell i over the stage (m/s)
NWORK = 22

# Slots of the integer and float status arrays.
I_STEPS = 0      # steps taken in this call
I_STATUS = 1     # ST_* below
I_LO = 2         # first wet cell (ghosted index)
I_HI = 3         # last wet cell
I_HYD = 4        # next hydrograph sample
I_FAIL = 5       # cell where the run failed (ghosted index)
I_CELLS = 6      # cells actually updated, summed over steps
I_SNAP = 7       # next snapshot
NI = 8
F_T = 0          # time (s)
F_OUT = 1        # mass out of the downslope end (m2)
F_DT = 2         # last time step (s)
F_CLIP = 3       # depth clipped from round-off negatives (m2)
NF = 4

ST_TIME = 0      # reached t_stop
ST_STEPS = 1     # reached max_steps
ST_STOPPED = 2   # every cell at rest and held by friction: a fixed point
ST_FAILED = 3    # a non-finite or negative value
ST_EMPTY = 4     # all material has left the domain

EXTENT_FRACTION = 1.0e-3  # the flow's extent: this fraction of the mass lies beyond each end
K_NEIGHBOUR = 1.0e-2      # a neighbour thinner than this fraction does not set k (ramp to 2x)
NEG_TOL = 1.0e-14         # negative depths above -NEG_TOL * max h are round-off


@njit(**JIT)
def fill_ghosts(h, q, m, n):
    """Wall at the upslope end (mirror), open (copy) at the downslope end."""
    h[1] = h[2]
    h[0] = h[3]
    q[1] = -q[2]
    q[0] = -q[3]
    m[1] = m[2]
    m[0] = m[3]
    h[n + 2] = h[n + 1]
    h[n + 3] = h[n + 1]
    q[n + 2] = q[n + 1]
    q[n + 3] = q[n + 1]
    m[n + 2] = m[n + 1]
    m[n + 3] = m[n + 1]


@njit(**JIT)
def gauge_depth(h, j, w):
    """Depth (m) at offset ``w`` (cells, -0.5..0.5) from the centre of cell j.

    The minmod-limited linear reconstruction of the cell that holds the
    gauge: between the cell's neighbours' depths, never negative, zero in a
    dry cell, and continuous in the state.
    """
    return h[j] + w * minmod(h[j] - h[j - 1], h[j + 1] - h[j])


# @if rk2
@njit(**JIT)
def reconstruct(h, v, i, h_dry):
    """Limited-linear depth and velocity at the west and east faces of cell i.

    Face depths lie between neighbouring cell depths, so they are never
    negative; velocity slopes ignore dry neighbours.
    """
    sh = LIMITER(h[i] - h[i - 1], h[i + 1] - h[i])
    if h[i] > h_dry:
        dl = v[i] - v[i - 1] if h[i - 1] > h_dry else 0.0
        dr = v[i + 1] - v[i] if h[i + 1] > h_dry else 0.0
        sv = LIMITER(dl, dr)
        return h[i] - 0.5 * sh, v[i] - 0.5 * sv, h[i] + 0.5 * sh, v[i] + 0.5 * sv
    return h[i] - 0.5 * sh, 0.0, h[i] + 0.5 * sh, 0.0
# @end


# @if hancock
@njit(**JIT)
def predict(h, v, beta, lam, kk, dlam, sin_t, cos_t, kappa, i, h_dry, hdt, hdx, g, tan_phi, nu_c):
    """MUSCL-Hancock: face values of cell i advanced by half a step.

    The primitive equations h_t = -(v h_x + h v_x), v_t = -(v v_x + beta h_x)
    - g cos(th) (1 - k) h lam_x + g sin(th) move the limited-linear face
    values by hdt = dt / 2 (the lam_x term, with earth and pore pressure, is
    the update's cell source divided by h, with the same gradient); friction
    and drag act on the predicted velocity as in the update (a projection),
    so a cell that friction holds predicts no motion.  If a predicted face
    depth would be negative the cell falls back to first order.
    """
    sh = LIMITER(h[i] - h[i - 1], h[i + 1] - h[i])
    hc = h[i]
    if hc <= h_dry:
        return hc - 0.5 * sh, 0.0, hc + 0.5 * sh, 0.0
    vc = v[i]
    dl = vc - v[i - 1] if h[i - 1] > h_dry else 0.0
    dr = v[i + 1] - vc if h[i + 1] > h_dry else 0.0
    sv = LIMITER(dl, dr)
    hs = hc - hdx * (vc * sh + hc * sv)
    vs = vc - hdx * (vc * sv + beta[i] * sh) + hdt * g * sin_t[i]
    # @if earth_pressure and pore_pressure
    vs -= hdx * g * cos_t[i] * (1.0 - kk[i]) * hc * 0.5 * dlam[i]
    # @end
    # @if bed_friction
    gn = g * cos_t[i]
    # @if curvature
    gn = max(gn + kappa[i] * vc * vc, 0.0)
    # @end
    # @if pore_pressure
    tau = gn * (1.0 - lam[i]) * tan_phi
    # @else
    tau = gn * tan_phi
    # @end
    # @else
    tau = 0.0
    # @end
    # @if viscous
    nu = nu_c
    # @else
    nu = 0.0
    # @end
    # @if bed_friction or viscous
    vs = resist(vs, 1.0, hdt, tau, nu / (hc * hc))
    # @end
    hw = hs - 0.5 * sh
    he = hs + 0.5 * sh
    if hw < 0.0 or he < 0.0:
        return hc, vc, hc, vc
    return hw, vs - 0.5 * sv, he, vs + 0.5 * sv
# @end


# @if frame_material
@njit(**JIT)
def lam_face(h, v, lam, i, side, h_dry, hdx):
    """The tracer's ratio lam at the east (side 1) or west (side -1) face of cell i.

    The same limited-linear reconstruction as the depth (dry neighbours give
    no slope, as for the velocity), moved half a step by lam_t = -v lam_x
    in the Hancock step (hdx = dt / (2 dx); 0 for SSP-RK2): with |v| dt <= dx
    the value lies between the cell's and its neighbour's, so in [0, 1], and
    a dry head stays dry as long as its own cells are dry.
    """
    if h[i] <= h_dry:
        return lam[i]
    lc = lam[i]
    dl = lc - lam[i - 1] if h[i - 1] > h_dry else 0.0
    dr = lam[i + 1] - lc if h[i + 1] > h_dry else 0.0
    sl = LIMITER(dl, dr)
    return lc + sl * (0.5 * side - hdx * v[i])
# @end


@njit(**JIT)
def coefficients(h, q, m, w, a, b, n, x, cos_t, g, k_a, k_p,
                 lam_head, lam_body, head_frac, ramp_frac, h_dry):
    """Velocity, pore-pressure ratio and pressure coefficient of cells a-2..b+2.

    Returns the largest cell speed |v| + sqrt(beta h) (m/s).
    """
    v = w[W_V]
    lam = w[W_LAM]
    beta = w[W_BETA]
    kk = w[W_K]
    dlam = w[W_DLAM]
    epa = w[W_EPA]
    lo = a - 2
    hi = b + 2
    for i in range(lo, hi + 1):
        v[i] = desingularise(h[i], q[i], h_dry)
    # @if frame_flow
    # Pore pressure laid over the flow's current extent (Iverson 1997, flume run).
    flow_frame_profile(h, x, a, b, lo, hi, lam_head, lam_body, head_frac, ramp_frac, h_dry,
                       EXTENT_FRACTION, lam)
    # @end
    # @if frame_material
    # Pore pressure carried by the mass: lam = (lam h) / h.
    for i in range(lo, hi + 1):
        if h[i] > h_dry:
            lam[i] = min(max(m[i] / h[i], 0.0), 1.0)
        else:
            lam[i] = 0.0
    # @end
    cmax = 0.0
    inv2dx = 0.5 / (x[3] - x[2])
    for i in range(lo + 1, hi):
        # @if earth_pressure
        # the strain rate from the neighbours, each weighted by its depth
        hc = h[i]
        vc = v[i]
        wl = neighbour_weight(h[i - 1], hc, K_NEIGHBOUR, h_dry)
        wr = neighbour_weight(h[i + 1], hc, K_NEIGHBOUR, h_dry)
        dvl = (vc - v[i - 1]) * wl
        dvr = (v[i + 1] - vc) * wr
        # @if pore_pressure
        # lam_x 2 dx for the pore-pressure source (predictor and update), with
        # the same weights
        if hc > h_dry:
            lc = lam[i]
            dlam[i] = (lc - lam[i - 1]) * wl + (lam[i + 1] - lc) * wr
        else:
            dlam[i] = 0.0
        # @end
        k = earth_k((dvl + dvr) * inv2dx, EP_RATE, k_a, k_p)
        kk[i] = k
        # @if pore_pressure
        beta[i] = g * cos_t[i] * (k * (1.0 - lam[i]) + lam[i])
        solid = 1.0 - lam[i]
        # @else
        beta[i] = g * cos_t[i] * k
        solid = 1.0
        # @end
        # Inside the ramp the stress g cos(th) (1 - lam) k h^2 / 2 grows with the
        # compression rate -v_x: a diffusion of v that the explicit step cannot
        # take at the Courant step (earth_pressure_implicit), weighted by a
        # window continuous in the strain rate and 0 at rest (ramp_window).
        psi = ramp_window((dvl + dvr) * inv2dx, EP_RATE)
        if psi > 0.0:
            epa[i] = 0.5 * g * cos_t[i] * solid * hc * hc * (k_p - k_a) / EP_RATE * psi
        else:
            epa[i] = 0.0
        # @else
        beta[i] = g * cos_t[i]
        # @end
        # @if hancock
        cmax = max(cmax, abs(v[i]) + math.sqrt(beta[i] * h[i]))
        # @end
    return cmax


@njit(**JIT)
def fluxes(h, q, w, a, b, sin_t, cos_t, kappa, h_dry, dt, dx, g, tan_phi, nu_c):
    """Face fluxes of cells a..b from the coefficients in w; returns the max speed."""
    v = w[W_V]
    lam = w[W_LAM]
    beta = w[W_BETA]
    fhs = w[W_FH]
    fad = w[W_FADV]
    pws = w[W_PW]
    spd = w[W_S]
    fms = w[W_FM]
    kk = w[W_K]
    dlam = w[W_DLAM]
    # @if hancock
    hdt = 0.5 * dt
    hdx = 0.5 * dt / dx
    lhdx = hdx
    hw_, vw_, hl_next, vl_next = predict(h, v, beta, lam, kk, dlam, sin_t, cos_t, kappa, a - 1, h_dry,
                                         hdt, hdx, g, tan_phi, nu_c)
    # @elif order2
    lhdx = 0.0
    hw_, vw_, hl_next, vl_next = reconstruct(h, v, a - 1, h_dry)
    # @end
    for f in range(a, b + 2):
        # @if hancock
        hl = hl_next
        vl = vl_next
        hr, vr, hl_next, vl_next = predict(h, v, beta, lam, kk, dlam, sin_t, cos_t, kappa, f, h_dry,
                                           hdt, hdx, g, tan_phi, nu_c)
        # @elif order2
        hl = hl_next
        vl = vl_next
        hr, vr, hl_next, vl_next = reconstruct(h, v, f, h_dry)
        # @else
        hl = h[f - 1]
        vl = v[f - 1]
        hr = h[f]
        vr = v[f]
        # @end
        bf = max(beta[f - 1], beta[f])
        if q[f - 1] == 0.0 and q[f] == 0.0:
            fh, fa, pw, s = rest_face(hl, hr, bf, h_dry)
        else:
            fh, fa, pw, s = hll_face(hl, vl, hr, vr, bf, h_dry)
        fhs[f] = fh
        fad[f] = fa
        pws[f] = pw
        spd[f] = s
        # @if frame_material
        if fh > 0.0:
            fms[f] = fh * lam_face(h, v, lam, f - 1, 1.0, h_dry, lhdx)
        else:
            fms[f] = fh * lam_face(h, v, lam, f, -1.0, h_dry, lhdx)
        # @end
    if a == 2:
        # The upslope wall: nothing crosses it.
        fhs[2] = 0.0
        # @if frame_material
        fms[2] = 0.0
        # @end
    smax = 0.0
    for f in range(a, b + 2):
        smax = max(smax, spd[f])
    return smax


@njit(**JIT)
def faces(h, q, m, w, a, b, n, x, sin_t, cos_t, kappa, g, k_a, k_p,
          lam_head, lam_body, head_frac, ramp_frac, h_dry, dt, dx, tan_phi, nu_c):
    """Cell coefficients and face fluxes for cells a..b; returns the max face speed."""
    coefficients(h, q, m, w, a, b, n, x, cos_t, g, k_a, k_p,
                 lam_head, lam_body, head_frac, ramp_frac, h_dry)
    return fluxes(h, q, w, a, b, sin_t, cos_t, kappa, h_dry, dt, dx, g, tan_phi, nu_c)


@njit(**JIT)
def earth_pressure_implicit(h, q, hn, qn, w, a, b, dt, dx, h_dry):
    """The earth-pressure ramp's stress, taken implicitly over a stage.

    Inside the ramp (k_a < k < k_p, solver.kernels.physics.earth_k) the
    longitudinal stress depends on the strain rate, d(sigma)/d(-v_x) = A =
    g cos(th) (1 - lam) h^2 (k_p - k_a) / (2 EP_RATE): a diffusion of v with
    coefficient A / h, 10-30 m2/s in the flume's deep part, 6-9 times beyond
    what the explicit stage can take at the Courant step at 600 cells, and
    more as dx falls (issue 8, item 7: outputs then depended on the time
    step, and the two second-order schemes converged to different values).
    The stage took the stress at k(v_x^n); this adds the change of k over the
    stage by backward Euler, linearised:

        hn u - dt / dx^2 [A_+ (u_+ - u) - A_- (u - u_-)] = hn u*,

    u = v^new - v^n, u* = qn / hn - v^n (qn the stage's momentum before
    friction and drag), A at a face the smaller of its two cells' (a film
    beside a deep cell is not slaved to it).  A is weighted by
    physics.ramp_window, continuous in the strain rate and 0 at rest.

    The matrix is diag(hn) plus a graph Laplacian: each u is a convex
    combination of the u*, so the step is stable at any dt and adds no
    extremum; the face terms cancel in pairs, so momentum is conserved.  A
    cell at or below h_dry is not coupled.  Solved run by run (ramp_run);
    overwrites qn where a cell is coupled.  The linearisation and the window
    add an error of order dt (backward Euler) where the ramp is active.
    """
    epa = w[W_EPA]
    # Only faces with both cells in the ramp's window and wet couple anything; the
    # system falls apart into runs of coupled cells, each solved on its own, and
    # every other cell keeps its explicit momentum untouched (most cells, most steps:
    # the solve then costs a scan).
    i = a
    while i < b:
        if epa[i] > 0.0 and epa[i + 1] > 0.0 and hn[i] > h_dry and hn[i + 1] > h_dry:
            e = i + 1
            while e < b and epa[e + 1] > 0.0 and hn[e + 1] > h_dry:
                e += 1
            ramp_run(h, q, hn, qn, w, i, e, dt / (dx * dx), h_dry)
            i = e + 1
        else:
            i += 1


@njit(**JIT)
def ramp_run(h, q, hn, qn, w, s, e, r2, h_dry):
    """The implicit ramp step (earth_pressure_implicit) on one run s..e of coupled cells.

    Every face inside the run couples its two cells; the faces at its ends
    couple nothing.  Thomas algorithm (the matrix is diagonally dominant: no
    pivoting); overwrites qn[s..e].
    """
    epa = w[W_EPA]
    ta = w[W_TA]
    tb = w[W_TB]
    tc = w[W_TC]
    tr = w[W_TR]
    for i in range(s, e + 1):
        hi_ = hn[i]
        vn = q[i] / h[i] if h[i] > h_dry else 0.0
        tr[i] = qn[i] - hi_ * vn
        af = r2 * min(epa[i], epa[i + 1]) if i < e else 0.0
        tc[i] = -af
        tb[i] = hi_ + af
        if i > s:
            ta[i] = tc[i - 1]
            tb[i] -= tc[i - 1]
        else:
            ta[i] = 0.0
    for i in range(s + 1, e + 1):
        f = ta[i] / tb[i - 1]
        tb[i] -= f * tc[i - 1]
        tr[i] -= f * tr[i - 1]
    tr[e] /= tb[e]
    for i in range(e - 1, s - 1, -1):
        tr[i] = (tr[i] - tc[i] * tr[i + 1]) / tb[i]
    for i in range(s, e + 1):
        vn = q[i] / h[i] if h[i] > h_dry else 0.0
        qn[i] = hn[i] * (vn + tr[i])


@njit(**JIT)
def update(h, q, m, hn, qn, mn, w, a, b, dt, dx, sin_t, cos_t, kappa,
           g, tan_phi, nu_c, h_dry, h_scale):
    """One forward-Euler stage for cells a..b into (hn, qn, mn).

    The explicit fluxes and sources give each cell's new depth and its
    momentum before resistance; with earth pressure the ramp's stress is then
    taken implicitly over the whole range (earth_pressure_implicit), in a
    second pass; friction, drag and the speed cap (resist_cell) act last, per
    cell.  Friction comes last so that it sees every force of the stage: a
    cell the forces do not move stays exactly at rest, and a resting cell
    beside a moving one is treated as the friction law says, not cut out of
    the stress (a cut switched on and off between neighbouring inputs).

    Returns 0 if all is well, else -1 - (first bad cell) for a negative
    depth (the caller halves dt) or -1 - n4 - (cell) for a non-finite value.
    """
    v = w[W_V]
    lam = w[W_LAM]
    beta = w[W_BETA]
    fhs = w[W_FH]
    fad = w[W_FADV]
    pws = w[W_PW]
    kk = w[W_K]
    dlam = w[W_DLAM]
    fms = w[W_FM]
    vcaps = w[W_VCAP]
    r = dt / dx
    n4 = h.shape[0]
    neg = -NEG_TOL * h_scale
    clipped = 0.0
    for i in range(a, b + 1):
        hi_ = h[i] - r * (fhs[i + 1] - fhs[i])
        if hi_ < 0.0:
            if hi_ < neg:
                return -1 - i
            clipped -= hi_
            hi_ = 0.0
        # @if hancock and order2
        # The one-stage MUSCL-Hancock step takes the sources' depth at mid-step,
        # (h^n + h^(n+1)) / 2 (the trapezoid; h^(n+1) needs no source): with
        # h^n, gravity's g sin th h was first order in time (measured on a
        # smooth hump on 20 deg, tests/test_order.py).
        hm = 0.5 * (h[i] + hi_)
        # @else
        hm = h[i]
        # @end
        qs = (q[i] - r * ((fad[i + 1] - fad[i]) + beta[i] * (pws[i + 1] - pws[i]))
              + dt * g * sin_t[i] * hm)
        acc_i = g * abs(sin_t[i])
        # @if earth_pressure and pore_pressure
        # The part of the longitudinal stress from the pore-pressure gradient
        # that the face pressure (with lam fixed per cell) does not carry.
        hc = h[i]
        if hc > h_dry:
            src = g * cos_t[i] * (1.0 - kk[i]) * hm * dlam[i] * (0.5 / dx)
            qs -= dt * src * hm
            acc_i += abs(src)
        # @end
        # No cell may move faster than the fastest signal that can reach it:
        # |v| <= max over i-1..i+1 of (|v_j| + 2 sqrt(beta_j h_j)) at the stage's
        # start, plus what gravity and the pore-pressure source add in dt
        # (the dam-break front speed v + 2c: Ritter 1892; the bound of the
        # region {u + 2c <= M} that the shallow-water equations keep).  It
        # acts only where a cell's depth comes from a tiny difference of mass
        # fluxes while its momentum gets a full update (a draining tail
        # or a film at a front: issue 8 measured 2.3 m/s beyond free fall
        # in a 1.6e-9 m cell): a cap on q = h v, mass untouched, kinetic
        # energy only lowered, continuous in the state.
        cj = 0.0
        for j in range(i - 1, i + 2):
            cj = max(cj, abs(v[j]) + 2.0 * math.sqrt(beta[j] * max(h[j], 0.0)))
        vcap = dt * acc_i + cj
        hn[i] = hi_
        # @if earth_pressure
        # friction and drag wait for the ramp's implicit step (below)
        qn[i] = qs
        vcaps[i] = vcap
        # @else
        qq = resist_cell(qs, hi_, vcap, v[i], lam[i], cos_t[i], kappa[i], g, tan_phi,
                         nu_c, dt, h_dry)
        if not (abs(qq) < 1.0e300 and hi_ < 1.0e300):
            return -1 - n4 - i
        qn[i] = qq
        # @end
        # @if frame_material
        mm = m[i] - r * (fms[i + 1] - fms[i])
        mn[i] = min(max(mm, 0.0), hi_)
        # @end
    w[W_S, 0] = clipped
    # @if earth_pressure
    earth_pressure_implicit(h, q, hn, qn, w, a, b, dt, dx, h_dry)
    for i in range(a, b + 1):
        hi_ = hn[i]
        qq = resist_cell(qn[i], hi_, vcaps[i], v[i], lam[i], cos_t[i], kappa[i], g,
                         tan_phi, nu_c, dt, h_dry)
        if not (abs(qq) < 1.0e300 and hi_ < 1.0e300):
            return -1 - n4 - i
        qn[i] = qq
    # @end
    return 0


@njit(**JIT)
def resist_cell(qs, hn, vcap, v, lam, cos_t, kappa, g, tan_phi, nu_c, dt, h_dry):
    """Momentum (m2/s) of a cell of new depth hn after friction, drag and the speed cap.

    qs is its momentum from every other force of the stage; vcap its speed
    cap (m/s, update).  0 in a cell at or below h_dry.
    """
    if hn <= h_dry:
        return 0.0
    # @if bed_friction
    gn = g * cos_t
    # @if curvature
    # Centripetal acceleration on a curved bed adds to the normal stress.
    gn += kappa * v * v
    gn = max(gn, 0.0)
    # @end
    # @if pore_pressure
    tau = gn * (1.0 - lam) * tan_phi
    # @else
    tau = gn * tan_phi
    # @end
    # @else
    tau = 0.0
    # @end
    # @if viscous
    nu = nu_c
    # @else
    nu = 0.0
    # @end
    # @if bed_friction or viscous
    qq = resist(qs, hn, dt, tau, nu)
    # @else
    qq = qs
    # @end
    if abs(qq) > vcap * hn:
        qq = vcap * hn if qq > 0.0 else -vcap * hn
    return qq


@njit(**JIT)
def advance(h, q, m, w, x, sin_t, cos_t, kappa, dx, g, tan_phi, k_a, k_p, nu_c,
            lam_head, lam_body, head_frac, ramp_frac, h_dry, cfl, t_stop,
            max_steps, early_stop, gauge_i, gauge_w, threshold, arrival, peak,
            gprev, gnew, hyd_dt, hyd, snap_t, snap_h, snap_q, snap_m, st_i, st_f):
    """Advance the state in place from st_f[F_T] to t_stop.

    Parameters
    ----------
    h, q, m : ndarray (n + 4,)
        Depth (m), momentum (m2/s) and pore-pressure tracer lam h (m), with
        two ghost cells at each end.
    w : ndarray (NWORK, n + 4)
        Work buffers.
    x, sin_t, cos_t, kappa : ndarray (n + 4,)
        Cell centres (m), bed slope sine and cosine, bed curvature -dth/dx (1/m).
    dx, g, tan_phi, k_a, k_p, nu_c : float
        Cell size (m), gravity (m/s2), tan(phi_bed), earth-pressure
        coefficients, viscous coefficient v_f (m + 2) mu / rho (m2/s).
    lam_head, lam_body, head_frac, ramp_frac : float
        The flow-frame pore-pressure profile.
    h_dry, cfl, t_stop : float
        Dry depth (m), Courant number, end time (s).
    max_steps, early_stop : int
        Step budget of this call; 1 to end when the flow is at rest for good.
    gauge_i, gauge_w : ndarray
        Gauge cell (ghosted, the cell that holds the gauge) and the gauge's
        offset from its centre in cells (:func:`gauge_depth`).
    threshold : float
        Arrival depth (m).
    arrival, peak, gprev, gnew : ndarray (n_gauges,)
        Arrival times (s, NaN until reached), peak depths (m), the gauge depths
        at the last step and a buffer.
    hyd_dt : float
        Hydrograph sampling interval (s).
    hyd : ndarray (n_gauges, n_samples)
        Hydrographs, filled up to the current time.
    snap_t, snap_h, snap_q, snap_m : ndarray
        Snapshot times (s, sorted) and the state at them, (n_snap, n + 4),
        zero where dry: interpolated within the step that crosses each time,
        so the time steps never depend on what is written out.
    st_i, st_f : ndarray
        Integer and float status (slots I_* and F_*), read and written.
    """
    n = h.shape[0] - 4
    ng = gauge_i.shape[0]
    nh = hyd.shape[1]
    hn = w[W_H1]
    qn = w[W_Q1]
    mn = w[W_M1]
    h2 = w[W_H2]
    q2 = w[W_Q2]
    m2 = w[W_M2]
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
    # Gravity alone moves material by (g sin th) dt^2 / 2 in a step, whatever
    # the wave speeds: a layer micrometres deep has c ~ 4 mm/s, so the wave
    # CFL allowed dt ~ 15 s from rest, gravity made 70 m/s in one stage and the
    # step fell to negative depths and halvings (issue 8, micrometre-layer-flume).
    # So dt is also at most sqrt(cfl dx / a_max), a_max = g max |sin th|: then a
    # step moves nothing by more than cfl dx through gravity.  Inactive in
    # ordinary runs (the flume: 0.13 s against ~0.008 s from the waves).
    acc = 0.0
    for i in range(2, n + 2):
        acc = max(acc, g * abs(sin_t[i]))
    dt_acc = math.sqrt(cfl * dx / acc) if acc > 0.0 else math.inf
    # @if rk2
    always_two = True
    # @else
    always_two = False
    # @end
    while t < t_stop:
        if steps >= max_steps:
            status = ST_STEPS
            break
        a = max(2, lo - 2)
        b = min(n + 1, hi + 2)
        fill_ghosts(h, q, m, n)
        # @if hancock
        # The predictor needs dt before the fluxes: estimate it from the cell
        # speeds and the last step's face speeds, and redo the fluxes if the
        # estimate was far off.
        cmax = coefficients(h, q, m, w, a, b, n, x, cos_t, g, k_a, k_p,
                            lam_head, lam_body, head_frac, ramp_frac, h_dry)
        sest = max(cmax, s_prev)
        dt = t_stop - t if sest <= 0.0 else min(cfl * dx / sest, dt_acc, t_stop - t)
        smax = fluxes(h, q, w, a, b, sin_t, cos_t, kappa, h_dry, dt, dx, g, tan_phi, nu_c)
        if smax * dt > 1.5 * cfl * dx:
            dt = min(cfl * dx / smax, dt_acc)
            smax = fluxes(h, q, w, a, b, sin_t, cos_t, kappa, h_dry, dt, dx, g, tan_phi, nu_c)
        s_prev = smax
        if not (smax < 1.0e300):
            st_i[I_FAIL] = a
            status = ST_FAILED
            break
        # @else
        smax = faces(h, q, m, w, a, b, n, x, sin_t, cos_t, kappa, g, k_a, k_p,
                     lam_head, lam_body, head_frac, ramp_frac, h_dry, 0.0, dx, tan_phi, nu_c)
        if not (smax < 1.0e300):
            st_i[I_FAIL] = a
            status = ST_FAILED
            break
        if smax <= 0.0:
            dt = t_stop - t
        else:
            dt = min(cfl * dx / smax, dt_acc, t_stop - t)
        # @end
        if smax <= 0.0 and early_stop:
            # Every face has both sides at or below h_dry: no wave can move
            # anything, ever; the state is final (only dry films are left).
            status = ST_STOPPED
            break
        # One-stage schemes take a step from complete rest with two stages
        # (Heun): from rest every face is a rest face, so a single stage would
        # accelerate cells without moving mass (energy up by O(dt^2)); the
        # second stage moves it.  Rest that friction holds stays exact.
        two = always_two or at_rest
        out = 0.0
        tries = 0
        while True:
            # @if hancock
            if tries > 0:
                fluxes(h, q, w, a, b, sin_t, cos_t, kappa, h_dry, dt, dx, g, tan_phi, nu_c)
            # @end
            bad = update(h, q, m, h2, q2, m2, w, a, b, dt, dx, sin_t, cos_t, kappa,
                         g, tan_phi, nu_c, h_dry, h_scale)
            clip = w[W_S, 0]
            out = w[W_FH, n + 2] if b == n + 1 else 0.0
            if bad == 0 and two:
                # The two cells beside the range on each side are dry (or
                # ghosts); give stage 2 their values.
                for i in (a - 2, a - 1, b + 1, b + 2):
                    h2[i] = h[i]
                    q2[i] = q[i]
                    m2[i] = m[i]
                fill_ghosts(h2, q2, m2, n)
                faces(h2, q2, m2, w, a, b, n, x, sin_t, cos_t, kappa, g, k_a, k_p,
                      lam_head, lam_body, head_frac, ramp_frac, h_dry, dt, dx, tan_phi, nu_c)
                bad = update(h2, q2, m2, hn, qn, mn, w, a, b, dt, dx, sin_t, cos_t,
                             kappa, g, tan_phi, nu_c, h_dry, h_scale)
                clip = 0.5 * (clip + w[W_S, 0])
                if b == n + 1:
                    out = 0.5 * (out + w[W_FH, n + 2])
            if bad > -1 - (n + 4) and bad < 0 and tries < 20:
                # A negative depth: the wave-speed estimate was too small.
                dt *= 0.5
                tries += 1
                continue
            break
        if bad != 0:
            c = -1 - bad
            st_i[I_FAIL] = c if c < n + 4 else c - (n + 4)
            status = ST_FAILED
            break
        # Commit, and find what the next step needs: the wet range (it can
        # grow by at most one cell a step, CFL <= 1), whether anything moves,
        # and the depth scale.
        moving = False
        changed = False
        nlo = b + 1
        nhi = a - 1
        h_scale = 0.0
        t_new = t + dt
        ks0 = st_i[I_SNAP]
        ks1 = ks0
        while ks1 < snap_t.shape[0] and snap_t[ks1] <= t_new:
            ks1 += 1
        for i in range(a, b + 1):
            h_old = h[i]
            q_old = q[i]
            m_old = m[i]
            if two:
                hh = 0.5 * (h[i] + hn[i])
                # Friction stopped the cell in both stages, the first of them
                # a whole step from q^n: it stops within this step.  (Averaging
                # would only halve q each step and never reach 0.)  An averaged
                # depth at or below h_dry is dry and carries no momentum.
                if (q2[i] == 0.0 and qn[i] == 0.0) or hh <= h_dry:
                    qq = 0.0
                else:
                    qq = 0.5 * (q[i] + qn[i])
                # @if frame_material
                m[i] = 0.5 * (m[i] + mn[i])
                # @end
            else:
                hh = h2[i]
                qq = q2[i]
                # @if frame_material
                m[i] = m2[i]
                # @end
            if hh != h_old:
                changed = True
            h[i] = hh
            q[i] = qq
            for ks in range(ks0, ks1):
                fr = (snap_t[ks] - t) / dt
                snap_h[ks, i] = h_old + fr * (hh - h_old)
                snap_q[ks, i] = q_old + fr * (qq - q_old)
                snap_m[ks, i] = m_old + fr * (m[i] - m_old)
            if qq != 0.0:
                moving = True
            if hh > 0.0:
                nlo = min(nlo, i)
                nhi = max(nhi, i)
            h_scale = max(h_scale, hh)
        st_f[F_OUT] += dt * out
        st_f[F_CLIP] += dx * clip
        st_f[F_DT] = dt
        steps += 1
        cells += b - a + 1
        st_i[I_SNAP] = ks1
        # Gauges: arrival interpolated within the step; peak over every step.
        for k in range(ng):
            d = gauge_depth(h, gauge_i[k], gauge_w[k])
            gnew[k] = d
            if d > threshold and math.isnan(arrival[k]):
                arrival[k] = t + dt * (threshold - gprev[k]) / (d - gprev[k])
            if d > peak[k]:
                peak[k] = d
        kh = st_i[I_HYD]
        while kh < nh and kh * hyd_dt <= t_new * (1.0 + 1.0e-12):
            frac = (kh * hyd_dt - t) / dt
            frac = min(max(frac, 0.0), 1.0)
            for k in range(ng):
                hyd[k, kh] = gprev[k] + frac * (gnew[k] - gprev[k])
            kh += 1
        st_i[I_HYD] = kh
        for k in range(ng):
            gprev[k] = gnew[k]
        t = t_new
        if nhi < nlo:
            status = ST_EMPTY
            lo = 2
            hi = 2
            break
        lo = nlo
        hi = nhi
        if early_stop and at_rest and not moving and not changed:
            # This step started and ended with every cell at rest and moved no
            # mass: friction held every cell, and the next step would repeat
            # it exactly.  The state is final.
            status = ST_STOPPED
            break
        at_rest = not moving
    st_f[F_T] = t
    st_i[I_STEPS] = steps
    st_i[I_CELLS] = cells
    st_i[I_STATUS] = status
    st_i[I_LO] = lo
    st_i[I_HI] = hi
