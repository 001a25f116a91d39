"""The scene's domains: a closed or partly periodic box, and a fracture slot (the
``[domain]`` section, picked by its ``kind``; see :mod:`coupling.scene.sections`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

from coupling.fracture import FractureGeometry
from coupling.scene.errors import SceneError, _floatify, _Problems, _set, _show

__all__ = ["DOMAINS", "OMIT_DEFAULT", "BoxDomain", "FractureDomain", "Vector",
           "domain_from_geometry", "geometry_from_domain"]

Vector = tuple[float, float, float]

#: ``metadata`` of a section field that :meth:`coupling.scene.Scene.to_dict` leaves out
#: while it holds its default (keys added to a section after scenes were hashed: the
#: scenes that do not use them keep their dict, and so their sweep point hashes).
OMIT_DEFAULT = {"omit_default": True}


@dataclass(frozen=True)
class BoxDomain:
    """A cuboid box: each axis bounded by two no-slip walls (half-way bounce-back on the
    faces, LIGGGHTS plane walls), or periodic (``periodic``).

    A box periodic on all axes holds a suspension in bulk (no walls at all): the lattice
    streams across the faces, LIGGGHTS uses ``boundary p``, the IMB footprints wrap and
    the pair EM forces take the minimum image (which needs ``coulomb.cutoff_m`` at most
    half the shortest periodic length).  The wall names (for wall-force output) are
    ``xlo, xhi, ylo, yhi, zlo, zhi``, less those of the periodic axes.
    """

    KIND: ClassVar[str] = "box"

    size_m: Vector
    """Box edge lengths ``[Lx, Ly, Lz]`` [m]; each a whole number of ``lattice.dx_m``."""
    wall_material: str | None = None
    """Name of the ``[materials.NAME]`` entry of the walls; required when there are
    particles."""
    periodic: tuple[bool, bool, bool] = field(default=(False, False, False),
                                              metadata=OMIT_DEFAULT)
    """Whether x, y, z are periodic ``[px, py, pz]`` (default: walls on every axis)."""

    def __post_init__(self) -> None:
        p = _Problems()
        if p.vector("size_m", self.size_m, positive=True):
            _floatify(self, (), ("size_m",))
        p.string("wall_material", self.wall_material, optional=True)
        flags = self.periodic
        if (not isinstance(flags, tuple | list) or len(flags) != 3
                or not all(isinstance(f, bool) for f in flags)):
            p.add("periodic", f"must be 3 booleans [px, py, pz], got {_show(flags)}")
        else:
            _set(self, "periodic", tuple(flags))
        p.raise_if_any()

    @property
    def extent_m(self) -> Vector:
        """Bounding lengths ``(Lx, Ly, Lz)`` [m] of the lattice / DEM box."""
        return self.size_m

    @property
    def wall_names(self) -> tuple[str, ...]:
        """Names of the walls, in the order used for wall-force output."""
        return tuple(name for axis, per in zip("xyz", self.periodic, strict=True)
                     if not per for name in (f"{axis}lo", f"{axis}hi"))


@dataclass(frozen=True)
class FractureDomain:
    """A fracture slot: periodic in x and y, bounded by rough lower and upper walls in z.

    The convention is the one of :class:`coupling.fracture.FractureGeometry` (the
    geometry is built from these fields by :func:`geometry_from_domain` and kept in
    :attr:`geometry`):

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


#: The domain dataclass of each ``[domain] kind``.
DOMAINS: dict[str, type] = {BoxDomain.KIND: BoxDomain, FractureDomain.KIND: FractureDomain}


def geometry_from_domain(domain: FractureDomain) -> FractureGeometry:
    """The slot geometry of a scene's fracture domain (same walls, same frame).

    ``length_x_m, length_y_m, aperture_m, roughness_amplitude_m (RMS),
    correlation_length_m, surface_nx, surface_ny, seed, wall_correlation`` map one to one
    onto ``lx_m, ly_m, aperture_m, amplitude_m, correlation_m, nx_surface, ny_surface,
    seed, wall_correlation``.

    Raises
    ------
    TypeError
        ``domain`` is not a :class:`FractureDomain`.
    ValueError
        From :class:`FractureGeometry` (e.g. generated walls that touch).
    """
    if not isinstance(domain, FractureDomain):
        raise TypeError(f"domain must be a coupling.scene.FractureDomain, got "
                        f"{type(domain).__name__}")
    return FractureGeometry(
        lx_m=domain.length_x_m, ly_m=domain.length_y_m, aperture_m=domain.aperture_m,
        amplitude_m=domain.roughness_amplitude_m, correlation_m=domain.correlation_length_m,
        nx_surface=domain.surface_nx, ny_surface=domain.surface_ny, seed=domain.seed,
        wall_correlation=domain.wall_correlation)


def domain_from_geometry(geometry: FractureGeometry,
                         wall_material: str | None = None) -> FractureDomain:
    """The scene domain of a :class:`FractureGeometry` (inverse of :func:`geometry_from_domain`)."""
    if not isinstance(geometry, FractureGeometry):
        raise TypeError(f"geometry must be a FractureGeometry, got {type(geometry).__name__}")
    return FractureDomain(
        length_x_m=geometry.lx_m, length_y_m=geometry.ly_m, aperture_m=geometry.aperture_m,
        roughness_amplitude_m=geometry.amplitude_m, correlation_length_m=geometry.correlation_m,
        seed=geometry.seed, surface_nx=geometry.nx_surface, surface_ny=geometry.ny_surface,
        wall_correlation=geometry.wall_correlation, wall_material=wall_material)
