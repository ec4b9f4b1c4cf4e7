"""Physical bounds on a run: no part of the flow can outrun a frictionless dam break.

Along a characteristic of the depth-averaged equations the Riemann invariant
u + 2c, with c = sqrt(K g cos(theta) h) and K = k (1 - lam) + lam the
longitudinal-pressure coefficient, is constant on a flat frictionless bed and
grows at most by g sin(theta) per second on a slope; Coulomb friction, drag and
pore pressure below 1 only take speed away.  So from a release at most H deep,
moving at v0, on a bed no steeper than theta_max, no material moves faster than

    u_max(t) = |v0| + 2 c0 + g sin(theta_max) t,   c0 = sqrt(K_max g cos(theta_0) H),

and the front, which starts at the gate (x = 0), reaches x > 0 no earlier than
the t that solves (|v0| + 2 c0) t + g sin(theta_max) t^2 / 2 = x (Ritter's
dam break, 1892, on an incline; a spurious precursor film, from a grid cell
straddling the gate, once arrived at 2 m ten times sooner).  K_max = max(1, k_p)
where earth pressure is on (k_p is the passive coefficient, the largest k), else
1.  These are bounds, not predictions: a real surge with friction arrives much
later.
"""

from __future__ import annotations

import math


def _k_max(scene) -> float:
    if "earth_pressure" not in scene.effects:
        return 1.0
    return max(1.0, scene.material.earth_pressure_k[1])


def _slopes(scene):
    th = [math.radians(scene.bed.slope_deg)]
    for _, _, t0, t1 in scene.bed.profile:
        th += [t0, t1]
    return th


def wave_speed(scene) -> float:
    """|v0| + 2 c0 (m/s): the dam-break front speed of the release at t = 0."""
    g = scene.material.gravity
    th0 = math.radians(scene.bed.slope_deg)
    c0 = math.sqrt(_k_max(scene) * g * math.cos(th0) * scene.release_height)
    return abs(scene.release.velocity) + 2.0 * c0


def max_acceleration(scene) -> float:
    """g sin(theta_max) (m/s2), the largest downslope pull of gravity on the bed."""
    g = scene.material.gravity
    return g * max(0.0, max(math.sin(t) for t in _slopes(scene)))


def speed_bound(scene, t: float) -> float:
    """The largest speed (m/s) any material can have at time ``t`` (s)."""
    return wave_speed(scene) + max_acceleration(scene) * max(0.0, t)


def earliest_arrival(scene, x: float) -> float:
    """The earliest time (s) any material can reach ``x`` (m downslope of the gate).

    0 for a position inside the release (x <= 0).
    """
    if x <= 0.0:
        return 0.0
    w, a = wave_speed(scene), max_acceleration(scene)
    if a == 0.0:
        return x / w if w > 0 else math.inf
    # the positive root of a t^2 / 2 + w t - x = 0, written to keep its digits
    return 2.0 * x / (w + math.sqrt(w * w + 2.0 * a * x))
