"""Unit tests of the IMB kernels (lbm/imb/) against their NumPy references."""

from __future__ import annotations

import numpy as np
import pytest

from lbm import imb
from lbm.equilibrium import equilibrium
from lbm.lattice import C, W

SHAPE = (7, 8, 9)  # (nz, ny, nx): tiny, unequal so an axis mix-up shows
# Round-off bound for kernel-vs-reference comparisons: the two sum the same O(1)
# terms in different orders over at most a few hundred nodes, float64.
RTOL = 1e-12


def _particles():
    """Three particles: one crossing the periodic x boundary, two overlapping."""
    pos = np.array([[0.4, 3.9, 3.2], [5.1, 4.3, 3.6], [6.2, 4.0, 3.9]])
    radii = np.array([1.7, 1.9, 1.3])
    vel = np.array([[0.01, -0.02, 0.005], [0.0, 0.01, 0.0], [-0.01, 0.0, 0.02]])
    omg = np.array([[0.001, 0.002, -0.003], [0.0, 0.0, 0.004], [0.002, -0.001, 0.0]])
    return pos, radii, vel, omg


def _dense(cp, p, values):
    field = np.zeros(cp.cov_index.size)
    s = cp.offsets[p]
    e = s + cp.counts[p]
    field[cp.entry_node[s:e]] = values[s:e]
    return field.reshape(cp.shape)


@pytest.mark.parametrize("method", [0, 1])
@pytest.mark.parametrize("periodic", [(True, True, True), (True, False, False)])
def test_footprint_matches_reference(method, periodic):
    nz, ny, nx = SHAPE
    for center, radius in (((0.3, 0.2, 6.8), 1.6), ((4.5, 4.5, 3.5), 2.2),
                           ((8.7, 7.9, 0.1), 0.4)):
        cap = imb.footprint_capacity(radius)
        node = np.zeros(cap, dtype=np.int64)
        eps = np.zeros(cap)
        n = imb.sphere_footprint(center, radius, (nx, ny, nz, *periodic), method, 5, node, eps)
        got = np.zeros(nx * ny * nz)
        got[node[:n]] = eps[:n]
        assert np.unique(node[:n]).size == n  # no node twice (minimum image)
        ref = imb.sphere_footprint_reference(center, radius, SHAPE, periodic, method, 5)
        np.testing.assert_allclose(got.reshape(SHAPE), ref, rtol=0, atol=1e-15)


def test_subcell_volume_converges_to_sphere_volume():
    # Midpoint sampling of a sphere's indicator: the error falls roughly like 1/n
    # (surface-dominated); n = 16 on r = 3.3 is within 0.5 % and better than n = 4.
    r = 3.3
    exact = 4.0 / 3.0 * np.pi * r**3
    errors = []
    for n_sub in (4, 16):
        cp = imb.IMBCoupling((12, 12, 12), 0.8, subcells=n_sub)
        cp.set_particles([[6.13, 5.71, 6.4]], [r])
        errors.append(abs(cp.solid_fraction_field().sum() - exact) / exact)
    assert errors[1] < 5e-3
    assert errors[1] < errors[0]


def test_wall_axis_clips_footprint():
    cp = imb.IMBCoupling(SHAPE, 0.8, periodic=(True, True, False))
    cp.set_particles([[4.5, 4.0, 0.2]], [1.5])
    kk = cp.entry_node[:cp.counts[0]] // (SHAPE[1] * SHAPE[2])
    assert kk.max() <= 2 and kk.min() >= 0  # nothing wrapped to the far z face


@pytest.mark.parametrize("weighting", imb.WEIGHTINGS)
def test_node_solid_state_matches_reference(weighting):
    pos, radii, vel, omg = _particles()
    cp = imb.IMBCoupling(SHAPE, 0.7, weighting=weighting, subcells=4)
    cp.set_particles(pos, radii, vel, omg)
    feps = [_dense(cp, p, cp.entry_eps) for p in range(3)]
    bsum, us, bs = imb.node_solid_state_reference(feps, pos, vel, omg, SHAPE,
                                                  cp.periodic, 0.7, weighting)
    assert bsum.max() == 1.0  # the overlap does clip somewhere
    np.testing.assert_allclose(cp.weight_field(), bsum, rtol=RTOL, atol=1e-15)
    us_got = np.zeros((3, cp.cov_index.size))
    us_got[:, cp.cov_node[:cp.n_cov]] = cp.cov_us[:, :cp.n_cov]
    np.testing.assert_allclose(us_got.reshape(us.shape), us, rtol=RTOL, atol=1e-15)
    for p in range(3):
        np.testing.assert_allclose(_dense(cp, p, cp.entry_b), bs[p], rtol=RTOL, atol=1e-15)


@pytest.mark.parametrize("weighting", imb.WEIGHTINGS)
def test_velocity_only_update_equals_full_state(weighting):
    """Moves below the re-map tolerance refresh only u_s (node_solid_velocity); the result
    must be that of the full recomputation (node_weights first) on the same footprints,
    shared nodes (the clipped overlap of _particles) included."""
    pos, radii, vel, omg = _particles()
    cp = imb.IMBCoupling(SHAPE, 0.7, weighting=weighting, subcells=4, remap_tolerance=0.1)
    cp.set_particles(pos, radii, vel, omg)
    rng = np.random.default_rng(7)
    new_pos = pos + 0.03 * rng.standard_normal(pos.shape)
    new_vel = vel + 0.01 * rng.standard_normal(vel.shape)
    new_omg = omg + 0.01 * rng.standard_normal(omg.shape)
    assert cp.update_particles(new_pos, new_vel, new_omg) == 0  # no re-map
    got_node, got_cov = cp.node_us.copy(), cp.cov_us[:, :cp.n_cov].copy()
    b_before = cp.node_b.copy()
    cp._update_state()  # the full recomputation on the same footprints
    np.testing.assert_array_equal(cp.node_b, b_before)
    # both paths end in the same node_solid_velocity on the same B_d: bit-identical
    np.testing.assert_array_equal(got_node, cp.node_us)
    np.testing.assert_array_equal(got_cov, cp.cov_us[:, :cp.n_cov])
    assert np.abs(got_node).max() > 0.0


def test_shared_nodes_follow_remaps():
    """Two rotating spheres driven together by re-maps: the nodes they share appear and
    grow in number (the contiguous shared-node table regrows); u_s at every covered node
    stays the reference's B-weighted mean, shared nodes included."""
    radii = np.array([2.2, 1.8])
    vel = np.array([[0.01, -0.02, 0.005], [-0.015, 0.01, 0.02]])
    omg = np.array([[0.01, 0.02, -0.03], [-0.02, 0.01, 0.015]])
    cp = imb.IMBCoupling(SHAPE, 0.7, subcells=4)
    counts = []
    for gap in (1.0, 0.4, -0.3, -1.0, -1.8):  # centre distance minus the radii sum
        pos = np.array([[6.1, 6.3, 6.2], [6.1 + radii.sum() + gap, 6.6, 6.0]])
        if not counts:
            cp.set_particles(pos, radii, vel, omg)
        else:
            assert cp.update_particles(pos, vel, omg) > 0  # tolerance 0: a re-map
        counts.append(cp.n_shared)
        feps = [_dense(cp, p, cp.entry_eps) for p in range(2)]
        _, us, _ = imb.node_solid_state_reference(feps, cp.positions, vel, omg, SHAPE,
                                                  cp.periodic, 0.7, cp.weighting)
        got = np.zeros((3, cp.cov_index.size))
        got[:, cp.cov_node[:cp.n_cov]] = cp.cov_us[:, :cp.n_cov]
        # same arithmetic in another order (reference in NumPy): round-off only (RTOL);
        # atol 1e-15 for components that are 0 in one and a round-off residue in the other
        np.testing.assert_allclose(got.reshape(us.shape), us, rtol=RTOL, atol=1e-15)
    assert counts[0] == 0 and counts[-1] > counts[2] > 0, counts


@pytest.mark.parametrize("operator", imb.OPERATORS)
@pytest.mark.parametrize("periodic", [(True, True, True), (False, True, False)])
def test_stream_collide_matches_reference(operator, periodic):
    rng = np.random.default_rng(3)
    pos, radii, vel, omg = _particles()
    cp = imb.IMBCoupling(SHAPE, 0.9, periodic=periodic, operator=operator, subcells=4,
                          record_momentum=True)
    cp.set_particles(pos, radii, vel, omg)
    rho = 1.0 + 0.01 * rng.standard_normal(SHAPE)
    u = 0.02 * rng.standard_normal((3,) + SHAPE)
    f = equilibrium(rho, u) * (1.0 + 0.01 * rng.standard_normal((15,) + SHAPE))
    g = np.empty_like(f)
    accel = (1e-4, -2e-4, 3e-4)
    cp.step(f, g, accel)
    bsum = cp.weight_field()
    us = np.zeros((3, cp.cov_index.size))
    us[:, cp.cov_node[:cp.n_cov]] = cp.cov_us[:, :cp.n_cov]
    ref, mom = imb.stream_collide_imb_reference(f, 0.9, accel, periodic, bsum,
                                                us.reshape((3,) + SHAPE), operator)
    np.testing.assert_allclose(g, ref, rtol=RTOL, atol=1e-15)
    mom_got = np.zeros((3, cp.cov_index.size))
    mom_got[:, cp.cov_node[:cp.n_cov]] = cp.momentum_exchange()
    covered = (bsum > 0).ravel()
    np.testing.assert_allclose(mom_got[:, covered], mom.reshape(3, -1)[:, covered],
                               rtol=1e-10, atol=1e-15)
    # force and torque kernel against its reference
    bs = [_dense(cp, p, cp.entry_b) for p in range(3)]
    force, torque = imb.particle_force_torque_reference(bs, mom, pos, SHAPE, periodic)
    np.testing.assert_allclose(cp.force, force, rtol=1e-10, atol=1e-16)
    np.testing.assert_allclose(cp.torque, torque, rtol=1e-10, atol=1e-16)


def test_pull_reference_is_periodic_roll():
    # the reference itself: periodic pull equals np.roll by +c_q
    rng = np.random.default_rng(0)
    f = rng.random((15,) + SHAPE)
    out = imb.pull_reference(f, (True, True, True))
    for q in range(15):
        rolled = np.roll(f[q], shift=(C[q, 2], C[q, 1], C[q, 0]), axis=(0, 1, 2))
        np.testing.assert_array_equal(out[q], rolled)


@pytest.mark.parametrize("operator", imb.OPERATORS)
@pytest.mark.parametrize("weighting", imb.WEIGHTINGS)
def test_momentum_exchange_balances(operator, weighting):
    """Closed periodic box: fluid momentum change + particle impulse = body-force impulse."""
    shape = (10, 11, 12)
    rng = np.random.default_rng(1)
    cp = imb.IMBCoupling(shape, 0.75, operator=operator, weighting=weighting, subcells=4)
    pos = np.array([[3.2, 4.1, 5.0], [8.9, 6.3, 4.4], [11.5, 9.8, 1.2]])
    vel = 0.01 * rng.standard_normal((3, 3))
    omg = 0.002 * rng.standard_normal((3, 3))
    cp.set_particles(pos, [2.1, 1.6, 2.4], vel, omg)
    f = equilibrium(np.ones(shape), np.zeros((3,) + shape))
    g = np.empty_like(f)
    accel = np.array([2e-5, 0.0, -1e-5])
    cfl = C.astype(float)
    p0 = np.einsum("qd,qzyx->d", cfl, f)
    impulse = np.zeros(3)
    body = np.zeros(3)
    for _ in range(40):
        rho = imb.pull_reference(f, cp.periodic).sum(axis=0)  # the density Eq. 14 sees
        body += accel * ((1.0 - cp.weight_field()) * rho).sum()
        cp.step(f, g, accel)
        impulse += cp.force.sum(axis=0)
        f, g = g, f
        pos = pos + vel
        cp.update_particles(pos, vel, omg)
    p1 = np.einsum("qd,qzyx->d", cfl, f)
    # Each step changes the fluid momentum by sum B Omega c + sum (1-B) G exactly; the
    # only error is float64 summation over ~1e3 nodes of O(1) populations: 1e-12.
    np.testing.assert_allclose(p1 - p0 + impulse, body, rtol=0, atol=1e-12)
    assert np.abs(impulse).max() > 1e-4  # the particles did exchange momentum


@pytest.mark.parametrize("operator", imb.OPERATORS)
def test_no_force_at_rest_and_in_uniform_flow(operator):
    shape = (12, 12, 12)
    for u0 in ((0.0, 0.0, 0.0), (0.03, -0.01, 0.02)):
        cp = imb.IMBCoupling(shape, 0.8, operator=operator)
        cp.set_particles([[5.3, 6.1, 6.7], [2.0, 2.5, 9.1]], [2.6, 1.4],
                         velocities=[u0, u0])
        u = np.broadcast_to(np.asarray(u0)[:, None, None, None], (3,) + shape).copy()
        f = equilibrium(np.ones(shape), u)
        g = np.empty_like(f)
        for _ in range(5):
            cp.step(f, g)
            f, g = g, f
        # f = f^eq(u_s) everywhere makes every term of Eqs. 17-19 cancel exactly; what is
        # left is round-off of O(1) populations.
        assert np.abs(cp.force).max() < 1e-14
        assert np.abs(cp.torque).max() < 1e-13


def test_remap_only_moved_particles():
    cp = imb.IMBCoupling((12, 12, 12), 0.8, remap_tolerance=0.05)
    pos = np.array([[4.0, 4.0, 4.0], [8.0, 8.0, 8.0]])
    cp.set_particles(pos, [2.0, 2.0])
    zeros = np.zeros((2, 3))
    assert cp.update_particles(pos + [[0.01, 0, 0], [0, 0, 0]], zeros, zeros) == 0
    new = pos + [[0.3, 0.0, 0.0], [0.0, 0.0, 0.0]]
    assert cp.update_particles(new, zeros, zeros) == 1
    fresh = imb.IMBCoupling((12, 12, 12), 0.8)
    fresh.set_particles(new, [2.0, 2.0])
    np.testing.assert_array_equal(cp.solid_fraction_field(), fresh.solid_fraction_field())
    # crossing the periodic face by a tiny step is a small move (minimum image)
    edge = np.array([[11.999, 4.0, 4.0], [8.0, 8.0, 8.0]])
    cp.set_particles(edge, [2.0, 2.0])
    assert cp.update_particles(edge + [[0.002, 0, 0], [0, 0, 0]], zeros, zeros) == 0


def test_remap_batches_the_particles_that_moved_most():
    # A re-map pass is due once one centre moved more than the tolerance (0.05); it then
    # takes every particle that moved more than REMAP_BATCH_FRACTION of it too.
    tol = 0.05
    batch = imb.REMAP_BATCH_FRACTION * tol
    cp = imb.IMBCoupling((12, 12, 24), 0.8, remap_tolerance=tol)
    pos = np.array([[4.0, 4.0, 4.0], [10.0, 8.0, 8.0], [16.0, 4.0, 8.0], [21.0, 8.0, 4.0]])
    cp.set_particles(pos, [2.0, 2.0, 2.0, 2.0])
    zeros = np.zeros((4, 3))
    moves = np.array([[0.8 * tol, 0, 0], [0, 1.2 * batch, 0], [0, 0, 0.8 * batch],
                      [0, 0, 0]])
    assert cp.update_particles(pos + moves, zeros, zeros) == 0  # none beyond tol yet
    moves[0, 0] = 1.2 * tol
    new = pos + moves
    # the first two moved beyond batch (one beyond tol); the other two stay
    assert cp.update_particles(new, zeros, zeros) == 2
    np.testing.assert_array_equal(cp._mapped[:2], new[:2])
    np.testing.assert_array_equal(cp._mapped[2:], pos[2:])
    fresh = imb.IMBCoupling((12, 12, 24), 0.8)
    fresh.set_particles(np.vstack([new[:2], pos[2:]]), [2.0, 2.0, 2.0, 2.0])
    np.testing.assert_array_equal(cp.solid_fraction_field(), fresh.solid_fraction_field())


def test_rotation_enters_solid_velocity():
    cp = imb.IMBCoupling((12, 12, 12), 0.8)
    cp.set_particles([[6.0, 6.0, 6.0]], [3.0], omegas=[[0.0, 0.0, 0.01]])
    node = cp.cov_node[:cp.n_cov]
    i = node % 12
    j = (node // 12) % 12
    # u_s = omega x r = 0.01 (-(y - 6), x - 6, 0)
    np.testing.assert_allclose(cp.cov_us[0, :cp.n_cov], -0.01 * (j + 0.5 - 6.0), atol=1e-15)
    np.testing.assert_allclose(cp.cov_us[1, :cp.n_cov], 0.01 * (i + 0.5 - 6.0), atol=1e-15)


def test_si_conversion_and_ids():
    cp = imb.IMBCoupling((8, 8, 8), 0.8)
    cp.set_particles([[4.0, 4.0, 4.0]], [1.5], ids=[42])
    cp.force[0] = (1.0, 2.0, 3.0)
    cp.torque[0] = (0.5, 0.0, 0.0)
    ids, f_si, t_si = cp.forces_si(dx_m=1e-4, dt_s=1e-5, density_kg_m3=1000.0)
    assert ids.tolist() == [42]
    np.testing.assert_allclose(f_si[0], np.array([1.0, 2.0, 3.0]) * 1000.0 * 1e-16 / 1e-10)
    np.testing.assert_allclose(t_si[0, 0], 0.5 * 1000.0 * 1e-20 / 1e-10)
    assert cp.force_of(42)[0][1] == 2.0
    with pytest.raises(ValueError, match="particle_id"):
        cp.force_of(7)


@pytest.mark.parametrize("kwargs, match", [
    ({"weighting": "eps"}, "weighting must be one of"),
    ({"operator": "bb"}, "operator must be one of"),
    ({"solid_fraction": "exact"}, "solid_fraction must be one of"),
    ({"subcells": 0}, "subcells"),
    ({"remap_tolerance": -1.0}, "remap_tolerance"),
])
def test_bad_options_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        imb.IMBCoupling((8, 8, 8), 0.8, **kwargs)


def test_bad_input_raises_before_work():
    with pytest.raises(ValueError, match="tau"):
        imb.IMBCoupling((8, 8, 8), 0.5)
    with pytest.raises(TypeError, match="operator"):
        imb.IMBCoupling((8, 8, 8), 0.8, operator=1)
    cp = imb.IMBCoupling((8, 8, 8), 0.8)
    with pytest.raises(ValueError, match="positions"):
        cp.set_particles(np.zeros((2, 2)), [1.0, 1.0])
    with pytest.raises(ValueError, match="radii"):
        cp.set_particles(np.zeros((2, 3)), [1.0])
    with pytest.raises(ValueError, match="ceil\\(2 r\\) \\+ 1"):
        cp.set_particles(np.zeros((1, 3)), [3.6])
    with pytest.raises(ValueError, match="unique"):
        cp.set_particles(np.zeros((2, 3)), [1.0, 1.0], ids=[3, 3])
    f = np.zeros((15, 8, 8, 8))
    with pytest.raises(ValueError, match="f_dst"):
        cp.step(f, np.zeros((15, 8, 8, 7)))
    with pytest.raises(ValueError, match="distinct"):
        cp.step(f, f)
    with pytest.raises(ValueError, match="accel"):
        cp.step(f, np.zeros_like(f), accel=(1.0, 2.0))


def _random_state(shape, seed=3, dtype=np.float64):
    rng = np.random.default_rng(seed)
    rho = 1.0 + 0.01 * rng.standard_normal(shape)
    u = 0.02 * rng.standard_normal((3,) + shape)
    f = equilibrium(rho, u) * (1.0 + 0.01 * rng.standard_normal((15,) + shape))
    return f.astype(dtype)


@pytest.mark.parametrize("operator", imb.OPERATORS)
@pytest.mark.parametrize("periodic", [(True, True, True), (False, True, False)])
def test_rows_kernel_matches_fused_kernel(operator, periodic):
    """The default row kernel against the scalar fused kernel it replaces."""
    pos, radii, vel, omg = _particles()
    f = _random_state(SHAPE)
    out = {}
    for kernel in imb.KERNELS:
        cp = imb.IMBCoupling(SHAPE, 0.9, periodic=periodic, operator=operator, subcells=4,
                             kernel=kernel, record_momentum=True)
        cp.set_particles(pos, radii, vel, omg)
        g = np.empty_like(f)
        cp.step(f, g, (1e-4, -2e-4, 3e-4))
        out[kernel] = (g, cp.momentum_exchange(), cp.force.copy(), cp.torque.copy())
    # same arithmetic in another order (float64): round-off of O(1) populations
    for a, b in zip(out["rows"], out["fused"]):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-14)


def _wall_mask():
    """A rough wall: the bottom z layer, a bump on it and a pillar through the domain."""
    solid = np.zeros(SHAPE, dtype=np.uint8)
    solid[0] = 1
    solid[1, 2:5, 3:6] = 1
    solid[:, 6, 7] = 1
    return solid


@pytest.mark.parametrize("operator", imb.OPERATORS)
def test_wall_mask_matches_reference(operator):
    """A particle touching a voxel wall (and overlapping a wall node) vs the reference."""
    solid = _wall_mask()
    pos = np.array([[4.3, 3.6, 2.9], [7.2, 5.5, 4.0]])
    radii = np.array([1.8, 1.2])
    vel = np.array([[0.01, 0.0, -0.005], [0.0, -0.01, 0.0]])
    omg = np.array([[0.0, 0.003, 0.0], [0.002, 0.0, 0.0]])
    cp = imb.IMBCoupling(SHAPE, 0.8, operator=operator, solid=solid, subcells=4)
    cp.set_particles(pos, radii, vel, omg)
    assert (solid.reshape(-1)[cp.cov_node[:cp.n_cov]] != 0).any()  # covers a wall node
    f = _random_state(SHAPE, seed=5)
    g = np.empty_like(f)
    accel = (2e-4, 0.0, -1e-4)
    cp.step(f, g, accel)
    us = np.zeros((3, cp.cov_index.size))
    us[:, cp.cov_node[:cp.n_cov]] = cp.cov_us[:, :cp.n_cov]
    ref, mom = imb.stream_collide_imb_reference(f, 0.8, accel, cp.periodic, cp.weight_field(),
                                                us.reshape((3,) + SHAPE), operator, solid)
    np.testing.assert_allclose(g, ref, rtol=0, atol=1e-14)  # float64 round-off
    bs = [_dense(cp, p, cp.entry_b) for p in range(2)]
    force, torque = imb.particle_force_torque_reference(bs, mom, pos, SHAPE, cp.periodic)
    np.testing.assert_allclose(cp.force, force, rtol=1e-10, atol=1e-16)
    np.testing.assert_allclose(cp.torque, torque, rtol=1e-10, atol=1e-16)


def test_wall_mask_layers_equal_domain_face_walls():
    """Solid layers at both z ends of a periodic-z box act exactly like the non-periodic
    z faces of the box between them (fused reference kernel), with a particle at the wall."""
    inner = (6, 8, 9)
    shape = (inner[0] + 2,) + inner[1:]
    solid = np.zeros(shape, dtype=np.uint8)
    solid[0] = solid[-1] = 1
    pos = np.array([[4.2, 3.9, 1.6]])
    walls = imb.IMBCoupling(shape, 0.7, solid=solid, subcells=4)
    walls.set_particles(pos + [0.0, 0.0, 1.0], [1.9], [[0.01, 0.0, 0.0]])
    faces = imb.IMBCoupling(inner, 0.7, periodic=(True, True, False), subcells=4,
                            kernel="fused")
    faces.set_particles(pos, [1.9], [[0.01, 0.0, 0.0]])
    f_in = _random_state(inner, seed=7)
    f = np.empty((15,) + shape)
    f[:, 1:-1] = f_in
    f[:, 0] = f[:, -1] = W[:, None, None]
    g, g_in = np.empty_like(f), np.empty_like(f_in)
    for _ in range(6):
        walls.step(f, g, (1e-4, 0.0, 0.0))
        faces.step(f_in, g_in, (1e-4, 0.0, 0.0))
        f, g, f_in, g_in = g, f, g_in, f_in
    np.testing.assert_allclose(f[:, 1:-1], f_in, rtol=0, atol=1e-13)  # float64 round-off
    np.testing.assert_allclose(walls.force, faces.force, rtol=1e-10, atol=1e-16)
    np.testing.assert_allclose(walls.torque, faces.torque, rtol=1e-10, atol=1e-16)


@pytest.mark.slow  # compiles the float32 IMB kernels: minutes cold
def test_float32_forces_agree_with_float64():
    """float32 populations: forces within float32 precision of the float64 run."""
    shape = (12, 12, 12)
    pos = np.array([[5.3, 6.1, 6.7], [2.0, 2.5, 9.1]])
    u0 = np.zeros((3,) + shape)
    u0[0] = 0.02
    forces = {}
    for dtype in (np.float64, np.float32):
        cp = imb.IMBCoupling(shape, 0.8, dtype=dtype, subcells=4)
        cp.set_particles(pos, [2.6, 1.4], [[0.0, 0.0, 0.0], [0.0, 0.01, 0.0]])
        f = equilibrium(np.ones(shape), u0).astype(dtype)
        g = np.empty_like(f)
        for _ in range(20):
            cp.step(f, g, (1e-5, 0.0, 0.0))
            f, g = g, f
        forces[dtype] = cp.force.copy()
    scale = np.abs(forces[np.float64]).max()
    assert scale > 1e-3  # the flow past the particles does exert a force
    # Each float32 population carries a relative round-off of 2^-24 = 6e-8 per step; the
    # force sums ~100 node terms of populations O(0.1) over 20 steps of accumulated
    # state error, so 1e-4 of the force (~1e3 eps32) bounds it; a float64 accumulation
    # lost to float32 would be off by far more (~1e-3 of a population per node).
    np.testing.assert_allclose(forces[np.float32], forces[np.float64], rtol=0,
                               atol=1e-4 * scale)


def test_footprint_random_spheres_match_reference():
    """Corner test + row counting of the sub-cells equal sampling every sub-point."""
    rng = np.random.default_rng(11)
    shape = (16, 16, 16)
    for _ in range(40):
        center = rng.uniform(0.0, 16.0, 3)
        radius = rng.uniform(0.3, 4.0)
        n_sub = int(rng.integers(1, 10))
        cap = imb.footprint_capacity(radius)
        node = np.zeros(cap, dtype=np.int64)
        eps = np.zeros(cap)
        n = imb.sphere_footprint(tuple(center), radius, (16, 16, 16, True, True, True), 0,
                                 n_sub, node, eps)
        got = np.zeros(16**3)
        got[node[:n]] = eps[:n]
        ref = imb.sphere_footprint_reference(center, radius, shape, (True,) * 3, 0, n_sub)
        # the counts agree exactly; count * (1/n)^3 vs count / n^3 differ by rounding
        np.testing.assert_allclose(got.reshape(shape), ref, rtol=0, atol=1e-15)


def test_entry_slots_tile_in_spatial_order():
    """Slots are laid out in the spatial order of the centres (not the particle order),
    disjoint, of footprint_capacity entries each, and owned by their particle."""
    rng = np.random.default_rng(5)
    n = 40
    pos = rng.uniform(0.0, 12.0, (n, 3))
    radii = rng.uniform(0.6, 2.4, n)
    cp = imb.IMBCoupling((12, 12, 12), 0.8)
    cp.set_particles(pos, radii)
    caps = np.array([imb.footprint_capacity(r) for r in radii])
    by_start = np.argsort(cp.offsets[:n])
    np.testing.assert_array_equal(by_start, imb.spatial_order(cp.positions))
    ends = cp.offsets[by_start] + caps[by_start]
    np.testing.assert_array_equal(cp.offsets[by_start][1:], ends[:-1])
    assert cp.offsets[by_start[0]] == 0 and ends[-1] == cp.offsets[n] == cp.entry_b.size
    for p in range(n):
        s = cp.offsets[p]
        assert (cp.entry_owner[s:s + caps[p]] == p).all()
        assert cp.counts[p] <= caps[p]


def test_covered_table_matches_reference():
    pos, radii, vel, omg = _particles()
    cp = imb.IMBCoupling(SHAPE, 0.7, subcells=4)
    cp.set_particles(pos, radii, vel, omg)
    cp.update_particles(pos + 0.3, vel, omg)  # rebuild over an existing list
    nodes, entries = imb.build_covered_reference(cp.offsets, cp.counts, cp.entry_node)
    got = cp.cov_node[:cp.n_cov]
    np.testing.assert_array_equal(np.sort(got), nodes)
    for c, node in enumerate(got):
        mine = cp.cov_entry[cp.cov_start[c]:cp.cov_start[c + 1]]
        np.testing.assert_array_equal(np.sort(mine), entries[np.searchsorted(nodes, node)])
    flat = cp.cov_index.reshape(-1)
    assert (flat >= 0).sum() == cp.n_cov
    rows = np.unique(nodes // SHAPE[2])
    np.testing.assert_array_equal(np.flatnonzero(cp.row_cov.reshape(-1)), rows)
    # the shared nodes: those covered by more than one entry, in covered order
    shared = [c for c, node in enumerate(got) if entries[np.searchsorted(nodes, node)].size > 1]
    assert len(shared) > 0  # _particles overlap
    np.testing.assert_array_equal(cp.cov_shared[:cp.n_shared], shared)
    assert np.count_nonzero(cp.node_b) == np.count_nonzero(cp.weight_field())


def _check_segments(cp):
    """Every entry in exactly one row segment: consecutive nodes of one row, no wrap."""
    nz, ny, nx = cp.shape
    seen = np.zeros(cp.offsets[-1], dtype=int)
    order = cp._slot_order
    slot_of = {}
    for w, p in enumerate(order):
        for slot in range(cp.part_seg_start[w], cp.part_seg_start[w + 1]):
            slot_of[slot] = p
    assert cp.part_seg_start[-1] == cp.n_seg
    for row in range(nz * ny):
        for s in range(cp.row_seg_start[row], cp.row_seg_start[row + 1]):
            i0, n, e0 = cp.seg_i0[s], cp.seg_len[s], cp.seg_e0[s]
            assert n >= 1 and 0 <= i0 and i0 + n <= nx  # no wrap inside a segment
            np.testing.assert_array_equal(cp.entry_node[e0:e0 + n],
                                          row * nx + i0 + np.arange(n))
            np.testing.assert_array_equal(cp.seg_b[cp.seg_b0[s]:cp.seg_b0[s] + n],
                                          cp.entry_b[e0:e0 + n])
            p = slot_of[cp.seg_slot[s]]
            assert cp.offsets[p] <= e0 and e0 + n <= cp.offsets[p] + cp.counts[p]
            np.testing.assert_array_equal(cp.part_ijk[:, cp.seg_slot[s]],
                                          [i0, row % ny, row // ny])
            seen[e0:e0 + n] += 1
    assert cp.row_seg_start[-1] == cp.n_seg
    for p in range(cp.counts.size):
        s = cp.offsets[p]
        assert (seen[s:s + cp.counts[p]] == 1).all()
        assert (seen[s + cp.counts[p]:cp.offsets[p] + imb.footprint_capacity(
            cp.radii[p])] == 0).all()


def test_row_segments_cover_every_entry_once():
    rng = np.random.default_rng(11)
    n = 30
    pos = rng.uniform(0.0, 12.0, (n, 3))
    pos[0] = [0.3, 5.0, 6.0]  # its rows wrap round the periodic x face: two segments
    radii = rng.uniform(0.6, 2.4, n)
    cp = imb.IMBCoupling((12, 11, 12), 0.8, subcells=4)
    cp.set_particles(pos, radii)
    _check_segments(cp)
    w0 = int(np.flatnonzero(cp._slot_order == 0)[0])
    slots = range(cp.part_seg_start[w0], cp.part_seg_start[w0 + 1])
    rows = [tuple(cp.part_ijk[1:, w]) for w in slots]
    assert len(rows) > len(set(rows))  # some row of particle 0 holds two segments
    cp.update_particles(pos + rng.uniform(-0.6, 0.6, pos.shape), np.zeros((n, 3)),
                        np.zeros((n, 3)))  # rebuilt after a re-map
    _check_segments(cp)


def test_row_segment_capacity_grows():
    pos, radii, vel, omg = _particles()
    cp = imb.IMBCoupling(SHAPE, 0.9, subcells=4)
    cp.set_particles(pos, radii, vel, omg)
    f = _random_state(SHAPE)
    cp.step(f, np.empty_like(f))
    want = cp.force.copy(), cp.torque.copy()
    cp._alloc_segments(1)  # too small: the build reports the size and is redone
    cp._build_segments()
    assert cp.seg_len.size == cp.n_seg > 1
    cp._update_state()
    _check_segments(cp)
    cp.step(f, np.empty_like(f))
    np.testing.assert_array_equal(cp.force, want[0])
    np.testing.assert_array_equal(cp.torque, want[1])


def test_forces_do_not_depend_on_thread_count():
    """Each segment's sums and each particle's sum over its segments have a fixed order."""
    import numba

    pos, radii, vel, omg = _particles()
    cp = imb.IMBCoupling(SHAPE, 0.9, subcells=4)
    cp.set_particles(pos, radii, vel, omg)
    f = _random_state(SHAPE)
    threads = numba.get_num_threads()
    out = []
    try:
        for n in sorted({1, threads}):
            numba.set_num_threads(n)
            cp.step(f, np.empty_like(f), (1e-4, 0.0, 0.0))
            out.append((cp.force.copy(), cp.torque.copy()))
    finally:
        numba.set_num_threads(threads)
    for force, torque in out[1:]:
        np.testing.assert_array_equal(force, out[0][0])
        np.testing.assert_array_equal(torque, out[0][1])


def test_momentum_exchange_needs_recording():
    cp = imb.IMBCoupling(SHAPE, 0.9, subcells=4)
    cp.set_particles([[4.0, 4.0, 3.5]], [1.5])
    f = _random_state(SHAPE)
    cp.step(f, np.empty_like(f))
    with pytest.raises(RuntimeError, match="record_momentum=True"):
        cp.momentum_exchange()
    assert cp.node_mom.size == 3  # no grid-sized array for a record nobody keeps
    rec = imb.IMBCoupling(SHAPE, 0.9, subcells=4, record_momentum=True)
    rec.set_particles([[4.0, 4.0, 3.5]], [1.5])
    rec.step(f, np.empty_like(f))
    assert rec.node_mom.shape == (3,) + SHAPE and rec.momentum_exchange().shape[0] == 3
    # the record does not change the step: same forces either way
    np.testing.assert_array_equal(rec.force, cp.force)
    with pytest.raises(TypeError, match="record_momentum must be True or False"):
        imb.IMBCoupling(SHAPE, 0.9, record_momentum="yes")


def test_from_solver_takes_mask_and_dtype():
    from lbm.solver import LBMSolver

    solid = _wall_mask()
    fl = LBMSolver(SHAPE, 0.8, solid=solid, dtype=np.float32)
    cp = imb.IMBCoupling.from_solver(fl, operator="sp")
    assert cp.dtype == np.float32 and cp.operator == "sp"
    np.testing.assert_array_equal(cp.solid, solid)
    cp.set_particles([[4.0, 4.0, 4.0]], [1.5])
    cp.step(fl.f, fl.f_next)
    fl.swap()
    assert np.isfinite(fl.f).all()


@pytest.mark.parametrize("kwargs, exc, match", [
    ({"kernel": "fast"}, ValueError, "kernel must be one of"),
    ({"dtype": np.float16}, ValueError, "dtype must be one of"),
    ({"solid": np.zeros((8, 8, 7))}, ValueError, "solid must have shape"),
    ({"solid": [[0]]}, TypeError, "solid must be a numpy array"),
    ({"solid": np.full((8, 8, 8), 2)}, ValueError, "only 0"),
    ({"kernel": "fused", "dtype": np.float32}, ValueError, "kernel 'fused'"),
])
def test_bad_kernel_options_raise(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        imb.IMBCoupling((8, 8, 8), 0.8, **kwargs)


def test_dtype_mismatch_raises():
    cp = imb.IMBCoupling((8, 8, 8), 0.8, dtype=np.float32)
    f = np.zeros((15, 8, 8, 8))
    with pytest.raises(ValueError, match="float32"):
        cp.step(f, np.zeros_like(f))
