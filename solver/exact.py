"""Exact solutions used by tests and the accuracy study.

* Dam break with Coulomb friction (Mangeney, Heinrich & Roche 2000,
  doi:10.1007/PL00001116), generalised to uniform lambda and k:
  K = k_a (1 - lam) + lam, c0 = sqrt(K g cos th h0),
  a = g sin th - g cos th (1 - lam) tan phi_bed (a >= 0), xi = x - a t^2 / 2;
  Ritter (1892) is th = 0 with no friction.
* Rigid slide of a uniform layer: acceleration ``a`` above; stopping distance
  s = v^2 / (2 g (mu cos th - sin th)).
* Hunt's (1994) terminal velocity of a liquefied viscous layer,
  v = rho g sin(th) h^2 / (v_f (m + 2) mu).
"""

import math

import numpy as np


def dambreak_depth(x, t, h0, theta, K, tan_phi_eff, g=9.81):
    """Depth (m) of the generalised Mangeney dam break at positions x (m), time t (s).

    The dam is at x = 0 with the reservoir (depth h0) at x < 0; ``tan_phi_eff``
    is (1 - lam) tan(phi_bed).
    """
    x = np.asarray(x, dtype=float)
    gc = g * math.cos(theta)
    a = g * math.sin(theta) - gc * tan_phi_eff
    c0 = math.sqrt(K * gc * h0)
    if t <= 0:
        return np.where(x <= 0, h0, 0.0)
    xi = x - 0.5 * a * t * t
    h = np.where(xi <= -c0 * t, h0, 0.0)
    fan = (xi > -c0 * t) & (xi < 2 * c0 * t)
    h = np.where(fan, (2 * c0 - xi / t) ** 2 / (9 * K * gc), h)
    return h


def dambreak_velocity(x, t, h0, theta, K, tan_phi_eff, g=9.81):
    """Velocity (m/s) of the generalised Mangeney dam break (0 where dry)."""
    x = np.asarray(x, dtype=float)
    gc = g * math.cos(theta)
    a = g * math.sin(theta) - gc * tan_phi_eff
    c0 = math.sqrt(K * gc * h0)
    xi = x - 0.5 * a * t * t
    v = np.where(xi <= -c0 * t, a * t, 0.0)
    fan = (xi > -c0 * t) & (xi < 2 * c0 * t)
    return np.where(fan, 2.0 / 3.0 * (c0 + xi / t) + a * t, v)


def slide_acceleration(theta, tan_phi_eff, g=9.81):
    """Acceleration (m/s2) of a uniform layer, g sin th - g cos th (1 - lam) tan phi."""
    return g * math.sin(theta) - g * math.cos(theta) * tan_phi_eff


def stopping_distance(v, theta, mu, g=9.81):
    """Distance (m) a rigid slide at speed v (m/s) runs on slope theta with friction mu."""
    return v * v / (2.0 * g * (mu * math.cos(theta) - math.sin(theta)))


def hunt_velocity(h, theta, mu, rho, v_f, m, g=9.81):
    """Terminal velocity (m/s) of a uniform liquefied layer of depth h (m)."""
    return rho * g * math.sin(theta) * h * h / (v_f * (m + 2.0) * mu)
