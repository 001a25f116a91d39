"""Body-force schemes (Leonardi et al. 2016, Eq. 9), lattice units.

Two schemes, selected by name:

``"strack_cook"`` (default, the paper's Eq. 9)
    A post-collision term ``A G . c_q`` added to every population, equilibrium velocity
    ``u = m / rho`` (no shift).  On D3Q15 ``sum_q (G . c_q) c_q = 10 G`` (2 axis + 8
    diagonal velocities have a non-zero component along each axis) and
    ``sum_q G . c_q = 0``, so the term conserves mass and adds momentum ``10 A G``.
    The paper writes ``A = 1 / (10 c^2)``, which adds momentum ``G`` per step: the force
    density ``rho G`` only at the reference density rho = 1.  We take
    ``A = rho / (10 c^2)`` with the local density, so the momentum gain is exactly
    ``rho G dt`` per node and step at any density, and equals the paper's value at
    rho = 1 (the lattice reference density of every scene here).  Strack & Cook (2007,
    Int. J. Numer. Meth. Fluids 55:103) use the same un-weighted ``G . c`` form with the
    force density.  Being un-weighted, its third moment is anisotropic; that only
    enters through gradients of ``rho G`` and so vanishes for a uniform body force.

``"guo"``
    Guo, Zheng & Shi (2002, Phys. Rev. E 65:046308):
    ``S_q = (1 - 1/(2 tau)) w_q [3 (c_q - u) + 9 (c_q . u) c_q] . F``, ``F = rho G``,
    with the half-force velocity shift ``u = (m + F/2) / rho`` in the equilibrium.

Both add exactly ``F = rho G`` of momentum per step, and for both the physical
(second-order) velocity of a node is ``(m + F/2) / rho`` where ``m`` is its pre-collision
momentum, i.e. ``(m* - F/2) / rho`` from the post-collision momentum ``m* = m + F`` that
the solver stores (:mod:`lbm.macroscopic`).

Both schemes are written as ``S_q = alpha_q (c_q . F) + beta w_q [9 (c_q . u)(c_q . F) -
3 u . F]`` with the equilibrium velocity ``u = m / rho + shift G``; the fused kernels
(:mod:`lbm.kernels`) read only the four coefficients of :func:`forcing_coefficients`.
"""

from __future__ import annotations

import numpy as np

from lbm.arguments import choice
from lbm.lattice import C, W

#: The accepted forcing scheme names.
FORCING_SCHEMES: tuple[str, ...] = ("strack_cook", "guo")


def check_forcing(forcing: object) -> str:
    """Return ``forcing`` if it names a scheme, else raise ``TypeError``/``ValueError``."""
    return choice("forcing", forcing, FORCING_SCHEMES)


def forcing_coefficients(forcing: str, tau: float) -> tuple[float, float, float, float]:
    """Coefficients ``(alpha_axis, alpha_diag, beta, shift)`` of the unified source term.

    Parameters
    ----------
    forcing : ``"strack_cook"`` or ``"guo"``.
    tau : BGK relaxation time (lattice units).

    Returns
    -------
    alpha_axis, alpha_diag : multiply ``c_q . F`` for the axis (q = 1-6) and the diagonal
        (q = 7-14) velocities.
    beta : multiplies ``w_q [9 (c_q . u)(c_q . F) - 3 u . F]``.
    shift : equilibrium velocity ``u = m / rho + shift G``.
    """
    check_forcing(forcing)
    if forcing == "strack_cook":
        return 0.1, 0.1, 0.0, 0.0
    elif forcing == "guo":
        beta = 1.0 - 0.5 / tau
        return 3.0 * beta * W[1], 3.0 * beta * W[7], beta, 0.5
    else:  # pragma: no cover - check_forcing raised already
        raise ValueError(forcing)


def strack_cook_source(rho: np.ndarray, g: np.ndarray) -> np.ndarray:
    """NumPy reference of the Strack & Cook term ``A G . c_q``, ``A = rho / 10`` (Eq. 9).

    Parameters
    ----------
    rho : array (nz, ny, nx), density.
    g : array (3,), body-force acceleration (x, y, z).

    Returns
    -------
    array (15, nz, ny, nx).
    """
    gc = C.astype(np.float64) @ np.asarray(g, dtype=np.float64)
    return (rho[None] / 10.0) * gc.reshape(-1, 1, 1, 1).astype(rho.dtype)


def guo_source(rho: np.ndarray, u: np.ndarray, g: np.ndarray, tau: float) -> np.ndarray:
    """NumPy reference of Guo's forcing term with ``F = rho G`` (Guo et al. 2002, Eq. 20).

    Parameters
    ----------
    rho : array (nz, ny, nx), density.
    u : array (3, nz, ny, nx), the (half-force shifted) equilibrium velocity.
    g : array (3,), body-force acceleration.
    tau : relaxation time.

    Returns
    -------
    array (15, nz, ny, nx).
    """
    g = np.asarray(g, dtype=np.float64)
    force = rho[None] * g.reshape(3, 1, 1, 1)
    c = C.astype(np.float64)
    cu = np.einsum("qd,d...->q...", c, u)
    cf = np.einsum("qd,d...->q...", c, force)
    uf = (u * force).sum(axis=0)
    w = W.reshape(-1, 1, 1, 1)
    return (1.0 - 0.5 / tau) * w * (3.0 * (cf - uf[None]) + 9.0 * cu * cf)
