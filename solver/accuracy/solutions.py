"""Exact solutions of a scene, as the accuracy study uses them: when one holds, and the
L1 error of a run against it (the generalised Mangeney dam break, Ritter)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from solver.exact import dambreak_depth
from solver.scene import Scene


@dataclass
class ExactSolution:
    """An exact solution of a scene and where/when it holds.

    Attributes
    ----------
    name : str
        What it is, for tables and plots.
    t : float
        The comparison time (s), inside the validity window.
    t_valid : float
        The solution holds for t < t_valid (s).
    params : dict
        The solution's constants (SI): h0, L0, theta, K, tan_phi_eff, a, c0, g.
    """

    name: str
    t: float
    t_valid: float
    params: dict

    def depth(self, x, t):
        """Exact depth (m) at positions x (m) and time t (s)."""
        p = self.params
        return dambreak_depth(x, t, p["h0"], p["theta"], p["K"], p["tan_phi_eff"], g=p["g"])

    def valid(self, x, t):
        """Boolean mask of the positions where the finite reservoir matches the exact one.

        The wall at the back of the reservoir (x = -L0) sends a rarefaction
        downslope whose head moves at v + c0 = a t + c0, i.e. at
        xi = x - a t^2 / 2 = -L0 + c0 t: ahead of it the dam break of an
        infinite reservoir holds exactly.
        """
        p = self.params
        xi = np.asarray(x, dtype=float) - 0.5 * p["a"] * t * t
        return xi > -p["L0"] + p["c0"] * t


def exact_solution_for(scene: Scene):
    """The exact solution of ``scene``, or None where it has none.

    A scene is the generalised Mangeney et al. (2000) dam break (MODEL.md
    "Exact solutions") when all of these hold:

    * a rectangular release (uniform depth h0 behind the gate) from rest;
    * a straight bed of one slope: no segment of another slope, hence no bend
      and no curvature term;
    * uniform pore pressure: lambda = head = body (or pore_pressure off,
      lambda = 0), so K = k_a (1 - lam) + lam is one number (the flow extends
      everywhere, v_x >= 0, so the kernel's k is k_a throughout);
    * no viscous drag (it has no similarity solution);
    * a = g sin th - g cos th (1 - lam) tan phi_bed >= 0: the whole mass slides
      (for a < 0 friction decelerates the reservoir and the solution fails).

    The comparison time is the scene's ``numerics.t_end`` if the solution still
    holds then (t < L0 / (2 c0), when the back's rarefaction meets the fan, and
    the front x = 2 c0 t + a t^2 / 2 still on the bed); otherwise the largest
    time that satisfies both, times 0.9.

    Parameters
    ----------
    scene : Scene
        A validated scene.

    Returns
    -------
    ExactSolution or None
    """
    eff = set(scene.effects)
    rel, bed, mat, pp = scene.release, scene.bed, scene.material, scene.pore_pressure
    if rel.shape != "rectangle" or rel.velocity != 0.0:
        return None
    if "viscous" in eff or "curvature" in eff:
        return None
    if any(seg.slope_deg != bed.slope_deg for seg in bed.segments):
        return None
    if "pore_pressure" in eff:
        if pp.head != pp.body:
            return None
        lam = pp.head
    else:
        lam = 0.0
    k_a = mat.earth_pressure_k[0] if "earth_pressure" in eff else 1.0
    K = k_a * (1.0 - lam) + lam
    g = mat.gravity
    theta = math.radians(bed.slope_deg)
    tan_eff = (1.0 - lam) * mat.tan_phi_bed if "bed_friction" in eff else 0.0
    gc = g * math.cos(theta)
    a = g * math.sin(theta) - gc * tan_eff
    if a < 0.0 or K <= 0.0 or gc <= 0.0:
        return None
    h0, L0 = scene.release_height, scene.release_length
    c0 = math.sqrt(K * gc * h0)
    t_back = L0 / (2.0 * c0)
    # the front reaches the end of the bed when 2 c0 t + a t^2 / 2 = bed_end
    end = scene.bed_end
    t_front = (end / (2.0 * c0) if a == 0.0
               else (-2.0 * c0 + math.sqrt(4.0 * c0 * c0 + 2.0 * a * end)) / a)
    t_valid = min(t_back, t_front)
    t_end = scene.numerics.t_end
    t = t_end if t_end < t_valid else 0.9 * t_valid
    name = ("Ritter dam break" if theta == 0.0 and tan_eff == 0.0 and K == 1.0
            else "generalised Mangeney dam break")
    return ExactSolution(name=name, t=t, t_valid=t_valid,
                         params=dict(h0=h0, L0=L0, theta=theta, K=K, tan_phi_eff=tan_eff,
                                     a=a, c0=c0, g=g, lam=lam))


def l1_error(result, exact: ExactSolution) -> float:
    """L1 depth error at ``exact.t`` over the valid region, relative to the mass (-).

    ``sum |h - h_exact| dx`` over the cells where the exact solution holds,
    divided by the released mass per unit width (m2).
    """
    k = int(np.argmin(np.abs(result.times - exact.t)))
    if abs(result.times[k] - exact.t) > 1e-12 * max(1.0, exact.t):
        raise RuntimeError(f"no snapshot at t = {exact.t} s")
    he = exact.depth(result.x, exact.t)
    sel = exact.valid(result.x, exact.t)
    dx = float(result.x[1] - result.x[0])
    return float(np.sum(np.abs(result.depth[k] - he)[sel]) * dx / result.summary["mass"]["initial"])
