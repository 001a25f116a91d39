"""Checks of arguments given to the API: one place for every module of ``lbm`` and ``coupling``.

Each function returns the value in its canonical type (``float``, ``int``, ``bool``, ``str``,
a float64 array) or raises before any work starts:

* ``TypeError`` when the value has the wrong type (a bool is never a number);
* ``ValueError`` when it has the right type but lies outside what is allowed.

The message names the argument, says what is allowed and shows what was given, e.g.
``tau must be > 0.5, got 0.4``.  Scene files are checked by :mod:`coupling.scene`, which
collects every problem of a scene into one error instead of raising at the first.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from numbers import Integral, Real

import numpy as np

__all__ = ["boolean", "choice", "integer", "real", "real_array", "vector3"]


def real(name: str, value: object, *, gt: float | None = None, ge: float | None = None,
         lt: float | None = None, le: float | None = None, allow_inf: bool = False) -> float:
    """``value`` as a finite float (``+inf`` too if ``allow_inf``) within the given bounds.

    ``gt``/``ge``/``lt``/``le`` are the strict and inclusive lower and upper bounds.
    """
    if isinstance(value, bool) or not isinstance(value, Real):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__} {value!r}")
    out = float(value)
    if math.isnan(out) or (math.isinf(out) and not (allow_inf and out > 0.0)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    for bound, ok, sign in ((gt, lambda b: out > b, ">"), (ge, lambda b: out >= b, ">="),
                            (lt, lambda b: out < b, "<"), (le, lambda b: out <= b, "<=")):
        if bound is not None and not ok(bound):
            raise ValueError(f"{name} must be {sign} {bound}, got {value!r}")
    return out


def integer(name: str, value: object, *, ge: int | None = None, le: int | None = None) -> int:
    """``value`` as an int within ``[ge, le]`` (numpy integers accepted, bools and floats not)."""
    if isinstance(value, bool) or not isinstance(value, Integral):
        raise TypeError(f"{name} must be an integer, got {type(value).__name__} {value!r}")
    out = int(value)
    if ge is not None and out < ge:
        raise ValueError(f"{name} must be >= {ge}, got {value!r}")
    if le is not None and out > le:
        raise ValueError(f"{name} must be <= {le}, got {value!r}")
    return out


def boolean(name: str, value: object) -> bool:
    """``value`` as a bool (Python or numpy bool only)."""
    if not isinstance(value, bool | np.bool_):
        raise TypeError(f"{name} must be a bool, got {type(value).__name__} {value!r}")
    return bool(value)


def choice(name: str, value: object, allowed: Sequence[str]) -> str:
    """``value`` if it is one of the strings ``allowed``."""
    if not isinstance(value, str):
        raise TypeError(f"{name} must be a str, one of {list(allowed)}; got {value!r}")
    if value not in allowed:
        raise ValueError(f"{name} must be one of {list(allowed)}, got {value!r}")
    return value


def real_array(name: str, value: object, *, shape: tuple[int, ...] | None = None,
               positive: bool = False, nonempty: bool = False) -> np.ndarray:
    """``value`` as a finite float64 array (of ``shape`` if given; all > 0 if ``positive``)."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be an array of real numbers, got {value!r}") from None
    if shape is not None and arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if nonempty and arr.size == 0:
        raise ValueError(f"{name} must not be empty")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if positive and np.any(arr <= 0.0):
        raise ValueError(f"{name} must be > 0 everywhere, got {value!r}")
    return arr


def vector3(name: str, value: object) -> np.ndarray:
    """``value`` as three finite numbers ``(x, y, z)``, a float64 array of shape (3,)."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be 3 real numbers (x, y, z), got {value!r}") from None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be 3 finite numbers (x, y, z), got {value!r}")
    return arr
