"""Run one scene: unpack it once, drive the compiled kernel, measure, summarise.

The physics (Iverson 1997, eq. 1; doi:10.1029/97RG00426 for the derivation):

    h_t + (h v)_x = 0
    (h v)_t + (h v^2)_x = g h sin(th) - g_n h (1 - lam) tan(phi_bed) sign(v)
                          - v_f (m + 2) (mu / rho) v / h
                          - g cos(th) h [k d/dx((1 - lam) h) + d/dx(lam h)]

with g_n = g cos(th) + kappa v^2 on a curved bed, lam = p_bed / (rho g h cos th)
the basal pore-pressure ratio and k = k_a or k_p (eq. 1c) by the sign of v_x.
The kernels are in :mod:`solver.kernels`; this module sets up their arrays,
calls them between snapshot times, reports progress on long runs, and builds
the run summary of docs/interface.md.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass

import numpy as np

from solver.errors import InputError, SimulationError
from solver.kernels import layout as T
from solver.kernels.options import SCHEMES
from solver.kernels.physics import flow_frame_profile
from solver.kernels.stepper import make_stepper
# the memory check, where it was (solver.memory keeps it out of numba's way)
from solver.memory import (GIB, MAX_RUN_BYTES, check_memory, memory_limit,  # noqa: F401
                           run_bytes)
from solver.scene import Scene

UNITS = {
    "x": "m", "arrival_time": "s", "peak_depth": "m", "runout": "m", "t_end": "s",
    "t_stop": "s", "wall_time": "s", "cpu_time": "s", "cell_updates_per_second": "1/s",
    "active_cell_updates_per_second": "1/s", "mass": "m2 (per unit width)",
    "term_scales": "-", "steps": "-", "cells": "-",
}
STATUS = {T.ST_TIME: "ok", T.ST_STOPPED: "stopped", T.ST_EMPTY: "left the domain"}
PROGRESS_AFTER = 2.0  # s of wall time before a run starts printing progress
CHUNK_STEPS = 4000
@dataclass
class Result:
    """What a run produced: the summary and the arrays of the run dataset."""

    summary: dict
    x: np.ndarray
    times: np.ndarray
    depth: np.ndarray          # (time, x), m
    velocity: np.ndarray       # (time, x), m/s
    pore_ratio: np.ndarray     # (time, x), -
    gauges: np.ndarray         # m
    gauge_time: np.ndarray     # s
    gauge_depth: np.ndarray    # (gauge, gauge_time), m
    arrival: np.ndarray        # s, NaN where never reached
    peak: np.ndarray           # m
    #: the Lagrangian scheme's nodes at the output times: positions "x" (m) and velocities
    #: "velocity" (m/s), (time, node); the elements' areas "area" (m2, fixed) and
    #: pore-pressure ratios "lam" (time, element); None for the finite volumes
    nodes: dict | None = None


class Problem:
    """A scene unpacked, once, into the named arrays and numbers the kernel takes.

    ``bed`` (rows B_*), ``constants`` (:class:`solver.kernels.layout.Constants`),
    the gauges' cells and offsets and the snapshot times; :meth:`initial_state`
    gives the state u (rows DEPTH, MOMENTUM, TRACER) and :meth:`new_work` the
    work rows.
    """

    def __init__(self, scene: Scene):
        self.scene = scene
        self.effects = scene.effects
        num, mat, pp, out = scene.numerics, scene.material, scene.pore_pressure, scene.output
        # the finite-volume stepper; the Lagrangian scheme has its own (solver.lagrangian)
        gate = scene.release.gate
        self.kernel = (make_stepper(self.effects, num.scheme, pp.frame, gate=gate is not None)
                       if num.scheme in SCHEMES else None)
        grid = scene.grid()
        self.grid = grid
        n = grid.x.size
        self.n = n
        # the gate's face (ghosted index): between the last cell behind x = 0 and the
        # first on the bed (a wedge's grid has a face there: scene.grid_layout; the
        # schema refuses a gate for the other shapes)
        self.gate_face = int(np.count_nonzero(grid.x < 0.0)) + 2 if gate is not None else 0
        pad = lambda a: np.concatenate([a[:1], a[:1], a, a[-1:], a[-1:]])  # noqa: E731
        dx = grid.dx
        xg = np.concatenate([grid.x[:1] - 2 * dx, grid.x[:1] - dx, grid.x,
                             grid.x[-1:] + dx, grid.x[-1:] + 2 * dx])
        self.x = xg
        self.sin_t = pad(np.sin(grid.theta))
        self.cos_t = pad(np.cos(grid.theta))
        kap = grid.kappa if "curvature" in self.effects else np.zeros(n)
        self.kappa = pad(kap)
        self.g = mat.gravity
        self.tan_phi = mat.tan_phi_bed
        if "earth_pressure" in self.effects:
            self.k_a, self.k_p = mat.earth_pressure_k
        else:
            self.k_a = self.k_p = 1.0
        self.nu = mat.viscous_coefficient
        pore = "pore_pressure" in self.effects
        self.lam = (pp.head, pp.body, pp.head_fraction, pp.ramp_fraction) if pore \
            else (0.0, 0.0, 0.0, 0.0)
        # consolidation (Terzaghi's slowest mode; physics.consolidate): its rate
        # coefficient (pi^2 / 4) D (m2/s) and the hydrostatic lam, rho_f / rho
        if "consolidation" in self.effects:
            self.consolidation_rate = mat.consolidation_rate
            self.lam_hydrostatic = mat.lam_hydrostatic
        else:
            self.consolidation_rate = self.lam_hydrostatic = 0.0
        self.h_dry = num.h_dry
        self.cfl = num.cfl
        self.t_end = num.t_end
        self.early_stop = 1 if num.early_stop else 0
        self.threshold = out.depth_threshold
        self.hyd_dt = out.hydrograph_dt
        gx = np.asarray(scene.gauges, dtype=float)
        self.gauges = gx
        # Each gauge reads the cell that contains it, at its offset from the cell's
        # centre (-0.5..0.5 cells) on the minmod-limited linear reconstruction
        # (kernel: gauge_depth).  Interpolating between the two nearest centres put
        # depth at a gauge beyond a wet cell's front face, or across the gate from
        # the release: a 2 m gauge "reached" 4 cells ahead of the front of a
        # 1e4 m3 release, and at 1e-6 s for 1e6 m3 (issue 8, the speed bound).
        j = np.clip(np.floor((gx - grid.x_min) / dx).astype(np.int64), 0, max(n - 1, 0))
        self.gauge_i = j + 2
        self.gauge_w = np.clip((gx - grid.x[j]) / dx, -0.5, 0.5)
        self.times = np.array(sorted(out.times), dtype=float)
        self.bed = np.zeros((T.NBED, n + 4))
        self.bed[T.B_X] = self.x
        self.bed[T.B_SIN] = self.sin_t
        self.bed[T.B_COS] = self.cos_t
        self.bed[T.B_KAPPA] = self.kappa
        self.constants = T.Constants(
            dx=float(dx), g=float(self.g), tan_phi=self.tan_phi, k_a=float(self.k_a),
            k_p=float(self.k_p), nu=float(self.nu), lam_head=float(self.lam[0]),
            lam_body=float(self.lam[1]), head_fraction=float(self.lam[2]),
            ramp_fraction=float(self.lam[3]), h_dry=float(self.h_dry), cfl=float(self.cfl),
            threshold=float(self.threshold), hyd_dt=float(self.hyd_dt),
            early_stop=bool(self.early_stop), consolidation_rate=float(self.consolidation_rate),
            lam_hydrostatic=float(self.lam_hydrostatic), gate_face=self.gate_face,
            gate_start=float(gate.start) if gate is not None else 0.0,
            gate_duration=float(gate.duration) if gate is not None else 0.0)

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
        """The pore-pressure ratio in every cell for the state (h, q, lh); lh = lam h, the tracer."""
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


def run_summary(scene: Scene, p: "Problem", arrival, peak, runout, status: int,
                t_stop: float, mass: tuple, cells: int, steps: int, wall: float, cpu: float,
                updates: int, active_updates: int, extra=None) -> dict:
    """The run summary of docs/interface.md, for every scheme (one place for its keys).

    ``mass`` is (initial, final, outflow, clipped) in m2; ``updates`` and
    ``active_updates`` the cell-updates (cells x steps) and those actually
    computed; ``extra`` further keys (with their units under "units").
    """
    mass0, mass1, outflow, clipped = mass
    summary = {
        "scene": scene.name,
        "effects": list(scene.effects),
        "effects_reason": scene.reasons,
        "term_scales": scene.term_scales,
        "gauges": [{"x": float(p.gauges[k]),
                    "arrival_time": None if math.isnan(arrival[k]) else float(arrival[k]),
                    "peak_depth": float(peak[k])} for k in range(p.gauges.size)],
        "runout": runout,
        "stopped": status == T.ST_STOPPED,
        "status": STATUS.get(status, "ok"),
        "t_stop": t_stop,
        "mass": {"initial": mass0, "final": mass1, "outflow": outflow, "clipped": clipped,
                 "relative_error": abs(mass1 + outflow - mass0) / mass0},
        "scheme": scene.numerics.scheme,
        "cells": cells,
        "steps": steps,
        "t_end": p.t_end,
        "wall_time": wall,
        "cpu_time": cpu,
        "cell_updates_per_second": updates / wall if wall > 0 else None,
        "active_cell_updates_per_second": active_updates / wall if wall > 0 else None,
        "k_a": p.k_a, "k_p": p.k_p,
        "units": UNITS,
    }
    for key, (value, unit) in (extra or {}).items():
        summary[key] = value
        summary["units"] = dict(summary["units"], **{key: unit})
    return summary


def advance_in_chunks(advance, chunk, st_i, st_f, t_end, failed, progress, name, label=""):
    """Drive a kernel to ``t_end`` in calls of ``chunk`` steps, with progress; timed.

    ``advance(steps)`` runs the kernel for at most ``steps`` steps (it is called once with
    0 first, which loads the compiled kernel outside the timing); it reads and writes its
    status in ``st_i`` and ``st_f`` (solver.kernels.layout's slots).  After each call
    ``failed(status, steps)`` raises the scheme's SimulationError if the run failed; a
    stopped or emptied state ends the run.  Progress lines every PROGRESS_AFTER s of wall
    time, once a run has taken that long (``label`` is appended).

    Returns
    -------
    steps, cells, status : int
        Time steps, cell-updates (I_CELLS summed) and the last status (ST_*).
    wall, cpu : float
        The calls' wall and CPU time (s).
    """
    advance(0)
    steps = 0
    cells = 0
    status = T.ST_TIME
    t0 = time.perf_counter()
    c0 = time.process_time()
    last = t0
    while st_f[T.F_T] < t_end:
        advance(chunk)
        steps += int(st_i[T.I_STEPS])
        cells += int(st_i[T.I_CELLS])
        status = int(st_i[T.I_STATUS])
        failed(status, steps)
        if status in (T.ST_STOPPED, T.ST_EMPTY):
            break
        now = time.perf_counter()
        if now - t0 > PROGRESS_AFTER and now - last > PROGRESS_AFTER:
            last = now
            progress(f"[{name}] t = {st_f[T.F_T]:.3f} / {t_end:g} s "
                     f"({100 * st_f[T.F_T] / t_end:.0f}%), {steps} steps, "
                     f"{now - t0:.1f} s wall{label}")
    return steps, cells, status, time.perf_counter() - t0, time.process_time() - c0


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
        from solver.lagrangian import run_lagrangian  # noqa: PLC0415  (it imports this module)

        return run_lagrangian(scene, progress)
    p = Problem(scene)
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
    gprev[:] = [p.kernel.gauge_depth(h, int(j), float(wk)) for j, wk in zip(p.gauge_i, p.gauge_w)]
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
