"""z slabs with ghost planes (lbm.parallel), the exchange driven in one process.

The MPI transport itself is checked in tests/test_mpi.py; here the slabs of all ranks
live in one process and the test moves the face buffers the way MpiLattice.exchange
does, so the decomposition, the ghost masks and the packing are checked in every run.
"""

from __future__ import annotations

import numpy as np
import pytest

from lbm.boundaries import plane_walls
from lbm.lattice import C, Q
from lbm.parallel import (
    DOWN_Q,
    UP_Q,
    LatticeSlab,
    neighbour_ranks,
    pack_planes,
    slab_bounds,
    uniform_planes,
    unpack_planes,
)
from lbm.solver import LBMSolver

SHAPE = (20, 12, 16)  # (nz, ny, nx)
TAU = 0.8
STEPS = 50


def test_face_directions_are_the_five_crossing_each_z_face():
    assert UP_Q.tolist() == [q for q in range(Q) if C[q, 2] == 1]
    assert DOWN_Q.tolist() == [q for q in range(Q) if C[q, 2] == -1]
    assert len(UP_Q) == len(DOWN_Q) == 5


def test_uniform_planes_follow_the_liggghts_split():
    # lo + L * (r * 1.0 / N) with the box top last: the 3-way split of 20 planes.
    assert uniform_planes(20, 3).tolist() == [0.0, 20 * (1 / 3), 20 * (2 / 3), 20.0]
    assert slab_bounds(20, uniform_planes(20, 3)) == ((0, 7), (7, 13), (13, 20))
    assert slab_bounds(20, uniform_planes(20, 1)) == ((0, 20),)


def test_a_node_centred_on_a_plane_belongs_to_the_upper_slab():
    # 21 planes split in 2: the plane 10.5 passes through node 10's centre; LIGGGHTS
    # owns an atom at z = sublo on the upper sub-domain (half-open [lo, hi)).
    assert slab_bounds(21, uniform_planes(21, 2)) == ((0, 10), (10, 21))


@pytest.mark.parametrize("planes, match", [
    ([0.0, 12.0, 11.0, 20.0], "strictly increasing"),
    ([1.0, 10.0, 20.0], "span every node"),
    ([0.0, 10.0, 19.5], "span every node"),
    ([0.0, 10.1, 10.4, 20.0], "holds no node"),
    ([0.0], "at least 2"),
])
def test_slab_bounds_rejects_bad_planes(planes, match):
    with pytest.raises(ValueError, match=match):
        slab_bounds(20, planes)


def test_neighbours_wrap_only_when_z_is_periodic():
    assert neighbour_ranks(0, 3, False) == (None, 1)
    assert neighbour_ranks(2, 3, False) == (1, None)
    assert neighbour_ranks(0, 3, True) == (2, 1)
    assert neighbour_ranks(0, 1, True) == (0, 0)
    assert neighbour_ranks(0, 1, False) == (None, None)
    with pytest.raises(ValueError, match="rank must be <= 2"):
        neighbour_ranks(3, 3, True)


def test_pack_and_unpack_move_exactly_the_listed_planes():
    rng = np.random.default_rng(1)
    f = rng.random((Q, 4, 3, 5))
    buf = np.empty((5, 3, 5))
    pack_planes(f, UP_Q, 2, buf)
    assert np.array_equal(buf, f[UP_Q, 2])
    g = np.zeros_like(f)
    unpack_planes(buf, UP_Q, 0, g)
    assert np.array_equal(g[UP_Q, 0], f[UP_Q, 2])
    g[UP_Q, 0] = 0.0
    assert not g.any()  # nothing else written


def test_slab_rejects_bad_arguments():
    with pytest.raises(ValueError, match="bounds\\[1\\] must be >= 6"):
        LatticeSlab(SHAPE, (5, 5), TAU)
    with pytest.raises(ValueError, match="bounds\\[1\\] must be <= nz = 20"):
        LatticeSlab(SHAPE, (5, 21), TAU)
    with pytest.raises(ValueError, match="global mask"):
        LatticeSlab(SHAPE, (0, 5), TAU, solid=np.zeros((5, 12, 16), dtype=np.uint8))
    with pytest.raises(TypeError, match="periodic"):
        LatticeSlab(SHAPE, (0, 5), TAU, periodic=True)
    slab = LatticeSlab(SHAPE, (0, 5), TAU)
    with pytest.raises(ValueError, match="own shape"):
        slab.initialize(np.ones(SHAPE))


def _exchange(slabs: list[LatticeSlab], periodic_z: bool) -> None:
    """What MpiLattice.exchange does between ranks, here between slabs of one process."""
    for s in slabs:
        s.pack()
    for r, s in enumerate(slabs):
        lower, upper = neighbour_ranks(r, len(slabs), periodic_z)
        if lower is not None:
            s.recv_lower[...] = slabs[lower].send_up
        if upper is not None:
            s.recv_upper[...] = slabs[upper].send_down
        s.unpack()


def _case(kind: str) -> dict:
    """A small flow with walls, a body force and a random initial state."""
    rng = np.random.default_rng(7)
    rho = 1.0 + 0.01 * rng.standard_normal(SHAPE)
    u = 0.02 * rng.standard_normal((3,) + SHAPE)
    if kind == "face_walls":  # half-way walls on the y and z domain faces
        return {"periodic": (True, False, False), "solid": None, "rho": rho, "u": u,
                "body_force": (2e-5, 0.0, -1e-5)}
    if kind == "mask_walls":  # periodic box, solid bottom/top layers and an obstacle
        solid = plane_walls(SHAPE, axis=2, lower=1, upper=2)
        solid[6:15, 4:8, 5:11] = 1  # straddles the slab planes at 10 (2 slabs), 7 and 13
        fluid = solid == 0
        return {"periodic": (True, True, True), "solid": solid,
                "rho": np.where(fluid, rho, 1.0), "u": np.where(fluid[None], u, 0.0),
                "body_force": (3e-5, 1e-5, 0.0)}
    raise ValueError(f"unknown case {kind!r}")


def _global_run(case: dict) -> np.ndarray:
    ref = LBMSolver(SHAPE, TAU, periodic=case["periodic"], solid=case["solid"],
                    body_force=case["body_force"])
    ref.initialize(case["rho"], case["u"])
    ref.step(STEPS)
    return ref.populations()


def _slab_run(case: dict, planes: np.ndarray, exchange: bool = True) -> np.ndarray:
    pz = case["periodic"][2]
    slabs = [LatticeSlab(SHAPE, b, TAU, periodic=case["periodic"], solid=case["solid"],
                         body_force=case["body_force"])
             for b in slab_bounds(SHAPE[0], planes)]
    for s in slabs:
        s.initialize(case["rho"][s.k0:s.k1], case["u"][:, s.k0:s.k1])
    _exchange(slabs, pz)
    for _ in range(STEPS):
        for s in slabs:
            s.solver.step(1)
        if exchange:
            _exchange(slabs, pz)
    return np.concatenate([s.populations() for s in slabs], axis=1)


@pytest.mark.parametrize("kind", ["face_walls", "mask_walls"])
@pytest.mark.parametrize("planes", [uniform_planes(20, 1), uniform_planes(20, 2),
                                    uniform_planes(20, 3), np.array([0.0, 3.0, 4.0, 20.0])],
                         ids=["1", "2", "3", "uneven"])
def test_slabs_reproduce_the_single_solver_bitwise(kind, planes):
    # Every own node runs the same code path on the same inputs as in LBMSolver
    # (module docstring of lbm.parallel), so the populations must be bitwise equal.
    case = _case(kind)
    expected = _global_run(case)
    got = _slab_run(case, planes)
    assert got.shape == expected.shape
    assert np.array_equal(got, expected)


def test_without_the_exchange_the_slabs_diverge():
    # The equality above depends on the ghost planes: stale ghosts must change the flow.
    case = _case("mask_walls")
    assert not np.array_equal(_slab_run(case, uniform_planes(20, 2), exchange=False),
                              _global_run(case))


def test_health_stats_cover_the_own_planes_only():
    slab = LatticeSlab(SHAPE, (0, 10), TAU)
    slab.initialize()
    bad, nonpos, rmin, u2max = slab.health_stats()
    # rest state: rho is the sum of the 15 weights, 1 to a few ulp
    assert (bad, nonpos, u2max) == (0.0, 0.0, 0.0) and rmin == pytest.approx(1.0, abs=1e-14)
    slab.solver.f[:, 0] = np.nan  # a ghost plane: not the slab's business
    assert slab.health_stats()[0] == 0.0
    slab.solver.f[:, 3, 2, 1] = np.nan
    assert slab.health_stats()[0] == 1.0


def test_reduced_health_figures_give_the_solver_decision():
    # [bad, nonpositive, rho_min, u2_max] as MpiLattice.check_health reduces them.
    from lbm.parallel import _raise_unhealthy
    from lbm.solver import LBMHealthError
    from lbm.units import CS

    assert _raise_unhealthy(np.array([0.0, 0.0, 0.99, (0.1 * CS) ** 2]), 7, 0.3) == \
        pytest.approx(0.1, rel=1e-15)  # sqrt of a square, rounding only
    with pytest.raises(LBMHealthError, match="step 7: density or velocity is NaN/inf at 2"):
        _raise_unhealthy(np.array([2.0, 0.0, 1.0, 0.0]), 7, 0.3)
    with pytest.raises(LBMHealthError, match="density <= 0"):
        _raise_unhealthy(np.array([0.0, 1.0, -0.5, 0.0]), 7, 0.3)
    with pytest.raises(LBMHealthError, match="Mach number 0.4 exceeds the limit 0.3") as err:
        _raise_unhealthy(np.array([0.0, 0.0, 1.0, (0.4 * CS) ** 2]), 9, 0.3)
    assert err.value.step == 9


def _imb_after_one_step():
    from lbm.imb import IMBCoupling

    shape = (14, 10, 12)
    imb = IMBCoupling(shape, 0.8, periodic=(True, True, False), subcells=4)
    imb.set_particles([[5.3, 4.6, 6.8]], [3.2], velocities=[[0.01, -0.004, 0.007]],
                      omegas=[[0.002, 0.001, -0.003]])
    fl = LBMSolver(shape, 0.8, periodic=(True, True, False))
    imb.step(fl.f, fl.f_next)
    return imb


def test_segment_force_torque_continued_over_a_split_gives_the_one_call_bits():
    # SlabIMB chains these sums through the ranks: the lower slab's segments first, then
    # the upper slab's continuing from them.  Split there, the two calls must give the
    # bits of the one call of the coupler, else 2 ranks could not match 1 bitwise
    from lbm.imb import segment_force_torque

    imb = _imb_after_one_step()
    assert np.abs(imb.force).max() > 0.0 and np.abs(imb.torque).max() > 0.0
    start, end = int(imb.part_seg_start[0]), int(imb.part_seg_start[1])
    cut = start + (end - start) // 2
    assert start < cut < end
    force, torque = np.zeros((1, 3)), np.zeros((1, 3))
    for lo, hi in ((start, cut), (cut, end)):
        segment_force_torque(imb._slot_order, (np.array([lo, hi]), imb.part_ijk),
                             imb.seg_sum, imb.positions, imb._grid, (force, torque))
    assert np.array_equal(force, imb.force)
    assert np.array_equal(torque, imb.torque)


def test_keep_planes_drops_exactly_the_entries_outside_the_planes():
    from lbm.parallel_imb import keep_planes

    imb = _imb_after_one_step()
    _, ny, nx = imb.shape
    n0 = int(imb.counts[0])
    nodes = imb.entry_node[:n0].copy()
    eps = imb.entry_eps[:n0].copy()
    keep = (nodes // (nx * ny) >= 5) & (nodes // (nx * ny) < 8)
    keep_planes(np.array([0]), imb.offsets, imb.counts, imb.entry_node, imb.entry_eps,
                nx * ny, 5, 8)
    n1 = int(imb.counts[0])
    assert 0 < n1 < n0 and n1 == int(keep.sum())
    assert np.array_equal(imb.entry_node[:n1], nodes[keep])
    assert np.array_equal(imb.entry_eps[:n1], eps[keep])
