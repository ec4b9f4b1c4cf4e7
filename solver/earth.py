"""Earth-pressure coefficients, Iverson (1997) eq. (1c).

    k_a/p = 2 (1 -/+ sqrt(1 - cos^2(phi_int) (1 + tan^2(phi_bed)))) / cos^2(phi_int) - 1

the active (extending flow, dv/dx > 0) and passive (compressing, dv/dx < 0)
coefficients of Savage & Hutter (1989, doi:10.1017/S0022112089000340).
Undefined when phi_bed > phi_int: a scene is refused there before anything is
computed (:func:`solver.effects.check_friction_angles`), so here it is a
ValueError, a caller's mistake.
"""

import math


def earth_pressure_coefficients(phi_int_deg: float, phi_bed_deg: float):
    """Return (k_a, k_p) for internal and bed friction angles in degrees.

    Examples
    --------
    >>> [round(k, 2) for k in earth_pressure_coefficients(40.0, 30.0)]
    [0.82, 4.0]
    """
    ci = math.cos(math.radians(phi_int_deg)) ** 2
    tb = math.tan(math.radians(phi_bed_deg)) ** 2
    disc = 1.0 - ci * (1.0 + tb)
    if disc < 0.0:
        if disc > -1e-12:  # phi_bed == phi_int up to round-off
            disc = 0.0
        else:
            raise ValueError(f"eq. (1c) has no real value for phi_bed = {phi_bed_deg:g} deg > "
                             f"phi_int = {phi_int_deg:g} deg")
    r = math.sqrt(disc)
    return 2.0 * (1.0 - r) / ci - 1.0, 2.0 * (1.0 + r) / ci - 1.0
