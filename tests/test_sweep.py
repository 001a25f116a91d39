"""Tests of coupling.studies.sweep: dask LocalCluster vs serial, per-point records, resume,
states."""

from __future__ import annotations

import copy
import csv
import json

import pytest

from coupling.scene import bundled_scene
from coupling.studies.sweep import (
    STATUSES,
    SweepPoint,
    load_point_record,
    point_hash,
    run_point,
    run_sweep,
    write_sweep_csv,
)

ANALYSIS = "coupling.studies.reproduce.measures:oscillation_measures"


def _tiny_scene(charge_c: float, field_n_c: float) -> dict:
    """A 12^3 box (dx = 0.1 mm, a/dx = 2.5), 400 Hz for 5 cycles = 50 LBM steps (cheap)."""
    d = copy.deepcopy(bundled_scene("default").to_dict())
    d["domain"]["size_m"] = [1.2e-3] * 3
    d["particles"][0]["position_m"] = [0.6e-3] * 3
    d["particles"][0]["charge_c"] = charge_c
    d["lattice"]["dx_m"] = 1.0e-4
    d["lattice"]["dt_s"] = 2.5e-4
    d["materials"]["quartz"]["youngs_modulus_pa"] = 1.0e7
    d["dem"]["substeps"] = 60
    d["dem"]["em_interval"] = 60
    d["fields"]["electric"].update(amplitude_n_c=[field_n_c, 0.0, 0.0], frequency_hz=400.0)
    d["output"].update(fields_interval=0, particles_interval=1)
    return d


def _points() -> list[SweepPoint]:
    return [
        SweepPoint("a", _tiny_scene(1e-15, 1e9), ANALYSIS, {"force_n": 1e-6}),
        SweepPoint("b", _tiny_scene(1e-18, 1e9), ANALYSIS, {"force_n": 1e-9}),
        # 1e-3 N: the pre-flight lattice-Mach check refuses it
        SweepPoint("c", _tiny_scene(1e-12, 1e9), ANALYSIS, {"force_n": 1e-3}),
    ]


def _strip(records: list[dict]) -> list[dict]:
    """Records without the timings (which differ between runs)."""
    out = []
    for r in records:
        r = {k: v for k, v in r.items() if k not in ("wall_s", "run_wall_s", "cpu_s")}
        out.append(r)
    return out


@pytest.fixture(scope="module")
def serial_and_dask(tmp_path_factory):
    points = _points()
    serial_dir = tmp_path_factory.mktemp("serial")
    dask_dir = tmp_path_factory.mktemp("dask")
    serial = run_sweep(points, serial_dir, serial=True, progress=False)
    parallel = run_sweep(points, dask_dir, workers=2, progress=False)
    return points, serial_dir, dask_dir, serial, parallel


def test_local_cluster_equals_serial_exactly(serial_and_dask):
    _, _s, _d, serial, parallel = serial_and_dask
    assert [r["status"] for r in serial] == ["ok", "ok", "refused"]
    # every point runs the same deterministic code in a fresh process: bitwise equal
    assert _strip(parallel) == _strip(serial)
    assert serial[0]["measures"]["displacement_amplitude_m"] > 0.0
    assert "lattice.mach_limit" in serial[2]["message"]


def test_records_written_per_point_and_resume(serial_and_dask):
    points, serial_dir, _d, serial, _p = serial_and_dask
    for p, r in zip(points, serial, strict=True):
        path = serial_dir / "points" / f"{p.key}.json"
        assert path.is_file()
        assert json.loads(path.read_text())["hash"] == point_hash(p)
        assert load_point_record(serial_dir, p)["status"] == r["status"]
    # a second sweep over the same folder recomputes nothing: the records come back as
    # stored, including the stored wall times
    again = run_sweep(points, serial_dir, serial=True, progress=False)
    assert again == serial
    # a failed record is tried again by default (a failure may be transient)
    failed = dict(serial[2], status="failed", message="worker lost")
    (serial_dir / "points" / "c.json").write_text(json.dumps(failed))
    assert load_point_record(serial_dir, points[2])["status"] == "failed"
    assert load_point_record(serial_dir, points[2], accept_failed=False) is None
    kept = run_sweep(points, serial_dir, serial=True, progress=False, retry_failed=False)
    assert kept[2]["status"] == "failed"
    retried = run_sweep(points, serial_dir, serial=True, progress=False)
    assert retried[2]["status"] == "refused" and retried[:2] == serial[:2]
    # a changed point is stale and is computed again (here: refused cheaply)
    changed = SweepPoint("a", _tiny_scene(1e-12, 1e12), ANALYSIS, {"force_n": 1.0})
    assert load_point_record(serial_dir, changed) is None
    rec = run_sweep([changed], serial_dir, serial=True, progress=False)[0]
    assert rec["status"] == "refused" and rec["hash"] == point_hash(changed)


def test_csv_one_row_per_point(serial_and_dask, tmp_path):
    _pts, _s, _d, serial, _p = serial_and_dask
    path = write_sweep_csv(serial, tmp_path / "s.csv")
    rows = list(csv.DictReader(path.open()))
    assert [r["key"] for r in rows] == ["a", "b", "c"]
    assert rows[2]["status"] == "refused"
    assert float(rows[0]["displacement_amplitude_m"]) == serial[0]["measures"][
        "displacement_amplitude_m"]


def test_failed_states_never_raise(tmp_path):
    # a subprocess past its time limit is that point's failure
    p = SweepPoint("slow", _tiny_scene(1e-15, 1e9), ANALYSIS)
    rec = run_point(p, timeout_s=0.01)
    assert rec["status"] == "failed" and "timed out" in rec["message"]
    # an analysis that cannot be imported fails the point after the run, not the sweep
    rec = run_point(SweepPoint("bad", _tiny_scene(1e-15, 1e9),
                               "coupling.studies.sweep:no_such_function"))
    assert rec["status"] == "failed" and "no_such_function" in rec["message"]
    assert set(STATUSES) == {"ok", "refused", "unstable", "failed"}


def test_bad_input_raises_before_work(tmp_path):
    pts = _points()
    with pytest.raises(ValueError, match="unique"):
        run_sweep([pts[0], pts[0]], tmp_path)
    with pytest.raises(ValueError, match="scheduler"):
        run_sweep(pts, tmp_path, scheduler="localhost:8786")
    with pytest.raises(ValueError, match="workers"):
        run_sweep(pts, tmp_path, workers=0)
    with pytest.raises(TypeError, match="SweepPoint"):
        run_sweep([{"key": "x"}], tmp_path)
    with pytest.raises(ValueError, match="key"):
        SweepPoint("a/b", {}, ANALYSIS)
    with pytest.raises(ValueError, match="module:function"):
        SweepPoint("a", {}, "coupling.studies.reproduce")
    with pytest.raises(TypeError, match="scene"):
        SweepPoint("a", [], ANALYSIS)
    with pytest.raises(ValueError, match="timeout_s"):
        run_point(pts[0], timeout_s=0)
    assert not (tmp_path / "points").exists()


def test_reproduce_point_hashes_are_those_of_cached_records():
    """Every reproduce sweep point hashes as the records already on disk do, so they resume.

    The reference hashes (``tests/regression/sweep_point_hashes.json``, with the commit that
    generated them) are those stored in the cached records; moving the code that builds the
    points must leave each one as it is.
    """
    import importlib.util
    import json
    from pathlib import Path

    here = Path(__file__).resolve().parent / "regression"
    ref = json.loads((here / "sweep_point_hashes.json").read_text())["hashes"]
    spec = importlib.util.spec_from_file_location("make_sweep_hashes",
                                                  here / "make_sweep_hashes.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.current_hashes() == ref
