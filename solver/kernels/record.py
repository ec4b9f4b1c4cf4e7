"""The gauges, hydrographs and snapshots of a time step: the time stepper's bookkeeping.

Nothing here depends on a kernel's choice of effects and scheme, so these are
module-level numba functions, compiled once and cached for every choice
(:mod:`solver.kernels.stepper` calls them through this module).
"""

import math

from numba import njit

from solver.kernels import grid
from solver.kernels.layout import (
    DEPTH,
    G_ARRIVAL,
    G_NEW,
    G_PEAK,
    G_PREV,
    I_HYD,
    I_SNAP,
    MOMENTUM,
    TRACER,
)
from solver.kernels.physics import JIT


@njit(**JIT)
def observe(h, q, lh, t, dt, a, b, gauge_i, gauge_w, gst, hyd, hyd_dt, threshold,
            snap_t, snap, st_i):
    """Record what the step from t to t + dt crossed: snapshots, gauges, hydrographs.

    Snapshots: the state at each ``snap_t`` inside the step, interpolated
    linearly between its start (which :func:`keep_snapshot_starts` left in ``snap``)
    and its end, so the time steps never depend on what is written out.
    Gauges: arrival interpolated within the step, peak over every step.
    Hydrographs: every sample inside the step, interpolated.
    """
    t_new = t + dt
    ks0 = st_i[I_SNAP]
    ks1 = ks0
    while ks1 < snap_t.shape[0] and snap_t[ks1] <= t_new:
        ks1 += 1
    for ks in range(ks0, ks1):
        fr = (snap_t[ks] - t) / dt
        for i in range(a, b + 1):
            s_h = snap[DEPTH, ks, i]
            s_q = snap[MOMENTUM, ks, i]
            s_lh = snap[TRACER, ks, i]
            snap[DEPTH, ks, i] = s_h + fr * (h[i] - s_h)
            snap[MOMENTUM, ks, i] = s_q + fr * (q[i] - s_q)
            snap[TRACER, ks, i] = s_lh + fr * (lh[i] - s_lh)
    st_i[I_SNAP] = ks1
    gprev = gst[G_PREV]
    gnew = gst[G_NEW]
    for k in range(gauge_i.shape[0]):
        d = grid.gauge_depth(h, gauge_i[k], gauge_w[k])
        gnew[k] = d
        if d > threshold and math.isnan(gst[G_ARRIVAL, k]):
            gst[G_ARRIVAL, k] = t + dt * (threshold - gprev[k]) / (d - gprev[k])
        if d > gst[G_PEAK, k]:
            gst[G_PEAK, k] = d
    kh = st_i[I_HYD]
    while kh < hyd.shape[1] and kh * hyd_dt <= t_new * (1.0 + 1.0e-12):
        frac = (kh * hyd_dt - t) / dt
        frac = min(max(frac, 0.0), 1.0)
        for k in range(gauge_i.shape[0]):
            hyd[k, kh] = gprev[k] + frac * (gnew[k] - gprev[k])
        kh += 1
    st_i[I_HYD] = kh
    for k in range(gauge_i.shape[0]):
        gprev[k] = gnew[k]


@njit(**JIT)
def keep_snapshot_starts(h, q, lh, a, b, t_new, snap_t, snap, st_i):
    """Keep the state at the start of every snapshot the step to t_new crosses in ``snap``.

    :func:`observe` then interpolates between it and the step's end.
    """
    ks = st_i[I_SNAP]
    while ks < snap_t.shape[0] and snap_t[ks] <= t_new:
        for i in range(a, b + 1):
            snap[DEPTH, ks, i] = h[i]
            snap[MOMENTUM, ks, i] = q[i]
            snap[TRACER, ks, i] = lh[i]
        ks += 1


@njit(**JIT)
def clear_outside(h, q, lh, a, b, na, nb):
    """Zero cells a..b of a state buffer outside na..nb (the stepper's advance: the spare state)."""
    for i in range(a, min(na, b + 1)):
        h[i] = 0.0
        q[i] = 0.0
        lh[i] = 0.0
    for i in range(max(nb + 1, a), b + 1):
        h[i] = 0.0
        q[i] = 0.0
        lh[i] = 0.0
