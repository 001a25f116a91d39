"""DEM contact physics of the LIGGGHTS engine against references.

Every test calls the functions of coupling/checks/dem.py that build the cases of
`emlbdem validate dem`, and asserts on the numbers; the tolerances are defined (and
explained) there and restated here.
"""

from __future__ import annotations

import numpy as np
import pytest

from coupling.checks import dem as dv
from coupling.liggghts import Liggghts


def _by_name(cases, text):
    (case,) = [c for c in cases if text in c["case"]]
    return case


@pytest.fixture(scope="module")
def contact():
    return dv.contact_cases()


@pytest.mark.parametrize("kind", ["wall", "pair"])
def test_contact_time_matches_johnson(contact, kind):
    # e = 1 (no damping): Johnson's t_c to 1 % (the required accuracy); the difference is
    # the published constant's rounding, 2.868 vs 2.86827 (9.3e-5).
    case = _by_name(contact, f"{kind} contact time, e = 1, vs Johnson")
    assert case["rel_error"] < 0.01, case
    # Against the unrounded constant only the time-step error remains (~1e-7 measured
    # with ~3000 steps per contact); 1e-5 bounds it.
    exact = _by_name(contact, f"{kind} contact time, e = 1, vs unrounded")
    assert exact["rel_error"] < 1e-5, exact


@pytest.mark.parametrize("kind", ["wall", "pair"])
def test_restitution_matches_set_value(contact, kind):
    # LIGGGHTS' damping is calibrated to give e for a head-on Hertz impact; 1 % (the
    # required accuracy).
    case = _by_name(contact, f"{kind} restitution, e = 0.8")
    assert case["rel_error"] < 0.01, case


def test_binary_and_library_give_identical_trajectories():
    # Same code and operations: bitwise equality (tolerance 0), for 27 spheres with
    # wall and pair contacts over 20000 steps (in-process in 20 pre-no chunks).
    cases = dv.binary_identity_cases(nsteps=20000, nchunks=20)
    assert len(cases) == 3 and all(c["rel_error"] == 0.0 for c in cases), cases


def test_identity_run_has_contacts():
    # The identity check means something only if the run has wall and pair contacts:
    # friction makes the spheres spin, and some end the run touching another sphere.
    with Liggghts() as dem:
        dem.file(dv.BOX_DECK, dv.IDENTITY_VARIABLES)
        dem.run(20000, walls="off")
        assert np.max(np.abs(dem.omega_by_id())) > 1.0  # rad/s; zero without contacts
        x = dem.positions_by_id()
        gaps = np.linalg.norm(x[:, None] - x[None], axis=-1) + np.eye(len(x))
        assert gaps.min() < 2.05e-3  # some pair within 5 % of contact (d = 2 mm)


def test_lammps_agrees_on_head_on_impacts():
    # PyPI LAMMPS (hertz/material, coeff_restitution) in a child process against
    # LIGGGHTS hertz: same model, integrator and step -> 1e-6 relative (the required accuracy); the
    # measured agreement is ~1e-16.
    cases = dv.lammps_cases()
    assert len(cases) == 6
    for case in cases:
        assert case["rel_error"] <= 1e-6, case


@pytest.fixture(scope="module")
def oblique():
    from coupling.checks import oblique as ob

    return ob.oblique_cases()


def test_oblique_impacts_follow_each_engines_tangential_law(oblique):
    # Oblique wall (v_t/v_n = 0.3, 1, 5) and pair impacts, tangential dashpot on and off:
    # LIGGGHTS' tangential history and LAMMPS' Mindlin model each reproduce a NumPy
    # reference of their own law (coupling.checks.oblique.reference_impact) to 1e-9 of
    # the rebound speeds and spin (measured <= 4e-11): the engines differ only by the two
    # known model differences (lever arm R - delta/2 vs R; Coulomb cap on the spring vs
    # on spring + dashpot), which move the rebound spin by up to 12 %.
    law = [c for c in oblique if "vs its law" in c["case"]]
    assert len(law) == 16
    for case in law:
        assert case["rel_error"] <= 1e-9, case


def test_sliding_oblique_impact_obeys_coulomb(oblique):
    # Gross sliding (v_t/v_n = 5, dashpot off): dv_t = mu (1 + e) v_n in both engines, to
    # 2 % (measured +0.84 %: mu |F_n| is also applied while the normal dashpot makes F_n
    # slightly attractive at the end of the contact; coupling.checks.oblique.TOL_SLIDING)
    sliding = [c for c in oblique if "sliding" in c["case"]]
    assert len(sliding) == 2
    for case in sliding:
        assert case["rel_error"] <= 0.02, case


def test_oblique_reference_sees_the_two_model_differences():
    # each difference alone moves the rebound of the v_t/v_n = 1 wall impact by more than
    # 1e-9 (so the per-engine checks above tell the two laws apart): lever arm -6.9 %
    # and Coulomb cap +12 % of the spin (measured)
    from coupling.checks import oblique as ob

    rows = {r["impact"]: r for r in ob.law_differences()}
    row = rows["wall v_t/v_n = 1"]
    assert abs(row["lever_arm"][2]) > 0.01 and abs(row["coulomb_limit"][2]) > 0.01, row


def test_resting_sphere_loads_floor_with_weight():
    # Settled sphere: chunk-mean wall force = m g up to m dv/T after ~exp(-60) decay
    # and rounding (measured ~1e-14); 1e-6 (the required accuracy).  Other walls exactly zero.
    floor, lateral, others = dv.resting_load_cases()
    assert floor["rel_error"] < 1e-6, floor
    assert lateral["measured"] == 0.0 and others["measured"] == 0.0, (lateral, others)


def test_mesh_walls_read_separately(tmp_path):
    # Lower plate pressed by 1e-3 N, upper by 2e-3 N (injected forces): each STL mesh
    # reports its own load to 1e-6 relative (static equilibrium, as above).
    cases = dv.mesh_wall_cases(tmp_path)
    assert (tmp_path / "lower.stl").exists() and (tmp_path / "upper.stl").exists()
    for case in cases:
        assert case["rel_error"] < 1e-6, case
