"""Tests of ``emlbdem bench dem`` (no timing assertions: the numbers are the bench's)."""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest

from coupling.checks import bench_dem
from coupling.scene import scene_from_dict


def test_bench_scene_is_a_dem_only_box_of_moving_spheres():
    d = bench_dem.scene_dict(1000, 50)
    s = scene_from_dict(d)
    assert not s.fluid.enabled and len(s.particles) == 1000 and s.derived.n_steps == 50
    speeds = np.linalg.norm([p.velocity_m_s for p in s.particles], axis=1)
    # |v| = SPEED_M_S to round-off of the normalisation, hence rtol 1e-12
    np.testing.assert_allclose(speeds, bench_dem.SPEED_M_S, rtol=1e-12)
    assert s.output.particles_interval == 10  # the scene default, unless asked otherwise
    assert scene_from_dict(bench_dem.scene_dict(8, 5, particles_interval=100)).output \
        .particles_interval == 100


def test_bench_count_times_driver_and_liggghts_on_the_same_steps(tmp_path):
    """The driver and LIGGGHTS alone integrate the same deck and steps: their final
    states agree bitwise (1500 steps: the spheres have collided by then,
    tests/test_dem_only.py); every reported field is there."""
    r = bench_dem.bench_count(27, steps=1500, repeats=2, work=tmp_path)
    assert r["steps"] == 1500 and r["particles"] == 27
    assert r["final_state_max_diff_m"] == 0.0
    assert len(r["ratio_repeats"]) == 2 and len(r["ratio_cpu_repeats"]) == 2
    for a, b, ratio in zip(r["driver_us_per_step_repeats"], r["liggghts_us_per_step_repeats"],
                           r["ratio_repeats"], strict=True):
        assert math.isclose(ratio, a / b, rel_tol=1e-12)
    assert r["ratio"] == float(np.median(r["ratio_repeats"]))
    assert {"dem", "output"} <= set(r["driver_parts_us_per_step"])


def test_bad_arguments_are_refused_before_any_work():
    ok = argparse.Namespace(particles="1000,10000", intervals="10,100", steps=None, repeats=3)
    assert bench_dem._check_args(ok) == ([1000, 10000], [10, 100])
    for bad in ({"particles": "1000,x"}, {"particles": "0"}, {"intervals": ""},
                {"repeats": 0}, {"steps": 0}):
        with pytest.raises(ValueError):
            bench_dem._check_args(argparse.Namespace(**{**vars(ok), **bad}))
