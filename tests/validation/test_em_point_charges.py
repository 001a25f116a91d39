"""Point-charge validations of the EM forces, integrated by LIGGGHTS in-process (DEM only).

References: the textbook formulas of lbm.analytic (Coulomb pair by energy conservation,
gyration in uniform B, E x B drift); the seed paper's Sec. 3 validation.  Each case returns
its own tolerance (coupling.checks.em.TOLERANCE, 0.5 %, the accuracy the EM validation
requires); the tests below also check the discretisation error
against its prediction, so a pass is not a loose tolerance hiding a wrong force.
"""

from __future__ import annotations

import json
import math

import pytest

from coupling.checks import em as ev
from coupling.cli import main


@pytest.fixture(scope="module")
def cases():
    return {r["case"]: r for r in ev.all_cases()}


def test_every_case_passes_its_tolerance(cases):
    assert set(cases) == {"coulomb_pair", "gyration_frequency", "gyration_radius", "exb_drift"}
    for r in cases.values():
        assert r["rel_error"] <= 5e-3, r  # 0.5 %: the accuracy the EM validation requires


def test_coulomb_pair_energy_and_momentum(cases):
    r = cases["coulomb_pair"]
    # Stale-force estimate a0 dt / (2 v) = 8.1e3 * 1e-7 / (2 * 2.0) = 2e-4; measured must be
    # below it (the error telescopes to the difference of the end accelerations).
    assert r["rel_error"] < 2e-4
    assert r["separation_m"] == pytest.approx(2e-3, rel=1e-3)  # stopped at the first sample
    m = ev.particle_mass_kg()
    # equal and opposite Coulomb forces: total momentum stays at round-off of m v
    assert r["momentum_kg_m_s"] <= 1e-12 * m * r["measured"]


def test_gyration_errors_follow_the_stale_force_model(cases):
    # One DEM step with the force from the step's start velocity rotates v by atan(theta)
    # and stretches it by sqrt(1 + theta^2), theta = omega dt: frequency error theta^2/3,
    # radius growth exp(pi theta) - 1 per turn, half of it on average over one turn.
    theta = 2 * math.pi / 10_000
    f = cases["gyration_frequency"]
    assert f["rel_error"] == pytest.approx(theta**2 / 3, rel=0.05)  # 5 %: fit of 10^4 angles
    rad = cases["gyration_radius"]
    predicted = 0.5 * (math.exp(math.pi * theta) - 1.0)
    assert rad["measured"] > rad["reference"]  # the radius grows, never shrinks
    # 2 %: the circle fit of a slowly opening spiral is its mean radius to O(theta^2)
    assert rad["rel_error"] == pytest.approx(predicted, rel=0.02)
    assert rad["z_drift_m"] == 0.0  # no force along B


def test_longer_chunks_scale_the_radius_error():
    # chunk of k steps holds the force k times longer: error ~ k times larger (k = 10 here),
    # which is why velocity-dependent forces are evaluated every step.
    _, rad = ev.gyration(steps_per_turn=2_000, chunk_steps=10)
    theta_chunk = 10 * 2 * math.pi / 2_000
    predicted = 0.5 * (math.exp(math.pi * theta_chunk) - 1.0)
    # 5 %: the fit and the O(theta^2) terms, theta_chunk = 0.03 here
    assert rad["rel_error"] == pytest.approx(predicted, rel=0.05)
    assert not rad["pass"]  # 5 % error: this configuration must not pass


def test_exb_drift_direction_and_speed(cases):
    r = cases["exb_drift"]
    # The discrete update has v_d as its fixed point exactly; the residue is the growth of
    # the gyration about it over 2 whole turns (< 1e-6 relative).
    assert r["rel_error"] < 1e-6
    # Off-axis (x) mean velocity: the gyration radius v_d/omega grows by exp(pi theta) - 1
    # per turn, so over 2 turns (time 2T) the cycloid's end moves off by
    # (exp(2 pi theta) - 1) v_d/omega, i.e. (exp(2 pi theta) - 1) v_d / (4 pi) = 3e-8 m/s;
    # a factor 2 margin for the phase of that offset.
    theta = 2 * math.pi / 10_000
    predicted = (math.exp(2 * math.pi * theta) - 1.0) * r["reference"] / (4 * math.pi)
    assert r["off_axis_m_s"] < 2 * predicted


def test_paper_coulomb_constant_is_a_parameter():
    r = ev.coulomb_pair(coulomb_constant_n_m2_c2=9.0e9, r_end_m=1.2e-3)
    assert r["pass"], r
    # the reference uses the same k: a k mismatch would be sqrt(9/8.98755) - 1 = 7e-4
    assert r["rel_error"] < 2e-4


def test_cli_json_reports_every_case(monkeypatch, capsys):
    fake = [{"case": "x", "measured": 1.0, "reference": 1.0, "rel_error": 0.0,
             "tolerance": 5e-3, "pass": True}]
    monkeypatch.setattr(ev, "all_cases", lambda: fake)
    assert main(["validate", "em", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == fake
    monkeypatch.setattr(ev, "all_cases", lambda: [{**fake[0], "pass": False}])
    assert main(["validate", "em"]) == 1
    assert "FAIL" in capsys.readouterr().out


def test_cli_runs_the_real_cases(capsys):
    assert main(["validate", "em", "--json"]) == 0
    results = json.loads(capsys.readouterr().out)
    # status 0 means every case passed (main returns 1 otherwise)
    assert [r["case"] for r in results] == ["coulomb_pair", "gyration_frequency",
                                            "gyration_radius", "exb_drift"]
