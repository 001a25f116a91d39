"""Unit tests of coupling.em: kernels against NumPy references, Gauss interior, periodic
images, term selection and input checks (Eqs. 22-24)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coupling import em
from coupling.em import (
    COULOMB_CONSTANT_N_M2_C2,
    ElectromagneticForces,
    UniformField,
    build_cell_list,
    lorentz_force,
    lorentz_force_reference,
    pair_fields_direct,
    pair_fields_direct_serial,
    pair_fields_reference,
)

K = COULOMB_CONSTANT_N_M2_C2
KM = em.MU0_T_M_A / (4 * math.pi)
# Kernel vs reference: both sum the same float64 terms in a different order; 1e-12 of the
# largest component leaves room for cancellation across ~100 terms yet catches any
# missing or doubled pair (a single pair is >= 1e-6 of the total in these configurations).
RTOL = 1e-12


def random_config(seed: int, n: int, box: float = 1e-3, overlaps: bool = True):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0.0, box, (n, 3))
    vel = rng.normal(0.0, 1.0, (n, 3))
    q = rng.uniform(-1e-12, 1e-12, n)
    q[rng.random(n) < 0.2] = 0.0
    rad = rng.uniform(2e-5, 1e-4, n)
    if overlaps and n >= 4:
        pos[1] = pos[0]  # coincident centres
        pos[3] = pos[2] + rng.normal(0.0, 1e-5, 3)  # deep overlap
    return pos, vel, q, rad


def assert_close(a, b):
    scale = max(np.abs(b).max(), 1e-300)
    np.testing.assert_allclose(a, b, rtol=0, atol=RTOL * scale)


# ---------------------------------------------------------------------- UniformField
def test_uniform_field_value_and_static():
    f = UniformField((1.0, -2.0, 3.0), 50.0, 0.3)
    t = 0.0123
    np.testing.assert_allclose(f.value(t), np.array([1, -2, 3]) * math.sin(2 * math.pi * 50 * t
                                                                          + 0.3), rtol=1e-15)
    s = UniformField.static((0.0, 0.0, 2.5))
    np.testing.assert_array_equal(s.value(123.0), [0.0, 0.0, 2.5])
    assert not f.is_zero and not s.is_zero
    assert UniformField((0.0, 0.0, 0.0), 10.0, 1.0).is_zero
    # a static field is its amplitude whatever the phase (not amplitude sin(phase))
    static = UniformField((1.0, 0.0, 0.0), 0.0, 0.0)
    assert not static.is_zero
    np.testing.assert_array_equal(static.value(0.0), [1.0, 0.0, 0.0])
    with pytest.raises(dataclasses.FrozenInstanceError):
        f.frequency_hz = 2.0  # type: ignore[misc]


@pytest.mark.parametrize("kwargs, exc, words", [
    ({"amplitude": (1.0, 2.0)}, ValueError, "3 components"),
    ({"amplitude": "xyz"}, TypeError, "sequence"),
    ({"amplitude": (1.0, "a", 2.0)}, TypeError, "real numbers"),
    ({"amplitude": (1.0, math.nan, 2.0)}, ValueError, "finite"),
    ({"amplitude": (1.0, 0.0, 0.0), "frequency_hz": -1.0}, ValueError, ">= 0"),
    ({"amplitude": (1.0, 0.0, 0.0), "frequency_hz": math.inf}, ValueError, "finite"),
    ({"amplitude": (1.0, 0.0, 0.0), "phase_rad": "0"}, TypeError, "phase_rad"),
])
def test_uniform_field_rejects_bad_input(kwargs, exc, words):
    with pytest.raises(exc, match=words):
        UniformField(**kwargs)


# ---------------------------------------------------------------------- kernels vs refs
@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(0, 30))
def test_lorentz_kernel_matches_reference(seed, n):
    rng = np.random.default_rng(seed)
    q = rng.normal(0, 1e-9, n)
    u = rng.normal(0, 1, (n, 3))
    e = rng.normal(0, 1e3, (n, 3))
    b = rng.normal(0, 1, (n, 3))
    out = np.empty((n, 3))
    lorentz_force(q, u, e, b, True, True, out)
    np.testing.assert_allclose(out, lorentz_force_reference(q, u, e, b), rtol=1e-14, atol=0)
    lorentz_force(q, u, e, b, True, False, out)
    np.testing.assert_allclose(out, q[:, None] * e, rtol=1e-15, atol=0)
    lorentz_force(q, u, e, b, False, True, out)
    np.testing.assert_allclose(out, q[:, None] * np.cross(u, b), rtol=1e-14, atol=0)


def _cells_fields(pos, vel, q, rad, periodic, box, cutoff):
    """Run build_cell_list + pair_fields_cells through the class's binning."""
    forces = ElectromagneticForces(coulomb=True, biot_savart=True, periodic=periodic,
                                   box_length_m=box, cutoff_m=cutoff, pair_method="cells")
    n = pos.shape[0]
    e = np.zeros((n, 3))
    b = np.zeros((n, 3))
    forces._pair_fields(pos, vel, q, rad, True, True, e, b)
    return e, b, forces._ncell.copy()


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(2, 60),
       periodic=st.tuples(st.booleans(), st.booleans(), st.booleans()),
       cut_frac=st.floats(0.05, 0.5))
def test_pair_kernels_match_reference(seed, n, periodic, cut_frac):
    box = (1e-3, 1.3e-3, 0.8e-3)
    pos, vel, q, rad = random_config(seed, n)
    cutoff = cut_frac * min(box)
    per = np.array(periodic)
    e_ref, b_ref = pair_fields_reference(pos, vel, q, rad, periodic, box, cutoff, K, KM)
    e = np.zeros((n, 3))
    b = np.zeros((n, 3))
    pair_fields_direct((pos, vel, q, rad), (per, np.array(box)), (cutoff, K, KM), True, True,
                       e, b)
    assert np.isfinite(e).all() and np.isfinite(b).all()
    assert_close(e, e_ref)
    assert_close(b, b_ref)
    e_s = np.zeros((n, 3))
    b_s = np.zeros((n, 3))
    pair_fields_direct_serial((pos, vel, q, rad), (per, np.array(box)), (cutoff, K, KM), True,
                              True, e_s, b_s)
    np.testing.assert_array_equal(e_s, e)  # same summation order: bitwise equal
    np.testing.assert_array_equal(b_s, b)
    e_c, b_c, _ = _cells_fields(pos, vel, q, rad, periodic, box, cutoff)
    assert_close(e_c, e_ref)
    assert_close(b_c, b_ref)


def test_direct_kernel_without_cutoff_or_periodicity_matches_reference():
    pos, vel, q, rad = random_config(7, 50)
    e_ref, b_ref = pair_fields_reference(pos, vel, q, rad, (False,) * 3, (1.0,) * 3,
                                         math.inf, K, KM)
    e = np.zeros((50, 3))
    b = np.zeros((50, 3))
    pair_fields_direct((pos, vel, q, rad), (np.zeros(3, bool), np.ones(3)), (math.inf, K, KM),
                       True, True, e, b)
    assert_close(e, e_ref)
    assert_close(b, b_ref)


@pytest.mark.parametrize("periodic", [(True, True, True), (False, False, False),
                                      (True, False, True)])
def test_cell_list_with_many_cells_matches_direct(periodic):
    # 400 particles, cutoff a tenth of the box: 10 cells per axis, the 27-cell search path
    box = (2e-3, 2e-3, 2e-3)
    pos, vel, q, rad = random_config(11, 400, box=2e-3)
    cutoff = 2e-4
    e_ref, b_ref = pair_fields_reference(pos, vel, q, rad, periodic, box, cutoff, K, KM)
    e_c, b_c, ncell = _cells_fields(pos, vel, q, rad, periodic, box, cutoff)
    assert (ncell >= 3).all()
    assert_close(e_c, e_ref)
    assert_close(b_c, b_ref)


def test_build_cell_list_bins_every_particle_once():
    pos, _, _, _ = random_config(3, 100)
    ncell = np.array([4, 3, 5], dtype=np.int64)
    head = np.empty(60, dtype=np.int64)
    nxt = np.empty(100, dtype=np.int64)
    ijk = np.empty((100, 3), dtype=np.int64)
    build_cell_list(pos, np.zeros(3), np.array([2.5e-4, 1e-3 / 3, 2e-4]), ncell,
                    np.array([True, False, True]), head, nxt, ijk)
    seen = []
    for c in range(60):
        j = head[c]
        while j >= 0:
            assert (ijk[j, 2] * 3 + ijk[j, 1]) * 4 + ijk[j, 0] == c
            seen.append(j)
            j = nxt[j]
    assert sorted(seen) == list(range(100))


# ---------------------------------------------------------------------- physics
def test_coulomb_outside_and_gauss_interior():
    a, q0, q1 = 1e-4, 2e-12, 3e-12
    forces = ElectromagneticForces()
    for r in (0.0, 0.3 * a, a, 2.5 * a):
        pos = np.array([[0.0, 0.0, 0.0], [r, 0.0, 0.0]])
        f = forces.compute(pos, np.zeros((2, 3)), np.array([q0, q1]), np.array([a, a]), 0.0)
        expected = K * q0 * q1 * (r / a**3 if r < a else 1.0 / r**2)
        # 1e-14: one product and one division in float64
        assert f[1, 0] == pytest.approx(expected, rel=1e-14, abs=0.0)
        np.testing.assert_allclose(f[0], -f[1], rtol=1e-15, atol=0)
        assert np.isfinite(f).all()


def test_interior_uses_source_radius():
    pos = np.array([[0.0, 0.0, 0.0], [5e-5, 0.0, 0.0]])
    q = np.array([1e-12, 1e-12])
    rad = np.array([1e-4, 1e-6])  # 1 is inside 0, 0 is outside 1
    f = ElectromagneticForces().compute(pos, np.zeros((2, 3)), q, rad, 0.0)
    assert f[1, 0] == pytest.approx(K * 1e-24 * 5e-5 / 1e-12, rel=1e-14)
    assert f[0, 0] == pytest.approx(-K * 1e-24 / 5e-5**2, rel=1e-14)


def test_minimum_image_across_periodic_axis():
    box = (1e-3, 1e-3, 1e-3)
    pos = np.array([[0.05e-3, 0.5e-3, 0.5e-3], [0.95e-3, 0.5e-3, 0.5e-3]])
    q = np.array([1e-12, 1e-12])
    rad = np.array([1e-5, 1e-5])
    per = ElectromagneticForces(periodic=(True, False, False), box_length_m=box,
                                cutoff_m=0.5e-3)
    f = per.compute(pos, np.zeros((2, 3)), q, rad, 0.0)
    # image distance 0.1 mm; particle 0 is pushed in +x (away from the image of 1 at -0.05 mm)
    assert f[0, 0] == pytest.approx(K * 1e-24 / 1e-4**2, rel=1e-12)
    free = ElectromagneticForces().compute(pos, np.zeros((2, 3)), q, rad, 0.0)
    assert free[0, 0] == pytest.approx(-K * 1e-24 / 0.9e-3**2, rel=1e-12)
    cut = ElectromagneticForces(cutoff_m=0.5e-3).compute(pos, np.zeros((2, 3)), q, rad, 0.0)
    np.testing.assert_array_equal(cut, 0.0)


def test_biot_savart_between_two_moving_charges():
    # source 0 at rest at origin, target 1 at (r, 0, 0) moving with u = (0, v, 0):
    # u_r = u_0 - u_1 = (0, -v, 0); B = km q0 u_r x r_hat / r^2 = km q0 v / r^2 z_hat
    # F_1 = q1 u_1 x B = q1 v B x_hat
    r, v, q0, q1 = 1e-3, 2.0, 1e-9, 2e-9
    pos = np.array([[0.0, 0.0, 0.0], [r, 0.0, 0.0]])
    vel = np.array([[0.0, 0.0, 0.0], [0.0, v, 0.0]])
    forces = ElectromagneticForces(coulomb=False, biot_savart=True)
    f = forces.compute(pos, vel, np.array([q0, q1]), np.array([1e-4, 1e-4]), 0.0)
    assert f[1, 0] == pytest.approx(q1 * v * KM * q0 * v / r**2, rel=1e-14)
    np.testing.assert_array_equal(f[0], 0.0)  # the source is at rest: u_0 x B = 0
    assert forces.active_terms() == ["biot_savart"]


def test_compute_is_sum_of_terms_and_lorentz_with_fields():
    pos, vel, q, rad = random_config(5, 30)
    forces = ElectromagneticForces(electric_field=UniformField((1e3, 0.0, -2e3), 50.0, 0.2),
                                   magnetic_field=UniformField.static((0.0, 0.5, 1.0)),
                                   biot_savart=True)
    t = 3.3e-3
    total = forces.compute(pos, vel, q, rad, t)
    terms = forces.compute_terms(pos, vel, q, rad, t)
    assert list(terms) == ["lorentz_e", "lorentz_b", "coulomb", "biot_savart"]
    assert_close(total, sum(terms.values()))
    e = np.broadcast_to(forces.electric_field.value(t), (30, 3))
    b = np.broadcast_to(forces.magnetic_field.value(t), (30, 3))
    np.testing.assert_allclose(terms["lorentz_e"], q[:, None] * e, rtol=1e-15)
    np.testing.assert_allclose(terms["lorentz_b"], q[:, None] * np.cross(vel, b), rtol=1e-14)
    out = np.empty((30, 3))
    assert forces.compute(pos, vel, q, rad, t, out=out) is out
    assert_close(out, total)


def test_auto_switches_to_cell_list_and_agrees():
    pos, vel, q, rad = random_config(9, 120, box=1e-3)
    kw = {"periodic": (True, True, True), "box_length_m": (1e-3,) * 3, "cutoff_m": 2.5e-4,
              "biot_savart": True}
    auto = ElectromagneticForces(cell_list_threshold=100, **kw)
    direct = ElectromagneticForces(pair_method="direct", **kw)
    assert auto.uses_cell_list(120) and not auto.uses_cell_list(99)
    assert not direct.uses_cell_list(10**6)
    assert not ElectromagneticForces(cell_list_threshold=1).uses_cell_list(10**6)  # no cutoff
    assert_close(auto.compute(pos, vel, q, rad, 0.0), direct.compute(pos, vel, q, rad, 0.0))


# ---------------------------------------------------------------------- term selection
def test_active_terms_follow_inputs(monkeypatch):
    zero_b = UniformField((0.0, 0.0, 0.0), 5.0, 0.0)
    forces = ElectromagneticForces(electric_field=UniformField.static((1.0, 0.0, 0.0)),
                                   magnetic_field=zero_b)
    assert forces.active_terms() == ["lorentz_e", "coulomb"]
    assert forces.active_terms(np.zeros(5)) == []
    assert forces.active_terms(np.array([0.0, 1e-12, 0.0])) == ["lorentz_e"]
    assert ElectromagneticForces(coulomb=False).active_terms() == []

    def boom(*args):
        raise AssertionError("kernel must not run")

    monkeypatch.setattr(em, "pair_fields_direct", boom)
    monkeypatch.setattr(em, "pair_fields_direct_serial", boom)
    monkeypatch.setattr(em, "lorentz_force", boom)
    pos, vel, _, rad = random_config(1, 6)
    f = forces.compute(pos, vel, np.zeros(6), rad, 0.0)
    np.testing.assert_array_equal(f, 0.0)
    assert forces.compute_terms(pos, vel, np.zeros(6), rad, 0.0) == {}


def test_single_charge_computes_no_pair_term(monkeypatch):
    def boom(*args):
        raise AssertionError("pair kernel must not run")

    monkeypatch.setattr(em, "pair_fields_direct", boom)
    monkeypatch.setattr(em, "pair_fields_direct_serial", boom)
    forces = ElectromagneticForces(electric_field=UniformField.static((2.0, 0.0, 0.0)))
    pos, vel, _, rad = random_config(1, 4)
    q = np.array([0.0, 3e-12, 0.0, 0.0])
    f = forces.compute(pos, vel, q, rad, 0.0)
    np.testing.assert_array_equal(f[:, 0], [0.0, 6e-12, 0.0, 0.0])


# ---------------------------------------------------------------------- bad input
@pytest.mark.parametrize("kwargs, exc, words", [
    ({"pair_method": "fast"}, ValueError, "pair_method must be one of"),
    ({"pair_method": "cells"}, ValueError, "finite cutoff_m"),
    ({"periodic": (True, False, False)}, ValueError, "box_length_m is required"),
    ({"periodic": (True, False, False), "box_length_m": (1e-3, 1.0, 1.0)}, ValueError,
     "at most half"),
    ({"periodic": (True, False, False), "box_length_m": (-1.0, 1.0, 1.0), "cutoff_m": 0.1},
     ValueError, "box_length_m\\[0\\]"),
    ({"periodic": (True, False)}, ValueError, "three bools"),
    ({"periodic": (1, 0, 0)}, TypeError, "periodic\\[0\\] must be a bool"),
    ({"cutoff_m": 0.0}, ValueError, "cutoff_m must be > 0"),
    ({"coulomb_constant_n_m2_c2": -9e9}, ValueError, "coulomb_constant"),
    ({"coulomb": "yes"}, TypeError, "coulomb must be a bool"),
    ({"electric_field": (1.0, 0.0, 0.0)}, TypeError, "UniformField"),
    ({"cell_list_threshold": 0}, ValueError, "cell_list_threshold"),
    ({"cell_list_threshold": 2.5}, TypeError, "cell_list_threshold"),
])
def test_configuration_rejected(kwargs, exc, words):
    with pytest.raises(exc, match=words):
        ElectromagneticForces(**kwargs)


def test_state_rejected_before_work(monkeypatch):
    def boom(*args):
        raise AssertionError("kernel must not run")

    monkeypatch.setattr(em, "pair_fields_direct", boom)
    monkeypatch.setattr(em, "pair_fields_direct_serial", boom)
    monkeypatch.setattr(em, "lorentz_force", boom)
    forces = ElectromagneticForces()
    pos, vel, q, rad = random_config(2, 5)
    cases = [
        ((pos[:4], vel, q, rad, 0.0), ValueError, "positions_m must have shape"),
        ((pos, vel[:, :2], q, rad, 0.0), ValueError, "velocities_m_s must have shape"),
        ((pos, vel, q[:, None], rad, 0.0), ValueError, "charges_c must have 1"),
        ((pos, vel, q, -rad, 0.0), ValueError, "radii_m must be > 0"),
        ((np.where(pos > 5e-4, np.nan, pos), vel, q, rad, 0.0), ValueError, "finite"),
        ((pos.astype(str), vel, q, rad, 0.0), TypeError, "real array"),
        ((pos, vel, q, rad, "0"), TypeError, "t_s"),
        ((pos, vel, q, rad, math.inf), ValueError, "t_s must be finite"),
    ]
    for args, exc, words in cases:
        with pytest.raises(exc, match=words):
            forces.compute(*args)
    with pytest.raises(ValueError, match="out must be"):
        forces.compute(pos, vel, q, rad, 0.0, out=np.empty((5, 2)))
