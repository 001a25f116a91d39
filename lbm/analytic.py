"""Analytic and published reference solutions shared by tests, validations and studies.

Every function states its source.  Units are whatever consistent set the caller uses
unless a parameter name carries a unit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike


def poiseuille_velocity(y: np.ndarray, height: float, accel: float, nu: float) -> np.ndarray:
    """Body-force-driven plane Poiseuille flow between no-slip walls at y = 0 and y = height.

    ``u(y) = accel / (2 nu) * y (height - y)``, the steady solution of
    ``nu u'' = -accel`` (any textbook, e.g. White, Viscous Fluid Flow, Sec. 3-3).

    Parameters
    ----------
    y : positions measured from the lower wall.
    height : wall separation.
    accel : body-force acceleration G along the channel.
    nu : kinematic viscosity.
    """
    y = np.asarray(y, dtype=float)
    return accel / (2.0 * nu) * y * (height - y)


def shear_wave_decay_rate(nu: float, wavenumber: float) -> float:
    """Decay rate of a transverse shear wave u = U0 sin(k y) exp(-nu k^2 t): ``nu k^2``."""
    return nu * wavenumber * wavenumber


# ---------------------------------------------------------------------------------------------
# Validation helpers shared by the references below
# ---------------------------------------------------------------------------------------------

#: Coulomb constant k = 1 / (4 pi eps0) [N m^2 C^-2] (CODATA 2018; the seed paper rounds to 9e9).
COULOMB_CONSTANT_N_M2_C2 = 8.9875517923e9


def _real(name: str, value: object) -> float:
    """Return ``value`` as a finite float or raise ``TypeError``/``ValueError`` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__} {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return out


def _positive(name: str, value: object, *, allow_inf: bool = False) -> float:
    """Return ``value`` as a float > 0 (``inf`` only if ``allow_inf``), else raise naming it."""
    if allow_inf and isinstance(value, (int, float)) and not isinstance(value, bool) \
            and value == math.inf:
        return math.inf
    out = _real(name, value)
    if out <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return out


def _poisson(name: str, value: object) -> float:
    out = _real(name, value)
    if not -1.0 < out < 0.5:
        raise ValueError(f"{name} must lie in (-1, 0.5), got {value!r}")
    return out


# ---------------------------------------------------------------------------------------------
# 1. A sphere oscillating in a viscous fluid (Landau & Lifshitz, Fluid Mechanics, Sec. 24, pb. 5)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class OscillatingSphereResponse:
    """Periodic steady state of a free sphere driven by ``F0 sin(omega t)`` in a viscous fluid.

    Attributes
    ----------
    displacement_amplitude_m : |X| = F0 / (omega sqrt(R^2 + omega^2 M^2)) [m].
    velocity_amplitude_m_s : |U| = omega |X| [m/s].
    phase_lag_rad : lag of the velocity behind the force, atan(omega M / R) [rad], in [0, pi/2);
        the displacement lags the force by ``phase_lag_rad + pi/2``.
    resistance_kg_s : R = 6 pi mu a (1 + a/delta), the in-phase (dissipative) drag coefficient.
    effective_mass_kg : M = m_p + m_f/2 + 3 pi a^2 rho_f delta, particle plus added mass plus
        the out-of-phase part of the Basset (history) force.
    penetration_depth_m : delta = sqrt(2 nu / omega), the viscous penetration depth [m].
    """

    displacement_amplitude_m: float
    velocity_amplitude_m_s: float
    phase_lag_rad: float
    resistance_kg_s: float
    effective_mass_kg: float
    penetration_depth_m: float


def oscillating_sphere_response(
    F0_n: float,
    omega_rad_s: float,
    radius_m: float,
    particle_density_kg_m3: float,
    fluid_density_kg_m3: float,
    viscosity_pa_s: float,
) -> OscillatingSphereResponse:
    """Steady oscillation of a free sphere under ``F0 sin(omega t)`` (Landau & Lifshitz, Sec. 24).

    Source: Landau & Lifshitz, *Fluid Mechanics* (2nd ed.), Sec. 24, problem 5: for a sphere
    moving with velocity ``u0 exp(-i omega t)`` the fluid force is
    ``F = 6 pi mu a (1 + a/delta) u + 3 pi a^2 sqrt(2 mu rho_f / omega) (1 + 2a/(9 delta)) du/dt``.
    Newton's law ``m_p du/dt = F0 exp(-i omega t) - F`` then gives ``(R - i omega M) u = F0`` with
    ``R = 6 pi mu a (1 + a/delta)`` and ``M = m_p + m_f/2 + 3 pi a^2 rho_f delta``,
    ``m_f = 4/3 pi a^3 rho_f``, ``delta = sqrt(2 nu / omega)``.  The seed paper's Sec. 3 (Figs. 3-4)
    drives particles with ``q E0 sin(omega t)`` (Eq. 22): this is the reference amplitude.

    Limits: ``omega -> 0`` gives Stokes drag, ``|U| -> F0 / (6 pi mu a)``; ``mu -> 0`` gives the
    inviscid potential-flow answer ``|X| -> F0 / (omega^2 (m_p + m_f/2))``.  Valid for
    ``|X| << a`` (linearised, unsteady Stokes) in a container much larger than ``a`` and ``delta``.

    Parameters
    ----------
    F0_n : force amplitude [N], > 0.
    omega_rad_s : angular frequency [rad/s], > 0.
    radius_m : sphere radius a [m], > 0.
    particle_density_kg_m3, fluid_density_kg_m3 : densities [kg/m^3], > 0.
    viscosity_pa_s : dynamic viscosity mu [Pa s], > 0.

    Returns
    -------
    OscillatingSphereResponse
    """
    f0 = _positive("F0_n", F0_n)
    omega = _positive("omega_rad_s", omega_rad_s)
    a = _positive("radius_m", radius_m)
    rho_p = _positive("particle_density_kg_m3", particle_density_kg_m3)
    rho_f = _positive("fluid_density_kg_m3", fluid_density_kg_m3)
    mu = _positive("viscosity_pa_s", viscosity_pa_s)
    delta = math.sqrt(2.0 * mu / (rho_f * omega))
    volume = 4.0 / 3.0 * math.pi * a**3
    resistance = 6.0 * math.pi * mu * a * (1.0 + a / delta)
    mass = rho_p * volume + 0.5 * rho_f * volume + 3.0 * math.pi * a * a * rho_f * delta
    impedance = math.hypot(resistance, omega * mass)
    velocity = f0 / impedance
    return OscillatingSphereResponse(
        displacement_amplitude_m=velocity / omega,
        velocity_amplitude_m_s=velocity,
        phase_lag_rad=math.atan2(omega * mass, resistance),
        resistance_kg_s=resistance,
        effective_mass_kg=mass,
        penetration_depth_m=delta,
    )


def stokes_terminal_speed(F0_n: float, radius_m: float, viscosity_pa_s: float) -> float:
    """Terminal speed ``F0 / (6 pi mu a)`` of a sphere under a steady force (Stokes 1851) [m/s]."""
    return _positive("F0_n", F0_n) / (
        6.0 * math.pi * _positive("viscosity_pa_s", viscosity_pa_s) * _positive("radius_m", radius_m)
    )


def schiller_naumann_drag_factor(reynolds: float) -> float:
    """Drag of a sphere over its Stokes drag, ``1 + 0.15 Re^0.687`` (Schiller & Naumann
    1933; within about 5 % of the standard drag curve for ``Re < 800``, Clift, Grace &
    Weber 1978, Table 5.2), ``Re = rho_f u d / mu``."""
    re = _real("reynolds", reynolds)
    if re < 0.0:
        raise ValueError(f"reynolds must be >= 0, got {reynolds!r}")
    return 1.0 + 0.15 * re ** 0.687


def settling_terminal_speed(diameter_m: float, particle_density_kg_m3: float,
                            fluid_density_kg_m3: float, viscosity_pa_s: float,
                            gravity_m_s2: float) -> float:
    """Terminal settling speed [m/s] of a sphere in an unbounded fluid at rest.

    The buoyant weight balances the drag with the Schiller & Naumann correction
    (:func:`schiller_naumann_drag_factor`)::

        |rho_p - rho_f| V g = 3 pi mu d u (1 + 0.15 Re^0.687),   Re = rho_f u d / mu,

    solved for ``u`` by bisection between 0 and the Stokes speed
    ``|rho_p - rho_f| g d^2 / (18 mu)`` (the left side grows monotonically with ``u``).
    A light particle (``rho_p < rho_f``) rises at the same speed; walls slow a sphere
    further.

    Parameters
    ----------
    diameter_m : sphere diameter d [m], > 0.
    particle_density_kg_m3, fluid_density_kg_m3 : rho_p, rho_f [kg m^-3], > 0.
    viscosity_pa_s : dynamic viscosity mu [Pa s], > 0.
    gravity_m_s2 : magnitude g of the gravitational acceleration [m s^-2], >= 0.
    """
    d = _positive("diameter_m", diameter_m)
    rho_p = _positive("particle_density_kg_m3", particle_density_kg_m3)
    rho_f = _positive("fluid_density_kg_m3", fluid_density_kg_m3)
    mu = _positive("viscosity_pa_s", viscosity_pa_s)
    g = _real("gravity_m_s2", gravity_m_s2)
    if g < 0.0:
        raise ValueError(f"gravity_m_s2 must be >= 0 (a magnitude), got {gravity_m_s2!r}")
    stokes = abs(rho_p - rho_f) * g * d * d / (18.0 * mu)
    lo, hi = 0.0, stokes
    for _ in range(200):
        u = 0.5 * (lo + hi)
        if u * schiller_naumann_drag_factor(rho_f * u * d / mu) > stokes:
            hi = u
        else:
            lo = u
        if hi - lo <= 1e-15 * stokes:
            break
    return 0.5 * (lo + hi)


def peak_speed_estimate(
    F0_n: float,
    omega_rad_s: float,
    radius_m: float,
    particle_density_kg_m3: float,
    fluid_density_kg_m3: float,
    viscosity_pa_s: float,
) -> float:
    """Upper estimate of the peak speed [m/s] of a sphere driven from rest by ``F0 sin(omega t)``.

    Used as a pre-flight check (lattice Mach number, DEM impact speed) for a particle of charge q in
    a field ``E0 sin(omega t)`` (seed paper Eq. 22), ``F0 = |q| |E0|``.

    With the quasi-steady coefficients of :func:`oscillating_sphere_response` the start from rest
    adds to the steady velocity ``|U| sin(omega t - phi)`` a decaying transient
    ``|U| sin(phi) exp(-R t / M)``, so the speed never exceeds ``|U| (1 + sin phi)``.  For any force
    bounded by ``F0`` the speed also never exceeds the terminal Stokes speed ``F0 / (6 pi mu a)``
    (the drag ``R u >= 6 pi mu a u`` balances ``F0`` there), which is the bound at low frequency.
    The estimate is the smaller of the two.  The Basset memory is only represented through the
    frequency-domain R and M, so treat this as an estimate, not a rigorous bound.

    Parameters
    ----------
    Same as :func:`oscillating_sphere_response`.

    Returns
    -------
    float
        ``min(|U| (1 + sin phi), F0 / (6 pi mu a))`` [m/s].
    """
    resp = oscillating_sphere_response(
        F0_n, omega_rad_s, radius_m, particle_density_kg_m3, fluid_density_kg_m3, viscosity_pa_s
    )
    transient = resp.velocity_amplitude_m_s * (1.0 + math.sin(resp.phase_lag_rad))
    return min(transient, stokes_terminal_speed(F0_n, radius_m, viscosity_pa_s))


# ---------------------------------------------------------------------------------------------
# 2. Stokes drag on a simple cubic array of spheres
# ---------------------------------------------------------------------------------------------

#: Zick & Homsy (1982), J. Fluid Mech. 115:13, Table 2 (simple cubic array):
#: pairs (solid volume fraction phi, K = F / (6 pi mu a U_superficial)).
ZICK_HOMSY_1982_SIMPLE_CUBIC: tuple[tuple[float, float], ...] = (
    (0.027, 2.008),
    (0.064, 2.810),
    (0.125, 4.292),
    (0.216, 7.442),
    (0.343, 15.4),
    (0.45, 28.1),
    (0.5236, 42.1),
)


def zick_homsy_drag_factor(phi: float, *, interpolate: bool = False) -> float:
    """Drag factor K(phi) of a simple cubic array of spheres, Zick & Homsy (1982), Table 2.

    ``K = F / (6 pi mu a U)``, ``U`` the superficial (cell-averaged) velocity.  By default only the
    tabulated solid fractions are accepted (the table value is returned; a ``phi`` within 1e-9 of a
    table point counts as that point).  With ``interpolate=True`` any ``phi`` inside the table
    range is answered by linear interpolation of ``ln K`` in ``phi`` (K grows roughly
    exponentially there), which is an approximation of ours, not Zick & Homsy's.

    Parameters
    ----------
    phi : solid volume fraction [-].
    interpolate : allow values between the table points.

    Raises
    ------
    ValueError
        ``phi`` not a table point (without ``interpolate``) or outside [0.027, 0.5236].
    """
    p = _real("phi", phi)
    if not isinstance(interpolate, bool):
        raise TypeError(f"interpolate must be bool, got {type(interpolate).__name__}")
    table_phi = np.array([t[0] for t in ZICK_HOMSY_1982_SIMPLE_CUBIC])
    table_k = np.array([t[1] for t in ZICK_HOMSY_1982_SIMPLE_CUBIC])
    hit = np.flatnonzero(np.abs(table_phi - p) <= 1e-9)
    if hit.size:
        return float(table_k[hit[0]])
    if not interpolate:
        raise ValueError(
            f"phi must be one of the Zick & Homsy table points {tuple(table_phi.tolist())} "
            f"(or pass interpolate=True), got {phi!r}"
        )
    if not table_phi[0] <= p <= table_phi[-1]:
        raise ValueError(
            f"phi must lie in [{table_phi[0]}, {table_phi[-1]}] to interpolate the Zick & Homsy "
            f"table, got {phi!r}"
        )
    return float(np.exp(np.interp(p, table_phi, np.log(table_k))))


def hasimoto_drag_factor(phi: float, *, allow_outside_validity: bool = False) -> float:
    """Dilute-limit drag factor of a simple cubic array, Hasimoto (1959), J. Fluid Mech. 5:317.

    ``K = 1 / (1 - 1.7601 phi^(1/3) + phi - 1.5593 phi^2)`` (same K as
    :func:`zick_homsy_drag_factor`).  Against Zick & Homsy it is 0.6 % high at phi = 0.064 and
    5.6 % high at 0.125; it is not meant for phi > 0.2, which raises unless
    ``allow_outside_validity=True`` (phi must still be in (0, pi/6], the close-packed limit).
    """
    p = _real("phi", phi)
    limit = 0.2 if not allow_outside_validity else math.pi / 6.0
    if not 0.0 < p <= limit:
        raise ValueError(f"phi must lie in (0, {limit:.4g}] for Hasimoto's formula, got {phi!r}")
    return 1.0 / (1.0 - 1.7601 * p ** (1.0 / 3.0) + p - 1.5593 * p * p)


# ---------------------------------------------------------------------------------------------
# 3. Hertz impact (Johnson, Contact Mechanics, 1985, Sec. 11.4)
# ---------------------------------------------------------------------------------------------


def effective_mass(mass1_kg: float, mass2_kg: float = math.inf) -> float:
    """Reduced mass ``m* = m1 m2 / (m1 + m2)`` [kg]; ``mass2_kg = inf`` (a wall) gives ``m1``."""
    m1 = _positive("mass1_kg", mass1_kg)
    m2 = _positive("mass2_kg", mass2_kg, allow_inf=True)
    return m1 if math.isinf(m2) else m1 * m2 / (m1 + m2)


def effective_radius(radius1_m: float, radius2_m: float = math.inf) -> float:
    """Effective radius ``R* = R1 R2 / (R1 + R2)`` [m]; ``radius2_m = inf`` (flat wall) gives R1."""
    r1 = _positive("radius1_m", radius1_m)
    r2 = _positive("radius2_m", radius2_m, allow_inf=True)
    return r1 if math.isinf(r2) else r1 * r2 / (r1 + r2)


def effective_modulus(
    youngs1_pa: float, poisson1: float, youngs2_pa: float = math.inf, poisson2: float = 0.0
) -> float:
    """Contact modulus ``E*`` with ``1/E* = (1 - nu1^2)/E1 + (1 - nu2^2)/E2`` [Pa] (Johnson 1985).

    ``youngs2_pa = inf`` is a rigid body.  LIGGGHTS calls this ``Y*``.
    """
    e1 = _positive("youngs1_pa", youngs1_pa)
    e2 = _positive("youngs2_pa", youngs2_pa, allow_inf=True)
    n1 = _poisson("poisson1", poisson1)
    n2 = _poisson("poisson2", poisson2)
    compliance = (1.0 - n1 * n1) / e1 + (0.0 if math.isinf(e2) else (1.0 - n2 * n2) / e2)
    return 1.0 / compliance


@dataclass(frozen=True)
class HertzImpact:
    """Elastic (Hertz) impact at approach speed v (Johnson 1985, Sec. 11.4).

    Attributes
    ----------
    contact_time_s : t_c = 2.868 (m*^2 / (R* E*^2 v))^(1/5) = 2.943 delta_max / v [s].
    max_overlap_m : delta_max = (15 m* v^2 / (16 E* sqrt(R*)))^(2/5) [m].
    peak_force_n : F_max = 4/3 E* sqrt(R*) delta_max^(3/2) [N].
    """

    contact_time_s: float
    max_overlap_m: float
    peak_force_n: float


def hertz_impact(
    impact_speed_m_s: float,
    effective_mass_kg: float,
    effective_radius_m: float,
    effective_modulus_pa: float,
) -> HertzImpact:
    """Duration, maximum overlap and peak force of an elastic Hertz impact.

    Source: Johnson, *Contact Mechanics* (1985), Sec. 11.4: with ``F = 4/3 E* sqrt(R*) d^(3/2)``
    energy conservation ``1/2 m* v^2 = 8/15 E* sqrt(R*) d_max^(5/2)`` gives the maximum overlap,
    and the contact lasts ``t_c = 2.868 (m*^2 / (R* E*^2 v))^(1/5)``.  For a sphere on a wall use
    ``m* = m1``, ``R* = R1`` (see :func:`effective_mass`, :func:`effective_radius`).

    Parameters
    ----------
    impact_speed_m_s : normal approach speed v [m/s], > 0.
    effective_mass_kg, effective_radius_m, effective_modulus_pa : m*, R*, E* (> 0).
    """
    v = _positive("impact_speed_m_s", impact_speed_m_s)
    m = _positive("effective_mass_kg", effective_mass_kg)
    r = _positive("effective_radius_m", effective_radius_m)
    e = _positive("effective_modulus_pa", effective_modulus_pa)
    overlap = (15.0 * m * v * v / (16.0 * e * math.sqrt(r))) ** 0.4
    return HertzImpact(
        contact_time_s=2.868 * (m * m / (r * e * e * v)) ** 0.2,
        max_overlap_m=overlap,
        peak_force_n=4.0 / 3.0 * e * math.sqrt(r) * overlap**1.5,
    )


# ---------------------------------------------------------------------------------------------
# 4. DEM time step (seed paper Eq. 13) and its usual helpers
# ---------------------------------------------------------------------------------------------


def dem_time_step(mass_kg: ArrayLike, normal_stiffness_n_m: ArrayLike,
                  safety_factor: float = 0.1) -> float:
    """Explicit DEM time step ``dt = lambda sqrt(|m / k_n|_min)`` (seed paper Eq. 13) [s].

    Parameters
    ----------
    mass_kg : particle (or effective) masses [kg], scalar or array; broadcast with the stiffness.
    normal_stiffness_n_m : normal contact stiffnesses k_n [N/m], scalar or array.
    safety_factor : lambda, "typically ~ 0.1" (paper, after Eq. 13); in (0, 1].
    """
    lam = _positive("safety_factor", safety_factor)
    if lam > 1.0:
        raise ValueError(f"safety_factor must lie in (0, 1], got {safety_factor!r}")
    m = np.asarray(mass_kg, dtype=float)
    k = np.asarray(normal_stiffness_n_m, dtype=float)
    for name, arr in (("mass_kg", m), ("normal_stiffness_n_m", k)):
        if arr.size == 0 or not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
            raise ValueError(f"{name} must be non-empty, finite and > 0, got {arr!r}")
    return float(lam * np.sqrt(np.min(m / k)))


def hertz_normal_stiffness(
    effective_modulus_pa: float, effective_radius_m: float, overlap_m: float
) -> float:
    """Hertz normal stiffness at overlap d, ``k_n = 4/3 E* sqrt(R* d)`` [N/m].

    This is the secant stiffness ``F / d`` that LIGGGHTS' ``model hertz`` uses as ``kn``
    (/work/shared/reference/validation.md Sec. 3); the tangent stiffness ``dF/dd`` is 1.5 times it.
    """
    e = _positive("effective_modulus_pa", effective_modulus_pa)
    r = _positive("effective_radius_m", effective_radius_m)
    d = _positive("overlap_m", overlap_m)
    return 4.0 / 3.0 * e * math.sqrt(r * d)


def hertz_impact_stiffness(
    impact_speed_m_s: float,
    effective_mass_kg: float,
    effective_radius_m: float,
    effective_modulus_pa: float,
) -> float:
    """Hertz stiffness [N/m] at the maximum overlap of an impact at ``impact_speed_m_s``.

    The Hertz stiffness grows with overlap; its largest value during an impact, reached at the
    maximum overlap of :func:`hertz_impact`, is the one that limits Eq. 13.  Then
    ``sqrt(m*/k_n) = delta_max / (v sqrt(5/4))``, so ``t_c = 2.943 sqrt(5/4) sqrt(m*/k_n)``.
    """
    impact = hertz_impact(impact_speed_m_s, effective_mass_kg, effective_radius_m,
                          effective_modulus_pa)
    return hertz_normal_stiffness(effective_modulus_pa, effective_radius_m, impact.max_overlap_m)


def rayleigh_time_step(
    radius_m: float, density_kg_m3: float, youngs_modulus_pa: float, poisson_ratio: float
) -> float:
    """Rayleigh time step ``T_R = pi R sqrt(rho / G) / (0.1631 nu + 0.8766)`` [s].

    The time a Rayleigh surface wave takes to cross half the particle circumference (R the radius,
    G = E / (2 (1 + nu)) the shear modulus); ``0.1631 nu + 0.8766`` is the fit of the Rayleigh
    wave speed ratio ``c_R / c_S`` used in DEM (Li, Xu & Thornton 2005, Powder Technol.
    160:219-228; Thornton, *Granular Dynamics, Contact Mechanics and Particle System
    Simulations*, 2015, Sec. 2).  DEM codes commonly run at 10-40 % of it (the LIGGGHTS manual
    warns above 20 %).
    """
    r = _positive("radius_m", radius_m)
    rho = _positive("density_kg_m3", density_kg_m3)
    e = _positive("youngs_modulus_pa", youngs_modulus_pa)
    nu = _poisson("poisson_ratio", poisson_ratio)
    if nu < 0.0:
        raise ValueError(f"poisson_ratio must lie in [0, 0.5) for the Rayleigh fit, got {nu!r}")
    shear = e / (2.0 * (1.0 + nu))
    return math.pi * r * math.sqrt(rho / shear) / (0.1631 * nu + 0.8766)


# ---------------------------------------------------------------------------------------------
# 5. Point charges (textbook electrodynamics; validation.md Sec. 5)
# ---------------------------------------------------------------------------------------------


def coulomb_separation_speed(
    q: float,
    m: float,
    r0: float,
    r: float,
    k: float = COULOMB_CONSTANT_N_M2_C2,
    *,
    partner_fixed: bool = False,
) -> float:
    """Speed [m/s] of each of two equal charges released at rest at r0, when they are r apart.

    Energy conservation in vacuum: ``k q^2 (1/r0 - 1/r)`` of potential energy becomes the kinetic
    energy of both particles, ``2 * m v^2 / 2``, so ``v = sqrt(k q^2 (1/r0 - 1/r) / m)`` for each
    (relative speed 2v).  With ``partner_fixed=True`` one charge is held still and the other takes
    all of it: ``v = sqrt(2 k q^2 (1/r0 - 1/r) / m)``.

    Parameters
    ----------
    q : charge of each particle [C] (sign irrelevant, both equal); nonzero.
    m : mass of each particle [kg].
    r0 : initial centre distance [m]; r >= r0 the current one [m].
    k : Coulomb constant [N m^2 / C^2]; the seed paper uses 9.0e9.
    """
    charge = _real("q", q)
    if charge == 0.0:
        raise ValueError("q must be nonzero for like charges to separate, got 0")
    mass = _positive("m", m)
    start = _positive("r0", r0)
    now = _positive("r", r)
    kc = _positive("k", k)
    if now < start:
        raise ValueError(f"r must be >= r0 (like charges separate), got r={r!r} < r0={r0!r}")
    energy = kc * charge * charge * (1.0 / start - 1.0 / now)
    return math.sqrt((2.0 if partner_fixed else 1.0) * energy / mass)


def cyclotron_frequency(q: float, m: float, b_t: float) -> float:
    """Angular cyclotron frequency ``omega_c = |q| B / m`` [rad/s] in a uniform field B [T]."""
    return abs(_real("q", q)) * _positive("b_t", b_t) / _positive("m", m)


def larmor_radius(q: float, m: float, v_perp_m_s: float, b_t: float) -> float:
    """Larmor (gyration) radius ``r_L = m v_perp / (|q| B)`` [m]."""
    charge = abs(_real("q", q))
    if charge == 0.0:
        raise ValueError("q must be nonzero for a Larmor radius, got 0")
    v = _real("v_perp_m_s", v_perp_m_s)
    if v < 0.0:
        raise ValueError(f"v_perp_m_s must be >= 0, got {v_perp_m_s!r}")
    return _positive("m", m) * v / (charge * _positive("b_t", b_t))


def exb_drift_velocity(e_field_v_m: ArrayLike, b_field_t: ArrayLike) -> np.ndarray:
    """E x B drift velocity ``E x B / |B|^2`` [m/s], shape (3,), independent of q and m.

    The guiding-centre velocity of a charge in uniform, crossed E and B (any electrodynamics text,
    e.g. Jackson, *Classical Electrodynamics*, 3rd ed., Sec. 12.3); the part of E along B
    accelerates the charge instead and is not a drift.
    """
    e = np.asarray(e_field_v_m, dtype=float)
    b = np.asarray(b_field_t, dtype=float)
    for name, arr in (("e_field_v_m", e), ("b_field_t", b)):
        if arr.shape != (3,) or not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be a finite 3-vector, got {arr!r}")
    b2 = float(b @ b)
    if b2 == 0.0:
        raise ValueError("b_field_t must be nonzero for an E x B drift")
    return np.cross(e, b) / b2
