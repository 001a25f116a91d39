"""Tests of lbm.arguments: the shared argument checks raise the right error naming the input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lbm import arguments as a


def test_real_bounds_and_types():
    assert a.real("x", 2) == 2.0 and isinstance(a.real("x", np.float32(1.5)), float)
    assert a.real("x", math.inf, allow_inf=True) == math.inf
    for bad, err in ((True, TypeError), ("1", TypeError), (None, TypeError),
                     (math.nan, ValueError), (math.inf, ValueError), (-math.inf, ValueError)):
        with pytest.raises(err, match="^x must"):
            a.real("x", bad)
    with pytest.raises(ValueError, match=r"tau must be > 0.5, got 0.5"):
        a.real("tau", 0.5, gt=0.5)
    assert a.real("nu", 0.0, ge=0.0, lt=0.5) == 0.0
    with pytest.raises(ValueError, match=r"nu must be < 0.5"):
        a.real("nu", 0.5, ge=0.0, lt=0.5)
    with pytest.raises(ValueError, match=r"nu must be >= 0.0"):
        a.real("nu", -0.1, ge=0.0, lt=0.5)
    with pytest.raises(ValueError, match=r"f must be <= 1.0"):
        a.real("f", 1.5, le=1.0)


def test_integer_boolean_choice():
    assert a.integer("n", np.int64(3), ge=1) == 3
    with pytest.raises(TypeError, match="n must be an integer"):
        a.integer("n", 3.0)
    with pytest.raises(TypeError):
        a.integer("n", False)
    with pytest.raises(ValueError, match="n must be >= 1, got 0"):
        a.integer("n", 0, ge=1)
    with pytest.raises(ValueError, match="n must be <= 2, got 3"):
        a.integer("n", 3, le=2)
    assert a.boolean("b", np.bool_(True)) is True
    with pytest.raises(TypeError, match="b must be a bool"):
        a.boolean("b", 1)
    assert a.choice("s", "nbb", ("nbb", "sp")) == "nbb"
    with pytest.raises(ValueError, match=r"s must be one of \['nbb', 'sp'\], got 'x'"):
        a.choice("s", "x", ("nbb", "sp"))
    with pytest.raises(TypeError):
        a.choice("s", 1, ("nbb",))


def test_arrays():
    np.testing.assert_array_equal(a.vector3("v", [1, 2, 3]), [1.0, 2.0, 3.0])
    for bad in ([1, 2], [1, 2, math.nan], [[1, 2, 3]]):
        with pytest.raises(ValueError, match="v must be 3 finite numbers"):
            a.vector3("v", bad)
    with pytest.raises(TypeError):
        a.vector3("v", ["a", 2, 3])
    assert a.real_array("r", [1.0, 2.0], positive=True).dtype == np.float64
    with pytest.raises(ValueError, match="r must be > 0 everywhere"):
        a.real_array("r", [1.0, 0.0], positive=True)
    with pytest.raises(ValueError, match="must have shape"):
        a.real_array("r", [1.0], shape=(2,))
    with pytest.raises(ValueError, match="must not be empty"):
        a.real_array("r", [], nonempty=True)
