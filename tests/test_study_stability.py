"""Unit tests of ``emlbdem study stability`` and ``emlbdem bench coupled`` helpers (no timing,
no full study: the study and the bench are CLI commands)."""

from __future__ import annotations

import argparse
import csv
import math

import pytest

from coupling.checks import bench_coupled
from coupling.scene import MACH_STARTUP_FACTOR, lattice_mach, scene_from_dict
from coupling.studies import dem_step
from coupling.studies import stability as study_stability
from coupling.studies.stability import Point, preflight
from lbm import analytic


def params(force_n: float) -> dict:
    return {"force_n": force_n, "freq_hz": 50.0, "tau": 0.62, "a_dx": 2.0,
            "max_steps": 60, "min_steps": 20}


def test_preflight_prediction_and_bypass():
    ok = Point("qE0_f", "qE0_N", 1e-7, "f_hz", 50.0)
    scene = preflight(ok, params(1e-7))
    assert ok.preflight == "accepted" and scene is not None
    assert scene["lattice"]["mach_limit"] == study_stability.BYPASS_MACH_LIMIT
    bad = Point("qE0_f", "qE0_N", 3e-6, "f_hz", 50.0)
    scene = preflight(bad, params(3e-6))
    assert bad.preflight == "refused" and "lattice.mach_limit" in bad.preflight_reason
    assert scene is not None  # start-up Mach estimate 0.45 < 1: runnable with the bypass
    # the bypass is the only difference: same physics, same steps; the estimate is the
    # pre-flight's, the start-up peak (steady 0.2295) times the measured factor
    s = scene_from_dict(scene)
    a, rho_p = 3e-4, 2650.0
    peak = analytic.peak_speed_estimate(3e-6, 2 * math.pi * 50.0, a, rho_p, 1000.0, 1e-3)
    assert bad.mach_estimate == pytest.approx(
        MACH_STARTUP_FACTOR * lattice_mach(peak, s.derived.lbm_dt_s, s.lattice.dx_m),
        rel=1e-12)
    assert bad.mach_steady == pytest.approx(0.2295, rel=1e-3)
    hopeless = Point("qE0_f", "qE0_N", 1e-3, "f_hz", 50.0)
    assert preflight(hopeless, params(1e-3)) is None
    assert hopeless.outcome == "not_runnable"


def test_every_ci_point_scene_passes_all_but_the_mach_check():
    """The substeps are chosen so the only possible pre-flight refusal is the Mach one."""
    for point, params in study_stability.build_points(study_stability.SCALES["ci"]):
        preflight(point, params)
        if point.preflight == "refused":
            assert point.preflight_reason.startswith("lattice.mach_limit"), point
        d = study_stability.point_scene(mach_limit=1.0, **params)
        n = d["run"]["seconds"] / ((params["tau"] - 0.5) * d["lattice"]["dx_m"] ** 2 / 3e-6)
        assert params["min_steps"] <= round(n) <= params["max_steps"]


def test_disagreement_labels():
    p = Point("m", "x", 1.0, "y", 1.0, preflight="refused", outcome="stable")
    assert p.disagreement == "conservative"
    p.preflight, p.outcome = "accepted", "blew_up"
    assert p.disagreement == "missed"
    p.outcome = "stable"
    assert p.disagreement == ""


def test_outputs_written(tmp_path):
    pts = [Point("qE0_f", "qE0_N", x, "f_hz", y, mach_estimate=0.05, preflight=pf,
                 outcome=oc, max_particle_mach=m)
           for x, y, pf, oc, m in [(1e-7, 10.0, "accepted", "stable", 0.02),
                                   (1e-5, 10.0, "refused", "blew_up", 1.1),
                                   (1e-7, 50.0, "accepted", "exceeded", 0.12),
                                   (1e-5, 50.0, "refused", "stable", 0.08)]]
    study_stability.write_csv(pts, tmp_path / "s.csv")
    rows = list(csv.DictReader((tmp_path / "s.csv").open()))
    assert [r["disagreement"] for r in rows] == ["", "", "missed", "conservative"]
    study_stability.plot_map(pts, tmp_path / "s.png", "t")
    assert (tmp_path / "s.png").stat().st_size > 1000
    study_stability.write_markdown(pts, tmp_path / "s.md", "ci", 1.0)
    text = (tmp_path / "s.md").read_text()
    assert "| missed |" in text and "| conservative |" in text


def test_study_cli_refuses_bad_options(tmp_path, capsys):
    args = argparse.Namespace(out=str(tmp_path), scale="huge", workers=1)
    assert study_stability.main(args) == 2
    assert "--scale must be one of ci, paper" in capsys.readouterr().err
    args = argparse.Namespace(out=str(tmp_path), scale="ci", workers=0)
    assert study_stability.main(args) == 2


def test_bench_fracture_box_scene():
    """401 spheres (35.0 % of the 1 x 1 x 0.6 mm box), valid, on the slot's dx (an 80 x 80 x 48
    lattice, no overlaps (checked by the scene validation)."""
    s = scene_from_dict(bench_coupled.fracture_box_scene_dict())
    assert len(s.particles) == 401
    vol = 401 * math.pi / 6 * 1e-4 ** 3 / (1e-3 * 1e-3 * 0.6e-3)
    assert vol == pytest.approx(0.35, abs=0.001)
    assert s.derived.nodes == (80, 80, 48)
    v = bench_coupled.variants(bench_coupled.fracture_box_scene_dict(), 3)
    assert set(v) == {"full", "coulomb_off", "em_off"}
    assert scene_from_dict(v["full"]).derived.n_steps == 3
    assert "fields" not in v["em_off"] and v["em_off"]["coulomb"]["enabled"] is False


def test_bench_refuses_bad_options():
    with pytest.raises(ValueError, match="--steps must be >= 1"):
        bench_coupled._check_args(argparse.Namespace(steps=0, repeats=1, scenes="default"))
    with pytest.raises(ValueError, match="unknown"):
        bench_coupled._check_args(argparse.Namespace(steps=1, repeats=1, scenes="nope"))


def test_startup_peaks_over_completed_runs_of_half_a_cycle():
    pts = [Point("m", "x", 1.0, "y", 1.0, outcome="stable", cycles_run=1.0, mach_steady=0.02,
                 mach_startup=0.04, max_particle_mach=0.03, max_fluid_mach=0.034,
                 steps_per_cycle=20.0, radius_dx=2.0),
           Point("m", "x", 2.0, "y", 1.0, outcome="exceeded", cycles_run=0.8,
                 mach_steady=0.05, mach_startup=0.1, max_particle_mach=0.09,
                 max_fluid_mach=0.08, steps_per_cycle=5.0, radius_dx=2.0),
           # too short to reach the peak, and blown up: not counted
           Point("m", "x", 3.0, "y", 1.0, outcome="stable", cycles_run=0.3, mach_steady=0.05,
                 mach_startup=0.1, max_particle_mach=0.2, max_fluid_mach=0.2),
           Point("m", "x", 4.0, "y", 1.0, outcome="blew_up", cycles_run=1.0, mach_steady=0.05,
                 mach_startup=0.1, max_particle_mach=2.0, max_fluid_mach=2.0)]
    peaks = study_stability.startup_peaks(pts)
    assert peaks["n"] == 2
    assert peaks["over_steady"]["max"] == pytest.approx(1.8)
    assert peaks["over_steady"]["worst"] == "m 2 1"
    assert peaks["over_steady"]["min"] == pytest.approx(1.7)
    assert peaks["over_startup"]["max"] == pytest.approx(0.9)
    assert peaks["over_startup"]["min"] == pytest.approx(0.85)
    # 5 steps per field period: below the resolution of MACH_STARTUP_FACTOR
    assert peaks["resolved"]["n"] == 1 and peaks["coarse"]["n"] == 1
    assert peaks["resolved"]["over_startup"]["max"] == pytest.approx(0.85)
    assert peaks["coarse"]["over_startup"]["max"] == pytest.approx(0.9)


def test_dem_measured_limit_is_the_last_fraction_all_ok():
    def pt(f, outcome):
        return dem_step.DemPoint("wall", 1e7, 0.1, f, outcome=outcome)

    pts = [pt(0.1, "ok"), pt(0.1, "ok"), pt(0.2, "ok"), pt(0.3, "inaccurate"), pt(0.4, "ok")]
    assert dem_step.measured_limit(pts) == 0.2
    assert dem_step.measured_limit([pt(0.1, "wrong")]) is None
    lines = dem_step.markdown(pts)
    assert any("up to a fraction of 0.2" in ln for ln in lines)


def test_dem_impact_right_at_small_steps_and_wrong_at_large():
    """A head-on wall impact at 1 m/s: within 0.2 % of e at 0.1 Rayleigh times (28 steps
    per contact), more than 1 % off at 1.5 (2 steps per contact)."""
    fine = dem_step.impact(dem_step.DemPoint("wall", 1e7, 1.0, 0.1))
    assert fine.outcome == "ok" and abs(fine.error) < 2e-3
    coarse = dem_step.impact(dem_step.DemPoint("wall", 1e7, 1.0, 1.5))
    assert coarse.outcome in ("inaccurate", "wrong") and abs(coarse.error) > 0.01
