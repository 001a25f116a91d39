"""D3Q15 equilibrium distribution (Leonardi et al. 2016, Eqs. 4-6), lattice units.

``f_q^eq = w_q rho [1 + 3 c_q.u + 9/2 (c_q.u)^2 - 3/2 u.u]`` with c = dx/dt = 1.
"""

from __future__ import annotations

import numpy as np

from lbm.lattice import C, W


def equilibrium(rho: np.ndarray, u: np.ndarray) -> np.ndarray:
    """NumPy reference of the equilibrium for whole fields.

    Parameters
    ----------
    rho : array (nz, ny, nx), density.
    u : array (3, nz, ny, nx), velocity (x, y, z components).

    Returns
    -------
    array (15, nz, ny, nx), ``f^eq`` in the dtype of ``rho``.
    """
    cu = np.einsum("qd,d...->q...", C.astype(rho.dtype), u)
    usq = (u * u).sum(axis=0)
    w = W.astype(rho.dtype).reshape((-1,) + (1,) * rho.ndim)
    return w * rho[None] * (1.0 + 3.0 * cu + 4.5 * cu * cu - 1.5 * usq[None])
