"""The modules behind ``emlbdem validate`` on their cheapest settings, in the default tier.

The checks themselves (converged drag factors, oscillating-sphere amplitudes, the
point-charge cases at full length) are in ``tests/validation/``, which the default
``python -m pytest`` leaves out; these run the same code paths for a few steps, so that a
change that breaks them shows in the default tier too.
"""

from __future__ import annotations

import math

import pytest

from coupling.checks import em as ev
from coupling.checks.imb import drag_array_case
from coupling.checks.oscillating import OscillatingSphereCase
from lbm.analytic import zick_homsy_drag_factor


def test_drag_case_runs_a_few_steps_and_reports_them():
    r = drag_array_case(0.216, 2.0, max_steps=100, check_every=50)
    # L = round(a (4 pi / (3 phi))^(1/3)) = round(2 * 2.69) = 5 nodes per cell edge
    assert r["L"] == 5 and r["steps"] == 100
    assert r["converged"] is False  # two calm checks 50 steps apart cannot settle in 100
    assert math.isfinite(r["K"]) and r["K"] > 0.0
    assert r["K_ref"] == zick_homsy_drag_factor(0.216)
    assert r["rel_error"] == pytest.approx((r["K"] - r["K_ref"]) / r["K_ref"], rel=1e-12)


def test_oscillating_case_is_set_up_without_running():
    c = OscillatingSphereCase.at_acoustic_ratio(3.0, 0.1, box_over_radius=6.0, cycles=6.0,
                                                fit_cycles=3.0)
    assert c.acoustic_ratio == pytest.approx(0.1, rel=1e-12)
    assert c.box_nodes >= 18 and c.n_steps > 0  # 6 radii of 3 nodes: 18 nodes at least


def test_coulomb_pair_runs_through_liggghts_to_a_short_separation():
    r = ev.coulomb_pair(r_end_m=1.02e-3)
    assert r["case"] == "coulomb_pair" and r["steps"] > 0
    assert r["separation_m"] >= 1.02e-3
    assert r["measured"] > 0.0 and math.isfinite(r["rel_error"])


def test_child_json_reads_rank_0s_line_among_terminal_codes():
    from coupling.checks import child_json

    # what `mpirun -n 2` printed with colorama installed: one rank's reset code before rank
    # 0's line, the other's after it
    out = '\x1b[0m{"ranks": 2, "equal": true}\n\x1b[0m'
    assert child_json(out, "mpirun") == {"ranks": 2, "equal": True}
    assert child_json('notice\n[1, 2]\n{"a": 1}\n', "child") == {"a": 1}
    with pytest.raises(RuntimeError, match="child printed no JSON line"):
        child_json("\x1b[0m\x1b[0m", "child")
