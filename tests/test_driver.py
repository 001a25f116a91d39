"""The coupled driver end to end: builds only what a scene needs, runs, guards, resumes."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from coupling.driver import CoupledSimulation, SimulationError
from coupling.output import open_results, read_checkpoint
from coupling.run_cli import main as run_main
from coupling.scene import SceneError, scene_from_dict
from lbm.analytic import COULOMB_CONSTANT_N_M2_C2, coulomb_separation_speed

QUARTZ = {"youngs_modulus_pa": 1.0e9, "poisson_ratio": 0.17, "restitution": 0.9,
          "friction": 0.5}


def small_box_scene(**overrides):
    """A 0.8 mm water box on a 16^3 lattice with one charged 0.25 mm sphere (a/dx = 2.5)."""
    d = {
        "domain": {"kind": "box", "size_m": [8e-4, 8e-4, 8e-4], "wall_material": "quartz"},
        "fluid": {"density_kg_m3": 1000.0, "viscosity_pa_s": 1e-3},
        "lattice": {"dx_m": 5e-5, "dt_s": 1e-4},
        "particles": [{"position_m": [4e-4, 4e-4, 4e-4], "diameter_m": 2.5e-4,
                       "density_kg_m3": 2650.0, "charge_c": 1e-16, "material": "quartz"}],
        "materials": {"quartz": dict(QUARTZ)},
        "dem": {"substeps": 1000},
        "fields": {"electric": {"amplitude_n_c": [1e9, 0.0, 0.0], "frequency_hz": 50.0}},
        "run": {"seconds": 2e-3},
        "output": {"particles_interval": 1, "fields_interval": 10, "checkpoint_interval": 10},
    }
    for key, value in overrides.items():
        d[key] = value
    return d


def test_coupled_run_writes_results_and_summary(tmp_path):
    d = small_box_scene()
    d["output"]["vtk"] = True
    scene = scene_from_dict(d)
    with CoupledSimulation(scene, tmp_path, progress=False) as sim:
        summary = sim.run()
    assert summary.status == "completed"
    assert summary.steps == scene.derived.n_steps == 20
    # the parts this scene needs, and no others (no B field, no second charge)
    assert set(summary.active_parts) == {"dem", "lbm", "imb", "lorentz_e", "walls"}
    assert summary.timings_s["lbm"] > 0 and summary.timings_s["dem"] > 0
    # ParaView series: fluid every fields_interval, particles every particles_interval,
    # both from the initial state (step 0) on
    assert len(list((tmp_path / "vtk").glob("fluid_*.vti"))) == 3
    assert len(list((tmp_path / "vtk").glob("particles_*.vtp"))) == 21
    assert (tmp_path / "vtk" / "fluid.pvd").is_file()
    with open_results(tmp_path / "results.h5") as f:
        assert f.attrs["status"] == "completed"
        assert f["particles/position_m"].shape == (21, 1, 3)
        assert f["particles/step"][0] == 0
        assert f["walls/xlo"].shape == (20, 3)   # a mean over each step: none at step 0
        assert f["fields/rho"].shape[0] == 3
        hydro = f["particles/hydro_force_n"][:]
        em = f["particles/em_force_n"][:]
        vel = f["particles/velocity_m_s"][:]
    # E(t) = E0 sin(2 pi f t) at the start of each step, exactly q E(t)
    t = np.arange(20) * 1e-4
    # records are written after step k, holding the EM force used during step k (record
    # 0 is the initial state, before any force)
    np.testing.assert_array_equal(em[0], 0.0)
    np.testing.assert_allclose(em[1:, 0, 0], 1e-16 * 1e9 * np.sin(2 * np.pi * 50.0 * t),
                               rtol=1e-12, atol=1e-20)
    # the particle accelerates along +x and the fluid resists it: the drag opposes motion
    assert vel[-1, 0, 0] > 0
    assert hydro[-1, 0, 0] < 0


def test_dem_only_scene_never_builds_a_lattice(tmp_path):
    d = small_box_scene(fluid={"enabled": False}, dem={"dt_s": 1e-7},
                        run={"seconds": 1e-5}, output={"particles_interval": 10})
    del d["lattice"]
    scene = scene_from_dict(d)
    with CoupledSimulation(scene, tmp_path, progress=False) as sim:
        summary = sim.run()
        assert sim.fluid is None and sim.imb is None
    assert "lbm" not in summary.active_parts and "imb" not in summary.active_parts
    assert summary.steps == 100


def test_uncharged_scene_never_builds_em(tmp_path):
    d = small_box_scene(run={"seconds": 3e-4})
    d["particles"][0]["charge_c"] = 0.0
    del d["fields"]
    scene = scene_from_dict(d)
    with CoupledSimulation(scene, tmp_path, progress=False) as sim:
        summary = sim.run()
        assert sim.em is None
    assert not {"lorentz_e", "lorentz_b", "coulomb", "biot_savart"} & set(summary.active_parts)


def test_two_charges_in_vacuum_through_the_driver(tmp_path):
    """Coulomb repulsion of two free equal charges (no fluid, no contact).

    Energy conservation: each moves at v(r) = sqrt(k q^2 (1/r0 - 1/r) / m)
    (lbm.analytic.coulomb_separation_speed, for two free charges). The DEM holds each force
    over one step (em_interval 1), a first-order error ~ dt / (time of flight) ~ 1e-4 here,
    so 0.5 % (the required accuracy) is a loose but meaningful bound.
    """
    q, d_m, rho = 1e-10, 1e-4, 2650.0
    r0 = 1e-3
    d = {
        "domain": {"kind": "box", "size_m": [1e-2, 1e-2, 1e-2], "wall_material": "quartz"},
        "fluid": {"enabled": False},
        "particles": [
            {"position_m": [5e-3 - r0 / 2, 5e-3, 5e-3], "diameter_m": d_m,
             "density_kg_m3": rho, "charge_c": q, "material": "quartz"},
            {"position_m": [5e-3 + r0 / 2, 5e-3, 5e-3], "diameter_m": d_m,
             "density_kg_m3": rho, "charge_c": q, "material": "quartz"}],
        # the softest material LIGGGHTS takes: the Rayleigh-time check sizes dt for
        # contacts that never happen here
        "materials": {"quartz": dict(QUARTZ, youngs_modulus_pa=5e6)},
        "dem": {"dt_s": 1e-7, "em_interval": 1},
        "coulomb": {"enabled": True, "k_n_m2_c2": COULOMB_CONSTANT_N_M2_C2},
        "run": {"seconds": 2e-4},  # ~8 m/s: the pair separates to ~3 r0, far from walls
        "output": {"particles_interval": 2000},
    }
    scene = scene_from_dict(d)
    with CoupledSimulation(scene, tmp_path, progress=False) as sim:
        sim.run()
        pos = sim.dem.positions_by_id()
        vel = sim.dem.velocities_by_id()
    assert set(sim.active_parts) >= {"coulomb"}
    r = pos[1, 0] - pos[0, 0]
    mass = math.pi / 6.0 * d_m ** 3 * rho
    expected = coulomb_separation_speed(q, mass, r0, r, COULOMB_CONSTANT_N_M2_C2)
    assert 1.5 * r0 < r < 8e-3  # the pair really separated and stayed clear of the walls
    assert vel[1, 0] == pytest.approx(expected, rel=5e-3)
    assert vel[0, 0] == pytest.approx(-vel[1, 0], rel=1e-12)  # momentum conserved


def test_blow_up_stops_with_step_and_keeps_data(tmp_path):
    """A fluid-only closed box under a body force far too strong (hydrostatic density
    gradient 3 G per node > 1): the guard must stop the run with its step number, mark the
    file stopped and keep the last good state."""
    d = {
        "domain": {"kind": "box", "size_m": [4e-4, 4e-4, 4e-4]},
        "fluid": {"density_kg_m3": 1000.0, "viscosity_pa_s": 1e-3},
        "lattice": {"dx_m": 5e-5, "dt_s": 1e-4, "mach_limit": 0.1},
        "body_force": {"acceleration_m_s2": [0.0, 0.0, 500.0]},  # G = 0.1 lattice units
        "run": {"seconds": 0.05},
        "output": {"fields_interval": 1},
    }
    scene = scene_from_dict(d)
    sim = CoupledSimulation(scene, tmp_path, progress=False, health_interval=2)
    with pytest.raises(SimulationError) as info:
        sim.run()
    err = info.value
    assert 0 < err.step < scene.derived.n_steps
    assert "Mach" in str(err) or "density" in str(err)
    ck = read_checkpoint(err.checkpoint)
    assert ck.step == err.step - 2  # the last health check that passed
    assert np.isfinite(ck.arrays["f"]).all()
    # the kept state is the one of that step, not a later one written over it (the good
    # state is held in a rotating buffer, not copied): the same run stopped there
    # (or the initial state, when the run stopped at the first check after it)
    with CoupledSimulation(scene, tmp_path / "ref", progress=False) as ref:
        if ck.step:
            ref.n_steps = ck.step
            ref.run()
        else:
            ref.build()
        np.testing.assert_array_equal(ck.arrays["f"], ref.fluid.f)
    with open_results(tmp_path / "results.h5") as f:
        assert f.attrs["status"].startswith("stopped:")
        assert f["fields/rho"].shape[0] >= 1  # data written before the stop is kept


def test_resume_continues_to_the_same_state(tmp_path):
    """Checkpoint at step 10 of 20, resume: the final particle state equals the
    uninterrupted run's (no contacts, so LIGGGHTS' history does not matter)."""
    scene = scene_from_dict(small_box_scene())
    with CoupledSimulation(scene, tmp_path / "a", progress=False) as sim:
        sim.run()
        ref = sim.dem.positions_by_id(), sim.fluid.f.copy()
    half = copy.deepcopy(small_box_scene(run={"seconds": 1e-3}))
    with CoupledSimulation(scene_from_dict(half), tmp_path / "b", progress=False) as sim:
        sim.run()
    with CoupledSimulation(scene, tmp_path / "b", progress=False) as sim:
        sim.run(resume_from=tmp_path / "b" / "checkpoint.npz")
        pos, f = sim.dem.positions_by_id(), sim.fluid.f
    np.testing.assert_allclose(pos, ref[0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(f, ref[1], rtol=0, atol=1e-14)


def test_cli_refuses_a_bad_scene_before_running(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[domain]\nkind = "box"\nsize_m = [1e-3, 1e-3, 1e-3]\n'
                   '[fluid]\ndensity_kg_m3 = -1.0\nviscosity_pa_s = 1e-3\n'
                   '[lattice]\ndx_m = 1e-4\ntau = 0.4\n[run]\nseconds = 1e-3\n')
    assert run_main_args([str(bad), "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "fluid.density_kg_m3" in err and "lattice.tau" in err
    assert not (tmp_path / "o").exists()


def test_material_liggghts_would_refuse_is_a_scene_error():
    """LIGGGHTS ends the process for E < 5e6 Pa in SI units: the scene must refuse it."""
    d = small_box_scene()
    d["materials"]["quartz"]["youngs_modulus_pa"] = 1e6
    with pytest.raises(SceneError) as info:
        scene_from_dict(d)
    assert "materials.quartz.youngs_modulus_pa" in str(info.value)


def test_unstable_scene_is_refused_up_front():
    with pytest.raises(SceneError) as info:
        scene_from_dict(small_box_scene(
            fields={"electric": {"amplitude_n_c": [1e13, 0.0, 0.0], "frequency_hz": 50.0}}))
    assert "lattice.mach_limit" in str(info.value)


def run_main_args(argv):
    import argparse

    from coupling.run_cli import add_arguments

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    return run_main(parser.parse_args(argv))
