"""The settling sphere of ten Cate et al. (2002) through the coupled driver
(:mod:`coupling.checks.settling`): the set-up and the measure (fast), and E1 at d/dx = 10
against its target (slow: about 1500 coupled steps on 67 x 67 x 107 nodes, 4-7 minutes on
the shared 2-core machine).

The full table (E1-E4 at d/dx = 10 and 16) is run by hand with
``emlbdem validate settling --resolution 16 --json``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from coupling.checks.settling import (
    CASES,
    DIAMETER_M,
    MACH_TARGET,
    TARGET,
    TAU_MAX,
    TAU_MIN,
    TRACES,
    lattice_parameters,
    peak_and_rise_time,
    run_case,
    settling_scene,
)
from coupling.scene import scene_from_dict


def test_peak_and_rise_time_of_a_known_series():
    t = np.linspace(0.0, 2.0, 2001)                 # 1 ms records
    u = 0.04 * (1.0 - np.exp(-t / 0.2))
    u[-300:] *= np.linspace(1.0, 0.5, 300)          # decelerates at the end
    peak, t90 = peak_and_rise_time(t, u)
    assert peak == u.max() == u[1701]               # the last record before slowing down
    expected = -0.2 * math.log(1.0 - 0.9 * peak / 0.04)
    # linear interpolation between 1 ms records of exp(-t / 0.2): dt^2 / 8 * 5 = 6e-7 s
    assert t90 == pytest.approx(expected, abs=1e-6)


def test_lattice_parameters_follow_the_mach_target_within_the_tau_bounds():
    dx = DIAMETER_M / 10
    for case in CASES.values():
        tau, dt = lattice_parameters(case, dx)
        # Eq. 8 links them in every case
        assert tau == pytest.approx(0.5 + 3 * case.kinematic_viscosity_m2_s * dt / dx ** 2,
                                    rel=1e-12)
        assert TAU_MIN <= tau <= TAU_MAX
        mach = case.u_inf_m_s * dt / dx * math.sqrt(3.0)
        if TAU_MIN < tau < TAU_MAX:
            assert mach == pytest.approx(MACH_TARGET, rel=1e-12)
    # E4 is the one clamped at d/dx = 10: its Mach number rises above the target
    tau, dt = lattice_parameters(CASES["E4"], dx)
    assert tau == TAU_MIN


def test_settling_scene_is_the_experiment():
    scene = scene_from_dict(settling_scene(CASES["E1"], 10))
    assert scene.derived.nodes == (67, 67, 107)
    assert scene.domain.size_m == pytest.approx((0.1005, 0.1005, 0.1605), rel=1e-12)
    p = scene.particles[0]
    assert (p.diameter_m, p.density_kg_m3) == (0.015, 1120.0)
    assert p.position_m[2] - 0.5 * p.diameter_m == pytest.approx(0.120, rel=1e-12)
    assert scene.gravity.acceleration_m_s2 == (0.0, 0.0, -9.81)
    assert scene.lattice.inner_fluid == "measured"
    assert scene.run.stop_when.wall == "zlo"


@pytest.mark.slow
def test_e1_at_d10_meets_its_target(tmp_path):
    """E1 (Re 1.5) at d/dx = 10, run to 1.7 s (the experiment peaks at 1.56 s, ours on a
    plateau from 1.5 s on): the peak within the target of u_inf."""
    row = run_case(CASES["E1"], 10, tmp_path, seconds=1.7)
    assert row["status"] == "completed"
    assert abs(row["peak_error"]) <= TARGET
    # against the digitised experiment (reported, documented in docs/validation.md)
    assert row["trace_peak_error"] == pytest.approx(row["peak_m_s"] / TRACES["E1"]["peak_m_s"] - 1)
