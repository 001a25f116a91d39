"""Immersed moving boundary (IMB) coupling of particles to the D3Q15 lattice.

Leonardi et al. (2016), Sec. 2.3, Eqs. 14-21; Noble & Torczynski (1998); the
multi-particle modification of Owen, Leonardi & Feng (2011).

Layout and units
----------------
The populations follow :mod:`lbm` (``f[q, z, y, x]``, node ``(k, j, i)`` at
``(i + 1/2, j + 1/2, k + 1/2)`` in lattice units).  Everything in this module is in
lattice units (dx = dt = 1, reference density 1); :func:`force_to_si` and
:func:`torque_to_si` convert the results.  Particle vectors are ``(x, y, z)``, shape
``(n, 3)``.

Data structures (all flat arrays, so the per-step work scales with covered nodes)
--------------------------------------------------------------------------------
* per particle ``p`` a fixed slot of ``footprint_capacity(radius)`` *entries* from
  ``offsets[p]`` (``offsets[n]`` is the total; :class:`IMBCoupling` lays the slots out in
  the spatial order of the centres, see :meth:`IMBCoupling.set_particles`); the first
  ``counts[p]`` hold the particle's footprint: ``entry_node`` (flat node index
  ``(k * ny + j) * nx + i``), ``entry_eps`` (solid fraction eps_d, Fig. 2),
  ``entry_b`` (weight B_d, Eq. 15 or 16) and ``entry_cov`` (index of the node in the
  covered-node list); ``entry_ijk[3, :]`` holds the node's ``(i, j, k)`` (decoded once
  per re-map, so the per-step kernels do no integer division);
* the covered-node list ``cov_node[:n_cov]`` (unique flat node indices) with per-node
  ``cov_bsum`` (sum of B_d, clipped to 1) and ``cov_mom[3, :]`` (``sum_i Omega_i^s c_i``);
  ``cov_shared[:n_shared]``, the covered indices of the nodes several particles share,
  whose entries' particles and weights are also copied contiguously, ``sh_start``,
  ``sh_owner``, ``sh_b``, ``sh_ijk``, ``sh_node`` (:func:`build_shared_table`);
* the grid map ``cov_index[z, y, x]`` (int32): the node's covered index or -1, which is
  also the flag that sends uncovered nodes down the plain BGK path of the fused kernel;
* the node -> entries table ``cov_start`` / ``cov_entry`` (so the per-node solid state
  is computed in parallel over covered nodes without write races);
* dense fields on the grid: ``node_b[z, y, x]`` (sum of B, 0 where uncovered),
  ``node_us[3, z, y, x]`` (the B-weighted solid velocity including rotation,
  ``v + omega x r``, at covered nodes; :attr:`IMBCoupling.cov_us` lists it by covered
  index; 0 at the other nodes), ``node_mom[3, z, y, x]`` (kept, and allocated, by the
  ``rows`` kernel only when asked, ``record_momentum``), ``node_owner[z, y, x]`` (int32:
  the particle at single-owner nodes, :data:`SHARED_NODE` or :data:`UNCOVERED_NODE`; for
  inspection, no step kernel reads it) and the row flags ``row_cov[z, y]`` (1 where an x
  row holds a covered node);
* the footprints cut into x-row *segments* (:func:`build_row_segments`, rebuilt with
  the covered list): by row ``row_seg_start[nz * ny + 1]`` with ``seg_i0``,
  ``seg_len``, ``seg_e0`` (first entry), ``seg_b0`` / ``seg_b`` (their B_d copied in
  row order) and ``seg_slot`` (the segment's place in particle order); in particle
  order ``part_seg_start`` (indexed by the slot order) with ``part_ijk[3, :]`` and the
  per-step sums ``seg_sum[:, 5]`` from which the forces and torques are added up.

Step kernels
------------
:func:`stream_collide_imb_rows` (default) works by x rows like the solver's plain
kernel, with its voxel wall mask and float32 or float64 populations: rows without a
covered node take the plain path, covered rows Eq. 14 in vectorisable loops, and the
momentum exchange of each covered row is summed over its segments while the row is in
cache; :func:`segment_force_torque` turns these sums into Eqs. 20-21.
:func:`stream_collide_imb` is the scalar per-node kernel it replaced (float64, domain
faces only), kept as the reference it is tested against, with
:func:`particle_force_torque` (the sums over each particle's entries).

Sign convention of the force
----------------------------
The solid term of Eq. 14 adds ``B_n sum_i Omega_i^s c_i`` of momentum to the fluid at node
``n``; the particle ``d`` receives the opposite share of its own weight,
``F_d = - sum_n B_{d,n} sum_i Omega_{i,n}^s c_i`` (Eq. 20 with the per-particle weight of
the modified IMB, so that the particle forces add up to minus the fluid's momentum change).
The torque is ``T_d = sum_n (x_n - x_d) x F_{d,n}`` (Eq. 21), ``x_n - x_d`` taken as the
minimum image on periodic axes.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numba
import numpy as np
from numba import njit, prange

from lbm.kernels import _fused_row, _pull_row, _rows_fluid
from lbm.lattice import OPPOSITE, C, W
from lbm.solver import DTYPES as SOLVER_DTYPES
from lbm.solver import check_dtype

#: Weightings B_d(eps_d): Eq. 15 and Noble & Torczynski's Eq. 16.
WEIGHTINGS: tuple[str, ...] = ("epsilon", "noble_torczynski")
#: Solid collision operators Omega^s: NBB (Eq. 17), SP (Eq. 18), HBB (Eq. 19).
OPERATORS: tuple[str, ...] = ("nbb", "sp", "hbb")
#: Solid-fraction estimates: n^3 sub-points per cell, or the linear distance estimate.
SOLID_FRACTION_METHODS: tuple[str, ...] = ("subcell", "distance")
#: Step kernels: ``"rows"`` (:func:`stream_collide_imb_rows`, vectorised by x rows, voxel
#: wall mask, float32 or float64) and ``"fused"`` (:func:`stream_collide_imb`, the scalar
#: per-node reference: float64, no wall mask).
KERNELS: tuple[str, ...] = ("rows", "fused")
#: ``node_owner`` values of a node that several particles cover and of one none covers.
SHARED_NODE = -2
UNCOVERED_NODE = -1
#: Suggested ``remap_tolerance`` for freely moving particles (lattice units, a fraction of
#: dx).  Measured on an a/dx = 3 sphere moving at 0.011 dx per step through a 20^3
#: periodic box (tau 0.8, subcells 8), against re-mapping every step: the mean drag changes
#: by 1.3e-5 of itself and the step-to-step force by 0.09 % rms (0.3 % at most) at 0.05 dx,
#: while the footprints are rebuilt 5x less often; 0.1 dx gave 4e-5 / 0.14 % rms / 0.4 %,
#: 0.2 dx 1.5e-4 / 0.24 % / 0.7 %.  It is not the default: a lag of 0.05 dx is a third of
#: the motion of the oscillating-sphere validation (|X| = 0.05 a at a/dx = 3), so the
#: default stays 0 (exact) and callers whose particles travel opt in.
SUGGESTED_REMAP_TOLERANCE: float = 0.05
#: When a re-map is due (some centre moved more than ``remap_tolerance``), every particle
#: that moved more than this fraction of the tolerance is re-mapped in the same pass: a
#: pass rebuilds the covered-node tables over all entries (:func:`build_covered`,
#: :func:`node_weights`), 5.0 ms for one particle on the fracture_35 lattice (301 spheres,
#: 119 k entries) against 0.07 ms for the footprint itself.  Measured there with centres
#: moving 0.0012-0.002 dx per step at tolerance 0.05 dx (IMB update + step, mean of 250
#: steps, two runs): fraction 1 (each particle alone as it crosses) 7.9 / 8.2 ms per step
#: with 0.41 passes per step; 0.5: 6.3 / 6.7 ms, 0.05 passes; 0.25: 6.6 / 6.7 ms.  No
#: footprint lags by more than the tolerance either way; with tolerance 0 it changes nothing.
REMAP_BATCH_FRACTION: float = 0.5
#: Population dtypes the IMB step accepts (those of :class:`lbm.solver.LBMSolver`).
DTYPES: tuple[np.dtype, ...] = SOLVER_DTYPES

#: Strack & Cook coefficient for D3Q15, A = 1 / (10 c^2) (Eq. 9), multiplied by the local
#: density in the kernel (the convention of :mod:`lbm.forcing`).
STRACK_COOK_A: float = 0.1

_CX = C[:, 0].copy()
_CY = C[:, 1].copy()
_CZ = C[:, 2].copy()
_OPP = OPPOSITE.copy()
_W = W.copy()
_HALF_DIAGONAL = 0.5 * np.sqrt(3.0)


def _choice(name: str, value: object, allowed: Sequence[str]) -> int:
    if not isinstance(value, str):
        raise TypeError(f"{name} must be a str, one of {list(allowed)}; got {value!r}")
    if value not in allowed:
        raise ValueError(f"{name} must be one of {list(allowed)}; got {value!r}")
    return list(allowed).index(value)


# ---------------------------------------------------------------------------------------
# Solid fractions (Fig. 2)
# ---------------------------------------------------------------------------------------

def footprint_capacity(radius: float) -> int:
    """Upper bound on the number of nodes a sphere of ``radius`` (lattice units) touches."""
    side = footprint_width(radius)
    return side * side * side


def footprint_width(radius: float) -> int:
    """Most node indices a sphere of ``radius`` spans along one axis: ceil(2 r) + 1."""
    return int(np.ceil(2.0 * radius)) + 1


@njit(cache=True, inline="always")
def _wrap(i: int, n: int) -> int:
    if i < 0:
        return i + n * ((-i + n - 1) // n)
    if i >= n:
        return i - n * (i // n)
    return i


@njit(cache=True, inline="always")
def _subpoint_inside(g, ia, cx, n_sub, inv_n, syz2_y, syz2_z, r2):
    """Whether sub-point ``g`` of an x line of sub-points is inside the sphere.

    ``g = (ii - ia) n_sub + c`` numbers the sub-points of the line across its cells
    ``ii = ia, ia + 1, ...``; the offset from the centre is evaluated with the rounding of
    :func:`sphere_footprint_reference`, ``sx = ((ii + 1/2) - cx) + ((c + 1/2) / n - 1/2)``,
    and the test is ``(sx^2 + sy^2) + sz^2 < r^2`` in that order (``syz2_y = sy^2``,
    ``syz2_z = sz^2``).
    """
    cell = int((g + 0.5) * inv_n)  # exact: (g + 1/2) / n is >= 1/(2n) from an integer
    c = g - cell * n_sub
    sx = ((ia + cell) + 0.5 - cx) + ((c + 0.5) * inv_n - 0.5)
    return sx * sx + syz2_y + syz2_z < r2


@njit(cache=True)
def _subcell_footprint(cx, cy, cz, radius, nx, ny, nz, px, py, pz, n_sub, node_out,
                       eps_out):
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
    i0 = int(np.floor(cx - radius))
    i1 = int(np.ceil(cx + radius)) - 1
    j0 = int(np.floor(cy - radius))
    j1 = int(np.ceil(cy + radius)) - 1
    k0 = int(np.floor(cz - radius))
    k1 = int(np.ceil(cz + radius)) - 1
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
        if not pz and (kk < 0 or kk >= nz):
            continue
        k = _wrap(kk, nz) if pz else kk
        dz = kk + 0.5 - cz
        for jj in range(j0, j1 + 1):
            if not py and (jj < 0 or jj >= ny):
                continue
            j = _wrap(jj, ny) if py else jj
            dy = jj + 0.5 - cy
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
def sphere_footprint(cx, cy, cz, radius, nx, ny, nz, px, py, pz, method, n_sub,
                     node_out, eps_out):
    """Solid fraction of one sphere at every node it touches (Fig. 2).

    Parameters
    ----------
    cx, cy, cz : float, centre (lattice units, node ``i`` at ``i + 1/2``).
    radius : float, lattice units.
    nx, ny, nz : int, grid size.
    px, py, pz : bool, periodic axes; on a periodic axis the node offsets wrap (minimum
        image, valid while ``ceil(2 radius) + 1 <= n``); on a wall axis the part of the sphere
        beyond the domain is not mapped.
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
        return _subcell_footprint(cx, cy, cz, radius, nx, ny, nz, px, py, pz, n_sub,
                                  node_out, eps_out)
    count = 0
    # cells [i, i + 1] meeting (c - r, c + r); also exactly where d < r + 1/2 is possible
    i0 = int(np.floor(cx - radius))
    i1 = int(np.ceil(cx + radius)) - 1
    j0 = int(np.floor(cy - radius))
    j1 = int(np.ceil(cy + radius)) - 1
    k0 = int(np.floor(cz - radius))
    k1 = int(np.ceil(cz + radius)) - 1
    for kk in range(k0, k1 + 1):
        if not pz and (kk < 0 or kk >= nz):
            continue
        k = _wrap(kk, nz) if pz else kk
        dz = kk + 0.5 - cz
        for jj in range(j0, j1 + 1):
            if not py and (jj < 0 or jj >= ny):
                continue
            j = _wrap(jj, ny) if py else jj
            dy = jj + 0.5 - cy
            for ii in range(i0, i1 + 1):
                if not px and (ii < 0 or ii >= nx):
                    continue
                i = _wrap(ii, nx) if px else ii
                dx = ii + 0.5 - cx
                d = np.sqrt(dx * dx + dy * dy + dz * dz)
                e = min(radius + 0.5 - d, 1.0)
                if e > 0.0:
                    node_out[count] = (k * ny + j) * nx + i
                    eps_out[count] = e
                    count += 1
    return count


def sphere_footprint_reference(center, radius, shape, periodic, method, n_sub):
    """NumPy reference of :func:`sphere_footprint`: a dense (nz, ny, nx) eps field."""
    nz, ny, nx = shape
    field = np.zeros(shape)
    lo = np.floor(np.asarray(center) - radius).astype(int)
    hi = np.ceil(np.asarray(center) + radius).astype(int) - 1
    ii, jj, kk = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1),
                             np.arange(lo[2], hi[2] + 1), indexing="ij")
    ii, jj, kk = ii.ravel(), jj.ravel(), kk.ravel()
    keep = np.ones(ii.size, bool)
    for idx, n, per in ((ii, nx, periodic[0]), (jj, ny, periodic[1]), (kk, nz, periodic[2])):
        if not per:
            keep &= (idx >= 0) & (idx < n)
    ii, jj, kk = ii[keep], jj[keep], kk[keep]
    rel = np.stack([ii + 0.5, jj + 0.5, kk + 0.5], axis=1) - np.asarray(center)
    if method == 1:
        eps = np.clip(radius + 0.5 - np.linalg.norm(rel, axis=1), 0.0, 1.0)
    else:
        s = (np.arange(n_sub) + 0.5) * (1.0 / n_sub) - 0.5
        sub = np.stack(np.meshgrid(s, s, s, indexing="ij"), axis=-1).reshape(-1, 3)
        pts = rel[:, None, :] + sub[None, :, :]
        eps = ((pts * pts).sum(axis=2) < radius * radius).mean(axis=1)
        d = np.linalg.norm(rel, axis=1)
        eps[d <= radius - _HALF_DIAGONAL] = 1.0
        eps[d >= radius + _HALF_DIAGONAL] = 0.0
    field[kk % nz, jj % ny, ii % nx] = eps
    return field


@njit(cache=True, parallel=True)
def update_footprints(positions, radii, which, offsets, counts, entry_node, entry_eps,
                      nx, ny, nz, px, py, pz, method, n_sub):
    """Recompute the footprint of the particles listed in ``which`` (in parallel).

    Parameters
    ----------
    positions : (n, 3) float64, centres (lattice units).
    radii : (n,) float64.
    which : (m,) int64, particles to re-map.
    offsets : (n + 1,) int64, slot starts (slot ``p`` holds
        ``footprint_capacity(radii[p])`` entries); counts : (n,) int64, updated in place.
    entry_node, entry_eps : (offsets[-1],) arrays, updated in each slot.
    nx, ny, nz, px, py, pz, method, n_sub : as :func:`sphere_footprint`.
    """
    for w in prange(which.size):
        p = which[w]
        s = offsets[p]
        side = int(np.ceil(2.0 * radii[p])) + 1  # footprint_capacity(radii[p])
        e = s + side * side * side
        counts[p] = sphere_footprint(positions[p, 0], positions[p, 1], positions[p, 2],
                                     radii[p], nx, ny, nz, px, py, pz, method, n_sub,
                                     entry_node[s:e], entry_eps[s:e])


@njit(cache=True, parallel=True)
def entry_coordinates(which, offsets, counts, entry_node, nx, ny, entry_ijk):
    """Node indices ``(i, j, k)`` of the entries of the particles in ``which``.

    Decoding a flat node index costs two integer divisions; done here once per re-map
    (in parallel), the per-step kernels (:func:`node_solid_velocity`,
    :func:`particle_force_torque`) read the coordinates instead.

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


@njit(cache=True)
def build_covered(offsets, counts, entry_node, entry_cov, cov_index, cov_node, n_cov_old,
                  cov_start, cov_entry, cov_cursor, node_b, row_cov, nx, node_owner,
                  cov_shared, node_us):
    """Rebuild the covered-node list and its node -> entries table (serial, O(entries)).

    Parameters
    ----------
    offsets, counts, entry_node : entry slots (see module docstring).
    entry_cov : (offsets[-1],) int64, output: covered index of each entry.
    cov_index : (nz * ny * nx,) int32, flat grid map; the ``n_cov_old`` nodes of the
        previous list are reset to -1 first, then the new ones set.
    cov_node : (capacity,) int64, output: the unique covered nodes.
    n_cov_old : int, length of the previous list.
    cov_start : (capacity + 1,) int64, output: the entries of covered node ``c`` are
        ``cov_entry[cov_start[c] : cov_start[c + 1]]``.
    cov_entry : (offsets[-1],) int64, output (see ``cov_start``).
    cov_cursor : (capacity,) int64, work space.
    node_b : (nz * ny * nx,) float64, the dense sum of B; reset to 0 at the old nodes.
    row_cov : (nz * ny,) uint8, output: 1 where an x row holds a covered node.
    nx : int, row length.
    node_owner : (nz * ny * nx,) int32, output: the particle at nodes only it covers,
        :data:`SHARED_NODE` where several do, :data:`UNCOVERED_NODE` elsewhere (the old
        nodes are reset first).
    cov_shared : (capacity,) int64, output: the covered indices of the shared nodes.
    node_us : (3, nz * ny * nx) float64, the solid velocity: reset to 0 at the old nodes
        (:func:`node_solid_velocity` writes the covered ones only).

    Returns
    -------
    (int, int), numbers of covered and of shared nodes.
    """
    for c in range(n_cov_old):
        node = cov_node[c]
        cov_index[node] = -1
        node_b[node] = 0.0
        row_cov[node // nx] = 0
        node_owner[node] = UNCOVERED_NODE
        node_us[0, node] = 0.0
        node_us[1, node] = 0.0
        node_us[2, node] = 0.0
    n = 0
    for p in range(counts.size):
        s = offsets[p]
        for e in range(s, s + counts[p]):
            node = entry_node[e]
            c = cov_index[node]
            if c < 0:
                c = n
                cov_index[node] = c
                cov_node[c] = node
                cov_start[c + 1] = 0
                row_cov[node // nx] = 1
                node_owner[node] = p
                n += 1
            else:
                node_owner[node] = SHARED_NODE
            cov_start[c + 1] += 1
            entry_cov[e] = c
    cov_start[0] = 0
    n_shared = 0
    for c in range(n):
        if cov_start[c + 1] > 1:
            cov_shared[n_shared] = c
            n_shared += 1
        cov_start[c + 1] += cov_start[c]
        cov_cursor[c] = cov_start[c]
    for p in range(counts.size):
        s = offsets[p]
        for e in range(s, s + counts[p]):
            c = entry_cov[e]
            cov_entry[cov_cursor[c]] = e
            cov_cursor[c] += 1
    return n, n_shared


@njit(cache=True)
def build_row_segments(order, offsets, counts, entry_ijk, ny, row_seg_start, seg_i0,
                       seg_len, seg_owner, seg_e0, seg_b0, seg_slot, part_seg_start,
                       part_ijk):
    """The footprints cut into x-row segments, listed by row and by particle (serial,
    O(entries)).

    A *segment* is a run of one particle's entries along an x row at consecutive nodes
    ``i0 .. i0 + len - 1`` (a sphere meets a row in one run; a run that wraps round a
    periodic x face is two segments).  The row kernel :func:`stream_collide_imb_rows`
    sums the momentum exchange of each segment right after it has collided the row (the
    row still in cache); :func:`segment_force_torque` adds the segments up per particle;
    :func:`node_solid_velocity` fills the solid velocity segment by segment.

    Parameters
    ----------
    order : (n,) int64, the particle order: that of the entry slots
        (:meth:`IMBCoupling.set_particles` lays them out in space), so that the entries
        are read in memory order and the particle order of the segments follows space
        too (a row's segments are then written near each other by the row kernel).
    offsets, counts : entry slots (module docstring); entries are in (k, j, i) order
        (:func:`sphere_footprint`).
    entry_ijk : (3, offsets[-1]) int32, node coordinates (:func:`entry_coordinates`).
    ny : int, grid size along y (row ``r = k * ny + j``).
    row_seg_start : (nz * ny + 1,) int64, output: the segments of row ``r`` are
        ``row_seg_start[r] : row_seg_start[r + 1]`` (segment indices are in row order).
    seg_i0, seg_len : (capacity,) int32, output: first node along x, number of nodes.
    seg_owner : (capacity,) int64, output: the particle.
    seg_e0 : (capacity,) int64, output: entry index of the segment's first node (its
        ``len`` entries follow it in the particle's slot).
    seg_b0 : (capacity,) int64, output: where the segment's weights start in the
        row-ordered copy of ``entry_b`` (:func:`segment_weights`).
    seg_slot : (capacity,) int64, output: the segment's place in particle order, where
        the row kernel writes its sums.
    part_seg_start : (n + 1,) int64, output: the segments of particle ``order[w]`` hold
        the places ``part_seg_start[w] : part_seg_start[w + 1]`` of the particle order.
    part_ijk : (3, capacity) int32, output: ``(i0, j, k)`` of each segment, in particle
        order.

    Returns
    -------
    int, the number of segments; when it exceeds ``capacity`` nothing but
    ``row_seg_start`` was written: call again with larger arrays.
    """
    n_rows = row_seg_start.size - 1
    for r in range(n_rows + 1):
        row_seg_start[r] = 0
    total = 0
    for w in range(order.size):
        p = order[w]
        pi = -2
        pr = -1
        for e in range(offsets[p], offsets[p] + counts[p]):
            i = entry_ijk[0, e]
            r = entry_ijk[2, e] * ny + entry_ijk[1, e]
            if r != pr or i != pi + 1:
                row_seg_start[r + 1] += 1
                total += 1
            pi = i
            pr = r
    if total > seg_len.size:
        return total
    for r in range(n_rows):
        row_seg_start[r + 1] += row_seg_start[r]
    n_part = 0
    for w in range(order.size):  # row_seg_start[r] is row r's fill cursor here
        p = order[w]
        part_seg_start[w] = n_part
        pi = -2
        pr = -1
        cur = 0
        for e in range(offsets[p], offsets[p] + counts[p]):
            i = entry_ijk[0, e]
            r = entry_ijk[2, e] * ny + entry_ijk[1, e]
            if r != pr or i != pi + 1:
                cur = row_seg_start[r]
                row_seg_start[r] = cur + 1
                seg_i0[cur] = i
                seg_len[cur] = 0
                seg_owner[cur] = p
                seg_e0[cur] = e
                seg_slot[cur] = n_part
                part_ijk[0, n_part] = i
                part_ijk[1, n_part] = entry_ijk[1, e]
                part_ijk[2, n_part] = entry_ijk[2, e]
                n_part += 1
            seg_len[cur] += 1
            pi = i
            pr = r
    part_seg_start[order.size] = n_part
    for r in range(n_rows, 0, -1):  # the cursors ended at the next row's start
        row_seg_start[r] = row_seg_start[r - 1]
    row_seg_start[0] = 0
    b0 = 0
    for s in range(total):
        seg_b0[s] = b0
        b0 += seg_len[s]
    return total


@njit(cache=True, parallel=True)
def segment_weights(n_seg, seg_e0, seg_len, seg_b0, entry_b, seg_b):
    """``seg_b``: the B_d of the segments' entries in row order, so that the row kernel
    streams them (read through ``seg_e0`` instead, each segment's weights sit in another
    particle's slot: a cache miss per segment).  Called after :func:`node_weights`."""
    for s in prange(n_seg):
        e0 = seg_e0[s]
        b0 = seg_b0[s]
        for t in range(seg_len[s]):
            seg_b[b0 + t] = entry_b[e0 + t]


@njit(cache=True, parallel=True, error_model="numpy")
def segment_force_torque(order, part_seg_start, part_ijk, seg_sum, positions, nx, ny, nz,
                         px, py, pz, force, torque):
    """Force (Eq. 20) and torque (Eq. 21) of every particle from its segments' sums.

    ``seg_sum[s] = (sum B m_x, sum B m_y, sum B m_z, sum t B m_y, sum t B m_z)`` over the
    nodes ``t = 0 .. len - 1`` of segment ``s`` (``m`` the momentum exchange ``sum_i
    Omega_i^s c_i``, :func:`stream_collide_imb_rows`).  Along a segment the lever arm is
    ``r = (rx0 + t, ry, rz)`` (the minimum image taken once, at its first node), so
    ``F_d = - sum B m`` and ``T_d = - sum r x (B m)`` need only these five sums: the same
    quantities as :func:`particle_force_torque`, summed in another order.  Each particle
    adds its segments in a fixed order: the result does not depend on the thread count.
    The row kernel writes the sums in particle order (``seg_slot``), so that this loop
    streams them: read in row order through an index instead, it took 4.8 ms at 128^3
    with 35 % coverage (256 k segments), a fifth of a plain LBM step.

    Parameters
    ----------
    order, part_seg_start, part_ijk : the particle order and the segments of each
        particle in it (:func:`build_row_segments`).
    seg_sum : (capacity, 5) float64, the segment sums of the last step, particle order.
    positions : (n, 3) float64, centres (lattice units).
    nx, ny, nz, px, py, pz : grid size and periodic axes.
    force, torque : (n, 3) float64, output (momentum per time step, lattice units).
    """
    for w in prange(order.size):
        p = order[w]
        x = positions[p, 0]
        y = positions[p, 1]
        z = positions[p, 2]
        fx = 0.0
        fy = 0.0
        fz = 0.0
        tx = 0.0
        ty = 0.0
        tz = 0.0
        for s in range(part_seg_start[w], part_seg_start[w + 1]):
            sx = seg_sum[s, 0]
            sy = seg_sum[s, 1]
            sz = seg_sum[s, 2]
            rx0 = _min_image(part_ijk[0, s] + 0.5 - x, nx, px)
            ry = _min_image(part_ijk[1, s] + 0.5 - y, ny, py)
            rz = _min_image(part_ijk[2, s] + 0.5 - z, nz, pz)
            fx -= sx
            fy -= sy
            fz -= sz
            tx -= ry * sz - rz * sy
            ty -= rz * sx - (rx0 * sz + seg_sum[s, 4])
            tz -= (rx0 * sy + seg_sum[s, 3]) - ry * sx
        force[p, 0] = fx
        force[p, 1] = fy
        force[p, 2] = fz
        torque[p, 0] = tx
        torque[p, 1] = ty
        torque[p, 2] = tz


def build_covered_reference(offsets, counts, entry_node):
    """NumPy reference of :func:`build_covered`: (sorted unique covered nodes, and for
    each of them the sorted array of its entry indices)."""
    entries = np.concatenate([np.arange(offsets[p], offsets[p] + counts[p])
                              for p in range(counts.size)] + [np.zeros(0, np.int64)])
    nodes = entry_node[entries]
    unique = np.unique(nodes)
    return unique, [np.sort(entries[nodes == u]) for u in unique]


@njit(cache=True, inline="always")
def _min_image(d: float, n: int, periodic: bool) -> float:
    """Minimum image of the separation ``d`` on a periodic axis of ``n`` nodes.

    Equal to ``d - n floor(d / n + 1/2)`` for ``|d| < 3 n / 2`` (entry nodes lie within a
    footprint of the wrapped centre, so always here) without its division and floor: two
    compares and a select, about half the time of the force/torque kernel at 35 %.
    """
    if periodic:
        h = 0.5 * n
        if d >= h:
            return d - n
        if d < -h:
            return d + n
    return d


@njit(cache=True, inline="always")
def _node_velocity(cx, cy, cz, p, positions, velocities, omegas, nx, ny, nz, px, py, pz):
    """Solid velocity ``v_p + omega_p x r`` of particle ``p`` at the node centre
    ``(cx, cy, cz)`` (Eq. 14's u_s; ``r`` the minimum image of centre minus particle)."""
    rx = _min_image(cx - positions[p, 0], nx, px)
    ry = _min_image(cy - positions[p, 1], ny, py)
    rz = _min_image(cz - positions[p, 2], nz, pz)
    ux = velocities[p, 0] + omegas[p, 1] * rz - omegas[p, 2] * ry
    uy = velocities[p, 1] + omegas[p, 2] * rx - omegas[p, 0] * rz
    uz = velocities[p, 2] + omegas[p, 0] * ry - omegas[p, 1] * rx
    return ux, uy, uz


@njit(cache=True)
def build_shared_table(cov_shared, n_shared, cov_start, cov_entry, entry_owner, entry_b,
                       entry_ijk, entry_node, sh_start, sh_owner, sh_b, sh_ijk, sh_node):
    """Copy what the solid velocity of the shared nodes needs into contiguous arrays, after
    :func:`node_weights` (serial, O(entries of shared nodes)).

    Shared node ``w`` (``cov_shared[w]``) has the entries ``sh_start[w] : sh_start[w + 1]``
    with their particle ``sh_owner`` and weight ``sh_b`` (the ``entry_b`` of
    :func:`node_weights`), and the node's ``sh_ijk[:, w]`` and flat ``sh_node[w]``: the
    per-step pass then streams these instead of gathering them from the entry slots (a
    cache miss per entry array and entry).
    """
    t = 0
    for w in range(n_shared):
        c = cov_shared[w]
        sh_start[w] = t
        e0 = cov_entry[cov_start[c]]
        sh_node[w] = entry_node[e0]
        sh_ijk[0, w] = entry_ijk[0, e0]
        sh_ijk[1, w] = entry_ijk[1, e0]
        sh_ijk[2, w] = entry_ijk[2, e0]
        for u in range(cov_start[c], cov_start[c + 1]):
            e = cov_entry[u]
            sh_owner[t] = entry_owner[e]
            sh_b[t] = entry_b[e]
            t += 1
    sh_start[n_shared] = t


@njit(cache=True, inline="always")
def _shared_node_velocity(w, sh_start, sh_owner, sh_b, sh_ijk, positions, velocities,
                          omegas, nx, ny, nz, px, py, pz):
    """``(sum_d B_d, sum_d B_d u_d / sum_d B_d)`` over the entries of shared node ``w`` of
    :func:`build_shared_table`, ``u_d = v_d + omega_d x r_d`` at the node."""
    rx0 = sh_ijk[0, w] + 0.5  # the node centre
    ry0 = sh_ijk[1, w] + 0.5
    rz0 = sh_ijk[2, w] + 0.5
    bs = 0.0
    sx = 0.0
    sy = 0.0
    sz = 0.0
    for t in range(sh_start[w], sh_start[w + 1]):
        b = sh_b[t]
        ux, uy, uz = _node_velocity(rx0, ry0, rz0, sh_owner[t], positions, velocities,
                                    omegas, nx, ny, nz, px, py, pz)
        bs += b
        sx += b * ux
        sy += b * uy
        sz += b * uz
    if bs > 0.0:
        sx /= bs
        sy /= bs
        sz /= bs
    return bs, sx, sy, sz


@njit(cache=True, inline="always")
def _weight(eps, tm, weighting):
    """B_d of a node with solid fraction ``eps``: Eq. 15 (``weighting == 0``) or Eq. 16
    (``tm = tau - 1/2``)."""
    if weighting == 0:
        return eps
    return eps * tm / ((1.0 - eps) + tm)


@njit(cache=True, parallel=True)
def node_weights(order, offsets, counts, entry_node, entry_cov, cov_start, cov_entry,
                 entry_eps, tau, weighting, cov_shared, n_shared, cov_bsum, entry_b, node_b):
    """Per-node sum of B_d (modified IMB, Owen et al. 2011), after a re-map.

    ``B_d`` is Eq. 15 (``weighting == 0``) or Eq. 16 (``weighting == 1``) of the entry's
    eps_d.  Where overlapping particles give ``sum_d B_d > 1`` every B_d at that node is
    divided by the sum, so the node is at most fully solid.  The solid velocity is
    :func:`node_solid_velocity`'s.

    Two parallel passes, neither with write races: (1) over particles, the entries that
    are the only one at their node (almost all of them: footprints overlap only where
    particles nearly touch) write their node directly, ``B = B_d`` (<= 1); (2) over the
    shared nodes, their entries through the ``cov_start`` / ``cov_entry`` table (each
    node owns its entries).

    Parameters
    ----------
    order : (n,) int64, the order pass (1) visits the particles in (as in
        :func:`particle_force_torque`; the result does not depend on it).
    offsets, counts, entry_node : entry slots (see module docstring).
    entry_cov : (offsets[-1],) int64, covered index of each entry (:func:`build_covered`).
    cov_start, cov_entry : the node -> entries table (:func:`build_covered`).
    entry_eps : (offsets[-1],) float64, eps_d of each entry.
    tau : float, BGK relaxation time (Eq. 16).
    weighting : int, index in :data:`WEIGHTINGS`.
    cov_shared, n_shared : the shared covered nodes (:func:`build_covered`).
    cov_bsum : (>= n_cov,) float64, output: sum of B_d clipped to 1.
    entry_b : (offsets[-1],) float64, output: the B_d actually used.
    node_b : (nz * ny * nx,) float64, output: ``cov_bsum`` on the grid (0 elsewhere is
        kept by :func:`build_covered`).
    """
    tm = tau - 0.5
    for w in prange(counts.size):
        p = order[w]
        s = offsets[p]
        for e in range(s, s + counts[p]):
            c = entry_cov[e]
            if cov_start[c + 1] - cov_start[c] != 1:
                continue
            b = _weight(entry_eps[e], tm, weighting)
            entry_b[e] = b
            cov_bsum[c] = b
            node_b[entry_node[e]] = b
    for w in prange(n_shared):
        c = cov_shared[w]
        t0 = cov_start[c]
        t1 = cov_start[c + 1]
        bs = 0.0
        for t in range(t0, t1):
            e = cov_entry[t]
            b = _weight(entry_eps[e], tm, weighting)
            entry_b[e] = b
            bs += b
        if bs > 1.0:
            for t in range(t0, t1):
                entry_b[cov_entry[t]] /= bs
            bs = 1.0
        cov_bsum[c] = bs
        node_b[entry_node[cov_entry[t0]]] = bs


@njit(cache=True, parallel=True)
def node_solid_velocity(row_seg_start, seg_i0, seg_len, seg_owner, positions, velocities,
                        omegas, nx, px, py, pz, n_shared, sh_start, sh_owner, sh_b, sh_ijk,
                        sh_node, node_us):
    """Solid velocity u_s of Eq. 14 at every covered node, from the particles' state.

    ``u_s = v_d + omega_d x r`` at a node only particle ``d`` covers, and the B-weighted
    mean ``sum_d B_d u_d / sum_d B_d`` at a shared one (modified IMB); ``r`` is the
    minimum image of the node centre minus the particle centre.  Called every coupled
    step (the centres and velocities change even when no footprint does), after
    :func:`node_weights` when one did.

    By row segments (:func:`build_row_segments`), rows in memory order (prange over z):
    along a segment ``r = (rx0 + t, ry, rz)``, so ``u_s`` is a constant in x and linear in
    y and z, computed once per segment and stored in a contiguous run.  The shared nodes
    (written by each of their segments in turn) are then set from the contiguous copy of
    their entries' particles and weights (:func:`build_shared_table`; at a shared node the
    weight may be the clipped ``B_d / sum``: the weighted mean does not depend on a common
    factor): gathered from the entry slots, the 3249 shared nodes of fracture_35 took
    0.13-0.17 ms of the pass.  Before, a branch-free loop over every node of the
    covered rows read the particle from a node-owner map and its state from the particle
    table; the segments take 0.39 against 0.62 ms on the fracture_35 lattice (243 k nodes
    in covered rows, 116 k covered, 20 k segments) and 3.85 against 5.09 ms at 128^3 with
    35 % coverage (same-process A/B, medians of 41 and 21; covered nodes equal to 1e-17).

    Parameters
    ----------
    row_seg_start, seg_i0, seg_len, seg_owner : the footprints' row segments.
    positions, velocities, omegas : (n, 3) float64, lattice units.
    nx : int, grid size along x; px, py, pz : bool, periodic axes.
    n_shared : the number of shared covered nodes (:func:`build_covered`).
    sh_start, sh_owner, sh_b, sh_ijk, sh_node : their entries (:func:`build_shared_table`).
    node_us : (3, nz, ny, nx) float64, output at the covered nodes; the others are not
        touched (:func:`build_covered` zeroes the nodes a re-map uncovers).
    """
    _, nz, ny, _ = node_us.shape
    for k in prange(nz):
        for j in range(ny):
            row = k * ny + j
            for s in range(row_seg_start[row], row_seg_start[row + 1]):
                q = seg_owner[s]
                i0 = seg_i0[s]
                rx0 = _min_image(i0 + 0.5 - positions[q, 0], nx, px)
                ry = _min_image(j + 0.5 - positions[q, 1], ny, py)
                rz = _min_image(k + 0.5 - positions[q, 2], nz, pz)
                wx = omegas[q, 0]
                wy = omegas[q, 1]
                wz = omegas[q, 2]
                ux = velocities[q, 0] + wy * rz - wz * ry
                uy = velocities[q, 1] + wz * rx0 - wx * rz
                uz = velocities[q, 2] + wx * ry - wy * rx0
                for t in range(seg_len[s]):
                    node_us[0, k, j, i0 + t] = ux
                    node_us[1, k, j, i0 + t] = uy + wz * t
                    node_us[2, k, j, i0 + t] = uz - wy * t
    flat = node_us.reshape(3, nz * ny * nx)
    for w in prange(n_shared):
        _, sx, sy, sz = _shared_node_velocity(w, sh_start, sh_owner, sh_b, sh_ijk, positions,
                                              velocities, omegas, nx, ny, nz, px, py, pz)
        node = sh_node[w]
        flat[0, node] = sx
        flat[1, node] = sy
        flat[2, node] = sz


# ---------------------------------------------------------------------------------------
# Fused pull stream + collide with the IMB at covered nodes (Eq. 14)
# ---------------------------------------------------------------------------------------

@njit(cache=True, parallel=True)
def stream_collide_imb(f_src, f_dst, tau, gx, gy, gz, px, py, pz, cov_index, cov_bsum,
                       cov_us, operator, cov_mom, scratch):
    """One fused pull-stream + collide step; Eq. 14 at covered nodes, Eq. 9 elsewhere.

    At a node the pulled populations ``f_i = f_src[i, x - c_i]`` (time t, pre-collision)
    give ``rho``, ``u = sum f c / rho``; uncovered nodes do BGK + Strack & Cook
    ``f_i - (f_i - f_i^eq)/tau + A rho G.c_i`` (Eq. 9); a covered node with ``B = sum B_d``
    and solid velocity ``u_s`` does Eq. 14,
    ``f_i - (1 - B)(f_i - f_i^eq)/tau + B Omega_i^s + (1 - B) A rho G.c_i``, with Omega^s
    NBB (Eq. 17), SP (Eq. 18) or HBB (Eq. 19), and stores ``sum_i Omega_i^s c_i``.
    Non-periodic axes are resting half-way bounce-back walls on the domain faces.

    Parameters
    ----------
    f_src : (15, nz, ny, nx) float64, post-collision populations of the last step.
    f_dst : (15, nz, ny, nx) float64, output (must not alias ``f_src``).
    tau : float, BGK relaxation time (> 1/2).
    gx, gy, gz : float, body-force acceleration G of Eq. 9.  As in :mod:`lbm.forcing`
        the coefficient is ``A = rho / 10`` with the local density, so a node gains
        exactly ``rho G`` of momentum per step (the paper's ``A = 1/10`` at rho = 1).
    px, py, pz : bool, periodic axes.
    cov_index : (nz, ny, nx) int32, covered index or -1.
    cov_bsum : (n_cov,) float64, sum of B_d per covered node (<= 1).
    cov_us : (3, n_cov) float64, solid velocity per covered node.
    operator : int, index in :data:`OPERATORS`.
    cov_mom : (3, n_cov) float64, output ``sum_i Omega_i^s c_i`` per covered node.
    scratch : (nz, 3, 15) float64, work space (one row per z-plane; no allocation here).
    """
    nz = f_src.shape[1]
    ny = f_src.shape[2]
    nx = f_src.shape[3]
    om = 1.0 / tau
    npx = not px
    npy = not py
    npz = not pz
    for k in prange(nz):
        fin = scratch[k, 0]
        feq = scratch[k, 1]
        fes = scratch[k, 2]
        km = k - 1 if k > 0 else nz - 1
        kp = k + 1 if k < nz - 1 else 0
        ozm = (k == 0) and npz
        ozp = (k == nz - 1) and npz
        for j in range(ny):
            jm = j - 1 if j > 0 else ny - 1
            jp = j + 1 if j < ny - 1 else 0
            oym = (j == 0) and npy
            oyp = (j == ny - 1) and npy
            for i in range(nx):
                im = i - 1 if i > 0 else nx - 1
                ip = i + 1 if i < nx - 1 else 0
                oxm = (i == 0) and npx
                oxp = (i == nx - 1) and npx
                # pull f_q(x) = f*_q(x - c_q), or f*_opp(q)(x) across a wall face
                fin[0] = f_src[0, k, j, i]
                fin[1] = f_src[2, k, j, i] if oxm else f_src[1, k, j, im]
                fin[2] = f_src[1, k, j, i] if oxp else f_src[2, k, j, ip]
                fin[3] = f_src[4, k, j, i] if oym else f_src[3, k, jm, i]
                fin[4] = f_src[3, k, j, i] if oyp else f_src[4, k, jp, i]
                fin[5] = f_src[6, k, j, i] if ozm else f_src[5, km, j, i]
                fin[6] = f_src[5, k, j, i] if ozp else f_src[6, kp, j, i]
                fin[7] = f_src[8, k, j, i] if oxm | oym | ozm else f_src[7, km, jm, im]
                fin[8] = f_src[7, k, j, i] if oxp | oyp | ozp else f_src[8, kp, jp, ip]
                fin[9] = f_src[10, k, j, i] if oxm | oym | ozp else f_src[9, kp, jm, im]
                fin[10] = f_src[9, k, j, i] if oxp | oyp | ozm else f_src[10, km, jp, ip]
                fin[11] = f_src[12, k, j, i] if oxm | oyp | ozm else f_src[11, km, jp, im]
                fin[12] = f_src[11, k, j, i] if oxp | oym | ozp else f_src[12, kp, jm, ip]
                fin[13] = f_src[14, k, j, i] if oxp | oym | ozm else f_src[13, km, jm, ip]
                fin[14] = f_src[13, k, j, i] if oxm | oyp | ozp else f_src[14, kp, jp, im]
                rho = 0.0
                mx = 0.0
                my = 0.0
                mz = 0.0
                for q in range(15):
                    v = fin[q]
                    rho += v
                    mx += v * _CX[q]
                    my += v * _CY[q]
                    mz += v * _CZ[q]
                ux = mx / rho
                uy = my / rho
                uz = mz / rho
                usq = ux * ux + uy * uy + uz * uz
                arho = STRACK_COOK_A * rho
                c = cov_index[k, j, i]
                if c < 0:
                    for q in range(15):
                        cu = _CX[q] * ux + _CY[q] * uy + _CZ[q] * uz
                        fe = _W[q] * rho * (1.0 + 3.0 * cu + 4.5 * cu * cu - 1.5 * usq)
                        gc = _CX[q] * gx + _CY[q] * gy + _CZ[q] * gz
                        f_dst[q, k, j, i] = fin[q] - om * (fin[q] - fe) + arho * gc
                else:
                    b = cov_bsum[c]
                    sx = cov_us[0, c]
                    sy = cov_us[1, c]
                    sz = cov_us[2, c]
                    ssq = sx * sx + sy * sy + sz * sz
                    for q in range(15):
                        cu = _CX[q] * ux + _CY[q] * uy + _CZ[q] * uz
                        feq[q] = _W[q] * rho * (1.0 + 3.0 * cu + 4.5 * cu * cu - 1.5 * usq)
                        cs = _CX[q] * sx + _CY[q] * sy + _CZ[q] * sz
                        fes[q] = _W[q] * rho * (1.0 + 3.0 * cs + 4.5 * cs * cs - 1.5 * ssq)
                    ox = 0.0
                    oy = 0.0
                    oz = 0.0
                    for q in range(15):
                        o = _OPP[q]
                        if operator == 0:
                            omega_s = fin[o] - fin[q] + fes[q] - feq[o]
                        elif operator == 1:
                            omega_s = fes[q] - fin[q] + (1.0 - om) * (fin[q] - fes[q])
                        else:
                            omega_s = fin[o] - fin[q] + fes[q] - fes[o]
                        ox += omega_s * _CX[q]
                        oy += omega_s * _CY[q]
                        oz += omega_s * _CZ[q]
                        gc = _CX[q] * gx + _CY[q] * gy + _CZ[q] * gz
                        f_dst[q, k, j, i] = (fin[q] - om * (1.0 - b) * (fin[q] - feq[q])
                                             + b * omega_s + (1.0 - b) * arho * gc)
                    cov_mom[0, c] = ox
                    cov_mom[1, c] = oy
                    cov_mom[2, c] = oz


# ---------------------------------------------------------------------------------------
# Row-vectorised pull stream + collide with the IMB (Eq. 14), the default step
# ---------------------------------------------------------------------------------------

_ROPTS = {"cache": True, "fastmath": {"contract"}, "error_model": "numpy"}

#: Scratch rows of :func:`stream_collide_imb_rows` (float64 part): rho, u (3), B, u_s (3),
#: sum Omega c (3).
_M_ROWS = 11


@njit(inline="always", **_ROPTS)
def _moments_row_imb(t, m, tid):
    """``m[tid, 0:4, :] = rho, u`` (float64) of the pulled row (Eqs. 2-3)."""
    nx = t.shape[2]
    for i in range(nx):
        f0 = np.float64(t[tid, 0, i])
        f1 = np.float64(t[tid, 1, i])
        f2 = np.float64(t[tid, 2, i])
        f3 = np.float64(t[tid, 3, i])
        f4 = np.float64(t[tid, 4, i])
        f5 = np.float64(t[tid, 5, i])
        f6 = np.float64(t[tid, 6, i])
        f7 = np.float64(t[tid, 7, i])
        f8 = np.float64(t[tid, 8, i])
        f9 = np.float64(t[tid, 9, i])
        f10 = np.float64(t[tid, 10, i])
        f11 = np.float64(t[tid, 11, i])
        f12 = np.float64(t[tid, 12, i])
        f13 = np.float64(t[tid, 13, i])
        f14 = np.float64(t[tid, 14, i])
        rho = (f0 + f1 + f2 + f3 + f4 + f5 + f6 + f7 + f8 + f9 + f10 + f11 + f12
               + f13 + f14)
        inv = 1.0 / rho
        m[tid, 0, i] = rho
        m[tid, 1, i] = (f1 - f2 + f7 - f8 + f9 - f10 + f11 - f12 - f13 + f14) * inv
        m[tid, 2, i] = (f3 - f4 + f7 - f8 + f9 - f10 - f11 + f12 + f13 - f14) * inv
        m[tid, 3, i] = (f5 - f6 + f7 - f8 - f9 + f10 + f11 - f12 + f13 - f14) * inv


@njit(inline="always", **_ROPTS)
def _load_solid_row(m, tid, k, j, node_b, node_us):
    """``m[tid, 4:8, :] = B, u_s`` of row (k, j); ``m[tid, 8:11, :] = 0``."""
    nx = m.shape[2]
    for i in range(nx):
        m[tid, 4, i] = node_b[k, j, i]
        m[tid, 5, i] = node_us[0, k, j, i]
        m[tid, 6, i] = node_us[1, k, j, i]
        m[tid, 7, i] = node_us[2, k, j, i]
        m[tid, 8, i] = 0.0
        m[tid, 9, i] = 0.0
        m[tid, 10, i] = 0.0


@njit(inline="always", **_ROPTS)
def _collide_pair_plain(f_dst, t, m, tid, p, n, k, j, solid, sx, sy, sz, om, w, gx, gy, gz):
    """Populations ``p`` and ``n = opp(p)``, c_p = (sx, sy, sz): BGK + Strack & Cook (Eq. 9)."""
    nx = t.shape[2]
    gc = 0.1 * (sx * gx + sy * gy + sz * gz)
    omc = 1.0 - om
    for i in range(nx):
        rho = m[tid, 0, i]
        ux = m[tid, 1, i]
        uy = m[tid, 2, i]
        uz = m[tid, 3, i]
        cu = sx * ux + sy * uy + sz * uz
        er = om * rho * w
        sym = er * (1.0 - 1.5 * (ux * ux + uy * uy + uz * uz) + 4.5 * cu * cu)
        asym = er * 3.0 * cu + rho * gc
        sol = solid[k, j, i] != 0
        vp = omc * t[tid, p, i] + sym + asym
        vn = omc * t[tid, n, i] + sym - asym
        f_dst[p, k, j, i] = w if sol else vp
        f_dst[n, k, j, i] = w if sol else vn


@njit(inline="always", **_ROPTS)
def _collide_pair_imb(f_dst, t, m, tid, p, n, k, j, solid, sx, sy, sz, om, w, gx, gy, gz,
                      a1, a2, a3, a4, a5):
    """Populations ``p`` and ``n = opp(p)`` by Eq. 14; adds ``(Omega_p - Omega_n) c_p``
    to ``m[tid, 8:11]``.

    The solid operator is ``Omega_p = a1 f_n + a2 f_p + a3 f^eq_p(u_s) + a4 f^eq_n(u_s)
    + a5 f^eq_n(u)``: NBB (Eq. 17) ``(1, -1, 1, 0, -1)``, SP (Eq. 18) ``(0, -1/tau,
    1/tau, 0, 0)``, HBB (Eq. 19) ``(1, -1, 1, -1, 0)`` (branch-free, so it vectorises).
    """
    nx = t.shape[2]
    gc = 0.1 * (sx * gx + sy * gy + sz * gz)
    for i in range(nx):
        rho = m[tid, 0, i]
        ux = m[tid, 1, i]
        uy = m[tid, 2, i]
        uz = m[tid, 3, i]
        b = m[tid, 4, i]
        vx = m[tid, 5, i]
        vy = m[tid, 6, i]
        vz = m[tid, 7, i]
        wr = w * rho
        cu = sx * ux + sy * uy + sz * uz
        sym = wr * (1.0 - 1.5 * (ux * ux + uy * uy + uz * uz) + 4.5 * cu * cu)
        asym = wr * 3.0 * cu
        cs = sx * vx + sy * vy + sz * vz
        ssym = wr * (1.0 - 1.5 * (vx * vx + vy * vy + vz * vz) + 4.5 * cs * cs)
        sasym = wr * 3.0 * cs
        fp = np.float64(t[tid, p, i])
        fn = np.float64(t[tid, n, i])
        fe_p = sym + asym
        fe_n = sym - asym
        fs_p = ssym + sasym
        fs_n = ssym - sasym
        o_p = a1 * fn + a2 * fp + a3 * fs_p + a4 * fs_n + a5 * fe_n
        o_n = a1 * fp + a2 * fn + a3 * fs_n + a4 * fs_p + a5 * fe_p
        ob = 1.0 - b
        force = ob * rho * gc
        vp = fp - om * ob * (fp - fe_p) + b * o_p + force
        vn = fn - om * ob * (fn - fe_n) + b * o_n - force
        sol = solid[k, j, i] != 0
        f_dst[p, k, j, i] = w if sol else vp
        f_dst[n, k, j, i] = w if sol else vn
        d = o_p - o_n
        m[tid, 8, i] += d * sx
        m[tid, 9, i] += d * sy
        m[tid, 10, i] += d * sz


@njit(inline="always", **_ROPTS)
def _collide_rest(f_dst, t, m, tid, k, j, solid, om, w0, a1, a2, a3, a4, a5, imb):
    """Rest population: Eq. 9 (``imb`` False) or Eq. 14 (``Omega_0`` as in
    :func:`_collide_pair_imb` with ``p = n = 0``)."""
    nx = t.shape[2]
    for i in range(nx):
        rho = m[tid, 0, i]
        ux = m[tid, 1, i]
        uy = m[tid, 2, i]
        uz = m[tid, 3, i]
        f0 = np.float64(t[tid, 0, i])
        fe = w0 * rho * (1.0 - 1.5 * (ux * ux + uy * uy + uz * uz))
        if imb:
            b = m[tid, 4, i]
            vx = m[tid, 5, i]
            vy = m[tid, 6, i]
            vz = m[tid, 7, i]
            fs = w0 * rho * (1.0 - 1.5 * (vx * vx + vy * vy + vz * vz))
            o0 = (a1 + a2) * f0 + (a3 + a4) * fs + a5 * fe
            val = f0 - om * (1.0 - b) * (f0 - fe) + b * o0
        else:
            val = f0 - om * (f0 - fe)
        f_dst[0, k, j, i] = w0 if solid[k, j, i] != 0 else val


@njit(inline="always", **_ROPTS)
def _zero_solid_mom(m, tid, k, j, solid):
    """``m[tid, 8:11, i] = 0`` at the row's wall nodes (no momentum exchange there)."""
    nx = m.shape[2]
    for i in range(nx):
        sol = solid[k, j, i] != 0
        m[tid, 8, i] = 0.0 if sol else m[tid, 8, i]
        m[tid, 9, i] = 0.0 if sol else m[tid, 9, i]
        m[tid, 10, i] = 0.0 if sol else m[tid, 10, i]


@njit(inline="always", **_ROPTS)
def _store_mom_row(m, tid, k, j, node_b, node_mom):
    """``node_mom[:, k, j, i] = m[tid, 8:11, i]`` at the row's covered nodes (B > 0)."""
    nx = m.shape[2]
    for i in range(nx):
        if node_b[k, j, i] > 0.0:
            node_mom[0, k, j, i] = m[tid, 8, i]
            node_mom[1, k, j, i] = m[tid, 9, i]
            node_mom[2, k, j, i] = m[tid, 10, i]


@njit(inline="always", **_ROPTS)
def _row_segment_sums(m, tid, k, j, ny, row_seg_start, seg_i0, seg_len, seg_b0, seg_b,
                      seg_slot, seg_sum):
    """The five sums of each segment of row (k, j) (:func:`segment_force_torque`) from
    the row's momentum exchange ``m[tid, 8:11]``, written at the segment's place in
    particle order."""
    row = k * ny + j
    for s in range(row_seg_start[row], row_seg_start[row + 1]):
        i0 = seg_i0[s]
        b0 = seg_b0[s]
        sx = 0.0
        sy = 0.0
        sz = 0.0
        qy = 0.0
        qz = 0.0
        for t in range(seg_len[s]):
            b = seg_b[b0 + t]
            ey = b * m[tid, 9, i0 + t]
            ez = b * m[tid, 10, i0 + t]
            sx += b * m[tid, 8, i0 + t]
            sy += ey
            sz += ez
            qy += t * ey
            qz += t * ez
        w = seg_slot[s]
        seg_sum[w, 0] = sx
        seg_sum[w, 1] = sy
        seg_sum[w, 2] = sz
        seg_sum[w, 3] = qy
        seg_sum[w, 4] = qz


@njit(inline="always", **_ROPTS)
def _imb_pair(f_dst, fp, fn, p, n, k, j, i, rho, ux, uy, uz, base_u, vx, vy, vz, base_s,
              b, omb, fob, sx, sy, sz, w, gc, a1, a2, a3, a4, a5):
    """Write ``f*_p, f*_n`` of one node by Eq. 14 (the arithmetic of
    :func:`_collide_pair_imb`); returns ``Omega_p - Omega_n``.

    ``base_u = 1 - 3/2 u.u``, ``base_s = 1 - 3/2 u_s.u_s``, ``omb = (1 - B) / tau``,
    ``fob = (1 - B) rho``, ``gc = A' c_p . G`` with ``A' = 1/10``.
    """
    wr = w * rho
    cu = sx * ux + sy * uy + sz * uz
    sym = wr * (base_u + 4.5 * cu * cu)
    asym = wr * 3.0 * cu
    cs = sx * vx + sy * vy + sz * vz
    ssym = wr * (base_s + 4.5 * cs * cs)
    sasym = wr * 3.0 * cs
    fe_p = sym + asym
    fe_n = sym - asym
    fs_p = ssym + sasym
    fs_n = ssym - sasym
    o_p = a1 * fn + a2 * fp + a3 * fs_p + a4 * fs_n + a5 * fe_n
    o_n = a1 * fp + a2 * fn + a3 * fs_n + a4 * fs_p + a5 * fe_p
    force = fob * gc
    f_dst[p, k, j, i] = fp - omb * (fp - fe_p) + b * o_p + force
    f_dst[n, k, j, i] = fn - omb * (fn - fe_n) + b * o_n - force
    return o_p - o_n


@njit(inline="always", **_ROPTS)
def _imb_row(f_src, f_dst, k, j, km, kp, jm, jp, node_b, node_us, m, tid, om, w0, wa, wd,
             gx, gy, gz, a1, a2, a3, a4, a5):
    """Stream + Eq. 14 along a whole x row whose 3 x 3 source rows hold no wall node
    (x periodic).

    One loop: 15 population loads, B and u_s, 15 population stores per node, and
    ``sum_i Omega_i^s c_i`` into the thread's scratch rows ``m[tid, 8:11]`` (read back by
    :func:`_row_segment_sums` and, when recorded, :func:`_store_mom_row`).  As in
    :func:`lbm.kernels._fused_row` the periodic x neighbour is chosen by a conditional
    (gathers once vectorised).  Cutting the row into its two end nodes and an interior
    with loop-invariant offsets (contiguous loads shifted by one node) was 25-35 % slower
    with 512-bit vectors, where every such load splits a cache line: 64^3 / 128^3 with
    every row covered, 41.2 / 35.2 against 62.4 / 45.6 MLUPS, results bit-identical.
    Every node takes Eq. 14; ``B = 0`` at the row's uncovered nodes reduces it to Eq. 9.
    Arithmetic is float64 whatever the population dtype.
    """
    nx = f_src.shape[3]
    ga = 0.1 * gx
    gb = 0.1 * gy
    gcz = 0.1 * gz
    g7 = 0.1 * (gx + gy + gz)
    g9 = 0.1 * (gx + gy - gz)
    g11 = 0.1 * (gx - gy + gz)
    g13 = 0.1 * (-gx + gy + gz)
    a12 = a1 + a2
    a34 = a3 + a4
    for i in range(nx):
        im = i - 1 if i > 0 else nx - 1
        ip = i + 1 if i < nx - 1 else 0
        f0 = np.float64(f_src[0, k, j, i])
        f1 = np.float64(f_src[1, k, j, im])
        f2 = np.float64(f_src[2, k, j, ip])
        f3 = np.float64(f_src[3, k, jm, i])
        f4 = np.float64(f_src[4, k, jp, i])
        f5 = np.float64(f_src[5, km, j, i])
        f6 = np.float64(f_src[6, kp, j, i])
        f7 = np.float64(f_src[7, km, jm, im])
        f8 = np.float64(f_src[8, kp, jp, ip])
        f9 = np.float64(f_src[9, kp, jm, im])
        f10 = np.float64(f_src[10, km, jp, ip])
        f11 = np.float64(f_src[11, km, jp, im])
        f12 = np.float64(f_src[12, kp, jm, ip])
        f13 = np.float64(f_src[13, km, jm, ip])
        f14 = np.float64(f_src[14, kp, jp, im])
        rho = (f0 + f1 + f2 + f3 + f4 + f5 + f6 + f7 + f8 + f9 + f10 + f11 + f12
               + f13 + f14)
        inv = 1.0 / rho
        ux = (f1 - f2 + f7 - f8 + f9 - f10 + f11 - f12 - f13 + f14) * inv
        uy = (f3 - f4 + f7 - f8 + f9 - f10 - f11 + f12 + f13 - f14) * inv
        uz = (f5 - f6 + f7 - f8 - f9 + f10 + f11 - f12 + f13 - f14) * inv
        b = node_b[k, j, i]
        vx = node_us[0, k, j, i]
        vy = node_us[1, k, j, i]
        vz = node_us[2, k, j, i]
        base_u = 1.0 - 1.5 * (ux * ux + uy * uy + uz * uz)
        base_s = 1.0 - 1.5 * (vx * vx + vy * vy + vz * vz)
        ob = 1.0 - b
        omb = om * ob
        fob = ob * rho
        fe0 = w0 * rho * base_u
        fs0 = w0 * rho * base_s
        o0 = a12 * f0 + a34 * fs0 + a5 * fe0
        f_dst[0, k, j, i] = f0 - omb * (f0 - fe0) + b * o0
        d1 = _imb_pair(f_dst, f1, f2, 1, 2, k, j, i, rho, ux, uy, uz, base_u, vx, vy, vz,
                       base_s, b, omb, fob, 1.0, 0.0, 0.0, wa, ga, a1, a2, a3, a4, a5)
        d3 = _imb_pair(f_dst, f3, f4, 3, 4, k, j, i, rho, ux, uy, uz, base_u, vx, vy, vz,
                       base_s, b, omb, fob, 0.0, 1.0, 0.0, wa, gb, a1, a2, a3, a4, a5)
        d5 = _imb_pair(f_dst, f5, f6, 5, 6, k, j, i, rho, ux, uy, uz, base_u, vx, vy, vz,
                       base_s, b, omb, fob, 0.0, 0.0, 1.0, wa, gcz, a1, a2, a3, a4, a5)
        d7 = _imb_pair(f_dst, f7, f8, 7, 8, k, j, i, rho, ux, uy, uz, base_u, vx, vy, vz,
                       base_s, b, omb, fob, 1.0, 1.0, 1.0, wd, g7, a1, a2, a3, a4, a5)
        d9 = _imb_pair(f_dst, f9, f10, 9, 10, k, j, i, rho, ux, uy, uz, base_u, vx, vy, vz,
                       base_s, b, omb, fob, 1.0, 1.0, -1.0, wd, g9, a1, a2, a3, a4, a5)
        d11 = _imb_pair(f_dst, f11, f12, 11, 12, k, j, i, rho, ux, uy, uz, base_u, vx, vy,
                        vz, base_s, b, omb, fob, 1.0, -1.0, 1.0, wd, g11, a1, a2, a3, a4, a5)
        d13 = _imb_pair(f_dst, f13, f14, 13, 14, k, j, i, rho, ux, uy, uz, base_u, vx, vy,
                        vz, base_s, b, omb, fob, -1.0, 1.0, 1.0, wd, g13, a1, a2, a3, a4, a5)
        m[tid, 8, i] = d1 + d7 + d9 + d11 - d13
        m[tid, 9, i] = d3 + d7 + d9 - d11 + d13
        m[tid, 10, i] = d5 + d7 - d9 + d11 + d13


@njit(parallel=True, **_ROPTS)
def stream_collide_imb_rows(f_src, f_dst, solid, tau, gx, gy, gz, px, py, pz, node_b,
                            node_us, row_cov, operator, node_mom, record, row_seg_start,
                            seg_i0, seg_len, seg_b0, seg_b, seg_slot, seg_sum, scratch_f,
                            scratch_m):
    """One pull-stream + collide step, Eq. 14 at covered nodes, Eq. 9 elsewhere, by rows.

    The same step as :func:`stream_collide_imb` (its reference) with the voxel wall mask
    of :class:`lbm.solver.LBMSolver` and float32 or float64 populations.  Row by row
    (prange over z) the 15 pulled populations of an x row go into a per-thread scratch
    row (bounce-back from ``solid`` nodes and non-periodic faces, as in
    :func:`lbm.kernels.stream_collide_pull`), then every x loop touches few arrays so
    that it vectorises.  A row without covered node (``row_cov == 0``) takes the plain
    BGK + Strack & Cook path; a covered row takes Eq. 14 at every node (``B = 0`` at its
    uncovered nodes reduces it to Eq. 9 exactly) and leaves ``sum_i Omega_i^s c_i`` of
    the row in the thread's scratch.  Solid nodes get the rest state ``w_q`` (and no
    momentum exchange).  Right after each covered row, while it is in cache, the sums of
    the footprint segments on it are written (:func:`_row_segment_sums`), from which
    :func:`segment_force_torque` gives the forces and torques.  This replaced storing
    ``node_mom`` every step and gathering it back over each particle's entries
    (:func:`particle_force_torque`): at 128^3 with 35 % coverage (6490 spheres of
    a/dx = 3, 257 k segments) the IMB step went from 1.66 / 1.69 / 1.76 to 1.52 / 1.51 /
    1.56 times the plain step (three same-process A/B runs, medians of 21 alternating
    repeats; the step without the force part 1.30-1.35).  Two details carry it: the
    segments' B_d are copied in row order (:func:`segment_weights`; read from the
    particles' slots they cost a cache miss per segment) and the sums are written in
    particle order (read back through an index, :func:`segment_force_torque` took 4.8
    instead of 1.4 ms).  Inlining the fast row once per operator, with its coefficients
    as constants, measured no faster (1.30 / 1.36 against 1.32 / 1.36) and is not done.
    Arithmetic is float64 whatever the population dtype.

    Parameters
    ----------
    f_src : (15, nz, ny, nx) float32/float64, post-collision populations of time t.
    f_dst : like ``f_src``, output, must not alias it.
    solid : (nz, ny, nx) uint8, nonzero at solid (bounce-back) nodes.
    tau : float, BGK relaxation time.
    gx, gy, gz : float, body-force acceleration G (Eq. 9, ``A = rho / 10``).
    px, py, pz : bool, periodic axes.
    node_b : (nz, ny, nx) float64, sum of B_d (<= 1), 0 at uncovered nodes.
    node_us : (3, nz, ny, nx) float64, solid velocity.
    row_cov : (nz, ny) uint8, 1 where the row holds a covered node.
    operator : int, index in :data:`OPERATORS`.
    node_mom : (3, nz, ny, nx) float64, output at the covered nodes (B > 0) when
        ``record``; other nodes are left untouched.
    record : bool, store ``sum_i Omega_i^s c_i`` in ``node_mom`` (it is needed only to
        inspect the momentum exchange: the forces come from the segment sums).
    row_seg_start, seg_i0, seg_len, seg_b0, seg_slot : the footprints' row segments
        (:func:`build_row_segments`).
    seg_b : float64, their B_d in row order (:func:`segment_weights`).
    seg_sum : (>= n_seg, 5) float64, output: the sums of each segment, at ``seg_slot``
        (:func:`segment_force_torque`).
    scratch_f : (n_threads, 15, nx) of the population dtype; scratch_m : (n_threads,
        11, nx) float64; ``n_threads >= numba.config.NUMBA_NUM_THREADS``.
    """
    nz, ny, _ = solid.shape
    om = 1.0 / tau
    if operator == 0:
        a1, a2, a3, a4, a5 = 1.0, -1.0, 1.0, 0.0, -1.0
    elif operator == 1:
        a1, a2, a3, a4, a5 = 0.0, -om, om, 0.0, 0.0
    else:
        a1, a2, a3, a4, a5 = 1.0, -1.0, 1.0, -1.0, 0.0
    w0 = _W[0]
    wa = _W[1]
    wd = _W[7]
    npy = not py
    npz = not pz
    t = scratch_f
    m = scratch_m
    for k in prange(nz):
        tid = numba.get_thread_id()
        km = k - 1 if k > 0 else nz - 1
        kp = k + 1 if k < nz - 1 else 0
        # bitwise & / | on the face flags (short-circuit and/or kept LLVM from
        # vectorising the fused row loops, see lbm.kernels.stream_collide_pull)
        ozm = (k == 0) & npz
        ozp = (k == nz - 1) & npz
        for j in range(ny):
            jm = j - 1 if j > 0 else ny - 1
            jp = j + 1 if j < ny - 1 else 0
            oym = (j == 0) & npy
            oyp = (j == ny - 1) & npy
            face = oym | oyp | ozm | ozp
            if px & (face == False) and _rows_fluid(solid, km, k, kp, jm, j, jp):
                if row_cov[k, j] == 0:
                    _fused_row(f_src, f_dst, k, j, km, kp, jm, jp, om, 1.0 - om, w0, wa, wd,
                               0.0, 0.0, 0.0, 0.1, 0.1, 0.0, gx, gy, gz, 1.0, 0.0, -1.0,
                               1.5, 3.0, 4.5, 9.0)
                else:
                    _imb_row(f_src, f_dst, k, j, km, kp, jm, jp, node_b, node_us, m,
                             tid, om, w0, wa, wd, gx, gy, gz, a1, a2, a3, a4, a5)
                    if record:
                        _store_mom_row(m, tid, k, j, node_b, node_mom)
                    _row_segment_sums(m, tid, k, j, ny, row_seg_start, seg_i0, seg_len,
                                      seg_b0, seg_b, seg_slot, seg_sum)
                continue
            _pull_row(t, tid, 0, f_src, 0, k, j, k, j, solid, 0, px, False)
            _pull_row(t, tid, 1, f_src, 2, k, j, k, j, solid, 1, px, False)
            _pull_row(t, tid, 2, f_src, 1, k, j, k, j, solid, -1, px, False)
            _pull_row(t, tid, 3, f_src, 4, k, j, k, jm, solid, 0, px, oym)
            _pull_row(t, tid, 4, f_src, 3, k, j, k, jp, solid, 0, px, oyp)
            _pull_row(t, tid, 5, f_src, 6, k, j, km, j, solid, 0, px, ozm)
            _pull_row(t, tid, 6, f_src, 5, k, j, kp, j, solid, 0, px, ozp)
            _pull_row(t, tid, 7, f_src, 8, k, j, km, jm, solid, 1, px, oym | ozm)
            _pull_row(t, tid, 8, f_src, 7, k, j, kp, jp, solid, -1, px, oyp | ozp)
            _pull_row(t, tid, 9, f_src, 10, k, j, kp, jm, solid, 1, px, oym | ozp)
            _pull_row(t, tid, 10, f_src, 9, k, j, km, jp, solid, -1, px, oyp | ozm)
            _pull_row(t, tid, 11, f_src, 12, k, j, km, jp, solid, 1, px, oyp | ozm)
            _pull_row(t, tid, 12, f_src, 11, k, j, kp, jm, solid, -1, px, oym | ozp)
            _pull_row(t, tid, 13, f_src, 14, k, j, km, jm, solid, -1, px, oym | ozm)
            _pull_row(t, tid, 14, f_src, 13, k, j, kp, jp, solid, 1, px, oyp | ozp)
            _moments_row_imb(t, m, tid)
            if row_cov[k, j] == 0:
                _collide_rest(f_dst, t, m, tid, k, j, solid, om, w0, a1, a2, a3, a4, a5,
                              False)
                _collide_pair_plain(f_dst, t, m, tid, 1, 2, k, j, solid, 1.0, 0.0, 0.0,
                                    om, wa, gx, gy, gz)
                _collide_pair_plain(f_dst, t, m, tid, 3, 4, k, j, solid, 0.0, 1.0, 0.0,
                                    om, wa, gx, gy, gz)
                _collide_pair_plain(f_dst, t, m, tid, 5, 6, k, j, solid, 0.0, 0.0, 1.0,
                                    om, wa, gx, gy, gz)
                _collide_pair_plain(f_dst, t, m, tid, 7, 8, k, j, solid, 1.0, 1.0, 1.0,
                                    om, wd, gx, gy, gz)
                _collide_pair_plain(f_dst, t, m, tid, 9, 10, k, j, solid, 1.0, 1.0, -1.0,
                                    om, wd, gx, gy, gz)
                _collide_pair_plain(f_dst, t, m, tid, 11, 12, k, j, solid, 1.0, -1.0, 1.0,
                                    om, wd, gx, gy, gz)
                _collide_pair_plain(f_dst, t, m, tid, 13, 14, k, j, solid, -1.0, 1.0, 1.0,
                                    om, wd, gx, gy, gz)
            else:
                _load_solid_row(m, tid, k, j, node_b, node_us)
                _collide_rest(f_dst, t, m, tid, k, j, solid, om, w0, a1, a2, a3, a4, a5,
                              True)
                _collide_pair_imb(f_dst, t, m, tid, 1, 2, k, j, solid, 1.0, 0.0, 0.0,
                                  om, wa, gx, gy, gz, a1, a2, a3, a4, a5)
                _collide_pair_imb(f_dst, t, m, tid, 3, 4, k, j, solid, 0.0, 1.0, 0.0,
                                  om, wa, gx, gy, gz, a1, a2, a3, a4, a5)
                _collide_pair_imb(f_dst, t, m, tid, 5, 6, k, j, solid, 0.0, 0.0, 1.0,
                                  om, wa, gx, gy, gz, a1, a2, a3, a4, a5)
                _collide_pair_imb(f_dst, t, m, tid, 7, 8, k, j, solid, 1.0, 1.0, 1.0,
                                  om, wd, gx, gy, gz, a1, a2, a3, a4, a5)
                _collide_pair_imb(f_dst, t, m, tid, 9, 10, k, j, solid, 1.0, 1.0, -1.0,
                                  om, wd, gx, gy, gz, a1, a2, a3, a4, a5)
                _collide_pair_imb(f_dst, t, m, tid, 11, 12, k, j, solid, 1.0, -1.0, 1.0,
                                  om, wd, gx, gy, gz, a1, a2, a3, a4, a5)
                _collide_pair_imb(f_dst, t, m, tid, 13, 14, k, j, solid, -1.0, 1.0, 1.0,
                                  om, wd, gx, gy, gz, a1, a2, a3, a4, a5)
                _zero_solid_mom(m, tid, k, j, solid)
                if record:
                    _store_mom_row(m, tid, k, j, node_b, node_mom)
                _row_segment_sums(m, tid, k, j, ny, row_seg_start, seg_i0, seg_len, seg_b0,
                                  seg_b, seg_slot, seg_sum)


def make_row_scratch(nx: int, dtype: np.dtype | type) -> tuple[np.ndarray, np.ndarray]:
    """Per-thread scratch of :func:`stream_collide_imb_rows`: ((n_threads, 15, nx) of
    ``dtype``, (n_threads, 11, nx) float64)."""
    n = numba.config.NUMBA_NUM_THREADS
    return np.zeros((n, 15, nx), dtype=dtype), np.zeros((n, _M_ROWS, nx))


def pull_reference(f_src: np.ndarray, periodic: Sequence[bool],
                   solid: np.ndarray | None = None) -> np.ndarray:
    """NumPy reference of the pull streaming with periodic axes or resting half-way walls.

    ``solid`` (nz, ny, nx), optional: a population pulled from a nonzero (solid) node is
    replaced by the node's own opposite one (half-way bounce-back), as for a wall face.
    """
    out = np.empty_like(f_src)
    nz, ny, nx = f_src.shape[1:]
    k, j, i = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    for q in range(15):
        src = [i - C[q, 0], j - C[q, 1], k - C[q, 2]]
        wall = np.zeros(i.shape, bool)
        for d, n in enumerate((nx, ny, nz)):
            outside = (src[d] < 0) | (src[d] >= n)
            if periodic[d]:
                src[d] = src[d] % n
            else:
                wall |= outside
                src[d] = np.clip(src[d], 0, n - 1)
        if solid is not None:
            wall |= np.asarray(solid)[src[2], src[1], src[0]] != 0
        out[q] = np.where(wall, f_src[OPPOSITE[q]], f_src[q][src[2], src[1], src[0]])
    return out


def stream_collide_imb_reference(f_src, tau, accel, periodic, bsum, us, operator,
                                 solid=None):
    """NumPy reference of :func:`stream_collide_imb` and :func:`stream_collide_imb_rows`.

    Dense fields, float64 arithmetic whatever the dtype of ``f_src``.

    Parameters
    ----------
    bsum : (nz, ny, nx), sum of B_d (0 at uncovered nodes).
    us : (3, nz, ny, nx), solid velocity.
    operator : str, one of :data:`OPERATORS`.
    solid : (nz, ny, nx) or None, the voxel wall mask: bounce-back from its nodes, which
        get the rest state ``w_q`` and ``mom = 0``.

    Returns
    -------
    (f_dst (15, nz, ny, nx), mom (3, nz, ny, nx) = sum_i Omega_i^s c_i).
    """
    from lbm.equilibrium import equilibrium

    fin = pull_reference(f_src, periodic, solid).astype(np.float64)
    rho = fin.sum(axis=0)
    u = np.einsum("qd,q...->d...", C.astype(float), fin) / rho
    feq = equilibrium(rho, u)
    fes = equilibrium(rho, us)
    opp = OPPOSITE
    if operator == "nbb":
        omega_s = fin[opp] - fin + fes - feq[opp]
    elif operator == "sp":
        omega_s = fes - fin + (1.0 - 1.0 / tau) * (fin - fes)
    elif operator == "hbb":
        omega_s = fin[opp] - fin + fes - fes[opp]
    else:
        raise ValueError(f"operator must be one of {list(OPERATORS)}; got {operator!r}")
    gc = (C.astype(float) @ np.asarray(accel, float))[:, None, None, None]
    b = bsum[None]
    f_dst = (fin - (1.0 - b) * (fin - feq) / tau + b * omega_s
             + (1.0 - b) * STRACK_COOK_A * rho[None] * gc)
    mom = np.einsum("qd,q...->d...", C.astype(float), omega_s)
    if solid is not None:
        wall = np.asarray(solid) != 0
        f_dst = np.where(wall[None], W[:, None, None, None], f_dst)
        mom = np.where(wall[None], 0.0, mom)
    return f_dst, mom


# ---------------------------------------------------------------------------------------
# Hydrodynamic force and torque (Eqs. 20-21)
# ---------------------------------------------------------------------------------------

def spatial_order(positions: np.ndarray) -> np.ndarray:
    """Particles sorted by the node their centre lies in, z slowest then y then x.

    Parameters
    ----------
    positions : (n, 3) float64, centres (lattice units).

    Returns
    -------
    (n,) int64, a permutation of ``range(n)``.
    """
    cell = np.floor(positions)
    return np.lexsort((cell[:, 0], cell[:, 1], cell[:, 2])).astype(np.int64)


@njit(cache=True, parallel=True, fastmath={"reassoc", "contract"}, error_model="numpy")
def particle_force_torque(order, offsets, counts, entry_ijk, entry_cov, entry_b, cov_mom,
                          positions, nx, ny, nz, px, py, pz, force, torque):
    """Hydrodynamic force (Eq. 20) and torque (Eq. 21) on every particle, lattice units.

    ``F_d = - sum_n B_{d,n} m_n`` and ``T_d = sum_n r_{d,n} x (- B_{d,n} m_n)`` with
    ``m_n = sum_i Omega_i^s c_i`` from :func:`stream_collide_imb` and ``r`` the minimum
    image of ``x_n - x_d``.  The forces of the ``fused`` kernel; the ``rows`` kernel sums
    by row segments instead (:func:`segment_force_torque`), which avoids this gather of
    ``m`` from main memory.

    Compiled with ``reassoc`` so that LLVM vectorises the six sums over a particle's
    entries (partial sums per vector lane, added at the end): the sums then differ from
    the sequential order by round-off only.  Measured at 128^3 with 35 % coverage (1.3 M
    entries, 512-bit vectors, each call right after a stream-collide step, same-process
    A/B, two runs): 22.6 -> 13.4 and 20.5 -> 12.1 ms.

    Parameters
    ----------
    order : (n,) int64, a permutation of the particles, the order they are visited in
        (:func:`spatial_order`: neighbours in space one after the other, so the gathers
        of ``cov_mom`` walk the grid nearly in memory order; measured 0.7x the time of
        the index order at 128^3, 35 %).  The result does not depend on it.
    offsets, counts, entry_cov, entry_b : entries (module docstring).
    entry_ijk : (3, offsets[-1]) int32, node coordinates (:func:`entry_coordinates`).
    cov_mom : (3, n_cov) float64, indexed by ``entry_cov`` (the rows kernel passes the
        flat ``node_mom`` with ``entry_node`` as ``entry_cov``).
    positions : (n, 3) float64, lattice units.
    nx, ny, nz, px, py, pz : grid size and periodic axes.
    force, torque : (n, 3) float64, output (momentum per time step, lattice units).
    """
    for w in prange(counts.size):
        p = order[w]
        fx = 0.0
        fy = 0.0
        fz = 0.0
        tx = 0.0
        ty = 0.0
        tz = 0.0
        s = offsets[p]
        for e in range(s, s + counts[p]):
            c = entry_cov[e]
            b = entry_b[e]
            ex = -b * cov_mom[0, c]
            ey = -b * cov_mom[1, c]
            ez = -b * cov_mom[2, c]
            rx = _min_image(entry_ijk[0, e] + 0.5 - positions[p, 0], nx, px)
            ry = _min_image(entry_ijk[1, e] + 0.5 - positions[p, 1], ny, py)
            rz = _min_image(entry_ijk[2, e] + 0.5 - positions[p, 2], nz, pz)
            fx += ex
            fy += ey
            fz += ez
            tx += ry * ez - rz * ey
            ty += rz * ex - rx * ez
            tz += rx * ey - ry * ex
        force[p, 0] = fx
        force[p, 1] = fy
        force[p, 2] = fz
        torque[p, 0] = tx
        torque[p, 1] = ty
        torque[p, 2] = tz


def force_to_si(force: np.ndarray, dx_m: float, dt_s: float,
                density_kg_m3: float) -> np.ndarray:
    """Lattice force (momentum per step, reference density 1) to newtons.

    The lattice mass unit is ``density_kg_m3 dx_m^3``, so one lattice force unit is
    ``density_kg_m3 dx_m^4 / dt_s^2`` N (Eq. 20's ``dx^2/dt`` with the populations
    carrying the density ``density_kg_m3 dx^2 / dt`` per unit lattice population).
    """
    return np.asarray(force) * density_kg_m3 * dx_m ** 4 / dt_s ** 2


def torque_to_si(torque: np.ndarray, dx_m: float, dt_s: float,
                 density_kg_m3: float) -> np.ndarray:
    """Lattice torque to N m: ``density_kg_m3 dx_m^5 / dt_s^2`` per lattice unit."""
    return np.asarray(torque) * density_kg_m3 * dx_m ** 5 / dt_s ** 2


def node_solid_state_reference(footprints, positions, velocities, omegas, shape, periodic,
                               tau, weighting):
    """NumPy reference of :func:`node_weights` + :func:`node_solid_velocity`, dense fields.

    Parameters
    ----------
    footprints : list of (nz, ny, nx) eps fields, one per particle.
    weighting : str, one of :data:`WEIGHTINGS`.

    Returns
    -------
    (bsum (nz, ny, nx) clipped to 1, us (3, nz, ny, nx), b list of per-particle B fields).
    """
    nz, ny, nx = shape
    k, j, i = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    node = np.stack([i + 0.5, j + 0.5, k + 0.5])
    bsum = np.zeros(shape)
    us = np.zeros((3,) + tuple(shape))
    bs = []
    for p, eps in enumerate(footprints):
        if weighting == "epsilon":
            b = eps.copy()
        elif weighting == "noble_torczynski":
            b = eps * (tau - 0.5) / ((1.0 - eps) + (tau - 0.5))
        else:
            raise ValueError(f"weighting must be one of {list(WEIGHTINGS)}; got {weighting!r}")
        r = node - np.asarray(positions[p], float)[:, None, None, None]
        for d, n in enumerate((nx, ny, nz)):
            if periodic[d]:
                r[d] -= n * np.floor(r[d] / n + 0.5)
        vel = np.asarray(velocities[p], float)[:, None, None, None] + np.cross(
            np.asarray(omegas[p], float), r, axisb=0, axisc=0)
        bsum += b
        us += b * vel
        bs.append(b)
    us = np.where(bsum > 0, us / np.where(bsum > 0, bsum, 1.0), 0.0)
    scale = np.where(bsum > 1.0, 1.0 / np.where(bsum > 0, bsum, 1.0), 1.0)
    bs = [b * scale for b in bs]
    return np.minimum(bsum, 1.0), us, bs


def particle_force_torque_reference(b_fields, mom, positions, shape, periodic):
    """NumPy reference of :func:`particle_force_torque` with dense fields.

    Returns
    -------
    (force (n, 3), torque (n, 3)).
    """
    nz, ny, nx = shape
    k, j, i = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    node = np.stack([i + 0.5, j + 0.5, k + 0.5])
    force = np.zeros((len(b_fields), 3))
    torque = np.zeros((len(b_fields), 3))
    for p, b in enumerate(b_fields):
        fd = -b[None] * mom
        r = node - np.asarray(positions[p], float)[:, None, None, None]
        for d, n in enumerate((nx, ny, nz)):
            if periodic[d]:
                r[d] -= n * np.floor(r[d] / n + 0.5)
        force[p] = fd.reshape(3, -1).sum(axis=1)
        torque[p] = np.cross(r, fd, axisa=0, axisb=0, axisc=0).reshape(3, -1).sum(axis=1)
    return force, torque


# ---------------------------------------------------------------------------------------
# Orchestration
# ---------------------------------------------------------------------------------------

def _check_mask(solid: object, shape: tuple) -> np.ndarray:
    """The wall mask as C-contiguous uint8 0/1 of ``shape`` (a copy); None: no walls."""
    if solid is None:
        return np.zeros(shape, dtype=np.uint8)
    if not isinstance(solid, np.ndarray):
        raise TypeError(f"solid must be a numpy array of shape (nz, ny, nx) = {shape} or "
                        f"None; got {type(solid).__name__}")
    if solid.shape != shape:
        raise ValueError(f"solid must have shape (nz, ny, nx) = {shape}; got {solid.shape}")
    if solid.dtype != np.bool_ and not np.issubdtype(solid.dtype, np.integer):
        raise TypeError(f"solid must have dtype bool or uint8; got {solid.dtype}")
    if solid.size and (solid.min() < 0 or solid.max() > 1):
        raise ValueError("solid must hold only 0 (fluid) and 1 (wall); got values in "
                         f"[{solid.min()}, {solid.max()}]")
    return np.ascontiguousarray(solid, dtype=np.uint8)


def _as_vectors(name: str, value, n: int | None) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3 or (n is not None and arr.shape[0] != n):
        want = f"({n}, 3)" if n is not None else "(n, 3)"
        raise ValueError(f"{name} must have shape {want}; got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite; got non-finite values")
    return np.ascontiguousarray(arr)


class IMBCoupling:
    """Particles mapped onto the lattice by the modified IMB (Eqs. 14-21), lattice units.

    The class owns the footprints, the covered-node list and the per-node solid state;
    the caller owns the populations and calls :meth:`step` instead of its plain
    stream-collide kernel.  Forces from :meth:`step` act over that step (momentum per
    step); convert with :meth:`forces_si` or :func:`force_to_si`.

    Parameters
    ----------
    shape : (nz, ny, nx), grid size in nodes.
    tau : BGK relaxation time, > 1/2 (Eqs. 8, 16, 18).
    periodic : (x, y, z) periodic flags; other axes are half-way bounce-back walls.
    weighting : ``"epsilon"`` (Eq. 15) or ``"noble_torczynski"`` (Eq. 16).
    operator : ``"nbb"`` (Eq. 17), ``"sp"`` (Eq. 18) or ``"hbb"`` (Eq. 19).
    solid_fraction : ``"subcell"`` (``subcells^3`` sub-points per cell) or ``"distance"``
        (linear estimate from the centre distance).
    subcells : sub-points per cell edge for ``"subcell"`` (>= 1).
    remap_tolerance : a particle whose centre moved less than this (lattice units,
        minimum image) since it was last mapped keeps its footprint (its velocity and
        the lever arms of its rotation are still updated every step); once one moved
        more, all that moved more than :data:`REMAP_BATCH_FRACTION` of it are re-mapped
        together; default 0
        (re-map every moved particle every step); :data:`SUGGESTED_REMAP_TOLERANCE`
        = 0.05 dx for travelling particles (its measured force error is stated there).
    solid : (nz, ny, nx) bool/uint8 voxel wall mask or None: nonzero nodes are
        bounce-back walls exactly as in :class:`lbm.solver.LBMSolver` (pass the
        solver's ``solid``); needs ``kernel="rows"`` when it holds a wall node.
    dtype : population dtype, float64 or float32 (forces are accumulated in float64).
    kernel : ``"rows"`` (default, fast) or ``"fused"`` (the float64 scalar reference).
    record_momentum : keep ``sum_i Omega_i^s c_i`` of every step at the covered nodes for
        :meth:`momentum_exchange` (the ``rows`` kernel otherwise sums the forces without
        storing it; the ``fused`` kernel always keeps it).
    """

    def __init__(self, shape: Sequence[int], tau: float, *,
                 periodic: Sequence[bool] = (True, True, True),
                 weighting: str = "noble_torczynski", operator: str = "nbb",
                 solid_fraction: str = "subcell", subcells: int = 8,
                 remap_tolerance: float = 0.0,
                 solid: np.ndarray | None = None,
                 dtype: np.dtype | type = np.float64, kernel: str = "rows",
                 record_momentum: bool = False) -> None:
        shape = tuple(shape)
        if len(shape) != 3 or not all(isinstance(n, (int, np.integer)) and n >= 1
                                      for n in shape):
            raise ValueError(f"shape must be three positive ints (nz, ny, nx); got {shape!r}")
        if not np.isfinite(tau) or tau <= 0.5:
            raise ValueError(f"tau must be > 1/2 (positive viscosity, Eq. 8); got {tau!r}")
        periodic = tuple(bool(p) for p in periodic)
        if len(periodic) != 3:
            raise ValueError(f"periodic must be three bools (x, y, z); got {periodic!r}")
        self.weighting_code = _choice("weighting", weighting, WEIGHTINGS)
        self.operator_code = _choice("operator", operator, OPERATORS)
        self.method_code = _choice("solid_fraction", solid_fraction, SOLID_FRACTION_METHODS)
        if not isinstance(subcells, (int, np.integer)) or subcells < 1:
            raise ValueError(f"subcells must be an int >= 1; got {subcells!r}")
        if not np.isfinite(remap_tolerance) or remap_tolerance < 0:
            raise ValueError(f"remap_tolerance must be >= 0; got {remap_tolerance!r}")
        self.kernel_code = _choice("kernel", kernel, KERNELS)
        if not isinstance(record_momentum, (bool, np.bool_)):
            raise TypeError(f"record_momentum must be True or False; got {record_momentum!r}")
        self.record_momentum = bool(record_momentum)
        dt = check_dtype(dtype)
        mask = _check_mask(solid, shape)
        if kernel == "fused" and (dt != np.float64 or mask.any()):
            raise ValueError("kernel 'fused' takes float64 populations and no wall node in "
                             f"solid; got dtype {dt} and {int(mask.sum())} wall nodes "
                             "(use kernel='rows')")
        self.shape = tuple(int(n) for n in shape)
        self.tau = float(tau)
        self.periodic = periodic
        self.weighting = weighting
        self.operator = operator
        self.solid_fraction = solid_fraction
        self.subcells = int(subcells)
        self.remap_tolerance = float(remap_tolerance)
        self.kernel = kernel
        self.dtype = dt
        self.solid = mask
        nz, ny, nx = self.shape
        self.cov_index = np.full(self.shape, -1, dtype=np.int32)
        self._scratch = np.zeros((nz, 3, 15))
        self._scratch_f, self._scratch_m = make_row_scratch(nx, dt)
        #: Dense per-node solid state on the grid (lattice units): sum of B (0 where
        #: uncovered), solid velocity, and ``sum_i Omega_i^s c_i`` of the last step.
        self.node_b = np.zeros(self.shape)
        self.node_us = np.zeros((3,) + self.shape)
        # the rows kernel writes it only when recording (50 MB at 128^3 otherwise unused)
        self.node_mom = np.zeros((3,) + (self.shape if self.record_momentum else (1, 1, 1)))
        self.row_cov = np.zeros((nz, ny), dtype=np.uint8)
        #: The footprints' x-row segments by row (:func:`build_row_segments`).
        self.row_seg_start = np.zeros(nz * ny + 1, dtype=np.int64)
        self.node_owner = np.full(self.shape, UNCOVERED_NODE, dtype=np.int32)
        #: Cumulative seconds spent in footprint updates and in the per-node solid state.
        self.solid_fraction_time_s = 0.0
        self.solid_state_time_s = 0.0
        self.set_particles(np.zeros((0, 3)), np.zeros(0))

    @classmethod
    def from_solver(cls, solver: object, **kwargs: object) -> IMBCoupling:
        """Coupling for an :class:`lbm.solver.LBMSolver`: its shape, tau, periodic axes,
        wall mask and dtype; ``kwargs`` are the other keywords (weighting, ...).

        The solver must use the Strack & Cook forcing (Eq. 9), the one Eq. 14 carries.
        """
        for attr in ("shape", "tau", "periodic", "solid", "dtype"):
            if not hasattr(solver, attr):
                raise TypeError(f"solver must be an LBMSolver (has no {attr!r}); got "
                                f"{type(solver).__name__}")
        forcing = getattr(solver, "forcing", "strack_cook")
        if forcing != "strack_cook":
            raise ValueError("solver.forcing must be 'strack_cook' (Eq. 9, the forcing of "
                             f"Eq. 14) for the IMB step; got {forcing!r}")
        return cls(solver.shape, solver.tau, periodic=solver.periodic, solid=solver.solid,
                   dtype=solver.dtype, **kwargs)

    # -- particles ---------------------------------------------------------------------
    def set_particles(self, positions, radii, velocities=None, omegas=None,
                      ids=None) -> None:
        """Replace all particles (lattice units); allocates the entry slots.

        Parameters
        ----------
        positions : (n, 3) centres; wrapped into the domain on periodic axes.
        radii : (n,) radii, > 0; on a periodic axis ``ceil(2 r) + 1`` must not exceed its
            size (a footprint never meets its own periodic image).
        velocities, omegas : (n, 3), default zero.
        ids : (n,) unique ints naming the particles, default ``0 .. n-1``.
        """
        positions = _as_vectors("positions", positions, None)
        n = positions.shape[0]
        radii = np.ascontiguousarray(np.asarray(radii, dtype=np.float64))
        if radii.shape != (n,):
            raise ValueError(f"radii must have shape ({n},); got {radii.shape}")
        if n and (not np.isfinite(radii).all() or radii.min() <= 0):
            raise ValueError("radii must be finite and > 0")
        sizes = self.shape[::-1]
        for d, axis in enumerate("xyz"):
            if self.periodic[d] and n and footprint_width(radii.max()) > sizes[d]:
                raise ValueError(f"radii must satisfy ceil(2 r) + 1 <= n{axis} = {sizes[d]} "
                                 f"on the periodic {axis} axis; got r = {radii.max()}")
        velocities = np.zeros((n, 3)) if velocities is None else _as_vectors(
            "velocities", velocities, n)
        omegas = np.zeros((n, 3)) if omegas is None else _as_vectors("omegas", omegas, n)
        ids = np.arange(n) if ids is None else np.asarray(ids)
        if ids.shape != (n,) or not np.issubdtype(ids.dtype, np.integer):
            raise ValueError(f"ids must be {n} ints; got shape {ids.shape}, dtype {ids.dtype}")
        if np.unique(ids).size != n:
            raise ValueError("ids must be unique")
        self.ids = ids.astype(np.int64)
        self._id_row = {int(i): r for r, i in enumerate(self.ids)}
        self.radii = radii
        self.positions = self._wrap(positions)
        self.velocities = velocities.copy()
        self.omegas = omegas.copy()
        caps = np.array([footprint_capacity(r) for r in radii], dtype=np.int64)
        # slots laid out in the order the per-particle kernels visit the particles
        # (spatial_order), so that they stream the entry arrays instead of jumping from
        # slot to slot: force/torque 10.2 -> 9.0 ms at 128^3 with 35 % coverage (same
        # process, medians of 11; the velocity refresh 23.9 -> 23.0 ms)
        slot_order = spatial_order(self.positions)
        self._slot_order = slot_order
        self.offsets = np.zeros(n + 1, dtype=np.int64)
        ends = np.cumsum(caps[slot_order])
        self.offsets[slot_order] = ends - caps[slot_order]
        total = int(ends[-1]) if n else 0
        self.offsets[n] = total
        self.counts = np.zeros(n, dtype=np.int64)
        self.entry_node = np.zeros(total, dtype=np.int64)
        self.entry_eps = np.zeros(total)
        self.entry_b = np.zeros(total)
        self.entry_cov = np.zeros(total, dtype=np.int64)
        self.entry_owner = np.repeat(slot_order, caps[slot_order])
        self.entry_ijk = np.zeros((3, total), dtype=np.int32)
        self.cov_entry = np.zeros(total, dtype=np.int64)
        ncap = min(total, self.cov_index.size)
        self.cov_start = np.zeros(ncap + 1, dtype=np.int64)
        self.cov_cursor = np.zeros(ncap, dtype=np.int64)
        self.cov_node = np.zeros(ncap, dtype=np.int64)
        self.cov_bsum = np.zeros(ncap)
        self.cov_shared = np.zeros(ncap, dtype=np.int64)
        #: The shared nodes' entries, contiguous (:meth:`_build_shared_table`).
        self.sh_start = np.zeros(1, dtype=np.int64)
        self.sh_owner = np.zeros(0, dtype=np.int64)
        self.sh_b = np.zeros(0)
        self.sh_ijk = np.zeros((3, 0), dtype=np.int32)
        self.sh_node = np.zeros(0, dtype=np.int64)
        #: ``cov_us`` kept for the ``fused`` kernel (filled by :meth:`_update_state`).
        self._cov_us = np.zeros((3, ncap))
        self.n_shared = 0
        self.cov_mom = np.zeros((3, ncap))
        self.cov_index.fill(-1)
        self.node_b.fill(0.0)
        self.node_us.fill(0.0)
        self.row_cov.fill(0)
        self.node_owner.fill(UNCOVERED_NODE)
        self.n_cov = 0
        self.force = np.zeros((n, 3))
        self.torque = np.zeros((n, 3))
        # a sphere meets each of the side^2 rows of its box in one run, two where the
        # run wraps round a periodic x face; build_row_segments reports it if more
        side = np.array([footprint_width(r) for r in radii], dtype=np.int64)
        self._alloc_segments(int(2 * (side * side).sum()))
        self.n_seg = 0
        self.seg_b = np.zeros(total)
        self.part_seg_start = np.zeros(n + 1, dtype=np.int64)
        self._mapped = self.positions.copy()
        #: Order the per-particle kernels visit the particles in (:func:`spatial_order`).
        self._order = np.arange(n, dtype=np.int64)
        self._remap(np.arange(n, dtype=np.int64))

    def update_particles(self, positions, velocities, omegas) -> int:
        """New centres and velocities (lattice units, same order as :meth:`set_particles`).

        Once some centre has moved more than ``remap_tolerance`` since it was last mapped,
        re-maps every particle that moved more than :data:`REMAP_BATCH_FRACTION` of it
        (the others keep their footprints); returns how many were re-mapped.
        """
        n = self.ids.size
        positions = self._wrap(_as_vectors("positions", positions, n))
        self.velocities = _as_vectors("velocities", velocities, n)
        self.omegas = _as_vectors("omegas", omegas, n)
        self.positions = positions
        delta = positions - self._mapped
        for d, size in enumerate(self.shape[::-1]):
            if self.periodic[d]:
                delta[:, d] -= size * np.floor(delta[:, d] / size + 0.5)
        dist = np.sqrt((delta * delta).sum(axis=1))
        if n and dist.max() > self.remap_tolerance:
            moved = np.flatnonzero(dist > REMAP_BATCH_FRACTION * self.remap_tolerance)
            self._remap(moved.astype(np.int64))
            return int(moved.size)
        self._update_state(velocities_only=True)
        return 0

    def _wrap(self, positions: np.ndarray) -> np.ndarray:
        out = positions.copy()
        for d, size in enumerate(self.shape[::-1]):
            if self.periodic[d]:
                out[:, d] = np.mod(out[:, d], size)
        return out

    def _alloc_segments(self, capacity: int) -> None:
        self.seg_i0 = np.zeros(capacity, dtype=np.int32)
        self.seg_len = np.zeros(capacity, dtype=np.int32)
        self.seg_owner = np.zeros(capacity, dtype=np.int64)
        self.seg_e0 = np.zeros(capacity, dtype=np.int64)
        self.seg_b0 = np.zeros(capacity, dtype=np.int64)
        self.seg_slot = np.zeros(capacity, dtype=np.int64)
        self.part_ijk = np.zeros((3, capacity), dtype=np.int32)
        self.seg_sum = np.zeros((capacity, 5))

    def _build_segments(self) -> None:
        ny = self.shape[1]
        while True:
            n = build_row_segments(self._slot_order, self.offsets, self.counts,
                                   self.entry_ijk, ny, self.row_seg_start, self.seg_i0,
                                   self.seg_len, self.seg_owner, self.seg_e0, self.seg_b0,
                                   self.seg_slot, self.part_seg_start, self.part_ijk)
            if n <= self.seg_len.size:
                self.n_seg = int(n)
                return
            self._alloc_segments(int(n))

    def _remap(self, which: np.ndarray) -> None:
        nz, ny, nx = self.shape
        px, py, pz = self.periodic
        t0 = time.perf_counter()
        if which.size:
            update_footprints(self.positions, self.radii, which, self.offsets, self.counts,
                              self.entry_node, self.entry_eps, nx, ny, nz, px, py, pz,
                              self.method_code, self.subcells)
            entry_coordinates(which, self.offsets, self.counts, self.entry_node, nx, ny,
                              self.entry_ijk)
            self._mapped[which] = self.positions[which]
            self._order = spatial_order(self._mapped)
        self.n_cov, self.n_shared = build_covered(
            self.offsets, self.counts, self.entry_node, self.entry_cov,
            self.cov_index.reshape(-1), self.cov_node, self.n_cov, self.cov_start,
            self.cov_entry, self.cov_cursor, self.node_b.reshape(-1),
            self.row_cov.reshape(-1), nx, self.node_owner.reshape(-1), self.cov_shared,
            self.node_us.reshape(3, -1))
        self._build_segments()
        self.solid_fraction_time_s += time.perf_counter() - t0
        self._update_state()

    def _build_shared_table(self) -> None:
        """The shared nodes' entries in contiguous arrays (:func:`build_shared_table`),
        regrown when a re-map shares more nodes or entries than they hold."""
        n = self.n_shared
        shared = self.cov_shared[:n]
        m = int((self.cov_start[shared + 1] - self.cov_start[shared]).sum()) if n else 0
        if self.sh_start.size < n + 1:
            self.sh_start = np.zeros(n + 1 + n // 2, dtype=np.int64)
            self.sh_ijk = np.zeros((3, n + n // 2), dtype=np.int32)
            self.sh_node = np.zeros(n + n // 2, dtype=np.int64)
        if self.sh_owner.size < m:
            self.sh_owner = np.zeros(m + m // 2, dtype=np.int64)
            self.sh_b = np.zeros(m + m // 2)
        build_shared_table(self.cov_shared, n, self.cov_start, self.cov_entry,
                           self.entry_owner, self.entry_b, self.entry_ijk, self.entry_node,
                           self.sh_start, self.sh_owner, self.sh_b, self.sh_ijk, self.sh_node)

    def _update_state(self, velocities_only: bool = False) -> None:
        """Node B (:func:`node_weights`, unless ``velocities_only``: no footprint changed
        since the last call) and the solid velocity (:func:`node_solid_velocity`)."""
        px, py, pz = self.periodic
        t0 = time.perf_counter()
        if not velocities_only:
            node_weights(self._order, self.offsets, self.counts, self.entry_node,
                         self.entry_cov, self.cov_start, self.cov_entry, self.entry_eps,
                         self.tau, self.weighting_code, self.cov_shared, self.n_shared,
                         self.cov_bsum, self.entry_b, self.node_b.reshape(-1))
            if self.kernel_code == 0:  # the rows kernel reads them
                segment_weights(self.n_seg, self.seg_e0, self.seg_len, self.seg_b0,
                                self.entry_b, self.seg_b)
            self._build_shared_table()
        node_solid_velocity(self.row_seg_start, self.seg_i0, self.seg_len, self.seg_owner,
                            self.positions, self.velocities, self.omegas, self.shape[2],
                            px, py, pz, self.n_shared, self.sh_start, self.sh_owner,
                            self.sh_b, self.sh_ijk, self.sh_node, self.node_us)
        if self.kernel_code == 1:  # the fused kernel reads u_s by covered index
            flat = self.node_us.reshape(3, -1)
            nodes = self.cov_node[:self.n_cov]
            for d in range(3):
                np.take(flat[d], nodes, out=self._cov_us[d, :self.n_cov])
        self.solid_state_time_s += time.perf_counter() - t0

    @property
    def cov_us(self) -> np.ndarray:
        """(3, n_cov) solid velocity at the covered nodes, in covered order (a copy of
        ``node_us`` there)."""
        return self.node_us.reshape(3, -1)[:, self.cov_node[:self.n_cov]]

    # -- stepping ----------------------------------------------------------------------
    def check_populations(self, f: np.ndarray, name: str = "f") -> None:
        """Raise unless ``f`` is C-contiguous, of :attr:`dtype` and shape (15, nz, ny, nx)."""
        if not isinstance(f, np.ndarray):
            raise TypeError(f"{name} must be a numpy array; got {type(f).__name__}")
        if (f.shape != (15,) + self.shape or f.dtype != self.dtype
                or not f.flags.c_contiguous):
            raise ValueError(f"{name} must be C-contiguous {self.dtype} of shape "
                             f"{(15,) + self.shape}; got {f.dtype} {f.shape}")

    def step(self, f_src: np.ndarray, f_dst: np.ndarray,
             accel: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        """Fused pull-stream + collide (Eq. 14) from ``f_src`` into ``f_dst``, then forces.

        Parameters
        ----------
        f_src, f_dst : (15, nz, ny, nx) of :attr:`dtype`, distinct buffers (swap them
            after).
        accel : body-force acceleration G of Eq. 9 (lattice units; momentum ``rho G``
            per node per step), applied with weight ``1 - sum B`` at covered nodes.
        """
        self.check_populations(f_src, "f_src")
        self.check_populations(f_dst, "f_dst")
        if f_src is f_dst or np.shares_memory(f_src, f_dst):
            raise ValueError("f_src and f_dst must be distinct buffers (pull scheme)")
        g = np.asarray(accel, dtype=np.float64)
        if g.shape != (3,) or not np.isfinite(g).all():
            raise ValueError(f"accel must be 3 finite floats; got {accel!r}")
        nz, ny, nx = self.shape
        px, py, pz = self.periodic
        if self.kernel_code == 0:
            stream_collide_imb_rows(f_src, f_dst, self.solid, self.tau, g[0], g[1], g[2],
                                    px, py, pz, self.node_b, self.node_us, self.row_cov,
                                    self.operator_code, self.node_mom, self.record_momentum,
                                    self.row_seg_start, self.seg_i0, self.seg_len,
                                    self.seg_b0, self.seg_b, self.seg_slot, self.seg_sum,
                                    self._scratch_f, self._scratch_m)
            segment_force_torque(self._slot_order, self.part_seg_start, self.part_ijk,
                                 self.seg_sum, self.positions, nx, ny, nz, px, py, pz,
                                 self.force, self.torque)
        else:
            stream_collide_imb(f_src, f_dst, self.tau, g[0], g[1], g[2], px, py, pz,
                               self.cov_index, self.cov_bsum, self._cov_us, self.operator_code,
                               self.cov_mom, self._scratch)
            particle_force_torque(self._order, self.offsets, self.counts, self.entry_ijk,
                                  self.entry_cov, self.entry_b, self.cov_mom, self.positions,
                                  nx, ny, nz, px, py, pz, self.force, self.torque)

    def momentum_exchange(self) -> np.ndarray:
        """``sum_i Omega_i^s c_i`` (3, n_cov) of the last step at the covered nodes
        ``cov_node[:n_cov]`` (lattice units; allocates).  The ``rows`` kernel keeps it
        only when constructed with ``record_momentum=True``."""
        if self.kernel_code == 0:
            if not self.record_momentum:
                raise RuntimeError("momentum_exchange needs IMBCoupling(..., "
                                   "record_momentum=True) with the 'rows' kernel")
            return self.node_mom.reshape(3, -1)[:, self.cov_node[:self.n_cov]]
        return self.cov_mom[:, :self.n_cov].copy()

    # -- results -----------------------------------------------------------------------
    def interior_momentum(self, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(P (n, 3), L (n, 3)): momentum and angular momentum about the centre of the
        fluid each particle covers in ``f`` (``sum B c f`` over its entries, lattice
        units; :mod:`lbm.imb_interior`; allocates)."""
        from lbm.imb_interior import _C, interior_momentum

        self.check_populations(f)
        n = self.ids.size
        momentum = np.zeros((n, 3))
        angular = np.zeros((n, 3))
        nz, ny, nx = self.shape
        px, py, pz = self.periodic
        interior_momentum(f.reshape(f.shape[0], -1), _C,
                          (self.offsets, self.counts, self.entry_node, self.entry_b,
                           self.entry_ijk), self.positions, (nx, ny, nz, px, py, pz),
                          momentum, angular)
        return momentum, angular

    def force_of(self, particle_id: int) -> tuple[np.ndarray, np.ndarray]:
        """(force (3,), torque (3,)) of the last step on the particle ``particle_id``."""
        if int(particle_id) not in self._id_row:
            raise ValueError(f"particle_id {particle_id!r} is not one of the particles")
        r = self._id_row[int(particle_id)]
        return self.force[r].copy(), self.torque[r].copy()

    def forces_si(self, dx_m: float, dt_s: float,
                  density_kg_m3: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ids (n,), force (n, 3) N, torque (n, 3) N m) of the last step, in SI."""
        for name, v in (("dx_m", dx_m), ("dt_s", dt_s), ("density_kg_m3", density_kg_m3)):
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"{name} must be finite and > 0; got {v!r}")
        return (self.ids.copy(), force_to_si(self.force, dx_m, dt_s, density_kg_m3),
                torque_to_si(self.torque, dx_m, dt_s, density_kg_m3))

    def solid_fraction_field(self) -> np.ndarray:
        """Dense (nz, ny, nx) sum of eps_d over particles (diagnostic, allocates)."""
        field = np.zeros(self.cov_index.size)
        for p in range(self.ids.size):
            s = self.offsets[p]
            e = s + self.counts[p]
            np.add.at(field, self.entry_node[s:e], self.entry_eps[s:e])
        return field.reshape(self.shape)

    def weight_field(self) -> np.ndarray:
        """Dense (nz, ny, nx) sum of B_d (clipped to 1) as used by Eq. 14 (allocates)."""
        field = np.zeros(self.cov_index.size)
        field[self.cov_node[:self.n_cov]] = self.cov_bsum[:self.n_cov]
        return field.reshape(self.shape)
