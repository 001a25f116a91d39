"""The IMB coupling (Eqs. 14-21) on one z slab of an :class:`lbm.parallel.MpiLattice`.

Every rank holds **every** particle (positions gathered by id) and maps each onto its own
planes only:

- The coupling runs on the extended slab ``(n_own + 2, ny, nx)`` of
  :class:`lbm.parallel.LatticeSlab`, with z treated as a wall axis: an own node pulls
  from the planes next to it, all inside the extended array, so the own nodes get the
  populations of the slab solver; what the kernel writes into the two ghost planes is
  discarded as in the slab solver.
- The particles' z is taken in the slab's frame, ``z - (k0 - 1)`` (on a periodic global
  z the image nearest the slab first), and each footprint keeps only its entries in the
  own planes (:func:`keep_planes`).  Eq. 14 is node-local and the solid fraction of a
  node depends only on the centre's offset from it, so every own node has the same
  entries, in the same particle order, as in one process: the same ``B`` sums and solid
  velocities, hence the same populations bit for bit.
- Each rank's Eqs. 20-21 sum over its own nodes only; :meth:`SlabIMB.forces_si`
  all-gathers the partial force and torque of every particle and adds them in rank
  order, so every rank holds the same totals.  They differ from one process by
  round-off (the sums are grouped by slab).

This is the simplest correct reduction: it moves ``2 x 3 x 8 n`` bytes per rank and
step for ``n`` particles, and every rank maps every particle near its planes.  A
reduction to the owners of LIGGGHTS' ghost atoms scales better (``docs/mpi-design.md``).
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit

from lbm.imb import (
    IMBCoupling,
    _min_image,
    build_covered,
    entry_coordinates,
    force_to_si,
    spatial_order,
    torque_to_si,
    update_footprints,
)

__all__ = ["SlabIMB", "continue_force_torque", "keep_planes"]


@njit(cache=True)
def keep_planes(which, offsets, counts, entry_node, entry_eps, nxy, k_lo, k_hi):
    """Drop the footprint entries outside the planes ``k_lo <= k < k_hi`` (in place).

    Parameters
    ----------
    which : (m,) int64, the particles re-mapped.
    offsets, counts, entry_node, entry_eps : the entry slots of :mod:`lbm.imb`;
        ``counts`` shrinks, the kept entries move to the front of each slot in order.
    nxy : int, nodes per plane (``nx * ny``).
    k_lo, k_hi : int, the planes kept.
    """
    for w in range(which.size):
        p = which[w]
        s = offsets[p]
        n = 0
        for e in range(s, s + counts[p]):
            k = entry_node[e] // nxy
            if k_lo <= k < k_hi:
                entry_node[s + n] = entry_node[e]
                entry_eps[s + n] = entry_eps[e]
                n += 1
        counts[p] = n


#: MPI tag of the chained force and torque sums.
FORCE_TAG = 31


@njit(cache=True, error_model="numpy")
def continue_force_torque(order, part_seg_start, part_ijk, seg_sum, positions, grid, acc):
    """:func:`lbm.imb.segment_force_torque` (Eqs. 20-21) continuing running sums.

    The same per-particle fold over the segments' sums, in the same order and with the
    same arithmetic, but starting from ``acc`` instead of zero, so that a particle's
    sums carried from the slabs below continue exactly as one process adds them
    (``tests/test_lbm_parallel.py`` checks that from zero it gives the same bits).

    Parameters
    ----------
    order, part_seg_start, part_ijk, seg_sum, positions : as
        :func:`lbm.imb.segment_force_torque`.
    grid : (nx, ny, nz, px, py, pz), the grid size and periodic axes.
    acc : (n, 6) float64, in/out: force then torque (lattice units) of each particle.
    """
    nx, ny, nz, px, py, pz = grid
    for w in range(order.size):
        p = order[w]
        x = positions[p, 0]
        y = positions[p, 1]
        z = positions[p, 2]
        fx = acc[p, 0]
        fy = acc[p, 1]
        fz = acc[p, 2]
        tx = acc[p, 3]
        ty = acc[p, 4]
        tz = acc[p, 5]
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
        acc[p, 0] = fx
        acc[p, 1] = fy
        acc[p, 2] = fz
        acc[p, 3] = tx
        acc[p, 4] = ty
        acc[p, 5] = tz


class SlabIMB(IMBCoupling):
    """:class:`lbm.imb.IMBCoupling` of one rank's slab (see the module docstring).

    Parameters
    ----------
    lattice : the rank's :class:`lbm.parallel.MpiLattice`.
    **kwargs : ``weighting``, ``operator``, ``solid_fraction``, ``subcells``,
        ``remap_tolerance`` of :class:`~lbm.imb.IMBCoupling` (the ``rows`` kernel).

    Positions passed to :meth:`set_particles` and :meth:`update_particles` are in the
    **global** lattice frame; :attr:`positions` holds them in the slab's frame.
    """

    def __init__(self, lattice: object, **kwargs: object) -> None:
        slab = lattice.slab
        self.comm = lattice.comm
        self.k0 = slab.k0
        self.n_own = slab.n_own
        self.nz_global = slab.global_shape[0]
        self.periodic_z = slab.periodic[2]
        solver = slab.solver
        px, py, _ = slab.periodic
        super().__init__(solver.shape, solver.tau, periodic=(px, py, False),
                         solid=solver.solid, dtype=solver.dtype, **kwargs)

    def _to_slab(self, positions: np.ndarray) -> np.ndarray:
        """Global lattice positions (n, 3) in the slab's frame (nearest z image first)."""
        out = np.array(positions, dtype=np.float64, copy=True)
        if out.ndim != 2 or out.shape[1:] != (3,):
            raise ValueError(f"positions must have shape (n, 3); got {out.shape}")
        z = out[:, 2]
        if self.periodic_z:
            centre = self.k0 + 0.5 * self.n_own
            nz = self.nz_global
            z -= nz * np.round((z - centre) / nz)
        out[:, 2] = z - (self.k0 - 1)
        return out

    def set_particles(self, positions, radii, velocities=None, omegas=None,
                      ids=None) -> None:
        """:meth:`lbm.imb.IMBCoupling.set_particles` with global lattice positions."""
        super().set_particles(self._to_slab(positions), radii, velocities, omegas, ids)

    def update_particles(self, positions, velocities, omegas) -> int:
        """:meth:`lbm.imb.IMBCoupling.update_particles` with global lattice positions."""
        return super().update_particles(self._to_slab(positions), velocities, omegas)

    def _remap(self, which: np.ndarray) -> None:
        """:meth:`lbm.imb.IMBCoupling._remap` with the footprints cut to the own planes."""
        nz, ny, nx = self.shape
        px, py, pz = self.periodic
        t0 = time.perf_counter()
        if which.size:
            update_footprints(self.positions, self.radii, which, self.offsets, self.counts,
                              self.entry_node, self.entry_eps, nx, ny, nz, px, py, pz,
                              self.method_code, self.subcells)
            keep_planes(which, self.offsets, self.counts, self.entry_node, self.entry_eps,
                        nx * ny, 1, self.n_own + 1)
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

    def reduced_forces(self) -> tuple[np.ndarray, np.ndarray]:
        """(force, torque), each (n, 3) lattice units, of every particle over all slabs
        (collective; every rank gets the same totals).

        The sums are chained through the ranks in slab order: rank ``r`` receives the
        running sums of ranks ``0 .. r-1``, continues them over its own segments
        (:func:`continue_force_torque`) and passes them on; the last rank broadcasts
        them.  A particle's segments lie in (k, j, i) order, so on a non-periodic global
        z this adds them in the order of one process: the same totals bit for bit.
        """
        comm = self.comm
        rank, size = comm.Get_rank(), comm.Get_size()
        acc = np.zeros((self.ids.size, 6))
        if rank > 0:
            comm.Recv(acc, source=rank - 1, tag=FORCE_TAG)
        nz, ny, nx = self.shape
        px, py, pz = self.periodic
        continue_force_torque(self._slot_order, self.part_seg_start, self.part_ijk,
                              self.seg_sum, self.positions, (nx, ny, nz, px, py, pz), acc)
        if rank < size - 1:
            comm.Send(acc, dest=rank + 1, tag=FORCE_TAG)
        comm.Bcast(acc, root=size - 1)
        return acc[:, :3].copy(), acc[:, 3:].copy()

    def forces_si(self, dx_m: float, dt_s: float,
                  density_kg_m3: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ids (n,), force (n, 3) N, torque (n, 3) N m) of the last step summed over all
        ranks (:meth:`reduced_forces`, collective)."""
        for name, v in (("dx_m", dx_m), ("dt_s", dt_s), ("density_kg_m3", density_kg_m3)):
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"{name} must be finite and > 0; got {v!r}")
        force, torque = self.reduced_forces()
        return (self.ids.copy(), force_to_si(force, dx_m, dt_s, density_kg_m3),
                torque_to_si(torque, dx_m, dt_s, density_kg_m3))
