"""Tests of the hydraulic-fracture slot: rough walls, STL, voxel mask, packing."""

from __future__ import annotations

import math
import subprocess

import numpy as np
import pytest

from coupling.fracture import (
    DEFAULT_PACKING_MATERIAL,
    FractureGeometry,
    check_packing_material,
    default_fracture_geometry,
    fluid_volume_m3,
    lattice_frame,
    load_packed_state,
    pack_fracture,
    read_stl,
    rough_surface,
    solid_mask,
    surface_triangles,
    wall_distances_m,
    write_surface_stl,
)
from liggghts_inputs import deck_path


def small_geometry(**overrides) -> FractureGeometry:
    kwargs = {"lx_m": 8e-4, "ly_m": 8e-4, "aperture_m": 4e-4, "amplitude_m": 2e-5,
              "correlation_m": 1.6e-4, "nx_surface": 16, "ny_surface": 16, "seed": 7}
    kwargs.update(overrides)
    return FractureGeometry(**kwargs)


# ---------------------------------------------------------------------------------------------
# rough surfaces
# ---------------------------------------------------------------------------------------------

def test_rough_surface_rms_equals_amplitude_and_mean_is_zero():
    h = rough_surface(64, 48, 1e-3, 7.5e-4, 3e-5, 1e-4, seed=3)
    assert h.shape == (48, 64)
    # scaled to the RMS exactly: only round-off remains
    assert math.isclose(float(np.sqrt(np.mean(h**2))), 3e-5, rel_tol=1e-12)
    assert abs(float(h.mean())) < 1e-12 * 3e-5


def test_rough_surface_seed_reproducible_and_seeds_differ():
    a = rough_surface(32, 32, 1e-3, 1e-3, 1e-5, 1e-4, seed=11)
    b = rough_surface(32, 32, 1e-3, 1e-3, 1e-5, 1e-4, seed=11)
    c = rough_surface(32, 32, 1e-3, 1e-3, 1e-5, 1e-4, seed=12)
    assert np.array_equal(a, b)
    # two independent fields: correlation coefficient ~ N(0, ~l/L); 0.9 is far outside that
    assert abs(np.corrcoef(a.ravel(), c.ravel())[0, 1]) < 0.9
    assert not np.allclose(a, c)


def test_rough_surface_is_periodic_and_gaussian_correlated():
    """Seam differences have the statistics of interior neighbour differences, and the mean
    autocorrelation at lag l is exp(-1)."""
    n, length, corr = 128, 1.0, 1.0 / 16.0  # lag 1 cell = l / 8
    seam, interior, rho_l = [], [], []
    lag = 8  # cells = one correlation length
    for seed in range(32):
        h = rough_surface(n, n, length, length, 1.0, corr, seed)
        seam.append(np.mean((h[:, 0] - h[:, -1]) ** 2))
        interior.append(np.mean(np.diff(h, axis=1) ** 2))
        rho_l.append(np.mean(h * np.roll(h, lag, axis=1)))  # unit RMS: the correlation
    ratio = np.mean(seam) / np.mean(interior)
    # A torus-stationary field gives ratio 1 within sampling error (2048 seam samples,
    # correlated over ~8 rows: 8 % one sigma, measured); a non-periodic field would give
    # 1 / (1 - exp(-1/64)) ~ 64.  0.25 is 3 sigma and still rules out any real seam.
    assert abs(ratio - 1.0) < 0.25
    # Gaussian spectrum -> autocorrelation exp(-r^2/l^2); ensemble of 32 fields of 16 x 16
    # correlation areas: one sigma 0.012 (measured spread of the 32), so 0.04 is ~3 sigma;
    # the periodic-image bias (exp(-15^2) terms) is negligible.
    assert abs(np.mean(rho_l) - math.exp(-1.0)) < 0.04


def test_flat_walls_when_amplitude_is_zero():
    g = small_geometry(amplitude_m=0.0)
    assert not g.lower_heights_m.any() and not g.upper_heights_m.any()
    assert g.min_gap_m == g.aperture_m


@pytest.mark.parametrize("rho", [0.0, 0.6, 1.0, -1.0])
def test_wall_correlation_is_exact(rho):
    g = small_geometry(wall_correlation=rho)
    lo, hi = g.lower_heights_m, g.upper_heights_m
    # the independent part is orthogonalised and rescaled: exact up to round-off
    assert math.isclose(float(np.sqrt(np.mean(hi**2))), g.amplitude_m, rel_tol=1e-12)
    assert abs(float(np.mean(hi))) < 1e-12 * g.amplitude_m
    assert abs(float(np.mean(lo * hi)) / g.amplitude_m**2 - rho) < 1e-12
    assert np.allclose(g.upper_z_m, g.aperture_m + hi, rtol=0, atol=0)


# ---------------------------------------------------------------------------------------------
# STL and the shared surface function
# ---------------------------------------------------------------------------------------------

def test_stl_round_trip_matches_height_field(tmp_path):
    g = small_geometry()
    lower, upper = g.write_stl(tmp_path)
    for path, z, fn, sign in ((lower, g.lower_z_m, g.lower_wall_z, 1.0),
                              (upper, g.upper_z_m, g.upper_wall_z, -1.0)):
        tri, normals = read_stl(path)
        assert tri.shape == (2 * 16 * 16, 3, 3)
        # 17 significant digits: the doubles come back bit for bit
        assert np.array_equal(tri, surface_triangles(z, g.lx_m, g.ly_m, normal_up=sign > 0))
        v = tri.reshape(-1, 3)
        # spans exactly the periodic cell
        assert v[:, 0].min() == 0.0 and v[:, 0].max() == g.lx_m
        assert v[:, 1].min() == 0.0 and v[:, 1].max() == g.ly_m
        # every vertex lies on the height field (vertex (j, i) -> z[j % ny, i % nx])
        i = np.rint(v[:, 0] / (g.lx_m / 16)).astype(int) % 16
        j = np.rint(v[:, 1] / (g.ly_m / 16)).astype(int) % 16
        assert np.array_equal(v[:, 2], z[j, i])
        # normals face the fluid
        assert np.all(sign * normals[:, 2] > 0)
        # the interpolation is linear on exactly these triangles
        rng = np.random.default_rng(0)
        w = rng.dirichlet([1.0, 1.0, 1.0], size=len(tri))
        p = np.einsum("tv,tvk->tk", w, tri)
        assert np.allclose(fn(p[:, 0], p[:, 1]), p[:, 2], rtol=0, atol=1e-15)
        # and periodic
        assert np.allclose(fn(p[:, 0] + g.lx_m, p[:, 1] - 2 * g.ly_m), p[:, 2],
                           rtol=0, atol=1e-15)


def test_fluid_volume_is_the_integral_over_the_triangles(tmp_path):
    g = small_geometry(wall_correlation=0.3)
    lower, upper = g.write_stl(tmp_path)

    def under(path):  # exact integral of a linear height over each triangle
        tri, _ = read_stl(path)
        e1 = tri[:, 1, :2] - tri[:, 0, :2]
        e2 = tri[:, 2, :2] - tri[:, 0, :2]
        area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
        return float(np.sum(area * tri[:, :, 2].mean(axis=1)))

    expected = under(upper) - under(lower)
    assert math.isclose(fluid_volume_m3(g), expected, rel_tol=1e-12)
    assert math.isclose(fluid_volume_m3(g), g.aperture_m * g.lx_m * g.ly_m, rel_tol=1e-12)


def test_wall_distance_is_exact_for_flat_and_bounded_for_rough_walls():
    flat = small_geometry(amplitude_m=0.0)
    pts = np.array([[1e-4, 2e-4, 5e-5], [7.9e-4, 0.0, 3.8e-4], [-3e-4, 9e-4, 2e-4]])
    lo, hi = wall_distances_m(flat, pts, reach_m=5e-4)
    assert np.allclose(lo, pts[:, 2], rtol=1e-14)
    assert np.allclose(hi, 4e-4 - pts[:, 2], rtol=1e-14)
    g = small_geometry()
    x = np.random.default_rng(1).uniform(0, 8e-4, (200, 2))
    z = g.lower_wall_z(x[:, 0], x[:, 1]) + 3e-5
    lo, _ = wall_distances_m(g, np.column_stack([x, z]), reach_m=1e-4)
    # the vertical gap bounds the distance from above; the wall slope (|grad h| < ~0.5 for
    # this field) bounds it from below by gap / sqrt(1 + slope^2)
    assert np.all(lo <= 3e-5 * (1 + 1e-12)) and np.all(lo > 3e-5 / math.sqrt(2.0))


def test_liggghts_mesh_acts_across_the_periodic_seam(tmp_path):
    """A ridge at the last vertex column: sphere 1 (x = 0.01) meets it only through the
    periodic boundary, sphere 2 (x = 0.89) at the mirror-image distance directly."""
    n = 20
    z = np.zeros((n, n))
    z[:, n - 1] = 0.05  # ridge at x = 0.95, i.e. x = -0.05 seen from sphere 1
    write_surface_stl(tmp_path / "lower.stl", z, 1.0, 1.0, normal_up=True, name="lower")
    variables = {"lower_stl": "lower.stl", "dump_file": "d.dump", "lx": "1", "ly": "1",
                 "zlo": "-0.1", "zhi": "0.5", "x1": "0.01", "y1": "0.25", "x2": "0.89",
                 "y2": "0.75", "z_start": "0.062", "diameter": "0.1", "density": "2500",
                 "youngs_pa": "5e6", "dt_s": "1e-5", "steps": "3000"}
    cmd = ["/usr/bin/liggghts", "-in", str(deck_path("fracture_seam_check.in")), "-echo",
           "none", "-screen", "screen.txt", "-log", "log.txt"]
    for key, value in variables.items():
        cmd += ["-var", key, value]
    subprocess.run(cmd, cwd=tmp_path, check=True, capture_output=True, timeout=120)
    rows = np.loadtxt(tmp_path / "d.dump", skiprows=9)
    rows = rows[np.argsort(rows[:, 0])]
    x1, z1, vx1 = rows[0, 1], rows[0, 3], rows[0, 4]
    x2, z2, vx2 = rows[1, 1], rows[1, 3], rows[1, 4]
    # sphere 1 touches the ridge's slope (first contact at z = 0.0607) and is pushed along
    # +x (measured 0.10 m/s); without the periodic image it would fall onto flat triangles
    # only and keep vx = 0 exactly
    assert vx1 > 0.01
    # mirror symmetry about the ridge to round-off: the mirrored sums run in another order,
    # measured differences 1e-14 (z) to 6e-13 (vx) relative after 3000 steps
    assert z1 == pytest.approx(z2, rel=1e-10)
    assert vx1 == pytest.approx(-vx2, rel=1e-10)
    assert (x1 + 0.05) == pytest.approx(0.95 - x2, rel=1e-10)


# ---------------------------------------------------------------------------------------------
# voxel mask
# ---------------------------------------------------------------------------------------------

def test_solid_mask_matches_surfaces_node_by_node():
    g = small_geometry(wall_correlation=-0.5)
    dx = 2e-5
    mask = solid_mask(g, dx, solid_layers=2)
    (nz, ny, nx), (x0, y0, z0) = lattice_frame(g, dx, solid_layers=2)
    assert mask.shape == (nz, ny, nx) == (nz, 40, 40)
    assert mask[:2].all() and mask[-2:].all()  # guaranteed solid layers
    # independent per-column count: nodes z_k = z0 + (k + 1/2) dx strictly between walls
    xc = x0 + (np.arange(nx) + 0.5) * dx
    yc = y0 + (np.arange(ny) + 0.5) * dx
    gx, gy = np.meshgrid(xc, yc)
    lo, hi = g.lower_wall_z(gx, gy), g.upper_wall_z(gx, gy)
    k_first = np.floor((lo - z0) / dx - 0.5).astype(int) + 1
    k_last = np.ceil((hi - z0) / dx - 0.5).astype(int) - 1
    fluid = ~mask
    assert np.array_equal(fluid.sum(axis=0), k_last - k_first + 1)
    # one contiguous fluid run per column, starting at k_first
    assert np.array_equal(np.argmax(fluid, axis=0), k_first)
    # volume: each column's count is within one node of gap/dx, so the total is within
    # A dx of the column sum; that sum is the midpoint rule of the exact integral
    n_fluid = int(fluid.sum())
    column_sum = float(np.sum(hi - lo)) * dx * dx
    assert abs(n_fluid * dx**3 - column_sum) <= g.lx_m * g.ly_m * dx
    # midpoint rule of a piecewise-linear periodic field: error ~ (dx/l)^2 amplitude / aperture
    # ~ 1e-3 here; 5e-3 leaves margin without hiding an O(1) mistake
    assert abs(column_sum / fluid_volume_m3(g) - 1.0) < 5e-3


def test_flat_slot_mask_is_exact():
    g = small_geometry(amplitude_m=0.0)
    mask = solid_mask(g, 4e-5)  # origin z0 = -dx: walls at z = 0 and 4e-4 fall on cell faces
    assert int((~mask).sum()) * (4e-5) ** 3 == pytest.approx(fluid_volume_m3(g), rel=1e-12)


# ---------------------------------------------------------------------------------------------
# packing
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("target", [0.10, 0.35])
def test_packing_reaches_target_fraction(tmp_path, target):
    g = small_geometry()
    d = 1e-4
    out = tmp_path / "pack.npz"
    state = pack_fracture(g, target, diameter_m=d, density_kg_m3=2650.0, seed=5, out_path=out)
    # the task's requirement: within 1 % absolute of the target
    assert abs(state.solid_fraction - target) <= 0.01
    r = 0.5 * d
    n = state.n_particles
    v = fluid_volume_m3(g)
    assert n == round(target * v / (math.pi * d**3 / 6))
    # independent re-measurement from the particle set
    assert np.all(state.radii_m == r)
    assert np.allclose(state.densities_kg_m3, 2650.0, rtol=1e-12)
    p = state.positions_m
    assert np.all(p[:, 2] > g.lower_wall_z(p[:, 0], p[:, 1]))
    assert np.all(p[:, 2] < g.upper_wall_z(p[:, 0], p[:, 1]))
    lo, hi = wall_distances_m(g, p, reach_m=r)
    # a relaxed pack: overlaps are a small fraction of the diameter (Hertz at rest)
    assert np.all(lo > r - 1e-3 * d) and np.all(hi > r - 1e-3 * d)
    dp = p[:, None, :] - p[None, :, :]
    dp[..., :2] -= np.array([g.lx_m, g.ly_m]) * np.round(dp[..., :2] / [g.lx_m, g.ly_m])
    dist = np.linalg.norm(dp, axis=-1)[np.triu_indices(n, 1)]
    assert dist.min() > d * (1 - 1e-3)
    assert state.max_pair_overlap_m == pytest.approx(max(0.0, d - dist.min()), abs=1e-18)
    # the overlap corrections are tiny, so measured ~ nominal ~ target (rounding of N)
    assert abs(state.nominal_solid_fraction - target) <= 0.5 * (math.pi * d**3 / 6) / v
    assert state.solid_fraction <= state.nominal_solid_fraction
    # the saved file reproduces the state
    back = load_packed_state(out)
    assert back.geometry == g
    assert np.array_equal(back.positions_m, state.positions_m)
    assert np.array_equal(back.radii_m, state.radii_m)
    assert back.solid_fraction == state.solid_fraction
    assert back.material == state.material and back.seed == 5


def test_default_geometry_numbers():
    g = default_fracture_geometry()
    assert fluid_volume_m3(g) == pytest.approx(5e-10, rel=1e-12)
    assert lattice_frame(g, 1e-5)[0][1:] == (100, 100)


# ---------------------------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize(
    ("overrides", "exc", "words"),
    [
        ({"lx_m": -1e-3}, ValueError, "lx_m"),
        ({"aperture_m": 1e-4}, ValueError, "aperture_m"),
        ({"seed": 1.5}, TypeError, "seed"),
        ({"seed": True}, TypeError, "seed"),
        ({"nx_surface": 3}, ValueError, "nx"),
        ({"wall_correlation": 1.5}, ValueError, "wall_correlation"),
        ({"correlation_m": 1e-5}, ValueError, "correlation_m"),
        ({"correlation_m": 1e-2}, ValueError, "correlation_m"),
        ({"amplitude_m": float("nan")}, ValueError, "amplitude_m"),
    ],
)
def test_bad_geometry_raises(overrides, exc, words):
    with pytest.raises(exc, match=words):
        small_geometry(**overrides)


def test_bad_mask_spacing_raises():
    with pytest.raises(ValueError, match="dx_m"):
        solid_mask(small_geometry(), 3e-5)  # 8e-4 / 3e-5 is not an integer
    with pytest.raises(TypeError, match="geometry"):
        solid_mask("slot", 1e-5)


@pytest.mark.parametrize(
    ("kwargs", "exc", "words"),
    [
        ({"target_solid_fraction": 0.6}, ValueError, "target_solid_fraction"),
        ({"target_solid_fraction": 0.0}, ValueError, "target_solid_fraction"),
        ({"diameter_m": 4e-4}, ValueError, "diameter_m"),
        ({"diameter_m": 2.5e-4}, ValueError, "too small"),  # 1 sphere: 3 % of the volume
        ({"density_kg_m3": -1.0}, ValueError, "density_kg_m3"),
        ({"material": "glass"}, TypeError, "material"),
        ({"out_path": "pack.txt"}, ValueError, "out_path"),
        ({"seed": -1}, ValueError, "seed"),
    ],
)
def test_bad_packing_input_raises_before_work(kwargs, exc, words):
    args = {"target_solid_fraction": 0.2, "diameter_m": 1e-4, "density_kg_m3": 2650.0}
    args.update(kwargs)
    with pytest.raises(exc, match=words):
        pack_fracture(small_geometry(), **args)


def test_bad_material_raises():
    with pytest.raises(ValueError, match="poisson_ratio"):
        DEFAULT_PACKING_MATERIAL.replace(poisson_ratio=0.5)
    with pytest.raises(ValueError, match="restitution"):
        DEFAULT_PACKING_MATERIAL.replace(restitution=0.0)
    with pytest.raises(ValueError, match="poisson_ratio"):  # the packer's own limit, nu > 0
        check_packing_material(DEFAULT_PACKING_MATERIAL.replace(poisson_ratio=0.0))
    with pytest.raises(TypeError, match="material"):
        check_packing_material("glass")
