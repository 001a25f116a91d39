"""Tests of coupling.studies.reproduce: amplitude fit, finding checks, sweep points, a tiny
report."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from golden import golden

from coupling.scene import SceneError, scene_from_dict
from coupling.studies import reproduce
from coupling.studies.reproduce import (
    SCALES,
    Physical,
    ScaleSpec,
    finding_checks,
    fit_oscillation,
    fracture_points,
    oscillation_points,
    run_studies,
    sections,
)
from lbm.analytic import oscillating_sphere_response

RADIUS_M = 2.5e-4


def test_fit_recovers_sinusoid_under_drift():
    t = np.linspace(0.06, 0.1, 81)
    w = 2 * math.pi * 50.0
    x = 3.0e-5 * np.sin(w * t - 1.2) + 1.0e-4 + 2.0e-3 * t
    amp, resid = fit_oscillation(t, x, 50.0)
    # the model contains the signal exactly: only rounding remains
    assert amp == pytest.approx(3.0e-5, rel=1e-9)
    assert resid < 1e-8
    with pytest.raises(ValueError, match="frequency_hz"):
        fit_oscillation(t, x, 0.0)
    with pytest.raises(ValueError, match="length"):
        fit_oscillation(t[:4], x[:4], 50.0)


def _record(q, e0, f, *, status="ok", scale=1.0, contact=False, particles=1, spread=None):
    """A record whose amplitudes are the analytic response times ``scale``; with
    ``particles`` > 1 a cluster record whose spread changed by ``spread`` (relative)."""
    r = oscillating_sphere_response(q * e0, 2 * math.pi * f, RADIUS_M, 2650.0, 1000.0, 1e-3)
    measures = {} if status != "ok" else {
        "displacement_amplitude_m": scale * r.displacement_amplitude_m,
        "velocity_amplitude_m_s": scale * r.velocity_amplitude_m_s, "wall_contact": contact,
        "displacement_per_particle_m": [scale * r.displacement_amplitude_m] * particles,
        "analytic_displacement_m": r.displacement_amplitude_m,
        "spread_change_rel": spread}
    return {"key": f"{q}-{e0}-{f}", "status": status, "message": "", "measures": measures,
            "params": {"charge_c": q, "field_n_c": e0, "frequency_hz": f, "force_n": q * e0}}


def _checks(recs):
    return {c["finding"][:4]: c for c in finding_checks(recs, RADIUS_M)}


def test_findings_pass_on_the_analytic_response():
    recs = [_record(q, e0, 50.0) for q in (1e-15, 1e-18) for e0 in (1e6, 1e9)]
    recs += [_record(1e-15, 1e9, f) for f in (25.0, 100.0)]
    recs.append(_record(1e-12, 1e12, 50.0, status="refused"))
    checks = _checks(recs)
    # (i) for one particle: equal q E0 runs agree by construction (Eq. 22 sees only q E),
    # so it is reported, not checked
    assert checks["(i) "]["passed"] is None and "by construction" in checks["(i) "]["criterion"]
    assert [checks[k]["passed"] for k in ("(ii)", "(iii", "(iv)")] == [True] * 3
    # analytic: |X| = 0.1 a needs F = 0.1 a / (|X| / F) at 50 Hz (linear response); the
    # fit and the reference are the same closed form here: rel 1e-9
    x_per_n = oscillating_sphere_response(1.0, 2 * math.pi * 50, RADIUS_M, 2650.0, 1000.0,
                                          1e-3).displacement_amplitude_m
    assert checks["(ii)"]["force_n"] == pytest.approx(0.1 * RADIUS_M / x_per_n, rel=1e-9)
    assert checks["(ii)"]["reference_force_n"] == pytest.approx(0.1 * RADIUS_M / x_per_n,
                                                                rel=1e-12)
    assert checks["(iv)"]["slope"] == pytest.approx(1.0, abs=1e-9)


def test_each_finding_fails_when_its_quantity_is_wrong():
    runs = [(q, e0, 50.0) for q in (1e-15, 1e-18) for e0 in (1e6, 1e9)]
    runs += [(1e-15, 1e9, f) for f in (25.0, 100.0)]
    base = [_record(*run) for run in runs]
    # (ii): every amplitude 20 % high moves the force for |X| = 0.1 a 17 % low, beyond the
    # 15 % of one particle (findings.TOL_REFERENCE)
    assert _checks([_record(*run, scale=1.2) for run in runs])["(ii)"]["passed"] is False
    # (iii): the 100 Hz amplitude 30 % high: the 50/100 Hz ratio is off by 23 %
    recs = base[:-1] + [_record(1e-15, 1e9, 100.0, scale=1.3)]
    assert _checks(recs)["(iii"]["passed"] is False
    # (iii): amplitude rising with f fails whatever the ratio's size
    recs = base[:-1] + [_record(1e-15, 1e9, 100.0, scale=10.0)]
    assert _checks(recs)["(iii"]["passed"] is False
    # (iv): a sublinear response, slope 0.5 by construction
    recs = [_record(1e-15, 1e9, 50.0), _record(1e-15, 1e6, 50.0, scale=math.sqrt(1e3))]
    assert _checks(recs)["(iv)"]["passed"] is False
    # (i) in a cluster: equal q E0, amplitudes 10 % apart, or the same amplitudes but a
    # spread that changed in one run and not in the other
    pair = [_record(1e-15, 1e9, 50.0, particles=5, spread=0.0),
            _record(1e-18, 1e12, 50.0, particles=5, spread=0.0)]
    assert _checks(pair)["(i) "]["passed"] is True
    apart = [pair[0], _record(1e-18, 1e12, 50.0, particles=5, spread=0.0, scale=1.1)]
    assert _checks(apart)["(i) "]["passed"] is False
    spread = [pair[0], _record(1e-12, 1e6, 50.0, particles=5, spread=0.02)]
    assert _checks(spread)["(i) "]["passed"] is False


def test_coulomb_breaks_finding_i_in_a_cluster(tmp_path):
    """The paper's caveat to (i) (Sec. 3.1): at large charge the Coulomb force (Eq. 23,
    q^2) matters and equal q E0 no longer gives the same motion.  Three five-particle runs
    at q E0 = 1e-6 N on the ci lattice (50 Hz, five cycles, the sweep's own points).

    At q = 1e-15 and 1e-18 C (Coulomb 1.2e-14 N and 1.2e-20 N between neighbours 0.85 mm
    apart, against the field's 1e-6 N) the runs agree (measured: |X| to 5e-8, spread change
    -0.277 % in both, to 7e-8).  At q = 1e-12 C the neighbours push each other with
    1.2e-8 N; over 0.1 s at the Stokes drag 6 pi mu a that moves an outer particle by ~0.3
    mm: the cluster's spread grows by 12 % (measured) and (i) fails.
    """
    from coupling.studies.reproduce import findings
    from coupling.studies.sweep import run_sweep

    keys = ("cluster_q1e-15_E1e+9_f50", "cluster_q1e-18_E1e+12_f50",
            "cluster_q1e-12_E1e+6_f50")
    pts = [p for p in oscillation_points("cluster", SCALES["ci"]) if p.key in keys]
    recs = {r["key"]: r for r in run_sweep(pts, tmp_path, serial=True, progress=False)}
    assert [recs[k]["status"] for k in keys] == ["ok"] * 3
    small, tiny, large = (recs[k]["measures"] for k in keys)
    assert not any(m["wall_contact"] for m in (small, tiny, large))
    feasible = finding_checks([recs[keys[0]], recs[keys[1]]], RADIUS_M)[0]
    assert feasible["passed"] is True, feasible
    # the spread changes by 12 % against -0.28 %: 5 % is less than half that difference
    assert large["spread_change_rel"] - small["spread_change_rel"] > 0.05
    assert abs(small["spread_change_rel"] - tiny["spread_change_rel"]) <= \
        findings.TOL_I_SPREAD
    broken = finding_checks([recs[k] for k in keys], RADIUS_M)[0]
    assert broken["passed"] is False, broken


def test_findings_are_na_without_usable_data():
    # wall-contact and refused points are not usable: nothing can be checked
    recs = [_record(1e-15, 1e9, 50.0, contact=True), _record(1e-12, 1e12, 50.0,
                                                             status="refused")]
    assert {c["passed"] for c in finding_checks(recs, RADIUS_M)} == {None}


def test_oscillation_points_grid_and_preflight():
    spec = SCALES["ci"]
    pts = oscillation_points("single", spec)
    combos = {(p.params["charge_c"], p.params["field_n_c"], p.params["frequency_hz"])
              for p in pts}
    # q x E0 at 50 Hz plus E0 x f at 1e-15 C, each once
    assert len(pts) == len(combos) == 3 * 3 + 3 * 2
    assert len({p.key for p in pts}) == len(pts)
    by = {(p.params["charge_c"], p.params["field_n_c"], p.params["frequency_hz"]): p
          for p in pts}
    ok = scene_from_dict(by[(1e-15, 1e9, 50.0)].scene)
    assert ok.derived.nodes == (24, 24, 24)
    assert ok.derived.duration_s == pytest.approx(5 / 50.0)
    with pytest.raises(SceneError, match="mach"):
        scene_from_dict(by[(1e-12, 1e12, 50.0)].scene)
    cl = oscillation_points("cluster", spec, Physical(viscosity_pa_s=2e-3))
    s = scene_from_dict(cl[0].scene)
    assert len(s.particles) == 5 and s.fluid.viscosity_pa_s == 2e-3
    assert {p.charge_c for p in s.particles} == {cl[0].params["charge_c"]}
    with pytest.raises(ValueError, match="study"):
        oscillation_points("fracture", spec)
    with pytest.raises(ValueError, match="viscosity_pa_s"):
        Physical(viscosity_pa_s=-1.0)


def test_fracture_points_are_the_papers_runs():
    ok, why = reproduce.fracture_availability()
    assert ok, f"bundled fracture scenes must ship with the package: {why}"
    pts = fracture_points(SCALES["paper"])
    assert sorted((p.params["svf"], p.params["frequency_hz"]) for p in pts) == [
        (s, f) for s in (0.10, 0.35) for f in (25.0, 50.0, 75.0)]
    for p in pts:
        assert p.scene["fields"]["electric"]["amplitude_n_c"] == [0.0, 0.0, 1e10]
        assert p.scene["packing"]["charge_c"] == 1e-15
        assert p.scene["run"] == {"cycles": 5.0}


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="studies"):
        run_studies(["singel"], tmp_path)
    with pytest.raises(ValueError, match="scale"):
        run_studies(["single"], tmp_path, scale="huge")
    with pytest.raises(TypeError, match="physical"):
        run_studies(["single"], tmp_path, physical={"viscosity_pa_s": 1e-3})


def test_tiny_report(tmp_path, monkeypatch):
    """single (3 runs + 1 refused) and snr, fracture forced NOT RUN; checks report.md."""
    spec = dataclasses.replace(SCALES["ci"], name="test", fields_n_c=(1e9,),
                               frequencies_hz=(50.0, 100.0))
    assert isinstance(spec, ScaleSpec)
    monkeypatch.setattr(sections, "fracture_availability",
                        lambda: (False, "forced off in this test"))
    report = run_studies(["single", "fracture", "snr"], tmp_path, scale_spec=spec,
                         workers=2, progress=False)
    text = report.read_text()
    for name in ("fig3_single.png", "single.csv", "fig7_snr.png", "snr.csv",
                 "fracture_tables.csv"):
        assert (tmp_path / name).is_file(), name
    assert "| 1e-12 | 1e+09 | 50 | refused |" in text
    assert "### Findings (i)-(iv), single" in text
    lines = {ln.split("|")[1].strip()[:4]: ln for ln in text.splitlines()
             if ln.startswith("| (")}
    # (i) has no equal-q*E0 pair here (and is no check for one particle); (ii)-(iv) are
    # computed from the two forces and two frequencies and must pass: measured at ci scale
    # (ii) +6.3 %, (iii) 50/100 Hz ratio +0.6 % of Landau & Lifshitz (within 15 %), slope
    # 0.999 (within 0.05; coupling.studies.reproduce.findings)
    assert lines["(i) "].rstrip().endswith("| n/a |")
    for k in ("(ii)", "(iii", "(iv)"):
        assert lines[k].rstrip().endswith("| PASS |"), text
    assert "**NOT RUN**: forced off in this test" in text
    assert "### Table 3: ratios SVF 35 % / 10 %" in text
    assert "| average_pressure_pa | lower | 50 | -0.763 | NOT RUN |" in text
    assert "the paper's Tables 1-2** only" in text
    # the paper's own conclusion (Sec. 4.2), recomputed from its tables: nothing reaches 6 dB
    assert "The paper's tables through our Eqs. 25-28: none is detectable" in text
    assert "wall time of this invocation:" in text and "logical CPUs" in text
    assert "0 reused from an earlier invocation" in text


def test_cli_refuses_bad_options_before_work(tmp_path, capsys):
    from coupling.cli import main

    assert main(["reproduce", "single", "--out", str(tmp_path), "--workers", "0"]) == 2
    assert "workers" in capsys.readouterr().err
    assert main(["reproduce", "single", "--out", str(tmp_path), "--scheduler", "nowhere"]) == 2
    assert main(["reproduce", "single", "--out", str(tmp_path),
                 "--viscosity-pa-s", "-1"]) == 2
    assert not (tmp_path / "single").exists()
    with pytest.raises(SystemExit):
        main(["reproduce", "singel", "--out", str(tmp_path)])


def _table_rows(text: str, header: str) -> list[list[str]]:
    """The body rows of the Markdown table that follows ``header``."""
    rows: list[list[str]] = []
    for ln in text.split(header, 1)[1].splitlines()[1:]:
        if not ln.startswith("|"):
            if rows:
                break  # the end of the table
            continue
        if "---" not in ln and not ln.startswith("| measure"):
            rows.append([c.strip() for c in ln.strip().strip("|").split("|")])
    return rows


def test_tiny_fracture_study_report(tmp_path):
    """Both fractions at 50 Hz for 0.02 field cycles (40 coupled steps) on the ci lattice,
    through the dask sweep: Tables 1-2 carry the paper's value beside ours, Table 3's ratio is
    computed from our two runs, and snr uses our wall data beside the paper's tables."""
    ok, why = reproduce.fracture_availability()
    assert ok, f"bundled fracture scenes must ship with the package: {why}"
    spec = dataclasses.replace(SCALES["ci"], name="test", fracture_cycles=0.02,
                               fracture_frequencies_hz=(50.0,))
    report = run_studies(["fracture", "snr"], tmp_path, scale_spec=spec, workers=2,
                         progress=False)
    text = report.read_text()
    for name in ("fig5_packing.png", "fig6_wall_forces.png", "fig7_snr.png",
                 "fracture_tables.csv", "fracture.csv", "snr.csv"):
        assert (tmp_path / name).is_file(), name
    assert "NOT RUN**" not in text
    assert "Cost: 2 points (2 ok" in text, text
    nodes = tuple(golden("reproduce.ci.fracture_nodes"))
    assert f"{nodes} nodes" in text and "mu = 0.1 Pa s -- a gel" in text
    from coupling.studies.snr import PAPER_TABLES

    ours = {}
    for ti, svf in ((1, 0.10), (2, 0.35)):
        rows = _table_rows(text, f"### Table {ti}: SVF")
        assert len(rows) == 3 * 2 * 3  # measures x walls x frequencies
        for measure, wall, f, paper, our in rows:
            assert float(paper) == PAPER_TABLES[svf][measure][wall][float(f)]
            if f == "50":
                ours[(svf, measure, wall)] = float(our)  # a number: the run's value
            else:
                assert our == "NOT RUN"
    # the field pushes along +z first: in 0.02 cycles the particles press on the upper wall
    for svf in (0.10, 0.35):
        assert ours[(svf, "average_pressure_pa", "upper")] > 0.0
        assert ours[(svf, "impulse_per_area_pa_s", "upper")] > 0.0
    for measure, wall, f, paper, paper12, our in _table_rows(text, "### Table 3: ratios"):
        assert float(paper) == PAPER_TABLES["scaling_35_over_10"][measure][wall][float(f)]
        if f != "50":
            assert our == "NOT RUN"
        elif ours[(0.10, measure, wall)] == 0.0:
            assert our == "-"
        else:
            # the report prints 3 significant figures of the ratio of the printed values
            ratio = ours[(0.35, measure, wall)] / ours[(0.10, measure, wall)]
            assert float(our) == pytest.approx(ratio, rel=5e-3)
    assert "ours (upper)" in text or "ours (lower)" in text
    assert "paper tables" in text
