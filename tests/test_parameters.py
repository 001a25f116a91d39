"""Physical defaults: values, derived quantities, validation and replace()."""

from __future__ import annotations

import dataclasses
import math

import pytest
from golden import golden

from coupling.studies.parameters import (
    QUARTZ,
    SHALE,
    SLICKWATER,
    Fluid,
    Material,
    PaperDefaults,
    ParticleSpec,
)
from lbm import analytic as an


def test_defaults_are_in_the_documented_ranges():
    d = PaperDefaults()
    assert 0.2e-3 <= d.particle.diameter_m <= 0.5e-3  # 20/40-40/70 mesh sand
    assert d.particle.material is QUARTZ and QUARTZ.density_kg_m3 == 2650.0
    assert 70e9 <= QUARTZ.youngs_modulus_pa <= 95e9
    assert 10e9 <= SHALE.youngs_modulus_pa <= 70e9  # Sone & Zoback (2013) range
    assert 2400.0 <= SHALE.density_kg_m3 <= 2650.0
    assert d.fluid is SLICKWATER and SLICKWATER.viscosity_pa_s == 1e-3
    assert d.field_amplitude_n_c == 1e10 and d.particle.charge_c == 1e-15  # Tables 1-2
    assert d.frequencies_hz == (25.0, 50.0, 75.0)
    assert d.solid_volume_fractions == (0.10, 0.35)


def test_derived_quantities():
    p = ParticleSpec(diameter_m=2e-4)
    assert p.radius_m == 1e-4
    assert p.mass_kg == pytest.approx(2650.0 * 4 / 3 * math.pi * 1e-12, rel=1e-14)
    assert SLICKWATER.kinematic_viscosity_m2_s == pytest.approx(1e-6, rel=1e-14)
    assert QUARTZ.shear_modulus_pa == pytest.approx(70e9 / 2.34, rel=1e-14)
    assert QUARTZ.contact_modulus_pa == pytest.approx(70e9 / (1 - 0.17**2), rel=1e-14)
    assert PaperDefaults().force_amplitude_n == pytest.approx(1e-5, rel=1e-14)


def test_softened_dem_contact_matches_documented_overlap_and_contact_time():
    d = PaperDefaults()
    p, soft = d.particle, d.dem_particle_material()
    assert soft.youngs_modulus_pa == d.dem_youngs_modulus_pa
    assert soft.density_kg_m3 == QUARTZ.density_kg_m3 and "softened" in soft.name
    e_star = an.effective_modulus(soft.youngs_modulus_pa, soft.poisson_ratio,
                                  soft.youngs_modulus_pa, soft.poisson_ratio)
    imp = an.hertz_impact(1.0, p.mass_kg / 2, p.radius_m / 2, e_star)
    # The docstring quotes "~1.2 %" overlap and "~5 us"; the values the code computes are
    # stored in tests/regression/golden_values.json (closed form: rel 1e-12)
    assert imp.max_overlap_m / p.radius_m == pytest.approx(
        golden("parameters.softened_pair_impact.max_overlap_over_radius"), rel=1e-12)
    assert imp.contact_time_s == pytest.approx(
        golden("parameters.softened_pair_impact.contact_time_s"), rel=1e-12)
    assert d.dem_wall_material().youngs_modulus_pa == d.dem_youngs_modulus_pa


def test_frozen_and_replace():
    d = PaperDefaults()
    with pytest.raises(dataclasses.FrozenInstanceError):
        d.dem_youngs_modulus_pa = 1.0  # type: ignore[misc]
    fine = d.replace(particle=d.particle.replace(diameter_m=0.2e-3))
    assert fine.particle.diameter_m == 0.2e-3 and d.particle.diameter_m == 0.3e-3
    assert SHALE.replace(youngs_modulus_pa=10e9).youngs_modulus_pa == 10e9
    with pytest.raises(ValueError, match=r"unknown field\(s\) \['diameter'\].*allowed"):
        d.particle.replace(diameter=1.0)
    with pytest.raises(ValueError, match="Material.poisson_ratio"):
        SHALE.replace(poisson_ratio=0.5)


@pytest.mark.parametrize(
    ("factory", "error", "message"),
    [
        (lambda: QUARTZ.replace(density_kg_m3=0.0), ValueError, "density_kg_m3 must be > 0"),
        (lambda: QUARTZ.replace(youngs_modulus_pa=-1.0), ValueError, "youngs_modulus_pa"),
        (lambda: QUARTZ.replace(poisson_ratio=-1.0), ValueError, r"\(-1.0, 0.5\)"),
        (lambda: QUARTZ.replace(restitution=0.0), ValueError, "restitution"),
        (lambda: QUARTZ.replace(restitution=1.1), ValueError, "restitution"),
        (lambda: QUARTZ.replace(friction=-0.1), ValueError, "friction"),
        (lambda: QUARTZ.replace(friction="0.5"), TypeError, "friction"),
        (lambda: QUARTZ.replace(name=""), TypeError, "name"),
        (lambda: Fluid("w", 1000.0, float("inf")), ValueError, "viscosity_pa_s must be finite"),
        (lambda: Fluid("w", True, 1e-3), TypeError, "density_kg_m3"),
        (lambda: ParticleSpec(diameter_m=0.0), ValueError, "diameter_m"),
        (lambda: ParticleSpec(material=SLICKWATER), TypeError, "material"),
        (lambda: ParticleSpec(charge_c=float("nan")), ValueError, "charge_c"),
        (lambda: PaperDefaults(dem_youngs_modulus_pa=1e11), ValueError, "real moduli"),
        (lambda: PaperDefaults(fluid=QUARTZ), TypeError, "fluid"),
        (lambda: PaperDefaults(frequencies_hz=[50.0]), TypeError, "frequencies_hz"),
        (lambda: PaperDefaults(frequencies_hz=(50.0, -1.0)), ValueError, "frequencies_hz"),
        (lambda: PaperDefaults(solid_volume_fractions=(0.6,)), ValueError, "solid_volume"),
        (lambda: QUARTZ.softened(1e12), ValueError, "softened"),
    ],
)
def test_validation_names_the_field(factory, error, message):
    with pytest.raises(error, match=message):
        factory()


def test_material_accepts_negative_charge_and_auxetic_poisson():
    assert ParticleSpec(charge_c=-1e-15).charge_c == -1e-15
    foam = Material(name="foam", density_kg_m3=30.0, youngs_modulus_pa=1e6, poisson_ratio=-0.5,
                    restitution=0.5, friction=0.0)
    assert foam.poisson_ratio == -0.5
