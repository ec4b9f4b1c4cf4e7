"""Savage and Hutter's Lagrangian finite differences for Iverson's (1997) eq. (1).

The scheme of the seed's own computation (Savage & Hutter 1989,
doi:10.1017/S0022112089000340; 1991, doi:10.1007/BF01175958): the mass is cut
into elements of fixed volume between nodes that move with the flow.  An
element's depth is its area (volume per unit width) over its current length,
so mass is exact by construction, and a pore-pressure ratio attached to an
element rides with it exactly (the material frame without smearing).

Nodes i = 0..N (x_i along the bed, velocity u_i), elements j = 0..N-1 between
nodes j and j+1 (area A_j, depth h_j = A_j / (x_{j+1} - x_j)).  At each node

    du/dt = g sin(th) - g cos(th) [k d((1 - lam) h)/dx + d(lam h)/dx]
            - friction - drag + nu_a d2u/dx2,

the depth gradient by central differences of the two neighbouring elements
over the distance between their centres, with zero depth beyond the front and
the tail (whose nodes carry zero depth); k from the strain rate at the node
(``physics.earth_k``, the same continuous ramp as the finite-volume schemes);
friction g_n (1 - lam) tan(phi_bed) as a projection (``physics.coulomb``: it
stops a node, never reverses it) and the drag nu u / h^2 implicit, both after
the explicit forces, with lam and h the mean of the node's elements.  The
artificial viscosity nu_a d2u/dx2 keeps the scheme stable where the flow
compresses (Tai et al. 2001, doi:10.3189/172756401781818617, nu_a = 0.01-0.03
in units of L sqrt(g L)); where a shock forms the scheme oscillates (Tai,
Noelle, Gray & Hutter 2002, doi:10.1006/jcph.2001.6946).

Time: Heun's two stages (positions with the stage's starting velocities);
in each, the explicit forces, then the artificial viscosity by backward Euler
(a tridiagonal solve), then friction and drag; a node that friction stops in
both stages is at rest.  dt from the elements' wave speed relative to the
nodes, sqrt(beta h), plus the rate at which its nodes close in on it, and
from the acceleration with which they can close in (gravity against uneven
friction in a thin layer).  Nodes that would cross end the run (a failure
the caller reports, exit 3), never a silent answer.

As in :mod:`solver.kernels.stepper`, :func:`make_lagrangian` captures the
effects a scene calls for as frozen booleans, so an effect that is off is not
in the compiled code; the pieces are ``register_jitable`` closures and the
entry point an ``njit(cache=True)`` closure (see that module's header).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from numba import njit

from solver.kernels import physics
from solver.kernels.layout import (
    EXTENT_FRACTION,
    F_DT,
    F_OUT,
    F_T,
    G_ARRIVAL,
    G_NEW,
    G_PEAK,
    G_PREV,
    I_FAIL,
    I_HYD,
    I_SNAP,
    I_STATUS,
    I_STEPS,
    ST_EMPTY,
    ST_FAILED,
    ST_STEPS,
    ST_STOPPED,
    ST_TIME,
)
from solver.kernels.stepper import JIT, SOURCE_DIGEST, checked_choice, choice_tag, named
from solver.kernels.stepper import piece as _piece

#: node arrays lx[NL, N + 1]: position (m), velocity (m/s), and the stage buffers
L_X = 0
L_U = 1
L_X1 = 2     # stage 1: positions, velocities
L_U1 = 3
L_X2 = 4     # stage 2
L_U2 = 5
L_ACC = 6    # explicit acceleration (m/s2)
L_TAU = 7    # friction deceleration (m/s2)
L_DRAG = 8   # drag coefficient nu / h^2 (1/s)
L_TA = 9     # the implicit artificial viscosity's tridiagonal system: sub-diagonal,
L_TB = 10    # diagonal,
L_TC = 11    # super-diagonal,
L_TR = 12    # right-hand side, then solution
L_Q = 13     # the shock viscosity's pressure of element j (m3/s2)
NL = 14
#: element arrays le[NE, N]: area (m2, fixed), pore-pressure ratio, depth (m)
E_AREA = 0
E_LAM = 1
E_H = 2
NE = 3

_DIGEST = SOURCE_DIGEST
#: the shock viscosity's quadratic and linear coefficients (-): the usual 1-2 and 0.1-0.5
SHOCK_Q2 = 1.0
SHOCK_Q1 = 0.25


@dataclass(frozen=True)
class Lagrangian:
    """The compiled Lagrangian stepper for one (effects, frame)."""

    effects: frozenset
    frame: str
    advance: object


_made: dict = {}


def make_lagrangian(effects, frame: str = "flow") -> Lagrangian:
    """The Lagrangian stepper that computes exactly ``effects`` (names of
    :data:`solver.kernels.options.EFFECTS`) in the pore-pressure ``frame``."""
    key = checked_choice(effects, frame)
    if key not in _made:
        _made[key] = _build(*key)
    return _made[key]


def _build(effects: frozenset, frame: str) -> Lagrangian:
    BED_FRICTION = "bed_friction" in effects
    PORE_PRESSURE = "pore_pressure" in effects
    EARTH_PRESSURE = "earth_pressure" in effects
    VISCOUS = "viscous" in effects
    CURVATURE = "curvature" in effects
    FLOW_FRAME = PORE_PRESSURE and frame != "material"
    CONSOLIDATION = "consolidation" in effects and not FLOW_FRAME  # (checked_choice)
    DIGEST = _DIGEST
    tag = choice_tag(*sorted(effects), frame)

    def piece(fn):
        """:data:`stepper.piece`, under a name that says the choice (stepper.named)."""
        return _piece(named(fn, tag))

    @piece
    def bed_at(bed_x, bed_sin, bed_cos, bed_kappa, xq):
        """(sin th, cos th, kappa) of the bed at xq, linear between the bed table's points."""
        n = bed_x.shape[0]
        d = bed_x[1] - bed_x[0]
        s = (xq - bed_x[0]) / d
        j = int(math.floor(s))
        if j < 0:
            return bed_sin[0], bed_cos[0], bed_kappa[0]
        if j >= n - 1:
            return bed_sin[n - 1], bed_cos[n - 1], bed_kappa[n - 1]
        f = s - j
        return (bed_sin[j] + f * (bed_sin[j + 1] - bed_sin[j]),
                bed_cos[j] + f * (bed_cos[j + 1] - bed_cos[j]),
                bed_kappa[j] + f * (bed_kappa[j + 1] - bed_kappa[j]))

    @piece
    def elements(x, le, c):
        """Element depths from their areas; the flow-frame lam from each element's place
        along the current length (front 0, tail 1).  Returns the failure: the first
        element whose length is not positive, else -1."""
        n = x.shape[0] - 1
        area = le[E_AREA]
        h = le[E_H]
        lam = le[E_LAM]
        for j in range(n):
            d = x[j + 1] - x[j]
            if not d > 0.0:
                return j
            h[j] = area[j] / d
        if FLOW_FRAME:
            # the extent as the finite volumes take it (physics.flow_frame_extent):
            # EXTENT_FRACTION of the mass lies beyond each end, each element's area
            # spread evenly over its length
            total = 0.0
            for j in range(n):
                total += area[j]
            part = EXTENT_FRACTION * total
            x_tail = x[0]
            acc = 0.0
            for j in range(n):
                if acc + area[j] > part:
                    x_tail = x[j] + (x[j + 1] - x[j]) * (part - acc) / area[j]
                    break
                acc += area[j]
            x_front = x[n]
            acc = 0.0
            for j in range(n - 1, -1, -1):
                if acc + area[j] > part:
                    x_front = x[j + 1] - (x[j + 1] - x[j]) * (part - acc) / area[j]
                    break
                acc += area[j]
            inv = 1.0 / max(x_front - x_tail, 1e-300)
            for j in range(n):
                s = (x_front - 0.5 * (x[j] + x[j + 1])) * inv
                lam[j] = physics.flow_frame_lambda(min(max(s, 0.0), 1.0), c.lam_head,
                                                   c.lam_body, c.head_fraction,
                                                   c.ramp_fraction)
        return -1

    @piece
    def forces(x, u, le, lx, bed, c, nu_a, x_wall):
        """Explicit acceleration, friction and drag at every node into lx (L_ACC, L_TAU,
        L_DRAG); returns the largest (sqrt(beta h) + compression speed) / dx, or
        sqrt(closing acceleration / (2 dx)), over the elements (1/s), which sets dt.

        Mass-lumped: a node carries half of each of its elements' area, m_i, and
        the depth-integrated pressure beta h^2 / 2 of the elements on its two
        sides pushes it, with beta = g cos(th) (k (1 - lam) + lam) at the node
        (k multiplies the gradient, it is not differentiated: the finite-volume
        schemes do the same per cell), plus the pore-pressure part
        -g cos(th) (1 - k) h^2 dlam/dx.  Beyond the front and the tail the depth
        is zero; against the upslope wall, its mirror image.
        """
        n = x.shape[0] - 1
        h = le[E_H]
        lam = le[E_LAM]
        area = le[E_AREA]
        acc = lx[L_ACC]
        tau = lx[L_TAU]
        drag = lx[L_DRAG]
        g = c.g
        q = lx[L_Q]
        # the shock viscosity of each element (von Neumann & Richtmyer 1950,
        # doi:10.1063/1.1699639): a pressure only where its nodes close in,
        # quadratic and linear in the closing speed, zero in expansion and at rest
        for j in range(n):
            du = u[j + 1] - u[j]
            if du < 0.0:
                cj = math.sqrt(g * h[j])
                q[j] = h[j] * (SHOCK_Q2 * du * du - SHOCK_Q1 * cj * du)
            else:
                q[j] = 0.0
        for i in range(n + 1):
            wall = i == 0 and x[0] <= x_wall
            if i > 0:
                hl = h[i - 1]
                ll = lam[i - 1]
                al = area[i - 1]
                dl = x[i] - x[i - 1]
            else:
                hl = h[0] if wall else 0.0
                ll = lam[0]
                al = 0.0
                dl = 0.0
            if i < n:
                hr = h[i]
                lr = lam[i]
                ar = area[i]
                dr = x[i + 1] - x[i]
            else:
                hr = 0.0
                lr = lam[n - 1]
                ar = 0.0
                dr = 0.0
            mass = 0.5 * (al + ar)
            hn = mass / (0.5 * (dl + dr))  # the node's depth: its mass over its length
            ln = lam[i - 1] if i == n else (lam[0] if i == 0 else 0.5 * (ll + lr))
            sin_t, cos_t, kappa = bed_at(bed[0], bed[1], bed[2], bed[3], x[i])
            if EARTH_PRESSURE:
                il = i - 1 if i > 0 else 0
                ir = i + 1 if i < n else n
                k = physics.earth_k((u[ir] - u[il]) / (x[ir] - x[il]), physics.EP_RATE,
                                    c.k_a, c.k_p)
            else:
                k = 1.0
            gc = g * cos_t
            if PORE_PRESSURE:
                beta = gc * (k * (1.0 - ln) + ln)
            else:
                beta = gc * k
            force = -beta * 0.5 * (hr * hr - hl * hl)
            qr = q[i] if i < n else 0.0
            ql = q[i - 1] if i > 0 else (q[0] if wall else 0.0)
            force -= qr - ql
            if EARTH_PRESSURE and PORE_PRESSURE:
                force -= gc * (1.0 - k) * hn * hn * (lr - ll)
            acc[i] = g * sin_t + force / mass
            if BED_FRICTION:
                if CURVATURE:
                    gn = physics.normal_acceleration(g, cos_t, kappa, u[i])
                else:
                    gn = gc
                if PORE_PRESSURE:
                    tau[i] = gn * (1.0 - ln) * c.tan_phi
                else:
                    tau[i] = gn * c.tan_phi
            else:
                tau[i] = 0.0
            if VISCOUS:
                drag[i] = c.nu / (hn * hn)
            else:
                drag[i] = 0.0
        # the elements' wave speed relative to the nodes, sqrt(beta h), bounded above
        # with the largest k (k_p) and cos th <= 1
        rate = 0.0
        kmax = c.k_p if EARTH_PRESSURE else 1.0
        for j in range(n):
            if PORE_PRESSURE:
                beta = g * (kmax * (1.0 - lam[j]) + lam[j])
            else:
                beta = g * kmax
            d = x[j + 1] - x[j]
            # and its compression rate: an element the nodes squeeze by more than
            # its length in a step would invert
            rate = max(rate, (math.sqrt(beta * h[j]) + max(u[j] - u[j + 1], 0.0)) / d)
            # and by the closing acceleration A its nodes can have in the step,
            # A dt^2 / 2 <= cfl^2 d: friction may hold the node ahead (at most
            # tau) while the one behind moves on, so A <= (acc_j - acc_j+1) +
            # (tau_j+1 - tau_j), each part counted where it closes.  In a thin
            # layer the wave speed allows a long step in which gravity against
            # uneven friction would run one node through the next (the
            # micrometre flume: dt 8.5 s from its 1.4 um depth, crossed in step 1)
            da = max(acc[j] - acc[j + 1], 0.0) + max(tau[j + 1] - tau[j], 0.0)
            rate = max(rate, math.sqrt(0.5 * da / d))
        return rate

    @piece
    def artificial_viscosity(x, us, lx, nu_a, dt, x_wall):
        """The artificial viscosity nu_a d2u/dx2 over dt, backward Euler, on us in place.

        Implicit, so the compressed elements of a bore (where it matters) do not
        force dt below their diffusion limit dx^2 / (2 nu_a); the matrix is
        diagonally dominant and each new u a convex combination of the old, so it
        adds no extremum and keeps rest (u = 0) exactly.  No flux through the
        front and a free tail (du/dx = 0 there: the end node takes part, over its
        half element); a tail at the upslope wall keeps its velocity (its mirror
        image, -u, is beyond it).  Before, every end node kept its velocity: a
        fixed value that the interior was smoothed towards without any reaction,
        so a tail that ran back to the wall anchored its neighbours there and
        the pile against the wall grew without bound (liquefied-viscous with
        nu_a = 0.02: element 0 at 300 m depth, dt 1e-7 s, measured).
        """
        n = x.shape[0] - 1
        ta = lx[L_TA]
        tb = lx[L_TB]
        tc = lx[L_TC]
        tr = lx[L_TR]
        for i in range(n + 1):
            tr[i] = us[i]
            if 0 < i < n:
                dl = x[i] - x[i - 1]
                dr = x[i + 1] - x[i]
                r = dt * nu_a / (0.5 * (dl + dr))
                ta[i] = -r / dl
                tc[i] = -r / dr
                tb[i] = 1.0 + r / dl + r / dr
            elif i == n and n > 0:
                dl = x[n] - x[n - 1]
                r = dt * nu_a / (0.5 * dl)
                ta[i] = -r / dl
                tc[i] = 0.0
                tb[i] = 1.0 + r / dl
            elif i == 0 and n > 0 and x[0] > x_wall:
                dr = x[1] - x[0]
                r = dt * nu_a / (0.5 * dr)
                ta[i] = 0.0
                tc[i] = -r / dr
                tb[i] = 1.0 + r / dr
            else:
                ta[i] = 0.0
                tc[i] = 0.0
                tb[i] = 1.0
        for i in range(1, n + 1):
            f = ta[i] / tb[i - 1]
            tb[i] -= f * tc[i - 1]
            tr[i] -= f * tr[i - 1]
        tr[n] /= tb[n]
        for i in range(n - 1, -1, -1):
            tr[i] = (tr[i] - tc[i] * tr[i + 1]) / tb[i]
        for i in range(n + 1):
            us[i] = tr[i]

    @piece
    def stage(x, u, xs, us, le, lx, bed, c, nu_a, x_wall, dt):
        """One forward-Euler stage from (x, u) into (xs, us): positions with the
        starting velocities, velocities with the explicit forces, then friction
        (a projection) and drag (implicit).  Returns the first crossed element or -1."""
        n = x.shape[0] - 1
        bad = elements(x, le, c)
        if bad >= 0:
            return bad
        forces(x, u, le, lx, bed, c, nu_a, x_wall)
        acc = lx[L_ACC]
        tau = lx[L_TAU]
        drag = lx[L_DRAG]
        for i in range(n + 1):
            us[i] = u[i] + dt * acc[i]
            xs[i] = x[i] + dt * u[i]
        if nu_a > 0.0:
            artificial_viscosity(x, us, lx, nu_a, dt, x_wall)
        for i in range(n + 1):
            ui = us[i]
            if BED_FRICTION:
                ui = physics.coulomb(ui, 1.0, dt, tau[i])
            if VISCOUS:
                ui = physics.viscous_drag(ui, 1.0, dt, drag[i])
            us[i] = ui
        if xs[0] < x_wall:  # the upslope wall: the tail stops at it
            xs[0] = x_wall
            us[0] = max(us[0], 0.0)
        for j in range(n):
            if not xs[j + 1] > xs[j]:
                return j
        return -1

    @piece
    def drain(le, c, dt):
        """Consolidation over the step: each element's lam relaxes at its own depth.

        The exact exponential over dt (physics.consolidate, with the element's
        lam as the tracer of a unit depth and the rate divided by its depth
        squared, which is the same solution); after the step's two stages, a
        splitting.  Returns whether any lam changed (the early stop waits).
        """
        n = le.shape[1]
        lam = le[E_LAM]
        h = le[E_H]
        changed = False
        for j in range(n):
            old = lam[j]
            new = physics.consolidate(old, 1.0, c.lam_hydrostatic,
                                      c.consolidation_rate / (h[j] * h[j]), dt)
            lam[j] = new
            changed |= new != old
        return changed

    @piece
    def gauge_depth(x, h, xg):
        """Depth (m) at xg: linear between the nodes' depths (the mean of their elements'),
        zero at the front and tail nodes, zero outside the mass."""
        n = x.shape[0] - 1
        if xg <= x[0] or xg >= x[n]:
            return 0.0
        lo = 0
        hi = n
        while hi - lo > 1:  # bisection: x is increasing
            mid = (lo + hi) // 2
            if x[mid] <= xg:
                lo = mid
            else:
                hi = mid
        h0 = 0.0 if lo == 0 else 0.5 * (h[lo - 1] + h[lo])
        h1 = 0.0 if lo + 1 == n else 0.5 * (h[lo] + h[lo + 1])
        return h0 + (h1 - h0) * (xg - x[lo]) / (x[lo + 1] - x[lo])

    @njit(**JIT)
    @(lambda fn: named(fn, tag))
    def advance(lx, le, bed, c, nu_a, x_wall, x_end, t_stop, max_steps, gauges, gst, hyd,
                snap_t, snap_x, snap_u, snap_l, st_i, st_f):
        """Advance the nodes in place from st_f[F_T] to t_stop (or max_steps).

        Parameters
        ----------
        lx : ndarray (NL, N + 1)
            Node positions (m) and velocities (m/s) in rows L_X, L_U; the rest work.
        le : ndarray (NE, N)
            Element areas (m2, fixed), pore-pressure ratios and depths (work).
        bed : ndarray (4, n_bed)
            The bed table: x (m, uniform), sin, cos, curvature (1/m).
        c : solver.kernels.layout.Constants
            The scene's numbers.
        nu_a : float
            Artificial viscosity (m2/s).
        x_wall : float
            The upslope wall (m), the finite-volume grid's back (a mirror).
        x_end : float
            The bed's end (m): area beyond it has left the domain (st_f[F_OUT]).
        gauges, gst, hyd : ndarray
            Gauge positions (m); arrival, peak, last and new depth (rows G_*); hydrographs.
        snap_t, snap_x, snap_u : ndarray
            Snapshot times (s) and the nodes at them, (n_snap, N + 1), interpolated
            within the step that crosses each.
        snap_l : ndarray (n_snap, N)
            The elements' lam at the snapshot times, with consolidation (written
            only then: without it the material frame's lam never changes).
        st_i, st_f : ndarray
            Integer and float status (solver.kernels.layout slots).
        """
        DIGEST  # noqa: B018  (in the cache key: see solver.kernels.stepper)
        x = lx[L_X]
        u = lx[L_U]
        x1 = lx[L_X1]
        u1 = lx[L_U1]
        x2 = lx[L_X2]
        u2 = lx[L_U2]
        n = x.shape[0] - 1
        ng = gauges.shape[0]
        h = le[E_H]
        area = le[E_AREA]
        t = st_f[F_T]
        steps = 0
        status = ST_TIME
        while t < t_stop:
            if steps >= max_steps:
                status = ST_STEPS
                break
            bad = elements(x, le, c)
            if bad >= 0:
                st_i[I_FAIL] = bad
                status = ST_FAILED
                break
            rate = forces(x, u, le, lx, bed, c, nu_a, x_wall)
            dt = t_stop - t
            if rate > 0.0:
                dt = min(dt, c.cfl / rate)
            bad = stage(x, u, x1, u1, le, lx, bed, c, nu_a, x_wall, dt)
            if bad < 0:
                bad = stage(x1, u1, x2, u2, le, lx, bed, c, nu_a, x_wall, dt)
            if bad >= 0:
                st_i[I_FAIL] = bad
                status = ST_FAILED
                break
            moving = False
            changed = False
            t_new = t + dt
            ks0 = st_i[I_SNAP]
            ks1 = ks0
            while ks1 < snap_t.shape[0] and snap_t[ks1] <= t_new:
                ks1 += 1
            for ks in range(ks0, ks1):
                for i in range(n + 1):
                    snap_x[ks, i] = x[i]
                    snap_u[ks, i] = u[i]
                if CONSOLIDATION:
                    for j in range(n):
                        snap_l[ks, j] = le[E_LAM, j]
            for i in range(n + 1):
                xn = 0.5 * (x[i] + x2[i])
                if u1[i] == 0.0 and u2[i] == 0.0:
                    un = 0.0  # friction stopped the node in both stages
                else:
                    un = 0.5 * (u[i] + u2[i])
                if xn != x[i]:
                    changed = True
                if un != 0.0:
                    moving = True
                x[i] = xn
                u[i] = un
            for ks in range(ks0, ks1):
                fr = (snap_t[ks] - t) / dt
                for i in range(n + 1):
                    snap_x[ks, i] += fr * (x[i] - snap_x[ks, i])
                    snap_u[ks, i] += fr * (u[i] - snap_u[ks, i])
            st_i[I_SNAP] = ks1
            bad = elements(x, le, c)
            if bad >= 0:
                st_i[I_FAIL] = bad
                status = ST_FAILED
                t = t_new
                break
            drained = False
            if CONSOLIDATION:
                drained = drain(le, c, dt)
                for ks in range(ks0, ks1):
                    fr = (snap_t[ks] - t) / dt
                    for j in range(n):
                        snap_l[ks, j] += fr * (le[E_LAM, j] - snap_l[ks, j])
            for k in range(ng):
                d = gauge_depth(x, h, gauges[k])
                gst[G_NEW, k] = d
                if d > c.threshold and math.isnan(gst[G_ARRIVAL, k]):
                    gst[G_ARRIVAL, k] = t + dt * (c.threshold - gst[G_PREV, k]) \
                        / (d - gst[G_PREV, k])
                if d > gst[G_PEAK, k]:
                    gst[G_PEAK, k] = d
            kh = st_i[I_HYD]
            while kh < hyd.shape[1] and kh * c.hyd_dt <= t_new * (1.0 + 1.0e-12):
                frac = min(max((kh * c.hyd_dt - t) / dt, 0.0), 1.0)
                for k in range(ng):
                    hyd[k, kh] = gst[G_PREV, k] + frac * (gst[G_NEW, k] - gst[G_PREV, k])
                kh += 1
            st_i[I_HYD] = kh
            for k in range(ng):
                gst[G_PREV, k] = gst[G_NEW, k]
            st_f[F_DT] = dt
            steps += 1
            t = t_new
            out = 0.0
            for j in range(n):
                if x[j] >= x_end:
                    out += area[j]
                elif x[j + 1] > x_end:
                    out += area[j] * (x[j + 1] - x_end) / (x[j + 1] - x[j])
            st_f[F_OUT] = out
            if x[0] >= x_end:
                status = ST_EMPTY
                break
            if c.early_stop and not moving and not changed and not drained:
                status = ST_STOPPED  # every node held by friction: nothing changes again
                break
        st_f[F_T] = t
        st_i[I_STEPS] = steps
        st_i[I_STATUS] = status

    return Lagrangian(effects, frame, advance)
