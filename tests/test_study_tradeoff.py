"""Unit tests of ``emlbdem study tradeoff``'s analysis and output (no full study run here)."""

from __future__ import annotations

import argparse
import csv
import json

import pytest

from coupling.studies import tradeoff as st


def _rows():
    mk = st._row
    return [
        mk("drag", "baseline", "baseline", error=0.04, signed_error=-0.04, cost_s=2.0,
           settings=json.dumps({"a_over_dx": 3.0, "tau": 0.6})),
        mk("drag", "resolution", 2.0, error=0.12, signed_error=0.12, cost_s=0.5,
           settings=json.dumps({"a_over_dx": 2.0, "tau": 0.6})),
        mk("drag", "resolution", 6.0, error=0.01, signed_error=-0.01, cost_s=20.0,
           settings=json.dumps({"a_over_dx": 6.0, "tau": 0.6})),
        mk("drag", "tau", 1.0, error=0.08, signed_error=-0.08, cost_s=3.0,
           settings=json.dumps({"a_over_dx": 3.0, "tau": 1.0})),
        mk("drag", "dem_substeps", "-", status="not applicable: no contacts"),
    ]


def test_pareto_front_keeps_only_undominated_points():
    front = st.pareto_front(_rows())
    # (0.5, 12 %), (2, 4 %), (20, 1 %); (3, 8 %) is dominated by (2, 4 %)
    assert [r["cost_s"] for r in front] == [0.5, 2.0, 20.0]


def test_recommend_picks_the_cheapest_within_each_target():
    rec = st.recommend(_rows())
    assert rec["2%"]["value"] == "6.0"
    assert rec["5%"]["knob"] == "baseline"
    assert rec["10%"]["knob"] == "baseline"  # tau=1.0 is within 10 % but dearer
    assert st.recommend(_rows(), (0.001,))["0.1%"] is None


def test_outputs_are_written(tmp_path):
    rows = _rows()
    st.write_csv(rows, tmp_path / "t.csv")
    with (tmp_path / "t.csv").open() as fh:
        back = list(csv.DictReader(fh))
    assert len(back) == len(rows) and tuple(back[0]) == st.COLUMNS
    assert back[-1]["status"].startswith("not applicable")
    st.write_recommendations(rows, tmp_path / "r.md", "ci")
    text = (tmp_path / "r.md").read_text()
    assert "| <= 2% error at least cost | resolution = 6.0 |" in text
    assert "dem_substeps (-): not applicable" in text
    st.plot_pareto(rows, "drag", tmp_path / "p.png")
    assert (tmp_path / "p.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_float32_rows_are_measured(monkeypatch):
    """The precision knob runs the drag and the oscillating sphere with float32
    populations (the IMB stores them in float32 and computes in float64) and reports a
    measured error, not a status."""
    seen = []

    def fake_drag(phi, **kw):
        seen.append(kw.get("precision", "float64"))
        k = 1.0 if kw.get("precision") == "float32" else 1.01
        return {"K": k, "K_ref": 1.0, "rel_error": k - 1.0, "L": 8, "a_over_dx": 3.0,
                "tau": kw["tau"], "precision": kw.get("precision", "float64"),
                "steps": 10, "converged": True, "seconds": 0.0}

    monkeypatch.setattr("coupling.checks.imb.drag_array_case", fake_drag)
    monkeypatch.setattr(st, "median_step_seconds", lambda *a, **k: 1e-3)
    rows = st.drag_rows(st.SCALES["ci"], lambda msg: None)
    (row,) = [r for r in rows if r["knob"] == "precision"]
    assert row["status"] == "ok" and row["error"] == 0.0 and row["value"] == "float32"
    assert json.loads(row["settings"])["precision"] == "float32"
    assert seen.count("float32") == 1


def test_float32_changes_the_drag_by_rounding_only():
    """At the tradeoff's ci drag baseline (phi 0.216, a/dx 3, tau 0.6, NT) float32
    populations move K by 3.8e-5 of itself (measured; the oscillating sphere at a/dx 2:
    1.3e-6 of |X|): float32 rounding of O(0.1) populations.  1e-3 bounds it; an exact
    zero would mean float32 was not run."""
    from coupling.checks.imb import drag_array_case

    base = st.SCALES["ci"].drag_baseline
    k64, k32 = (drag_array_case(0.216, **{**base, "precision": p}) for p in
                ("float64", "float32"))
    assert k32["precision"] == "float32" and k32["converged"]
    assert 0.0 < abs(k32["K"] / k64["K"] - 1.0) < 1e-3, (k32["K"], k64["K"])


def test_bad_scale_and_problem_raise(tmp_path):
    with pytest.raises(ValueError, match="scale"):
        st.run_study("huge", tmp_path)
    with pytest.raises(ValueError, match="problems"):
        st.run_study("ci", tmp_path, problems=("lift",))


def test_cli_options():
    parser = argparse.ArgumentParser()
    st.add_arguments(parser)
    args = parser.parse_args(["--out", "x"])
    assert args.scale == "ci" and args.problems == "drag,oscillating"
    with pytest.raises(SystemExit):
        parser.parse_args(["--scale", "huge", "--out", "x"])


def test_median_step_seconds_runs_and_refuses_bad_options():
    st.median_step_seconds((8, 8, 8), 2.0, 0.8, {}, repeats=3, block=2, precision="float32")
    with pytest.raises(ValueError, match="repeats"):
        st.median_step_seconds((8, 8, 8), 2.0, 0.8, {}, repeats=0)
    with pytest.raises(ValueError, match="precision"):
        st.median_step_seconds((8, 8, 8), 2.0, 0.8, {}, precision="float16")
