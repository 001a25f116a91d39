"""Macroscopic fields from the stored populations (Leonardi et al. 2016, Eqs. 2-3, 7).

The solver stores post-collision populations ``f*`` (see :mod:`lbm.kernels`).  Collision
conserves mass and adds the momentum ``F = rho G`` of the body force, so from ``f*``

* ``rho = sum_q f*_q`` (Eq. 2);
* ``u = (sum_q f*_q c_q - F/2) / rho = sum_q f*_q c_q / rho - G/2``: the
  half-force-corrected velocity ``(m + F/2) / rho`` of the collision (Eq. 3 with the
  second-order force correction), the same for both forcing schemes;
* ``p = rho c^2 / 3`` (Eq. 7).

Solid nodes report ``rho = 0`` and ``u = 0``.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from lbm.lattice import CS2, C


@njit(cache=True, inline="always")
def _node_sums(f, k, j, i):
    """``(sum_q f_q, sum_q f_q c_q)`` at node ``(k, j, i)``, accumulated in float64."""
    r = 0.0
    mx = 0.0
    my = 0.0
    mz = 0.0
    for q in range(15):
        fq = np.float64(f[q, k, j, i])
        r += fq
        mx += fq * C[q, 0]
        my += fq * C[q, 1]
        mz += fq * C[q, 2]
    return r, mx, my, mz


@njit(cache=True, parallel=True)
def moments(f: np.ndarray, solid: np.ndarray, gx: float, gy: float, gz: float,
            rho: np.ndarray, u: np.ndarray) -> None:
    """Density and half-force-corrected velocity of every node.

    Parameters
    ----------
    f : array (15, nz, ny, nx), post-collision populations.
    solid : uint8 array (nz, ny, nx).
    gx, gy, gz : body-force acceleration (lattice units).
    rho : out, array (nz, ny, nx).
    u : out, array (3, nz, ny, nx).
    """
    nz, ny, nx = solid.shape
    for k in prange(nz):
        for j in range(ny):
            for i in range(nx):
                if solid[k, j, i] != 0:
                    rho[k, j, i] = 0.0
                    u[0, k, j, i] = 0.0
                    u[1, k, j, i] = 0.0
                    u[2, k, j, i] = 0.0
                    continue
                r, mx, my, mz = _node_sums(f, k, j, i)
                rho[k, j, i] = r
                u[0, k, j, i] = mx / r - 0.5 * gx
                u[1, k, j, i] = my / r - 0.5 * gy
                u[2, k, j, i] = mz / r - 0.5 * gz


@njit(cache=True, parallel=True, error_model="numpy")
def health_stats(f: np.ndarray, solid: np.ndarray, gx: float, gy: float, gz: float,
                 out: np.ndarray) -> None:
    """Per-z-slab health figures of the fluid nodes, in one pass and without fields.

    The same ``rho`` and half-force-corrected ``u`` as :func:`moments` (accumulated in
    float64), reduced per slab ``k`` so that threads never share an output row.

    Parameters
    ----------
    f : array (15, nz, ny, nx), post-collision populations.
    solid : uint8 array (nz, ny, nx).
    gx, gy, gz : body-force acceleration (lattice units).
    out : float64 array (nz, 4), written: per slab the number of fluid nodes whose rho or
        u is NaN/inf, the number with a finite rho <= 0, the smallest finite rho (``inf``
        if none) and the largest finite ``|u|^2`` over the nodes with rho > 0 (0 if none).
    """
    nz, ny, nx = solid.shape
    for k in prange(nz):
        bad = 0.0
        nonpos = 0.0
        rmin = np.inf
        u2max = 0.0
        for j in range(ny):
            for i in range(nx):
                if solid[k, j, i] != 0:
                    continue
                r, mx, my, mz = _node_sums(f, k, j, i)
                if not np.isfinite(r):
                    bad += 1.0
                    continue
                rmin = min(rmin, r)
                if r <= 0.0:
                    nonpos += 1.0
                    continue
                ux = mx / r - 0.5 * gx
                uy = my / r - 0.5 * gy
                uz = mz / r - 0.5 * gz
                u2 = ux * ux + uy * uy + uz * uz
                if not np.isfinite(u2):
                    bad += 1.0
                    continue
                u2max = max(u2max, u2)
        out[k, 0] = bad
        out[k, 1] = nonpos
        out[k, 2] = rmin
        out[k, 3] = u2max


def moments_reference(f: np.ndarray, solid: np.ndarray,
                      g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """NumPy reference of :func:`moments`; returns ``(rho, u)``."""
    fluid = solid == 0
    rho = f.sum(axis=0)
    m = np.einsum("qd,q...->d...", C.astype(f.dtype), f)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = m / rho[None] - 0.5 * np.asarray(g, dtype=f.dtype).reshape(3, 1, 1, 1)
    return np.where(fluid, rho, 0.0), np.where(fluid[None], u, 0.0)


def pressure(rho: np.ndarray) -> np.ndarray:
    """Lattice pressure ``p = c_s^2 rho = rho / 3`` (Eq. 7, lattice units)."""
    return CS2 * rho
