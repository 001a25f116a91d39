"""D3Q15 lattice Boltzmann fluid solver (Leonardi et al. 2016, Eqs. 1-9, 14-21).

Array layout (stated once, used everywhere)
-------------------------------------------
* Populations ``f[q, z, y, x]``: structure of arrays, ``x`` innermost (C order),
  shape ``(15, nz, ny, nx)``.  ``q`` indexes :data:`lbm.lattice.C`.
* Scalar fields ``rho[z, y, x]``; vector fields ``u[d, z, y, x]`` with ``d = 0, 1, 2``
  the x, y, z components.
* Node ``(k, j, i)`` (``[z, y, x]``) sits at the SI position
  ``origin + ((i + 1/2) dx, (j + 1/2) dx, (k + 1/2) dx)``: a domain ``[0, n dx)`` has
  its cell-centred nodes half a spacing from each edge, so half-way bounce-back walls
  lie exactly on the domain faces.
* Particle and SI vectors are ``(x, y, z)`` ordered, shape ``(n, 3)``.

Inside ``lbm`` all quantities are in lattice units (dx = dt = 1) unless a name
carries an SI unit suffix; :mod:`lbm.units` is the one place that converts.
"""

from lbm import simd as _simd
from lbm import threadlayer as _threadlayer

# before any kernel module defines an @njit function (see lbm.simd)
_simd.configure()
# before any parallel kernel runs (see lbm.threadlayer)
_threadlayer.configure()
