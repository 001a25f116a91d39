"""The solid velocity u_s of Eq. 14 at the covered nodes (Leonardi et al. 2016, Sec. 2.3).

``u_s = v_d + omega_d x r`` at a node only particle ``d`` covers, the B-weighted mean
over the particles at a node several cover (modified IMB, Owen et al. 2011); ``r`` is
the minimum image of the node centre minus the particle centre.  Lattice units.

The kernels take the particles' state as one tuple ``particles = (positions, velocities,
omegas)``, each (n, 3) float64, and the grid as ``grid = (nx, ny, nz, px, py, pz)``.
"""

from __future__ import annotations

from numba import njit, prange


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
def _node_velocity(centre, p, particles, grid):
    """Solid velocity ``v_p + omega_p x r`` of particle ``p`` at the node centre
    ``centre = (cx, cy, cz)`` (Eq. 14's u_s; ``r`` the minimum image of centre minus
    particle)."""
    cx, cy, cz = centre
    positions, velocities, omegas = particles
    nx, ny, nz, px, py, pz = grid
    rx = _min_image(cx - positions[p, 0], nx, px)
    ry = _min_image(cy - positions[p, 1], ny, py)
    rz = _min_image(cz - positions[p, 2], nz, pz)
    ux = velocities[p, 0] + omegas[p, 1] * rz - omegas[p, 2] * ry
    uy = velocities[p, 1] + omegas[p, 2] * rx - omegas[p, 0] * rz
    uz = velocities[p, 2] + omegas[p, 0] * ry - omegas[p, 1] * rx
    return ux, uy, uz


@njit(cache=True, inline="always")
def _shared_node_velocity(w, shared, particles, grid):
    """``(sum_d B_d, sum_d B_d u_d / sum_d B_d)`` over the entries of shared node ``w`` of
    ``shared = (sh_start, sh_owner, sh_b, sh_ijk, sh_node)``
    (:func:`lbm.imb.tables.build_shared_table`), ``u_d = v_d + omega_d x r_d`` at the
    node."""
    sh_start, sh_owner, sh_b, sh_ijk = shared[0], shared[1], shared[2], shared[3]
    centre = (sh_ijk[0, w] + 0.5, sh_ijk[1, w] + 0.5, sh_ijk[2, w] + 0.5)
    bs = 0.0
    sx = 0.0
    sy = 0.0
    sz = 0.0
    for t in range(sh_start[w], sh_start[w + 1]):
        b = sh_b[t]
        ux, uy, uz = _node_velocity(centre, sh_owner[t], particles, grid)
        bs += b
        sx += b * ux
        sy += b * uy
        sz += b * uz
    if bs > 0.0:
        sx /= bs
        sy /= bs
        sz /= bs
    return bs, sx, sy, sz


@njit(cache=True, parallel=True)
def node_solid_velocity(segments, particles, periodic, n_shared, shared, node_us):
    """Solid velocity u_s of Eq. 14 at every covered node, from the particles' state.

    ``u_s = v_d + omega_d x r`` at a node only particle ``d`` covers, and the B-weighted
    mean ``sum_d B_d u_d / sum_d B_d`` at a shared one (modified IMB); ``r`` is the
    minimum image of the node centre minus the particle centre.  Called every coupled
    step (the centres and velocities change even when no footprint does), after
    :func:`lbm.imb.tables.node_weights` when one did.

    By row segments (:func:`lbm.imb.tables.build_row_segments`), rows in memory order
    (prange over z): along a segment ``r = (rx0 + t, ry, rz)``, so ``u_s`` is a constant
    in x and linear in y and z, computed once per segment and stored in a contiguous run.
    The shared nodes (written by each of their segments in turn) are then set from the
    contiguous copy of their entries' particles and weights
    (:func:`lbm.imb.tables.build_shared_table`; at a shared node the weight may be the
    clipped ``B_d / sum``: the weighted mean does not depend on a common factor): gathered
    from the entry slots, the 3249 shared nodes of fracture_35 took 0.13-0.17 ms of the
    pass.  The segments take 0.39 ms on the fracture_35 lattice (243 k nodes in covered
    rows, 116 k covered, 20 k segments) and 3.85 ms at 128^3 with 35 % coverage, against
    0.62 and 5.09 ms for a branch-free loop over every node of the covered rows that reads
    each node's particle from a per-node map (same-process A/B, medians of 41 and 21).

    Parameters
    ----------
    segments : ``(row_seg_start, seg_i0, seg_len, seg_owner)``, the footprints' row
        segments (:func:`lbm.imb.tables.build_row_segments`).
    particles : ``(positions, velocities, omegas)``, (n, 3) float64, lattice units.
    periodic : (px, py, pz) bools, periodic axes.
    n_shared : the number of shared covered nodes (:func:`lbm.imb.tables.build_covered`).
    shared : ``(sh_start, sh_owner, sh_b, sh_ijk, sh_node)``, their entries
        (:func:`lbm.imb.tables.build_shared_table`).
    node_us : (3, nz, ny, nx) float64, output at the covered nodes; the others are not
        touched (:func:`lbm.imb.tables.build_covered` zeroes the nodes a re-map uncovers).
    """
    _, nz, ny, nx = node_us.shape
    row_seg_start, seg_i0, seg_len, seg_owner = segments
    positions, velocities, omegas = particles
    px, py, pz = periodic
    grid = (nx, ny, nz, px, py, pz)
    sh_node = shared[4]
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
        _, sx, sy, sz = _shared_node_velocity(w, shared, particles, grid)
        node = sh_node[w]
        flat[0, node] = sx
        flat[1, node] = sy
        flat[2, node] = sz
