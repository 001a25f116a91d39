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
- Each rank's Eqs. 20-21 sum over its own nodes only; :meth:`SlabIMB.reduced_forces`
  chains the running sums of every particle through the ranks in slab order
  (:func:`lbm.imb.force.segment_force_torque` continues the sums it is given) and the
  last rank broadcasts them, so every rank holds the totals of one process bit for bit
  on a non-periodic global z.

This is the simplest correct reduction: it moves ``2 x 3 x 8 n`` bytes per rank and
step for ``n`` particles, and every rank maps every particle near its planes.  A
reduction to the owners of LIGGGHTS' ghost atoms scales better (``docs/mpi-design.md``).
The re-map itself is :meth:`lbm.imb.IMBCoupling._remap`; :meth:`SlabIMB._cut_footprints`
keeps the own planes of each fresh footprint before the tables are built.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from lbm.imb import IMBCoupling, force_to_si, segment_force_torque, torque_to_si

__all__ = ["SlabIMB", "keep_planes"]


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


#: MPI tag of the chained per-particle sums.
FORCE_TAG = 31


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

    def _cut_footprints(self, which: np.ndarray) -> None:
        """Keep the entries of the fresh footprints ``which`` in the own planes
        ``1 .. n_own`` of the extended slab (:func:`keep_planes`)."""
        _, ny, nx = self.shape
        keep_planes(which, self.offsets, self.counts, self.entry_node, self.entry_eps,
                    nx * ny, 1, self.n_own + 1)

    def _chained(self, add: object) -> np.ndarray:
        """Per-particle sums (2, n, 3) over all slabs (collective; every rank gets the
        same totals).

        Rank ``r`` receives the running sums of ranks ``0 .. r-1``, continues them over
        its own planes with ``add(acc)`` (a kernel that adds to what ``acc`` holds) and
        passes them on; the last rank broadcasts them.  A particle's entries and
        segments lie in (k, j, i) order, so on a non-periodic global z this adds them in
        the order of one process: the same totals bit for bit.
        """
        comm = self.comm
        rank, size = comm.Get_rank(), comm.Get_size()
        acc = np.zeros((2, self.ids.size, 3))
        if rank > 0:
            comm.Recv(acc, source=rank - 1, tag=FORCE_TAG)
        add(acc)
        if rank < size - 1:
            comm.Send(acc, dest=rank + 1, tag=FORCE_TAG)
        comm.Bcast(acc, root=size - 1)
        return acc

    def reduced_forces(self) -> tuple[np.ndarray, np.ndarray]:
        """(force, torque), each (n, 3) lattice units, of every particle over all slabs
        (collective; :meth:`_chained` over :func:`lbm.imb.force.segment_force_torque`).
        """
        def add(acc: np.ndarray) -> None:
            segment_force_torque(self._slot_order, (self.part_seg_start, self.part_ijk),
                                 self.seg_sum, self.positions, self._grid, (acc[0], acc[1]))

        acc = self._chained(add)
        return acc[0].copy(), acc[1].copy()

    def interior_momentum(self, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(P, L), each (n, 3) lattice units, of the fluid each particle covers over all
        slabs (collective; :meth:`_chained` over :func:`lbm.imb.interior.interior_momentum`
        on the own planes of ``f``, the extended slab's populations)."""
        from lbm.imb.interior import _C, interior_momentum

        self.check_populations(f)
        entries = (self.offsets, self.counts, self.entry_node, self.entry_b, self.entry_ijk)

        def add(acc: np.ndarray) -> None:
            interior_momentum(f.reshape(f.shape[0], -1), _C, entries, self.positions,
                              self._grid, acc[0], acc[1])

        acc = self._chained(add)
        return acc[0].copy(), acc[1].copy()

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
