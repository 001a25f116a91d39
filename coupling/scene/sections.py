"""The scene schema: one frozen dataclass per TOML section (see :mod:`coupling.scene`).

Each section checks its own fields when it is built (every problem collected into one
:class:`~coupling.scene.errors.SceneError`, key paths relative to the section);
:class:`Derived` holds the numbers that follow from a whole scene.  The checks across
sections are those of :class:`coupling.scene.validation.Scene`.  The ``[domain]``
section's classes are in :mod:`coupling.scene.domains`, the field and pair-force sections'
in :mod:`coupling.scene.fields` (all importable from here too).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from coupling.materials import CONTACT_FIELDS
from coupling.scene.domains import (
    DOMAINS,
    OMIT_DEFAULT,
    BoxDomain,
    FractureDomain,
    Vector,
    domain_from_geometry,
    geometry_from_domain,
)
from coupling.scene.errors import _floatify, _Problems, _show
from coupling.scene.fields import (
    COULOMB_K_N_M2_C2,
    BiotSavart,
    Coulomb,
    ElectricField,
    MagneticField,
)

__all__ = [
    "COULOMB_K_N_M2_C2",
    "DOMAINS",
    "IMB_WEIGHTINGS",
    "INNER_FLUID_MODELS",
    "LIGGGHTS_MIN_RESTITUTION",
    "LIGGGHTS_MIN_YOUNGS_MODULUS_PA",
    "MATERIAL_KEYS",
    "OMIT_DEFAULT",
    "PRECISIONS",
    "RAYLEIGH_FRACTION_LIMIT",
    "SOLID_OPERATORS",
    "BiotSavart",
    "BodyForce",
    "BoxDomain",
    "Coulomb",
    "Dem",
    "Derived",
    "ElectricField",
    "Fluid",
    "FractureDomain",
    "Gravity",
    "Lattice",
    "MagneticField",
    "Output",
    "Packing",
    "Particle",
    "Run",
    "StopWhen",
    "Vector",
    "domain_from_geometry",
    "geometry_from_domain",
    "material_problems",
    "section_fields",
]



def section_fields(section: Any) -> list[dataclasses.Field[Any]]:
    """The fields of a section dataclass (or instance) that its constructor takes, in the
    constructor's order: positional ones first, then keyword-only ones.  This is the order
    of the section's keys in messages and in :meth:`~coupling.scene.validation.Scene.to_dict`.
    """
    return list(_init_fields(section if isinstance(section, type) else type(section)))


@functools.cache
def _init_fields(cls: type) -> tuple[dataclasses.Field[Any], ...]:
    init = [f for f in dataclasses.fields(cls) if f.init]
    return tuple([f for f in init if not f.kw_only] + [f for f in init if f.kw_only])


@dataclass(frozen=True)
class Fluid:
    """The suspending Newtonian fluid, or ``enabled = false`` for a DEM-only scene."""

    enabled: bool = True
    """False: no fluid and no lattice (then density and viscosity must be absent)."""
    density_kg_m3: float | None = None
    """Fluid density rho_f [kg m^-3]; required when enabled."""
    viscosity_pa_s: float | None = None
    """Dynamic viscosity mu [Pa s]; required when enabled."""

    def __post_init__(self) -> None:
        p = _Problems()
        if p.boolean("enabled", self.enabled):
            for name in ("density_kg_m3", "viscosity_pa_s"):
                value = getattr(self, name)
                if self.enabled:
                    if value is None:
                        p.add(name, "missing (required when enabled = true)")
                    else:
                        p.number(name, value, gt=0.0)
                elif value is not None:
                    p.add(name, "not allowed when enabled = false (a DEM-only scene has "
                          "no fluid); remove it")
        p.raise_if_any()
        _floatify(self, ("density_kg_m3", "viscosity_pa_s"))

    @property
    def kinematic_viscosity_m2_s(self) -> float | None:
        """nu = mu / rho_f [m^2 s^-1], or None without a fluid."""
        if not self.enabled or self.density_kg_m3 is None or self.viscosity_pa_s is None:
            return None
        return self.viscosity_pa_s / self.density_kg_m3


#: Allowed ``lattice.precision`` values.
PRECISIONS = ("float64", "float32")
#: Allowed ``lattice.imb_weighting`` values: B = eps (Eq. 15) or Noble-Torczynski (Eq. 16).
IMB_WEIGHTINGS = ("eps", "noble_torczynski")
#: Allowed ``lattice.solid_operator`` values: NBB (Eq. 17), SP (Eq. 18), HBB (Eq. 19).
SOLID_OPERATORS = ("nbb", "sp", "hbb")
#: Allowed ``lattice.inner_fluid`` values: give the change of the momentum of the fluid
#: inside each particle back to it (``"measured"``), or not (``"none"``).
INNER_FLUID_MODELS = ("measured", "none")


@dataclass(frozen=True)
class Lattice:
    """The D3Q15 lattice and its coupling options.

    Give exactly one of ``tau`` and ``dt_s``; the other follows from Eq. 8,
    ``nu = (tau - 1/2) dx^2 / (3 dt)``, with nu the fluid's kinematic viscosity
    (:attr:`Scene.derived` holds both).
    """

    dx_m: float
    """Lattice spacing dx [m]."""
    tau: float | None = None
    """BGK relaxation time in lattice units; must be > 1/2 (Eq. 8)."""
    dt_s: float | None = None
    """LBM time step dt [s]."""
    precision: str = "float64"
    """Floating-point type of the populations: ``"float64"`` or ``"float32"``."""
    imb_weighting: str = "noble_torczynski"
    """IMB weighting B(eps): ``"eps"`` (Eq. 15) or ``"noble_torczynski"`` (Eq. 16)."""
    solid_operator: str = "nbb"
    """IMB solid collision operator: ``"nbb"`` (Eq. 17), ``"sp"`` (Eq. 18) or ``"hbb"``
    (Eq. 19, for stationary obstacles)."""
    subcell_resolution: int = 4
    """Sub-cells per node edge used to compute solid fractions eps (n^3 samples per node)."""
    mach_limit: float = 0.1
    """Largest allowed lattice Mach number |u| / c_s (c_s = 1/sqrt(3)), checked up front
    against the estimated particle speed and during the run."""
    remap_tolerance: float = 0.0
    """IMB footprint lag, in lattice spacings: a particle's solid fractions are recomputed
    only once its centre has moved more than this since its last mapping (its velocity and
    rotation are used every step).  0 (default): every particle re-mapped every step.
    Measured for an a/dx = 3 sphere (``lbm.imb.SUGGESTED_REMAP_TOLERANCE``): at 0.05 dx the
    mean drag changes by 1.3e-5 of itself and the step-to-step force by 0.09 % rms."""
    inner_fluid: str = field(default="measured", metadata=OMIT_DEFAULT)
    """The fluid inside each particle: ``"measured"`` (default) returns the change of its
    momentum and angular momentum to the particle every step (the IMB force charges the
    particle for accelerating it; :class:`coupling.driver.CoupledSimulation`), ``"none"``
    leaves the particle carrying it (an extra inertia of up to ``rho_f V``)."""

    def __post_init__(self) -> None:
        p = _Problems()
        p.number("dx_m", self.dx_m, gt=0.0)
        p.exactly_one("tau", self.tau, "dt_s", self.dt_s, " (the other follows from Eq. 8)")
        if self.tau is not None and p.number("tau", self.tau) and self.tau <= 0.5:
            p.add("tau", f"must be > 1/2 (Eq. 8: the viscosity (tau - 1/2)/3 must be "
                  f"positive), got {self.tau!r}")
        p.number("dt_s", self.dt_s, gt=0.0, optional=True)
        p.string("precision", self.precision, choices=PRECISIONS)
        p.string("imb_weighting", self.imb_weighting, choices=IMB_WEIGHTINGS)
        p.string("solid_operator", self.solid_operator, choices=SOLID_OPERATORS)
        p.integer("subcell_resolution", self.subcell_resolution, ge=1)
        p.number("mach_limit", self.mach_limit, gt=0.0, le=1.0)
        p.number("remap_tolerance", self.remap_tolerance, ge=0.0, le=0.5)
        p.string("inner_fluid", self.inner_fluid, choices=INNER_FLUID_MODELS)
        p.raise_if_any()
        _floatify(self, ("dx_m", "tau", "dt_s", "mach_limit", "remap_tolerance"))


#: Smallest Young's modulus LIGGGHTS 3.8 accepts in SI units without ``soft_particles``
#: (global_properties.cpp: "youngsModulus >= 5e6 required for SI units").  Its ceiling of
#: 1e9 Pa is lifted by ``hard_particles yes``, which the bundled decks set, so real moduli
#: run (quartz ~7e10 Pa; the DEM step is then held to the Rayleigh time of that modulus).
#: It also ends the process for a negative Poisson's ratio ("0 <= poissonsRatio <= 0.5
#: required"), so a scene material needs ``0 <= poisson_ratio < 1/2``.
LIGGGHTS_MIN_YOUNGS_MODULUS_PA = 5.0e6
#: Restitution LIGGGHTS 3.8 needs above (global_properties.cpp: "0.05 <
#: coefficientRestitution <= 1 required").
LIGGGHTS_MIN_RESTITUTION = 0.05


#: Keys of a ``[materials.NAME]`` table, all required: the contact properties of a
#: :class:`coupling.materials.Material`.  Its optional ``name`` and ``density_kg_m3`` are no
#: part of a scene: a scene material is named by its key and each particle has its density.
MATERIAL_KEYS = CONTACT_FIELDS


def material_problems(values: Mapping[str, Any]) -> list[tuple[str, str]]:
    """Problems of a scene material's contact properties (:data:`MATERIAL_KEYS` -> value).

    The ranges of :class:`coupling.materials.Material` in the words of the other scene
    checks, and what LIGGGHTS 3.8 needs on top: ``E >=``
    :data:`LIGGGHTS_MIN_YOUNGS_MODULUS_PA`, ``0 <= nu`` and ``e >``
    :data:`LIGGGHTS_MIN_RESTITUTION`.  Key paths are relative to the material's table,
    e.g. ``("poisson_ratio", "must be < 0.5, got 0.5")``.
    """
    p = _Problems()
    e, nu = values["youngs_modulus_pa"], values["poisson_ratio"]
    if p.number("youngs_modulus_pa", e, gt=0.0) and e < LIGGGHTS_MIN_YOUNGS_MODULUS_PA:
        p.add("youngs_modulus_pa", f"must be >= {LIGGGHTS_MIN_YOUNGS_MODULUS_PA:g} Pa "
              "(LIGGGHTS 3.8 refuses softer materials in SI units and ends the process), "
              f"got {e:g}")
    if p.number("poisson_ratio", nu, lt=0.5) and nu < 0.0:
        p.add("poisson_ratio", "must be >= 0 (LIGGGHTS 3.8 refuses negative Poisson "
              f"ratios and ends the process), got {nu:g}")
    e_n = values["restitution"]
    if (p.number("restitution", e_n, gt=0.0, le=1.0)
            and e_n <= LIGGGHTS_MIN_RESTITUTION):
        p.add("restitution", f"must be > {LIGGGHTS_MIN_RESTITUTION:g} (LIGGGHTS 3.8 refuses "
              f"smaller restitution coefficients and ends the process), got {e_n:g}")
    p.number("friction", values["friction"], ge=0.0)
    return p.items


@dataclass(frozen=True)
class Particle:
    """One spherical particle given explicitly."""

    position_m: Vector
    """Centre ``[x, y, z]`` [m], inside the domain by at least the radius (x, y of a
    fracture in ``[0, L)``)."""
    diameter_m: float
    """Diameter [m]."""
    density_kg_m3: float
    """Density [kg m^-3]."""
    material: str
    """Name of its ``[materials.NAME]`` entry."""
    charge_c: float = 0.0
    """Electric charge q [C] (Eq. 22)."""
    velocity_m_s: Vector = (0.0, 0.0, 0.0)
    """Initial velocity [m s^-1]."""
    angular_velocity_rad_s: Vector = field(default=(0.0, 0.0, 0.0), metadata=OMIT_DEFAULT)
    """Initial angular velocity [rad s^-1]."""

    @property
    def surface_speed_m_s(self) -> float:
        """Largest initial speed of a point of the sphere, ``|v| + |omega| d / 2`` [m/s]."""
        return (math.hypot(*self.velocity_m_s)
                + 0.5 * self.diameter_m * math.hypot(*self.angular_velocity_rad_s))

    def __post_init__(self) -> None:
        if _plain_particle(self):
            return
        p = _Problems()
        if p.vector("position_m", self.position_m):
            _floatify(self, (), ("position_m",))
        p.number("diameter_m", self.diameter_m, gt=0.0)
        p.number("density_kg_m3", self.density_kg_m3, gt=0.0)
        p.string("material", self.material)
        p.number("charge_c", self.charge_c)
        if p.vector("velocity_m_s", self.velocity_m_s):
            _floatify(self, (), ("velocity_m_s",))
        if p.vector("angular_velocity_rad_s", self.angular_velocity_rad_s):
            _floatify(self, (), ("angular_velocity_rad_s",))
        p.raise_if_any()
        _floatify(self, ("diameter_m", "density_kg_m3", "charge_c"))


def _plain_particle(pt: Particle) -> bool:
    """Whether a particle's fields are already what its checks make of them (float tuples,
    finite floats, positive diameter and density, a non-empty material name): the
    checks' fast path, for scenes of many particles.  A sum of finite floats that
    overflows only sends the particle down the full checks."""
    pos, vel = pt.position_m, pt.velocity_m_s
    if type(pos) is not tuple or type(vel) is not tuple or len(pos) != 3 or len(vel) != 3:
        return False
    values = (*pos, *vel, pt.diameter_m, pt.density_kg_m3, pt.charge_c)
    return (set(map(type, values)) == _FLOAT_TYPE and math.isfinite(sum(values))
            and pt.diameter_m > 0.0 and pt.density_kg_m3 > 0.0
            and type(pt.material) is str and pt.material.strip() != "")


_FLOAT_TYPE = {float}


@dataclass(frozen=True)
class Packing:
    """Particles packed into a fracture slot by :mod:`coupling.fracture`, or read from a file.

    Only with ``[domain] kind = "fracture"``.  Give either ``solid_fraction`` +
    ``diameter_m`` (+ ``seed``) to pack (the driver packs on the fly with
    :func:`coupling.fracture.pack_fracture` and caches the state as ``packed_state.npz`` in
    its output folder), or ``state_path`` (a state written by
    :meth:`coupling.fracture.PackedState.save` for the same walls; relative paths are taken
    from the scene file's folder by the driver) and neither of the other two.
    """

    density_kg_m3: float
    """Particle density [kg m^-3]."""
    material: str
    """Name of the particles' ``[materials.NAME]`` entry."""
    charge_c: float = 0.0
    """Charge of every particle [C]."""
    solid_fraction: float | None = None
    """Target solid volume fraction of the fluid space, 0 < phi <= 0.55 (the limit of the
    packer, :func:`coupling.fracture.pack_fracture`)."""
    diameter_m: float | None = None
    """Particle diameter [m] (monodisperse)."""
    seed: int = 0
    """Seed of the random packing."""
    state_path: str | None = None
    """Path of a packed state (positions and diameters) to load instead of packing."""

    def __post_init__(self) -> None:
        p = _Problems()
        p.number("density_kg_m3", self.density_kg_m3, gt=0.0)
        p.string("material", self.material)
        p.number("charge_c", self.charge_c)
        p.integer("seed", self.seed, ge=0)
        if self.state_path is not None:
            p.string("state_path", self.state_path)
            for name in ("solid_fraction", "diameter_m"):
                if getattr(self, name) is not None:
                    p.add(name, "not allowed with state_path (the packed state holds the "
                          "particles); give one or the other")
        else:
            for name in ("solid_fraction", "diameter_m"):
                if getattr(self, name) is None:
                    p.add(name, "missing (required unless state_path is given)")
            p.number("solid_fraction", self.solid_fraction, gt=0.0, le=0.55, optional=True)
            p.number("diameter_m", self.diameter_m, gt=0.0, optional=True)
        p.raise_if_any()
        _floatify(self, ("density_kg_m3", "charge_c", "solid_fraction", "diameter_m"))


#: Default ``dem.rayleigh_fraction_limit``, from where DEM contacts go wrong (``emlbdem
#: study stability``, ``coupling/studies/dem_step.py``, ci map of 2026-12-20): head-on
#: wall and pair impacts at 1 mm/s to 1 m/s, E = 1e7 and 7e10 Pa, all keep the
#: restitution within 1 % of its value up to DEM steps of 0.45 Rayleigh times (worst
#: -0.76 %), not at 0.5 (-1.8 %, 5.7 steps per contact), and gain energy from 1.5 on.
#: 0.3 is that measured 0.45 with a margin of 1.5 for the contacts the head-on map does
#: not cover (oblique, several at once, polydisperse); worst restitution error 0.24 % there.
RAYLEIGH_FRACTION_LIMIT = 0.3


@dataclass(frozen=True)
class Dem:
    """DEM time stepping (LIGGGHTS velocity Verlet) and EM force update interval.

    With a fluid give exactly one of ``substeps`` and ``dt_s`` (then ``dt_s`` must divide
    the LBM step a whole number of times); without a fluid give ``dt_s``.
    """

    substeps: int | None = None
    """DEM steps per LBM step, N >= 1."""
    dt_s: float | None = None
    """DEM time step [s]."""
    em_interval: int | None = None
    """DEM steps between re-evaluations of the electromagnetic forces, k >= 1 (default N,
    once per coupled step); with a fluid, k must divide N or be a multiple of it."""
    rayleigh_fraction_limit: float = RAYLEIGH_FRACTION_LIMIT
    """Largest allowed DEM time step as a fraction of the smallest particle Rayleigh time
    (:func:`lbm.analytic.rayleigh_time_step`); default :data:`RAYLEIGH_FRACTION_LIMIT`."""

    def __post_init__(self) -> None:
        p = _Problems()
        p.integer("substeps", self.substeps, ge=1, optional=True)
        p.number("dt_s", self.dt_s, gt=0.0, optional=True)
        p.integer("em_interval", self.em_interval, ge=1, optional=True)
        p.number("rayleigh_fraction_limit", self.rayleigh_fraction_limit, gt=0.0, le=1.0)
        if self.substeps is not None and self.dt_s is not None:
            p.add("substeps", "give one of substeps and dt_s, not both")
        p.raise_if_any()
        _floatify(self, ("dt_s", "rayleigh_fraction_limit"))


@dataclass(frozen=True)
class BodyForce:
    """Uniform body force on the fluid, G in Eq. 14 (drives flow, e.g. through a fracture)."""

    acceleration_m_s2: Vector = (0.0, 0.0, 0.0)
    """Acceleration G [m s^-2]."""

    def __post_init__(self) -> None:
        p = _Problems()
        if p.vector("acceleration_m_s2", self.acceleration_m_s2):
            _floatify(self, (), ("acceleration_m_s2",))
        p.raise_if_any()


@dataclass(frozen=True)
class Gravity:
    """Gravity on the particles ``[gravity]`` (none without the section).

    With a fluid each particle feels its buoyant weight ``(rho_p - rho_f) V g`` as an
    external force; the fluid itself feels no net body force from gravity: in a closed
    box gravity is balanced by a hydrostatic pressure gradient, which is not simulated
    (the lattice pressure is the dynamic pressure only, and ``rho_f V g`` of that
    gradient is the buoyancy already in the particle's force).  Without a fluid
    (DEM-only) the particles feel their full weight ``m g`` (LIGGGHTS ``fix gravity``).
    A ``[body_force]`` that drives the fluid acts as well, independently.
    """

    acceleration_m_s2: Vector
    """Gravitational acceleration g [m s^-2], e.g. ``[0, 0, -9.81]``; not zero."""

    def __post_init__(self) -> None:
        p = _Problems()
        if p.vector("acceleration_m_s2", self.acceleration_m_s2):
            _floatify(self, (), ("acceleration_m_s2",))
            if not any(self.acceleration_m_s2):
                p.add("acceleration_m_s2", "is zero; remove the [gravity] section for no "
                      f"gravity, got {list(self.acceleration_m_s2)!r}")
        p.raise_if_any()


@dataclass(frozen=True)
class StopWhen:
    """Conditions that end a run early ``[run.stop_when]``: it stops after the first
    coupled step at which any given condition holds (checked from ``after_s`` on), with
    the status ``"condition met: <which> at step N"``
    (:data:`coupling.run_summary.CONDITION_MET`), which is no failure.  Give at least one
    of ``gap_below_m`` (with ``wall``) and ``speed_below_m_s``.
    """

    wall: str | None = None
    """The wall ``gap_below_m`` measures to, one of the domain's wall names (a box:
    ``xlo, xhi, ylo, yhi, zlo, zhi`` on the axes with walls; a fracture: ``lower,
    upper``)."""
    gap_below_m: float | None = None
    """Stop once the gap between some particle's surface and ``wall`` is below this [m]
    (a plane wall: the centre's distance less the radius; a fracture wall: the distance
    to its triangles less the radius)."""
    speed_below_m_s: float | None = None
    """Stop once every particle is slower than this [m/s] (a packing at rest)."""
    after_s: float = 0.0
    """Simulated time [s] from which the conditions are checked (a particle released
    from rest is slower than any threshold at t = 0)."""

    def __post_init__(self) -> None:
        p = _Problems()
        p.string("wall", self.wall, optional=True)
        p.number("gap_below_m", self.gap_below_m, gt=0.0, optional=True)
        p.number("speed_below_m_s", self.speed_below_m_s, gt=0.0, optional=True)
        p.number("after_s", self.after_s, ge=0.0)
        if self.gap_below_m is None and self.speed_below_m_s is None:
            p.add("", "give at least one condition: gap_below_m (with wall) or "
                  "speed_below_m_s")
        if (self.gap_below_m is None) != (self.wall is None):
            key = "wall" if self.wall is None else "gap_below_m"
            p.add(key, "wall and gap_below_m go together; give both or neither")
        p.raise_if_any()
        _floatify(self, ("gap_below_m", "speed_below_m_s", "after_s"))


@dataclass(frozen=True)
class Run:
    """Duration: exactly one of ``cycles`` (of the electric field) and ``seconds``; and
    optionally conditions that end it earlier (``[run.stop_when]``, :class:`StopWhen`)."""

    cycles: float | None = None
    """Number of periods 1/f of ``fields.electric``; needs a frequency > 0."""
    seconds: float | None = None
    """Simulated time [s]."""
    max_steps: int = 10_000_000
    """Largest number of coupled steps a run may need; a scene needing more (e.g. tau
    within 1e-9 of 1/2, which makes dt tiny) is refused instead of running for ever."""
    stop_when: StopWhen | None = None
    """Conditions that end the run early (:class:`StopWhen`); None: none."""

    def __post_init__(self) -> None:
        p = _Problems()
        p.integer("max_steps", self.max_steps, ge=1)
        p.exactly_one("cycles", self.cycles, "seconds", self.seconds)
        p.number("cycles", self.cycles, gt=0.0, optional=True)
        p.number("seconds", self.seconds, gt=0.0, optional=True)
        if self.stop_when is not None and not isinstance(self.stop_when, StopWhen):
            p.add("stop_when", f"must be a table [run.stop_when], got "
                  f"{_show(self.stop_when)}")
        p.raise_if_any()
        _floatify(self, ("cycles", "seconds"))


@dataclass(frozen=True)
class Output:
    """What is written and how often (intervals in steps; 0 = never)."""

    particles_interval: int = 10
    """Steps between particle records (time, id, position, velocity, forces), >= 1."""
    fields_interval: int = 0
    """Steps between fluid snapshots (rho, u); 0: none; needs a fluid."""
    vtk: bool = False
    """Also write ParaView files (.vti fluid, .vtp particles, .pvd series) at the same
    intervals."""
    checkpoint_interval: int = 0
    """Steps between checkpoints (for ``--resume``); 0: none by step count."""
    checkpoint_every_s: float = 600.0
    """Wall-clock seconds between checkpoints; 0: none by wall clock.  With either
    interval on, a checkpoint is also written when the run ends or is interrupted
    (:mod:`coupling.checkpointing`)."""

    def __post_init__(self) -> None:
        p = _Problems()
        p.integer("particles_interval", self.particles_interval, ge=1)
        p.integer("fields_interval", self.fields_interval, ge=0)
        p.boolean("vtk", self.vtk)
        p.integer("checkpoint_interval", self.checkpoint_interval, ge=0)
        p.number("checkpoint_every_s", self.checkpoint_every_s, ge=0.0)
        p.raise_if_any()
        _floatify(self, ("checkpoint_every_s",))


@dataclass(frozen=True)
class Derived:
    """Numbers that follow from a scene (computed once, at validation)."""

    kinematic_viscosity_m2_s: float | None
    """nu = mu / rho_f [m^2 s^-1]; None without a fluid."""
    tau: float | None
    """Relaxation time (given, or from Eq. 8); None without a fluid."""
    lbm_dt_s: float | None
    """LBM time step [s] (given, or from Eq. 8); None without a fluid."""
    nodes: tuple[int, int, int] | None
    """Lattice node counts ``(nx, ny, nz)``; the arrays are ``[z, y, x]`` (see :mod:`lbm`)."""
    dem_substeps: int
    """DEM steps per coupled step N (1 without a fluid)."""
    dem_dt_s: float | None
    """DEM time step [s]; None when the scene has no DEM section."""
    step_dt_s: float
    """Duration of one coupled step [s]."""
    em_interval: int
    """DEM steps between EM force evaluations k."""
    duration_s: float
    """Simulated time [s]."""
    n_steps: int
    """Coupled steps to run, ceil(duration / step)."""
    particle_speed_estimate_m_s: float
    """Largest estimated particle speed [m s^-1]: the oscillating-sphere steady amplitude
    (validation.md section 2) or Stokes terminal speed under the electric force, or the
    initial speed; 0 without particles or forcing; inf for a static field without a fluid
    (unbounded acceleration)."""
    mach_estimate: float | None
    """Lattice Mach number of that speed; None without a fluid."""
    startup_speed_estimate_m_s: float = 0.0
    """Largest estimated particle speed over the start of the run [m s^-1]: the steady
    amplitude plus the start-up transient from rest, plus the initial speed
    (:func:`coupling.scene.startup_speed_estimate`)."""
    startup_mach_estimate: float | None = None
    """Lattice Mach number of that speed times the measured factor of
    :func:`coupling.scene.startup_mach_factor` (the largest particle and fluid peaks over
    it in ``emlbdem study stability``): what the pre-flight holds to
    ``lattice.mach_limit``; None without a fluid."""
