"""Estimates the scene pre-flight and the coupled driver share.

The particle speed under the applied fields and gravity (:func:`particle_speed_estimate`), its
lattice Mach number (:func:`lattice_mach`) and the refusal above ``lattice.mach_limit``
(:func:`mach_problem`), and the LIGGGHTS neighbour skin sized for that speed
(:func:`neighbor_skin_m`).  The pre-flight (:class:`coupling.scene.Scene`) applies them to
the particles a scene file describes, the driver (:mod:`coupling.driver`) to the particles
it has loaded.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import TYPE_CHECKING

from lbm import analytic

if TYPE_CHECKING:
    from coupling.scene.validation import Scene

__all__ = [
    "SKIN_MAX_FRACTION",
    "SKIN_MIN_FRACTION",
    "SKIN_REBUILD_STEPS",
    "lattice_mach",
    "mach_problem",
    "neighbor_skin_m",
    "particle_speed_estimate",
]

#: Lattice speed of sound of D3Q15, c_s = 1/sqrt(3) (lattice units).
_CS = 1.0 / math.sqrt(3.0)

#: DEM steps between neighbour-list rebuilds that :func:`neighbor_skin_m` sizes the skin
#: for at the scene's estimated particle speed.
SKIN_REBUILD_STEPS = 100
#: Bounds of the neighbour skin, as fractions of the smallest particle diameter.
SKIN_MIN_FRACTION = 0.05
SKIN_MAX_FRACTION = 0.25


def neighbor_skin_m(min_diameter_m: float, speed_m_s: float, dem_dt_s: float | None
                    ) -> float:
    """LIGGGHTS neighbour skin [m] for a scene's DEM (``neighbor <skin> bin``).

    The skin sets only how often LIGGGHTS rebuilds its neighbour lists, not which contacts
    it finds: the decks use ``neigh_modify delay 0`` (check every step, rebuild as soon as
    a particle has moved ``skin / 2``), so no contact is missed at any skin.  A larger
    skin makes each step walk longer particle and mesh-triangle lists; a smaller one makes
    rebuilds more frequent.  The skin is sized so that, at the estimated particle speed
    ``speed_m_s`` (:func:`particle_speed_estimate`), a rebuild falls due every
    :data:`SKIN_REBUILD_STEPS` DEM steps: ``2 v dt_DEM SKIN_REBUILD_STEPS``, kept within
    [:data:`SKIN_MIN_FRACTION`, :data:`SKIN_MAX_FRACTION`] of the smallest diameter
    (``SKIN_MAX_FRACTION d`` without a finite positive estimate).

    Measured on the bundled ``fracture_35`` scene (301 spheres of d = 0.1 mm between two
    STL walls, 2-core machine; ``run 4 pre no post no``, medians of six runs of 50, no
    rebuild in 2000 steps at d / 20): d / 4 0.79 ms, d / 8 0.58 ms, d / 10 0.53 ms,
    d / 20 0.44 ms per 4 DEM steps; almost all of the difference is the mesh walls.
    """
    d = float(min_diameter_m)
    high = SKIN_MAX_FRACTION * d
    if dem_dt_s is None or not (math.isfinite(speed_m_s) and speed_m_s > 0.0):
        return high
    return min(high, max(SKIN_MIN_FRACTION * d, 2.0 * speed_m_s * dem_dt_s * SKIN_REBUILD_STEPS))


def lattice_mach(speed_m_s: float, lbm_dt_s: float, dx_m: float) -> float:
    """Lattice Mach number ``|u| dt / dx / c_s`` (c_s = 1/sqrt(3)) of an SI speed [m/s]."""
    return abs(speed_m_s) * lbm_dt_s / dx_m / _CS


def mach_problem(speed_m_s: float, mach: float, mach_limit: float) -> str | None:
    """The ``lattice.mach_limit`` refusal for an estimated particle speed [m/s] whose
    lattice Mach number is ``mach``, or None when it is within ``mach_limit``."""
    if not mach > mach_limit:
        return None
    return (f"the estimated particle speed {speed_m_s:.3g} m/s is a lattice Mach number of "
            f"{mach:.3g} > mach_limit = {mach_limit:g}; use a smaller dt_s or tau, a "
            "larger dx_m, or a weaker forcing")


def particle_speed_estimate(s: Scene, bodies: Iterable[tuple[float, float, float, float]]
                            ) -> float:
    """Largest estimated particle speed [m/s] under the applied fields and gravity.

    ``bodies`` are ``(diameter_m, density_kg_m3, charge_c, initial_speed_m_s)`` tuples.
    Each body's estimate is the speed of the electric forcing plus the settling speed
    under ``[gravity]`` (the two add at most), or its initial speed if larger.

    Electric forcing with a fluid: the periodic steady state of a free sphere driven by
    q E0 sin(w t), the velocity amplitude of
    :func:`lbm.analytic.oscillating_sphere_response` (|U| = q E0 / |Z|, Z = R - i w M,
    Landau & Lifshitz section 24), or the Stokes terminal speed q E0 / (6 pi mu a)
    (:func:`lbm.analytic.stokes_terminal_speed`) for a static field; without a fluid the
    largest speed of free acceleration from rest, 2 q E0 / (m w) after half a period
    (infinite for a static field).  The start-up transient can exceed the steady
    amplitude (up to about twice, inertia-dominated), which the run-time Mach guard
    catches.

    Settling with a fluid: :func:`lbm.analytic.settling_terminal_speed` (Stokes drag with
    the Schiller-Naumann correction) of the buoyant weight; without a fluid the speed of
    free fall through the whole domain along g, ``sqrt(2 g H)``.
    """
    e0 = math.hypot(*s.electric.amplitude_n_c) if s.electric is not None else 0.0
    freq = s.electric.frequency_hz if s.electric is not None else 0.0
    omega = 2.0 * math.pi * freq
    rho_f = s.fluid.density_kg_m3 if s.fluid.enabled else None
    mu = s.fluid.viscosity_pa_s if s.fluid.enabled else None
    g = math.hypot(*s.gravity.acceleration_m_s2) if s.gravity is not None else 0.0
    best = 0.0
    for diameter, rho_p, q, v0 in bodies:
        a = 0.5 * diameter
        f0 = abs(q) * e0
        if f0 == 0.0:
            u = 0.0
        elif rho_f is None or mu is None:
            m_p = 4.0 / 3.0 * math.pi * a ** 3 * rho_p
            u = f0 / (m_p * omega) * 2.0 if omega > 0 else math.inf
        elif omega == 0.0:
            u = analytic.stokes_terminal_speed(f0, a, mu)
        else:
            u = analytic.oscillating_sphere_response(
                f0, omega, a, rho_p, rho_f, mu).velocity_amplitude_m_s
        if g > 0.0:
            u += _settling_speed(s, diameter, rho_p, g)
        best = max(best, u, v0)
    return best


def _settling_speed(s: Scene, diameter_m: float, rho_p: float, g: float) -> float:
    """Settling speed [m/s] of one body under ``[gravity]`` (see
    :func:`particle_speed_estimate`)."""
    if s.fluid.enabled and s.fluid.density_kg_m3 is not None \
            and s.fluid.viscosity_pa_s is not None:
        return analytic.settling_terminal_speed(diameter_m, rho_p, s.fluid.density_kg_m3,
                                                s.fluid.viscosity_pa_s, g)
    accel = s.gravity.acceleration_m_s2 if s.gravity is not None else (0.0, 0.0, 0.0)
    fall = sum(abs(gi) / g * length for gi, length in zip(accel, s.domain.extent_m,
                                                          strict=True))
    return math.sqrt(2.0 * g * fall)
