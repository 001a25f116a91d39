"""Momentum of the fluid inside each particle of an IMB coupling (lattice units).

At covered nodes the solid term of Eq. 14 drives the fluid towards the particle
velocity, and the hydrodynamic force of Eq. 20 charges the particle for it: the IMB force
includes the rate of change of the momentum of the fluid the particle carries.  A rigid
particle carries no fluid, so a driver gives that change back to the particle
(:class:`coupling.driver.CoupledSimulation`, ``lattice.inner_fluid = "measured"``); this
module measures it.

For particle ``d`` with footprint entries ``e`` (node ``n_e``, weight ``B_{d,n}`` of
Eq. 15/16 after the multi-particle normalisation, so the shares of a node shared by
several particles add up to its ``sum B``)::

    P_d = sum_e B_{d,n} sum_q c_q f_q(n)                 (momentum, lattice units)
    L_d = sum_e B_{d,n} (x_n - x_d) x sum_q c_q f_q(n)    (angular momentum about x_d)

with ``x_n - x_d`` the minimum image on periodic axes, exactly the lever arm of the
torque of Eq. 21 (:func:`lbm.imb.force.particle_force_torque`).  The entry arrays are those of
:class:`lbm.imb.IMBCoupling` (``offsets``, ``counts``, ``entry_node``, ``entry_b``,
``entry_ijk``; see :mod:`lbm.imb.coupler`); :meth:`lbm.imb.IMBCoupling.interior_momentum` calls
the kernel with them.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from lbm.imb.velocity import _min_image
from lbm.lattice import C

__all__ = ["interior_momentum"]

#: Lattice velocities as float64, shape (15, 3).
_C = np.ascontiguousarray(C, dtype=np.float64)


@njit(cache=True, parallel=True)
def interior_momentum(f_flat, c, entries, positions, grid, momentum, angular):
    """Momentum ``P_d`` and angular momentum ``L_d`` of the fluid each particle covers.

    Parameters
    ----------
    f_flat : (15, nz * ny * nx) float32 or float64, the populations ``f[q, z, y, x]``
        with the grid flattened (a view of the solver's array).
    c : (15, 3) float64, the lattice velocities (:data:`lbm.lattice.C`).
    entries : tuple ``(offsets, counts, entry_node, entry_b, entry_ijk)``, the footprint
        entries of :class:`lbm.imb.IMBCoupling` (module docstring).
    positions : (n, 3) float64, particle centres (lattice units).
    grid : tuple ``(nx, ny, nz, px, py, pz)``, node counts and periodic axes.
    momentum, angular : (n, 3) float64, in/out: ``P_d`` and ``L_d`` added to what they
        hold (lattice units: momentum and angular momentum with rho = dx = dt = 1).  Set
        to zero they give the sums (``0.0 + x`` is ``x`` bit for bit); sums carried in
        from the slabs below continue as one process adds them
        (:meth:`lbm.parallel_imb.SlabIMB.interior_momentum`).
    """
    offsets, counts, entry_node, entry_b, entry_ijk = entries
    nx, ny, nz, px, py, pz = grid
    nq = c.shape[0]
    # The loop has the shape of lbm.imb.force's force-and-torque sum (lever arm by
    # minimum image, r x j per entry) and of coupling.em's per-particle loads, on purpose:
    # each kernel keeps its sums in scalars over one pass of its own entries.
    for p in prange(counts.size):
        mx = momentum[p, 0]
        my = momentum[p, 1]
        mz = momentum[p, 2]
        lx = angular[p, 0]
        ly = angular[p, 1]
        lz = angular[p, 2]
        s = offsets[p]
        for e in range(s, s + counts[p]):
            node = entry_node[e]
            jx = 0.0
            jy = 0.0
            jz = 0.0
            for q in range(nq):
                fq = np.float64(f_flat[q, node])
                jx += c[q, 0] * fq
                jy += c[q, 1] * fq
                jz += c[q, 2] * fq
            b = entry_b[e]
            jx *= b
            jy *= b
            jz *= b
            rx = _min_image(entry_ijk[0, e] + 0.5 - positions[p, 0], nx, px)
            ry = _min_image(entry_ijk[1, e] + 0.5 - positions[p, 1], ny, py)
            rz = _min_image(entry_ijk[2, e] + 0.5 - positions[p, 2], nz, pz)
            mx += jx
            my += jy
            mz += jz
            lx += ry * jz - rz * jy
            ly += rz * jx - rx * jz
            lz += rx * jy - ry * jx
        momentum[p, 0] = mx
        momentum[p, 1] = my
        momentum[p, 2] = mz
        angular[p, 0] = lx
        angular[p, 1] = ly
        angular[p, 2] = lz
