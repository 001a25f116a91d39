"""The shape-and-type check of the arrays that :mod:`coupling.output` writes to files."""

from __future__ import annotations

from typing import Any

import numpy as np


def numeric_array(name: str, value: Any, shape: tuple[int, ...],
                  dtype: Any = np.float64) -> np.ndarray:
    """``value`` as an array of ``dtype`` (no copy when it has it) and of ``shape``.

    Booleans, integers and floats are accepted.  Non-finite values are written as they
    are (the records up to a failing step show what went wrong), so this is not
    :func:`lbm.arguments.real_array`, which refuses them.

    Raises
    ------
    ValueError
        Another shape.
    TypeError
        A non-numeric dtype.
    """
    arr = np.asarray(value)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if arr.dtype.kind not in "biuf":
        raise TypeError(f"{name} must be numeric, got dtype {arr.dtype}")
    return arr.astype(dtype, copy=False)
