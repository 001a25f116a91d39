"""Scene sections for the physics users expect: gravity, static fields, spin, periodic
boxes, stop conditions, the inner fluid -- parsing, checks and pre-flight estimates."""

from __future__ import annotations

import copy
import math

import pytest

from coupling.scene import SceneError, bundled_scene, bundled_scene_names, scene_from_dict
from lbm import analytic
from tests.scene_fixtures import SMALL_CHARGED_BOX, with_sections, without_fluid


def problems(d):
    with pytest.raises(SceneError) as err:
        scene_from_dict(d)
    return dict(err.value.problems)


def settling_box(**changes):
    """SMALL_CHARGED_BOX without charge or field, with gravity along -z, in a fluid 50x
    more viscous than water (Stokes speed 6.5 mm/s: lattice Mach 1.4e-3)."""
    d = with_sections(SMALL_CHARGED_BOX, gravity={"acceleration_m_s2": [0.0, 0.0, -9.81]},
                      run={"seconds": 0.01}, dem={"substeps": 4},
                      fluid={"density_kg_m3": 1000.0, "viscosity_pa_s": 0.05})
    d["particles"][0]["charge_c"] = 0.0
    del d["fields"]
    d.update(copy.deepcopy(changes))
    return d


# ------------------------------------------------------------------------------ to_dict


def test_bundled_scenes_write_no_new_key():
    """Absent new sections and new keys at their default stay out of to_dict, so that
    existing scenes (and the sweep points built from them) keep their dicts."""
    new_keys = {"gravity", "inner_fluid", "periodic", "stop_when", "angular_velocity_rad_s"}

    def keys(obj):
        if isinstance(obj, dict):
            for k, v in obj.items():
                yield k
                yield from keys(v)
        elif isinstance(obj, list):
            for v in obj:
                yield from keys(v)

    for name in bundled_scene_names():
        assert not new_keys & set(keys(bundled_scene(name).to_dict())), name


def test_new_keys_round_trip_when_given():
    d = settling_box(run={"seconds": 0.01, "stop_when": {"wall": "zlo", "gap_below_m": 1e-4,
                                                         "after_s": 0.001}})
    d["lattice"]["inner_fluid"] = "none"
    d["domain"]["periodic"] = [True, True, False]
    d["particles"][0]["angular_velocity_rad_s"] = [0.0, 0.0, 50.0]
    scene = scene_from_dict(d)
    out = scene.to_dict()
    assert out["gravity"] == {"acceleration_m_s2": [0.0, 0.0, -9.81]}
    assert out["lattice"]["inner_fluid"] == "none"
    assert out["domain"]["periodic"] == [True, True, False]
    assert out["particles"][0]["angular_velocity_rad_s"] == [0.0, 0.0, 50.0]
    assert out["run"]["stop_when"] == {"wall": "zlo", "gap_below_m": 1e-4, "after_s": 0.001}
    assert scene_from_dict(out) == scene
    assert scene.domain.wall_names == ("zlo", "zhi")


# ------------------------------------------------------------------------------ gravity


def test_gravity_checks_name_the_key():
    assert "gravity.acceleration_m_s2" in problems(
        settling_box(gravity={"acceleration_m_s2": [0.0, 0.0, 0.0]}))
    no_particles = settling_box()
    del no_particles["particles"], no_particles["dem"]
    no_particles["domain"].pop("wall_material")
    assert "acts on particles only" in problems(no_particles)["gravity"]
    assert "gravity.acceleration_m_s2" in problems(settling_box(gravity={}))
    assert "gravity.g" in problems(settling_box(gravity={"g": 9.81}))


def test_settling_speed_enters_the_preflight():
    """The pre-flight speed is the Stokes / Schiller-Naumann terminal speed of the
    buoyant weight (lbm.analytic.settling_terminal_speed), the same call."""
    scene = scene_from_dict(settling_box())
    p = scene.particles[0]
    ref = analytic.settling_terminal_speed(p.diameter_m, p.density_kg_m3,
                                           scene.fluid.density_kg_m3,
                                           scene.fluid.viscosity_pa_s, 9.81)
    assert scene.derived.particle_speed_estimate_m_s == ref
    # a sphere that falls at Mach > limit is refused before anything runs
    heavy = settling_box(gravity={"acceleration_m_s2": [0.0, 0.0, -9.81e3]})
    assert "lattice.mach_limit" in problems(heavy)


def test_schiller_naumann_terminal_speed_balances_weight_and_drag():
    d, rho_p, rho_f, mu, g = 0.015, 1120.0, 960.0, 0.058, 9.81
    u = analytic.settling_terminal_speed(d, rho_p, rho_f, mu, g)
    re = rho_f * u * d / mu
    weight = (rho_p - rho_f) * math.pi / 6 * d ** 3 * g
    drag = 3 * math.pi * mu * d * u * (1 + 0.15 * re ** 0.687)
    # the bisection stops at 1e-15 of the Stokes speed
    assert drag == pytest.approx(weight, rel=1e-12)
    # a light sphere rises at the speed of the same density difference
    assert analytic.settling_terminal_speed(d, 2 * rho_f - rho_p, rho_f, mu, g) == \
        pytest.approx(u, rel=1e-12)
    # the Stokes limit for Re -> 0: at Re = 9e-7 the correction 0.15 Re^0.687 is 1.05e-5
    tiny = analytic.settling_terminal_speed(1e-6, 2650.0, 1000.0, 1e-3, g)
    stokes = 1650 * g * 1e-12 / 18e-3
    assert 0.9e-5 < 1.0 - tiny / stokes < 1.2e-5


def test_dem_only_gravity_estimate_is_the_free_fall_through_the_box():
    d = without_fluid(settling_box())
    scene = scene_from_dict(d)
    assert scene.derived.particle_speed_estimate_m_s == pytest.approx(
        math.sqrt(2 * 9.81 * 2.4e-3), rel=1e-12)


# ------------------------------------------------------------------------------ periodic


def test_periodic_box_needs_a_cutoff_for_charged_pairs_and_room_for_footprints():
    d = with_sections(SMALL_CHARGED_BOX, run={"seconds": 1e-3})
    d["domain"]["periodic"] = [True, True, True]
    d["particles"].append({"position_m": [0.3e-3] * 3, "diameter_m": 6e-4,
                           "density_kg_m3": 2650.0, "charge_c": 5e-16, "material": "q"})
    assert "half the shortest periodic length" in problems(d)["coulomb.cutoff_m"]
    d["coulomb"] = {"cutoff_m": 1.0e-3}
    assert scene_from_dict(d).domain.wall_names == ()
    big = copy.deepcopy(d)
    big["particles"] = big["particles"][:1]
    big["particles"][0]["diameter_m"] = 2.3e-3
    assert "meet its own image" in problems(big)["particles[0].diameter_m"]
    bad = copy.deepcopy(d)
    bad["domain"]["periodic"] = [True, "yes", False]
    assert "domain.periodic" in problems(bad)


# ------------------------------------------------------------------------------ stop_when


def test_stop_when_checks():
    def with_stop(stop):
        return settling_box(run={"seconds": 0.01, "stop_when": stop})

    assert "unknown wall" in problems(with_stop({"wall": "bottom", "gap_below_m": 1e-4}))[
        "run.stop_when.wall"]
    assert "give at least one condition" in problems(with_stop({}))["run.stop_when"]
    assert "run.stop_when.gap_below_m" in problems(with_stop({"wall": "zlo"}))
    assert "run.stop_when.after_s" in problems(with_stop({"speed_below_m_s": 1e-3,
                                                          "after_s": 0.02}))
    assert "run.stop_when.speeed_below_m_s" in problems(with_stop({"speeed_below_m_s": 1}))
    ok = scene_from_dict(with_stop({"speed_below_m_s": 1e-3, "after_s": 0.005}))
    assert ok.run.stop_when.speed_below_m_s == 1e-3


# ------------------------------------------------------------------------------ spin, inner fluid


def test_initial_spin_enters_the_preflight_and_inner_fluid_is_checked():
    d = settling_box()
    d["particles"][0]["angular_velocity_rad_s"] = [0.0, 0.0, 400.0]
    scene = scene_from_dict(d)
    # |omega| a = 400 * 3e-4 = 0.12 m/s, above the settling speed
    assert scene.derived.particle_speed_estimate_m_s == pytest.approx(0.12, rel=1e-12)
    d["lattice"]["inner_fluid"] = "sphere"
    assert "lattice.inner_fluid" in problems(d)
