"""Checks of the analytic references in :mod:`lbm.analytic` against limits, independent
re-derivations and small numerical integrations (plain NumPy RK4, no solver code)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lbm import analytic as an

# Paper-like particle: 0.3 mm quartz sphere in water, force q|E0| = 1e-15 C * 1e10 N/C.
A_M = 1.5e-4
RHO_P = 2650.0
RHO_F = 1000.0
MU = 1.0e-3
F0 = 1.0e-5


def rk4(rhs, y0: np.ndarray, t_end: float, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Classical RK4 with a fixed step; returns times (n+1,) and states (n+1, len(y0))."""
    h = t_end / n_steps
    ys = np.empty((n_steps + 1, len(y0)))
    ys[0] = y0
    y = np.array(y0, dtype=float)
    t = 0.0
    for i in range(n_steps):
        k1 = rhs(t, y)
        k2 = rhs(t + h / 2, y + h / 2 * k1)
        k3 = rhs(t + h / 2, y + h / 2 * k2)
        k4 = rhs(t + h, y + h * k3)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += h
        ys[i + 1] = y
    return np.linspace(0.0, t_end, n_steps + 1), ys


# ------------------------------------------------------------------ oscillating sphere


def test_oscillating_sphere_matches_landau_lifshitz_force_balance():
    """Re-derive the complex amplitude from the force law of Landau & Lifshitz, Sec. 24,
    problem 5."""
    omega = 2 * math.pi * 50.0
    r = an.oscillating_sphere_response(F0, omega, A_M, RHO_P, RHO_F, MU)
    delta = math.sqrt(2 * MU / (RHO_F * omega))
    m_p = RHO_P * 4 / 3 * math.pi * A_M**3
    # F_fluid = c1 u + c2 du/dt with du/dt = -i omega u (time factor exp(-i omega t)).
    c1 = 6 * math.pi * MU * A_M * (1 + A_M / delta)
    c2 = 3 * math.pi * A_M**2 * math.sqrt(2 * MU * RHO_F / omega) * (1 + 2 * A_M / (9 * delta))
    u = F0 / (c1 - 1j * omega * (m_p + c2))  # m_p du/dt = F0 - F_fluid
    # Two algebraically equal forms evaluated in floating point: 1e-12 is rounding only.
    assert r.velocity_amplitude_m_s == pytest.approx(abs(u), rel=1e-12)
    assert r.displacement_amplitude_m == pytest.approx(abs(u) / omega, rel=1e-12)
    assert r.phase_lag_rad == pytest.approx(np.angle(u), rel=1e-12)
    assert r.penetration_depth_m == pytest.approx(delta, rel=1e-15)


def test_oscillating_sphere_low_frequency_is_stokes():
    omega = 1e-6  # delta = sqrt(2 nu / omega) = 1.4 m, so a/delta ~ 1e-4
    r = an.oscillating_sphere_response(F0, omega, A_M, RHO_P, RHO_F, MU)
    stokes = F0 / (6 * math.pi * MU * A_M)
    # The leading corrections are a/delta ~ 1.1e-4 and (omega M / R)^2 ~ 1e-10: 3e-4 covers both.
    assert r.velocity_amplitude_m_s == pytest.approx(stokes, rel=3e-4)
    assert r.velocity_amplitude_m_s < stokes
    assert an.stokes_terminal_speed(F0, A_M, MU) == pytest.approx(stokes, rel=1e-15)


def test_oscillating_sphere_inviscid_limit_is_potential_flow_mass():
    omega = 2 * math.pi * 100.0
    mu = 1e-15  # R / (omega M) ~ 1e-7 and 3 pi a^2 rho delta / M ~ 1e-9 at this viscosity
    r = an.oscillating_sphere_response(F0, omega, A_M, RHO_P, RHO_F, mu)
    volume = 4 / 3 * math.pi * A_M**3
    m0 = RHO_P * volume + RHO_F * volume / 2
    # Residual viscous terms are ~1e-7 relative (see above): 1e-6 leaves rounding room only.
    assert r.displacement_amplitude_m == pytest.approx(F0 / (omega**2 * m0), rel=1e-6)
    assert r.phase_lag_rad == pytest.approx(math.pi / 2, abs=1e-6)


@pytest.mark.parametrize(
    ("kwargs", "error", "field"),
    [
        ({"radius_m": -1.0}, ValueError, "radius_m"),
        ({"omega_rad_s": 0.0}, ValueError, "omega_rad_s"),
        ({"viscosity_pa_s": float("nan")}, ValueError, "viscosity_pa_s"),
        ({"F0_n": "1"}, TypeError, "F0_n"),
        ({"fluid_density_kg_m3": True}, TypeError, "fluid_density_kg_m3"),
    ],
)
def test_oscillating_sphere_rejects_bad_input(kwargs, error, field):
    args = {
        "F0_n": F0, "omega_rad_s": 10.0, "radius_m": A_M, "particle_density_kg_m3": RHO_P,
        "fluid_density_kg_m3": RHO_F, "viscosity_pa_s": MU,
    }
    args.update(kwargs)
    with pytest.raises(error, match=field):
        an.oscillating_sphere_response(**args)


def _quasi_steady_peak(omega: float, mu: float, periods: int) -> tuple[float, float, float]:
    """Peak |u| of M du/dt = F0 sin(omega t) - R u from rest, R and M from the response.

    Returns (RK4 peak, estimate, decay factor exp(-2 pi R / (omega M)) over one period)."""
    r = an.oscillating_sphere_response(F0, omega, A_M, RHO_P, RHO_F, mu)
    R, M = r.resistance_kg_s, r.effective_mass_kg

    def rhs(t, y):
        return np.array([(F0 * math.sin(omega * t) - R * y[0]) / M])

    _, ys = rk4(rhs, np.array([0.0]), periods * 2 * math.pi / omega, 400 * periods)
    estimate = an.peak_speed_estimate(F0, omega, A_M, RHO_P, RHO_F, mu)
    return float(np.max(np.abs(ys[:, 0]))), estimate, math.exp(-2 * math.pi * R / (omega * M))


def test_peak_speed_estimate_bounds_start_up_from_rest():
    for omega, mu in ((2 * math.pi * 50.0, MU), (2 * math.pi * 50.0, 1e-5), (2 * math.pi, MU)):
        peak, estimate, _ = _quasi_steady_peak(omega, mu, periods=6)
        # RK4 at 400 steps per period is accurate to ~1e-9 relative: the bound must hold.
        assert peak <= estimate * (1 + 1e-8)
    # Slow decay (mu = 1e-7, R / (omega M) ~ 4e-3): the first peak comes within one period, when
    # the transient |U| sin(phi) exp(-R t / M) has lost at most a fraction (1 - decay) of itself,
    # so the estimate |U| (1 + sin phi) is tight to that fraction (~2.4 % here).
    peak, estimate, decay = _quasi_steady_peak(2 * math.pi * 50.0, 1e-7, periods=2)
    assert peak <= estimate * (1 + 1e-8)
    assert peak >= estimate * decay


def test_peak_speed_estimate_low_frequency_is_stokes_bound():
    stokes = an.stokes_terminal_speed(F0, A_M, MU)
    # At omega = 1e-6 rad/s the estimate is the Stokes speed up to a/delta ~ 1e-4 (see above).
    assert an.peak_speed_estimate(F0, 1e-6, A_M, RHO_P, RHO_F, MU) == pytest.approx(stokes,
                                                                                  rel=3e-4)
    for f in (1.0, 25.0, 50.0, 75.0, 1e4):
        assert an.peak_speed_estimate(F0, 2 * math.pi * f, A_M, RHO_P, RHO_F, MU) <= stokes


# ------------------------------------------------------------------ drag in a cubic array


def test_zick_homsy_table_points_and_errors():
    for phi, k in an.ZICK_HOMSY_1982_SIMPLE_CUBIC:
        assert an.zick_homsy_drag_factor(phi) == k
    with pytest.raises(ValueError, match="interpolate=True"):
        an.zick_homsy_drag_factor(0.1)
    with pytest.raises(ValueError, match="phi must lie"):
        an.zick_homsy_drag_factor(0.6, interpolate=True)
    with pytest.raises(TypeError, match="interpolate"):
        an.zick_homsy_drag_factor(0.125, interpolate=1)
    k = an.zick_homsy_drag_factor(0.1, interpolate=True)
    assert 2.810 < k < 4.292
    assert an.zick_homsy_drag_factor(0.125, interpolate=True) == 4.292


def test_hasimoto_against_zick_homsy_as_published():
    # Hasimoto is 0.6 % high at phi = 0.064 and 5.6 % high at 0.125 of Zick & Homsy.  The table
    # has 4 significant figures, so the published percentages are checked to +-0.1 %.
    err_064 = an.hasimoto_drag_factor(0.064) / an.zick_homsy_drag_factor(0.064) - 1
    err_125 = an.hasimoto_drag_factor(0.125) / an.zick_homsy_drag_factor(0.125) - 1
    assert err_064 == pytest.approx(0.006, abs=1e-3)
    assert err_125 == pytest.approx(0.056, abs=1e-3)
    with pytest.raises(ValueError, match="Hasimoto"):
        an.hasimoto_drag_factor(0.216)
    assert an.hasimoto_drag_factor(0.216, allow_outside_validity=True) > 7.442


# ------------------------------------------------------------------ Hertz impact


def test_effective_properties_and_wall_limits():
    assert an.effective_mass(2.0, 2.0) == 1.0
    assert an.effective_mass(2.0) == 2.0
    assert an.effective_radius(3.0, 6.0) == 2.0
    assert an.effective_radius(3.0, math.inf) == 3.0
    e = an.effective_modulus(70e9, 0.2, 70e9, 0.2)
    assert e == pytest.approx(70e9 / (2 * (1 - 0.04)), rel=1e-15)
    assert an.effective_modulus(70e9, 0.2) == pytest.approx(70e9 / 0.96, rel=1e-15)
    with pytest.raises(ValueError, match="poisson1"):
        an.effective_modulus(70e9, 0.5)


def test_hertz_impact_against_numerical_integration():
    m, r, e, v = 1.9e-8, 7.5e-5, 5e7, 0.5
    imp = an.hertz_impact(v, m, r, e)
    # Johnson's two forms of t_c: constants 2.868 and 2.943 are rounded to 4 figures (2e-4).
    assert imp.contact_time_s == pytest.approx(2.943 * imp.max_overlap_m / v, rel=2e-4)

    def rhs(t, y):
        d = max(y[0], 0.0)
        return np.array([y[1], -4 / 3 * e * math.sqrt(r) * d**1.5 / m])

    n = 20000
    t, ys = rk4(rhs, np.array([0.0, v]), 1.2 * imp.contact_time_s, n)
    leave = np.flatnonzero(ys[1:, 0] < 0.0)[0] + 1  # first sample after separation
    # Linear interpolation of the crossing; step = 6e-5 t_c, so 1e-4 is the timing resolution
    # plus the 4-figure constant 2.868.
    t_cross = t[leave - 1] - ys[leave - 1, 0] / (ys[leave, 0] - ys[leave - 1, 0]) * (t[1] - t[0])
    assert t_cross == pytest.approx(imp.contact_time_s, rel=3e-4)
    # Peak overlap and force: sampled maximum within (v dt)^2-level error, 1e-6 relative.
    assert ys[:, 0].max() == pytest.approx(imp.max_overlap_m, rel=1e-6)
    assert imp.peak_force_n == pytest.approx(4 / 3 * e * math.sqrt(r) * ys[:, 0].max()**1.5,
                                             rel=2e-6)
    # Elastic: leaves at the approach speed (RK4 energy error ~1e-12).
    assert ys[leave, 1] == pytest.approx(-v, rel=1e-6)


# ------------------------------------------------------------------ DEM time step


def test_dem_time_step_eq13_and_hertz_stiffness():
    assert an.dem_time_step(4.0, 100.0) == pytest.approx(0.1 * 0.2, rel=1e-15)
    assert an.dem_time_step([4.0, 1.0], [100.0, 100.0], safety_factor=0.2) == pytest.approx(0.02)
    with pytest.raises(ValueError, match="safety_factor"):
        an.dem_time_step(1.0, 1.0, safety_factor=1.5)
    with pytest.raises(ValueError, match="normal_stiffness_n_m"):
        an.dem_time_step(1.0, [1.0, -1.0])
    m, r, e = 1.9e-8, 7.5e-5, 5e7
    for v in (0.01, 0.5, 3.0):
        k = an.hertz_impact_stiffness(v, m, r, e)
        t_c = an.hertz_impact(v, m, r, e).contact_time_s
        # Exact identity t_c = 2.943 sqrt(5/4) sqrt(m*/k(delta_max)); 2.943 has 4 figures.
        assert t_c == pytest.approx(2.943 * math.sqrt(1.25) * math.sqrt(m / k), rel=2e-4)
    assert an.hertz_normal_stiffness(e, r, 1e-6) == pytest.approx(4 / 3 * e * math.sqrt(r * 1e-6))


def _rayleigh_root(nu: float) -> float:
    """Exact c_R / c_S from the Rayleigh equation, by bisection."""
    k = (1 - 2 * nu) / (2 * (1 - nu))

    def f(x):
        return (2 - x * x) ** 2 - 4 * math.sqrt(1 - x * x) * math.sqrt(1 - k * x * x)

    lo, hi = 0.5, 1.0 - 1e-12
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if f(lo) * f(mid) <= 0 else (mid, hi)
    return 0.5 * (lo + hi)


@pytest.mark.parametrize("nu", [0.0, 0.17, 0.25, 0.35, 0.49])
def test_rayleigh_time_step_against_exact_rayleigh_wave_speed(nu):
    r, rho, e = 1.5e-4, 2650.0, 70e9
    shear = e / (2 * (1 + nu))
    exact = math.pi * r * math.sqrt(rho / shear) / _rayleigh_root(nu)
    # The linear fit 0.1631 nu + 0.8766 is within 0.3 % of the exact root on [0, 0.5).
    assert an.rayleigh_time_step(r, rho, e, nu) == pytest.approx(exact, rel=4e-3)


# ------------------------------------------------------------------ point charges


@pytest.mark.parametrize("partner_fixed", [False, True])
def test_coulomb_separation_speed_against_integration(partner_fixed):
    q, m, r0, k = 1e-12, 3.7e-8, 1e-3, 9.0e9

    def rhs(t, y):  # y = (x1, x2, v1, v2) on a line, x2 > x1
        f = k * q * q / (y[1] - y[0]) ** 2
        a2 = f / m
        return np.array([0.0 if partner_fixed else y[2], y[3],
                         0.0 if partner_fixed else -a2, a2])

    t_scale = math.sqrt(m * r0**3 / (k * q * q))
    _, ys = rk4(rhs, np.array([0.0, r0, 0.0, 0.0]), 5 * t_scale, 5000)
    r_end = ys[-1, 1] - ys[-1, 0]
    v = an.coulomb_separation_speed(q, m, r0, r_end, k, partner_fixed=partner_fixed)
    # RK4 energy error at 1000 steps per time scale is < 1e-9; 1e-7 leaves margin.
    assert ys[-1, 3] == pytest.approx(v, rel=1e-7)
    with pytest.raises(ValueError, match="r must be >= r0"):
        an.coulomb_separation_speed(q, m, r0, r0 / 2)


def test_cyclotron_larmor_and_exb_drift_against_integration():
    q, m = 1e-15, 3.7e-8
    b = np.array([0.0, 0.0, 2.0e3])
    e = np.array([5.0e4, 0.0, 0.0])
    v_perp = 1.0e-2

    def rhs(t, y, field=None):
        force = np.cross(y[3:], b) if field is None else field + np.cross(y[3:], b)
        return np.concatenate([y[3:], q / m * force])

    omega = an.cyclotron_frequency(q, m, float(b[2]))
    period = 2 * math.pi / omega
    n = 4000
    _, ys = rk4(rhs, np.array([0, 0, 0, v_perp, 0, 0]), period, n)
    # Pure gyration: back to the start after one period, orbit diameter 2 r_L.
    r_l = an.larmor_radius(q, m, v_perp, float(b[2]))
    # RK4 at 4000 steps per orbit: position error ~ (omega h)^4 ~ 1e-12 of r_L; 1e-8 margin.
    assert np.allclose(ys[-1, :3], 0.0, atol=1e-8 * r_l)
    assert np.ptp(ys[:, 1]) == pytest.approx(2 * r_l, rel=1e-6)  # 1e-6: sampling of the extreme
    # Crossed E: the mean velocity over whole periods is the E x B drift.
    _, ys = rk4(lambda t, y: rhs(t, y, e), np.array([0, 0, 0, 0, 0, 0]), 3 * period, 3 * n)
    mean_v = (ys[-1, :3] - ys[0, :3]) / (3 * period)
    drift = an.exb_drift_velocity(e, b)
    assert drift == pytest.approx(np.cross(e, b) / (b @ b))
    assert mean_v == pytest.approx(drift, rel=1e-8, abs=1e-9 * np.linalg.norm(drift))
    with pytest.raises(ValueError, match="b_field_t"):
        an.exb_drift_velocity(e, np.zeros(3))
