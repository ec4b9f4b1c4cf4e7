"""Run one scene: unpack it once, drive the compiled kernel, measure, summarise.

The equations (Iverson 1997, eq. 1) and their discretisation are written at
the top of :mod:`solver.kernels.stepper`, the finite-volume kernel.  This
module sets up its arrays (:class:`Problem`), calls it between snapshot times,
reports progress on long runs and on a compile, and builds the run summary of
docs/interface.md; a scene of the Lagrangian scheme goes to
:mod:`solver.lagrangian`.
"""

from __future__ import annotations

import sys

import numpy as np

from solver.errors import InputError, SimulationError
from solver.kernels import layout as T
from solver.kernels.options import SCHEMES
from solver.kernels.physics import flow_frame_profile
from solver.kernels.stepper import make_stepper
from solver.lagrangian import run_lagrangian
from solver.problem import (
    Result,
    SceneArrays,
    advance_in_chunks,
    compile_message,
    compile_notice,
    run_summary,
)
from solver.scene import Scene

CHUNK_STEPS = 4000  # steps per kernel call (advance_in_chunks)


class Problem(SceneArrays):
    """A scene unpacked for the finite volumes: :class:`solver.problem.SceneArrays` and the
    compiled kernel (``kernel``, a :class:`solver.kernels.stepper.Stepper`).

    :meth:`initial_state` gives the state u (rows DEPTH, MOMENTUM, TRACER) and
    :meth:`new_work` the work rows.
    """

    def __init__(self, scene: Scene):
        super().__init__(scene)
        # (None for the Lagrangian scheme, which has its own kernel: solver.lagrangian)
        scheme = scene.numerics.scheme
        self.kernel = (make_stepper(self.effects, scheme, scene.pore_pressure.frame,
                                    gate=scene.release.gate is not None)
                       if scheme in SCHEMES else None)

    def initial_state(self):
        """The state u[NVAR, n + 4] at t = 0 (ghost cells not yet filled)."""
        n = self.n
        u = np.zeros((T.NVAR, n + 4))
        h, q, lh = u[T.DEPTH], u[T.MOMENTUM], u[T.TRACER]
        h[2:-2] = self.scene.initial_depth(self.grid)
        q[2:-2] = h[2:-2] * self.scene.release.velocity
        if "pore_pressure" in self.effects and self.scene.pore_pressure.frame == "material":
            lh[2:-2] = h[2:-2] * self.lambda_field(h, q, lh)[2:-2]
        return u

    def new_work(self):
        return np.zeros((T.NWORK, self.n + 4))

    def lambda_field(self, h, q, lh, w=None):
        """The pore-pressure ratio in every cell for the state (h, q, lh); lh = lam h (m)."""
        if "pore_pressure" not in self.effects:
            return np.zeros_like(h)
        w = self.new_work() if w is None else w
        u2 = np.array([h, q, lh], dtype=float)
        h2, q2, lh2 = u2[T.DEPTH], u2[T.MOMENTUM], u2[T.TRACER]
        wet = np.nonzero(h2[2:-2] > 0)[0]
        if wet.size == 0:
            return np.zeros_like(h)
        a = max(2, wet[0] + 2 - 2)
        b = min(self.n + 1, wet[-1] + 2 + 2)
        self.kernel.fill_ghosts(h2, q2, lh2, self.n)
        if self.scene.pore_pressure.frame == "material" and not np.any(lh2):
            # The initial material-frame lambda: the flow-frame profile on the release.
            flow_frame_profile(h2, self.x, a, b, a, b, *self.lam, self.h_dry,
                               T.EXTENT_FRACTION, w[T.W_LAM])
        else:
            self.kernel.coefficients(u2, w, self.bed, self.constants, a, b)
        lam = np.zeros_like(h)
        lam[a:b + 1] = w[T.W_LAM, a:b + 1]
        lam[h2 <= self.h_dry] = 0.0
        return lam


def run(scene: Scene, progress=None) -> Result:
    """Simulate ``scene`` to ``numerics.t_end``.

    Parameters
    ----------
    scene : Scene
        A validated scene (:func:`solver.scene.load_scene`).
    progress : callable or None
        ``progress(message)`` for long runs; default prints to stderr.

    Raises
    ------
    SimulationError
        If the solution becomes non-finite or negative; says when and where.
    """
    if progress is None:
        progress = lambda msg: print(msg, file=sys.stderr, flush=True)  # noqa: E731
    if scene.numerics.scheme not in SCHEMES:
        return run_lagrangian(scene, progress)
    p = Problem(scene)
    k = p.kernel
    what = ", ".join([k.scheme] + (["material frame"] if k.frame == "material" else [])
                     + (["gate"] if k.gate else []))
    with compile_notice((k.advance, k.coefficients), compile_message(k.effects, what), progress):
        return run_problem(p, progress)


def run_problem(p: Problem, progress) -> Result:
    """:func:`run` of the scene that ``p`` unpacked, with its kernel (p.kernel)."""
    scene = p.scene
    u = p.initial_state()
    h, q, lh = u[T.DEPTH], u[T.MOMENTUM], u[T.TRACER]
    w = p.new_work()
    n, dx = p.n, p.grid.dx
    mass0 = float(h[2:-2].sum() * dx)
    ng = p.gauges.size
    gst = np.zeros((T.NGAUGE, ng))
    arrival, peak, gprev = gst[T.G_ARRIVAL], gst[T.G_PEAK], gst[T.G_PREV]
    arrival[:] = np.nan
    p.kernel.fill_ghosts(h, q, lh, n)
    gprev[:] = [p.kernel.gauge_depth(h, int(j), float(wk))
                for j, wk in zip(p.gauge_i, p.gauge_w, strict=True)]
    peak[:] = gprev
    for k in range(ng):
        if gprev[k] > p.threshold:
            arrival[k] = 0.0
    nh = scene.spec.hydrograph_samples
    gauge_time = p.hyd_dt * np.arange(nh)
    hyd = np.full((ng, nh), np.nan)
    if nh:
        hyd[:, 0] = gprev
    wet = np.nonzero(h[2:-2] > 0)[0]
    if wet.size == 0:  # Scene checks this on loading; a scene built some other way
        raise InputError("release.volume", scene.release.volume,
                         "a release deeper than numerics.h_dry in at least one cell",
                         "the initial depth is zero everywhere")
    st_i = np.zeros(T.NI, dtype=np.int64)
    st_f = np.zeros(T.NF)
    st_i[T.I_LO] = wet[0] + 2
    st_i[T.I_HI] = wet[-1] + 2
    st_i[T.I_HYD] = 1
    nt = p.times.size
    snap = np.zeros((T.NVAR, nt, n + 4))
    k0 = int(np.searchsorted(p.times, 0.0, side="right"))  # snapshots at t <= 0
    snap[:, :k0] = u[:, None, :]
    st_i[T.I_SNAP] = k0
    kern = p.kernel.advance

    def failed(status, steps):
        if status == T.ST_FAILED:
            c = int(st_i[T.I_FAIL]) - 2
            xc = p.grid.x[min(max(c, 0), n - 1)]
            raise SimulationError(
                f"scene {scene.name}: the solution became non-finite or negative at "
                f"t = {st_f[T.F_T]:.6g} s, x = {xc:.4g} m (cell {c}), after {steps} steps "
                f"(dt = {st_f[T.F_DT]:.3g} s); try a smaller numerics.cfl or another scheme")

    steps, cells, status, wall, cpu = advance_in_chunks(
        lambda steps: kern(u, w, p.bed, p.constants, p.t_end, steps, p.gauge_i, p.gauge_w,
                           gst, hyd, p.times, snap, st_i, st_f),
        CHUNK_STEPS, st_i, st_f, p.t_end, failed, progress, scene.name)
    # A stopped or emptied state is final: later snapshots and samples equal it.
    ks = int(st_i[T.I_SNAP])
    snap[:, ks:] = u[:, None, :]
    snap_h, snap_q, snap_lh = snap[T.DEPTH], snap[T.MOMENTUM], snap[T.TRACER]
    kh = int(st_i[T.I_HYD])
    if kh < nh:
        hyd[:, kh:] = gprev[:, None]
    depth = snap_h[:, 2:-2].copy()
    with np.errstate(divide="ignore", invalid="ignore"):
        vel = np.where(depth > p.h_dry, snap_q[:, 2:-2] / depth, 0.0)
    lamf = np.array([p.lambda_field(snap_h[k], snap_q[k], snap_lh[k])[2:-2] for k in range(nt)])
    lamf = lamf.reshape(nt, n)
    t_stop = float(st_f[T.F_T])
    mass1 = float(h[2:-2].sum() * dx)
    outflow = float(st_f[T.F_OUT])
    final = h[2:-2]
    over = np.nonzero(final > p.threshold)[0]
    runout = float(p.grid.x[over[-1]] + 0.5 * dx) if over.size else None
    summary = run_summary(scene, p, arrival, peak, runout, status, t_stop,
                          mass=(mass0, mass1, outflow, float(st_f[T.F_CLIP])), cells=n,
                          steps=steps, wall=wall, cpu=cpu, updates=n * steps,
                          active_updates=cells)
    return Result(summary=summary, x=p.grid.x.copy(), times=p.times.copy(), depth=depth,
                  velocity=vel, pore_ratio=lamf, gauges=p.gauges.copy(), gauge_time=gauge_time,
                  gauge_depth=hyd, arrival=arrival.copy(), peak=peak.copy())
