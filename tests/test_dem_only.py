"""DEM-only scenes through the driver: the steps between outputs run as one LIGGGHTS
``run N``, the recorded time is the time LIGGGHTS integrated, the EM force is held over
``em_interval`` steps, and the walls are read at the particle records."""

from __future__ import annotations

import math

import numpy as np

from coupling.checks.bench_dem import scene_dict
from coupling.driver import CoupledSimulation
from coupling.output import open_results
from coupling.scene import scene_from_dict

QUARTZ = {"youngs_modulus_pa": 1.0e9, "poisson_ratio": 0.17, "restitution": 0.9,
          "friction": 0.5}


def charged_sphere_scene(em_interval: int, steps: int, particles_interval: int,
                         frequency_hz: float = 1e4) -> dict:
    """One charged 0.25 mm sphere at rest in a closed 0.8 mm box, 1e9 N/C along x at
    ``frequency_hz``, DEM steps of 1e-7 s (no contact during the run)."""
    return {
        "domain": {"kind": "box", "size_m": [8e-4, 8e-4, 8e-4], "wall_material": "quartz"},
        "fluid": {"enabled": False},
        "particles": [{"position_m": [4e-4, 4e-4, 4e-4], "diameter_m": 2.5e-4,
                       "density_kg_m3": 2650.0, "charge_c": 1e-16, "material": "quartz"}],
        "materials": {"quartz": dict(QUARTZ)},
        "dem": {"dt_s": 1e-7, "em_interval": em_interval},
        "fields": {"electric": {"amplitude_n_c": [1e9, 0.0, 0.0],
                                "frequency_hz": frequency_hz}},
        "run": {"seconds": steps * 1e-7},
        "output": {"particles_interval": particles_interval},
    }


def test_em_interval_records_the_time_liggghts_integrated(tmp_path):
    """em_interval = 10: LIGGGHTS runs exactly the scene's steps, the file's last record
    is at LIGGGHTS' step and time, and the impulse is the force held over each interval
    of 10 steps, evaluated at the interval's start."""
    k, n, dt = 10, 300, 1e-7
    scene = scene_from_dict(charged_sphere_scene(k, n, particles_interval=30))
    with CoupledSimulation(scene, tmp_path, progress=False) as sim:
        summary = sim.run()
        ntimestep = sim.dem.ntimestep
        vel = sim.dem.velocities_by_id()[0]
        mass = float(sim.dem.rmass_by_id()[0])
    assert summary.steps == n and ntimestep == n
    with open_results(tmp_path / "results.h5") as f:
        steps = f["particles/step"][:]
        times = f["particles/time_s"][:]
        v_rec = f["particles/velocity_m_s"][:, 0, :]
    np.testing.assert_array_equal(steps, np.arange(0, n + 1, 30))  # from the initial state
    assert steps[-1] == ntimestep
    # the recorded time is the step count times the DEM step, as LIGGGHTS integrated it
    np.testing.assert_allclose(times, steps * dt, rtol=1e-15, atol=0.0)
    # dv = sum over the intervals of q E(t_c) k dt / m, t_c = c k dt; the injected impulse
    # is exact to ~1e-14 relative (coupling.liggghts), hence rtol 1e-12
    t_c = np.arange(0, n, k) * dt
    expected = np.sum(1e-16 * 1e9 * np.sin(2.0 * math.pi * 1e4 * t_c)) * k * dt / mass
    np.testing.assert_allclose(vel[0], expected, rtol=1e-12)
    np.testing.assert_allclose(v_rec[-1, 0], expected, rtol=1e-12)
    assert vel[1] == 0.0 and vel[2] == 0.0


def test_em_force_is_re_evaluated_every_em_interval_not_every_pass(tmp_path):
    """em_interval = 20 with records every 10 steps: passes of 10 steps, the EM force
    evaluated every second pass only (held over 20 steps)."""
    k, n, dt = 20, 200, 1e-7
    scene = scene_from_dict(charged_sphere_scene(k, n, particles_interval=10))
    with CoupledSimulation(scene, tmp_path, progress=False) as sim:
        sim.run()
        vel = sim.dem.velocities_by_id()[0]
        mass = float(sim.dem.rmass_by_id()[0])
        assert sim.dem.ntimestep == n
    t_c = np.arange(0, n, k) * dt
    expected = np.sum(1e-16 * 1e9 * np.sin(2.0 * math.pi * 1e4 * t_c)) * k * dt / mass
    np.testing.assert_allclose(vel[0], expected, rtol=1e-12)  # exact impulse, as above


def test_batched_dem_only_run_equals_one_liggghts_run_and_records_the_walls(tmp_path):
    """27 colliding spheres in the bench's closed box: the driver's run (passes of 10
    steps between records) ends bitwise where one ``run N`` of the same deck ends, and
    each wall record is the force LIGGGHTS applied at that step (its per-step trace)."""
    n = 1500
    scene = scene_from_dict(scene_dict(27, n))
    with CoupledSimulation(scene, tmp_path / "driver", progress=False) as sim:
        sim.run()
        pos, vel = sim.dem.positions_by_id(), sim.dem.velocities_by_id()
        assert sim.dem.ntimestep == n
    with CoupledSimulation(scene, tmp_path / "alone", progress=False) as ref:
        ref.build()
        v0 = ref.dem.velocities_by_id()
        ref.dem.run(n, walls="trace")
        trace = {w: ref.dem.wall_force_trace(w) for w in ref.dem.walls}
        np.testing.assert_array_equal(pos, ref.dem.positions_by_id())
        np.testing.assert_array_equal(vel, ref.dem.velocities_by_id())
    # the spheres collided (the check above would be weak without contacts)
    assert np.abs(vel - v0).max() > 0.1 * np.abs(v0).max()
    with open_results(tmp_path / "driver" / "results.h5") as f:
        steps = f["walls/step"][:]
        np.testing.assert_array_equal(steps, np.arange(10, n + 1, 10))
        hit = False
        for w, forces in trace.items():
            recorded = f["walls"][w][:]
            # LIGGGHTS' reduce and NumPy's column sums add the same terms in another
            # order: equal to round-off of the largest term, hence the 1e-12 relative
            scale = max(np.abs(forces).max(), 1e-300)
            np.testing.assert_allclose(recorded, forces[steps - 1], rtol=0.0,
                                       atol=1e-12 * scale)
            hit = hit or bool(np.any(recorded))
        assert hit  # some sphere touched a wall at a recorded step
