"""Tests of the bookkeeping behind the fast IMB step (lbm/imb/): per-entry node
coordinates, the spatial visiting order and the fused-row path next to the scratch path."""

from __future__ import annotations

import numpy as np

from lbm import imb
from lbm.equilibrium import equilibrium


def _coupling(shape=(9, 10, 11), n=12, seed=5):
    rng = np.random.default_rng(seed)
    cp = imb.IMBCoupling(shape, 0.8, subcells=3)
    pos = rng.uniform(0.0, 9.0, (n, 3))
    cp.set_particles(pos, rng.uniform(0.6, 2.0, n), 0.01 * rng.standard_normal((n, 3)),
                     0.002 * rng.standard_normal((n, 3)))
    return cp, rng


def test_entry_coordinates_decode_the_flat_node():
    cp, rng = _coupling()
    cp.update_particles(cp.positions + rng.uniform(-0.4, 0.4, cp.positions.shape),
                        cp.velocities, cp.omegas)  # re-map over existing slots
    _, ny, nx = cp.shape
    for p in range(cp.ids.size):
        s = cp.offsets[p]
        e = s + cp.counts[p]
        k, rest = np.divmod(cp.entry_node[s:e], nx * ny)
        j, i = np.divmod(rest, nx)
        np.testing.assert_array_equal(cp.entry_ijk[:, s:e], np.stack([i, j, k]))


def test_spatial_order_is_a_permutation_sorted_by_cell():
    rng = np.random.default_rng(1)
    pos = rng.uniform(0.0, 6.0, (200, 3))
    order = imb.spatial_order(pos)
    assert np.array_equal(np.sort(order), np.arange(200))
    cell = np.floor(pos[order]).astype(int)
    key = (cell[:, 2] * 6 + cell[:, 1]) * 6 + cell[:, 0]
    assert (np.diff(key) >= 0).all()


def test_force_and_state_do_not_depend_on_visiting_order():
    cp, _ = _coupling()
    f = equilibrium(np.ones(cp.shape), np.full((3,) + cp.shape, 0.01))
    g = np.empty_like(f)
    cp.step(f, g, (1e-5, 0.0, 0.0))
    ref = (cp.force.copy(), cp.torque.copy(), cp.node_us.copy(), cp.entry_b.copy())
    cp._order = cp._order[::-1].copy()
    cp._update_state()
    cp.step(f, g, (1e-5, 0.0, 0.0))
    for a, b in zip((cp.force, cp.torque, cp.node_us, cp.entry_b), ref):
        np.testing.assert_array_equal(a, b)  # each particle's own sums: bit-exact


def test_fused_rows_equal_scratch_rows():
    """A wall voxel sends the rows around it down the scratch path, the rest down the
    fused rows: both must give the step of the reference everywhere."""
    shape = (9, 10, 11)
    solid = np.zeros(shape, dtype=np.uint8)
    solid[4, 5, 6] = 1
    pos = np.array([[3.2, 4.7, 4.1], [8.4, 2.2, 6.6]])
    cp = imb.IMBCoupling(shape, 0.9, solid=solid, subcells=3)
    cp.set_particles(pos, [1.8, 1.3], [[0.01, 0.0, -0.01], [0.0, 0.02, 0.0]])
    rng = np.random.default_rng(3)
    f = equilibrium(1.0 + 0.01 * rng.standard_normal(shape),
                    0.02 * rng.standard_normal((3,) + shape))
    g = np.empty_like(f)
    accel = (1e-4, -2e-4, 3e-4)
    cp.step(f, g, accel)
    us = np.zeros((3, cp.cov_index.size))
    us[:, cp.cov_node[:cp.n_cov]] = cp.cov_us[:, :cp.n_cov]
    ref, _ = imb.stream_collide_imb_reference(f, 0.9, accel, cp.periodic, cp.weight_field(),
                                              us.reshape((3,) + shape), "nbb", solid)
    # same O(1) terms summed in another order, float64
    np.testing.assert_allclose(g, ref, rtol=1e-12, atol=1e-15)


def test_plain_rows_are_the_solver_step():
    """Rows without a covered node are the solver's step (the functions of lbm.kernels),
    bit for bit, on both of their paths: the scratch rows next to a wall voxel or a
    non-periodic face and the fused rows away from them."""
    from lbm.solver import LBMSolver

    shape = (9, 10, 11)
    solid = np.zeros(shape, dtype=np.uint8)
    solid[4, 5, 6] = 1
    accel = (1e-4, -2e-4, 3e-4)
    fl = LBMSolver(shape, 0.9, periodic=(True, True, False), solid=solid, body_force=accel)
    rng = np.random.default_rng(4)
    fl.initialize(1.0 + 0.01 * rng.standard_normal(shape),
                  0.02 * rng.standard_normal((3,) + shape))
    cp = imb.IMBCoupling.from_solver(fl, subcells=3)
    cp.set_particles([[3.2, 4.7, 2.1]], [1.3], [[0.01, 0.0, -0.01]])
    g = np.empty_like(fl.f)
    cp.step(fl.f, g, accel)
    fl.step()
    plain = cp.row_cov == 0
    assert plain.any() and not plain.all()
    np.testing.assert_array_equal(g[:, plain], fl.f[:, plain])
