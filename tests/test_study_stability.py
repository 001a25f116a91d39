"""Unit tests of ``emlbdem study stability`` and ``emlbdem bench coupled`` helpers (no timing,
no full study: the study and the bench are CLI commands)."""

from __future__ import annotations

import argparse
import csv
import math

import pytest
from golden import golden

from coupling.checks import bench_coupled
from coupling.scene import scene_from_dict
from coupling.studies import stability as study_stability
from coupling.studies.stability import Point, preflight


def params(force_n: float) -> dict:
    return {"force_n": force_n, "freq_hz": 50.0, "tau": 0.62, "a_dx": 2.0,
            "max_steps": 60, "min_steps": 20}


def test_preflight_prediction_and_bypass():
    ok = Point("qE0_f", "qE0_N", 3e-7, "f_hz", 50.0)
    scene = preflight(ok, params(3e-7))
    assert ok.preflight == "accepted" and scene is not None
    assert scene["lattice"]["mach_limit"] == study_stability.BYPASS_MACH_LIMIT
    bad = Point("qE0_f", "qE0_N", 1e-5, "f_hz", 50.0)
    scene = preflight(bad, params(1e-5))
    assert bad.preflight == "refused" and "lattice.mach_limit" in bad.preflight_reason
    assert scene is not None  # Mach estimate 0.76 < 1: runnable with the bypass
    # the bypass is the only difference: same physics, same steps; the estimate is the
    # stored one (tests/regression/golden_values.json; closed form: rel 1e-12)
    assert bad.mach_estimate == pytest.approx(golden("stability.refused_point.mach_estimate"),
                                              rel=1e-12)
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
