"""Tests of ``emlbdem bench coupled`` on the real fracture scene (no timing assertions)."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from coupling.checks import bench_coupled
from coupling.scene import scene_from_dict


def test_fracture_35_is_the_bundled_scene_and_the_default():
    d = bench_coupled.fracture_35_scene_dict()
    s = scene_from_dict(d)
    assert s.derived.nodes == (80, 80, 46)
    assert s.packing is not None and s.packing.solid_fraction == 0.35
    scenes = bench_coupled._check_args(argparse.Namespace(
        steps=3, repeats=1, scenes="default,fracture_35"))
    assert scenes == ["default", "fracture_35"]
    parser = argparse.ArgumentParser()
    bench_coupled.add_arguments(parser)
    assert parser.parse_args([]).scenes == "default,fracture_35"
    v = bench_coupled.variants(d, 3)
    assert scene_from_dict(v["full"]).derived.n_steps == 3
    assert v["em_off"]["coulomb"]["enabled"] is False and "fields" not in v["em_off"]


def test_packing_is_made_once_and_loaded_by_path(tmp_path):
    d = bench_coupled.fracture_35_scene_dict()
    d["packing"]["solid_fraction"] = 0.10  # fewer spheres: a quicker packing for the test
    packed = bench_coupled.with_packed_state(d, tmp_path)
    path = packed["packing"]["state_path"]
    assert "solid_fraction" not in packed["packing"]
    assert packed["packing"]["charge_c"] == d["packing"]["charge_c"]
    s = scene_from_dict(packed)
    assert s.packing.state_path == path
    # a scene that already has its state is returned as it is
    assert bench_coupled.with_packed_state(packed, tmp_path / "other") == packed
    assert not (tmp_path / "other").exists()


def test_plain_lbm_reference_has_the_rock_mask(monkeypatch):
    """The plain LBM step of the comparison is built on the driver's lattice: same shape,
    rock voxels as solid, the scene's body force."""
    from coupling.fracture import solid_mask
    from lbm import solver

    seen = {}

    class Spy(solver.LBMSolver):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            seen["solver"] = self

    monkeypatch.setattr(solver, "LBMSolver", Spy)
    d = bench_coupled.fracture_35_scene_dict()
    plain = bench_coupled._plain_solver(d)
    assert bench_coupled._time_plain(plain, 1) > 0.0
    s = scene_from_dict(d)
    fl = seen["solver"]
    assert fl is plain
    mask = solid_mask(s.domain.geometry, s.lattice.dx_m, solid_layers=1)
    assert fl.shape == (46, 80, 80) and np.array_equal(fl.solid, mask) and mask.any()


@pytest.mark.slow  # the bench at its own length on the 80 x 80 x 46 fracture scene
def test_bench_fracture_35_runs(tmp_path):
    """The bench's own run length (20 and 60 coupled steps), 3 repeats (medians; the
    command's default is 5) of every variant: per-part costs and both target ratios
    present, the plain step timed on both sides of every repeat."""
    # with runs of 2 / 6 and 6 / 18 steps the one-off costs that the difference of the two
    # runs cancels varied by more than the ~0.2 ms per step orchestration, whose share
    # then came out negative (-0.14, -0.08); with 20 / 60 steps but a single repeat a
    # 26 ms hiccup in one short run did the same (-0.11), hence the bench's median of 3
    r = bench_coupled.bench_scene("fracture_35", steps=20, repeats=3, work=tmp_path)
    full = r["variants"]["full"]
    assert {"lbm", "imb_map", "dem", "orchestration"} <= set(full["parts_ms_per_step"])
    assert r["particles"] == 301 and r["nodes_xyz"] == [80, 80, 46]
    assert 0.0 <= r["orchestration_share"] < 1.0 and r["coupled_over_lbm"] > 0.0
    assert "saving_pct" in r["variants"]["em_off"]
    pairs = r["plain_lbm_step_ms_before_after"]
    assert len(pairs) == 3 and all(a > 0.0 and b > 0.0 for a, b in pairs)
    assert len(r["coupled_step_ms_repeats"]) == 3
    for ratio, coupled, (a, b) in zip(r["coupled_over_lbm_repeats"],
                                      r["coupled_step_ms_repeats"], pairs, strict=True):
        assert np.isclose(ratio, coupled / (0.5 * (a + b)), rtol=1e-12)
    assert r["coupled_over_lbm"] == float(np.median(r["coupled_over_lbm_repeats"]))
    # the bench takes the drifts from the pairs in seconds, these are in ms: equal to
    # round-off (rtol 1e-12), so the steady set can differ only within 1e-12 of the limit
    drifts, steady, n = bench_coupled.steady_ratios(r["coupled_over_lbm_repeats"], pairs)
    assert np.allclose(r["plain_drift_repeats"], drifts, rtol=1e-12, atol=0.0)
    assert r["steady_repeats"] == n and r["coupled_over_lbm_steady"] == steady


def test_steady_ratios_leave_out_repeats_where_the_machine_changed_speed():
    """A repeat whose plain step changed by more than STEADY_DRIFT across it is left out
    of the steady median; no steady repeat gives None, not a number."""
    # the run of 2026-12-15: plain before / after [ms] and the repeats' ratios
    pairs = [(5.00, 6.42), (6.04, 5.97), (5.48, 5.83), (5.14, 1.99), (1.87, 3.16)]
    ratios = [2.90, 2.96, 3.14, 1.97, 3.73]
    drifts, steady, n = bench_coupled.steady_ratios(ratios, pairs)
    # |after - before| / mean worked by hand to 5 significant figures, hence rtol 1e-4
    assert np.allclose(drifts, [0.24869, 0.011657, 0.061892, 0.88359, 0.51292], rtol=1e-4,
                       atol=0.0)
    assert [d <= bench_coupled.STEADY_DRIFT for d in drifts] == [False, True, True, False,
                                                                 False]
    assert n == 2 and steady == np.median([2.96, 3.14])
    assert bench_coupled.steady_ratios(ratios, pairs, limit=1.0)[1:] == (np.median(ratios), 5)
    assert bench_coupled.steady_ratios([2.0], [(1.0, 2.0)]) == ([2.0 / 3.0], None, 0)
