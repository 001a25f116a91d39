"""Stability at the extremes: every case ends in a correct result or a clear
refusal, never NaN output or a hang.

Lattices are tiny (8^3-16^3 nodes, or 1-D shear waves on (N, 2, 2) nodes) and runs short.
Most coupled scenes use a 2.4 mm box on 16^3 nodes.
"""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scene_fixtures import SMALL_CHARGED_BOX, with_sections, without_fluid

from coupling.scene import SceneError, scene_from_dict
from lbm.imb import IMBCoupling
from lbm.solver import LBMSolver

#: The shared small scene (tests/scene_fixtures.py), run for ten LBM steps.
BASE: dict[str, Any] = {**SMALL_CHARGED_BOX, "run": {"seconds": 10 * 9e-4}}
DT_LBM_S = 9e-4


def scene_dict(**changes: Any) -> dict[str, Any]:
    """A deep copy of BASE with top-level sections replaced."""
    return with_sections(BASE, **changes)


def dem_only_dict(**changes: Any) -> dict[str, Any]:
    """:func:`scene_dict` without fluid (DEM steps of 4.5 us, ten LBM steps' time)."""
    return without_fluid(scene_dict(**changes))


def run_scene(d: dict[str, Any], out: Path, **kw: Any):
    from coupling.driver import CoupledSimulation

    sim = CoupledSimulation(scene_from_dict(d), out, progress=False, **kw)
    try:
        return sim.run(), sim
    finally:
        sim.close()


def problems_of(exc: SceneError) -> dict[str, str]:
    return dict(exc.problems)


# ----------------------------------------------------------------------------- tau


def shear_wave(tau: float, n: int, u0: float, steps: int) -> tuple[float, float, float]:
    """Decay of u_x = u0 sin(2 pi z / n) on (n, 2, 2) periodic nodes after ``steps``.

    Returns (amplitude / u0, analytic exp(-nu k^2 t), relative mass change).
    """
    fl = LBMSolver((n, 2, 2), tau, periodic=True)
    z = np.arange(n) + 0.5
    u = np.zeros((3, n, 2, 2))
    u[0] = u0 * np.sin(2.0 * np.pi * z / n)[:, None, None]
    fl.initialize(1.0, u)
    m0 = fl.total_mass()
    fl.step(steps)
    fl.check_health()
    ux = fl.velocity()[0, :, 0, 0]
    amp = 2.0 * float(np.mean(ux * np.sin(2.0 * np.pi * z / n))) / u0
    nu = (tau - 0.5) / 3.0
    return amp, math.exp(-nu * (2.0 * math.pi / n) ** 2 * steps), fl.total_mass() / m0 - 1.0


def test_tau_half_plus_is_stable_and_inviscid():
    """tau = 1/2 + 1e-9 (nu = 3e-10): BGK stays bounded (no growth, no NaN) for 20k steps.

    The analytic decay factor is 1 - 1e-6.  The equilibrium start has no
    non-equilibrium part, which at omega -> 2 leaves an undamped ghost oscillation of a
    few per cent in the measured amplitude (measured: 0.974-0.999 between steps 1 and
    20000), so we accept [0.95, 1 + 1e-9]: any instability would push it above 1.
    """
    for steps in (1, 11, 2000, 20000):
        amp, analytic, dm = shear_wave(0.5 + 1e-9, 16, 0.05, steps)
        assert analytic > 1 - 1e-5
        assert 0.95 <= amp <= 1.0 + 1e-9, (steps, amp)
        # mass: 20000 steps of float64 rounding, measured 2.2e-12 (a systematic
        # ~1e-16 per step); 1e-10 is 50x that and far below any real leak.
        assert abs(dm) < 1e-10


def test_tau_half_plus_scene_is_refused_not_a_hang():
    """A scene at tau = 1/2 + 1e-9 has dt = 7.5e-15 s: five 50 Hz cycles would be 1.3e13
    coupled steps.  It must be refused up front (it would never finish)."""
    d = scene_dict(lattice={"dx_m": 1.5e-4, "tau": 0.5 + 1e-9}, run={"cycles": 5.0})
    with pytest.raises(SceneError) as err:
        scene = scene_from_dict(d)
        print("accepted: n_steps =", scene.derived.n_steps)
    # refused by the step-count check, whose message points at tau
    assert "run.max_steps" in problems_of(err.value)
    assert "tau" in str(err.value)


def test_large_tau_stable_and_converges_second_order():
    """tau = 10 (nu = 3.17): stable, and the shear-wave decay converges to
    exp(-nu k^2 t) at second order in k dx (the BGK error at large tau scales with
    ((tau - 1/2) k dx)^2; measured 44 % at n = 64, so the hydrodynamic limit needs long
    waves).  Times are one e-folding, t = 1 / (nu k^2)."""
    errors = []
    for n in (128, 256):
        steps = round(1.0 / ((10.0 - 0.5) / 3.0 * (2.0 * math.pi / n) ** 2))
        amp, analytic, dm = shear_wave(10.0, n, 0.05, steps)
        assert np.isfinite(amp) and 0.0 < amp < 1.0
        assert abs(dm) < 1e-12  # a few hundred steps of rounding (measured < 1e-14)
        errors.append(abs(amp / analytic - 1.0))
    order = math.log2(errors[0] / errors[1])
    # second order: the ratio of errors for a doubled wavelength is 4 (order 2); allow
    # 1.7-2.3 for the next-order terms at these wavelengths
    assert 1.7 < order < 2.3, (errors, order)
    assert errors[1] < 0.05  # ~3 % at n = 256 from the n^-2 law through 44 % at n = 64


def test_large_tau_scene_refused_with_numbers():
    """tau = 10 at dx = 150 um: dt = 71 ms (> the 20 ms field period); the pre-flight
    refuses it because the particle's lattice Mach number would be ~3."""
    d = scene_dict(lattice={"dx_m": 1.5e-4, "tau": 10.0})
    with pytest.raises(SceneError) as err:
        scene_from_dict(d)
    msg = problems_of(err.value)["lattice.mach_limit"]
    assert "lattice Mach number of" in msg and "use a smaller dt_s" in msg


def test_lbm_solver_refuses_tau_at_half():
    with pytest.raises(ValueError, match="tau must be > 1/2"):
        LBMSolver((8, 8, 8), 0.5)
    with pytest.raises(SceneError) as err:
        scene_from_dict(scene_dict(lattice={"dx_m": 1.5e-4, "tau": 0.5}))
    assert "lattice.tau" in problems_of(err.value)


# ----------------------------------------------------------------------------- Mach


def _charge_for_mach(target: float) -> float:
    """Charge giving the pre-flight Mach estimate ``target`` (the start-up estimate is
    linear in q)."""
    est = scene_from_dict(scene_dict()).derived.startup_mach_estimate
    return 5e-16 * target / est


def test_mach_just_above_limit_refused_with_numbers():
    d = scene_dict()
    d["particles"][0]["charge_c"] = _charge_for_mach(0.101)
    with pytest.raises(SceneError) as err:
        scene_from_dict(d)
    msg = problems_of(err.value)["lattice.mach_limit"]
    assert "lattice Mach number of 0.101 > mach_limit = 0.1" in msg
    assert "m/s" in msg and "smaller dt_s" in msg


def test_mach_just_below_limit_runs(tmp_path):
    """Initial speed at a pre-flight lattice Mach 0.099 (the estimate includes |v0|):
    accepted, and the run completes with every recorded value finite and the particle
    slowed by drag."""
    from coupling.scene import MACH_STARTUP_FACTOR

    d = scene_dict(fields={}, run={"seconds": 5 * DT_LBM_S})
    v = 0.099 / MACH_STARTUP_FACTOR / math.sqrt(3.0) * 1.5e-4 / DT_LBM_S
    d["particles"][0].update(charge_c=0.0, velocity_m_s=[v, 0.0, 0.0])
    scene = scene_from_dict(d)
    assert scene.derived.startup_mach_estimate == pytest.approx(0.099, rel=1e-9)
    summary, _sim = run_scene(d, tmp_path, health_interval=1)
    assert summary.status == "completed" and summary.steps == 5
    from coupling.output import open_results

    with open_results(summary.outputs["hdf5"]) as h5:
        vel = h5["particles/velocity_m_s"][...]
        assert h5.attrs["status"] == "completed"
    assert np.isfinite(vel).all()
    assert 0.0 < vel[-1, 0, 0] < v  # decelerated by the fluid, still moving forward


# ----------------------------------------------------------------------------- forcing


def test_huge_qe0_with_fluid_refused_by_preflight():
    """q E0 = 1e-3 N would carry the sphere across the box in one step; refused up front
    with the numbers and what to change."""
    d = scene_dict()
    d["particles"][0]["charge_c"] = 1e-12
    with pytest.raises(SceneError) as err:
        scene_from_dict(d)
    msg = problems_of(err.value)["lattice.mach_limit"]
    assert "weaker forcing" in msg and "lattice Mach number of" in msg


def test_transient_overshoot_refused_by_preflight():
    """q E0 = 1e-6 N: steady Mach 0.077 under the limit, but its start-up transient
    overshoots it within 20 steps; the pre-flight holds the start-up estimate to the limit
    and refuses it."""
    d = scene_dict(run={"seconds": 20 * DT_LBM_S})
    d["particles"][0]["charge_c"] = 1e-15
    with pytest.raises(SceneError) as err:
        scene_from_dict(d)
    assert "start-up" in problems_of(err.value)["lattice.mach_limit"]
    d["lattice"]["mach_limit"] = 1.0
    assert scene_from_dict(d).derived.mach_estimate < 0.1  # the steady estimate alone


def test_guard_stops_what_the_preflight_cannot_see(tmp_path):
    """Two spheres of opposite charge 0.2 mm apart, no applied field: the pre-flight's
    speed estimate (the response to the applied field) is 0, but their Coulomb attraction
    (1.4e-6 N) takes them past lattice Mach 0.1 within a few steps.  The guard stops the
    run with the step number, the HDF5 file is marked stopped and the checkpoint holds
    the last good (finite) state."""
    from coupling.driver import SimulationError
    from coupling.output import open_results, read_checkpoint

    p0 = SMALL_CHARGED_BOX["particles"][0]
    d = scene_dict(fields={}, run={"seconds": 20 * DT_LBM_S},
                   particles=[dict(p0, position_m=[0.8e-3, 1.2e-3, 1.2e-3], charge_c=1e-11),
                              dict(p0, position_m=[1.6e-3, 1.2e-3, 1.2e-3], charge_c=-1e-11)])
    assert scene_from_dict(d).derived.startup_mach_estimate == 0.0
    with pytest.raises(SimulationError) as err:
        run_scene(d, tmp_path, health_interval=1)
    exc = err.value
    assert 1 <= exc.step < 20
    assert "Mach" in str(exc) and f"step {exc.step}" in str(exc)
    ck = read_checkpoint(exc.checkpoint)
    assert ck.step == exc.step - 1
    for arr in ck.arrays.values():
        assert np.isfinite(arr).all()
    # a check every step rotates the good-state buffer every step: the kept populations
    # and particles are those of step ck.step, as the same run stopped there gives them
    # (LIGGGHTS and the kernels are deterministic in one process)
    if ck.step > 0:
        from coupling.driver import CoupledSimulation

        short = dict(d, run={"seconds": ck.step * DT_LBM_S})
        with CoupledSimulation(scene_from_dict(short), tmp_path / "ref", progress=False,
                               health_interval=1) as ref:
            assert ref.run().steps == ck.step
            np.testing.assert_array_equal(ck.arrays["f"], ref.fluid.f)
            np.testing.assert_array_equal(ck.arrays["positions_m"], ref.dem.positions_by_id())
    with open_results(tmp_path / "results.h5") as h5:
        assert h5.attrs["status"].startswith("stopped:")
        assert h5.attrs["status"].endswith(f"at step {exc.step}")
        assert np.isfinite(h5["particles/velocity_m_s"][...]).all()


def test_particle_through_wall_in_one_step_is_guarded(tmp_path):
    """DEM-only (no Mach pre-flight): a static 1e9 N/C field on 1e-6 C gives 1e3 N on a
    0.3 mg sphere, ~40 mm per 4.5 us step: through the wall in the first step."""
    from coupling.driver import SimulationError

    d = dem_only_dict(fields={"electric": {"amplitude_n_c": [1e9, 0.0, 0.0],
                                           "frequency_hz": 0.0}},
                      run={"seconds": 20 * 4.5e-6})
    d["particles"][0]["charge_c"] = 1e-6
    with pytest.raises(SimulationError) as err:
        run_scene(d, tmp_path, health_interval=1)
    assert err.value.step == 1


# ----------------------------------------------------------------------------- start state


def test_overlapping_particles_and_wall_refused_with_key_paths():
    d = scene_dict()
    p0 = d["particles"][0]
    d["particles"] = [dict(p0, position_m=[1.0e-3, 1.2e-3, 1.2e-3]),
                      dict(p0, position_m=[1.5e-3, 1.2e-3, 1.2e-3]),   # 0.5 mm < d
                      dict(p0, position_m=[0.2e-3, 1.2e-3, 1.2e-3])]   # x < r: in the wall
    with pytest.raises(SceneError) as err:
        scene_from_dict(d)
    probs = problems_of(err.value)
    assert "overlaps particles[0]" in probs["particles[1].position_m"]
    assert "particle outside the domain" in probs["particles[2].position_m"]
    assert "[r, L - r]" in probs["particles[2].position_m"]


def _imb_force(positions, radii, velocities, shape=(16, 16, 16), steps=3):
    fl = LBMSolver(shape, 0.8, periodic=True)
    imb = IMBCoupling(shape, 0.8, periodic=(True, True, True), subcells=4)
    imb.set_particles(np.asarray(positions, float), np.asarray(radii, float),
                      np.asarray(velocities, float))
    for _ in range(steps):
        imb.step(fl.f, fl.f_next)
        fl.swap()
    fl.check_health()
    return imb, imb.force.copy(), imb.torque.copy()


def test_particle_on_periodic_boundary_and_on_node():
    """A sphere (a = 2.5 dx) centred exactly on the periodic seam x = 0 and on the node
    (y, z) = 8.5: the force equals (to rounding) that of the same sphere shifted by half
    the box onto the node x = 8.5, and mirror symmetry about y and z makes F_y, F_z and
    the torque vanish."""
    v = [[0.01, 0.0, 0.0]]
    _, f_seam, t_seam = _imb_force([[0.0, 8.5, 8.5]], [2.5], v)
    _, f_mid, _ = _imb_force([[8.0, 8.5, 8.5]], [2.5], v)
    assert f_seam[0, 0] < 0.0  # drag opposes the motion
    # translation by a whole number of nodes: same footprint, only summation order
    # differs, so agreement to a few ulp of the force scale
    np.testing.assert_allclose(f_seam, f_mid, rtol=0, atol=1e-12 * abs(f_mid[0, 0]))
    scale = abs(f_seam[0, 0])
    # symmetric footprint: the transverse parts cancel node by node up to rounding
    assert abs(f_seam[0, 1]) < 1e-10 * scale and abs(f_seam[0, 2]) < 1e-10 * scale
    assert np.abs(t_seam).max() < 1e-10 * scale * 2.5
    _, f_node, _ = _imb_force([[8.5, 8.5, 8.5]], [2.5], v)
    assert abs(f_node[0, 1]) < 1e-10 * abs(f_node[0, 0])


def test_particles_sharing_nodes_symmetric():
    """Two spheres (a = 2.5 dx) with a 0.4 dx gap share partially covered nodes; moving
    towards each other at equal speeds, the mirror plane x = 8.5 makes their forces
    equal and opposite, the transverse parts zero, and the summed weight B <= 1."""
    pos = [[8.5 - 2.7, 8.5, 8.5], [8.5 + 2.7, 8.5, 8.5]]
    vel = [[0.01, 0.0, 0.0], [-0.01, 0.0, 0.0]]
    imb, f, t = _imb_force(pos, [2.5, 2.5], vel)
    nodes = [set(imb.entry_node[imb.offsets[p]:imb.offsets[p] + imb.counts[p]].tolist())
             for p in (0, 1)]
    assert nodes[0] & nodes[1], "the test needs shared nodes"
    assert np.isfinite(t).all()  # the torque is not checked otherwise
    assert imb.weight_field().max() <= 1.0 + 1e-12
    scale = abs(f[0, 0])
    assert f[0, 0] < 0.0  # each is pushed back by the squeezed fluid
    # mirror images: the same sums in mirrored order, equal to rounding
    assert abs(f[0, 0] + f[1, 0]) < 1e-10 * scale
    assert np.abs(f[:, 1:]).max() < 1e-10 * scale


# ----------------------------------------------------------------------------- none / many


def test_zero_particles_fluid_only_runs(tmp_path):
    d = scene_dict(body_force={"acceleration_m_s2": [1e-3, 0.0, 0.0]},
                   output={"particles_interval": 1, "fields_interval": 5})
    d.pop("particles")
    d.pop("dem")
    d.pop("fields")
    summary, sim = run_scene(d, tmp_path)
    assert summary.status == "completed" and summary.steps == 10
    assert sim.dem is None and sim.imb is None and sim.em is None
    assert summary.active_parts == ["lbm", "body_force"]
    rho, u = sim.fluid_fields_si()
    assert np.isfinite(rho).all() and np.isfinite(u).all()
    assert u[0].mean() > 0.0  # driven along +x


def test_coulomb_dominated_guarded(tmp_path):
    """Two 1e-10 C spheres 0.9 mm apart, no field: the pre-flight sees no forcing (it
    estimates the field response only), k q^2 / r^2 = 1.1e-4 N throws them apart, and the
    guard stops the run at the first check with the Mach numbers."""
    from coupling.driver import SimulationError

    d = scene_dict(fields={})
    p0 = d["particles"][0]
    d["particles"] = [dict(p0, position_m=[0.75e-3, 1.2e-3, 1.2e-3], charge_c=1e-10),
                      dict(p0, position_m=[1.65e-3, 1.2e-3, 1.2e-3], charge_c=1e-10)]
    with pytest.raises(SimulationError) as err:
        run_scene(d, tmp_path, health_interval=1)
    assert err.value.step == 1 and "Mach" in str(err.value)


def test_coulomb_dominated_guarded_default_interval(tmp_path):
    from coupling.driver import SimulationError

    d = scene_dict(fields={})
    p0 = d["particles"][0]
    d["particles"] = [dict(p0, position_m=[0.75e-3, 1.2e-3, 1.2e-3], charge_c=1e-9),
                      dict(p0, position_m=[1.65e-3, 1.2e-3, 1.2e-3], charge_c=1e-9)]
    with pytest.raises(SimulationError):
        run_scene(d, tmp_path)


# ----------------------------------------------------------------------------- long runs


def test_long_run_mass_drift_with_moving_particle():
    """20k steps (50 periods) of an 8^3 closed box with a sphere (a = 1.6 dx) oscillating
    along x, re-mapped every step (IMB, NBB, Eq. 14-17): total fluid mass is conserved to
    float64 rounding.  Streaming, bounce-back and BGK conserve mass exactly, and the NBB
    solid term sums to zero over q, so only rounding remains: measured |dm/m| ~ 1e-16 per
    step (1.6e-12 after 20k, falling steadily); 1e-10 is 60x that and would catch any real
    leak (an O(eps u) source is ~1e-5 per step)."""
    n, tau, steps = 8, 0.7, 20000
    fl = LBMSolver((n, n, n), tau, periodic=False)
    imb = IMBCoupling((n, n, n), tau, periodic=(False, False, False), subcells=2)
    amp, period = 0.6, 400.0
    w = 2.0 * math.pi / period
    imb.set_particles(np.array([[4.0, 4.0, 4.0]]), np.array([1.6]))
    m0 = fl.total_mass()
    pos = np.zeros((1, 3))
    vel = np.zeros((1, 3))
    om = np.zeros((1, 3))
    for t in range(steps):
        pos[0] = (4.0 + amp * math.sin(w * t), 4.0, 4.0)
        vel[0, 0] = amp * w * math.cos(w * t)
        imb.update_particles(pos, vel, om)
        imb.step(fl.f, fl.f_next)
        fl.swap()
    fl.check_health()
    assert abs(fl.total_mass() / m0 - 1.0) < 1e-10


def test_long_coupled_run_mass_drift(tmp_path):
    """2000 coupled steps (LBM + IMB + DEM + EM) of a 12^3 closed box with a driven sphere:
    relative fluid-mass change below 1e-10 (measured 1.8e-13; see above for the bound)."""
    from coupling.driver import CoupledSimulation

    d = scene_dict(fluid={"density_kg_m3": 1000.0, "viscosity_pa_s": 1e-2},
                   lattice={"dx_m": 2e-4, "tau": 0.62}, dem={"substeps": 25},
                   run={"seconds": 2000 * 1.6e-4}, output={"particles_interval": 1000})
    d["materials"]["q"]["youngs_modulus_pa"] = 5e6
    d["particles"][0]["charge_c"] = 1e-15
    with CoupledSimulation(scene_from_dict(d), tmp_path, progress=False) as sim:
        sim.build()
        m0 = sim.fluid.total_mass()
        summary = sim.run()
        assert summary.steps == 2000
        assert abs(sim.fluid.total_mass() / m0 - 1.0) < 1e-10


# ----------------------------------------------------------------------------- process


def test_small_box_does_not_kill_the_process(tmp_path):
    """A 1.2 mm box (8^3 nodes) once ended the process (box.in's lattice-fill region was
    empty: a LIGGGHTS ERROR calls exit(1)); run in a child so a regression fails here."""
    code = textwrap.dedent(f"""
        import copy, sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from test_extremes import scene_dict
        from coupling.scene import scene_from_dict
        from coupling.driver import CoupledSimulation
        d = scene_dict(domain={{"kind": "box", "size_m": [1.2e-3] * 3,
                                "wall_material": "q"}})
        d["particles"][0]["position_m"] = [0.6e-3] * 3
        d["particles"][0]["diameter_m"] = 3e-4
        d["particles"][0]["charge_c"] = 1e-17
        d["dem"] = {{"substeps": 400}}
        try:
            s = scene_from_dict(d)
        except ValueError:
            sys.exit(0)          # refused: acceptable
        with CoupledSimulation(s, {str(tmp_path)!r}, progress=False) as sim:
            sim.run()
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
