"""Where a scene's explicit particles are: inside the box or between the fracture walls, and
clear of one another.

The checks take every particle at once as arrays, so a scene of N particles costs
O(N log N): overlaps come from a k-d tree (:class:`scipy.spatial.cKDTree`, periodic axes
through its ``boxsize``), the walls of a fracture slot from one vectorised
:func:`coupling.fracture.wall_distances_m` call.  Each returns ``(key_path, message)``
problems in particle order; past :data:`MAX_LISTED` problems of one kind the rest are
counted in one last line instead of listed.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

from coupling.fracture import wall_distances_m

__all__ = ["MAX_LISTED", "inside_box_problems", "inside_slot_problems", "overlap_problems"]

#: Problems of one kind listed one by one; the rest are counted in a last line.
MAX_LISTED = 10

Problems = list[tuple[str, str]]


def _capped(items: Problems, what: str) -> Problems:
    if len(items) <= MAX_LISTED:
        return items
    rest = len(items) - MAX_LISTED
    return items[:MAX_LISTED] + [("particles", f"{rest} more {what} not listed")]


def inside_box_problems(index: Sequence[int], positions_m: np.ndarray, radii_m: np.ndarray,
                        extent_m: Sequence[float], periodic: Sequence[bool]) -> Problems:
    """Particles not inside ``[0, L)`` on the periodic axes or with the whole sphere inside
    ``[r, L - r]`` on the others (a centre outside the box, or a sphere cutting a wall).

    Parameters
    ----------
    index : the particles' indices in ``[[particles]]`` (for the key paths), length n.
    positions_m : centres [m], shape (n, 3).
    radii_m : radii [m], shape (n,).
    extent_m, periodic : the domain's lengths [m] and periodic axes (x, y, z).
    """
    pos = np.asarray(positions_m, dtype=float).reshape(-1, 3)
    r = np.asarray(radii_m, dtype=float)
    ext = np.asarray(extent_m, dtype=float)
    per = np.asarray(periodic, dtype=bool)
    bad_per = per & ~((pos >= 0.0) & (pos < ext))
    bad_wall = ~per & ~((pos >= r[:, None]) & (pos <= ext - r[:, None]))
    items: Problems = []
    for k in np.flatnonzero((bad_per | bad_wall).any(axis=1)):
        parts = []
        for axis in range(3):
            x, length = pos[k, axis], ext[axis]
            if bad_per[k, axis]:
                parts.append(f"{'xyz'[axis]} = {x:g} not in [0, {length:g}) (periodic)")
            elif bad_wall[k, axis]:
                parts.append(f"{'xyz'[axis]} = {x:g} not in [r, L - r] = [{r[k]:g}, "
                             f"{length - r[k]:g}]")
        items.append((f"particles[{index[k]}].position_m",
                      "particle outside the domain: " + "; ".join(parts)))
    return _capped(items, "particles outside the domain")


def inside_slot_problems(index: Sequence[int], positions_m: np.ndarray, radii_m: np.ndarray,
                         geometry: object) -> Problems:
    """Particles of a fracture slot with x, y outside the periodic cell ``[0, L)`` or a
    sphere not between the walls (exact distances to the wall triangles).

    Parameters
    ----------
    index, positions_m, radii_m : as for :func:`inside_box_problems`.
    geometry : the domain's :class:`coupling.fracture.FractureGeometry`.
    """
    g = geometry
    pos = np.asarray(positions_m, dtype=float).reshape(-1, 3)
    r = np.asarray(radii_m, dtype=float)
    cell = np.array([g.lx_m, g.ly_m])
    bad_xy = ~((pos[:, :2] >= 0.0) & (pos[:, :2] < cell))
    ok = ~bad_xy.any(axis=1)
    zlo = np.full(len(pos), np.nan)
    zhi = np.full(len(pos), np.nan)
    dlo = np.full(len(pos), np.inf)
    dhi = np.full(len(pos), np.inf)
    if ok.any():
        inner = pos[ok]
        zlo[ok] = g.lower_wall_z(inner[:, 0], inner[:, 1])
        zhi[ok] = g.upper_wall_z(inner[:, 0], inner[:, 1])
        reach = max(float(r[ok].max()), 1e-300)
        dlo[ok], dhi[ok] = wall_distances_m(g, inner, reach_m=reach)
    bad_z = ok & ~((zlo < pos[:, 2]) & (pos[:, 2] < zhi) & (dlo >= r) & (dhi >= r))
    items: Problems = []
    for k in np.flatnonzero(bad_xy.any(axis=1) | bad_z):
        parts = [f"{axis} = {pos[k, a]:g} not in [0, {cell[a]:g}) (periodic)"
                 for a, axis in enumerate("xy") if bad_xy[k, a]]
        if bad_z[k]:
            parts.append(f"the sphere (z = {pos[k, 2]:g}, radius {r[k]:g}) must lie between "
                         f"the walls (z from {zlo[k]:g} to {zhi[k]:g} at its x, y; distances "
                         f"{min(dlo[k], r[k]):g} and {min(dhi[k], r[k]):g})")
        items.append((f"particles[{index[k]}].position_m",
                      "particle outside the fracture slot: " + "; ".join(parts)))
    return _capped(items, "particles outside the fracture slot")


def overlap_problems(index: Sequence[int], positions_m: np.ndarray, radii_m: np.ndarray,
                     extent_m: Sequence[float], periodic: Sequence[bool]) -> Problems:
    """Pairs of particles closer than the sum of their radii (minimum image on the periodic
    axes), each reported at the later particle of the pair.

    A k-d tree finds every pair within twice the largest radius, O(N log N); the exact
    test ``|x_i - x_j| < r_i + r_j`` is then made on those pairs.  Positions on a periodic
    axis must lie in ``[0, L)`` (:func:`inside_box_problems` reports the others; they are
    wrapped here).
    """
    pos = np.asarray(positions_m, dtype=float).reshape(-1, 3)
    r = np.asarray(radii_m, dtype=float)
    if len(pos) < 2:
        return []
    ext = np.asarray(extent_m, dtype=float)
    per = np.asarray(periodic, dtype=bool)
    cut = 2.0 * float(r.max())
    # cKDTree takes a box on every axis or none: a non-periodic axis gets a box longer
    # than the particles' spread plus the cut-off, so that no image pair is closer than it
    shifted = pos.copy()
    box = np.empty(3)
    for a in range(3):
        if per[a]:
            shifted[:, a] = np.mod(shifted[:, a], ext[a])
            shifted[:, a][shifted[:, a] >= ext[a]] = 0.0  # mod rounding up to L itself
            box[a] = ext[a]
        else:
            lo = shifted[:, a].min()
            shifted[:, a] -= lo
            box[a] = shifted[:, a].max() + 2.0 * cut + 1.0
    pairs = cKDTree(shifted, boxsize=box).query_pairs(cut, output_type="ndarray")
    if not len(pairs):
        return []
    i, j = pairs.min(axis=1), pairs.max(axis=1)
    d = pos[j] - pos[i]
    d[:, per] -= ext[per] * np.round(d[:, per] / ext[per])
    dist = np.sqrt((d * d).sum(axis=1))
    reach = r[i] + r[j]
    hit = dist < reach
    order = np.lexsort((i[hit], j[hit]))
    items = [(f"particles[{index[jj]}].position_m",
              (f"overlaps particles[{index[ii]}] (centre distance {dd:.6g} m < sum of radii "
               f"{rr:.6g} m)"))
             for ii, jj, dd, rr in zip(i[hit][order], j[hit][order], dist[hit][order],
                                       reach[hit][order], strict=True)]
    return _capped(items, "overlapping pairs")
