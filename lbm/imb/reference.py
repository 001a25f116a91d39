"""NumPy references of the IMB kernels (Leonardi et al. 2016, Eqs. 14-21), for the tests.

Dense (nz, ny, nx) fields, float64, slow and allocating; written without the kernels'
tables and loop orders.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lbm.equilibrium import equilibrium
from lbm.imb.step import OPERATORS, STRACK_COOK_A
from lbm.imb.tables import WEIGHTINGS
from lbm.lattice import OPPOSITE, C, W
from lbm.reference import stream_pull_reference

_HALF_DIAGONAL = 0.5 * np.sqrt(3.0)


def sphere_footprint_reference(center, radius, shape, periodic, method, n_sub):
    """NumPy reference of :func:`lbm.imb.footprint.sphere_footprint`: a dense (nz, ny, nx)
    eps field."""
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


def build_covered_reference(offsets, counts, entry_node):
    """NumPy reference of :func:`lbm.imb.tables.build_covered`: (sorted unique covered
    nodes, and for each of them the sorted array of its entry indices)."""
    entries = np.concatenate([np.arange(offsets[p], offsets[p] + counts[p])
                              for p in range(counts.size)] + [np.zeros(0, np.int64)])
    nodes = entry_node[entries]
    unique = np.unique(nodes)
    return unique, [np.sort(entries[nodes == u]) for u in unique]


def pull_reference(f_src: np.ndarray, periodic: Sequence[bool],
                   solid: np.ndarray | None = None) -> np.ndarray:
    """Pull streaming with periodic axes or resting half-way walls,
    :func:`lbm.reference.stream_pull_reference` with an optional ``solid``.

    ``solid`` (nz, ny, nx), optional: a population pulled from a nonzero (solid) node is
    replaced by the node's own opposite one (half-way bounce-back), as for a wall face.
    """
    if solid is None:
        solid = np.zeros(f_src.shape[1:], dtype=np.uint8)
    return stream_pull_reference(f_src, solid, periodic)


def stream_collide_imb_reference(f_src, tau, accel, periodic, bsum, us, operator,
                                 solid=None):
    """NumPy reference of :func:`lbm.imb.step.stream_collide_imb` and
    :func:`lbm.imb.step.stream_collide_imb_rows`.

    Dense fields, float64 arithmetic whatever the dtype of ``f_src``.

    Parameters
    ----------
    bsum : (nz, ny, nx), sum of B_d (0 at uncovered nodes).
    us : (3, nz, ny, nx), solid velocity.
    operator : str, one of :data:`lbm.imb.step.OPERATORS`.
    solid : (nz, ny, nx) or None, the voxel wall mask: bounce-back from its nodes, which
        get the rest state ``w_q`` and ``mom = 0``.

    Returns
    -------
    (f_dst (15, nz, ny, nx), mom (3, nz, ny, nx) = sum_i Omega_i^s c_i).
    """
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


def node_solid_state_reference(footprints, positions, velocities, omegas, shape, periodic,
                               tau, weighting):
    """NumPy reference of :func:`lbm.imb.tables.node_weights` +
    :func:`lbm.imb.velocity.node_solid_velocity`, dense fields.

    Parameters
    ----------
    footprints : list of (nz, ny, nx) eps fields, one per particle.
    weighting : str, one of :data:`lbm.imb.tables.WEIGHTINGS`.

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
    """NumPy reference of :func:`lbm.imb.force.particle_force_torque` with dense fields.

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
