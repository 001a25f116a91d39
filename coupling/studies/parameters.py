"""Physical defaults for the particles, fluid and fracture walls of the seed paper's set-up.

Leonardi et al. (2016) state the charges, fields and frequencies (Sec. 3, Tables 1-2) but not
the particle size, densities, elastic constants or fluid properties.  This module is the one
documented place for the values a user of the hydraulic-fracturing field would choose; each
carries its source.  All values are SI.

The dataclasses are frozen; derive variants with ``.replace(field=value)``, which re-validates
and rejects unknown field names::

    d = PaperDefaults()
    fine = d.replace(particle=d.particle.replace(diameter_m=0.2e-3))
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from coupling.materials import Material, Replaceable, label, real_in_interval
from lbm import arguments

__all__ = [
    "QUARTZ",
    "SHALE",
    "SLICKWATER",
    "Fluid",
    "Material",
    "PaperDefaults",
    "ParticleSpec",
]


def _number(owner: str, name: str, value: object) -> float:
    return arguments.real(f"{owner}.{name}", value)


def _positive(owner: str, name: str, value: object) -> float:
    return arguments.real(f"{owner}.{name}", value, gt=0)


@dataclass(frozen=True)
class Fluid(Replaceable):
    """Newtonian suspending fluid.

    Attributes
    ----------
    name : label used in output.
    density_kg_m3 : mass density [kg/m^3], > 0.
    viscosity_pa_s : dynamic viscosity [Pa s], > 0.
    """

    name: str
    density_kg_m3: float
    viscosity_pa_s: float

    def __post_init__(self) -> None:
        o = type(self).__name__
        label(f"{o}.name", self.name)
        _positive(o, "density_kg_m3", self.density_kg_m3)
        _positive(o, "viscosity_pa_s", self.viscosity_pa_s)

    @property
    def kinematic_viscosity_m2_s(self) -> float:
        """``nu = mu / rho`` [m^2/s]."""
        return self.viscosity_pa_s / self.density_kg_m3


# --- Defaults ---------------------------------------------------------------------------------

#: Proppant sand grains (alpha-quartz).  Density 2650 kg/m^3 (quartz mineral density, e.g.
#: Mavko, Mukerji & Dvorkin, *The Rock Physics Handbook*, 2nd ed., 2009, Sec. 7.9 table).
#: Young's modulus: single grains and silica measure 70-95 GPa (fused silica 72 GPa with
#: Poisson 0.17; isotropic quartz aggregate from K = 37, G = 44 GPa gives 94.5 GPa with 0.08):
#: 70 GPa and 0.17 are taken, the values usual for silica sand in DEM.  Restitution 0.9: dry
#: glass/quartz spheres rebound with 0.9-0.97 (Foerster et al. 1994, Phys. Fluids 6:1108 measured
#: 0.97 for glass); lubrication in a liquid is resolved by the LBM, not by this number.  Friction
#: 0.5: quartz-on-quartz interparticle friction angle ~ 26 deg (Mitchell & Soga, *Fundamentals of
#: Soil Behavior*, 3rd ed., 2005, Ch. 11), tan 26 deg = 0.49.
QUARTZ = Material(name="quartz", density_kg_m3=2650.0, youngs_modulus_pa=70.0e9,
                  poisson_ratio=0.17, restitution=0.9, friction=0.5)

#: Fracture wall rock: gas shale after Sone & Zoback (2013), Geophysics 78(5):D381-D392: static
#: Young's modulus from ~10 GPa (clay + kerogen ~ 50 vol%) to ~70 GPa (clay + kerogen < 20 vol%)
#: across the Barnett, Haynesville, Eagle Ford and Fort St. John samples.  30 GPa is taken as a
#: representative mid-range value (clay + kerogen ~ 30-35 vol%, typical of Barnett/Haynesville);
#: the seed paper says only "an average value for shale" [56].  Poisson 0.25 (typical of those
#: shales, 0.2-0.3).  Bulk density 2550 kg/m^3 (gas shales 2.4-2.65 g/cm^3).  Restitution and
#: friction of a quartz-shale contact are taken as for quartz (LIGGGHTS wants per-pair values;
#: no measurement for this pair was found).
SHALE = Material(name="shale", density_kg_m3=2550.0, youngs_modulus_pa=30.0e9,
                 poisson_ratio=0.25, restitution=0.9, friction=0.5)

#: Slickwater fracture fluid: water with a little friction reducer (polyacrylamide at ~0.1 %),
#: viscosity 1-3 mPa s, density ~1000 kg/m^3; the water values are taken.
SLICKWATER = Fluid(name="slickwater", density_kg_m3=1000.0, viscosity_pa_s=1.0e-3)


@dataclass(frozen=True)
class ParticleSpec(Replaceable):
    """A spherical, charged particle.

    Attributes
    ----------
    diameter_m : sphere diameter [m], > 0.  Default 0.3 mm: 40/70-mesh frac sand spans
        0.212-0.420 mm (API RP 19C sieve sizes), 20/40 mesh 0.42-0.84 mm; 0.3 mm is mid 40/70.
    material : the particle's :class:`Material`.
    charge_c : electric charge [C], finite (may be zero or negative).  Default 1e-15 C, the
        charge of the seed paper's fracture runs (Tables 1-2).
    """

    diameter_m: float = 0.3e-3
    material: Material = QUARTZ
    charge_c: float = 1.0e-15

    def __post_init__(self) -> None:
        o = type(self).__name__
        _positive(o, "diameter_m", self.diameter_m)
        if not isinstance(self.material, Material):
            raise TypeError(f"{o}.material must be a Material, got {type(self.material).__name__}")
        _number(o, "charge_c", self.charge_c)

    @property
    def radius_m(self) -> float:
        """Radius [m]."""
        return 0.5 * self.diameter_m

    @property
    def volume_m3(self) -> float:
        """Volume ``pi d^3 / 6`` [m^3]."""
        return math.pi * self.diameter_m**3 / 6.0

    @property
    def mass_kg(self) -> float:
        """Mass [kg]."""
        return self.material.density_kg_m3 * self.volume_m3


@dataclass(frozen=True)
class PaperDefaults(Replaceable):
    """Everything the seed paper's fracture illustration needs that it does not state.

    Attributes
    ----------
    particle : the proppant particle (:class:`ParticleSpec`).
    fluid : the suspending fluid (:class:`Fluid`).
    wall : the fracture wall rock (:class:`Material`), used for the wall contact and for the
        geophone estimate (Eqs. 25-26).
    dem_youngs_modulus_pa : Young's modulus given to the DEM contacts [Pa].  Softening the
        contact stiffness by one to three orders of magnitude is customary in DEM (e.g. Lommen,
        Schott & Lodewijks 2014, Particuology 12:107: bulk behaviour is insensitive to E while
        overlaps stay small), because the Hertz contact time, and with it the DEM time step of
        Eq. 13, scales as E^(-2/5).  Default 1e9 Pa (70x softer than quartz): a 0.3 mm quartz
        pair meeting at 1 m/s (about the peak speed under 1e-5 N at 50 Hz, see
        :func:`lbm.analytic.peak_speed_estimate`) then overlaps by ~1.2 % of the radius and
        the contact lasts ~5 us (0.9 us with the real modulus).  It must not exceed the real
        moduli.
    field_amplitude_n_c : |E0| of the fracture runs, 1e10 N/C (Tables 1-2).
    frequencies_hz : the field frequencies of the fracture runs, (25, 50, 75) Hz (Tables 1-2).
    solid_volume_fractions : the two fracture packs, 10 % and 35 % (Sec. 4.1).
    """

    particle: ParticleSpec = field(default_factory=ParticleSpec)
    fluid: Fluid = SLICKWATER
    wall: Material = SHALE
    dem_youngs_modulus_pa: float = 1.0e9
    field_amplitude_n_c: float = 1.0e10
    frequencies_hz: tuple[float, ...] = (25.0, 50.0, 75.0)
    solid_volume_fractions: tuple[float, ...] = (0.10, 0.35)

    def __post_init__(self) -> None:
        o = type(self).__name__
        for name, cls in (("particle", ParticleSpec), ("fluid", Fluid), ("wall", Material)):
            value = getattr(self, name)
            if not isinstance(value, cls):
                raise TypeError(f"{o}.{name} must be a {cls.__name__}, got "
                                f"{type(value).__name__}")
        e = _positive(o, "dem_youngs_modulus_pa", self.dem_youngs_modulus_pa)
        limit = min(self.particle.material.youngs_modulus_pa, self.wall.youngs_modulus_pa)
        if e > limit:
            raise ValueError(f"{o}.dem_youngs_modulus_pa must be <= the real moduli "
                             f"({limit:g} Pa), got {self.dem_youngs_modulus_pa!r}")
        _positive(o, "field_amplitude_n_c", self.field_amplitude_n_c)
        for name in ("frequencies_hz", "solid_volume_fractions"):
            values = getattr(self, name)
            if not isinstance(values, tuple) or not values:
                raise TypeError(f"{o}.{name} must be a non-empty tuple, got {values!r}")
            for v in values:
                _positive(o, name, v)
        for v in self.solid_volume_fractions:
            real_in_interval(f"{o}.solid_volume_fractions", v, 0.0, math.pi / 6.0,
                             lo_open=True, hi_open=False)

    @property
    def force_amplitude_n(self) -> float:
        """Electric force amplitude ``|q| |E0|`` on one particle [N] (Eq. 22)."""
        return abs(self.particle.charge_c) * self.field_amplitude_n_c

    def dem_particle_material(self) -> Material:
        """The particle material with :attr:`dem_youngs_modulus_pa`."""
        return self.particle.material.softened(self.dem_youngs_modulus_pa)

    def dem_wall_material(self) -> Material:
        """The wall material with :attr:`dem_youngs_modulus_pa`."""
        return self.wall.softened(self.dem_youngs_modulus_pa)
