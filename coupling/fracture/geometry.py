"""The fracture slot's geometry: two rough periodic walls, their volume, distances, lattice.

:class:`FractureGeometry` builds the lower and upper walls (:mod:`coupling.fracture.surfaces`)
and checks that they never touch; :func:`fluid_volume_m3` and :func:`wall_distances_m` measure
the slot, :func:`lattice_frame` and :func:`solid_mask` place the lattice Boltzmann grid and
its rock mask on it (the same triangles as the STL meshes of the DEM).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from coupling.fracture.surfaces import (
    _check_surface_args,
    _distance_to_surface,
    _interpolate,
    _unit_rough_field,
    rough_surface,
    write_surface_stl,
)
from lbm import arguments

__all__ = [
    "FractureGeometry",
    "default_fracture_geometry",
    "fluid_volume_m3",
    "lattice_frame",
    "solid_mask",
    "wall_distances_m",
]

#: Aperture must exceed ``_APERTURE_SIGMAS`` times the RMS roughness (3 sigma per wall).
_APERTURE_SIGMAS = 6.0


# ---------------------------------------------------------------------------------------------
# Geometry
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class FractureGeometry:
    """A periodic slot between two rough walls (Leonardi et al. 2016, Sec. 4, Fig. 5).

    Lower wall ``z = h_lo(x, y)``, upper wall ``z = aperture_m + h_hi(x, y)``, both periodic
    over ``[0, lx_m) x [0, ly_m)``, piecewise linear on the triangulation described in the
    docstring of :mod:`coupling.fracture`.  The surfaces are generated (deterministically
    from ``seed``) in ``__post_init__``, which also validates every field.
    """

    #: Periodic length along x [m].
    lx_m: float
    #: Periodic length along y [m].
    ly_m: float
    #: Mean wall separation [m]; must exceed 6 x ``amplitude_m`` (3 sigma per wall) and the
    #: generated walls must not touch anywhere.
    aperture_m: float
    #: RMS roughness of each wall [m] (0 for flat walls).
    amplitude_m: float
    #: Correlation length of the roughness [m] (autocorrelation exp(-r^2 / l^2)).
    correlation_m: float
    #: Vertices of each wall along x (>= 4).
    nx_surface: int
    #: Vertices of each wall along y (>= 4).
    ny_surface: int
    #: Seed of the surfaces (>= 0): the lower wall is ``rough_surface(..., seed)``.
    seed: int
    #: Correlation coefficient of ``h_hi`` with ``h_lo`` in [-1, 1]: 0 independent walls,
    #: 1 parallel (mated) walls of constant gap, -1 mirror-image walls.  Exact: the
    #: independent part is orthogonalised against ``h_lo`` and rescaled.
    wall_correlation: float = 0.0
    #: Vertex heights of the lower wall ``h_lo`` [m], shape (ny_surface, nx_surface).
    lower_heights_m: np.ndarray = field(init=False, repr=False, compare=False)
    #: Vertex heights ``h_hi`` of the upper wall about ``aperture_m`` [m], same shape.
    upper_heights_m: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        nx, ny, lx, ly, amp, corr, seed = _check_surface_args(
            self.nx_surface, self.ny_surface, self.lx_m, self.ly_m, self.amplitude_m,
            self.correlation_m, self.seed)
        aperture = arguments.real("aperture_m", self.aperture_m, gt=0)
        rho = arguments.real("wall_correlation", self.wall_correlation)
        if not -1.0 <= rho <= 1.0:
            raise ValueError(f"wall_correlation must be in [-1, 1], got {rho!r}")
        if aperture <= _APERTURE_SIGMAS * amp:
            raise ValueError(
                f"aperture_m must exceed {_APERTURE_SIGMAS:g} x amplitude_m = "
                f"{_APERTURE_SIGMAS * amp!r} (3 RMS heights per wall), got {aperture!r}")
        for name, value in (("lx_m", lx), ("ly_m", ly), ("aperture_m", aperture),
                            ("amplitude_m", amp), ("correlation_m", corr),
                            ("nx_surface", nx), ("ny_surface", ny), ("seed", seed),
                            ("wall_correlation", rho)):
            object.__setattr__(self, name, value)
        if amp == 0.0:
            lo = np.zeros((ny, nx))
            hi = np.zeros((ny, nx))
        else:
            lo = rough_surface(nx, ny, lx, ly, amp, corr, seed)
            g = _unit_rough_field(np.random.default_rng([seed, 1]), nx, ny, lx, ly, corr)
            u = lo / amp  # unit RMS, zero mean
            g = g - np.mean(g * u) * u  # orthogonal to h_lo
            g /= np.sqrt(np.mean(g**2))
            hi = amp * (rho * u + math.sqrt(max(0.0, 1.0 - rho * rho)) * g)
        lo.setflags(write=False)
        hi.setflags(write=False)
        object.__setattr__(self, "lower_heights_m", lo)
        object.__setattr__(self, "upper_heights_m", hi)
        gap = self.min_gap_m
        if gap <= 0.0:
            raise ValueError(
                f"the walls generated with seed {seed} touch (minimum gap {gap!r} m); "
                f"increase aperture_m ({aperture!r}) or reduce amplitude_m ({amp!r})")

    # -- derived quantities ---------------------------------------------------------------
    @property
    def lower_z_m(self) -> np.ndarray:
        """Vertex z of the lower wall [m], shape (ny_surface, nx_surface)."""
        return self.lower_heights_m

    @property
    def upper_z_m(self) -> np.ndarray:
        """Vertex z of the upper wall [m], shape (ny_surface, nx_surface)."""
        return self.aperture_m + self.upper_heights_m

    @property
    def min_gap_m(self) -> float:
        """Smallest vertical wall separation [m] (exact: both walls are linear on the same
        triangles, so the minimum is at a vertex)."""
        return float(np.min(self.upper_z_m - self.lower_z_m))

    @property
    def dem_box_z_m(self) -> tuple[float, float]:
        """z range of the DEM box [m]: the walls' extent plus a quarter aperture each side,
        so every mesh triangle lies strictly inside the box."""
        margin = 0.25 * self.aperture_m
        return (float(self.lower_z_m.min()) - margin, float(self.upper_z_m.max()) + margin)

    def lower_wall_z(self, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
        """Lower wall height at (x, y) [m] (any broadcastable shapes, periodic)."""
        return _interpolate(self.lower_z_m, self.lx_m, self.ly_m, x_m, y_m)

    def upper_wall_z(self, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
        """Upper wall height at (x, y) [m] (any broadcastable shapes, periodic)."""
        return _interpolate(self.upper_z_m, self.lx_m, self.ly_m, x_m, y_m)

    def write_stl(self, directory: str | os.PathLike[str]) -> tuple[Path, Path]:
        """Write ``lower.stl`` (normals +z) and ``upper.stl`` (normals -z) into a directory."""
        d = Path(directory)
        lower = write_surface_stl(d / "lower.stl", self.lower_z_m, self.lx_m, self.ly_m,
                                  normal_up=True, name="lower")
        upper = write_surface_stl(d / "upper.stl", self.upper_z_m, self.lx_m, self.ly_m,
                                  normal_up=False, name="upper")
        return lower, upper

    def parameters(self) -> dict[str, float | int]:
        """The constructor arguments (what :func:`load_packed_state` needs to rebuild it)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.init}


def default_fracture_geometry() -> FractureGeometry:
    """The documented default slot of the fracture scene (see :mod:`coupling.fracture`)."""
    return FractureGeometry(lx_m=1.0e-3, ly_m=1.0e-3, aperture_m=5.0e-4, amplitude_m=2.5e-5,
                            correlation_m=2.0e-4, nx_surface=25, ny_surface=25, seed=2016,
                            wall_correlation=0.0)


def fluid_volume_m3(geometry: FractureGeometry) -> float:
    """Volume between the walls [m^3].

    Integral of ``z_up - z_lo`` over the periodic cell.  Both walls are linear on the same
    triangles; integrating over the triangulation gives every vertex the weight
    ``lx ly / (nx ny)`` (each vertex is a corner of six triangles of area ``A/2`` with
    weight 1/3), so the integral is the vertex mean of the gap times ``lx ly`` -- exactly
    ``aperture_m lx_m ly_m`` for the zero-mean height fields, up to round-off.
    """
    if not isinstance(geometry, FractureGeometry):
        raise TypeError(f"geometry must be a FractureGeometry, got {type(geometry).__name__}")
    gap = geometry.upper_z_m - geometry.lower_z_m
    return float(np.mean(gap)) * geometry.lx_m * geometry.ly_m


def wall_distances_m(geometry: FractureGeometry, points_m: np.ndarray,
                     reach_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Distances from points to the lower and upper walls [m].

    Exact Euclidean distances to the triangulated periodic walls where they are below
    ``reach_m``; values >= ``reach_m`` are lower bounds only.

    Parameters
    ----------
    geometry : FractureGeometry
    points_m : numpy.ndarray
        Points (x, y, z) [m], shape (n, 3); x and y may lie outside the periodic cell.
    reach_m : float
        Largest distance of interest [m] (> 0).

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        Distances to the lower and the upper wall, each shape (n,).
    """
    pts = np.asarray(points_m, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points_m must have shape (n, 3), got {pts.shape}")
    reach = arguments.real("reach_m", reach_m, gt=0)
    lo = _distance_to_surface(geometry.lower_z_m, geometry.lx_m, geometry.ly_m, pts, reach)
    hi = _distance_to_surface(geometry.upper_z_m, geometry.lx_m, geometry.ly_m, pts, reach)
    return lo, hi


# ---------------------------------------------------------------------------------------------
# Lattice Boltzmann voxel mask
# ---------------------------------------------------------------------------------------------

def lattice_frame(geometry: FractureGeometry, dx_m: float,
                  solid_layers: int = 1) -> tuple[tuple[int, int, int], tuple[float, float, float]]:
    """Grid shape ``(nz, ny, nx)`` and SI origin ``(x0, y0, z0)`` [m] of the fracture lattice.

    x and y span the periodic cell exactly (``lx_m`` and ``ly_m`` must be integer multiples
    of ``dx_m``).  In z the grid starts ``solid_layers`` spacings below the lowest point of
    the lower wall and ends at least that far above the highest point of the upper wall, so
    its first and last ``solid_layers`` node layers are solid everywhere.  Node ``(k, j, i)``
    is at ``origin + ((i + 1/2) dx, (j + 1/2) dx, (k + 1/2) dx)`` (layout of :mod:`lbm`).
    """
    if not isinstance(geometry, FractureGeometry):
        raise TypeError(f"geometry must be a FractureGeometry, got {type(geometry).__name__}")
    dx = arguments.real("dx_m", dx_m, gt=0)
    layers = arguments.integer("solid_layers", solid_layers, ge=1)
    counts = []
    for name, length in (("lx_m", geometry.lx_m), ("ly_m", geometry.ly_m)):
        n = round(length / dx)
        if n < 2 or abs(n * dx - length) > 1e-9 * length:
            raise ValueError(
                f"{name} = {length!r} must be an integer multiple (>= 2) of dx_m = {dx!r} "
                f"for a periodic lattice; got {length / dx!r} spacings")
        counts.append(n)
    z0 = float(geometry.lower_z_m.min()) - layers * dx
    nz = math.ceil((float(geometry.upper_z_m.max()) - z0) / dx - 1e-12) + layers
    return (nz, counts[1], counts[0]), (0.0, 0.0, z0)


def solid_mask(geometry: FractureGeometry, dx_m: float, solid_layers: int = 1) -> np.ndarray:
    """Voxel mask of the rock for the lattice Boltzmann solver.

    Parameters
    ----------
    geometry : FractureGeometry
    dx_m : float
        Lattice spacing [m]; ``lx_m`` and ``ly_m`` must be integer multiples of it.
    solid_layers : int
        Solid node layers guaranteed below and above the walls (>= 1), see
        :func:`lattice_frame` for the grid's shape and origin.

    Returns
    -------
    numpy.ndarray
        bool, shape ``(nz, ny, nx)`` (``[z, y, x]``): True where the node centre lies strictly
        below the lower wall or strictly above the upper wall (the same triangulated
        surfaces as the STL files).
    """
    (nz, ny, nx), (x0, y0, z0) = lattice_frame(geometry, dx_m, solid_layers)
    dx = float(dx_m)
    xc = x0 + (np.arange(nx) + 0.5) * dx
    yc = y0 + (np.arange(ny) + 0.5) * dx
    zc = z0 + (np.arange(nz) + 0.5) * dx
    gx, gy = np.meshgrid(xc, yc)  # (ny, nx)
    zlo = geometry.lower_wall_z(gx, gy)
    zhi = geometry.upper_wall_z(gx, gy)
    z = zc[:, None, None]
    return (z < zlo[None]) | (z > zhi[None])

