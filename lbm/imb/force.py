"""Hydrodynamic force and torque on the particles (Leonardi et al. 2016, Eqs. 20-21).

Sign convention: the solid term of Eq. 14 adds ``B_n sum_i Omega_i^s c_i`` of momentum to
the fluid at node ``n``; the particle ``d`` receives the opposite share of its own weight,
``F_d = - sum_n B_{d,n} sum_i Omega_{i,n}^s c_i`` (Eq. 20 with the per-particle weight of
the modified IMB, so that the particle forces add up to minus the fluid's momentum
change).  The torque is ``T_d = sum_n (x_n - x_d) x F_{d,n}`` (Eq. 21), ``x_n - x_d``
taken as the minimum image on periodic axes.  Lattice units (momentum per time step);
:func:`force_to_si` and :func:`torque_to_si` convert.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from lbm.imb.velocity import _min_image


@njit(cache=True, inline="always")
def _store(force, torque, p, f, t):
    """``force[p] = f``, ``torque[p] = t``."""
    force[p, 0], force[p, 1], force[p, 2] = f
    torque[p, 0], torque[p, 1], torque[p, 2] = t


@njit(cache=True, parallel=True, error_model="numpy")
def segment_force_torque(order, by_particle, seg_sum, positions, grid, out):
    """Force (Eq. 20) and torque (Eq. 21) of every particle from its segments' sums,
    added to ``out``.

    ``seg_sum[s] = (sum B m_x, sum B m_y, sum B m_z, sum t B m_y, sum t B m_z)`` over the
    nodes ``t = 0 .. len - 1`` of segment ``s`` (``m`` the momentum exchange ``sum_i
    Omega_i^s c_i``, :func:`lbm.imb.step.stream_collide_imb_rows`).  Along a segment the
    lever arm is ``r = (rx0 + t, ry, rz)`` (the minimum image taken once, at its first node), so
    ``F_d = - sum B m`` and ``T_d = - sum r x (B m)`` need only these five sums: the same
    quantities as :func:`particle_force_torque`, summed in another order.  Each particle
    adds its segments in a fixed order: the result does not depend on the thread count.
    The row kernel writes the sums in particle order (``seg_slot``), so that this loop
    streams them: read in row order through an index instead, it took 4.8 ms at 128^3
    with 35 % coverage (256 k segments), a fifth of a plain LBM step.

    Each particle's six sums start from its rows of ``out`` and continue over its
    segments: ``out`` set to zero gives the totals (``0.0 - s`` is ``-s`` bit for bit),
    and sums carried in from the slabs below continue as one process adds them
    (:meth:`lbm.parallel_imb.SlabIMB.reduced_forces`).

    Parameters
    ----------
    order : (n,) int64, the particle order of the segments.
    by_particle : ``(part_seg_start, part_ijk)``, the segments of each particle in that
        order (:func:`lbm.imb.tables.build_row_segments`).
    seg_sum : (capacity, 5) float64, the segment sums of the last step, particle order.
    positions : (n, 3) float64, centres (lattice units).
    grid : (nx, ny, nz, px, py, pz), grid size and periodic axes.
    out : ``(force, torque)``, (n, 3) float64 each, in/out: the sums continued
        (momentum per time step, lattice units).
    """
    part_seg_start, part_ijk = by_particle
    nx, ny, nz, px, py, pz = grid
    force, torque = out  # before the prange: numba drops writes through a tuple unpacked in it
    for w in prange(order.size):
        p = order[w]
        x = positions[p, 0]
        y = positions[p, 1]
        z = positions[p, 2]
        fx, fy, fz = force[p, 0], force[p, 1], force[p, 2]
        tx, ty, tz = torque[p, 0], torque[p, 1], torque[p, 2]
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
        _store(force, torque, p, (fx, fy, fz), (tx, ty, tz))


@njit(cache=True, parallel=True, fastmath={"reassoc", "contract"}, error_model="numpy")
def particle_force_torque(order, entries, cov_mom, positions, grid, out):
    """Hydrodynamic force (Eq. 20) and torque (Eq. 21) on every particle, lattice units.

    ``F_d = - sum_n B_{d,n} m_n`` and ``T_d = sum_n r_{d,n} x (- B_{d,n} m_n)`` with
    ``m_n = sum_i Omega_i^s c_i`` from :func:`lbm.imb.step.stream_collide_imb` and ``r``
    the minimum image of ``x_n - x_d``.  The forces of the ``fused`` kernel; the ``rows``
    kernel sums by row segments instead (:func:`segment_force_torque`), which avoids this
    gather of ``m`` from main memory.

    Compiled with ``reassoc`` so that LLVM vectorises the six sums over a particle's
    entries (partial sums per vector lane, added at the end): the sums then differ from
    the sequential order by round-off only.  Measured at 128^3 with 35 % coverage (1.3 M
    entries, 512-bit vectors, each call right after a stream-collide step, same-process
    A/B, two runs): 22.6 -> 13.4 and 20.5 -> 12.1 ms.

    Parameters
    ----------
    order : (n,) int64, a permutation of the particles, the order they are visited in
        (:func:`lbm.imb.tables.spatial_order`: neighbours in space one after the other,
        so the gathers of ``cov_mom`` walk the grid nearly in memory order; measured 0.7x
        the time of the index order at 128^3, 35 %).  The result does not depend on it.
    entries : ``(offsets, counts, entry_ijk, entry_cov, entry_b)``: the entry slots
        (:mod:`lbm.imb.footprint`), each entry's node coordinates
        (:func:`lbm.imb.footprint.entry_coordinates`), covered index and B_d.
    cov_mom : (3, n_cov) float64, indexed by ``entry_cov``.
    positions : (n, 3) float64, lattice units.
    grid : (nx, ny, nz, px, py, pz), grid size and periodic axes.
    out : ``(force, torque)``, (n, 3) float64 each, output (momentum per time step,
        lattice units).
    """
    offsets, counts, entry_ijk, entry_cov, entry_b = entries
    nx, ny, nz, px, py, pz = grid
    force, torque = out
    for w in prange(counts.size):
        p = order[w]
        fx = fy = fz = tx = ty = tz = 0.0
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
        _store(force, torque, p, (fx, fy, fz), (tx, ty, tz))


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
