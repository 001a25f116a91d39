"""One coupled run over MPI ranks: the pieces that are not the lattice's or LIGGGHTS'.

LIGGGHTS runs over an ``mpi4py`` communicator itself (``coupling.liggghts.Liggghts(comm=
...)``, its own domain decomposition into z sub-domains with ``processors 1 1 N``); the
lattice is split into z slabs at the same planes (:mod:`lbm.parallel`).  This module
converts between the two: :func:`z_planes` repeats LIGGGHTS' arithmetic for the
sub-domain planes, :func:`lattice_planes` turns SI planes into lattice units.

:func:`import_mpi` (from :mod:`coupling.liggghts.library`) must give ``mpi4py.MPI``
before anything else imports it, so that mpi4py binds to LIGGGHTS' Open MPI; see
``docs/mpi-design.md``.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from coupling.liggghts.library import import_mpi
from lbm.arguments import integer, real

__all__ = ["import_mpi", "lattice_planes", "z_planes"]


def z_planes(zlo_m: float, zhi_m: float, n: int) -> np.ndarray:
    """The ``n + 1`` z planes of LIGGGHTS' uniform ``processors 1 1 n`` grid, m.

    ``sublo = boxlo + (boxhi - boxlo) * (r * 1.0 / n)`` for rank ``r`` (LIGGGHTS
    ``Comm::set_proc_grid``, ``Domain::set_local_box``) and the box top last: the same
    floating-point arithmetic, so the planes equal the instance's ``subzlo``/``subzhi``.
    """
    lo = real("zlo_m", zlo_m)
    hi = real("zhi_m", zhi_m, gt=lo)
    n = integer("n", n, ge=1)
    prd = hi - lo
    return np.array([lo + prd * (r * 1.0 / n) for r in range(n)] + [hi])


def lattice_planes(z_planes_m: Iterable[float], origin_z_m: float, dx_m: float) -> np.ndarray:
    """SI z planes in lattice units from the lattice's low face (see lbm.parallel.slab_bounds).

    Parameters
    ----------
    z_planes_m : the planes, m (e.g. :func:`z_planes` or :attr:`MpiLiggghts.z_planes`).
    origin_z_m : z of the lattice's low face, m (node ``k`` is centred at
        ``origin_z_m + (k + 1/2) dx_m``, :mod:`lbm`).
    dx_m : lattice spacing, m.
    """
    origin = real("origin_z_m", origin_z_m)
    dx = real("dx_m", dx_m, gt=0.0)
    return (np.asarray(list(z_planes_m), dtype=np.float64) - origin) / dx
