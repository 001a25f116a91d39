"""Footprints: the solid fraction of each sphere at the nodes it touches.

Leonardi et al. (2016), Sec. 2.3, Fig. 2: the fraction eps_d of a node's cell that
particle ``d`` covers, from which the weights of Eqs. 15-16 (:mod:`lbm.imb.tables`) and
the collision of Eq. 14 (:mod:`lbm.imb.step`) follow.  Lattice units (node ``(k, j, i)``
at ``(i + 1/2, j + 1/2, k + 1/2)``).

Entry slots
-----------
Particle ``p`` owns a fixed slot of :func:`footprint_capacity` (radius) *entries* from
``offsets[p]`` (``offsets[n]`` is the total); the first ``counts[p]`` hold its footprint
in (k, j, i) order: ``entry_node`` (flat node index ``(k * ny + j) * nx + i``) and
``entry_eps`` (eps_d in (0, 1]).  ``entry_ijk[3, :]`` holds each entry's ``(i, j, k)``
(:func:`entry_coordinates`, decoded once per re-map, so that the per-step kernels do no
integer division).

The grid bundle
---------------
The kernels here take the grid as one tuple ``grid = (nx, ny, nz, px, py, pz)``: its
size in nodes and its periodic axes.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

#: Solid-fraction estimates: n^3 sub-points per cell, or the linear distance estimate.
SOLID_FRACTION_METHODS: tuple[str, ...] = ("subcell", "distance")


def footprint_capacity(radius: float) -> int:
    """Upper bound on the number of nodes a sphere of ``radius`` (lattice units) touches."""
    side = footprint_width(radius)
    return side * side * side


def footprint_width(radius: float) -> int:
    """Most node indices a sphere of ``radius`` spans along one axis: ceil(2 r) + 1."""
    return int(np.ceil(2.0 * radius)) + 1


@njit(cache=True, inline="always")
def _wrap(i: int, n: int) -> int:
    """``i`` modulo ``n`` (for any integer ``i``)."""
    if i < 0:
        return i + n * ((-i + n - 1) // n)
    if i >= n:
        return i - n * (i // n)
    return i


@njit(cache=True, inline="always")
def _index(ii: int, n: int, periodic: bool) -> int:
    """Node index of ``ii`` on an axis of ``n`` nodes: wrapped on a periodic axis, -1
    beyond a wall face."""
    if periodic:
        return _wrap(ii, n)
    return ii if 0 <= ii < n else -1


@njit(cache=True, inline="always")
def _cell_row(kk, jj, center, grid):
    """Row ``(kk, jj)`` (z, y) of cells of a sphere's box: ``(k, j, dz, dy)``, its node
    indices (:func:`_index`, -1 beyond a wall face) and the offsets ``dz = kk + 1/2 - cz``,
    ``dy = jj + 1/2 - cy`` of its centre from the sphere's."""
    _, ny, nz, _, py, pz = grid
    return _index(kk, nz, pz), _index(jj, ny, py), kk + 0.5 - center[2], jj + 0.5 - center[1]


@njit(cache=True, inline="always")
def _span(c: float, radius: float) -> tuple[int, int]:
    """``(i0, i1)``: the cells ``[i, i + 1]`` (node ``i`` at ``i + 1/2``), ``i0 <= i <=
    i1``, that meet ``(c - radius, c + radius)``."""
    return int(np.floor(c - radius)), int(np.ceil(c + radius)) - 1


@njit(cache=True, inline="always")
def _subpoint_inside(g, ia, cx, n_sub, inv_n, syz2_y, syz2_z, r2):
    """Whether sub-point ``g`` of an x line of sub-points is inside the sphere.

    ``g = (ii - ia) n_sub + c`` numbers the sub-points of the line across its cells
    ``ii = ia, ia + 1, ...``; the offset from the centre is evaluated with the rounding of
    :func:`lbm.imb.reference.sphere_footprint_reference`, ``sx = ((ii + 1/2) - cx) + ((c +
    1/2) / n - 1/2)``, and the test is ``(sx^2 + sy^2) + sz^2 < r^2`` in that order
    (``syz2_y = sy^2``, ``syz2_z = sz^2``).
    """
    cell = int((g + 0.5) * inv_n)  # exact: (g + 1/2) / n is >= 1/(2n) from an integer
    c = g - cell * n_sub
    sx = ((ia + cell) + 0.5 - cx) + ((c + 0.5) * inv_n - 0.5)
    return sx * sx + syz2_y + syz2_z < r2


@njit(cache=True)
def _subcell_footprint(center, radius, grid, n_sub, node_out, eps_out):
    """The ``subcell`` branch of :func:`sphere_footprint`, by x lines of sub-points.

    For each line of sub-points ``(sy, sz)`` (``n_sub^2`` per cell row ``(k, j)``) the
    sub-points inside the sphere form one run ``[lo, hi]`` of the line: ``sx`` rises with
    the point index and the rounded ``(sx^2 + sy^2) + sz^2`` never decreases with
    ``|sx|``, so the inside test is unimodal along the line.  The run always holds the
    point of smallest ``|sx|`` (``g_star``, found once per sphere) when it is not empty;
    its ends are estimated from the chord ``sqrt(r^2 - sy^2 - sz^2)`` and then moved
    until the inside test itself holds at them and fails beyond them, so the counts are
    those of testing every sub-point, exactly.  Each run adds its points to the cells it
    crosses through a difference array over the cell row (two partial end cells, the
    cells between get ``n_sub``): O(1) per line, O(cells) per cell row.

    The difference array of a cell row lives in ``node_out[count : count + w]`` (``w``
    cells, ``count`` entries written so far), which is then compacted in place into the
    row's entries; ``count + w <= footprint_capacity(radius)`` always holds.
    """
    cx, cy, cz = center
    nx, ny, _, px, _, _ = grid
    i0, i1 = _span(cx, radius)
    j0, j1 = _span(cy, radius)
    k0, k1 = _span(cz, radius)
    ia = i0
    ib = i1
    if not px:
        ia = max(i0, 0)
        ib = min(i1, nx - 1)
    w = ib - ia + 1
    if w <= 0:
        return 0
    r2 = radius * radius
    inv_n = 1.0 / n_sub
    n3 = float(n_sub * n_sub * n_sub)
    gmax = w * n_sub - 1
    # sx(g) ~ (ia - cx) + (g + 1/2) / n: sx = 0 at g = base_g, sx = +-s at base_g +- s n
    base_g = (cx - ia) * n_sub - 0.5
    nb = base_g
    if nb < 0.0:
        nb = 0.0
    elif nb > gmax:
        nb = float(gmax)
    g_a = int(np.floor(nb))
    g_b = min(g_a + 1, gmax)
    sxa = ((ia + g_a // n_sub) + 0.5 - cx) + ((g_a % n_sub + 0.5) * inv_n - 0.5)
    sxb = ((ia + g_b // n_sub) + 0.5 - cx) + ((g_b % n_sub + 0.5) * inv_n - 0.5)
    g_star = g_a if abs(sxa) <= abs(sxb) else g_b
    count = 0
    for kk in range(k0, k1 + 1):
        for jj in range(j0, j1 + 1):
            k, j, dz, dy = _cell_row(kk, jj, center, grid)
            if k < 0 or j < 0:
                continue
            base = count
            for m in range(w):
                node_out[base + m] = 0
            for a in range(n_sub):
                sz = dz + ((a + 0.5) * inv_n - 0.5)
                sz2 = sz * sz
                if sz2 >= r2:
                    continue
                for b in range(n_sub):
                    sy = dy + ((b + 0.5) * inv_n - 0.5)
                    sy2 = sy * sy
                    q = sy2 + sz2
                    # (sx^2 + sy^2) + sz^2 >= q for every sx (rounding is monotone)
                    if q >= r2:
                        continue
                    sn = np.sqrt(r2 - q) * n_sub
                    hi = int(np.floor(min(max(base_g + sn, 0.0), float(gmax))))
                    hi = max(hi, g_star)
                    while hi > g_star and not _subpoint_inside(hi, ia, cx, n_sub, inv_n,
                                                               sy2, sz2, r2):
                        hi -= 1
                    if hi == g_star and not _subpoint_inside(hi, ia, cx, n_sub, inv_n,
                                                             sy2, sz2, r2):
                        continue  # the closest point is outside: none is inside
                    while hi < gmax and _subpoint_inside(hi + 1, ia, cx, n_sub, inv_n,
                                                         sy2, sz2, r2):
                        hi += 1
                    lo = int(np.ceil(min(max(base_g - sn, 0.0), float(gmax))))
                    lo = min(lo, g_star)
                    while lo < g_star and not _subpoint_inside(lo, ia, cx, n_sub, inv_n,
                                                               sy2, sz2, r2):
                        lo += 1
                    while lo > 0 and _subpoint_inside(lo - 1, ia, cx, n_sub, inv_n,
                                                      sy2, sz2, r2):
                        lo -= 1
                    cl = int((lo + 0.5) * inv_n)
                    ch = int((hi + 0.5) * inv_n)
                    if cl == ch:
                        node_out[base + cl] += hi - lo + 1
                        if cl + 1 < w:
                            node_out[base + cl + 1] -= hi - lo + 1
                    else:
                        left = (cl + 1) * n_sub - lo
                        right = hi - ch * n_sub + 1
                        node_out[base + cl] += left
                        node_out[base + cl + 1] += n_sub - left
                        node_out[base + ch] += right - n_sub
                        if ch + 1 < w:
                            node_out[base + ch + 1] -= right
            # prefix sum of the difference array, compacted in place (out <= base + m)
            run = 0
            out = base
            row = (k * ny + j) * nx
            for m in range(w):
                run += node_out[base + m]
                if run > 0:
                    ii = ia + m
                    node_out[out] = row + (_wrap(ii, nx) if px else ii)
                    eps_out[out] = run / n3
                    out += 1
            count = out
    return count


@njit(cache=True)
def sphere_footprint(center, radius, grid, method, n_sub, node_out, eps_out):
    """Solid fraction of one sphere at every node it touches (Fig. 2).

    Parameters
    ----------
    center : (cx, cy, cz) floats, the centre (lattice units, node ``i`` at ``i + 1/2``).
    radius : float, lattice units.
    grid : (nx, ny, nz, px, py, pz), the grid size and its periodic axes; on a periodic
        axis the node offsets wrap (minimum image, valid while ``ceil(2 radius) + 1 <=
        n``); on a wall axis the part of the sphere beyond the domain is not mapped.
    method : int, 0 ``subcell`` (the fraction of the ``n_sub^3`` cell-centred sub-points
        with ``|x - c| < radius``, counted exactly by x lines of sub-points across the whole
        sphere, :func:`_subcell_footprint`), 1 ``distance``
        (``eps = clip(radius + 1/2 - d, 0, 1)``, d the centre distance).
    n_sub : int, sub-points per cell edge for ``subcell``.
    node_out : int64 array (>= :func:`footprint_capacity` (radius),), flat node indices
        written here (``subcell`` also uses the rest of it as work space).
    eps_out : float64 array (same size), solid fractions in (0, 1].

    Returns
    -------
    int, number of entries written (only eps > 0 is kept), in (k, j, i) order.
    """
    if method == 0:
        return _subcell_footprint(center, radius, grid, n_sub, node_out, eps_out)
    cx, cy, cz = center
    nx, ny, _, px, _, _ = grid
    count = 0
    # the cells meeting (c - r, c + r): also exactly where d < r + 1/2 is possible
    i0, i1 = _span(cx, radius)
    j0, j1 = _span(cy, radius)
    k0, k1 = _span(cz, radius)
    for kk in range(k0, k1 + 1):
        for jj in range(j0, j1 + 1):
            k, j, dz, dy = _cell_row(kk, jj, center, grid)
            if k < 0 or j < 0:
                continue
            for ii in range(i0, i1 + 1):
                i = _index(ii, nx, px)
                if i < 0:
                    continue
                dx = ii + 0.5 - cx
                d = np.sqrt(dx * dx + dy * dy + dz * dz)
                e = min(radius + 0.5 - d, 1.0)
                if e > 0.0:
                    node_out[count] = (k * ny + j) * nx + i
                    eps_out[count] = e
                    count += 1
    return count


@njit(cache=True, parallel=True)
def update_footprints(positions, radii, which, slots, grid, method, n_sub):
    """Recompute the footprint of the particles listed in ``which`` (in parallel).

    Parameters
    ----------
    positions : (n, 3) float64, centres (lattice units).
    radii : (n,) float64.
    which : (m,) int64, particles to re-map.
    slots : the entry slots ``(offsets, counts, entry_node, entry_eps)`` (module
        docstring): (n + 1,) int64 slot starts (slot ``p`` holds
        ``footprint_capacity(radii[p])`` entries); (n,) int64, updated in place; and
        (offsets[-1],) int64 and float64, updated in each slot.
    grid, method, n_sub : as :func:`sphere_footprint`.
    """
    offsets, counts, entry_node, entry_eps = slots
    for w in prange(which.size):
        p = which[w]
        s = offsets[p]
        side = int(np.ceil(2.0 * radii[p])) + 1  # footprint_capacity(radii[p])
        e = s + side * side * side
        center = (positions[p, 0], positions[p, 1], positions[p, 2])
        counts[p] = sphere_footprint(center, radii[p], grid, method, n_sub, entry_node[s:e],
                                     entry_eps[s:e])


@njit(cache=True, parallel=True)
def entry_coordinates(which, offsets, counts, entry_node, nx, ny, entry_ijk):
    """Node indices ``(i, j, k)`` of the entries of the particles in ``which``.

    Decoding a flat node index costs two integer divisions; done here once per re-map
    (in parallel), the per-step kernels (:func:`lbm.imb.velocity.node_solid_velocity`,
    :func:`lbm.imb.force.particle_force_torque`) read the coordinates instead.

    Parameters
    ----------
    which : (m,) int64, particles re-mapped; offsets, counts, entry_node : entry slots.
    nx, ny : int, grid size.
    entry_ijk : (3, offsets[-1]) int32, output ``(i, j, k)`` of each entry.
    """
    nxy = nx * ny
    for w in prange(which.size):
        p = which[w]
        for e in range(offsets[p], offsets[p] + counts[p]):
            node = entry_node[e]
            k = node // nxy
            rest = node - k * nxy
            j = rest // nx
            entry_ijk[0, e] = rest - j * nx
            entry_ijk[1, e] = j
            entry_ijk[2, e] = k
