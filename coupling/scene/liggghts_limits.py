"""Limits LIGGGHTS 3.8 enforces on the decks a scene is run with, checked before it runs.

A LIGGGHTS ``ERROR`` ends the process (see :mod:`coupling.liggghts`), so everything the
bundled decks (``liggghts_inputs/box.in``, ``fracture_run.in``, ``fracture_pack.in``)
would be refused for is refused here first, with the scene's key path.  The limits are
those of LIGGGHTS-PUBLIC's sources for the styles the decks use:

* materials (``fix property/global``, ``src/global_properties.cpp``): Young's modulus
  >= 5e6 Pa in SI units ("youngsModulus >= 5e6 required", unless ``soft_particles``; the
  decks set ``hard_particles yes``, which lifts the 1e9 Pa ceiling), ``0 <= poissonsRatio
  <= 0.5``, ``0.05 < coefficientRestitution <= 1``; friction is not checked there and
  the scene asks for >= 0 (:func:`coupling.scene.sections.material_problems`);
* neighbour bins (``neighbor <skin> bin``, ``src/neighbor.cpp`` ``setup_bins``): bins of
  half the neighbour cut-off ``2 r_max + skin`` over the box, plus the ghost layers,
  at most ``INT_MAX`` ("Too many neighbor bins");
* neighbours per particle (``neigh_modify one``, default 2000): particles within the cut
  -off of one particle ("Neighbor list overflow"), and wall triangles within
  ``r + skin`` of one particle ("mesh neighbor list overflow", fracture walls).

The STL walls of a fracture slot always lie inside the DEM box
(:attr:`coupling.fracture.FractureGeometry.dem_box_z_m`), which LIGGGHTS also requires.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

from coupling.scene.estimates import SKIN_MAX_FRACTION, SKIN_MIN_FRACTION

__all__ = [
    "LIGGGHTS_MAX_BINS",
    "LIGGGHTS_MAX_NEIGHBOURS",
    "dem_box_m",
    "mesh_neighbour_bound",
    "neighbour_bins",
    "particle_neighbour_problem",
    "skin_bounds_m",
]

#: Largest bin count of LIGGGHTS' neighbour binning (``MAXSMALLINT``, a C ``int``).
LIGGGHTS_MAX_BINS = 2**31 - 1
#: Neighbours one particle may have (``neigh_modify one``, LIGGGHTS' default).
LIGGGHTS_MAX_NEIGHBOURS = 2000
#: Bins LIGGGHTS adds on each axis beyond the box: a ghost cut-off (two half-cut-off bins)
#: and one stencil bin on each side, and one for rounding.
_GHOST_BINS = 7


def neighbour_bins(box_m: Sequence[float], max_diameter_m: float, skin_m: float) -> int:
    """Bins of LIGGGHTS' neighbour binning for a box of lengths ``box_m`` [m]: cells of
    half the cut-off ``max_diameter_m + skin_m`` (at least one per axis), plus the ghost
    and stencil layers, multiplied over the three axes (an upper bound of its count)."""
    size = 0.5 * (max_diameter_m + skin_m)
    return math.prod(max(1, int(length / size)) + _GHOST_BINS for length in box_m)


def mesh_neighbour_bound(radius_m: float, skin_m: float, spacing_m: Sequence[float]) -> int:
    """Upper bound of the wall triangles within ``radius + skin`` of one particle centre,
    for a triangulated height field of vertex spacing ``(cx, cy)`` (two triangles per
    cell): the cells a square of side ``2 (radius + skin)`` overlaps."""
    reach = radius_m + skin_m
    cells = [math.ceil(2.0 * reach / c) + 1 for c in spacing_m]
    return 2 * cells[0] * cells[1]


def particle_neighbour_problem(positions_m: np.ndarray, diameters_m: np.ndarray,
                               skin_m: float, extent_m: Sequence[float],
                               periodic: Sequence[bool]) -> str | None:
    """Why a particle would have more than :data:`LIGGGHTS_MAX_NEIGHBOURS` neighbours in
    LIGGGHTS' list (particles within ``d_max + skin`` of it), or None.

    Spheres of one size cannot get near the limit; only the largest particles of a
    polydisperse set can, so the k-d tree counts run only with a size ratio above 2."""
    d = np.asarray(diameters_m, dtype=float)
    if len(d) <= LIGGGHTS_MAX_NEIGHBOURS or d.max() <= 2.0 * d.min():
        return None
    pos = np.asarray(positions_m, dtype=float)
    cut = float(d.max()) + skin_m
    per = np.asarray(periodic, dtype=bool)
    ext = np.asarray(extent_m, dtype=float)
    shifted = pos.copy()
    box = np.empty(3)
    for a in range(3):
        if per[a]:
            shifted[:, a] = np.mod(shifted[:, a], ext[a])
            shifted[:, a][shifted[:, a] >= ext[a]] = 0.0
            box[a] = ext[a]
        else:
            shifted[:, a] -= shifted[:, a].min()
            box[a] = shifted[:, a].max() + 2.0 * cut + 1.0
    counts = cKDTree(shifted, boxsize=box).query_ball_point(shifted, cut, return_length=True)
    worst = int(np.argmax(counts))
    if counts[worst] - 1 <= LIGGGHTS_MAX_NEIGHBOURS:
        return None
    return (f"particles[{worst}] has {counts[worst] - 1} particles within LIGGGHTS' "
            f"neighbour cut-off d_max + skin = {cut:.4g} m, more than its limit of "
            f"{LIGGGHTS_MAX_NEIGHBOURS} (neigh_modify one); use sizes closer together")


def skin_bounds_m(min_diameter_m: float) -> tuple[float, float]:
    """The smallest and largest neighbour skin the driver may choose [m]
    (:func:`coupling.scene.neighbor_skin_m`)."""
    return SKIN_MIN_FRACTION * min_diameter_m, SKIN_MAX_FRACTION * min_diameter_m


def dem_box_m(domain: object) -> tuple[float, float, float]:
    """Lengths [m] of the DEM box of a scene domain: the box itself, or a fracture slot's
    periodic cell times :attr:`~coupling.fracture.FractureGeometry.dem_box_z_m`."""
    geometry = getattr(domain, "geometry", None)
    if geometry is None:
        lx, ly, lz = domain.extent_m  # type: ignore[attr-defined]
        return (lx, ly, lz)
    zlo, zhi = geometry.dem_box_z_m
    return (geometry.lx_m, geometry.ly_m, zhi - zlo)
