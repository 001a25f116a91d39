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

import numpy as np

from lbm import analytic

if TYPE_CHECKING:
    from coupling.scene.validation import Scene

__all__ = [
    "MACH_STARTUP_FACTOR",
    "MACH_STARTUP_FACTOR_COARSE",
    "RESOLVED_A_DX",
    "RESOLVED_STEPS_PER_CYCLE",
    "SKIN_MAX_FRACTION",
    "SKIN_MIN_FRACTION",
    "SKIN_REBUILD_STEPS",
    "lattice_mach",
    "mach_problem",
    "neighbor_skin_m",
    "particle_speed_estimate",
    "startup_mach",
    "startup_mach_factor",
    "startup_speed_estimate",
]

#: Lattice speed of sound of D3Q15, c_s = 1/sqrt(3) (lattice units).
_CS = 1.0 / math.sqrt(3.0)

#: The pre-flight's factor on the lattice Mach number of :func:`startup_speed_estimate`
#: for a resolved scene (at least :data:`RESOLVED_STEPS_PER_CYCLE` LBM steps per field
#: period and :data:`RESOLVED_A_DX` lattice spacings per particle radius), from
#: ``emlbdem study stability --scale ci`` (2026-12-20): over the 23 completed resolved
#: runs of at least 0.6 field cycles, the largest particle or fluid lattice Mach number
#: of a run was 0.69-1.004 times the start-up estimate's (median 0.88) and 1.31-1.99
#: times the steady amplitude's, which is therefore no bound; the fluid never went
#: faster than the particle.  1.1 is the measured 1.004 with a 10 % margin.
MACH_STARTUP_FACTOR = 1.1
#: The same factor for a scene below that resolution: the 15 such runs peaked at
#: 1.03-1.39 times the start-up estimate (1.11 at 5.6 steps per period, 1.39 at 2.1 with
#: a/dx = 1.5, 1.28-1.32 at a/dx = 1, where the IMB drag is below Stokes'; 2.04-2.75
#: times the steady amplitude).  1.55 is the measured 1.39 with an 11 % margin.
MACH_STARTUP_FACTOR_COARSE = 1.55
#: LBM steps per field period and particle radius in lattice spacings from which
#: :data:`MACH_STARTUP_FACTOR` applies (:func:`startup_mach_factor`).
RESOLVED_STEPS_PER_CYCLE = 10.0
RESOLVED_A_DX = 1.5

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


def startup_mach_factor(steps_per_cycle: float, min_radius_dx: float) -> float:
    """The measured factor of the start-up Mach pre-flight: :data:`MACH_STARTUP_FACTOR`
    from :data:`RESOLVED_STEPS_PER_CYCLE` LBM steps per field period (``inf`` for a
    static field or none) and :data:`RESOLVED_A_DX` spacings per radius of the smallest
    particle, else :data:`MACH_STARTUP_FACTOR_COARSE`."""
    resolved = (steps_per_cycle >= RESOLVED_STEPS_PER_CYCLE
                and min_radius_dx >= RESOLVED_A_DX)
    return MACH_STARTUP_FACTOR if resolved else MACH_STARTUP_FACTOR_COARSE


def startup_mach(s: Scene, speed_m_s: float, min_diameter_m: float | None,
                 lbm_dt_s: float, dx_m: float) -> tuple[float, float]:
    """The pre-flight's lattice Mach number of a start-up speed estimate [m/s]
    (:func:`startup_speed_estimate`) and its factor: :func:`lattice_mach` times
    :func:`startup_mach_factor` of the scene's field period in LBM steps and the
    smallest particle (``min_diameter_m``; None: none known) in lattice spacings."""
    freq = s.electric.frequency_hz if s.electric is not None else 0.0
    steps_per_cycle = 1.0 / (freq * lbm_dt_s) if freq > 0.0 else math.inf
    radius_dx = math.inf if min_diameter_m is None else 0.5 * min_diameter_m / dx_m
    factor = startup_mach_factor(steps_per_cycle, radius_dx)
    return factor * lattice_mach(speed_m_s, lbm_dt_s, dx_m), factor


def mach_problem(speed_m_s: float, mach: float, mach_limit: float,
                 factor: float) -> str | None:
    """The ``lattice.mach_limit`` refusal for an estimated start-up particle speed [m/s]
    whose pre-flight Mach number (:func:`startup_mach`, with ``factor``) is ``mach``, or
    None when it is within ``mach_limit``."""
    if not mach > mach_limit:
        return None
    return (f"the estimated start-up peak particle speed {speed_m_s:.3g} m/s, times "
            f"{factor:g} for the measured peaks over it at this resolution, is a lattice "
            f"Mach number of {mach:.3g} > mach_limit = {mach_limit:g}; use a smaller dt_s "
            "or tau, a larger dx_m, or a weaker forcing")


def particle_speed_estimate(s: Scene, bodies: Iterable[tuple[float, float, float, float]]
                            ) -> float:
    """Largest estimated particle speed [m/s] under the applied fields and gravity.

    ``bodies`` are ``(diameter_m, density_kg_m3, charge_c, initial_speed_m_s)`` tuples.
    Each body's estimate is the speed of the electric (and magnetic) forcing plus the
    settling speed under ``[gravity]`` (the two add at most), or its initial speed if
    larger.

    Electric forcing with a fluid: the periodic steady state of a free sphere driven by
    q E0 sin(w t), the velocity amplitude of
    :func:`lbm.analytic.oscillating_sphere_response` (|U| = q E0 / |Z|, Z = R - i w M,
    Landau & Lifshitz section 24), or the Stokes terminal speed q E0 / (6 pi mu a)
    (:func:`lbm.analytic.stokes_terminal_speed`) for a static field; without a fluid the
    largest speed of free acceleration from rest, 2 q E0 / (m w) after half a period
    (infinite for a static field).  The start-up transient can exceed the steady
    amplitude (up to about twice, inertia-dominated), which the run-time Mach guard
    catches.  A static magnetic field B turns the velocity: with a fluid the amplitude
    is that of the linear balance ``Z U = q (E + U x B)`` (:func:`_lorentz_amplitude`;
    for steady forcing, ``Z = 6 pi mu a``, and E across B it is
    ``q E / sqrt(Z^2 + (q B)^2)``); without
    a fluid a static E across a static B gives the cycloid's largest speed 2 |E x B| / B^2
    (infinite with a component of E along B).  An oscillating B does no work and is left
    out (the estimate without it).

    Settling with a fluid: :func:`lbm.analytic.settling_terminal_speed` (Stokes drag with
    the Schiller-Naumann correction) of the buoyant weight; without a fluid the speed of
    free fall through the whole domain along g, ``sqrt(2 g H)``.
    """
    return _speed_estimate(s, bodies, startup=False)


def startup_speed_estimate(s: Scene, bodies: Iterable[tuple[float, float, float, float]]
                           ) -> float:
    """Largest estimated particle speed [m/s] over the start of a run, from rest under the
    applied electric field, plus the initial speed.

    ``bodies`` as for :func:`particle_speed_estimate`.  With a fluid and an oscillating
    field: :func:`lbm.analytic.peak_speed_estimate`, the steady amplitude plus the
    start-up transient, ``min(|U| (1 + sin phi), F0 / (6 pi mu a))`` (up to twice the
    steady amplitude when inertia dominates, ``phi -> 90 deg``); with a static field the
    Stokes terminal speed, which the speed approaches from below; without a fluid the
    free-acceleration bound of :func:`particle_speed_estimate`, already a start-up
    bound.  The initial speed ``|v0|`` is added (the forced response and a coasting
    start superpose in the linear model).
    """
    return _speed_estimate(s, bodies, startup=True)


def _speed_estimate(s: Scene, bodies: Iterable[tuple[float, float, float, float]],
                    startup: bool) -> float:
    e0 = math.hypot(*s.electric.amplitude_n_c) if s.electric is not None else 0.0
    freq = s.electric.frequency_hz if s.electric is not None else 0.0
    omega = 2.0 * math.pi * freq
    rho_f = s.fluid.density_kg_m3 if s.fluid.enabled else None
    mu = s.fluid.viscosity_pa_s if s.fluid.enabled else None
    b_static = None
    if s.magnetic is not None and s.magnetic.frequency_hz == 0.0 and any(s.magnetic.amplitude_t):
        b_static = s.magnetic.amplitude_t
    g = math.hypot(*s.gravity.acceleration_m_s2) if s.gravity is not None else 0.0
    best = 0.0
    for diameter, rho_p, q, v0 in set(bodies):  # scenes of many particles repeat a few
        a = 0.5 * diameter
        f0 = abs(q) * e0
        if f0 == 0.0:
            u = 0.0
        elif b_static is not None:
            u = _magnetized_speed(s, q, a, rho_p, omega)
        elif rho_f is None or mu is None:
            m_p = 4.0 / 3.0 * math.pi * a ** 3 * rho_p
            u = f0 / (m_p * omega) * 2.0 if omega > 0 else math.inf
        elif omega == 0.0:
            u = analytic.stokes_terminal_speed(f0, a, mu)
        elif startup:
            u = analytic.peak_speed_estimate(f0, omega, a, rho_p, rho_f, mu)
        else:
            u = analytic.oscillating_sphere_response(
                f0, omega, a, rho_p, rho_f, mu).velocity_amplitude_m_s
        if g > 0.0:
            u += _settling_speed(s, diameter, rho_p, g)
        best = max(best, u + v0 if startup else max(u, v0))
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


def _magnetized_speed(s: Scene, q: float, radius_m: float, rho_p: float,
                      omega: float) -> float:
    """Speed [m/s] of a charge q under the scene's electric field and static magnetic
    field (see :func:`particle_speed_estimate`)."""
    e = np.asarray(s.electric.amplitude_n_c if s.electric is not None else (0.0,) * 3)
    b = np.asarray(s.magnetic.amplitude_t if s.magnetic is not None else (0.0,) * 3)
    if s.fluid.enabled and s.fluid.density_kg_m3 is not None \
            and s.fluid.viscosity_pa_s is not None:
        mu = s.fluid.viscosity_pa_s
        if omega == 0.0:
            z = complex(6.0 * math.pi * mu * radius_m)
        else:
            r = analytic.oscillating_sphere_response(1.0, omega, radius_m, rho_p,
                                                     s.fluid.density_kg_m3, mu)
            z = complex(r.resistance_kg_s, -omega * r.effective_mass_kg)
        return _lorentz_amplitude(q, e, b, z)
    if omega > 0.0:
        m_p = 4.0 / 3.0 * math.pi * radius_m ** 3 * rho_p
        return 2.0 * abs(q) * float(np.linalg.norm(e)) / (m_p * omega)
    b2 = float(b @ b)
    if abs(float(e @ b)) > 1e-12 * float(np.linalg.norm(e)) * math.sqrt(b2):
        return math.inf
    return 2.0 * float(np.linalg.norm(np.cross(e, b))) / b2


def _lorentz_amplitude(q: float, e: np.ndarray, b: np.ndarray, z: complex) -> float:
    """Speed amplitude [m/s] ``|U|`` of the linear balance ``Z U = q (E + U x B)`` of a
    sphere of mechanical impedance ``Z`` [kg/s] (``6 pi mu a`` for steady forcing,
    ``R - i w M`` for forcing at ``w``), charge ``q`` [C], field amplitude ``E`` [N/C]
    and static ``B`` [T]."""
    bx, by, bz = (float(v) for v in b)
    cross = np.array([[0.0, bz, -by], [-bz, 0.0, bx], [by, -bx, 0.0]])  # U x B = cross U
    u = np.linalg.solve(z * np.eye(3) - q * cross, q * e.astype(complex))
    return float(np.sqrt((np.abs(u) ** 2).sum()))
