"""Run one scene with Savage and Hutter's Lagrangian scheme (``numerics.scheme: lagrangian``).

Sets up the elements over the release, drives :mod:`solver.kernels.lagrangian`
between the output times, and returns the same :class:`solver.problem.Result`
as the finite-volume schemes: the depth, velocity and pore-pressure ratio on
the fixed output grid of ``numerics.cells`` cells (the elements integrated onto
its cells exactly: mass on the grid equals the elements'), the gauges'
hydrographs, arrivals and peaks read from the elements, and the nodes
themselves (``Result.nodes``).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from solver.errors import SimulationError
from solver.kernels import lagrangian as K
from solver.kernels import layout as T
from solver.kernels.physics import flow_frame_lambda
from solver.problem import (
    Result,
    SceneArrays,
    advance_in_chunks,
    compile_message,
    compile_notice,
    run_summary,
)
from solver.scene import Scene

CHUNK_STEPS = 4000  # steps per kernel call (solver.problem.advance_in_chunks)


def initial_elements(scene: Scene, n: int):
    """(node positions in m, element areas in m2, element lam) of the release in n elements.

    Equal lengths over the release, [-L, 0]; each element's area is the exact
    integral of the release shape over it (:meth:`Scene.initial_depth`).
    """
    L = scene.release_length
    x = np.linspace(-L, 0.0, n + 1)
    x[-1] = 0.0
    d = L / n
    area = scene.initial_depth(SimpleNamespace(x=0.5 * (x[1:] + x[:-1]), dx=d)) * d
    pp = scene.pore_pressure
    lam = np.zeros(n)
    if "pore_pressure" in scene.effects:
        s = (0.0 - 0.5 * (x[1:] + x[:-1])) / L  # 0 at the front, 1 at the tail
        lam = np.array([flow_frame_lambda(float(si), pp.head, pp.body, pp.head_fraction,
                                          pp.ramp_fraction) for si in s])
    return x, area, lam


def on_grid(xn, un, area, lam, faces, h_dry):
    """Depth, velocity and pore-pressure ratio of the elements on grid cells between ``faces``.

    The cumulative area (and momentum and lam-weighted area) is piecewise linear
    between the nodes: differences of it at the faces are the cells' exact shares.
    """
    cum = np.concatenate([[0.0], np.cumsum(area)])
    um = 0.5 * (un[1:] + un[:-1])
    mom = np.concatenate([[0.0], np.cumsum(area * um)])
    lamc = np.concatenate([[0.0], np.cumsum(area * lam)])
    dx = np.diff(faces)
    a = np.diff(np.interp(faces, xn, cum))
    with np.errstate(divide="ignore", invalid="ignore"):
        h = a / dx
        wet = h > h_dry
        v = np.where(wet, np.diff(np.interp(faces, xn, mom)) / a, 0.0)
        lr = np.where(wet, np.diff(np.interp(faces, xn, lamc)) / a, 0.0)
    return h, v, lr


def flow_extent(xn, area):
    """(x_tail, x_front) (m): the flow's extent as the kernel and the finite volumes take
    it, with ``layout.EXTENT_FRACTION`` of the mass beyond each end, each element's area
    spread evenly over its length."""
    cum = np.concatenate([[0.0], np.cumsum(area)])
    part = T.EXTENT_FRACTION * cum[-1]
    return (float(np.interp(part, cum, xn)), float(np.interp(cum[-1] - part, cum, xn)))


def element_depth_at(xn, area, xg) -> float:
    """Depth (m) at xg as the kernel reads it (``gauge_depth``): linear between the nodes'
    depths, zero at the front and the tail."""
    n = area.size
    if xg <= xn[0] or xg >= xn[-1]:
        return 0.0
    h = area / np.diff(xn)
    hn = np.concatenate([[0.0], 0.5 * (h[1:] + h[:-1]), [0.0]])
    return float(np.interp(xg, xn, hn)) if n else 0.0


def run_lagrangian(scene: Scene, progress) -> Result:
    """Simulate ``scene`` to ``numerics.t_end`` with the Lagrangian scheme.

    Raises
    ------
    SimulationError
        If nodes cross (an element inverts) or a value becomes non-finite; says
        when and where.
    """
    p = SceneArrays(scene)
    num = scene.numerics
    n = num.elements
    stepper = K.make_lagrangian(scene.effects, scene.pore_pressure.frame)
    x0, area, lam = initial_elements(scene, n)
    lx = np.zeros((K.NL, n + 1))
    le = np.zeros((K.NE, n))
    lx[K.L_X] = x0
    lx[K.L_U] = scene.release.velocity
    le[K.E_AREA] = area
    le[K.E_LAM] = lam
    bed = p.bed[[T.B_X, T.B_SIN, T.B_COS, T.B_KAPPA]].copy()
    g = scene.material.gravity
    L = scene.release_length
    nu_a = num.artificial_viscosity * L * math.sqrt(g * L)
    x_wall, x_end = p.grid.x_min, p.grid.x_max
    ng = p.gauges.size
    gst = np.zeros((T.NGAUGE, ng))
    gst[T.G_ARRIVAL] = np.nan
    gst[T.G_PREV] = [element_depth_at(x0, area, float(xg)) for xg in p.gauges]
    gst[T.G_PEAK] = gst[T.G_PREV]
    gst[T.G_ARRIVAL][gst[T.G_PREV] > p.threshold] = 0.0
    nh = scene.spec.hydrograph_samples
    hyd = np.full((ng, nh), np.nan)
    if nh:
        hyd[:, 0] = gst[T.G_PREV]
    nt = p.times.size
    snap_x = np.zeros((nt, n + 1))
    snap_u = np.zeros((nt, n + 1))
    k0 = int(np.searchsorted(p.times, 0.0, side="right"))
    snap_x[:k0], snap_u[:k0] = lx[K.L_X], lx[K.L_U]
    # the elements' lam at the snapshots: it changes only with consolidation
    drains = "consolidation" in scene.effects
    snap_l = np.zeros((nt, n) if drains else (0, n))
    snap_l[:k0] = le[K.E_LAM] if drains else 0.0
    st_i = np.zeros(T.NI, dtype=np.int64)
    st_f = np.zeros(T.NF)
    st_i[T.I_HYD] = 1
    st_i[T.I_SNAP] = k0

    def failed(status, steps):
        if status == T.ST_FAILED:
            j = int(st_i[T.I_FAIL])
            xj = 0.5 * (lx[K.L_X, j] + lx[K.L_X, min(j + 1, n)])
            raise SimulationError(
                f"scene {scene.name}: the Lagrangian elements crossed (element {j} inverted) "
                f"at t = {st_f[T.F_T]:.6g} s, x = {xj:.4g} m, after {steps} steps "
                f"(dt = {st_f[T.F_DT]:.3g} s); try a smaller numerics.cfl, a larger "
                "numerics.artificial_viscosity, or a finite-volume scheme")
        if not np.all(np.isfinite(lx[K.L_U])):
            raise SimulationError(
                f"scene {scene.name}: the Lagrangian solution became non-finite at "
                f"t = {st_f[T.F_T]:.6g} s, after {steps} steps")

    what = "lagrangian, material frame" if stepper.frame == "material" else "lagrangian"
    with compile_notice((stepper.advance,), compile_message(stepper.effects, what), progress):
        steps, _, status, wall, cpu = advance_in_chunks(
            lambda steps: stepper.advance(lx, le, bed, p.constants, nu_a, x_wall, x_end,
                                          p.t_end, steps, p.gauges, gst, hyd, p.times, snap_x,
                                          snap_u, snap_l, st_i, st_f),
            CHUNK_STEPS, st_i, st_f, p.t_end, failed, progress, scene.name, " (lagrangian)")
    ks = int(st_i[T.I_SNAP])
    snap_x[ks:], snap_u[ks:] = lx[K.L_X], lx[K.L_U]
    if drains:
        snap_l[ks:] = le[K.E_LAM]
    kh = int(st_i[T.I_HYD])
    if kh < nh:
        hyd[:, kh:] = gst[T.G_PREV][:, None]
    faces = np.concatenate([p.grid.x - 0.5 * p.grid.dx, p.grid.x[-1:] + 0.5 * p.grid.dx])
    depth = np.zeros((nt, p.n))
    vel = np.zeros((nt, p.n))
    lamf = np.zeros((nt, p.n))
    lam_end = le[K.E_LAM]  # the material frame's, or the last step's flow-frame lam
    snap_lam = np.zeros((nt, n))
    for k in range(nt):
        xe = snap_x[k]
        if drains:  # consolidation: each element's lam at that time
            lam_k = snap_l[k]
        elif scene.pore_pressure.frame == "material" or "pore_pressure" not in scene.effects:
            lam_k = lam_end
        else:  # the flow frame: the profile over the extent at that time
            x_tail, x_front = flow_extent(xe, area)
            s = (x_front - 0.5 * (xe[1:] + xe[:-1])) / max(x_front - x_tail, 1e-300)
            pp = scene.pore_pressure
            lam_k = np.array([flow_frame_lambda(float(min(max(si, 0.0), 1.0)), pp.head,
                                                pp.body, pp.head_fraction, pp.ramp_fraction)
                              for si in s])
        snap_lam[k] = lam_k
        depth[k], vel[k], lamf[k] = on_grid(xe, snap_u[k], area, lam_k, faces, p.h_dry)
    mass0 = float(area.sum())
    outflow = float(st_f[T.F_OUT])
    final = depth[-1] if nt else on_grid(lx[K.L_X], lx[K.L_U], area, lam_end, faces,
                                         p.h_dry)[0]
    mass1 = float(final.sum() * p.grid.dx)
    over = np.nonzero(final > p.threshold)[0]
    runout = float(p.grid.x[over[-1]] + 0.5 * p.grid.dx) if over.size else None
    arrival, peak = gst[T.G_ARRIVAL].copy(), gst[T.G_PEAK].copy()
    # the final mass as the output grid holds it: the elements' integration onto it
    summary = run_summary(scene, p, arrival, peak, runout, status, float(st_f[T.F_T]),
                          mass=(mass0, mass1, outflow, 0.0), cells=p.n, steps=steps,
                          wall=wall, cpu=cpu, updates=n * steps, active_updates=n * steps,
                          extra={"elements": (n, "-")})
    return Result(summary=summary, x=p.grid.x.copy(), times=p.times.copy(), depth=depth,
                  velocity=vel, pore_ratio=lamf, gauges=p.gauges.copy(),
                  gauge_time=p.hyd_dt * np.arange(nh), gauge_depth=hyd, arrival=arrival,
                  peak=peak, nodes={"x": snap_x, "velocity": snap_u, "area": area.copy(),
                                    "lam": snap_lam})
