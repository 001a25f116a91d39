"""Tests of ``emlbdem bench coupled`` on the real fracture scene (no timing assertions)."""

from __future__ import annotations

import argparse

import numpy as np
import pytest
from golden import golden

from coupling.checks import bench_coupled
from coupling.scene import scene_from_dict


def test_fracture_35_is_the_bundled_scene_and_the_default():
    d = bench_coupled.fracture_35_scene_dict()
    s = scene_from_dict(d)
    assert list(s.derived.nodes) == golden("scene.fracture_35.nodes")
    assert s.packing is not None and s.packing.solid_fraction == 0.35
    scenes = bench_coupled._check_args(argparse.Namespace(
        steps=3, repeats=1, scenes="default,fracture_35"))
    assert scenes == ["default", "fracture_35"]
    parser = argparse.ArgumentParser()
    bench_coupled.add_arguments(parser)
    assert parser.parse_args([]).scenes == "default,fracture_35"
    v = bench_coupled.variants(d, 3)
    assert scene_from_dict(v["full"]).derived.n_steps == 3
    assert v["em_off"]["coulomb"]["enabled"] is False and "fields" not in v["em_off"]


def test_packing_is_made_once_and_loaded_by_path(tmp_path):
    d = bench_coupled.fracture_35_scene_dict()
    d["packing"]["solid_fraction"] = 0.10  # fewer spheres: a quicker packing for the test
    packed = bench_coupled.with_packed_state(d, tmp_path)
    path = packed["packing"]["state_path"]
    assert "solid_fraction" not in packed["packing"]
    assert packed["packing"]["charge_c"] == d["packing"]["charge_c"]
    s = scene_from_dict(packed)
    assert s.packing.state_path == path
    # a scene that already has its state is returned as it is
    assert bench_coupled.with_packed_state(packed, tmp_path / "other") == packed
    assert not (tmp_path / "other").exists()


def test_plain_lbm_reference_has_the_rock_mask(monkeypatch):
    """The plain LBM step of the comparison is built on the driver's lattice: same shape,
    rock voxels as solid, the scene's body force."""
    from coupling.fracture import solid_mask
    from lbm import solver

    seen = {}

    class Spy(solver.LBMSolver):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            seen["solver"] = self

    monkeypatch.setattr(solver, "LBMSolver", Spy)
    d = bench_coupled.fracture_35_scene_dict()
    plain = bench_coupled._plain_solver(d)
    bench_coupled._time_plain(plain, 1)  # steps the plain solver
    s = scene_from_dict(d)
    fl = seen["solver"]
    assert fl is plain
    mask = solid_mask(s.domain.geometry, s.lattice.dx_m, solid_layers=1)
    assert fl.shape == (46, 80, 80) and np.array_equal(fl.solid, mask) and mask.any()


@pytest.mark.slow  # the bench at its own length on the 80 x 80 x 46 fracture scene
def test_bench_fracture_35_runs(tmp_path):
    """The bench's own run length (20 and 60 coupled steps), 3 repeats (medians; the
    command's default is 5) of every variant: per-part costs and both target ratios
    present, the plain step timed on both sides of every repeat."""
    # with runs of 2 / 6 and 6 / 18 steps the one-off costs that the difference of the two
    # runs cancels varied by more than the ~0.2 ms per step orchestration, whose share
    # then came out negative (-0.14, -0.08); with 20 / 60 steps but a single repeat a
    # 26 ms hiccup in one short run did the same (-0.11), hence the bench's median of 3
    r = bench_coupled.bench_scene("fracture_35", steps=20, repeats=3, work=tmp_path)
    full = r["variants"]["full"]
    assert {"lbm", "imb_map", "dem", "orchestration"} <= set(full["parts_ms_per_step"])
    assert r["particles"] == 301 and r["nodes_xyz"] == golden("scene.fracture_35.nodes")
    assert "saving_pct" in r["variants"]["em_off"]
    pairs = r["plain_lbm_step_ms_before_after"]
    assert len(pairs) == 3
    assert len(r["coupled_step_ms_repeats"]) == 3
    for ratio, coupled, (a, b) in zip(r["coupled_over_lbm_repeats"],
                                      r["coupled_step_ms_repeats"], pairs, strict=True):
        assert np.isclose(ratio, coupled / (0.5 * (a + b)), rtol=1e-12)
    assert r["coupled_over_lbm"] == float(np.median(r["coupled_over_lbm_repeats"]))
    # the bench takes the drifts from the pairs in seconds, these are in ms: equal to
    # round-off (rtol 1e-12), so the steady set can differ only within 1e-12 of the limit
    drifts, steady, n = bench_coupled.steady_ratios(r["coupled_over_lbm_repeats"], pairs)
    assert np.allclose(r["plain_drift_repeats"], drifts, rtol=1e-12, atol=0.0)
    assert r["steady_repeats"] == n and r["coupled_over_lbm_steady"] == steady
    # the moving variant: its own plain steps around each repeat, and footprints re-mapped
    # (none at rest: nothing moves 0.05 dx in 60 steps there)
    mv = r["moving"]
    assert len(mv["plain_lbm_step_ms_before_after"]) == 3
    assert mv["coupled_over_lbm"] == float(np.median(mv["coupled_over_lbm_repeats"]))
    assert r["variants"]["moving"]["remapped_particles_per_step"] > 0.0
    assert r["variants"]["full"]["remapped_particles_per_step"] == 0.0
    # the plain step is the coupled run's own scheme, and the roofline covers its parts
    assert r["scheme"]["coupled"] == r["scheme"]["plain"]
    parts = [row["part"] for row in r["roofline"]["at_rest"]]
    assert parts[0].startswith("plain") and any(p.startswith("IMB") for p in parts)
    assert any(p.startswith("DEM") for p in parts)  # the mesh-wall probe ran
    targets = bench_coupled.targets(r)
    assert targets["moving_over_lbm"] == mv["coupled_over_lbm"]


def test_moving_variant_gives_every_particle_the_scene_speed(tmp_path):
    """set_moving: each particle at the scene's estimated speed (the estimate of the
    particles as loaded) along its electric force, the field at its peak."""
    from coupling.driver import CoupledSimulation
    from coupling.scene import particle_speed_estimate

    d = bench_coupled.fracture_box_scene_dict()
    d["particles"] = d["particles"][:20]
    d["particles"][3]["charge_c"] = -d["particles"][3]["charge_c"]
    moving = bench_coupled.variants(d, 3)["moving"]
    assert moving["fields"]["electric"]["phase_rad"] == 0.5 * np.pi
    scene = scene_from_dict(moving)
    with CoupledSimulation(scene, tmp_path, progress=False) as sim:
        sim.build()
        speed = bench_coupled.set_moving(sim)
        v = sim.dem.velocities_by_id()
    p = sim.particles
    expected = particle_speed_estimate(scene, zip(p.diameters_m, p.densities_kg_m3,
                                                  p.charges_c, [0.0] * p.n))
    assert speed == expected > 0.0
    # along q E (E along +z here), to round-off of the normalisation, hence 1e-12
    along = np.zeros((p.n, 3))
    along[:, 2] = np.sign(p.charges_c) * speed
    np.testing.assert_allclose(v, along, rtol=0.0, atol=1e-12 * speed)
    assert v[3, 2] < 0.0 < v[0, 2]


def test_roofline_table_sets_each_part_against_its_bound():
    """The table's bounds from the counted bytes and flops (worked by hand here)."""
    from coupling.checks import roofline

    rows = roofline.roofline_table(
        nodes=1000, covered_row_nodes=100, itemsize=8, scheme="two_array", plain_ms=1.0,
        parts_ms={"lbm": 2.0, "dem": 0.5, "orchestration": 0.1}, bandwidth_gb_s=10.0,
        peak_gflops=10.0, substeps=4,
        dem_alone={"liggghts_us_per_dem_step": 50.0, "mesh_contact_us_per_dem_step": 20.0})
    by = {row["part"].split()[0]: row for row in rows}
    # plain: 1000 nodes x 360 B / 10 GB/s = 0.036 ms
    assert by["plain"]["bound_ms"] == pytest.approx(0.036, rel=1e-12)
    imb = by["IMB"]
    # 900 x 360 B + 100 x 400 B over 10 GB/s; 100 x 511 flops over 10 GFLOP/s
    assert imb["memory_bound_ms"] == pytest.approx(0.0364, rel=1e-12)
    assert imb["flop_bound_ms"] == pytest.approx(0.00511, rel=1e-12)
    assert imb["bound"] == "memory" and imb["fraction_of_bound"] == pytest.approx(0.0182)
    assert imb["covered_rows_ms"] == pytest.approx(2.0 - 0.9, rel=1e-12)
    dem = by["DEM"]
    assert dem["bound_ms"] == pytest.approx(0.2) and dem["mesh_contact_ms"] == pytest.approx(0.08)
    assert dem["fraction_of_bound"] == pytest.approx(0.4)
    assert by["orchestration"]["plain_steps"] == pytest.approx(0.1)
    assert roofline.eq14_bytes_per_node(4, "aa") == 15 * 4 * 2 + 40


def test_steady_ratios_leave_out_repeats_where_the_machine_changed_speed():
    """A repeat whose plain step changed by more than STEADY_DRIFT across it is left out
    of the steady median; no steady repeat gives None, not a number."""
    # the run of 2026-12-15: plain before / after [ms] and the repeats' ratios
    pairs = [(5.00, 6.42), (6.04, 5.97), (5.48, 5.83), (5.14, 1.99), (1.87, 3.16)]
    ratios = [2.90, 2.96, 3.14, 1.97, 3.73]
    drifts, steady, n = bench_coupled.steady_ratios(ratios, pairs)
    # |after - before| / mean worked by hand to 5 significant figures, hence rtol 1e-4
    assert np.allclose(drifts, [0.24869, 0.011657, 0.061892, 0.88359, 0.51292], rtol=1e-4,
                       atol=0.0)
    assert [d <= bench_coupled.STEADY_DRIFT for d in drifts] == [False, True, True, False,
                                                                 False]
    assert n == 2 and steady == np.median([2.96, 3.14])
    assert bench_coupled.steady_ratios(ratios, pairs, limit=1.0)[1:] == (np.median(ratios), 5)
    assert bench_coupled.steady_ratios([2.0], [(1.0, 2.0)]) == ([2.0 / 3.0], None, 0)
