"""Set-up at scale: validation, building and packing in O(N log N), the cost of a scene
before it runs (``emlbdem run --dry-run``) and the refusal of one that does not fit.

Timings are held to bounds several times the measured times on the loaded 2-core machine
(each test says what it measured).  O(N^2) code fails them: a pairwise overlap check takes
20 s to validate 1e4 particles, a LIGGGHTS command pair per sphere 15 s to build them, and
an insertion compared with every accepted sphere hours for ~1e6.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from scene_fixtures import dump_toml

from coupling import cli
from coupling.driver import CoupledSimulation
from coupling.fracture import FractureGeometry, packing_count
from coupling.fracture import packing as pk
from coupling.scene import (
    bundled_scene,
    estimate_cost,
    memory_problem,
    scene_from_dict,
    scene_from_toml,
)
from coupling.scene import cost as scene_cost


def box_of_spheres(n: int, d: float = 1e-4) -> dict:
    """A DEM-only box of n spheres of diameter d on a cubic grid of pitch 1.5 d."""
    side = math.ceil(n ** (1.0 / 3.0))
    idx = np.arange(n)
    grid = np.stack([idx % side, (idx // side) % side, idx // (side * side)], axis=1)
    pos = 0.75 * d + 1.5 * d * grid
    box = side * 1.5 * d + d
    return {
        "domain": {"kind": "box", "size_m": [box] * 3, "wall_material": "q"},
        "fluid": {"enabled": False},
        "particles": [{"position_m": p, "diameter_m": d, "density_kg_m3": 2650.0,
                       "material": "q"} for p in pos.tolist()],
        "materials": {"q": {"youngs_modulus_pa": 1e7, "poisson_ratio": 0.17,
                            "restitution": 0.9, "friction": 0.5}},
        "dem": {"dt_s": 1e-7},
        "run": {"seconds": 1e-6},
    }


def to_toml(d: dict) -> str:
    parts = []
    for pt in d["particles"]:
        x, y, z = pt["position_m"]
        parts.append(f"[[particles]]\nposition_m = [{x!r}, {y!r}, {z!r}]\n"
                     f"diameter_m = {pt['diameter_m']!r}\ndensity_kg_m3 = 2650.0\n"
                     'material = "q"\n')
    box = d["domain"]["size_m"][0]
    return (f'[domain]\nkind = "box"\nsize_m = [{box!r}, {box!r}, {box!r}]\n'
            'wall_material = "q"\n[fluid]\nenabled = false\n'
            "[materials.q]\nyoungs_modulus_pa = 1e7\npoisson_ratio = 0.17\n"
            "restitution = 0.9\nfriction = 0.5\n[dem]\ndt_s = 1e-7\n[run]\nseconds = 1e-6\n"
            + "".join(parts))


def test_1e4_particle_scene_validates_and_builds_in_seconds(tmp_path):
    """1e4 spheres from TOML: validated in 2.6 s (2.3 s of it tomllib) and the DEM built
    in 1.5 s on the loaded machine (a pairwise overlap check takes 20 s, a command pair per
    sphere 15 s)."""
    text = to_toml(box_of_spheres(10_000))
    t0 = time.perf_counter()
    scene = scene_from_toml(text)
    t1 = time.perf_counter()
    with CoupledSimulation(scene, tmp_path, progress=False) as sim:
        sim.build()
        t2 = time.perf_counter()
        assert sim.dem.natoms == 10_000
        np.testing.assert_array_equal(sim.dem.positions_by_id(), sim.particles.positions_m)
    assert t1 - t0 < 10.0, f"validation took {t1 - t0:.1f} s"
    assert t2 - t1 < 8.0, f"build took {t2 - t1:.1f} s"


def test_1e5_particles_validate_under_5_s():
    """1e5 spheres (a scene dict, no TOML parsing): 3.3-4.0 s on the machine loaded ~5x (a
    plain Python loop of 1e6 additions took 0.23-0.35 s there), about 1 s unloaded; and
    linear in N: ten times the spheres of 1e4 take 10-12 times as long (the pairwise
    overlap check made it 100 times)."""
    times = {}
    for n in (10_000, 100_000, 10_000, 100_000):
        d = box_of_spheres(n)
        t0 = time.perf_counter()
        scene = scene_from_dict(d)
        elapsed = time.perf_counter() - t0
        assert len(scene.particles) == n
        times[n] = min(times.get(n, math.inf), elapsed)
    assert times[100_000] < 5.0, f"validation took {times[100_000]:.1f} s"
    assert times[100_000] < 20.0 * times[10_000], times


def fracture_packing_scene(n_target: float, fluid: bool) -> dict:
    """A slot of 0.45 mm aperture packed to 35 % with 0.1 mm spheres, its square cell sized
    for about ``n_target`` spheres; with a fluid on the bundled scene's dx = 12.5 um."""
    side = math.sqrt(n_target * math.pi / 6 * 1e-12 / (0.35 * 4.5e-4))
    side = round(side / 1.25e-5) * 1.25e-5
    nx = math.ceil(side / 4e-5)
    d = {
        "domain": {"kind": "fracture", "length_x_m": side, "length_y_m": side,
                   "aperture_m": 4.5e-4, "roughness_amplitude_m": 2e-5,
                   "correlation_length_m": 2e-4, "surface_nx": nx, "surface_ny": nx,
                   "seed": 1, "wall_material": "q"},
        "packing": {"solid_fraction": 0.35, "diameter_m": 1e-4, "density_kg_m3": 2650.0,
                    "material": "q", "charge_c": 1e-15},
        "materials": {"q": {"youngs_modulus_pa": 1e9, "poisson_ratio": 0.17,
                            "restitution": 0.9, "friction": 0.5}},
        "fields": {"electric": {"amplitude_n_c": [0.0, 0.0, 1e10], "frequency_hz": 50.0}},
        "coulomb": {"cutoff_m": 4e-4},
        "run": {"cycles": 1.0},
    }
    if fluid:
        d.update(fluid={"density_kg_m3": 1000.0, "viscosity_pa_s": 0.1},
                 lattice={"dx_m": 1.25e-5, "dt_s": 2.5e-7}, dem={"substeps": 4})
    else:
        d.update(fluid={"enabled": False}, dem={"dt_s": 6.25e-8})
    return d


def write_scene(d: dict, path):
    path.write_text(dump_toml(d))
    return path


def test_1e5_packing_scene_validates_and_dry_run_prints_its_cost(tmp_path, capsys):
    """A DEM-only slot packed with ~1e5 spheres: validated and costed by ``emlbdem run
    --dry-run`` in 1-2 s on the loaded machine, nothing packed or run, exit 0."""
    d = fracture_packing_scene(1e5, fluid=False)
    path = write_scene(d, tmp_path / "pack.toml")
    t0 = time.perf_counter()
    rc = cli.main(["run", str(path), "--dry-run", "--out", str(tmp_path / "out")])
    elapsed = time.perf_counter() - t0
    out = capsys.readouterr().out
    assert rc == 0
    assert elapsed < 5.0, f"dry run took {elapsed:.1f} s"
    scene = scene_from_dict(d)
    n = packing_count(scene.domain.geometry, 0.35, 1e-4)
    assert 0.9e5 < n < 1.1e5
    assert f"particles: {n:,} x " in out and "packing run first" in out
    assert "memory:" in out and "wall time estimate:" in out and "fits in" in out
    assert not (tmp_path / "out").exists()  # nothing written


def test_1e6_packing_is_costed_and_refused_for_memory_up_front(tmp_path, capsys):
    """~1e6 spheres in a slot on a 12.5 um lattice (1.4e9 nodes, ~700 GB): the dry run
    prints the cost and the refusal, exit 2, and the driver refuses it before packing
    (an O(N^2) insertion would run for hours without a word)."""
    d = fracture_packing_scene(1e6, fluid=True)
    path = write_scene(d, tmp_path / "big.toml")
    t0 = time.perf_counter()
    rc = cli.main(["run", str(path), "--dry-run"])
    elapsed = time.perf_counter() - t0
    captured = capsys.readouterr()
    assert rc == 2
    assert elapsed < 10.0, f"dry run took {elapsed:.1f} s"
    assert "node updates" in captured.out and "particle steps" in captured.out
    assert "more than 0.9 of the" in captured.err and "GB" in captured.err
    scene = scene_from_dict(d)
    with pytest.raises(ValueError, match="scene too large for this machine"):
        CoupledSimulation(scene, tmp_path / "out", progress=False)
    assert not (tmp_path / "out" / "packed_state.npz").exists()


def test_memory_refusal_names_the_numbers():
    cost = estimate_cost(bundled_scene())
    assert memory_problem(cost, available=10 * cost.total_memory_bytes) is None
    msg = memory_problem(cost, available=cost.total_memory_bytes // 2)
    assert msg is not None and "populations" in msg and "available" in msg


def _array_bytes(obj: object, seen: set[int]) -> int:
    total = 0
    for value in vars(obj).values():
        if isinstance(value, np.ndarray):
            base = value if value.base is None else value.base
            if id(base) not in seen and isinstance(base, np.ndarray):
                seen.add(id(base))
                total += base.nbytes
    return total


@pytest.mark.parametrize("scene_dict", ["default", "many"])
def test_memory_estimate_matches_the_built_arrays(tmp_path, scene_dict):
    """The estimate's populations, masks and IMB bytes against the numpy arrays of the
    built solver, IMB coupling and the driver's spare buffer (within 10 %: the estimate
    leaves out per-particle scratch and small arrays)."""
    if scene_dict == "default":
        scene = bundled_scene()
    else:
        d = box_of_spheres(216, d=1e-4)
        box = d["domain"]["size_m"][0]
        d["fluid"] = {"density_kg_m3": 1000.0, "viscosity_pa_s": 1e-3}
        d["lattice"] = {"dx_m": box / round(box / 2.5e-5), "tau": 0.62}
        d["dem"] = {"substeps": 40}
        d["run"] = {"seconds": 1e-5}
        scene = scene_from_dict(d)
    cost = estimate_cost(scene)
    with CoupledSimulation(scene, tmp_path, progress=False) as sim:
        sim.build()
        seen: set[int] = set()
        built = _array_bytes(sim.fluid, seen) + _array_bytes(sim.imb, seen)
        built += sim._spare_f.nbytes
    m = cost.memory_bytes
    estimate = m["populations"] + m["masks"] + m["imb"]
    assert estimate == pytest.approx(built, rel=0.1), (estimate, built)


def test_wall_time_estimate_brackets_the_measured_default_run():
    """The default scene ran 7 s (fast phase, two threads) and 39.6 s (one thread, loaded
    machine; docs/performance.md): the estimate's range brackets both within a factor 2."""
    lo, hi = estimate_cost(bundled_scene()).wall_s
    assert lo < 7.0 < 2.0 * hi
    assert lo / 2.0 < 39.6 < 2.0 * hi


# ----------------------------------------------------------------------- packing

def slot(lx: float = 1.5e-3) -> FractureGeometry:
    nx = math.ceil(lx / 4e-5)
    return FractureGeometry(lx_m=lx, ly_m=lx, aperture_m=5e-4, amplitude_m=2.5e-5,
                            correlation_m=2e-4, nx_surface=nx, ny_surface=nx, seed=3)


def all_pairs_insertion(geometry, n, diameter, rng, max_tries):
    """Random sequential addition compared with every accepted sphere (the definition)."""
    from coupling.fracture import wall_distances_m

    r = 0.5 * diameter
    box = np.array([geometry.lx_m, geometry.ly_m])
    accepted = np.empty((n, 3))
    count = tries = 0
    while count < n and tries < max_tries:
        tries += 256
        x = rng.uniform(0.0, geometry.lx_m, 256)
        y = rng.uniform(0.0, geometry.ly_m, 256)
        zlo = geometry.lower_wall_z(x, y) + r
        zhi = geometry.upper_wall_z(x, y) - r
        ok = zhi > zlo
        z = zlo + rng.uniform(0.0, 1.0, 256) * np.maximum(zhi - zlo, 0.0)
        cand = np.stack([x, y, z], axis=1)[ok]
        if len(cand) == 0:
            continue
        dlo, dhi = wall_distances_m(geometry, cand, reach_m=r)
        for p in cand[(dlo >= r) & (dhi >= r)]:
            if count:
                dd = accepted[:count] - p
                dd[:, :2] -= box * np.round(dd[:, :2] / box)
                if np.min(np.einsum("ij,ij->i", dd, dd)) < diameter * diameter:
                    continue
            accepted[count] = p
            count += 1
            if count == n:
                break
    return accepted if count == n else None


@pytest.mark.parametrize("n, d", [(300, 0.8e-4), (1500, 0.7e-4)])
def test_grid_insertion_equals_the_all_pairs_definition(n, d):
    g = slot()
    got = pk._random_insertion(g, n, d, np.random.default_rng(1), max_tries=400 * n + 10_000)
    want = all_pairs_insertion(g, n, d, np.random.default_rng(1), max_tries=400 * n + 10_000)
    np.testing.assert_array_equal(got, want)


def test_min_image_pairs_equal_all_pairs():
    g = slot()
    pos = pk._random_insertion(g, 1500, 0.7e-4, np.random.default_rng(2), 10**6)
    i, j, r = pk._min_image_pairs(pos, g.lx_m, g.ly_m, 1.05e-4)
    dd = pos[:, None, :] - pos[None, :, :]
    dd[..., :2] -= np.array([g.lx_m, g.ly_m]) * np.round(dd[..., :2] / [g.lx_m, g.ly_m])
    dist = np.linalg.norm(dd, axis=-1)
    ii, jj = np.nonzero(np.triu(dist < 1.05e-4, 1))
    assert len(ii) > 50
    np.testing.assert_array_equal(i, ii)
    np.testing.assert_array_equal(j, jj)
    np.testing.assert_array_equal(r, dist[ii, jj])


def test_insertion_is_linear_in_the_sphere_count():
    """2e4 spheres in 20 s on the loaded machine (the all-pairs insertion took 6.9 s for
    3000 and grows as N^2): under a minute."""
    g = slot(6e-3)
    t0 = time.perf_counter()
    pos = pk._random_insertion(g, 20_000, 0.7e-4, np.random.default_rng(1), 10**7)
    elapsed = time.perf_counter() - t0
    assert pos is not None
    assert elapsed < 60.0, f"insertion took {elapsed:.1f} s"


def test_packing_shows_progress_bars(tmp_path, capfd):
    pk.pack_fracture(slot(1e-3), 0.1, diameter_m=1e-4, seed=2, n_grow=2, grow_steps=1000,
                     relax_steps=1000, progress=True)
    err = capfd.readouterr().err
    assert "inserting spheres" in err and "packing (LIGGGHTS)" in err


def test_packing_time_limit_grows_with_the_work(monkeypatch):
    """The child's default time limit: 600 s, or 1e-5 s per particle step for a large
    packing (a 1e6-sphere packing of 12000 steps gets 1.2e5 s)."""
    seen = {}

    def fake_run(cmd, work, timeout, total_steps, progress):
        seen["timeout"], seen["steps"] = timeout, total_steps
        raise RuntimeError("stop here")

    monkeypatch.setattr(pk, "_run_child", fake_run)
    g = slot(1e-3)
    with pytest.raises(RuntimeError, match="stop here"):
        pk.pack_fracture(g, 0.1, diameter_m=1e-4, seed=2)
    assert seen["timeout"] == 600.0 and seen["steps"] == scene_cost.PACKING_DEM_STEPS
    assert pk.PACKING_TIMEOUT_S_PER_PARTICLE_STEP * 1e6 * 12_000 == pytest.approx(1.2e5)


def test_inserting_many_particles_shows_a_progress_bar(tmp_path, capfd):
    scene = scene_from_dict(box_of_spheres(20_000))
    with CoupledSimulation(scene, tmp_path, progress=True) as sim:
        sim.build()
        assert sim.dem.natoms == 20_000
    assert "inserting particles" in capfd.readouterr().err


def test_add_spheres_equals_one_sphere_at_a_time():
    """The bulk insertion gives the spheres of add_sphere bit for bit (positions, radii,
    masses), over more than one data file; a sphere outside the box is refused before
    anything is sent."""
    from coupling.liggghts import Liggghts
    from coupling.liggghts import spheres as sp
    from liggghts_inputs import deck_path

    rng = np.random.default_rng(3)
    n = sp.READ_DATA_CHUNK + 7
    pos = rng.uniform(1e-3, 9e-3, (n, 3))
    d = rng.uniform(1e-5, 1e-4, n)
    rho = rng.uniform(1000.0, 3000.0, n)
    got = {}
    for how in ("bulk", "single"):
        with Liggghts() as dem:
            dem.file(deck_path("box.in"), {"box_size_m": 0.01})
            if how == "bulk":
                ids = dem.add_spheres(pos, d, rho)
                np.testing.assert_array_equal(ids, np.arange(1, n + 1))
            else:
                for k in range(0, n, 997):  # every 997th: one at a time is O(N^2)
                    dem.add_sphere(*pos[k], d[k], rho[k])
            got[how] = (dem.positions_by_id(), dem.radius_by_id(), dem.rmass_by_id())
    picked = np.arange(0, n, 997)
    for bulk, single in zip(got["bulk"], got["single"], strict=True):
        np.testing.assert_array_equal(bulk[picked], single)
    with Liggghts() as dem:
        dem.file(deck_path("box.in"), {"box_size_m": 0.01})
        with pytest.raises(ValueError, match="1 spheres not inside the box"):
            dem.add_spheres([[5e-3, 5e-3, 9.99e-3]], [1e-4], [2650.0])
        assert dem.natoms == 0


def _cell_list_evaluations(pos: np.ndarray, cutoff: float) -> int:
    """Pair evaluations of one cell-list sum as coupling.em bins a non-periodic box: cells
    of at least the cutoff over the particles' spread, each particle against the particles
    of the (up to) 27 cells around its own."""
    lo = pos.min(axis=0)
    length = pos.max(axis=0) - lo
    ncell = np.maximum(1, (length / cutoff).astype(int))
    idx = np.minimum((pos - lo) / (length / ncell), ncell - 1).astype(int)
    counts = np.zeros(ncell)
    np.add.at(counts, tuple(idx.T), 1)
    padded = np.pad(counts, 1)
    around = sum(padded[1 + a:1 + a + ncell[0], 1 + b:1 + b + ncell[1], 1 + c:1 + c + ncell[2]]
                 for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1))
    return int((counts * around).sum())


def test_em_pair_count_follows_the_kernel_that_runs():
    """Coulomb pairs: every particle's row over all particles on the direct kernel (its
    rate was measured per row entry, 301^2 in 0.20-0.28 ms), and the 27 cells around each
    particle on the cell list from coupling.em.CELL_LIST_THRESHOLD particles with a cutoff,
    at EM_CELL_PAIR_COST times the rate."""
    from coupling.em import CELL_LIST_THRESHOLD

    small = box_of_spheres(216)
    for pt in small["particles"]:
        pt["charge_c"] = 1e-15
    cost = estimate_cost(scene_from_dict(small))
    evaluations = cost.dem_steps // scene_from_dict(small).derived.em_interval
    assert cost.em_pair_evaluations == evaluations * 216 ** 2

    d = 1e-4
    big = box_of_spheres(27_000, d=d)
    assert 27_000 >= CELL_LIST_THRESHOLD
    for pt in big["particles"]:
        pt["charge_c"] = 1e-15
    big["coulomb"] = {"cutoff_m": 4.5 * d}
    scene = scene_from_dict(big)
    cost = estimate_cost(scene)
    evaluations = cost.dem_steps // scene.derived.em_interval
    pos = np.array([pt["position_m"] for pt in big["particles"]])
    want = _cell_list_evaluations(pos, 4.5 * d)
    # the estimate spreads the spheres evenly over the whole box; the grid's spread is one
    # pitch shorter (9 cells, not 10) and its face cells have fewer neighbours: 4 % here
    assert cost.em_pair_evaluations / evaluations == pytest.approx(want, rel=0.1)
    dem = cost.dem_steps * (scene_cost.DEM_S_PER_STEP[0]
                            + 27_000 * scene_cost.DEM_S_PER_PARTICLE_STEP[0])
    em = cost.em_pair_evaluations * scene_cost.EM_CELL_PAIR_COST * scene_cost.EM_S_PER_PAIR[0]
    assert cost.wall_s[0] == pytest.approx(dem + em, rel=1e-12)
    # 3.1 times faster than the direct sum (measured 2.3 at 16000 spheres: coupling.em)
    assert 2.0 < evaluations * 27_000 ** 2 * scene_cost.EM_S_PER_PAIR[0] / em < 4.0
