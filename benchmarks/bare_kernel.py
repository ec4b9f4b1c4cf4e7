"""The full solver's speed against a bare MUSCL-Hancock HLL kernel of the same size.

The bare kernel (:func:`bare_run`) is the least a second-order finite-volume
step of this problem costs: plain shallow water (pressure g cos(th) h^2 / 2,
no earth or pore pressure, no curvature, no tracer), minmod-limited depth and
velocity, one MUSCL-Hancock stage (predictor with gravity and Coulomb
friction as a projection, HLL fluxes, update with gravity at mid-step depth
and Coulomb friction as a projection), and dt from the cell speeds at CFL
0.45; every cell of the grid is updated every step, with no dry-cell
bookkeeping, no gauges, no snapshots and no failure checks.  It runs on the
flume scene's grid (``usgs-flume-1995``: the same cells, bed slopes and
release, so the same dam-break on the same bed) up to the time the full
solver's run stops, in the same process as the full solver.

Both speeds are cell-updates per second of CPU time as the run summary's
``cell_updates_per_second`` counts them: grid cells (all of them) times
time steps, over the best (smallest) CPU time of REPEAT interleaved rounds
(each round runs the full solver, then the bare kernel; the bare
kernel's flow is not the full model's, so it takes its own number of time
steps, printed).  The ratio
full / bare is the share of a bare kernel's speed that the solver keeps
with all the flume's effects.

    PYTHONPATH=. python benchmarks/bare_kernel.py [--repeat 15] [--cells 600 2400]
        [--schemes hll1 hll2 hll2-rk2]
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np
from numba import njit

from solver.kernels import layout as T
from solver.kernels.physics import JIT
from solver.scene import load_scene
from solver.simulate import Problem, run


@njit(**JIT)
def _minmod(a, b):
    if a * b <= 0.0:
        return 0.0
    return a if abs(a) < abs(b) else b


@njit(**JIT)
def _coulomb(qs, h, dt, tau):
    a = abs(qs) - dt * tau * h
    if a <= 0.0:
        return 0.0
    return -a if qs < 0.0 else a


@njit(**JIT)
def bare_run(h, q, sin_t, cos_t, dx, g, tan_phi, cfl, h_dry, t_end):
    """MUSCL-Hancock HLL shallow water with Coulomb friction on all cells up to t_end.

    h, q (m, m2/s) with two ghost cells at each end (wall upslope, open
    downslope) are advanced in place.  Returns the number of steps.
    """
    n = h.shape[0] - 4
    v = np.zeros(n + 4)
    hw = np.zeros(n + 4)
    vw = np.zeros(n + 4)
    he = np.zeros(n + 4)
    ve = np.zeros(n + 4)
    fh = np.zeros(n + 4)
    fq = np.zeros(n + 4)
    t = 0.0
    steps = 0
    while t < t_end:
        h[1] = h[2]
        h[0] = h[3]
        q[1] = -q[2]
        q[0] = -q[3]
        h[n + 2] = h[n + 1]
        h[n + 3] = h[n + 1]
        q[n + 2] = q[n + 1]
        q[n + 3] = q[n + 1]
        smax = 0.0
        for i in range(n + 4):
            vi = q[i] / h[i] if h[i] > h_dry else 0.0
            v[i] = vi
            smax = max(smax, abs(vi) + math.sqrt(g * cos_t[i] * h[i]))
        dt = min(cfl * dx / smax, t_end - t)
        hdt = 0.5 * dt
        hdx = 0.5 * dt / dx
        # predictor: limited-linear face values moved half a step
        for i in range(1, n + 3):
            sh = _minmod(h[i] - h[i - 1], h[i + 1] - h[i])
            hc = h[i]
            if hc <= h_dry:
                hw[i] = hc - 0.5 * sh
                he[i] = hc + 0.5 * sh
                vw[i] = 0.0
                ve[i] = 0.0
                continue
            vc = v[i]
            sv = _minmod(vc - v[i - 1], v[i + 1] - vc)
            gc = g * cos_t[i]
            hs = hc - hdx * (vc * sh + hc * sv)
            vs = vc - hdx * (vc * sv + gc * sh) + hdt * g * sin_t[i]
            vs = _coulomb(vs, 1.0, hdt, gc * tan_phi)
            a = hs - 0.5 * sh
            b = hs + 0.5 * sh
            if a < 0.0 or b < 0.0:
                hw[i] = hc
                he[i] = hc
                vw[i] = vc
                ve[i] = vc
            else:
                hw[i] = a
                he[i] = b
                vw[i] = vs - 0.5 * sv
                ve[i] = vs + 0.5 * sv
        # HLL fluxes at faces 2..n+2 (face f between cells f-1 and f)
        for f in range(2, n + 3):
            hl = he[f - 1]
            vl = ve[f - 1]
            hr = hw[f]
            vr = vw[f]
            gc = g * max(cos_t[f - 1], cos_t[f])
            if hl <= h_dry and hr <= h_dry:
                fh[f] = 0.0
                fq[f] = 0.0
                continue
            cl = math.sqrt(gc * hl)
            cr = math.sqrt(gc * hr)
            sl = min(vl - cl, vr - cr)
            sr = max(vl + cl, vr + cr)
            ql = hl * vl
            qr = hr * vr
            ml = ql * vl + 0.5 * gc * hl * hl
            mr = qr * vr + 0.5 * gc * hr * hr
            if sl >= 0.0:
                fh[f] = ql
                fq[f] = ml
            elif sr <= 0.0:
                fh[f] = qr
                fq[f] = mr
            else:
                inv = 1.0 / (sr - sl)
                fh[f] = (sr * ql - sl * qr + sl * sr * (hr - hl)) * inv
                fq[f] = (sr * ml - sl * mr + sl * sr * (qr - ql)) * inv
        fh[2] = 0.0
        r = dt / dx
        for i in range(2, n + 2):
            hn = max(h[i] - r * (fh[i + 1] - fh[i]), 0.0)
            qs = q[i] - r * (fq[i + 1] - fq[i]) + dt * g * sin_t[i] * 0.5 * (h[i] + hn)
            if hn <= h_dry:
                q[i] = 0.0
            else:
                q[i] = _coulomb(qs, hn, dt, g * cos_t[i] * tan_phi)
            h[i] = hn
        t += dt
        steps += 1
    return steps


def bare_case(cells, t_end):
    """The bare kernel's arguments and initial state on the flume's grid, compiled and loaded."""
    p = Problem(load_scene("usgs-flume-1995", [("numerics.cells", cells)]))
    u0 = p.initial_state()
    args = (p.sin_t, p.cos_t, p.grid.dx, p.g, p.tan_phi, 0.45, p.h_dry, t_end)
    bare_run(u0[T.DEPTH].copy(), u0[T.MOMENTUM].copy(), *args)  # compile / load
    return p.n, u0, args


def bare_once(u0, args):
    """CPU time (s) and steps of one bare run."""
    h = u0[T.DEPTH].copy()
    q = u0[T.MOMENTUM].copy()
    c0 = time.process_time()
    steps = bare_run(h, q, *args)
    return time.process_time() - c0, steps


def measure(cells, scheme, repeat):
    """Interleaved rounds of the full solver's flume run and the bare kernel.

    Each round runs both, one after the other, so a slow moment of the
    machine (another job on the other core) falls on both alike.  Returns the
    full solver's first summary, its CPU times, the bare kernel's size, steps
    and CPU times.
    """
    scene = load_scene("usgs-flume-1995", [("numerics.cells", cells),
                                           ("numerics.scheme", scheme)])
    r0 = run(scene, progress=lambda m: None).summary  # compile / load
    n, u0, args = bare_case(cells, r0["t_stop"])
    full_t, bare_t = [], []
    for _ in range(repeat):
        full_t.append(run(scene, progress=lambda m: None).summary["cpu_time"])
        bt, bsteps = bare_once(u0, args)
        bare_t.append(bt)
    return r0, full_t, n, bsteps, bare_t


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--cells", type=int, nargs="+", default=[600, 2400])
    ap.add_argument("--schemes", nargs="+", default=["hll1", "hll2", "hll2-rk2"])
    a = ap.parse_args(argv)
    print(f"{'cells':>6} {'scheme':>9} {'steps':>6} {'min ms':>8} {'med ms':>8} "
          f"{'updates/s':>10} {'bare steps':>10} {'bare/s':>10} {'full/bare':>9}")
    for cells in a.cells:
        for scheme in a.schemes:
            r0, full_t, n, bsteps, bare_t = measure(cells, scheme, a.repeat)
            best, med, bbest = min(full_t), statistics.median(full_t), min(bare_t)
            rate = r0["cells"] * r0["steps"] / best
            brate = n * bsteps / bbest
            print(f"{r0['cells']:6d} {scheme:>9} {r0['steps']:6d} {1e3 * best:8.2f} "
                  f"{1e3 * med:8.2f} {rate:10.3g} {bsteps:10d} {brate:10.3g} {rate / brate:9.2f}",
                  flush=True)
            assert math.isfinite(rate)


if __name__ == "__main__":
    main()
