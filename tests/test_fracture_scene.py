"""Fracture scenes in the driver: scene <-> FractureGeometry, packing cache, DEM-only run."""

from __future__ import annotations

import copy
import math
import tomllib

import h5py
import numpy as np
import pytest
from golden import golden

from coupling.driver import CoupledSimulation
from coupling.fracture import (
    FractureGeometry,
    lattice_frame,
    load_packed_state,
    solid_mask,
)
from coupling.output import open_results
from coupling.scene import (
    SceneError,
    bundled_scene,
    bundled_scene_text,
    domain_from_geometry,
    geometry_from_domain,
    neighbor_skin_m,
    scene_from_dict,
)
from coupling.scene import fracture as fs

DT_DEM = 6.666666666666667e-8  # the bundled scenes' DEM step (0.15 Rayleigh times)


def fracture_dict(name: str = "fracture_10") -> dict:
    return tomllib.loads(bundled_scene_text(name))


def dem_only_dict(steps: int = 5, phase_rad: float = 0.0) -> dict:
    """The bundled 10 % scene without fluid, run for ``steps`` DEM steps."""
    d = fracture_dict()
    d["fluid"] = {"enabled": False}
    for key in ("lattice", "body_force"):
        d.pop(key)
    d["dem"] = {"dt_s": DT_DEM}
    d["run"] = {"seconds": steps * DT_DEM}
    d["output"] = {"particles_interval": 1, "fields_interval": 0, "checkpoint_interval": 0}
    d["fields"]["electric"]["phase_rad"] = phase_rad
    return d


def problems_of(d: dict) -> dict[str, str]:
    with pytest.raises(SceneError) as info:
        scene_from_dict(d)
    return dict(info.value.problems)


# ------------------------------------------------------------------ geometry round trip

def test_scene_domain_is_the_fracture_geometry():
    s = bundled_scene("fracture_10")
    g = geometry_from_domain(s.domain)
    expected = FractureGeometry(lx_m=1e-3, ly_m=1e-3, aperture_m=4.5e-4, amplitude_m=2e-5,
                                correlation_m=2e-4, nx_surface=25, ny_surface=25, seed=2016)
    assert g == expected and g == s.domain.geometry
    assert np.array_equal(g.lower_heights_m, expected.lower_heights_m)
    assert np.array_equal(g.upper_heights_m, expected.upper_heights_m)
    # RMS convention: each wall's vertex heights have zero mean and RMS 20 um (to round-off)
    assert float(np.sqrt(np.mean(g.lower_heights_m**2))) == pytest.approx(2e-5, rel=1e-12)
    assert abs(float(np.mean(g.upper_z_m)) - 4.5e-4) < 1e-18
    # the domain frame is the walls' bounding box, the lattice that of lattice_frame
    assert s.domain.origin_m == (0.0, 0.0, float(g.lower_z_m.min()))
    assert s.domain.extent_m[2] == float(g.upper_z_m.max() - g.lower_z_m.min())
    (nz, ny, nx), _ = lattice_frame(g, 1.25e-5)
    assert s.derived.nodes == (nx, ny, nz)
    assert list(s.derived.nodes) == golden("scene.fracture_10.nodes")
    # back again: geometry -> domain -> geometry
    dom = domain_from_geometry(g, wall_material="quartz")
    assert geometry_from_domain(dom) == g
    assert dom == s.domain
    # the TOML round trip keeps the walls
    again = scene_from_dict(s.to_dict())
    assert again == s
    assert np.array_equal(again.domain.geometry.lower_heights_m, g.lower_heights_m)


def test_default_surface_vertices_five_per_correlation_length():
    d = fracture_dict()
    del d["domain"]["surface_nx"], d["domain"]["surface_ny"]
    s = scene_from_dict(d)
    assert (s.domain.surface_nx, s.domain.surface_ny) == (25, 25)


def test_bundled_fracture_scenes_pass_the_preflight():
    for name, n in (("fracture_10", 86), ("fracture_35", 301)):
        s = bundled_scene(name)
        d = s.derived
        assert list(d.nodes) == golden(f"scene.{name}.nodes")
        assert d.tau == pytest.approx(0.98, rel=1e-12)
        # the estimates quoted in the TOML comments (0.0996 m/s, Mach 0.00345), as the
        # code computes them (tests/regression/golden_values.json; Python arithmetic of a
        # closed form: equal to round-off, rel 1e-12)
        assert d.particle_speed_estimate_m_s == pytest.approx(
            golden(f"scene.{name}.particle_speed_estimate_m_s"), rel=1e-12)
        assert d.mach_estimate == pytest.approx(golden(f"scene.{name}.mach_estimate"),
                                                rel=1e-12)
        assert d.dem_substeps == 4 and d.n_steps == 400_000
        assert s.lattice.remap_tolerance == 0.05
        phi = s.packing.solid_fraction
        assert round(phi * 4.5e-10 / (math.pi * 1e-12 / 6)) == n


# ------------------------------------------------------------------ bad input

@pytest.mark.parametrize(
    ("section", "key", "value", "path", "words"),
    [
        ("domain", "roughness_amplitude_m", 1e-4, "domain.aperture_m", "walls never touch"),
        ("domain", "roughness_amplitude_m", -1e-6, "domain.roughness_amplitude_m", ">= 0"),
        ("domain", "correlation_length_m", 2e-3, "domain.correlation_length_m", "<= min"),
        ("domain", "correlation_length_m", 1e-5, "domain.correlation_length_m",
         "vertex spacing"),
        ("domain", "surface_nx", 3, "domain.surface_nx", ">= 4"),
        ("domain", "wall_correlation", 1.5, "domain.wall_correlation", "<= 1"),
        ("domain", "seed", 1.5, "domain.seed", "integer"),
        ("domain", "length_x_m", 1.01e-3, "lattice.dx_m", "whole number"),
        ("packing", "diameter_m", 4.0e-4, "packing.diameter_m", "smallest wall gap"),
        ("packing", "diameter_m", 2.2e-4, "packing.diameter_m", "one sphere is"),
        ("packing", "solid_fraction", 0.6, "packing.solid_fraction", "<= 0.55"),
    ],
)
def test_bad_fracture_input_names_the_key(section, key, value, path, words):
    d = fracture_dict()
    d[section][key] = value
    with pytest.raises(SceneError) as info:
        scene_from_dict(d)
    at_path = [msg for where, msg in info.value.problems if where == path]
    assert any(words in msg for msg in at_path), info.value.problems


def test_packing_needs_a_fracture_domain():
    d = fracture_dict()
    d["domain"] = {"kind": "box", "size_m": [1e-3, 1e-3, 1e-3], "wall_material": "quartz"}
    d.pop("body_force")
    assert "needs [domain] kind = \"fracture\"" in problems_of(d)["packing"]


def test_explicit_particle_outside_the_slot():
    d = fracture_dict()
    d.pop("packing")
    d["particles"] = [{"position_m": [5e-4, 5e-4, 1e-5], "diameter_m": 1e-4,
                       "density_kg_m3": 2650.0, "material": "quartz"}]
    assert "outside the fracture slot" in problems_of(d)["particles[0].position_m"]
    d["particles"][0]["position_m"] = [5e-4, 5e-4, 2.25e-4]  # mid-aperture: fine
    scene_from_dict(d)


def test_fluid_fracture_scene_runs_coupled(tmp_path):
    """The bundled 10 % fracture scene with fluid, IMB on the voxelised rough walls, EM
    and mesh walls, for 20 coupled steps: every part active, fluid healthy, the
    hydrodynamic force finite and non-zero once the particles move."""
    base = bundled_scene("fracture_10")
    d = base.to_dict()
    d["run"] = {"seconds": 20 * base.derived.step_dt_s}
    d["output"]["fields_interval"] = 0
    scene = scene_from_dict(d)
    with CoupledSimulation(scene, tmp_path, progress=False) as sim:
        summary = sim.run()
        hydro = sim._hydro_force.copy()
        assert sim.fluid.solid.any()  # the rough walls are in the lattice mask
    assert summary.status == "completed" and summary.steps == 20
    assert {"lbm", "imb", "dem", "lorentz_e", "body_force"} <= set(summary.active_parts)
    assert np.isfinite(hydro).all() and np.abs(hydro).max() > 0.0
    with open_results(tmp_path / "results.h5") as f:
        assert f["walls/lower"].shape == (20, 3) and f["walls/upper"].shape == (20, 3)


def test_state_path_for_other_walls_is_refused(tmp_path):
    d = fracture_dict()
    d["domain"]["seed"] = 7
    other = scene_from_dict(d)
    # a state file claiming other walls: reuse the cache format with the seed-7 geometry
    state = _fake_state(other.domain.geometry)
    state.save(tmp_path / "other.npz")
    d2 = dem_only_dict()
    d2["packing"] = {k: v for k, v in d2["packing"].items()
                     if k not in ("solid_fraction", "diameter_m")}
    d2["packing"]["state_path"] = "other.npz"
    with pytest.raises(ValueError, match="packing.state_path: .*other walls"):
        fs.packed_state_for_scene(scene_from_dict(d2), base_dir=tmp_path)


def _fake_state(geometry: FractureGeometry):
    from coupling.fracture import DEFAULT_PACKING_MATERIAL, PackedState

    pos = np.array([[5e-4, 5e-4, 2.25e-4]])
    return PackedState(geometry=geometry, ids=np.array([1]), positions_m=pos,
                       velocities_m_s=np.zeros((1, 3)), radii_m=np.array([5e-5]),
                       densities_kg_m3=np.array([2650.0]), target_solid_fraction=0.001,
                       solid_fraction=0.001, nominal_solid_fraction=0.001,
                       max_wall_overlap_m=0.0, max_pair_overlap_m=0.0, seed=0,
                       material=DEFAULT_PACKING_MATERIAL)


# ------------------------------------------------------------------ driver, DEM only

def test_packed_state_is_cached_and_reused(tmp_path, monkeypatch):
    scene = scene_from_dict(dem_only_dict())
    with CoupledSimulation(scene, tmp_path, progress=False) as sim:
        assert sim.particles.n == 86
        skin = sim._neighbor_skin_m()
    # the skin follows the scene's speed estimate (coupling.scene.neighbor_skin_m)
    d0 = scene.packing.diameter_m
    assert skin == neighbor_skin_m(d0, scene.derived.particle_speed_estimate_m_s,
                                   scene.derived.dem_dt_s)
    cache = tmp_path / fs.PACK_CACHE_NAME
    state = load_packed_state(cache)
    assert state.geometry == scene.domain.geometry and state.n_particles == 86

    def no_packing(*args, **kwargs):
        raise AssertionError("pack_fracture called although a matching cache exists")

    monkeypatch.setattr(fs, "pack_fracture", no_packing)
    with CoupledSimulation(scene, tmp_path, progress=False) as sim:
        assert np.array_equal(sim.particles.positions_m, state.positions_m)
    # another packing request (seed) must not reuse the cache
    d = dem_only_dict()
    d["packing"]["seed"] = 2
    with pytest.raises(AssertionError, match="pack_fracture called"):
        CoupledSimulation(scene_from_dict(d), tmp_path, progress=False)
    # an explicit state_path is loaded as is
    d = dem_only_dict()
    d["packing"] = {k: v for k, v in d["packing"].items()
                    if k not in ("solid_fraction", "diameter_m")}
    d["packing"]["state_path"] = str(cache)
    loaded = scene_from_dict(d)
    assert loaded.derived.particle_speed_estimate_m_s == 0.0  # particles unknown here
    with CoupledSimulation(loaded, tmp_path / "b", progress=False) as sim:
        assert np.array_equal(sim.particles.positions_m, state.positions_m)
        # ... but the driver sizes the skin from the loaded ones, as for the packing
        assert sim._neighbor_skin_m() == skin


def test_dem_only_fracture_run_writes_wall_forces(tmp_path):
    steps = 5
    scene = scene_from_dict(dem_only_dict(steps))
    with CoupledSimulation(scene, tmp_path, progress=False) as sim:
        summary = sim.run()
        assert sim.dem.walls == ("lower", "upper")
    assert summary.status == "completed" and summary.steps == steps
    assert (tmp_path / "lower.stl").is_file() and (tmp_path / "upper.stl").is_file()
    with h5py.File(tmp_path / "results.h5", "r") as h5:
        for name in ("lower", "upper"):
            force = np.asarray(h5["walls"][name])
            assert force.shape == (steps, 3) and np.isfinite(force).all()
        assert np.array_equal(h5["walls"]["step"], np.arange(1, steps + 1))


def test_wall_impulse_balances_the_particle_momentum(tmp_path):
    """Momentum balance over a DEM-only run pushed down onto the lower wall.

    With E_z = -E0 cos(w t) (phase -pi/2) and E0 = 1e11 N/C (10x the scene's, to load the
    wall within a short run) every particle is pushed towards the lower wall at
    q E0 / m = 7.2e4 m/s^2; over 500 steps (3.3e-5 s) they travel up to 40 um and those
    near the wall load it.  The EM impulse is injected exactly (sum over steps of
    q E(t_n) dt); Coulomb is off (pair forces would cancel anyway), so the impulse the two
    mesh walls took equals the EM impulse minus the particles' final momentum (they start
    at rest): this checks the sign, magnitude and bookkeeping of the wall forces.  A
    DEM-only run records each mesh wall's mean force over the steps since the previous
    record (coupling.dem_only), here every 100 steps.
    """
    steps, e0, every = 500, 1e11, 100
    d = dem_only_dict(steps, phase_rad=-0.5 * math.pi)
    d["fields"]["electric"]["amplitude_n_c"] = [0.0, 0.0, e0]
    d["coulomb"]["enabled"] = False
    d["output"]["particles_interval"] = every
    with CoupledSimulation(scene_from_dict(d), tmp_path, progress=False) as sim:
        sim.run()
        vel = sim.dem.velocities_by_id()
        mass = sim.dem.rmass_by_id()
        last = sim.dem.wall_forces()  # the force on each wall at the last step
    t = np.arange(steps) * DT_DEM
    em_impulse_z = sim.particles.n * 1e-15 * np.sum(
        e0 * np.sin(2 * np.pi * 50.0 * t - 0.5 * np.pi)) * DT_DEM
    momentum = (mass[:, None] * vel).sum(axis=0)
    with h5py.File(tmp_path / "results.h5", "r") as h5:
        lower, upper = _wall_series(h5, "lower"), _wall_series(h5, "upper")
        np.testing.assert_array_equal(h5["walls/step"], np.arange(every, steps + 1, every))
    assert lower.shape == (steps // every, 3) and upper.shape == (steps // every, 3)
    wall_impulse = (lower + upper).sum(axis=0) * every * DT_DEM  # rows: means over 100 steps
    assert wall_impulse[2] < -0.01 * abs(em_impulse_z)  # the lower wall took real load
    assert lower[:, 2].sum() < 0.0  # pushed down: the force on the lower wall points -z
    # Velocity Verlet weighs the wall force of the first and last step by 1/2, the
    # recorded steps by 1: the particles took dt (sum_n F_n - F_N / 2) from the walls
    # (F_0 = 0: no contact at the start).  What is left is round-off of sums over 500
    # steps and 301 particles (~1e-13 relative), hence 1e-10 of the EM impulse.
    verlet = wall_impulse - 0.5 * DT_DEM * (last["lower"] + last["upper"])
    expected = np.array([0.0, 0.0, em_impulse_z]) - momentum
    tol = 1e-10 * abs(em_impulse_z)
    assert np.all(np.abs(verlet - expected) <= tol), (verlet, expected, tol)


def _wall_series(h5: h5py.File, name: str) -> np.ndarray:
    return np.asarray(h5["walls"][name])


def test_fracture_mask_matches_lattice_frame():
    s = bundled_scene("fracture_10")
    mask = solid_mask(s.domain.geometry, s.lattice.dx_m, solid_layers=1)
    nx, ny, nz = s.derived.nodes
    assert mask.shape == (nz, ny, nx)
    assert mask[0].all() and mask[-1].all()  # one solid layer at least, each side
    _ = copy.deepcopy(s.to_dict())


def test_mach_preflight_uses_the_loaded_particles(tmp_path):
    """A packing read from ``state_path`` has no diameter in the scene file, so the scene's
    Mach estimate is 0; the driver repeats the check on the loaded particles before it
    builds anything."""
    d = fracture_dict()
    geometry = scene_from_dict(copy.deepcopy(d)).domain.geometry
    _fake_state(geometry).save(tmp_path / "one.npz")
    d["packing"] = {k: v for k, v in d["packing"].items()
                    if k not in ("solid_fraction", "diameter_m")}
    d["packing"]["state_path"] = "one.npz"
    ok = scene_from_dict(copy.deepcopy(d))
    with CoupledSimulation(ok, tmp_path / "ok", base_dir=tmp_path, progress=False) as sim:
        assert sim.particles.n == 1  # the scene's own charge passes
    d["packing"]["charge_c"] = 1e-9  # 1e6 x the scene's: q E0 = 10 N on one 0.1 mm sphere
    loud = scene_from_dict(d)
    assert loud.derived.mach_estimate == 0.0  # the scene cannot see the particles
    out = tmp_path / "loud"
    with pytest.raises(SceneError) as info:
        CoupledSimulation(loud, out, base_dir=tmp_path, progress=False)
    (key, msg), = info.value.problems
    assert key == "lattice.mach_limit" and "particles as loaded" in msg
    assert not (out / "results.h5").exists()
