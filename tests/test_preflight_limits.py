"""The pre-flight limits set from ``emlbdem study stability``'s measurements.

* Mach: the pre-flight holds the start-up peak estimate (steady amplitude plus the
  transient of a start from rest, ``coupling.scene.startup_speed_estimate``) times the
  measured factor ``MACH_STARTUP_FACTOR`` to ``lattice.mach_limit``.  A scene it accepts
  finishes at its defaults; a scene held to the steady estimate alone (0.099) reaches
  fluid Mach 0.131 at step 100, where the run-time guard stops it.
* DEM step: ``dem.rayleigh_fraction_limit`` defaults to ``RAYLEIGH_FRACTION_LIMIT``, the
  measured limit of accurate contacts with a margin (coupling/scene/sections.py).
"""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scene_fixtures import SMALL_CHARGED_BOX, dem_wall_impact

from coupling.driver import CoupledSimulation
from coupling.output import open_results
from coupling.scene import (
    MACH_STARTUP_FACTOR,
    MACH_STARTUP_FACTOR_COARSE,
    RAYLEIGH_FRACTION_LIMIT,
    SceneError,
    bundled_scene,
    lattice_mach,
    scene_from_dict,
)
from lbm.analytic import rayleigh_time_step


def default_with_charge(scale: float) -> dict:
    d = copy.deepcopy(bundled_scene().to_dict())
    d["particles"][0]["charge_c"] *= scale
    return d


def test_report_scene_at_steady_estimate_0099_is_refused(tmp_path):
    """The default scene with the charge raised until the steady Mach estimate is 0.099:
    run past the pre-flight (mach_limit 1.0) it goes above Mach 0.1 within its first 120
    steps (the start-up peak, ~0.13); its start-up estimate is ~0.2, refused with the
    numbers."""
    steady = bundled_scene().derived.mach_estimate
    d = default_with_charge(0.099 / steady)
    d["lattice"]["mach_limit"] = 1.0
    d["run"] = {"seconds": 120 * 1e-4}
    s = scene_from_dict(d)
    assert s.derived.mach_estimate == pytest.approx(0.099, rel=1e-9)
    assert s.derived.startup_mach_estimate > 0.1
    with CoupledSimulation(s, tmp_path, progress=False) as sim:
        assert sim.run().status == "completed"
    with open_results(tmp_path / "results.h5") as h5:
        vel = h5["particles/velocity_m_s"][...]
    peak = lattice_mach(float(np.sqrt((vel ** 2).sum(axis=-1)).max()), 1e-4, 5e-5)
    assert 0.1 < peak < s.derived.startup_mach_estimate
    d["lattice"]["mach_limit"] = 0.1
    with pytest.raises(SceneError) as err:
        scene_from_dict(d)
    msg = dict(err.value.problems)["lattice.mach_limit"]
    assert "start-up peak" in msg and "> mach_limit = 0.1" in msg


def test_scene_just_under_the_new_limit_runs_to_completion(tmp_path):
    """The default scene with the charge set for a pre-flight (start-up) Mach estimate
    of 0.099: accepted, and it runs its 1000 steps to the end under the guard, with the
    largest particle and fluid lattice Mach numbers below the limit."""
    startup = bundled_scene().derived.startup_mach_estimate
    d = default_with_charge(0.099 / startup)
    d["output"]["fields_interval"] = 10
    scene = scene_from_dict(d)
    assert scene.derived.startup_mach_estimate == pytest.approx(0.099, rel=1e-9)
    with CoupledSimulation(scene, tmp_path, progress=False) as sim:
        summary = sim.run()
    assert summary.status == "completed" and summary.steps == scene.derived.n_steps == 1000
    with open_results(tmp_path / "results.h5") as h5:
        vel = h5["particles/velocity_m_s"][...]
        u = h5["fields/u"][...]
    dt, dx = scene.derived.lbm_dt_s, scene.lattice.dx_m
    particle = lattice_mach(float(np.sqrt((vel ** 2).sum(axis=-1)).max()), dt, dx)
    fluid = lattice_mach(float(np.sqrt((u.astype(float) ** 2).sum(axis=1)).max()), dt, dx)
    assert max(particle, fluid) < 0.1
    # the start-up estimate is not far above what the run reached (the factor is measured)
    assert max(particle, fluid) > 0.5 * 0.099 / MACH_STARTUP_FACTOR


def dem_only_bounce(fraction: float) -> dict:
    """One sphere (E = 1e7 Pa) hitting a box wall at 1 m/s (2.8 Rayleigh times of contact),
    no fluid, with DEM steps of ``fraction`` Rayleigh times."""
    t_r = rayleigh_time_step(3e-4, 2650.0, 1e7, 0.17)
    return dem_wall_impact("q", 1e7, 6e-4, 1e-7, 1.0, fraction * t_r, 30 * t_r, 1)


def test_dem_preflight_is_set_at_the_measured_limit_with_its_margin(tmp_path):
    """DEM steps of 0.3 Rayleigh times are accepted,
    and the 1 m/s wall bounce keeps its restitution within 1 % (it is 1.8 % off at 0.5,
    6 % at 1.0: coupling/studies/dem_step.py); just above the limit is refused with the
    numbers."""
    assert RAYLEIGH_FRACTION_LIMIT == 0.3
    with pytest.raises(SceneError) as err:
        scene_from_dict(dem_only_bounce(1.01 * RAYLEIGH_FRACTION_LIMIT))
    assert "rayleigh_fraction_limit = 0.3" in dict(err.value.problems)["dem.dt_s"]
    scene = scene_from_dict(dem_only_bounce(0.999 * RAYLEIGH_FRACTION_LIMIT))
    with CoupledSimulation(scene, tmp_path, progress=False) as sim:
        summary = sim.run()
    assert summary.status == "completed"
    with open_results(tmp_path / "results.h5") as h5:
        vx = h5["particles/velocity_m_s"][-1, 0, 0]
    assert vx == pytest.approx(0.9 * 1.0, rel=0.01)
    assert math.isfinite(vx)


REGRESSION = json.loads((Path(__file__).parent / "regression" / "stability_ci.json").read_text())


def test_mach_factors_cover_the_measured_start_up_peaks_with_their_margins():
    """The pre-flight's factors are the measured largest peak over the start-up estimate
    (tests/regression/stability_ci.json) times a margin of 1.05-1.15: at or above every
    measured peak, and not far above it."""
    peaks = REGRESSION["startup_peak"]
    for factor, group in ((MACH_STARTUP_FACTOR, "resolved"),
                          (MACH_STARTUP_FACTOR_COARSE, "coarse")):
        measured = peaks[group]["over_startup"]["max"]
        assert 1.05 * measured <= factor <= 1.15 * measured, (group, factor, measured)
    # the steady amplitude alone is 1.3-2.8 times below the peaks
    assert peaks["over_steady"]["min"] > 1.3


def test_dem_limit_is_the_measured_limit_with_its_margin():
    dem = REGRESSION["dem_step"]
    assert dem["worst_error_at_limit"] <= dem["restitution_rtol"] < dem["worst_error_at_next"]
    assert RAYLEIGH_FRACTION_LIMIT == pytest.approx(dem["measured_limit"] / 1.5)


def test_coarse_scenes_take_the_coarse_factor():
    """A 200 Hz field on the 0.9 ms step is 5.6 steps per period, below the resolution of
    MACH_STARTUP_FACTOR: the start-up estimate takes MACH_STARTUP_FACTOR_COARSE."""
    d = copy.deepcopy(SMALL_CHARGED_BOX)
    d["run"] = {"seconds": 0.009}
    d["fields"]["electric"]["frequency_hz"] = 200.0
    d["particles"][0]["charge_c"] = 1e-16
    fine = scene_from_dict(SMALL_CHARGED_BOX | {"run": {"seconds": 0.009}}).derived
    coarse = scene_from_dict(d).derived
    dt, dx = coarse.lbm_dt_s, 1.5e-4
    assert fine.startup_mach_estimate == pytest.approx(
        MACH_STARTUP_FACTOR * lattice_mach(fine.startup_speed_estimate_m_s, dt, dx))
    assert coarse.startup_mach_estimate == pytest.approx(
        MACH_STARTUP_FACTOR_COARSE * lattice_mach(coarse.startup_speed_estimate_m_s, dt, dx))
