"""The physics users expect, through the coupled driver: gravity and buoyancy, the
inner-fluid correction, stop conditions, spin and units in the results file, static
fields, periodic boxes and wall materials."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from coupling.driver import CoupledSimulation
from coupling.output import open_results
from coupling.scene import scene_from_dict
from lbm.lattice import C
from tests.scene_fixtures import SMALL_CHARGED_BOX, with_sections, without_fluid

#: A stiff-enough, dissipative contact: Rayleigh time 26 us (E = 1e7 Pa, d = 0.6 mm).
SOFT = {"youngs_modulus_pa": 1e7, "poisson_ratio": 0.17, "restitution": 0.5, "friction": 0.5}


def box_scene(**changes):
    """SMALL_CHARGED_BOX (16^3 nodes, d = 0.6 mm, a/dx = 2) without charge or field, in
    a fluid 10x more viscous than water: dt = 90 us, Stokes settling speed of quartz
    32 mm/s (lattice Mach 0.033)."""
    d = with_sections(SMALL_CHARGED_BOX, fluid={"density_kg_m3": 1000.0,
                                                "viscosity_pa_s": 0.01},
                      dem={"substeps": 20}, materials={"q": dict(SOFT)},
                      run={"seconds": 0.01})
    d["particles"][0]["charge_c"] = 0.0
    del d["fields"]
    d.update(copy.deepcopy(changes))
    return d


def run(d, path, **kwargs):
    scene = scene_from_dict(d)
    with CoupledSimulation(scene, path, progress=False, **kwargs) as sim:
        summary = sim.run()
    return scene, summary


def records(path, *names):
    with open_results(path / "results.h5") as f:
        return [f[name][:] for name in names]


# ------------------------------------------------------------------------------ gravity


def test_sphere_settles_onto_the_bottom_wall_and_rests_there(tmp_path):
    """Quartz in a viscous fluid falls 0.9 mm, lands (DEM contact) and comes to rest on
    the wall, which then carries exactly its buoyant weight; no drift into the wall."""
    d = box_scene(gravity={"acceleration_m_s2": [0.0, 0.0, -9.81]},
                  run={"seconds": 0.12, "stop_when": {"speed_below_m_s": 1e-5,
                                                      "after_s": 0.09}})
    scene, summary = run(d, tmp_path)
    assert summary.status.startswith("condition met: every particle is slower")
    assert "gravity" in summary.active_parts
    z, vz = records(tmp_path, "particles/position_m", "particles/velocity_m_s")
    z, vz = z[:, 0, 2], vz[:, 0, 2]
    r = 0.3e-3
    # it fell at close to its terminal speed (Stokes 32 mm/s, less the wall effects)
    assert -vz.min() > 0.01
    # at rest on the wall: the static Hertz overlap under 1.8 uN is 0.06 um
    assert abs(z[-1] - r) < 1e-7
    # and stays there: the last 100 records move by less than 0.01 um
    assert np.ptp(z[-100:]) < 1e-8
    (wall,) = records(tmp_path, "walls/zlo")
    p = scene.particles[0]
    weight = (p.density_kg_m3 - 1000.0) * math.pi / 6 * p.diameter_m ** 3 * 9.81
    # the force on the wall is the particle's push (-z), its buoyant weight once at rest
    # (the fluid's force then vanishes): 1 % covers the residual hydrodynamic force of
    # the last settling motion
    assert wall[-1, 2] == pytest.approx(-weight, rel=1e-2)


def test_dem_only_gravity_goes_to_liggghts(tmp_path):
    d = without_fluid(box_scene(gravity={"acceleration_m_s2": [0.0, 0.0, -9.81]},
                                run={"seconds": 2e-3}))
    d["output"] = {"particles_interval": 1}
    run(d, tmp_path)
    t, vz = records(tmp_path, "particles/time_s", "particles/velocity_m_s")
    # free fall from rest, exactly g t (velocity Verlet; before any contact)
    np.testing.assert_allclose(vz[:, 0, 2], -9.81 * t, rtol=1e-9, atol=1e-15)


def test_gravity_with_a_body_force_both_act(tmp_path):
    """[body_force] drives a channel flow along the periodic x axis while the particle
    settles along -z.  (In a box closed along x the same force would only build a
    pressure gradient, which pushes the particle the other way.)"""
    d = box_scene(gravity={"acceleration_m_s2": [0.0, 0.0, -9.81]},
                  body_force={"acceleration_m_s2": [2.0, 0.0, 0.0]}, run={"seconds": 0.01})
    d["domain"]["periodic"] = [True, False, False]
    _, summary = run(d, tmp_path)
    assert {"gravity", "body_force"} <= set(summary.active_parts)
    (v,) = records(tmp_path, "particles/velocity_m_s")
    assert v[-1, 0, 2] < -1e-3        # settling
    assert v[-1, 0, 0] > 1e-5         # carried along x by the driven fluid


# ------------------------------------------------------------------------------ inner fluid


def _released(rho_p, inner, tmp_path):
    """A sphere released with a velocity and a spin (and gravity unless neutrally
    buoyant) in the small box on a finer lattice (32^3 nodes, a/dx = 4, tau = 1, where
    the interior carries most of rho_f V); returns the velocity and spin records."""
    d = box_scene(run={"seconds": 0.01}, dem={"substeps": 40})  # Rayleigh time 14 us
    d["lattice"] = {"dx_m": 7.5e-5, "tau": 1.0, "inner_fluid": inner}
    p = d["particles"][0]
    p["density_kg_m3"] = rho_p
    p["velocity_m_s"] = [2e-3, 0.0, 0.0]
    p["angular_velocity_rad_s"] = [0.0, 0.0, 10.0]
    if rho_p != 1000.0:
        d["gravity"] = {"acceleration_m_s2": [0.0, 0.0, -9.81]}
    run(d, tmp_path)
    v, w = records(tmp_path, "particles/velocity_m_s", "particles/omega_rad_s")
    return v[:, 0], w[:, 0]


def _roughness(series):
    """Largest step-to-step zig-zag |x_{n+1} - 2 x_n + x_{n-1}| after the first 5 steps,
    over the largest |x| (an explicit update that is unstable alternates its sign)."""
    x = np.asarray(series)
    return float(np.abs(np.diff(x[5:], 2)).max() / np.abs(x).max())


@pytest.mark.parametrize("rho_p", [1170.0, 1000.0, 800.0])
def test_inner_fluid_correction_is_stable_near_and_below_neutral_buoyancy(rho_p, tmp_path):
    """The correction cancels the interior's share of the IMB force in the step that
    sets it (coupling.forces.InnerFluid), so the update stays smooth at rho_p/rho_f =
    1.17, 1.0 and 0.8; without it the particle carries rho_f V of extra inertia that the
    explicit update sees one step late, and rho_p < rho_f zig-zags."""
    v, w = _released(rho_p, "measured", tmp_path / "measured")
    assert np.isfinite(v).all() and np.isfinite(w).all()
    # smooth: measured 1e-3..1e-2 here; an unstable update gives O(1)
    assert _roughness(v[:, 0]) < 0.05
    assert _roughness(w[:, 2]) < 0.05
    # the viscous fluid slows the released sphere and its spin
    assert 0.0 < v[-1, 0] < 0.5 * 2e-3
    assert 0.0 < w[-1, 2] < 0.5 * 10.0


def test_without_the_correction_a_light_sphere_zig_zags(tmp_path):
    """The contrast of the test above (the mutation it guards against)."""
    v, _ = _released(800.0, "none", tmp_path)
    assert not np.isfinite(v).all() or _roughness(v[:, 0]) > 0.5


def test_periodic_box_conserves_momentum_with_the_inner_fluid(tmp_path):
    """A triply periodic box (no walls, no external force): the particle and the fluid
    outside it exchange momentum only, ``m_p v + P_fluid - P_int`` is constant to
    round-off; the sphere crosses the periodic seam."""
    d = box_scene(run={"seconds": 0.009})
    d["domain"]["periodic"] = [True, True, True]
    p = d["particles"][0]
    p["position_m"] = [2.3e-3, 1.2e-3, 1.2e-3]   # 0.1 mm from the x seam: straddles it
    p["velocity_m_s"] = [0.05, 0.0, 0.0]
    scene = scene_from_dict(d)
    totals = []

    def watch(sim):
        f = sim.fluid.f.reshape(15, -1)
        u = sim.units
        p_fluid = (C.T.astype(float) @ f.sum(axis=1)) * u.rho_kg_m3 * u.dx_m ** 4 / u.dt_s
        p_int = sim._inner.momentum[0] * u.rho_kg_m3 * u.dx_m ** 4 / u.dt_s
        mass = float(sim.dem.rmass_by_id()[0])
        totals.append(mass * sim.dem.velocities_by_id()[0] + p_fluid - p_int)

    with CoupledSimulation(scene, tmp_path, progress=False, stop_when=watch) as sim:
        summary = sim.run()
        x = sim.dem.positions_by_id()[0, 0]
    assert summary.status == "completed"
    assert x < 1.0e-3                       # crossed the seam at x = 2.4 mm, wrapped
    totals = np.array(totals)
    p0 = scene.particles[0].density_kg_m3 * math.pi / 6 * 6e-4 ** 3 * 0.05
    # exact momentum exchange: the change is round-off of sums over 4096 nodes
    assert np.abs(totals - totals[0]).max() < 1e-9 * p0
    with open_results(tmp_path / "results.h5") as f:
        assert "walls" not in f             # no wall at all


# ------------------------------------------------------------------------------ stop_when


def test_stop_callback_ends_the_run_with_its_reason(tmp_path):
    d = box_scene(run={"seconds": 0.01})

    def at_three(sim):
        return "three steps done" if sim.step == 3 else None

    _, summary = run(d, tmp_path, stop_when=at_three)
    assert summary.status == "condition met: three steps done at step 3"
    assert summary.steps == 3
    with open_results(tmp_path / "results.h5") as f:
        assert f.attrs["status"] == summary.status
        assert f["particles/step"][:].tolist() == [0, 1, 2, 3]


def test_stop_when_gap_to_a_wall(tmp_path):
    d = box_scene(gravity={"acceleration_m_s2": [0.0, 0.0, -9.81]},
                  run={"seconds": 0.1, "stop_when": {"wall": "zlo", "gap_below_m": 3e-4}})
    _, summary = run(d, tmp_path)
    assert summary.status.startswith("condition met: particle 1 is ")
    (z,) = records(tmp_path, "particles/position_m")
    gap = z[:, 0, 2] - 0.3e-3
    assert gap[-1] < 3e-4 <= gap[-2]        # stopped at the first step below


# ------------------------------------------------------------------------------ results file


def test_every_dataset_has_units_and_spin_round_trips(tmp_path):
    d = box_scene(run={"seconds": 9e-4})
    d["particles"][0]["angular_velocity_rad_s"] = [1.0, -2.0, 30.0]
    d["particles"][0]["charge_c"] = 1e-15
    d["fields"] = {"electric": {"amplitude_n_c": [1e3, 0.0, 0.0], "frequency_hz": 50.0}}
    d["output"] = {"particles_interval": 1, "fields_interval": 5}
    run(d, tmp_path)
    seen = []
    with open_results(tmp_path / "results.h5") as f:
        def visit(name, obj):
            if hasattr(obj, "shape"):
                seen.append(name)
                assert obj.attrs.get("units"), name
        f.visititems(visit)
        np.testing.assert_array_equal(f["particles/omega_rad_s"][0, 0], [1.0, -2.0, 30.0])
        assert f["particles/step"][0] == 0 and f["fields/step"][0] == 0
        assert f["particles/radius_m"][:].tolist() == [3e-4]
        assert f["particles/density_kg_m3"][:].tolist() == [2650.0]
        assert f["particles/charge_c"][:].tolist() == [1e-15]
        assert f["particles/type"][:].tolist() == [1]
        assert f["walls/zlo"].attrs["units"] == "N"
        assert f["particles/hydro_torque_n_m"].attrs["units"] == "N m"
        # the fluid resists the spin
        assert f["particles/hydro_torque_n_m"][-1, 0, 2] < 0.0
    assert {"particles/omega_rad_s", "particles/hydro_torque_n_m", "walls/xlo",
            "fields/u", "particles/radius_m"} <= set(seen)


