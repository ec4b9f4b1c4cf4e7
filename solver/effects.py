"""Which right-hand-side terms a scene needs, from Iverson's (1997) scaling.

In the normalised momentum equation (4b) the friction term is O(1), the
viscous term O(v_f (m + 2) mu*) with mu* = mu sqrt(g L) / (rho g H^2), and the
longitudinal term O(eps) with eps = H / L, H and L the release's height and
length.  With ``effects: auto`` a term is kept when it matters:

* ``pore_pressure`` where lambda is not zero anywhere (head or body > 0);
* ``bed_friction`` unless lambda = 1 everywhere or phi_bed = 0 (no friction);
* ``earth_pressure`` unless lambda = 1 everywhere (then K = k (1 - lam) + lam = 1);
* ``viscous`` where v_f (m + 2) mu* is at least VISCOUS_RATIO times the
  largest of the friction and longitudinal scales (with neither, where mu > 0);
* ``curvature`` where the bed has a bend;
* ``consolidation`` (lam relaxing towards hydrostatic, Terzaghi's slowest
  mode) by the paper's own time-scale argument (Iverson 1997, eq. 2): lam may
  be held fixed in the material while the consolidation time T_c = H^2 / D
  (D = k / (mu C) the hydraulic diffusivity) at the release's height H is
  much longer than the flow's time; so it is on where t_end / T_c is at least
  CONSOLIDATION_RATIO, t_end the time the run simulates (lam's change adds up
  over it; the paper's time unit sqrt(L / g) is the time of one acceleration,
  a small part of a surge's life: 0.76 s on the flume against ~10 s).  At the
  threshold the excess at depth H decays by 1 - exp(-(pi^2 / 4) 0.01) = 2.4 %
  over the run, and parts a tenth as deep (a surge's tail) drain within it.
  It needs the material frame (a lam the mass carries), pore pressure and the
  scene's ``material.hydraulic_diffusivity``; without them it is off, and a
  field-scale scene (H ~ 10 m, T_c ~ 1e5-1e9 s) runs the seed's model.

An effect that is off is not computed: its code is cut out of the kernel.

Two rules that the study's bounds check needs too are written here once:
:func:`earth_pressure_on` (whether earth pressure is computed) and
:func:`check_friction_angles` (phi_bed at most phi_int where it is, for a
scene's angles or a study's ranges of them).
"""

from __future__ import annotations

import math

from solver.errors import InputError
from solver.kernels.options import EFFECTS
from solver.schema import check_consolidation

VISCOUS_RATIO = 1.0e-2
#: consolidation is on where t_end / T_c reaches this (T_c = H^2 / D, Iverson 1997 eq. 2)
CONSOLIDATION_RATIO = 1.0e-2


def scales(scene) -> dict:
    """The dimensionless weights of the friction, viscous and longitudinal terms."""
    m, pp = scene.material, scene.pore_pressure
    g = m.gravity
    L, H = scene.release_length, scene.release_height
    th = math.radians(scene.bed.slope_deg)
    mu_star = m.fluid_viscosity * math.sqrt(g * L) / (m.density * g * H * H)
    D = m.hydraulic_diffusivity
    return {
        "friction": math.cos(th) * (1.0 - pp.lam_min) * m.tan_phi_bed,
        "viscous": m.fluid_fraction * (m.profile_m + 2.0) * mu_star,
        "longitudinal": H / L,
        # t_end over the consolidation time H^2 / D at the release's height (0 without D)
        "consolidation": scene.numerics.t_end * D / (H * H) if D is not None else 0.0,
    }


def choose(scene) -> tuple:
    """Return (effects, reasons, term_scales) for a scene (:class:`solver.scene.Scene`)."""
    sc = scales(scene)
    pp, m = scene.pore_pressure, scene.material
    lam_max, lam_min = pp.lam_max, pp.lam_min
    requested = scene.spec.effects
    if requested != "auto":
        reasons = {e: "listed in the scene" if e in requested else "not listed in the scene"
                   for e in EFFECTS}
        return tuple(requested), reasons, sc
    reasons = {}
    on = set()

    def decide(name, cond, yes, no):
        (on.add(name) if cond else None)
        reasons[name] = yes if cond else no

    decide("pore_pressure", lam_max > 0.0, f"lambda reaches {lam_max:g}",
           "lambda is 0 everywhere")
    decide("bed_friction", lam_min < 1.0 and m.phi_bed_deg > 0.0,
           f"friction scale {sc['friction']:.3g}",
           "lambda = 1 everywhere or phi_bed = 0: no basal friction")
    decide("earth_pressure", earth_pressure_on("auto", lam_min),
           f"longitudinal scale eps = {sc['longitudinal']:.3g}",
           "lambda = 1 everywhere makes K = 1")
    ref = max(sc["friction"] if "bed_friction" in on else 0.0, sc["longitudinal"])
    visc_on = m.fluid_viscosity > 0 and sc["viscous"] >= VISCOUS_RATIO * ref
    decide("viscous", visc_on,
           f"v_f (m+2) mu* = {sc['viscous']:.3g} >= {VISCOUS_RATIO:g} x {ref:.3g}",
           f"v_f (m+2) mu* = {sc['viscous']:.3g} < {VISCOUS_RATIO:g} x {ref:.3g}"
           if m.fluid_viscosity > 0 else "fluid_viscosity is 0")
    decide("curvature", scene.has_bend, "the bed bends", "the bed has no bend")
    consolidation(scene, sc, on, reasons)
    return tuple(e for e in EFFECTS if e in on), reasons, sc


def earth_pressure_on(effects, lam_min: float) -> bool:
    """Whether earth pressure is computed, for a scene's ``effects`` ("auto" or a list) and
    the lowest basal pore-pressure ratio lambda of its flow.

    Listed, or with ``effects: auto`` wherever lambda < 1 somewhere: at lambda = 1
    everywhere K = k (1 - lam) + lam = 1 whatever k is, and the term is the
    hydrostatic one.  The study's bounds check asks it with the lowest lambda any
    sample can have.
    """
    if effects == "auto":
        return lam_min < 1.0
    return "earth_pressure" in effects


def check_friction_angles(phi_bed_deg, phi_int_deg, key: str = "material.phi_bed_deg"):
    """Refuse (InputError) a bed friction angle above the internal one, where earth pressure
    is computed (:func:`earth_pressure_on`): eq. (1c) for k_a, k_p has no real value there.

    ``phi_bed_deg`` and ``phi_int_deg`` (deg) are a scene's two angles, or a study's two
    ``[low, high]`` ranges (a fixed angle as ``[value, value]``), whose every phi_bed must
    be at most every phi_int: the high end of the one at most the low end of the other.
    ``key`` names the phi_bed the message is about.
    """
    if not isinstance(phi_bed_deg, (list, tuple)):  # a scene's two angles
        if phi_bed_deg > phi_int_deg:
            raise InputError(key, phi_bed_deg, f"at most material.phi_int_deg = "
                             f"{phi_int_deg:g} deg", "eq. (1c) for k_a/k_p has no real value "
                             "when phi_bed > phi_int; turn earth_pressure off to run without it")
        return
    if phi_bed_deg[1] > phi_int_deg[0]:
        raise InputError(
            key, phi_bed_deg,
            f"a range whose high end is at most the low end of material.phi_int_deg "
            f"({phi_int_deg[0]:g} deg)",
            f"the ranges overlap: some samples would have phi_bed > phi_int, where eq. (1c) "
            f"has no earth-pressure coefficient (phi_int range {phi_int_deg} deg)")


def consolidation(scene, sc, on, reasons):
    """``effects: auto``'s choice of consolidation (see the module header), into on, reasons."""
    m, pp = scene.material, scene.pore_pressure
    D = m.hydraulic_diffusivity
    if "pore_pressure" not in on:
        reasons["consolidation"] = "lambda is 0 everywhere: no pore pressure to relax"
        return
    if pp.frame != "material":
        reasons["consolidation"] = ("pore_pressure.frame is 'flow': lambda is laid over the "
                                    "flow, not carried by the material, so it cannot relax")
        return
    if D is None:
        reasons["consolidation"] = "material.hydraulic_diffusivity is not given"
        return
    H, t_end = scene.release_height, scene.numerics.t_end
    t_c = H * H / D
    ratio = sc["consolidation"]
    numbers = (f"t_end / T_c = {ratio:.3g} (T_c = H^2 / D = {t_c:.3g} s at the release height "
               f"H = {H:.3g} m, t_end = {t_end:g} s)")
    if ratio >= CONSOLIDATION_RATIO:
        data = scene.to_dict()
        data["effects"] = sorted(on | {"consolidation"})
        check_consolidation(data, "chosen by effects: auto")
        on.add("consolidation")
        reasons["consolidation"] = f"{numbers} >= {CONSOLIDATION_RATIO:g}"
    else:
        reasons["consolidation"] = f"{numbers} < {CONSOLIDATION_RATIO:g}"
