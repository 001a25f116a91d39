"""No-slip walls: voxel solid masks for half-way bounce-back (Leonardi et al. 2016, Sec. 2.1).

A wall is any set of solid voxels ``solid[z, y, x] != 0`` (flat plates, a voxelised
rough fracture, ...).  The bounce-back itself is fused into the streaming kernel
(:mod:`lbm.kernels`): a population that would be pulled from a solid node, or from
beyond a non-periodic domain face, is replaced by the node's own opposite population,
which puts the no-slip wall half-way between the fluid node and the solid node (or on
the domain face, since nodes are cell-centred, see :mod:`lbm`).
"""

from __future__ import annotations

import numpy as np


def check_solid_mask(solid: object, shape: tuple[int, int, int]) -> np.ndarray:
    """Validate a solid mask and return it as a C-contiguous uint8 array (a copy).

    Parameters
    ----------
    solid : bool or uint8 array (nz, ny, nx) (other integer dtypes are accepted when they
        hold only 0 and 1), nonzero at solid nodes; or None for an all-fluid domain.
    shape : (nz, ny, nx) of the lattice.

    Returns
    -------
    uint8 array (nz, ny, nx) of 0 (fluid) and 1 (solid).
    """
    if solid is None:
        return np.zeros(shape, dtype=np.uint8)
    if not isinstance(solid, np.ndarray):
        raise TypeError(f"solid must be a numpy array of shape (nz, ny, nx) = {shape} with "
                        f"dtype bool or uint8, or None; got {type(solid).__name__}")
    if solid.shape != tuple(shape):
        raise ValueError(f"solid must have shape (nz, ny, nx) = {tuple(shape)}; "
                         f"got {solid.shape}")
    if solid.dtype == np.bool_:
        return np.ascontiguousarray(solid, dtype=np.uint8)
    if not np.issubdtype(solid.dtype, np.integer):
        raise TypeError(f"solid must have dtype bool or uint8; got {solid.dtype}")
    if solid.size and (solid.min() < 0 or solid.max() > 1):
        raise ValueError("solid must hold only 0 (fluid) and 1 (solid); got values in "
                         f"[{solid.min()}, {solid.max()}]")
    return np.ascontiguousarray(solid, dtype=np.uint8)



def plane_walls(shape: tuple[int, int, int], axis: int, lower: int = 1,
                upper: int = 1) -> np.ndarray:
    """Solid mask with flat walls: ``lower`` and ``upper`` solid layers normal to ``axis``.

    Parameters
    ----------
    shape : (nz, ny, nx).
    axis : the wall normal as a physical axis, 0 = x, 1 = y, 2 = z.
    lower, upper : solid layers at the low and high end of that axis (>= 0).

    Returns
    -------
    uint8 array (nz, ny, nx).  The no-slip planes lie at ``lower`` and
    ``n - upper`` (in units of dx from the low face).
    """
    if axis not in (0, 1, 2):
        raise ValueError(f"axis must be 0 (x), 1 (y) or 2 (z); got {axis!r}")
    n = shape[2 - axis]
    if lower < 0 or upper < 0 or lower + upper >= n:
        raise ValueError(f"lower and upper must be >= 0 with lower + upper < {n} (the "
                         f"number of nodes along axis {axis}); got {lower}, {upper}")
    solid = np.zeros(shape, dtype=np.uint8)
    index = [slice(None)] * 3
    index[2 - axis] = slice(0, lower)
    solid[tuple(index)] = 1
    index[2 - axis] = slice(n - upper, n)
    solid[tuple(index)] = 1
    return solid
