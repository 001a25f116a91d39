"""The covered-node and segment tables of the footprints, and the weights B_d.

Rebuilt at every re-map from the entry slots of :mod:`lbm.imb.footprint`
(Leonardi et al. 2016, Sec. 2.3; the weights of Eq. 15 or Noble & Torczynski's Eq. 16,
normalised where particles overlap as in the modified IMB of Owen, Leonardi & Feng 2011).
All flat arrays, so that the per-step work scales with the covered nodes:

* the covered-node list ``cov_node[:n_cov]`` (unique flat node indices) with the grid map
  ``cov_index`` (the node's covered index, or -1), the node -> entries table
  ``cov_start`` / ``cov_entry`` and each entry's ``entry_cov`` (:func:`build_covered`);
  ``cov_shared[:n_shared]``, the covered indices of the nodes several particles share,
  whose entries' particles and weights :func:`build_shared_table` also copies
  contiguously (``sh_start``, ``sh_owner``, ``sh_b``, ``sh_ijk``, ``sh_node``);
* the weights: per entry ``entry_b`` (B_d), per covered node ``cov_bsum`` (sum of B_d,
  clipped to 1) and the same on the grid, ``node_b[z, y, x]`` (0 where uncovered), with
  the row flags ``row_cov[z, y]`` (1 where an x row holds a covered node)
  (:func:`node_weights`);
* the footprints cut into x-row *segments* (:func:`build_row_segments`): by row
  ``row_seg_start[nz * ny + 1]`` with ``seg_i0``, ``seg_len``, ``seg_owner``, ``seg_e0``
  (first entry), ``seg_b0`` / ``seg_b`` (their B_d copied in row order,
  :func:`segment_weights`) and ``seg_slot`` (the segment's place in particle order); in
  particle order ``part_seg_start`` with ``part_ijk[3, :]``.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

#: Weightings B_d(eps_d): Eq. 15 and Noble & Torczynski's Eq. 16.
WEIGHTINGS: tuple[str, ...] = ("epsilon", "noble_torczynski")


@njit(cache=True)
def build_covered(slots, entry_cov, table, n_cov_old, fields, nx):
    """Rebuild the covered-node list and its node -> entries table (serial, O(entries)).

    Parameters
    ----------
    slots : ``(offsets, counts, entry_node)``, the entry slots (:mod:`lbm.imb.footprint`).
    entry_cov : (offsets[-1],) int64, output: covered index of each entry.
    table : the covered-node table ``(cov_index, cov_node, cov_start, cov_entry,
        cov_cursor, cov_shared)``, output:

        * ``cov_index`` (nz * ny * nx,) int32, the flat grid map; the ``n_cov_old`` nodes
          of the previous list are reset to -1 first, then the new ones set;
        * ``cov_node`` (capacity,) int64, the unique covered nodes;
        * ``cov_start`` (capacity + 1,) int64: the entries of covered node ``c`` are
          ``cov_entry[cov_start[c] : cov_start[c + 1]]``, ``cov_entry`` (offsets[-1],)
          int64;
        * ``cov_cursor`` (capacity,) int64, work space;
        * ``cov_shared`` (capacity,) int64, the covered indices of the shared nodes.
    n_cov_old : int, length of the previous list.
    fields : the grid fields ``(node_b, row_cov, node_us)``: (nz * ny * nx,) float64, the
        dense sum of B, reset to 0 at the old nodes; (nz * ny,) uint8, output, 1 where an
        x row holds a covered node; (3, nz * ny * nx) float64, the solid velocity, reset
        to 0 at the old nodes (:func:`lbm.imb.velocity.node_solid_velocity` writes the
        covered ones only).
    nx : int, row length.

    Returns
    -------
    (int, int), numbers of covered and of shared nodes.
    """
    offsets, counts, entry_node = slots
    cov_index, cov_node, cov_start, cov_entry, cov_cursor, cov_shared = table
    node_b, row_cov, node_us = fields
    for c in range(n_cov_old):
        node = cov_node[c]
        cov_index[node] = -1
        node_b[node] = 0.0
        row_cov[node // nx] = 0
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
                n += 1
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
def build_row_segments(order, slots, entry_ijk, ny, by_row, by_particle):
    """The footprints cut into x-row segments, listed by row and by particle (serial,
    O(entries)).

    A *segment* is a run of one particle's entries along an x row at consecutive nodes
    ``i0 .. i0 + len - 1`` (a sphere meets a row in one run; a run that wraps round a
    periodic x face is two segments).  The row kernel
    :func:`lbm.imb.step.stream_collide_imb_rows` sums the momentum exchange of each
    segment right after it has collided the row (the row still in cache);
    :func:`lbm.imb.force.segment_force_torque` adds the segments up per particle;
    :func:`lbm.imb.velocity.node_solid_velocity` fills the solid velocity segment by
    segment.

    Parameters
    ----------
    order : (n,) int64, the particle order: that of the entry slots
        (:meth:`IMBCoupling.set_particles` lays them out in space), so that the entries
        are read in memory order and the particle order of the segments follows space
        too (a row's segments are then written near each other by the row kernel).
    slots : ``(offsets, counts)`` of the entry slots (:mod:`lbm.imb.footprint`); entries
        are in (k, j, i) order (:func:`lbm.imb.footprint.sphere_footprint`).
    entry_ijk : (3, offsets[-1]) int32, node coordinates
        (:func:`lbm.imb.footprint.entry_coordinates`).
    ny : int, grid size along y (row ``r = k * ny + j``).
    by_row : the segments by row ``(row_seg_start, seg_i0, seg_len, seg_owner, seg_e0,
        seg_b0, seg_slot)``, output:

        * ``row_seg_start`` (nz * ny + 1,) int64: the segments of row ``r`` are
          ``row_seg_start[r] : row_seg_start[r + 1]`` (segment indices are in row order);
        * ``seg_i0``, ``seg_len`` (capacity,) int32: first node along x, number of nodes;
        * ``seg_owner`` (capacity,) int64: the particle;
        * ``seg_e0`` (capacity,) int64: entry index of the segment's first node (its
          ``len`` entries follow it in the particle's slot);
        * ``seg_b0`` (capacity,) int64: where the segment's weights start in the
          row-ordered copy of ``entry_b`` (:func:`segment_weights`);
        * ``seg_slot`` (capacity,) int64: the segment's place in particle order, where
          the row kernel writes its sums.
    by_particle : ``(part_seg_start, part_ijk)``, output: (n + 1,) int64, the segments of
        particle ``order[w]`` hold the places ``part_seg_start[w] : part_seg_start[w +
        1]`` of the particle order; (3, capacity) int32, ``(i0, j, k)`` of each segment,
        in particle order.

    Returns
    -------
    int, the number of segments; when it exceeds ``capacity`` nothing but
    ``row_seg_start`` was written: call again with larger arrays.
    """
    offsets, counts = slots
    row_seg_start, seg_i0, seg_len, seg_owner, seg_e0, seg_b0, seg_slot = by_row
    part_seg_start, part_ijk = by_particle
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


@njit(cache=True)
def build_shared_table(cov_shared, n_shared, cov_start, cov_entry, entries, shared):
    """Copy what the solid velocity of the shared nodes needs into contiguous arrays, after
    :func:`node_weights` (serial, O(entries of shared nodes)).

    Shared node ``w`` (``cov_shared[w]``) has the entries ``sh_start[w] : sh_start[w + 1]``
    with their particle ``sh_owner`` and weight ``sh_b`` (the ``entry_b`` of
    :func:`node_weights`), and the node's ``sh_ijk[:, w]`` and flat ``sh_node[w]``: the
    per-step pass then streams these instead of gathering them from the entry slots (a
    cache miss per entry array and entry).

    Parameters
    ----------
    cov_shared, n_shared, cov_start, cov_entry : the shared nodes and the node -> entries
        table (:func:`build_covered`).
    entries : ``(entry_owner, entry_b, entry_ijk, entry_node)``: per entry its particle,
        its B_d (:func:`node_weights`), its node's ``(i, j, k)`` and flat index.
    shared : ``(sh_start, sh_owner, sh_b, sh_ijk, sh_node)``, output, sized for
        ``n_shared`` nodes and their entries.
    """
    entry_owner, entry_b, entry_ijk, entry_node = entries
    sh_start, sh_owner, sh_b, sh_ijk, sh_node = shared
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
def _weight(eps, tm, weighting):
    """B_d of a node with solid fraction ``eps``: Eq. 15 (``weighting == 0``) or Eq. 16
    (``tm = tau - 1/2``)."""
    if weighting == 0:
        return eps
    return eps * tm / ((1.0 - eps) + tm)


@njit(cache=True, parallel=True)
def node_weights(order, slots, entry_cov, entry_eps, table, tau, weighting, n_shared, out):
    """Per-node sum of B_d (modified IMB, Owen et al. 2011), after a re-map.

    ``B_d`` is Eq. 15 (``weighting == 0``) or Eq. 16 (``weighting == 1``) of the entry's
    eps_d.  Where overlapping particles give ``sum_d B_d > 1`` every B_d at that node is
    divided by the sum, so the node is at most fully solid.  The solid velocity is
    :func:`lbm.imb.velocity.node_solid_velocity`'s.

    Two parallel passes, neither with write races: (1) over particles, the entries that
    are the only one at their node (almost all of them: footprints overlap only where
    particles nearly touch) write their node directly, ``B = B_d`` (<= 1); (2) over the
    shared nodes, their entries through the ``cov_start`` / ``cov_entry`` table (each
    node owns its entries).

    Parameters
    ----------
    order : (n,) int64, the order pass (1) visits the particles in (as in
        :func:`lbm.imb.force.particle_force_torque`; the result does not depend on it).
    slots : ``(offsets, counts, entry_node)``, the entry slots (:mod:`lbm.imb.footprint`).
    entry_cov : (offsets[-1],) int64, covered index of each entry (:func:`build_covered`).
    entry_eps : (offsets[-1],) float64, eps_d of each entry.
    table : ``(cov_start, cov_entry, cov_shared)``: the node -> entries table and the
        shared covered nodes (:func:`build_covered`).
    tau : float, BGK relaxation time (Eq. 16).
    weighting : int, index in :data:`WEIGHTINGS`.
    n_shared : int, the number of shared covered nodes.
    out : ``(cov_bsum, entry_b, node_b)``, output: (>= n_cov,) float64, the sum of B_d
        clipped to 1; (offsets[-1],) float64, the B_d actually used; (nz * ny * nx,)
        float64, ``cov_bsum`` on the grid (0 elsewhere is kept by :func:`build_covered`).
    """
    offsets, counts, entry_node = slots
    cov_start, cov_entry, cov_shared = table
    cov_bsum, entry_b, node_b = out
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
