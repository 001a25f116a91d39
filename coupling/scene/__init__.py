"""Scenes: the user-facing description of one LBM-DEM run, loaded from TOML and validated.

A scene is a TOML file (read with :mod:`tomllib`), or the same nested structure of dicts
and lists built in Python, or the frozen dataclasses of this module built directly.  Every
path runs the same checks **before anything runs**: unknown keys, missing keys, wrong types,
out-of-range values and inconsistent combinations (a particle outside the domain, ``tau``
at or below 1/2, ``run.cycles`` with a static field, a DEM time step that does not divide
the LBM step, ...) are collected and raised together as one :class:`SceneError`, each
problem prefixed by its key path, e.g.::

    particles[2].diameter_m: must be > 0, got -0.001
    lattice.tua: unknown key (did you mean 'tau'?; allowed: dx_m, tau, dt_s, ...)

Sections (TOML tables) and the dataclass each one becomes:

=====================  ==============================================================
``description``        free text (top-level string, optional)
``[domain]``           :class:`BoxDomain` (``kind = "box"``) or :class:`FractureDomain`
                       (``kind = "fracture"``)
``[fluid]``            :class:`Fluid` (``enabled = false``: DEM-only, no lattice)
``[lattice]``          :class:`Lattice` (required with a fluid, forbidden without)
``[[particles]]``      :class:`Particle`, one table per particle, or
``[packing]``          :class:`Packing`
``[materials.NAME]``   :class:`Material`
``[dem]``              :class:`Dem`
``[fields.electric]``  :class:`ElectricField`; ``[fields.magnetic]``: :class:`MagneticField`
``[coulomb]``          :class:`Coulomb`; ``[biot_savart]``: :class:`BiotSavart`
``[body_force]``       :class:`BodyForce`
``[run]``              :class:`Run`
``[output]``           :class:`Output`
=====================  ==============================================================

All quantities are SI and every key names its unit.  Vectors are ``[x, y, z]``.  The
domain occupies ``[0, Lx) x [0, Ly) x [0, Lz)``; the lattice nodes sit at cell centres
(see :mod:`lbm`), so each extent must be a whole number of lattice spacings.

One *step* is one coupled step: one LBM step of ``dt_s`` containing ``dem.substeps`` DEM
steps; in a DEM-only scene one step is one DEM step.  Output intervals count steps.

Derived numbers (``tau`` or ``dt_s`` from Eq. 8, node counts, the DEM time step, the number
of steps, an estimate of the particle speed and lattice Mach number) are in
:attr:`Scene.derived`.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any, ClassVar

__all__ = [
    "COULOMB_K_N_M2_C2",
    "BiotSavart",
    "BodyForce",
    "BoxDomain",
    "Coulomb",
    "Dem",
    "Derived",
    "ElectricField",
    "Fluid",
    "FractureDomain",
    "Lattice",
    "MagneticField",
    "Material",
    "Output",
    "Packing",
    "Particle",
    "Run",
    "Scene",
    "SceneError",
    "bundled_scene",
    "bundled_scene_names",
    "bundled_scene_text",
    "load_scene",
    "scene_from_dict",
    "scene_from_toml",
]

#: Coulomb constant k = 1 / (4 pi eps0) [N m^2 C^-2], CODATA 2018 (the paper rounds to 9.0e9).
COULOMB_K_N_M2_C2 = 8.9875517923e9

#: Lattice speed of sound of D3Q15, c_s = 1/sqrt(3) (lattice units).
_CS = 1.0 / math.sqrt(3.0)

#: Relative tolerance for "is a whole number" checks (extents / dx, dt_LBM / dt_DEM).
_WHOLE_RTOL = 1e-6

Vector = tuple[float, float, float]


# --------------------------------------------------------------------------- errors


class SceneError(ValueError):
    """Every problem found in a scene, raised together before anything runs.

    Parameters
    ----------
    problems
        ``(key_path, message)`` pairs, e.g. ``("particles[2].diameter_m",
        "must be > 0, got -0.001")``.
    source
        Where the scene came from (a file name), for the message; optional.

    Attributes
    ----------
    problems : list of (str, str)
        The problems, in the order found.
    """

    def __init__(self, problems: Sequence[tuple[str, str]], source: str | None = None):
        self.problems = list(problems)
        self.source = source
        where = f" in {source}" if source else ""
        n = len(self.problems)
        lines = [f"{n} problem{'s' if n != 1 else ''}{where}:"]
        lines += [f"  {path}: {msg}" if path else f"  {msg}" for path, msg in self.problems]
        super().__init__("\n".join(lines))

    def prefixed(self, prefix: str) -> list[tuple[str, str]]:
        """The problems with ``prefix`` put before each key path."""
        return [(_join(prefix, path), msg) for path, msg in self.problems]


def _join(prefix: str, path: str) -> str:
    if not prefix:
        return path
    if not path:
        return prefix
    return prefix + path if path.startswith("[") else f"{prefix}.{path}"


class _Problems:
    """Collects ``(path, message)`` pairs; typed checks that return whether a value is usable."""

    def __init__(self) -> None:
        self.items: list[tuple[str, str]] = []

    def add(self, path: str, msg: str) -> None:
        self.items.append((path, msg))

    def raise_if_any(self) -> None:
        if self.items:
            raise SceneError(self.items)

    # -- typed checks; each returns True when the value has the right type (and is finite)
    def number(self, path: str, value: Any, *, gt: float | None = None,
               ge: float | None = None, lt: float | None = None, le: float | None = None,
               optional: bool = False) -> bool:
        if value is None and optional:
            return False
        if isinstance(value, bool) or not isinstance(value, int | float):
            self.add(path, f"must be a number, got {_show(value)}")
            return False
        if not math.isfinite(value):
            self.add(path, f"must be finite, got {value!r}")
            return False
        for bound, ok, word in ((gt, lambda v, b: v > b, ">"), (ge, lambda v, b: v >= b, ">="),
                                (lt, lambda v, b: v < b, "<"), (le, lambda v, b: v <= b, "<=")):
            if bound is not None and not ok(value, bound):
                self.add(path, f"must be {word} {bound:g}, got {value!r}")
                return False
        return True

    def integer(self, path: str, value: Any, *, ge: int | None = None,
                optional: bool = False) -> bool:
        if value is None and optional:
            return False
        if isinstance(value, bool) or not isinstance(value, int):
            self.add(path, f"must be an integer, got {_show(value)}")
            return False
        if ge is not None and value < ge:
            self.add(path, f"must be an integer >= {ge}, got {value!r}")
            return False
        return True

    def boolean(self, path: str, value: Any) -> bool:
        if not isinstance(value, bool):
            self.add(path, f"must be true or false, got {_show(value)}")
            return False
        return True

    def string(self, path: str, value: Any, *, choices: Sequence[str] | None = None,
               optional: bool = False) -> bool:
        if value is None and optional:
            return False
        if not isinstance(value, str):
            self.add(path, f"must be a string, got {_show(value)}")
            return False
        if choices is not None and value not in choices:
            allowed = ", ".join(repr(c) for c in choices)
            self.add(path, f"unknown option {value!r} (allowed: {allowed})")
            return False
        if choices is None and not value.strip():
            self.add(path, "must be a non-empty string")
            return False
        return True

    def vector(self, path: str, value: Any, *, positive: bool = False) -> bool:
        if (not isinstance(value, tuple | list) or len(value) != 3
                or any(isinstance(v, bool) or not isinstance(v, int | float) for v in value)):
            self.add(path, f"must be a vector of 3 numbers [x, y, z], got {_show(value)}")
            return False
        if not all(math.isfinite(v) for v in value):
            self.add(path, f"must be finite, got {list(value)!r}")
            return False
        if positive and not all(v > 0 for v in value):
            self.add(path, f"every component must be > 0, got {list(value)!r}")
            return False
        return True


def _show(value: Any) -> str:
    text = repr(value)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{text} ({type(value).__name__})"


def _set(obj: Any, name: str, value: Any) -> None:
    object.__setattr__(obj, name, value)


def _floatify(obj: Any, names: Iterable[str], vectors: Iterable[str] = ()) -> None:
    """Normalise validated numbers to float and vectors to float tuples (frozen-safe)."""
    for name in names:
        v = getattr(obj, name)
        if isinstance(v, int | float) and not isinstance(v, bool):
            _set(obj, name, float(v))
    for name in vectors:
        v = getattr(obj, name)
        if isinstance(v, tuple | list):
            _set(obj, name, tuple(float(x) for x in v))


# --------------------------------------------------------------------------- sections


@dataclass(frozen=True)
class BoxDomain:
    """A closed cuboid box with six no-slip walls (half-way bounce-back on the faces).

    The wall names (for wall-force output) are ``xlo, xhi, ylo, yhi, zlo, zhi``.
    """

    KIND: ClassVar[str] = "box"

    size_m: Vector
    """Box edge lengths ``[Lx, Ly, Lz]`` [m]; each a whole number of ``lattice.dx_m``."""
    wall_material: str | None = None
    """Name of the ``[materials.NAME]`` entry of the walls; required when there are
    particles."""

    def __post_init__(self) -> None:
        p = _Problems()
        if p.vector("size_m", self.size_m, positive=True):
            _floatify(self, (), ("size_m",))
        p.string("wall_material", self.wall_material, optional=True)
        p.raise_if_any()

    @property
    def extent_m(self) -> Vector:
        """Bounding lengths ``(Lx, Ly, Lz)`` [m] of the lattice / DEM box."""
        return self.size_m

    @property
    def periodic(self) -> tuple[bool, bool, bool]:
        """Whether x, y, z are periodic."""
        return (False, False, False)

    @property
    def wall_names(self) -> tuple[str, ...]:
        """Names of the walls, in the order used for wall-force output."""
        return ("xlo", "xhi", "ylo", "yhi", "zlo", "zhi")


@dataclass(frozen=True)
class FractureDomain:
    """A fracture slot: periodic in x and y, bounded by rough lower and upper walls in z.

    The convention is the one of :class:`coupling.fracture.FractureGeometry` (the
    geometry is built from these fields by :func:`coupling.fracture_scene.geometry_from_domain`
    and kept in :attr:`geometry`):

    * each wall is a periodic Gaussian random surface of zero mean and **RMS** height
      ``roughness_amplitude_m`` (autocorrelation ``exp(-r^2 / l^2)``, ``l =
      correlation_length_m``) sampled on a ``surface_nx x surface_ny`` vertex grid and
      linear on its triangles (the STL meshes of the DEM and the LBM voxel mask use the
      same triangles);
    * the lower wall is ``z = h_lo(x, y)`` (mean plane ``z = 0``), the upper wall
      ``z = aperture_m + h_hi(x, y)``, so the mean aperture is exactly ``aperture_m``;
    * the domain's bounding box is ``[0, Lx) x [0, Ly) x [z_min, z_max]`` with ``z_min``
      the lowest point of the lower wall (< 0 for rough walls) and ``z_max`` the highest
      of the upper wall: :attr:`origin_m` and :attr:`extent_m`.  Particle positions are
      in this frame.  The lattice adds one solid node layer below and above
      (:func:`coupling.fracture.lattice_frame`), so its origin is ``z_min - dx``.

    Wall names: ``lower, upper``.
    """

    KIND: ClassVar[str] = "fracture"

    length_x_m: float
    """Periodic length in x [m]."""
    length_y_m: float
    """Periodic length in y [m]."""
    aperture_m: float
    """Mean wall separation [m]; must exceed ``6 roughness_amplitude_m`` (3 RMS heights per
    wall) and the generated walls must not touch."""
    roughness_amplitude_m: float
    """RMS height of each wall about its mean plane [m] (0: flat walls)."""
    correlation_length_m: float
    """Lateral correlation length of the roughness [m]; between the vertex spacing and
    ``min(Lx, Ly)``."""
    seed: int = 0
    """Seed of the random wall surfaces."""
    surface_nx: int | None = None
    """Wall vertices along x (>= 4); default ``ceil(5 Lx / correlation_length_m)`` (five
    vertices per correlation length)."""
    surface_ny: int | None = None
    """Wall vertices along y (>= 4); default ``ceil(5 Ly / correlation_length_m)``."""
    wall_correlation: float = 0.0
    """Correlation coefficient of the upper with the lower wall in [-1, 1] (0: independent,
    1: mated walls of constant gap)."""
    wall_material: str | None = None
    """Name of the ``[materials.NAME]`` entry of both walls; required with particles."""
    geometry: Any = field(init=False, repr=False, compare=False)
    """The :class:`coupling.fracture.FractureGeometry` of these fields (built and checked
    at validation)."""

    def __post_init__(self) -> None:
        p = _Problems()
        ok = [p.number(n, getattr(self, n), gt=0.0)
              for n in ("length_x_m", "length_y_m", "aperture_m", "correlation_length_m")]
        ok.append(p.number("roughness_amplitude_m", self.roughness_amplitude_m, ge=0.0))
        p.integer("seed", self.seed, ge=0)
        for name in ("surface_nx", "surface_ny"):
            if getattr(self, name) is not None:
                ok.append(p.integer(name, getattr(self, name), ge=4))
        if p.number("wall_correlation", self.wall_correlation, ge=-1.0, le=1.0):
            _floatify(self, ("wall_correlation",))
        else:
            ok.append(False)
        p.string("wall_material", self.wall_material, optional=True)
        if all(ok):
            _floatify(self, ("length_x_m", "length_y_m", "aperture_m",
                             "roughness_amplitude_m", "correlation_length_m"))
            corr = self.correlation_length_m
            for name, length in (("surface_nx", self.length_x_m),
                                 ("surface_ny", self.length_y_m)):
                if getattr(self, name) is None:
                    _set(self, name, max(4, math.ceil(5.0 * length / corr - 1e-9)))
            if self.aperture_m <= 6.0 * self.roughness_amplitude_m:
                p.add("aperture_m", f"must be > 6 roughness_amplitude_m = "
                      f"{6 * self.roughness_amplitude_m:g} (3 RMS heights per wall) so the "
                      f"walls never touch, got {self.aperture_m:g}")
            lmin = min(self.length_x_m, self.length_y_m)
            spacing = max(self.length_x_m / self.surface_nx, self.length_y_m / self.surface_ny)
            if corr > lmin:
                p.add("correlation_length_m", f"must be <= min(length_x_m, length_y_m) = "
                      f"{lmin:g}, got {corr:g}")
            elif corr < spacing:
                p.add("correlation_length_m", f"must be >= the wall vertex spacing "
                      f"max(Lx / surface_nx, Ly / surface_ny) = {spacing:g} so the vertices "
                      f"resolve the roughness, got {corr:g}")
        p.raise_if_any()
        from coupling.fracture_scene import geometry_from_domain

        try:
            geometry = geometry_from_domain(self)
        except (TypeError, ValueError) as err:  # walls that touch for this seed
            raise SceneError([("aperture_m", str(err))]) from None
        _set(self, "geometry", geometry)

    @property
    def origin_m(self) -> Vector:
        """Lower corner ``(0, 0, z_min)`` [m] of the walls' bounding box (see the class doc)."""
        return (0.0, 0.0, float(self.geometry.lower_z_m.min()))

    @property
    def extent_m(self) -> Vector:
        """Bounding lengths ``(Lx, Ly, z_max - z_min)`` [m] of the walls (from
        :attr:`origin_m`)."""
        g = self.geometry
        return (self.length_x_m, self.length_y_m,
                float(g.upper_z_m.max()) - float(g.lower_z_m.min()))

    @property
    def periodic(self) -> tuple[bool, bool, bool]:
        """Whether x, y, z are periodic."""
        return (True, True, False)

    @property
    def wall_names(self) -> tuple[str, ...]:
        """Names of the walls, in the order used for wall-force output."""
        return ("lower", "upper")


_DOMAINS: dict[str, type] = {BoxDomain.KIND: BoxDomain, FractureDomain.KIND: FractureDomain}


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

    def __post_init__(self) -> None:
        p = _Problems()
        p.number("dx_m", self.dx_m, gt=0.0)
        if (self.tau is None) == (self.dt_s is None):
            p.add("tau", "give exactly one of tau and dt_s (the other follows from Eq. 8), "
                  f"got {'both' if self.tau is not None else 'neither'}")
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
        p.raise_if_any()
        _floatify(self, ("dx_m", "tau", "dt_s", "mach_limit", "remap_tolerance"))


#: Smallest Young's modulus LIGGGHTS 3.8 accepts in SI units without ``soft_particles``
#: (global_properties.cpp: "youngsModulus >= 5e6 required for SI units").
LIGGGHTS_MIN_YOUNGS_MODULUS_PA = 5.0e6


@dataclass(frozen=True)
class Material:
    """Contact properties of a particle or wall material (LIGGGHTS hertz model)."""

    youngs_modulus_pa: float
    """Young's modulus E [Pa]."""
    poisson_ratio: float
    """Poisson's ratio, -1 < nu < 1/2."""
    restitution: float
    """Coefficient of restitution e, 0 < e <= 1."""
    friction: float
    """Coulomb friction coefficient, >= 0."""

    def __post_init__(self) -> None:
        p = _Problems()
        if p.number("youngs_modulus_pa", self.youngs_modulus_pa, gt=0.0) and \
                self.youngs_modulus_pa < LIGGGHTS_MIN_YOUNGS_MODULUS_PA:
            p.add("youngs_modulus_pa", f"must be >= {LIGGGHTS_MIN_YOUNGS_MODULUS_PA:g} Pa "
                  "(LIGGGHTS 3.8 refuses softer materials in SI units and ends the process), "
                  f"got {self.youngs_modulus_pa:g}")
        p.number("poisson_ratio", self.poisson_ratio, gt=-1.0, lt=0.5)
        p.number("restitution", self.restitution, gt=0.0, le=1.0)
        p.number("friction", self.friction, ge=0.0)
        p.raise_if_any()
        _floatify(self, ("youngs_modulus_pa", "poisson_ratio", "restitution", "friction"))

    def rayleigh_time_s(self, radius_m: float, density_kg_m3: float) -> float:
        """Rayleigh-wave time t_R = pi r sqrt(rho/G) / (0.1631 nu + 0.8766) [s].

        The usual DEM stability scale for Hertz contacts (the paper's Eq. 13 with the
        Hertz stiffness); G = E / (2 (1 + nu)) is the shear modulus.
        """
        shear = self.youngs_modulus_pa / (2.0 * (1.0 + self.poisson_ratio))
        return (math.pi * radius_m * math.sqrt(density_kg_m3 / shear)
                / (0.1631 * self.poisson_ratio + 0.8766))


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

    def __post_init__(self) -> None:
        p = _Problems()
        if p.vector("position_m", self.position_m):
            _floatify(self, (), ("position_m",))
        p.number("diameter_m", self.diameter_m, gt=0.0)
        p.number("density_kg_m3", self.density_kg_m3, gt=0.0)
        p.string("material", self.material)
        p.number("charge_c", self.charge_c)
        if p.vector("velocity_m_s", self.velocity_m_s):
            _floatify(self, (), ("velocity_m_s",))
        p.raise_if_any()
        _floatify(self, ("diameter_m", "density_kg_m3", "charge_c"))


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
    rayleigh_fraction_limit: float = 0.2
    """Largest allowed DEM time step as a fraction of the smallest particle Rayleigh time
    (:meth:`Material.rayleigh_time_s`)."""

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
class ElectricField:
    """Uniform applied electric field E(t) = amplitude sin(2 pi f t + phase) (Eq. 22)."""

    amplitude_n_c: Vector
    """Amplitude vector [N C^-1] (= V m^-1)."""
    frequency_hz: float = 0.0
    """Frequency f [Hz], >= 0 (0: static field amplitude sin(phase))."""
    phase_rad: float = 0.0
    """Phase [rad] at t = 0."""

    def __post_init__(self) -> None:
        p = _Problems()
        if p.vector("amplitude_n_c", self.amplitude_n_c):
            _floatify(self, (), ("amplitude_n_c",))
        p.number("frequency_hz", self.frequency_hz, ge=0.0)
        p.number("phase_rad", self.phase_rad)
        p.raise_if_any()
        _floatify(self, ("frequency_hz", "phase_rad"))


@dataclass(frozen=True)
class MagneticField:
    """Uniform applied magnetic field B(t) = amplitude sin(2 pi f t + phase) (Eq. 22)."""

    amplitude_t: Vector
    """Amplitude vector [T]."""
    frequency_hz: float = 0.0
    """Frequency f [Hz], >= 0 (0: static field amplitude sin(phase))."""
    phase_rad: float = 0.0
    """Phase [rad] at t = 0."""

    def __post_init__(self) -> None:
        p = _Problems()
        if p.vector("amplitude_t", self.amplitude_t):
            _floatify(self, (), ("amplitude_t",))
        p.number("frequency_hz", self.frequency_hz, ge=0.0)
        p.number("phase_rad", self.phase_rad)
        p.raise_if_any()
        _floatify(self, ("frequency_hz", "phase_rad"))


@dataclass(frozen=True)
class Coulomb:
    """Pairwise Coulomb forces between charged particles (Eq. 23)."""

    enabled: bool = True
    """Whether to apply them."""
    k_n_m2_c2: float = COULOMB_K_N_M2_C2
    """Coulomb constant k [N m^2 C^-2] (CODATA default; the paper used 9.0e9)."""
    cutoff_m: float | None = None
    """Largest centre distance of an interacting pair [m]; absent: all pairs."""

    def __post_init__(self) -> None:
        p = _Problems()
        p.boolean("enabled", self.enabled)
        p.number("k_n_m2_c2", self.k_n_m2_c2, gt=0.0)
        p.number("cutoff_m", self.cutoff_m, gt=0.0, optional=True)
        p.raise_if_any()
        _floatify(self, ("k_n_m2_c2", "cutoff_m"))


@dataclass(frozen=True)
class BiotSavart:
    """Magnetic fields of moving charges acting on the others (Eq. 24); off by default
    as in the paper (assumption iii)."""

    enabled: bool = False
    """Whether to apply them."""

    def __post_init__(self) -> None:
        p = _Problems()
        p.boolean("enabled", self.enabled)
        p.raise_if_any()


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
class Run:
    """Duration: exactly one of ``cycles`` (of the electric field) and ``seconds``."""

    cycles: float | None = None
    """Number of periods 1/f of ``fields.electric``; needs a frequency > 0."""
    seconds: float | None = None
    """Simulated time [s]."""
    max_steps: int = 10_000_000
    """Largest number of coupled steps a run may need; a scene needing more (e.g. tau
    within 1e-9 of 1/2, which makes dt tiny) is refused instead of running for ever."""

    def __post_init__(self) -> None:
        p = _Problems()
        p.integer("max_steps", self.max_steps, ge=1)
        if (self.cycles is None) == (self.seconds is None):
            p.add("cycles", "give exactly one of cycles and seconds, got "
                  f"{'both' if self.cycles is not None else 'neither'}")
        p.number("cycles", self.cycles, gt=0.0, optional=True)
        p.number("seconds", self.seconds, gt=0.0, optional=True)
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
    """Steps between checkpoints (for ``--resume``); 0: none."""

    def __post_init__(self) -> None:
        p = _Problems()
        p.integer("particles_interval", self.particles_interval, ge=1)
        p.integer("fields_interval", self.fields_interval, ge=0)
        p.boolean("vtk", self.vtk)
        p.integer("checkpoint_interval", self.checkpoint_interval, ge=0)
        p.raise_if_any()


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


# --------------------------------------------------------------------------- scene


@dataclass(frozen=True)
class Scene:
    """One validated scene.  Construct it directly, or with :func:`scene_from_dict` /
    :func:`load_scene` / :func:`bundled_scene`; invalid input raises :class:`SceneError`.
    """

    domain: BoxDomain | FractureDomain
    """The domain ``[domain]``."""
    fluid: Fluid
    """The fluid ``[fluid]``."""
    run: Run
    """The duration ``[run]``."""
    lattice: Lattice | None = None
    """The lattice ``[lattice]``; required with a fluid, None without."""
    materials: Mapping[str, Material] = field(default_factory=dict)
    """Materials by name ``[materials.NAME]`` (read-only mapping)."""
    particles: tuple[Particle, ...] = ()
    """Explicit particles ``[[particles]]``, in id order (id = index)."""
    packing: Packing | None = None
    """Generated or loaded particles ``[packing]`` (instead of ``particles``)."""
    dem: Dem | None = None
    """DEM stepping ``[dem]``; required when there are particles."""
    electric: ElectricField | None = None
    """Applied electric field ``[fields.electric]``; None: none."""
    magnetic: MagneticField | None = None
    """Applied magnetic field ``[fields.magnetic]``; None: none."""
    coulomb: Coulomb = Coulomb()
    """Particle-particle Coulomb forces ``[coulomb]``."""
    biot_savart: BiotSavart = BiotSavart()
    """Particle-particle Biot-Savart forces ``[biot_savart]``."""
    body_force: BodyForce = BodyForce()
    """Fluid body force ``[body_force]``."""
    output: Output = Output()
    """Output settings ``[output]``."""
    description: str = ""
    """Free text."""
    derived: Derived = field(init=False, repr=False, compare=False)
    """Derived numbers (see :class:`Derived`)."""

    def __post_init__(self) -> None:
        _set(self, "particles", tuple(self.particles))
        _set(self, "materials", MappingProxyType(dict(self.materials)))
        p = _Problems()
        _check_types(self, p)
        p.raise_if_any()
        derived = _check_scene(self, p)
        p.raise_if_any()
        if derived is None:  # pragma: no cover - _check_scene reports why
            raise SceneError([("", "scene could not be resolved")])
        _set(self, "derived", derived)

    def __hash__(self) -> int:
        return hash(json.dumps(self.to_dict(), sort_keys=True))

    @property
    def has_particles(self) -> bool:
        """Whether the scene has particles (explicit or packed)."""
        return bool(self.particles) or self.packing is not None

    def to_dict(self) -> dict[str, Any]:
        """The scene as nested dicts/lists of plain values (TOML/JSON-ready).

        ``scene_from_dict(scene.to_dict()) == scene``; defaults are written out and
        absent optional values (None) left out.
        """
        out: dict[str, Any] = {}
        if self.description:
            out["description"] = self.description
        out["domain"] = {"kind": self.domain.KIND, **_plain(self.domain)}
        out["fluid"] = _plain(self.fluid)
        if self.lattice is not None:
            out["lattice"] = _plain(self.lattice)
        if self.particles:
            out["particles"] = [_plain(pt) for pt in self.particles]
        if self.packing is not None:
            out["packing"] = _plain(self.packing)
        if self.materials:
            out["materials"] = {name: _plain(m) for name, m in self.materials.items()}
        if self.dem is not None:
            out["dem"] = _plain(self.dem)
        fields_: dict[str, Any] = {}
        if self.electric is not None:
            fields_["electric"] = _plain(self.electric)
        if self.magnetic is not None:
            fields_["magnetic"] = _plain(self.magnetic)
        if fields_:
            out["fields"] = fields_
        out["coulomb"] = _plain(self.coulomb)
        out["biot_savart"] = _plain(self.biot_savart)
        out["body_force"] = _plain(self.body_force)
        out["run"] = _plain(self.run)
        out["output"] = _plain(self.output)
        return out


def _plain(obj: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        if not f.init:
            continue
        value = getattr(obj, f.name)
        if value is None:
            continue
        out[f.name] = list(value) if isinstance(value, tuple) else value
    return out


_SECTION_TYPES: dict[str, tuple[type, ...]] = {
    "domain": (BoxDomain, FractureDomain), "fluid": (Fluid,), "run": (Run,),
    "coulomb": (Coulomb,), "biot_savart": (BiotSavart,), "body_force": (BodyForce,),
    "output": (Output,),
}
_OPTIONAL_TYPES: dict[str, type] = {
    "lattice": Lattice, "packing": Packing, "dem": Dem, "electric": ElectricField,
    "magnetic": MagneticField,
}
_SECTION_PATHS = {"electric": "fields.electric", "magnetic": "fields.magnetic"}


def _check_types(scene: Scene, p: _Problems) -> None:
    """Each field of a directly built Scene has the section type it must have."""
    for name, types in _SECTION_TYPES.items():
        value = getattr(scene, name)
        if not isinstance(value, types):
            allowed = " or ".join(t.__name__ for t in types)
            p.add(name, f"must be a {allowed}, got {_show(value)}")
    for name, type_ in _OPTIONAL_TYPES.items():
        value = getattr(scene, name)
        if value is not None and not isinstance(value, type_):
            p.add(_SECTION_PATHS.get(name, name),
                  f"must be a {type_.__name__} or None, got {_show(value)}")
    for i, pt in enumerate(scene.particles):
        if not isinstance(pt, Particle):
            p.add(f"particles[{i}]", f"must be a Particle, got {_show(pt)}")
    for key, m in scene.materials.items():
        if not isinstance(key, str) or not key:
            p.add("materials", f"names must be non-empty strings, got {key!r}")
        if not isinstance(m, Material):
            p.add(f"materials.{key}", f"must be a Material, got {_show(m)}")
    if not isinstance(scene.description, str):
        p.add("description", f"must be a string, got {_show(scene.description)}")


def _check_scene(s: Scene, p: _Problems) -> Derived | None:
    """Cross-section checks; returns the derived numbers, or None if a problem blocks them."""
    fluid, lat, dom = s.fluid, s.lattice, s.domain
    extent = dom.extent_m
    nu = fluid.kinematic_viscosity_m2_s

    # fluid <-> lattice <-> body force
    tau = lbm_dt = None
    nodes: tuple[int, int, int] | None = None
    if fluid.enabled:
        if lat is None:
            p.add("lattice", "missing (required when fluid.enabled = true)")
        else:
            assert nu is not None
            if lat.tau is not None:
                tau = lat.tau
                lbm_dt = (tau - 0.5) * lat.dx_m ** 2 / (3.0 * nu)
            else:
                assert lat.dt_s is not None
                lbm_dt = lat.dt_s
                tau = 0.5 + 3.0 * nu * lbm_dt / lat.dx_m ** 2
            counts: list[int] = []
            if isinstance(dom, FractureDomain):
                counts = _fracture_nodes(p, dom, lat.dx_m)
            else:
                for axis, length in zip("xyz", extent, strict=True):
                    ratio = length / lat.dx_m
                    n = round(ratio)
                    if abs(ratio - n) > _WHOLE_RTOL * max(ratio, 1.0) or n < 3:
                        p.add("lattice.dx_m", f"the {axis} extent {length:g} m of "
                              f"domain.size_m must be a whole number (>= 3) of lattice "
                              f"spacings dx = {lat.dx_m:g} m; it is {ratio:.6g}")
                    counts.append(n)
            nodes = (counts[0], counts[1], counts[2]) if len(counts) == 3 else None
    else:
        if lat is not None:
            p.add("lattice", "not allowed when fluid.enabled = false (a DEM-only scene has "
                  "no lattice); remove the section")
        if any(s.body_force.acceleration_m_s2):
            p.add("body_force.acceleration_m_s2", "drives the fluid, but fluid.enabled = "
                  "false; remove it")
        if s.output.fields_interval:
            p.add("output.fields_interval", "must be 0 when fluid.enabled = false (there "
                  f"are no fluid fields), got {s.output.fields_interval}")

    # materials and particles
    def check_material(path: str, name: str | None) -> None:
        if name is not None and name not in s.materials:
            known = ", ".join(sorted(s.materials)) or "none defined"
            p.add(path, f"unknown material {name!r} (defined in [materials]: {known})")

    if s.particles and s.packing is not None:
        p.add("packing", "give either [[particles]] or [packing], not both")
    if s.has_particles:
        if dom.wall_material is None:
            p.add("domain.wall_material", "missing (required when there are particles)")
        check_material("domain.wall_material", dom.wall_material)
        if s.dem is None:
            p.add("dem", "missing (required when there are particles)")
    for i, pt in enumerate(s.particles):
        check_material(f"particles[{i}].material", pt.material)
        if isinstance(dom, FractureDomain):
            _check_in_slot(p, f"particles[{i}].position_m", pt.position_m,
                           0.5 * pt.diameter_m, dom)
        else:
            _check_inside(p, f"particles[{i}].position_m", pt.position_m, 0.5 * pt.diameter_m,
                          extent, dom.periodic)
    _check_overlaps(p, s.particles)
    if s.packing is not None:
        check_material("packing.material", s.packing.material)
        if not isinstance(dom, FractureDomain):
            p.add("packing", f'needs [domain] kind = "fracture" (the packer fills a fracture '
                  f'slot), got kind = "{dom.KIND}"; give [[particles]] instead')
        elif s.packing.diameter_m is not None:
            _check_packing_fits(p, s.packing.diameter_m, dom)

    # DEM stepping
    dem_substeps = 1
    dem_dt: float | None = None
    dem = s.dem
    if dem is not None:
        if fluid.enabled:
            if dem.substeps is None and dem.dt_s is None:
                p.add("dem.substeps", "give one of substeps and dt_s (with a fluid)")
            elif lbm_dt is not None:
                if dem.substeps is not None:
                    dem_substeps = dem.substeps
                else:
                    assert dem.dt_s is not None
                    ratio = lbm_dt / dem.dt_s
                    dem_substeps = max(1, round(ratio))
                    if abs(ratio - round(ratio)) > _WHOLE_RTOL * max(ratio, 1.0) or ratio < 1:
                        p.add("dem.dt_s", f"the LBM step {lbm_dt:.6g} s must be a whole number "
                              f"(>= 1) of DEM steps; dt_LBM / dt_DEM = {ratio:.6g}")
                dem_dt = lbm_dt / dem_substeps
        else:
            if dem.substeps is not None:
                p.add("dem.substeps", "not allowed when fluid.enabled = false (no LBM step "
                      "to divide); give dem.dt_s")
            if dem.dt_s is None:
                p.add("dem.dt_s", "missing (required when fluid.enabled = false)")
            dem_dt = dem.dt_s
    elif not fluid.enabled:
        p.add("dem", "missing (a DEM-only scene needs dem.dt_s)")
    em_interval = dem_substeps
    if dem is not None and dem.em_interval is not None:
        em_interval = dem.em_interval
        if fluid.enabled and dem_substeps % em_interval and em_interval % dem_substeps:
            p.add("dem.em_interval", f"must divide dem substeps N = {dem_substeps} or be a "
                  f"multiple of it (so EM updates fall on coupled steps), got {em_interval}")
    if dem is not None and dem_dt is not None:
        _check_rayleigh(p, s, dem_dt, dem.rayleigh_fraction_limit)

    # run duration
    duration: float | None = None
    if s.run.cycles is not None:
        freq = s.electric.frequency_hz if s.electric is not None else 0.0
        if freq <= 0.0:
            p.add("run.cycles", "counts periods of fields.electric, which needs "
                  f"frequency_hz > 0 (got {'no electric field' if s.electric is None else freq}"
                  "); give run.seconds instead")
        else:
            duration = s.run.cycles / freq
    else:
        duration = s.run.seconds
    step_dt = lbm_dt if fluid.enabled else dem_dt
    n_steps = 0
    if duration is not None and step_dt is not None:
        n_steps = max(1, math.ceil(duration / step_dt - 1e-9))
        if n_steps > s.run.max_steps:
            p.add("run.max_steps", f"the run needs {n_steps:.3g} coupled steps of "
                  f"{step_dt:.3g} s for {duration:.3g} s, more than max_steps = "
                  f"{s.run.max_steps}; use a larger time step (tau further from 1/2, a "
                  "coarser dx_m) or a shorter run, or raise run.max_steps")

    # particle speed and lattice Mach estimate
    speed = _speed_estimate(s)
    mach = None
    if lat is not None and lbm_dt is not None:
        mach = lattice_mach(speed, lbm_dt, lat.dx_m)
        problem = mach_problem(speed, mach, lat.mach_limit)
        if problem is not None:
            p.add("lattice.mach_limit", problem)

    if p.items or duration is None or step_dt is None:
        return None
    return Derived(
        kinematic_viscosity_m2_s=nu, tau=tau, lbm_dt_s=lbm_dt, nodes=nodes,
        dem_substeps=dem_substeps, dem_dt_s=dem_dt, step_dt_s=step_dt,
        em_interval=em_interval, duration_s=duration, n_steps=n_steps,
        particle_speed_estimate_m_s=speed, mach_estimate=mach)


def _check_inside(p: _Problems, path: str, pos: Vector, radius: float, extent: Vector,
                  periodic: tuple[bool, bool, bool]) -> None:
    bad = []
    for axis, x, length, per in zip("xyz", pos, extent, periodic, strict=True):
        if per:
            if not 0.0 <= x < length:
                bad.append(f"{axis} = {x:g} not in [0, {length:g}) (periodic)")
        elif not radius <= x <= length - radius:
            bad.append(f"{axis} = {x:g} not in [r, L - r] = [{radius:g}, {length - radius:g}]")
    if bad:
        p.add(path, "particle outside the domain: " + "; ".join(bad))


def _fracture_nodes(p: _Problems, dom: FractureDomain, dx: float) -> list[int]:
    """Lattice node counts ``[nx, ny, nz]`` of a fracture slot (:func:`lattice_frame`, one
    solid layer below and above the walls), or [] after reporting why not."""
    from coupling.fracture import lattice_frame

    ok = True
    for axis, length in (("x", dom.length_x_m), ("y", dom.length_y_m)):
        ratio = length / dx
        n = round(ratio)
        if abs(ratio - n) > _WHOLE_RTOL * max(ratio, 1.0) or n < 3:
            p.add("lattice.dx_m", f"the periodic {axis} length {length:g} m of "
                  f"domain.length_{axis}_m must be a whole number (>= 3) of lattice "
                  f"spacings dx = {dx:g} m; it is {ratio:.6g}")
            ok = False
    if not ok:
        return []
    (nz, ny, nx), _ = lattice_frame(dom.geometry, dx, solid_layers=1)
    return [nx, ny, nz]


def _check_in_slot(p: _Problems, path: str, pos: Vector, radius: float,
                   dom: FractureDomain) -> None:
    """An explicit particle of a fracture scene: x, y in the periodic cell, the sphere
    between the walls (exact distances to the wall triangles)."""
    import numpy as np

    from coupling.fracture import wall_distances_m

    bad = [f"{axis} = {x:g} not in [0, {length:g}) (periodic)"
           for axis, x, length in zip("xy", pos[:2], (dom.length_x_m, dom.length_y_m),
                                      strict=True) if not 0.0 <= x < length]
    if not bad:
        g = dom.geometry
        zlo = float(g.lower_wall_z(pos[0], pos[1]))
        zhi = float(g.upper_wall_z(pos[0], pos[1]))
        dlo, dhi = wall_distances_m(g, np.array([pos]), reach_m=max(radius, 1e-300))
        if not zlo < pos[2] < zhi or dlo[0] < radius or dhi[0] < radius:
            bad.append(f"the sphere (z = {pos[2]:g}, radius {radius:g}) must lie between the "
                       f"walls (z from {zlo:g} to {zhi:g} at its x, y; distances "
                       f"{min(float(dlo[0]), radius):g} and {min(float(dhi[0]), radius):g})")
    if bad:
        p.add(path, "particle outside the fracture slot: " + "; ".join(bad))


def _check_packing_fits(p: _Problems, diameter: float, dom: FractureDomain) -> None:
    """The limits of :func:`coupling.fracture.pack_fracture`, reported up front."""
    from coupling.fracture import fluid_volume_m3

    g = dom.geometry
    if diameter >= g.min_gap_m:
        p.add("packing.diameter_m", f"must be smaller than the smallest wall gap "
              f"{g.min_gap_m:g} m of the domain, got {diameter:g}")
    lmin = min(dom.length_x_m, dom.length_y_m)
    if 3.0 * diameter > lmin:
        p.add("packing.diameter_m", f"must be <= min(length_x_m, length_y_m) / 3 = "
              f"{lmin / 3.0:g} (periodic neighbour lists), got {diameter:g}")
    share = math.pi * diameter ** 3 / 6.0 / fluid_volume_m3(g)
    if share > 0.01:
        p.add("packing.diameter_m", f"one sphere is {share:.4f} of the slot volume; at most "
              f"0.01 is allowed so rounding the sphere count keeps the solid fraction "
              f"within 0.005 of the target, got diameter {diameter:g}")


def _check_overlaps(p: _Problems, particles: Sequence[Particle]) -> None:
    """Explicit particles must not overlap (pairwise; explicit lists are short)."""
    for j in range(1, len(particles)):
        pj = particles[j]
        for i in range(j):
            pi = particles[i]
            dist = math.dist(pi.position_m, pj.position_m)
            reach = 0.5 * (pi.diameter_m + pj.diameter_m)
            if dist < reach:
                p.add(f"particles[{j}].position_m", f"overlaps particles[{i}] (centre "
                      f"distance {dist:.6g} m < sum of radii {reach:.6g} m)")


def _check_rayleigh(p: _Problems, s: Scene, dem_dt: float, fraction: float) -> None:
    """DEM step vs the Rayleigh time of the smallest, softest particle (cf. Eq. 13)."""
    candidates = [(pt.material, 0.5 * pt.diameter_m, pt.density_kg_m3) for pt in s.particles]
    if s.packing is not None and s.packing.diameter_m is not None:
        candidates.append((s.packing.material, 0.5 * s.packing.diameter_m,
                           s.packing.density_kg_m3))
    times = [s.materials[m].rayleigh_time_s(r, rho) for m, r, rho in candidates
             if m in s.materials]
    if not times:
        return
    t_r = min(times)
    if dem_dt > fraction * t_r:
        key = "dem.dt_s" if s.dem is not None and s.dem.dt_s is not None else "dem.substeps"
        p.add(key, f"the DEM time step {dem_dt:.4g} s is {dem_dt / t_r:.3g} of the smallest "
              f"particle Rayleigh time {t_r:.4g} s, above rayleigh_fraction_limit = "
              f"{fraction:g}; use more substeps (or a smaller dt_s)")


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


def _speed_estimate(s: Scene) -> float:
    """:func:`particle_speed_estimate` of the particles the scene file itself describes
    (``[[particles]]`` and a ``[packing]`` with ``diameter_m``; a packing read from
    ``state_path`` is not known before the driver loads it)."""
    bodies = [(pt.diameter_m, pt.density_kg_m3, pt.charge_c, math.hypot(*pt.velocity_m_s))
              for pt in s.particles]
    if s.packing is not None and s.packing.diameter_m is not None:
        bodies.append((s.packing.diameter_m, s.packing.density_kg_m3, s.packing.charge_c, 0.0))
    return particle_speed_estimate(s, bodies)


def particle_speed_estimate(s: Scene, bodies: Iterable[tuple[float, float, float, float]]
                            ) -> float:
    """Largest estimated particle speed [m/s] under the applied electric field.

    ``bodies`` are ``(diameter_m, density_kg_m3, charge_c, initial_speed_m_s)`` tuples.

    With a fluid: the periodic steady state of a free sphere driven by q E0 sin(w t),
    |U| = q E0 / sqrt(R^2 + w^2 M^2) (validation.md section 2, Landau & Lifshitz
    section 24), or the Stokes terminal speed q E0 / (6 pi mu a) for a static field;
    without a fluid the speed after one half period of free acceleration.  The start-up
    transient can exceed the steady amplitude (up to about twice, inertia-dominated),
    which the run-time Mach guard catches.
    """
    e0 = math.hypot(*s.electric.amplitude_n_c) if s.electric is not None else 0.0
    freq = s.electric.frequency_hz if s.electric is not None else 0.0
    omega = 2.0 * math.pi * freq
    rho_f = s.fluid.density_kg_m3 if s.fluid.enabled else None
    mu = s.fluid.viscosity_pa_s if s.fluid.enabled else None
    best = 0.0
    for diameter, rho_p, q, v0 in bodies:
        a = 0.5 * diameter
        f0 = abs(q) * e0
        m_p = 4.0 / 3.0 * math.pi * a ** 3 * rho_p
        if f0 == 0.0:
            u = 0.0
        elif rho_f is None or mu is None:
            u = f0 / (m_p * omega) * 2.0 if omega > 0 else math.inf
        elif omega == 0.0:
            u = f0 / (6.0 * math.pi * mu * a)
        else:
            delta = math.sqrt(2.0 * mu / rho_f / omega)
            r = 6.0 * math.pi * mu * a * (1.0 + a / delta)
            m_f = 4.0 / 3.0 * math.pi * a ** 3 * rho_f
            mass = m_p + 0.5 * m_f + 3.0 * math.pi * a ** 2 * rho_f * delta
            u = f0 / math.sqrt(r ** 2 + (omega * mass) ** 2)
        best = max(best, u, v0)
    return best


# --------------------------------------------------------------------------- parsing


def _suggest(key: str, allowed: Sequence[str]) -> str:
    close = difflib.get_close_matches(key, allowed, n=1)
    hint = f"did you mean {close[0]!r}?; " if close else ""
    return f"unknown key ({hint}allowed: {', '.join(allowed)})"


def _build(cls: type, data: Any, path: str, p: _Problems,
           skip: Sequence[str] = ()) -> Any:
    """Build section dataclass ``cls`` from a table, collecting every problem into ``p``."""
    if not isinstance(data, Mapping):
        p.add(path, f"must be a table (section), got {_show(data)}")
        return None
    fields_ = [f for f in dataclasses.fields(cls) if f.init]
    allowed = [f.name for f in fields_]
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key in skip:
            continue
        if key not in allowed:
            p.add(_join(path, str(key)), _suggest(str(key), allowed))
            continue
        kwargs[key] = tuple(value) if isinstance(value, list) else value
    missing = [f.name for f in fields_ if f.name not in kwargs
               and f.default is dataclasses.MISSING
               and f.default_factory is dataclasses.MISSING]
    for name in missing:
        p.add(_join(path, name), "missing (required)")
    if missing:
        return None
    try:
        return cls(**kwargs)
    except SceneError as err:
        p.items.extend(err.prefixed(path))
        return None


_TOP_KEYS = ("description", "domain", "fluid", "lattice", "particles", "packing", "materials",
             "dem", "fields", "coulomb", "biot_savart", "body_force", "run", "output")


def scene_from_dict(d: Mapping[str, Any], *, source: str | None = None) -> Scene:
    """Validate a nested dict (the parsed TOML) and build the :class:`Scene`.

    Parameters
    ----------
    d
        Top-level table: the sections of the module docstring.
    source
        Name for messages (e.g. the file).

    Raises
    ------
    SceneError
        Listing every problem found, each with its key path.
    """
    p = _Problems()
    if not isinstance(d, Mapping):
        raise SceneError([("", f"a scene must be a table (dict), got {_show(d)}")], source)
    for key in d:
        if key not in _TOP_KEYS:
            p.add(str(key), _suggest(str(key), _TOP_KEYS))
    parts: dict[str, Any] = {}
    blocked = False

    def section(name: str, cls: type, required: bool, path: str | None = None,
                table: Mapping[str, Any] | None = None) -> None:
        nonlocal blocked
        src = d if table is None else table
        path = path or name
        if name not in src:
            if required:
                p.add(path, "missing (required section)")
                blocked = True
            return
        obj = _build(cls, src[name], path, p)
        if obj is None:
            blocked = True
        else:
            parts[name] = obj

    # domain: the kind picks the dataclass
    dom = d.get("domain")
    if dom is None:
        p.add("domain", "missing (required section)")
        blocked = True
    elif not isinstance(dom, Mapping):
        p.add("domain", f"must be a table (section), got {_show(dom)}")
        blocked = True
    else:
        kind = dom.get("kind")
        if kind is None:
            p.add("domain.kind", f"missing (required: one of {', '.join(map(repr, _DOMAINS))})")
            blocked = True
        elif kind not in _DOMAINS:
            p.add("domain.kind", f"unknown option {kind!r} (allowed: "
                  f"{', '.join(map(repr, _DOMAINS))})")
            blocked = True
        else:
            obj = _build(_DOMAINS[kind], dom, "domain", p, skip=("kind",))
            blocked |= obj is None
            parts["domain"] = obj

    section("fluid", Fluid, True)
    section("lattice", Lattice, False)
    section("packing", Packing, False)
    section("dem", Dem, False)
    section("coulomb", Coulomb, False)
    section("biot_savart", BiotSavart, False)
    section("body_force", BodyForce, False)
    section("run", Run, True)
    section("output", Output, False)

    fields_ = d.get("fields", {})
    if not isinstance(fields_, Mapping):
        p.add("fields", f"must be a table (section), got {_show(fields_)}")
        blocked = True
    else:
        for key in fields_:
            if key not in ("electric", "magnetic"):
                p.add(f"fields.{key}", _suggest(str(key), ("electric", "magnetic")))
        section("electric", ElectricField, False, "fields.electric", fields_)
        section("magnetic", MagneticField, False, "fields.magnetic", fields_)

    particles: list[Particle] = []
    raw_particles = d.get("particles", [])
    if not isinstance(raw_particles, list | tuple):
        p.add("particles", f"must be an array of tables [[particles]], got "
              f"{_show(raw_particles)}")
        blocked = True
    else:
        for i, item in enumerate(raw_particles):
            obj = _build(Particle, item, f"particles[{i}]", p)
            if obj is None:
                blocked = True
            else:
                particles.append(obj)

    materials: dict[str, Material] = {}
    raw_materials = d.get("materials", {})
    if not isinstance(raw_materials, Mapping):
        p.add("materials", f"must be a table of [materials.NAME] tables, got "
              f"{_show(raw_materials)}")
        blocked = True
    else:
        for name, item in raw_materials.items():
            obj = _build(Material, item, f"materials.{name}", p)
            if obj is None:
                blocked = True
            else:
                materials[str(name)] = obj

    description = d.get("description", "")
    if not isinstance(description, str):
        p.add("description", f"must be a string, got {_show(description)}")
        blocked = True

    if not blocked:
        try:
            scene = Scene(particles=tuple(particles), materials=materials,
                          description=description, **parts)
        except SceneError as err:
            p.items.extend(err.problems)
        else:
            if not p.items:
                return scene
    raise SceneError(p.items, source)


def load_scene(path: str | Path) -> Scene:
    """Read and validate a TOML scene file.

    Raises
    ------
    SceneError
        If the file is not valid TOML or the scene is invalid (every problem listed).
    OSError
        If the file cannot be read.
    """
    path = Path(path)
    text = path.read_text(encoding="utf-8")
    return scene_from_toml(text, source=str(path))


def scene_from_toml(text: str, *, source: str | None = None) -> Scene:
    """Parse and validate TOML text (see :func:`scene_from_dict`)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise SceneError([("", f"not valid TOML: {err}")], source) from None
    return scene_from_dict(data, source=source)


def bundled_scene_names() -> list[str]:
    """Names of the scenes shipped in ``coupling/scenes`` (without ``.toml``)."""
    folder = resources.files("coupling") / "scenes"
    return sorted(e.name[:-5] for e in folder.iterdir() if e.name.endswith(".toml"))


def bundled_scene_text(name: str = "default") -> str:
    """TOML text of a bundled scene.

    Raises
    ------
    ValueError
        For an unknown name (the message lists the bundled names).
    """
    names = bundled_scene_names()
    if not isinstance(name, str) or name not in names:
        raise ValueError(f"unknown bundled scene {name!r} (bundled: {', '.join(names)})")
    return (resources.files("coupling") / "scenes" / f"{name}.toml").read_text(encoding="utf-8")


def bundled_scene(name: str = "default") -> Scene:
    """Load a scene shipped with emlbdem (``coupling/scenes/<name>.toml``)."""
    return scene_from_toml(bundled_scene_text(name), source=f"bundled scene {name!r}")
