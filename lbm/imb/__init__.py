"""Immersed moving boundary (IMB) coupling of particles to the D3Q15 lattice.

Leonardi et al. (2016), Sec. 2.3, Eqs. 14-21; Noble & Torczynski (1998); the
multi-particle modification of Owen, Leonardi & Feng (2011).

The populations follow :mod:`lbm` (``f[q, z, y, x]``, node ``(k, j, i)`` at
``(i + 1/2, j + 1/2, k + 1/2)`` in lattice units).  Everything in this package is in
lattice units (dx = dt = 1, reference density 1); :func:`lbm.imb.force.force_to_si`
and :func:`lbm.imb.force.torque_to_si` convert the results.  Particle vectors are
``(x, y, z)``, shape ``(n, 3)``.

Modules, in the order of a coupled step
---------------------------------------
:mod:`lbm.imb.footprint`
    the solid fraction eps_d of each sphere at the nodes it touches (Fig. 2), kept in
    per-particle entry slots;
:mod:`lbm.imb.tables`
    the covered-node list, the node -> entries table, the shared nodes, the x-row
    segments of the footprints and the weights B_d (Eqs. 15-16), rebuilt at a re-map;
:mod:`lbm.imb.velocity`
    the solid velocity u_s of Eq. 14 at the covered nodes, every step;
:mod:`lbm.imb.step`
    the step kernels: pull streaming and Eq. 14 with the solid operators of Eqs. 17-19;
:mod:`lbm.imb.force`
    force and torque on each particle (Eqs. 20-21);
:mod:`lbm.imb.reference`
    NumPy references of the kernels, for the tests;
:mod:`lbm.imb.coupler`
    :class:`IMBCoupling`, which owns the state and runs the above.

Every name of these modules that other code uses is importable from ``lbm.imb``.
"""

from lbm.imb.coupler import (
    DTYPES,
    KERNELS,
    REMAP_BATCH_FRACTION,
    SUGGESTED_REMAP_TOLERANCE,
    IMBCoupling,
)
from lbm.imb.footprint import (
    SOLID_FRACTION_METHODS,
    entry_coordinates,
    footprint_capacity,
    footprint_width,
    sphere_footprint,
    update_footprints,
)
from lbm.imb.force import force_to_si, particle_force_torque, segment_force_torque, torque_to_si
from lbm.imb.reference import (
    build_covered_reference,
    node_solid_state_reference,
    particle_force_torque_reference,
    pull_reference,
    sphere_footprint_reference,
    stream_collide_imb_reference,
)
from lbm.imb.step import (
    OPERATORS,
    STRACK_COOK_A,
    make_row_scratch,
    stream_collide_imb,
    stream_collide_imb_rows,
)
from lbm.imb.tables import (
    WEIGHTINGS,
    build_covered,
    build_row_segments,
    build_shared_table,
    node_weights,
    segment_weights,
    spatial_order,
)
from lbm.imb.velocity import node_solid_velocity

__all__ = [
    "DTYPES", "KERNELS", "OPERATORS", "REMAP_BATCH_FRACTION", "SOLID_FRACTION_METHODS",
    "STRACK_COOK_A", "SUGGESTED_REMAP_TOLERANCE", "WEIGHTINGS", "IMBCoupling",
    "build_covered", "build_covered_reference", "build_row_segments", "build_shared_table",
    "entry_coordinates", "footprint_capacity", "footprint_width", "force_to_si",
    "make_row_scratch", "node_solid_state_reference", "node_solid_velocity", "node_weights",
    "particle_force_torque", "particle_force_torque_reference", "pull_reference",
    "segment_force_torque", "segment_weights", "spatial_order", "sphere_footprint",
    "sphere_footprint_reference", "stream_collide_imb", "stream_collide_imb_reference",
    "stream_collide_imb_rows", "torque_to_si", "update_footprints",
]
