"""The AA-pattern scheme (one in-place buffer, :mod:`lbm.aa`) against the two-array kernel.

The two-array pull kernel is the reference (itself tested against the NumPy reference
step in ``test_lbm_solver.py``): the AA kernels do the same arithmetic per node, so every
comparison here is to round-off.
"""

from __future__ import annotations

import numpy as np
import pytest

from lbm.kernels import SERIAL_BELOW_NODES
from lbm.lattice import W
from lbm.solver import LBMHealthError, LBMSolver

SMALL = (9, 11, 13)      # below SERIAL_BELOW_NODES: the single-threaded kernels
LARGE = (32, 33, 34)     # above it: the threaded kernels
assert np.prod(SMALL) < SERIAL_BELOW_NODES <= np.prod(LARGE)

PERIODIC = [(True, True, True), (True, False, True), (False, True, False),
            (False, False, False)]

# The AA kernels evaluate each node with the same expressions, in the same order, as the
# two-array kernel, but in differently vectorised loops, where LLVM may contract other
# multiply-adds into FMAs: about one rounding of an O(0.1) population per step.  Over the
# <= 7 steps here that is < 1e-15 in float64 and < 1e-6 in float32; the bounds below are
# ten times that.  (On the machine where this was written the results are bit-identical.)
ATOL = {np.float64: 1e-14, np.float32: 1e-5}


def _mask(shape, seed=3, fraction=0.08):
    """Random wall voxels: rows next to walls, isolated solids, solid corners."""
    return (np.random.default_rng(seed).random(shape) < fraction).astype(np.uint8)


def _pair(shape, periodic, solid, dtype, forcing="strack_cook"):
    """A two-array and an AA solver in the same random state."""
    out = []
    rng = np.random.default_rng(11)
    rho = 1.0 + 0.01 * rng.standard_normal(shape)
    u = 0.02 * rng.standard_normal((3,) + shape)
    for scheme in ("two_array", "aa"):
        s = LBMSolver(shape, 0.7, periodic=periodic, solid=solid, dtype=dtype,
                      body_force=(1e-5, -2e-6, 3e-6), forcing=forcing, scheme=scheme)
        s.initialize(rho, u)
        out.append(s)
    return out


# float32 on the threaded (LARGE) kernels compiles a further set of specialisations that
# the default tier leaves to the slow tier; float32 on the serial kernels stays in it
@pytest.mark.parametrize("dtype, shape", [
    (np.float64, SMALL), (np.float64, LARGE), (np.float32, SMALL),
    pytest.param(np.float32, LARGE, marks=pytest.mark.slow)],
    ids=["float64-small", "float64-large", "float32-small", "float32-large"])
@pytest.mark.parametrize("periodic", PERIODIC)
def test_aa_equals_two_array(shape, periodic, dtype):
    solid = _mask(shape)
    ref, aa = _pair(shape, periodic, solid, dtype)
    for n in (1, 2, 4):  # after 1, 3 and 7 steps: both buffer phases are read back
        ref.step(n)
        aa.step(n)
        assert aa.time_step == ref.time_step
        np.testing.assert_allclose(aa.populations(), ref.f, rtol=0, atol=ATOL[dtype])
    np.testing.assert_allclose(aa.density(), ref.density(), rtol=0, atol=ATOL[dtype])
    np.testing.assert_allclose(aa.velocity(), ref.velocity(), rtol=0, atol=ATOL[dtype])
    # the largest Mach number is a max over nodes of |u| / c_s, accumulated in float64
    # from the populations: 1e-6 relative holds while those agree to ~1e-7 relative, which
    # both dtypes do here (they are bit-identical on this machine)
    assert aa.check_health() == pytest.approx(ref.check_health(), rel=1e-6)


def test_aa_guo_forcing_and_fluid_only_box():
    ref, aa = _pair(LARGE, True, None, np.float64, forcing="guo")
    ref.step(5)
    aa.step(5)
    np.testing.assert_allclose(aa.populations(), ref.f, rtol=0, atol=ATOL[np.float64])


def test_aa_conserves_mass_in_a_closed_box_with_walls():
    _, aa = _pair(LARGE, False, _mask(LARGE, fraction=0.2), np.float64)
    mass = aa.total_mass()
    aa.step(41)
    # bounce-back returns every population to the fluid; round-off only (~1e-16 per
    # node and step over 28 000 fluid nodes)
    assert abs(aa.total_mass() - mass) < 1e-9
    assert aa.check_health() < 0.3


def test_aa_state_round_trip_at_either_phase():
    _, aa = _pair(SMALL, (True, False, True), _mask(SMALL), np.float64)
    aa.step(3)  # odd: the buffer is in its streamed phase
    state = aa.get_state()
    aa.step(4)
    after = aa.populations()
    aa.set_state(state)
    assert aa.time_step == 3
    np.testing.assert_array_equal(aa.populations(), state[1])
    aa.step(4)
    np.testing.assert_array_equal(aa.populations(), after)  # same ops on the same data


def test_aa_continues_a_two_array_state():
    ref, aa = _pair(SMALL, True, _mask(SMALL), np.float64)
    ref.step(2)
    aa.set_state(ref.get_state())
    ref.step(3)
    aa.step(3)
    np.testing.assert_allclose(aa.populations(), ref.f, rtol=0, atol=ATOL[np.float64])


def test_aa_walls_keep_the_rest_state():
    solid = _mask(SMALL, fraction=0.3)
    _, aa = _pair(SMALL, (True, False, True), solid, np.float64)
    aa.step(5)
    f = aa.populations()
    assert np.array_equal(f[:, solid != 0], np.broadcast_to(W[:, None], f[:, solid != 0].shape))
    assert (aa.density()[solid != 0] == 0).all()


def test_aa_health_check_finds_nan():
    _, aa = _pair(SMALL, True, None, np.float64)
    t, f = aa.get_state()
    f[4, 2, 3, 4] = np.nan
    aa.set_state((t, f))
    with pytest.raises(LBMHealthError, match="NaN"):
        aa.check_health()
    aa.step(1)  # the NaN spreads through the streamed phase too
    with pytest.raises(LBMHealthError, match="NaN"):
        aa.check_health()


def test_aa_memory_and_refusals():
    for dtype, size in ((np.float64, 8), (np.float32, 4)):
        s = LBMSolver((8, 8, 8), 0.8, dtype=dtype, scheme="aa")
        assert s.bytes_per_cell == 15 * size + 1  # one population buffer + the mask
        assert s._buf.ctypes.data % 64 == 0
    with pytest.raises(AttributeError, match="scheme='two_array'.*populations"):
        _ = s.f
    with pytest.raises(AttributeError, match="scheme='two_array'"):
        s.swap()
    with pytest.raises(ValueError, match="replacement kernel needs scheme='two_array'"):
        s.step(1, kernel=lambda a, b: None)
    with pytest.raises(ValueError, match="scheme must be one of"):
        LBMSolver((8, 8, 8), 0.8, scheme="esoteric")
