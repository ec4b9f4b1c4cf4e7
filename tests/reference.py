"""A slow, vectorised NumPy re-implementation of one kernel step, for testing.

It follows the discretisation described in :mod:`solver.kernels.stepper`
(HLL faces on reconstructed depth and velocity, rest faces between resting
cells, per-cell pressure coefficient, the earth-pressure ramp's stress by
linearised backward Euler, implicit friction and drag, the signal-speed cap
on |v|, MUSCL-Hancock or SSP-RK2 at second order) but is written
independently with whole-array operations, so a
slip in the numba kernel's index arithmetic or effect blocks shows up as a
difference.  All arrays are ghosted (n + 4 cells), as the kernel's.
"""

import numpy as np

EXTENT_FRACTION = 1.0e-3
K_NEIGHBOUR = 1.0e-2
EP_RATE = 0.5  # 1/s


def nweight(hn, hc, hd):
    """Weight of a neighbour of depth hn in the gradient of a cell of depth hc."""
    return np.clip(hn / np.maximum(K_NEIGHBOUR * hc, hd) - 1.0, 0.0, 1.0)


def limiter(name, a, b):
    if name == "zero":
        return np.zeros_like(a)
    same = a * b > 0
    if name != "minmod":
        raise ValueError(f"limiter {name!r}: the kernels have zero and minmod")
    return np.where(same, np.where(np.abs(a) < np.abs(b), a, b), 0.0)


def ghosts(h, q, m):
    n = h.size - 4
    for arr, sgn in ((h, 1), (q, -1), (m, 1)):
        arr[1], arr[0] = sgn * arr[2], sgn * arr[3]
        arr[n + 2] = arr[n + 3] = arr[n + 1]


def lam_field(h, m, x, P, a, b):
    if not P["pore"]:
        return np.zeros_like(h)
    if P["frame"] == "material":
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            lam = np.where(h > P["h_dry"], np.clip(m / h, 0, 1), 0.0)
        return lam
    # the extent: EXTENT_FRACTION of the mass lies behind the tail and as much
    # ahead of the front, the mass of a cell spread evenly over it
    dx = x[3] - x[2]
    seg = h[a:b + 1]
    part = EXTENT_FRACTION * seg.sum()
    left = x[a:b + 1] - 0.5 * dx
    cum = np.concatenate([[0.0], np.cumsum(seg)])          # mass behind each face
    if seg.sum() <= 0:
        tail, xf = left[0], left[-1] + dx
    else:
        j = np.nonzero(cum[1:] > part)[0][0]
        tail = left[j] + dx * (part - cum[j]) / seg[j]
        rcum = np.concatenate([[0.0], np.cumsum(seg[::-1])])  # mass ahead of each face
        j = np.nonzero(rcum[1:] > part)[0][0]
        k = seg.size - 1 - j
        xf = left[k] + dx - dx * (part - rcum[j]) / seg[k]
    length = max(xf - tail, dx)
    s = np.clip((xf - x) / length, 0, 1)
    head, body, hf, rf = P["lam"]
    lam = np.where(s <= hf, head,
                   np.where(s < hf + rf, head + (body - head) * (s - hf) / max(rf, 1e-300), body))
    return lam


def stage(h, q, m, dt, x, P, a, b):
    """One forward-Euler stage on cells a..b; returns (hn, qn, mn, smax, fh)."""
    h, q, m = h.copy(), q.copy(), m.copy()
    ghosts(h, q, m)
    hd = P["h_dry"]
    g = P["g"]
    N = h.size
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        v = np.where(h > hd, q / h, 0.0)
    lam = lam_field(h, m, x, P, a, b)
    # earth pressure coefficient per cell: a linear ramp from k_a (strain rate
    # >= 0) to k_p (strain rate <= -EP_RATE); each neighbour's difference
    # weighted 0 below K_NEIGHBOUR of the cell's depth, 1 above twice that
    nwl, nwr = nweight(np.roll(h, 1), h, hd), nweight(np.roll(h, -1), h, hd)
    if P["earth"]:
        vx = ((v - np.roll(v, 1)) * nwl + (np.roll(v, -1) - v) * nwr) / (2 * P["dx"])
        ramp = np.clip(-vx / EP_RATE, 0.0, 1.0)
        k = P["k_a"] + (P["k_p"] - P["k_a"]) * ramp
        K = k * (1 - lam) + lam if P["pore"] else k
    else:
        k = np.ones(N)
        K = np.ones(N)
    beta = g * P["cos_t"] * K
    cmax = np.max((np.abs(v) + np.sqrt(beta * h))[a - 1:b + 2])
    if dt is None:  # MUSCL-Hancock's dt estimate from the cell speeds
        return cmax
    # reconstruction (first order is the zero slope)
    if P["order2"] or P["hancock"]:
        dh_m = h - np.roll(h, 1)
        dh_p = np.roll(h, -1) - h
        sh = limiter(P["limiter"], dh_m, dh_p)
        wet_m = np.roll(h, 1) > hd
        wet_p = np.roll(h, -1) > hd
        dv_m = np.where(wet_m, v - np.roll(v, 1), 0.0)
        dv_p = np.where(wet_p, np.roll(v, -1) - v, 0.0)
        sv = np.where(h > hd, limiter(P["limiter"], dv_m, dv_p), 0.0)
        hw, he = h - 0.5 * sh, h + 0.5 * sh
        vw = np.where(h > hd, v - 0.5 * sv, 0.0)
        ve = np.where(h > hd, v + 0.5 * sv, 0.0)
        if P["hancock"]:
            hdx = 0.5 * dt / P["dx"]
            hs = h - hdx * (v * sh + h * sv)
            vs = v - hdx * (v * sv + beta * sh) + 0.5 * dt * g * P["sin_t"]
            if P["earth"] and P["pore"]:
                # half a step of the source -g cos th (1 - k) h dlam/dx (per unit mass)
                lam_x = (((lam - np.roll(lam, 1)) * nwl + (np.roll(lam, -1) - lam) * nwr)
                         / (2 * P["dx"]))
                vs = vs - 0.5 * dt * g * P["cos_t"] * (1 - k) * h * lam_x
            gn = g * P["cos_t"]
            if P["curvature"]:
                gn = np.maximum(gn + P["kappa"] * v ** 2, 0.0)
            tau = gn * (1 - lam) * P["tan_phi"] if P["friction"] else 0.0 * h
            nu = P["nu"] if P["viscous"] else 0.0
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                amag = np.abs(vs) - 0.5 * dt * tau
                vs = np.where(amag <= 0, 0.0, np.sign(vs) * amag / (1 + 0.5 * dt * nu / h ** 2))
            pw_, pe_ = hs - 0.5 * sh, hs + 0.5 * sh
            bad = (pw_ < 0) | (pe_ < 0)
            wet = h > hd
            hw = np.where(wet, np.where(bad, h, pw_), hw)
            he = np.where(wet, np.where(bad, h, pe_), he)
            vw = np.where(wet, np.where(bad, v, vs - 0.5 * sv), 0.0)
            ve = np.where(wet, np.where(bad, v, vs + 0.5 * sv), 0.0)
    else:
        hw = he = h
        vw = ve = v
    f = np.arange(a, b + 2)
    hl, vl_, hr, vr_ = he[f - 1], ve[f - 1], hw[f], vw[f]
    bf = np.maximum(beta[f - 1], beta[f])
    wl, wr = hl > hd, hr > hd
    cl = np.where(wl, np.sqrt(bf * np.where(wl, hl, 0)), 0.0)
    cr = np.where(wr, np.sqrt(bf * np.where(wr, hr, 0)), 0.0)
    sl = np.where(~wr, vl_ - cl, np.where(~wl, vr_ - 2 * cr, np.minimum(vl_ - cl, vr_ - cr)))
    sr = np.where(~wr, vl_ + 2 * cl, np.where(~wl, vr_ + cr, np.maximum(vl_ + cl, vr_ + cr)))
    ql, qr = hl * vl_, hr * vr_
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        inv = 1.0 / (sr - sl)
        fh = np.where(sl >= 0, ql,
                      np.where(sr <= 0, qr, (sr * ql - sl * qr + sl * sr * (hr - hl)) * inv))
        fa = np.where(sl >= 0, ql * vl_, np.where(sr <= 0, qr * vr_,
                      (sr * ql * vl_ - sl * qr * vr_ + sl * sr * (qr - ql)) * inv))
        pw = np.where(sl >= 0, 0.5 * hl ** 2, np.where(sr <= 0, 0.5 * hr ** 2,
                      0.5 * (sr * hl ** 2 - sl * hr ** 2) * inv))
    spd = np.maximum(np.abs(sl), np.abs(sr))
    dry = ~wl & ~wr
    rest = (q[f - 1] == 0) & (q[f] == 0)
    fh = np.where(dry | rest, 0.0, fh)
    fa = np.where(dry | rest, 0.0, fa)
    pw = np.where(dry, 0.0, np.where(rest, 0.25 * (hl ** 2 + hr ** 2), pw))
    spd = np.where(dry, 0.0, np.where(rest, 2 * np.maximum(cl, cr), spd))
    # the tracer: lam reconstructed as the depth (limited, dry neighbours give no
    # slope), moved half a step by lam_t = -v lam_x in the Hancock step
    if P["order2"] or P["hancock"]:
        dl_m = np.where(np.roll(h, 1) > hd, lam - np.roll(lam, 1), 0.0)
        dl_p = np.where(np.roll(h, -1) > hd, np.roll(lam, -1) - lam, 0.0)
        sl = np.where(h > hd, limiter(P["limiter"], dl_m, dl_p), 0.0)
        c = 0.5 * dt / P["dx"] if P["hancock"] else 0.0
        lam_e, lam_w = lam + sl * (0.5 - c * v), lam - sl * (0.5 + c * v)
    else:
        lam_e = lam_w = lam
    fm = fh * np.where(fh > 0, lam_e[f - 1], lam_w[f])
    if a == 2:
        fh[0] = 0.0
        fm[0] = 0.0
    smax = spd.max()
    FH, FA, PW, FM = (np.zeros(N) for _ in range(4))
    FH[f], FA[f], PW[f], FM[f] = fh, fa, pw, fm
    i = np.arange(a, b + 1)
    r = dt / P["dx"]
    hn = h[i] - r * (FH[i + 1] - FH[i])
    hn = np.where((hn < 0) & (hn >= -1e-14 * h[a:b + 1].max()), 0.0, hn)
    # MUSCL-Hancock (one stage, second order): the sources see the mid-step depth
    hm = 0.5 * (h[i] + hn) if (P["hancock"] and P["order2"]) else h[i]
    qs = (q[i] - r * ((FA[i + 1] - FA[i]) + beta[i] * (PW[i + 1] - PW[i]))
          + dt * g * P["sin_t"][i] * hm)
    acc = g * np.abs(P["sin_t"][i])  # the accelerations that can raise a speed in dt
    if P["earth"] and P["pore"]:
        hc = h[i]
        dlam = (lam[i] - lam[i - 1]) * nwl[i] + (lam[i + 1] - lam[i]) * nwr[i]
        src = np.where(hc > hd, g * P["cos_t"][i] * (1 - k[i]) * hm * dlam * (0.5 / P["dx"]), 0.0)
        qs = qs - dt * src * hm
        acc = acc + np.abs(src)
    if P["earth"]:  # the ramp's stress implicitly, before friction sees the forces
        qs = earth_pressure_implicit(h[i], q[i], hn, qs, vx[i], lam[i], P["cos_t"][i], P, dt)
    gn = g * P["cos_t"][i]
    if P["curvature"]:
        gn = np.maximum(gn + P["kappa"][i] * v[i] ** 2, 0.0)
    tau = gn * (1 - lam[i]) * P["tan_phi"] if P["friction"] else np.zeros(i.size)
    nu = P["nu"] if P["viscous"] else 0.0
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        amag = np.abs(qs) - dt * tau * hn
        qq = np.where(amag <= 0, 0.0, np.sign(qs) * amag / (1 + dt * nu / hn ** 2))
    # the signal-speed cap: |v| <= max over i-1..i+1 of |v| + 2 sqrt(beta h), plus acc dt
    sig = np.abs(v) + 2 * np.sqrt(beta * np.maximum(h, 0.0))
    vcap = np.maximum(np.maximum(sig[i - 1], sig[i]), sig[i + 1]) + dt * acc
    qq = np.clip(qq, -vcap * hn, vcap * hn)
    qq = np.where(hn > hd, qq, 0.0)
    HN, QN, MN = h.copy(), q.copy(), m.copy()
    HN[i], QN[i] = hn, qq
    if P["pore"] and P["frame"] == "material":
        MN[i] = np.minimum(np.maximum(m[i] - r * (FM[i + 1] - FM[i]), 0.0), hn)
    return HN, QN, MN, smax, FH


def earth_pressure_implicit(h, q, hn, qn, vx, lam, cos_t, P, dt):
    """The ramp's stress change over a stage by linearised backward Euler.

    Solves hn u - dt/dx^2 [A+ (u+ - u) - A- (u - u-)] = hn u* for u = v - v^n
    (u* = qs / hn - v^n, qs the stage's momentum before friction) on the cells given, as one
    dense linear system;
    A = g cos th (1 - lam) h^2 (k_p - k_a) / (2 EP_RATE) times a window that is
    0 at rest, rises to 1 over the first quarter of the ramp and falls to 0 over
    its last quarter, taken at a
    face as the smaller of its two cells'; a face with a cell at or below h_dry
    (after the stage) couples nothing.
    """
    hd = P["h_dry"]
    wr = -vx / EP_RATE
    psi = np.clip(np.minimum(np.minimum(wr / 0.25, 1.0), (1.0 - wr) / 0.25), 0.0, 1.0)
    solid = 1.0 - lam if P["pore"] else np.ones_like(h)
    A = 0.5 * P["g"] * cos_t * solid * h ** 2 * (P["k_p"] - P["k_a"]) / EP_RATE * psi
    if not np.any(A > 0):
        return qn
    live = hn > hd
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        vn = np.where(h > hd, q / h, 0.0)
    af = dt / P["dx"] ** 2 * np.minimum(A[:-1], A[1:]) * (live[:-1] & live[1:])
    M = np.diag(np.where(live, hn, 1.0))
    M[np.arange(af.size), np.arange(af.size)] += af
    M[np.arange(1, af.size + 1), np.arange(1, af.size + 1)] += af
    M[np.arange(af.size), np.arange(1, af.size + 1)] -= af
    M[np.arange(1, af.size + 1), np.arange(af.size)] -= af
    rhs = np.where(live, qn - hn * vn, 0.0)
    u = np.linalg.solve(M, rhs)
    return np.where(live, hn * (vn + u), qn)


def step(h, q, m, x, P, a, b):
    """One whole time step (the first of a run); returns (h, q, m, dt).

    RK2 always takes two stages (Heun); the one-stage schemes take two only
    from complete rest (q = 0 everywhere).  (Assumes a bed that is not flat
    everywhere, as the tests' scenes.)
    """
    # gravity may move nothing by more than cfl dx in a step: dt <= sqrt(cfl dx / (g max|sin|))
    dt_acc = np.sqrt(P["cfl"] * P["dx"] / (P["g"] * np.abs(P["sin_t"][2:-2]).max()))
    if P["hancock"]:
        dt = min(P["cfl"] * P["dx"] / stage(h, q, m, None, x, P, a, b), dt_acc)
        _, _, _, smax, _ = stage(h, q, m, dt, x, P, a, b)
        if smax * dt > 1.5 * P["cfl"] * P["dx"]:
            dt = min(P["cfl"] * P["dx"] / smax, dt_acc)
    else:
        _, _, _, smax, _ = stage(h, q, m, 0.0, x, P, a, b)
        dt = min(P["cfl"] * P["dx"] / smax, dt_acc)
    h1, q1, m1, _, _ = stage(h, q, m, dt, x, P, a, b)
    two = (P["order2"] and not P["hancock"]) or not np.any(q[a:b + 1])
    if not two:
        return h1, q1, drained(h1, m1, dt, P, a, b), dt
    h2, q2, m2, _, _ = stage(h1, q1, m1, dt, x, P, a, b)
    i = slice(a, b + 1)
    hn, qn, mn = h.copy(), q.copy(), m.copy()
    hn[i] = 0.5 * (h[i] + h2[i])
    held = ((q1[i] == 0) & (q2[i] == 0)) | (hn[i] <= P["h_dry"])
    qn[i] = np.where(held, 0.0, 0.5 * (q[i] + q2[i]))
    if P["pore"] and P["frame"] == "material":
        mn[i] = 0.5 * (m[i] + m2[i])
    return hn, qn, drained(hn, mn, dt, P, a, b), dt


def drained(h, m, dt, P, a, b):
    """The tracer m = lam h after consolidation over dt (wet cells a..b, excess over lam_h only):
    m - (m - lam_h h) (1 - exp(-(pi^2 / 4) D dt / h^2)), the step's exact exponential."""
    if not P.get("consolidation"):
        return m
    out = m.copy()
    i = np.arange(a, b + 1)
    i = i[h[i] > P["h_dry"]]
    excess = m[i] - P["lam_h"] * h[i]
    out[i] = np.where(excess > 0.0, m[i] - excess * -np.expm1(-P["rate"] * dt / h[i] ** 2), m[i])
    return out
