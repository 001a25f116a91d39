"""Unit tests of the D3Q15 solver: kernels against the NumPy reference, conservation, input."""

from __future__ import annotations

import json
import statistics

import numpy as np
import pytest

from lbm.forcing import FORCING_SCHEMES, guo_source, strack_cook_source
from lbm.lattice import C, W, check_identities
from lbm.reference import collide_reference, reference_step
from lbm.solver import LBMHealthError, LBMSolver
from lbm.units import LatticeUnits, check_mach

SHAPE = (6, 7, 8)


def _solid() -> np.ndarray:
    solid = np.zeros(SHAPE, dtype=np.uint8)
    solid[2:4, 3, 2:5] = 1  # an obstacle inside the domain
    return solid


def _random_state(solver: LBMSolver, seed: int = 1) -> None:
    rng = np.random.default_rng(seed)
    u = 0.02 * rng.standard_normal((3,) + solver.shape)
    rho = 1.0 + 0.01 * rng.standard_normal(solver.shape)
    solver.initialize(rho, u)


def test_lattice_identities():
    check_identities()  # raises on violation
    # sum_q (G.c_q) c_q = 10 G on D3Q15: the Strack & Cook coefficient A = rho/10
    g = np.array([0.3, -0.2, 0.7])
    assert np.allclose(((C @ g)[:, None] * C).sum(axis=0), 10.0 * g, atol=1e-15)


@pytest.mark.parametrize("forcing", FORCING_SCHEMES)
def test_forcing_terms_add_mass_zero_and_momentum_rho_g(forcing):
    rng = np.random.default_rng(3)
    rho = 1.0 + 0.1 * rng.random((2, 3, 4))
    u = 0.05 * rng.standard_normal((3, 2, 3, 4))
    g = np.array([1e-3, -2e-3, 5e-4])
    s = strack_cook_source(rho, g) if forcing == "strack_cook" else guo_source(rho, u, g, 1.0)
    # tau = 1 makes Guo's prefactor 1/2, so Guo's first moment is F/2; Strack & Cook's is F
    factor = 1.0 if forcing == "strack_cook" else 0.5
    assert np.abs(s.sum(axis=0)).max() < 1e-18  # mass: exact up to round-off of 1e-4 terms
    mom = np.einsum("qd,q...->d...", C.astype(float), s)
    assert np.allclose(mom, factor * rho[None] * g.reshape(3, 1, 1, 1), rtol=1e-13, atol=0)


@pytest.mark.parametrize("forcing", FORCING_SCHEMES)
def test_collision_conserves_mass_and_adds_exactly_the_force(forcing):
    rng = np.random.default_rng(4)
    f = W.reshape(-1, 1, 1, 1) * (1.0 + 0.05 * rng.random((15, 3, 3, 3)))
    g = np.array([2e-4, 0.0, -1e-4])
    out = collide_reference(f, 0.7, g, forcing)
    rho = f.sum(axis=0)
    # round-off: sums of 15 O(0.1) numbers in float64 -> ~1e-16 per node
    assert np.abs(out.sum(axis=0) - rho).max() < 1e-15
    dm = np.einsum("qd,q...->d...", C.astype(float), out - f)
    assert np.abs(dm - rho[None] * g.reshape(3, 1, 1, 1)).max() < 1e-16
    out0 = collide_reference(f, 0.7, np.zeros(3), forcing)
    dm0 = np.einsum("qd,q...->d...", C.astype(float), out0 - f)
    assert np.abs(dm0).max() < 1e-16


@pytest.mark.parametrize("forcing", FORCING_SCHEMES)
@pytest.mark.parametrize("periodic", [(True, True, True), (True, False, True),
                                      (False, False, False)])
def test_fused_kernel_equals_numpy_reference(forcing, periodic):
    solid = _solid()
    s = LBMSolver(SHAPE, 0.7, periodic=periodic, solid=solid,
                  body_force=(1e-3, -2e-3, 5e-4), forcing=forcing)
    _random_state(s)
    f = s.f.copy()
    for _ in range(5):
        f = reference_step(f, solid, 0.7, s.body_force, forcing, periodic)
    s.step(5)
    # same operations in a different order (FMA contraction, factored sums): the
    # populations are O(0.1), so 5 steps of round-off stay below ~1e-15; 1e-14 is margin
    assert np.abs(s.f - f).max() < 1e-14


def test_threaded_and_serial_kernels_agree():
    from lbm.kernels import stream_collide_pull, stream_collide_pull_serial
    s = LBMSolver(SHAPE, 0.9, periodic=(False, True, True), solid=_solid(),
                  body_force=(0.0, 1e-4, 0.0), forcing="guo")
    _random_state(s)
    a, b = np.empty_like(s.f), np.empty_like(s.f)
    stream_collide_pull(s.f, a, s.solid, s.consts, *s.periodic, s.scratch)
    stream_collide_pull_serial(s.f, b, s.solid, s.consts, *s.periodic, s.scratch)
    assert np.array_equal(a, b)  # identical code, identical order per node


def test_initialize_round_trips_density_and_velocity():
    s = LBMSolver(SHAPE, 0.8, solid=_solid(), body_force=(1e-4, 0.0, 0.0))
    rng = np.random.default_rng(5)
    rho = 1.0 + 0.01 * rng.random(SHAPE)
    u = 0.01 * rng.standard_normal((3,) + SHAPE)
    s.initialize(rho, u)
    fluid = s.solid == 0
    # equilibrium + one collision reproduce rho, u to float64 round-off
    assert np.abs(s.density()[fluid] - rho[fluid]).max() < 1e-14
    assert np.abs(s.velocity()[:, fluid] - u[:, fluid]).max() < 1e-14
    assert (s.density()[~fluid] == 0).all() and (s.velocity()[:, ~fluid] == 0).all()


@pytest.mark.parametrize("forcing", FORCING_SCHEMES)
def test_uniform_body_force_momentum_grows_by_rho_g_per_step(forcing):
    g = np.array([1e-5, 2e-5, -3e-5])
    s = LBMSolver((4, 5, 6), 0.8, body_force=g, forcing=forcing)
    _random_state(s, seed=7)
    m0, mass = s.total_momentum(), s.total_mass()
    s.step(10)
    # exact per step in exact arithmetic; round-off of sums over 120 nodes ~ 1e-14
    assert np.abs(s.total_momentum() - m0 - 10 * mass * g).max() < 1e-13
    assert abs(s.total_mass() - mass) < 1e-12  # mass conserved to round-off


def test_walls_conserve_mass():
    s = LBMSolver(SHAPE, 0.6, periodic=False, solid=_solid(), body_force=(1e-4, 0, 0))
    _random_state(s, seed=8)
    mass = s.total_mass()
    s.step(20)
    # bounce-back returns every population to the fluid: only round-off (~1e-16 / node)
    assert abs(s.total_mass() - mass) < 1e-12


def test_float32_agrees_with_float64():
    kw = {"periodic": (True, False, True), "solid": _solid(), "body_force": (1e-4, 0, 0)}
    s64 = LBMSolver(SHAPE, 0.8, **kw)
    s32 = LBMSolver(SHAPE, 0.8, dtype=np.float32, **kw)
    _random_state(s64)
    _random_state(s32)
    s64.step(50)
    s32.step(50)
    assert s32.f.dtype == np.float32
    # float32 eps = 6e-8 on O(1) densities; 50 steps of rounding random-walk to ~1e-6
    assert np.abs(s32.density() - s64.density()).max() < 2e-6
    # velocities ~1e-2: absolute rounding of momentum ~1e-7 per step, damped by collision
    assert np.abs(s32.velocity() - s64.velocity()).max() < 2e-6


def test_custom_kernel_protocol():
    solid = _solid()
    s = LBMSolver(SHAPE, 0.7, solid=solid, body_force=(0, 0, 1e-4), forcing="guo")
    _random_state(s)
    ref = LBMSolver(SHAPE, 0.7, solid=solid, body_force=(0, 0, 1e-4), forcing="guo")
    ref.set_state(s.get_state())

    def kernel(f_src, f_dst):
        f_dst[...] = reference_step(f_src, solid, 0.7, s.body_force, "guo", s.periodic)

    s.step(3, kernel=kernel)
    ref.step(3)
    assert s.time_step == 3
    assert np.abs(s.f - ref.f).max() < 1e-14  # as the kernel/reference test


def test_health_check_names_the_step():
    s = LBMSolver((4, 4, 4), 0.8)
    s.step(2)
    assert s.check_health() < 1e-12
    s.f[3, 1, 1, 1] = np.nan
    with pytest.raises(LBMHealthError, match="step 2") as info:
        s.check_health()
    assert info.value.step == 2
    s.initialize()
    s.f[1, 0, 0, 0] += 0.5  # |u| ~ 0.5 > 0.3 c_s
    with pytest.raises(LBMHealthError, match="Mach"):
        s.check_health(7)


def test_health_stats_match_numpy():
    """The one-pass health reduction gives the figures of the moment fields: NaN count,
    non-positive density count, smallest density, largest |u|^2 over the fluid nodes."""
    from lbm.macroscopic import health_stats, moments_reference

    rng = np.random.default_rng(11)
    shape = (5, 6, 7)
    f = (W[:, None, None, None] * (1.0 + 0.05 * rng.standard_normal((15,) + shape)))
    solid = (rng.random(shape) < 0.2).astype(np.uint8)
    k_nan = np.argwhere(solid == 0)[0]
    f[:, k_nan[0], k_nan[1], k_nan[2]] = np.nan
    k_neg = np.argwhere(solid == 0)[5]
    f[:, k_neg[0], k_neg[1], k_neg[2]] *= -1.0  # rho < 0
    g = np.array([1e-4, -2e-4, 3e-4])
    out = np.empty((shape[0], 4))
    health_stats(f, solid, *g, out)
    rho, u = moments_reference(f, solid, g)
    fluid = solid == 0
    finite = np.isfinite(rho) & fluid
    assert out[:, 0].sum() == (fluid & ~np.isfinite(rho)).sum() == 1
    assert out[:, 1].sum() == (finite & (rho <= 0)).sum() == 1
    # same float64 sums in another order: round-off only
    np.testing.assert_allclose(out[:, 2].min(), rho[finite].min(), rtol=1e-14)
    ok = finite & (rho > 0)
    np.testing.assert_allclose(out[:, 3].max(), (u * u).sum(axis=0)[ok].max(), rtol=1e-12)
    s = LBMSolver(shape, 0.8, solid=solid)
    s.f[...] = f
    s.f[:, k_nan[0], k_nan[1], k_nan[2]] = W  # only the negative density is left
    with pytest.raises(LBMHealthError, match=r"density <= 0 \(min -.*\) at 1 fluid nodes"):
        s.check_health()


@pytest.mark.parametrize("kwargs, err, match", [
    ({"tau": 0.5}, ValueError, "tau must be > 1/2"),
    ({"tau": 0.4}, ValueError, "tau"),
    ({"forcing": "he"}, ValueError, "forcing must be one of"),
    ({"scheme": "aa_twist"}, ValueError, "scheme must be one of"),
    ({"dtype": np.int32}, ValueError, "dtype"),
    ({"periodic": (True, False)}, TypeError, "periodic"),
    ({"body_force": (1.0, 0.0)}, ValueError, "body_force"),
    ({"solid": np.zeros((2, 2, 2), bool)}, ValueError, "solid must have shape"),
    ({"solid": np.full((4, 4, 4), 2, np.uint8)}, ValueError, "only 0"),
    ({"mach_limit": -1.0}, ValueError, "mach_limit"),
])
def test_bad_input_raises_before_allocating(kwargs, err, match):
    args = {"tau": 0.8}
    args.update(kwargs)
    tau = args.pop("tau")
    with pytest.raises(err, match=match):
        LBMSolver((4, 4, 4), tau, **args)


def test_initialize_rejects_high_mach():
    s = LBMSolver((4, 4, 4), 0.8)
    u = np.zeros((3, 4, 4, 4))
    u[0] = 0.2  # Ma = 0.2 * sqrt(3) = 0.35 > 0.3
    with pytest.raises(ValueError, match="Mach number .* exceeds"):
        s.initialize(1.0, u)


def test_units_round_trip_and_checks():
    units = LatticeUnits.from_viscosity(dx_m=1e-4, kinematic_viscosity_m2_s=1e-6, tau=0.8,
                                        rho_kg_m3=1000.0)
    # Eq. 8: dt = (tau - 1/2) dx^2 / (3 nu) = 0.3 * 1e-8 / 3e-6 = 1e-3 s
    assert units.dt_s == pytest.approx(1e-3, rel=1e-14)
    assert units.tau(1e-6) == pytest.approx(0.8, rel=1e-14)
    assert units.viscosity_m2_s(0.8) == pytest.approx(1e-6, rel=1e-14)
    for q, scale in [("velocity", 0.1), ("acceleration", 100.0), ("force", 1e3 * 1e-16 / 1e-6),
                     ("torque", 1e3 * 1e-20 / 1e-6), ("force_density", 1e3 * 1e-4 / 1e-6),
                     ("pressure", 1e3 * 1e-8 / 1e-6), ("dynamic_viscosity", 1e3 * 1e-8 / 1e-3)]:
        assert units.scale(q) == pytest.approx(scale, rel=1e-12), q
        assert units.to_si(units.to_lattice(2.5, q), q) == pytest.approx(2.5, rel=1e-14)
    assert units.pressure_pa(1.0) == 0.0
    with pytest.raises(ValueError, match="quantity must be one of"):
        units.scale("speed")
    with pytest.raises(ValueError, match="tau must be > 1/2"):
        LatticeUnits.from_viscosity(1e-4, 1e-6, 0.5, 1000.0)
    with pytest.raises(ValueError, match="Mach"):
        units.check_velocity(0.1 * 0.2)  # 0.2 lattice: Ma = 0.35
    assert check_mach(0.1) == pytest.approx(0.1 * np.sqrt(3.0))
    with pytest.raises(ValueError, match="dx_m must be finite and > 0"):
        LatticeUnits(0.0, 1.0, 1.0)


def test_from_si_constructor():
    units = LatticeUnits(dx_m=1e-4, dt_s=1e-3, rho_kg_m3=1000.0)
    s = LBMSolver.from_si((4, 4, 4), units, 1e-6, body_acceleration_m_s2=(0.0, 0.0, -9.81))
    assert s.tau == pytest.approx(0.8)
    assert s.body_force[2] == pytest.approx(-9.81 * 1e-6 / 1e-4)


def test_resident_memory_per_cell():
    for dtype, size in ((np.float64, 8), (np.float32, 4)):
        s = LBMSolver((8, 8, 8), 0.8, dtype=dtype)
        assert s.bytes_per_cell <= 2 * 15 * size + 2
        assert s.f.ctypes.data % 64 == 0 and s.f_next.ctypes.data % 64 == 0


def test_in_place_bound_kernel_updates_every_value():
    from coupling.checks.bench_lbm import rmw15_in_place

    rng = np.random.default_rng(2)
    buf = rng.random((15, 3, 4, 5))
    want = 2.0 * buf
    rmw15_in_place(buf, 2.0)
    np.testing.assert_array_equal(buf, want)  # one exact multiplication per value


def test_bench_cli_json(capsys):
    from coupling.cli import main
    assert main(["bench", "lbm", "--sizes", "8", "--dtypes", "float64", "--repeats", "2",
                 "--seconds", "0.01", "--json"]) == 0
    records = json.loads(capsys.readouterr().out)
    assert [r["scheme"] for r in records] == ["two_array", "aa"]  # both schemes by default
    for r in records:
        for key in ("size", "dtype", "scheme", "threads", "mlups", "bound_mlups",
                    "fraction_of_bound", "own_bound", "own_bound_mlups",
                    "fraction_of_own_bound", "bytes_per_cell", "compile_s"):
            assert key in r
        # each fraction is the median of the per-repeat ratios against its own bound
        ratios = [m / b for m, b in zip(r["mlups_repeats"], r["own_bound_mlups_repeats"])]
        assert r["fraction_of_own_bound"] == statistics.median(ratios)
    two, aa = records
    # the two-array step moves the copy's traffic: its own bound is the copy bound
    assert two["own_bound"] == "copy15"
    assert two["own_bound_mlups_repeats"] == two["bound_mlups_repeats"]
    # the AA step updates one buffer in place: rated against the in-place pass
    assert aa["own_bound"] == "rmw15_in_place"
    # float64 populations + the uint8 mask: two buffers, or one for the AA pattern
    assert [r["bytes_per_cell"] for r in records] == [241.0, 121.0]
