"""What both schemes' runs share: the scene unpacked into arrays, the run's summary and result,
the driving of a compiled kernel in chunks with progress, and the notice of a compile.

:mod:`solver.simulate` (the finite volumes) and :mod:`solver.lagrangian` (the
Lagrangian scheme) both build on this module; it imports neither.
"""

from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass

import numpy as np
from numba.core import event

from solver.kernels import layout as T
from solver.kernels.options import EFFECTS
from solver.scene import Scene

UNITS = {
    "x": "m", "arrival_time": "s", "peak_depth": "m", "runout": "m", "t_end": "s",
    "t_stop": "s", "wall_time": "s", "cpu_time": "s", "cell_updates_per_second": "1/s",
    "active_cell_updates_per_second": "1/s", "mass": "m2 (per unit width)",
    "term_scales": "-", "steps": "-", "cells": "-",
}
STATUS = {T.ST_TIME: "ok", T.ST_STOPPED: "stopped", T.ST_EMPTY: "left the domain"}
PROGRESS_AFTER = 2.0  # s of wall time before a run starts printing progress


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


class SceneArrays:
    """A scene unpacked, once, into the named arrays and numbers both schemes' kernels take.

    ``bed`` (rows B_*), ``constants`` (:class:`solver.kernels.layout.Constants`),
    the grid, the gauges' cells and offsets and the snapshot times.  The
    finite-volume run adds its kernel and state (:class:`solver.simulate.Problem`).
    """

    def __init__(self, scene: Scene):
        self.scene = scene
        self.effects = scene.effects
        num, mat, pp, out = scene.numerics, scene.material, scene.pore_pressure, scene.output
        gate = scene.release.gate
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
        # 1e4 m3 release, and at 1e-6 s for 1e6 m3.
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


def run_summary(scene: Scene, p: SceneArrays, arrival, peak, runout, status: int,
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

#: about how long (s) numba takes to compile one kernel choice (the flume's default kernel:
#: `debrisflow run usgs-flume-1995` on an empty cache took 21 s, where the kernel before
#: took 43 s, on a 2-core machine with other jobs; benchmarks/compile_time.py)
COMPILE_SECONDS = 20


def compile_message(effects, what: str) -> str:
    """The progress line of a run whose kernel for ``effects`` (``what``: its scheme, frame,
    gate) numba compiles; the effects in the order of options.EFFECTS."""
    names = ", ".join(e for e in EFFECTS if e in effects) or "none"
    return f"compiling the kernel for effects {names} ({what}), once; about {COMPILE_SECONDS} s"


class _CompileNotice(event.Listener):
    """Calls ``say()`` once, when numba starts to compile one of ``dispatchers``.

    numba's ``numba:compile`` event starts only when a dispatcher compiles (after a
    miss of its cache), never when it loads machine code from the cache.
    """

    def __init__(self, dispatchers, say):
        self.dispatchers = tuple(dispatchers)
        self.say = say
        self.said = False

    def on_start(self, ev):
        if not self.said and any(ev.data.get("dispatcher") is d for d in self.dispatchers):
            self.said = True
            self.say()

    def on_end(self, ev):
        pass


@contextlib.contextmanager
def compile_notice(dispatchers, message: str, progress):
    """Within the block, ``progress(message)`` once if numba compiles one of ``dispatchers``.

    So a first run, which waits for the compile, says what it waits for; a run that
    loads the kernel from numba's cache (or finds it compiled in its process) says
    nothing.
    """
    listener = _CompileNotice(dispatchers, lambda: progress(message))
    with event.install_listener("numba:compile", listener):
        yield
