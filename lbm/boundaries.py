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

