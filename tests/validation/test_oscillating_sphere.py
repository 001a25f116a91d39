"""Driven oscillating sphere (IMB, periodic box) against Landau & Lifshitz Sec. 24, problem 5.

Set-up and the finite-box treatment: :mod:`coupling.checks.oscillating`.  Physics held fixed:
``a/delta = 2``, ``rho_p/rho_f = 2.65`` (quartz in water), ``|X| = 0.05 a``, a periodic
cube of side ``6 a`` and ``omega L / (2 pi c_s) = 0.1`` (tau from that ratio).

Measured (Noble-Torczynski, NBB, 8^3 sub-cells, 6 cycles, last 3 fitted; shared 2-core
machine), error of the amplitude relative to the fluid's mean motion:

=====  ======  =====  ========  =====================
a/dx   tau     L      error     velocity lag / ref
=====  ======  =====  ========  =====================
2      0.545   12     +1.0 %    1.118 / 1.195 rad
3      0.568   18     -3.5 %    1.140 / 1.195 rad
4      0.591   24     -4.3 %    1.149 / 1.195 rad
=====  ======  =====  ========  =====================

At fixed tau = 1 instead the error is +45 % (a = 3) and +13 % (a = 4) (measured): there the driving
frequency came close to the box's lowest sound mode (the lattice fluid is compressible),
which is why the resolution study fixes the acoustic ratio.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from golden import measured_error

from coupling.checks.oscillating import OscillatingSphereCase, run_oscillating_sphere
from coupling.signals import fit_sinusoid_drift
from lbm.analytic import oscillating_sphere_response

_BASE = {"box_over_radius": 6.0, "cycles": 6.0, "fit_cycles": 3.0}

#: The product path (emlbdem validate oscillating: CoupledSimulation + LIGGGHTS, periodic
#: cube of side 6a, lattice.inner_fluid = measured; the physics of _BASE), measured:
#:
#: =====  ======  =====  ==========  =======================
#: a/dx   tau     L      error |X|   velocity lag / ref
#: =====  ======  =====  ==========  =======================
#: 2      0.545   12     +0.90 %     1.133 / 1.195 (-5.2 %)
#: 3      0.568   18     -3.53 %     1.151 / 1.195 (-3.7 %)
#: 4      0.591   24     -4.33 %     1.157 / 1.195 (-3.2 %)
#: 6      0.636   36     -3.81 %     1.163 / 1.195 (-2.7 %)
#: =====  ======  =====  ==========  =======================
#:
#: The amplitude error changes sign between a/dx 2 and 3 and levels off near -4 % (the
#: periodic images and the weak compressibility of the lattice fluid, see the side path's
#: notes), so each bound holds at its own resolution.  At a/dx = 2: |X| within 2 %
#: (measured +0.90 %), the lag's relative error within 2 points of its stored value
#: (measured -5.16 %; "oscillating.driver.a2.phase_error" in
#: tests/regression/validation_errors.json) on both sides (a bound of 7 % on its size let a
#: lag 10 % too long pass: +4.3 %), and the driver's |X| error within 0.5 points of the
#: side path's (+0.90 % against +0.97 %).  The runs are deterministic (same numbers on
#: every run).
DRIVER_AT_2 = {"amplitude": 0.02, "phase_margin": 0.02, "agreement": 0.005}
#: The side path's velocity lag minus the reference at a/dx = 2 (measured -0.0771 rad,
#: 1.1177 against 1.1948 rad; "oscillating.side.a2.lag_minus_reference_rad") lands within
#: 0.02 rad of its stored value, a quarter of the distance to the reference; a lag 10 %
#: too long moves it by +0.11 rad.
SIDE_LAG_MARGIN_RAD = 0.02


def _driver_phase_at_2() -> float:
    return measured_error("oscillating.driver.a2.phase_error")


def _side_lag_at_2() -> float:
    return measured_error("oscillating.side.a2.lag_minus_reference_rad")


def test_fit_recovers_sinusoid_with_drift():
    omega = 0.05
    t = np.arange(400.0)
    x = 0.3 * np.sin(omega * t - 2.0) + 0.1 + 1e-4 * t
    amp, psi, drift, resid = fit_sinusoid_drift(t, x, omega)
    # exact data of the model: only rounding error remains
    assert amp == pytest.approx(0.3, rel=1e-10)
    assert psi == pytest.approx(2.0, abs=1e-10)
    assert drift == pytest.approx(1e-4, rel=1e-8)
    assert resid < 1e-10


def test_case_derived_numbers_match_the_definitions():
    c = OscillatingSphereCase.at_acoustic_ratio(3.0, 0.1, **_BASE)
    assert c.box_nodes == 18
    assert c.acoustic_ratio == pytest.approx(0.1, rel=1e-12)
    assert c.delta == pytest.approx(1.5)
    assert math.sqrt(2.0 * c.nu / c.omega) == pytest.approx(c.delta, rel=1e-12)
    ref = oscillating_sphere_response(c.force_amplitude, c.omega, 3.0, 2.65, 1.0, c.nu)
    assert ref.displacement_amplitude_m == pytest.approx(0.05 * 3.0, rel=1e-12)


@pytest.mark.parametrize("field, value, match", [
    ("radius", 0.2, "radius"),
    ("tau", 0.5, "tau"),
    ("density_ratio", 0.5, "density_ratio"),
    ("amplitude_over_radius", 0.9, "amplitude_over_radius"),
    ("fit_cycles", 9.0, "fit_cycles"),
    ("weighting", "eps", "weighting"),
    ("operator", "bb", "operator"),
    ("solid_fraction", "exact", "solid_fraction"),
    ("interior", "ladd", "interior"),
    ("box_over_radius", 2.5, "box_over_radius"),
])
def test_bad_case_raises_before_running(field, value, match):
    with pytest.raises(ValueError, match=match):
        OscillatingSphereCase(**{field: value})


def test_bad_types_raise_type_error():
    with pytest.raises(TypeError, match="subcells"):
        OscillatingSphereCase(subcells=2.5)
    with pytest.raises(TypeError, match="case"):
        run_oscillating_sphere({"radius": 3.0})
    with pytest.raises(ValueError, match="acoustic_ratio"):
        OscillatingSphereCase.at_acoustic_ratio(3.0, 1.5)


def test_amplitude_at_moderate_resolution():
    """a/dx = 2 (L = 12 nodes, ~5 s): the fast check of the whole path."""
    res = run_oscillating_sphere(OscillatingSphereCase.at_acoustic_ratio(2.0, 0.1, **_BASE))
    # measured +1.0 % here and -3.5 %, -4.3 % at a/dx = 3, 4 (table above): the error
    # changes sign between 2 and 3, so 2 % at a/dx = 2 is a small margin over the
    # measured value, not a claim of convergence (that is the slow test's job)
    assert abs(res.rel_error) < 0.02
    # the velocity lag is below the reference, 1.118 rad measured vs 1.195 (stored value)
    assert res.phase_lag - res.phase_ref == pytest.approx(_side_lag_at_2(),
                                                          abs=SIDE_LAG_MARGIN_RAD)
    # the fit must describe the data: residual 2 % of the amplitude measured (start-up
    # transient and footprint noise); 5 % would mean the response is not sinusoidal
    assert res.fit_residual < 0.05
    # the particle stays far below the Mach limit of the solver
    assert res.max_mach < 0.1


def test_amplitude_within_5_percent_and_trend():
    """a/dx = 3 and 4 (L = 6a): within 5 % of Landau & Lifshitz; phase approaches the reference."""
    results = [run_oscillating_sphere(OscillatingSphereCase.at_acoustic_ratio(a, 0.1, **_BASE))
               for a in (3.0, 4.0)]
    for res in results:
        # the accuracy required of the coupling: within 5 % at an adequate resolution
        # (measured -3.5 %, -4.3 %)
        assert abs(res.rel_error) < 0.05
    # trend: the lag error shrinks with resolution (0.055 -> 0.046 rad measured)
    lag_err = [abs(r.phase_lag - r.phase_ref) for r in results]
    assert lag_err[1] < lag_err[0]


# ------------------------------------------------------------------ the product path


def test_driver_scene_is_the_lattice_case():
    """The SI scene of ``validate oscillating`` is the side path's lattice case: same tau,
    periodic cube, force amplitude and frequency (unit conversions only: rel 1e-12)."""
    from coupling.checks.oscillating import DRIVER_SI, driver_case, driver_scene
    from coupling.scene import scene_from_dict

    case = driver_case(3.0)
    scene = scene_from_dict(driver_scene(case))
    d = scene.derived
    assert d.tau == pytest.approx(case.tau, rel=1e-12)
    assert d.nodes == (case.box_nodes,) * 3 and scene.domain.periodic == (True,) * 3
    assert scene.lattice.inner_fluid == "measured" and not scene.coulomb.enabled
    dx, dt = scene.lattice.dx_m, d.lbm_dt_s
    e = scene.electric
    assert 2 * math.pi * e.frequency_hz * dt == pytest.approx(case.omega, rel=1e-12)
    force = DRIVER_SI["charge_c"] * e.amplitude_n_c[0] * dt**2 / (1000.0 * dx**4)
    assert force == pytest.approx(case.force_amplitude, rel=1e-12)
    assert scene.particles[0].diameter_m / dx == pytest.approx(2 * case.radius, rel=1e-12)


def test_driver_agrees_with_the_side_path(tmp_path):
    """a/dx = 2 through CoupledSimulation + LIGGGHTS and through the side path: both within
    their tolerances of Landau & Lifshitz, and of each other."""
    from coupling.checks.oscillating import driver_case, run_driver_case

    case = driver_case(2.0)
    drv = run_driver_case(case, tmp_path)
    side = run_oscillating_sphere(case)
    assert drv["status"] == "completed"
    # DRIVER_AT_2 (below): the driver's measured errors at a/dx = 2
    assert abs(drv["amplitude_error"]) < DRIVER_AT_2["amplitude"]
    assert drv["phase_error"] == pytest.approx(_driver_phase_at_2(),
                                               abs=DRIVER_AT_2["phase_margin"])
    # the side path's own bounds (test_amplitude_at_moderate_resolution)
    assert abs(side.rel_error) < 0.02
    assert side.phase_lag - side.phase_ref == pytest.approx(_side_lag_at_2(),
                                                            abs=SIDE_LAG_MARGIN_RAD)
    # the two implement the same model (IMB, interior momentum given back, force held
    # over the step at its midpoint value); what differs is the DEM integration of the
    # particle (LIGGGHTS' substeps against one explicit update per LBM step)
    assert abs(drv["amplitude_error"] - side.rel_error) < DRIVER_AT_2["agreement"]


def test_product_path_within_5_percent_at_a_dx_4(tmp_path):
    """The acceptance of ``validate oscillating``: amplitude and velocity lag within 5 %
    of Landau & Lifshitz at a/dx = 4 through the driver (measured -4.33 % and -3.2 %,
    the table above DRIVER_AT_2)."""
    from coupling.checks.oscillating import driver_acceptance, driver_case, run_driver_case

    row = run_driver_case(driver_case(4.0), tmp_path)
    accept = driver_acceptance([row])
    assert accept["passed"] is True, row


def test_validate_oscillating_cli_json(tmp_path, capsys):
    from coupling.cli import main

    assert main(["validate", "oscillating", "--json", "--radii", "2",
                 "--out", str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    (row,) = out["rows"]
    assert row["a_over_dx"] == 2.0 and row["status"] == "completed"
    assert abs(row["amplitude_error"]) < DRIVER_AT_2["amplitude"]
    assert row["phase_error"] == pytest.approx(_driver_phase_at_2(),
                                               abs=DRIVER_AT_2["phase_margin"])
    # no a/dx = 4 row: the acceptance cannot be judged, which is not a failure
    assert out["acceptance"]["passed"] is None
    with pytest.raises(SystemExit):
        main(["validate", "oscillating", "--radii", "0.2"])
