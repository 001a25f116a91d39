"""IMB drag of simple cubic sphere arrays against Zick & Homsy (1982).

See :mod:`coupling.checks.imb` for the normalisation of F and U (the body-force pitfall).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from golden import measured_error
from regression.make_validation_errors import (
    FAST_PHI,
    FAST_RADII,
    SHIPPED_RADII,
    SHIPPED_SERIES,
    SHIPPED_SUBCELLS,
    shipped_key,
)

from coupling.checks.imb import PHIS, RADII, drag_array_case, shipped_settings
from lbm.imb import WEIGHTINGS

#: The signed errors of K at a/dx = 2, 3, 4 of the fast subset (phi = 0.216, default tau;
#: measured -53.2, -28.6, -15.5 % with B = eps at tau 1.15, -42.3, -20.8, -10.4 % with NT
#: at tau 0.7) are our own output, stored in tests/regression/validation_errors.json
#: ("imb.fast.<weighting>", make_validation_errors.py regenerates them).  Each run must
#: land within MARGIN of its stored value, on both sides: a bound on |error| alone let
#: K x 1.1 pass, since these errors are large and from below (tests.mutations, drag*1.1).
#: The runs are deterministic (the same K to round-off on every run), so the 2 points only
#: allow a kernel change that moves K by < 2 % of K_ref; K x 1.1 or x 0.9 moves the
#: error by 10 % of 1 + error: 4.1-10 points at the errors here and at the shipped tau.
MARGIN = 0.02

#: Zick & Homsy at the tau and a/dx the bundled scenes run (NT, NBB, 4 sub-cells per
#: edge; emlbdem validate imb, "shipped" rows), measured signed errors at a/dx = 2, 3, 4,
#: 5, 6 (target radii):
#:
#: * tau 0.98 (fracture_10, fracture_35; a/dx = 4): phi 0.216: -58.5, -36.3, -23.3,
#:   -17.2, -11.9 %; phi 0.125: -51.5, -24.7, -16.4, -11.6, -8.0 % (from below, falling).
#:   At the tau 0.7 of the monotone table the same a/dx = 4 gives -10.4 / -6.9 %: the
#:   fracture scenes' drag is 2-3x further off.
#: * tau 0.62 (default, five_particles; a/dx = 5): phi 0.216: -30.2, -14.8, -7.1, -2.9,
#:   -1.2 %; phi 0.125: -30.5, -6.1, -3.3, -1.7, +0.03 % -- the sign changes between 5
#:   and 6, so each resolution gets its own band, not a monotone fall.
#:
#: Each to land within MARGIN of its stored value (the series, radii and sub-cells are
#: those of the generator, tests/regression/make_validation_errors.py).


def _shipped_measured(tau: float, phi: float) -> list[float]:
    return measured_error(shipped_key(tau, phi))


@pytest.mark.parametrize("weighting", WEIGHTINGS)
def test_drag_converges_with_resolution_dense_array(weighting):
    """Fast subset: phi = 0.216 (smallest cells), a/dx = 2, 3, 4."""
    rows = [drag_array_case(FAST_PHI, a, weighting) for a in FAST_RADII]
    errors = [abs(r["rel_error"]) for r in rows]
    # every K is a steady state: K stationary and the momentum balance F = G sum (1 - B)
    # to balance_tol = 1e-4 (the mean-flow mode)
    assert all(r["converged"] for r in rows)
    # the discretisation error must fall as the sphere is resolved better, from below at
    # the default tau (coupling.checks.imb.DEFAULT_TAU)
    assert errors[0] > errors[1] > errors[2]
    assert all(r["rel_error"] < 0.0 for r in rows)
    # ... at least at first order, the formal order of the IMB boundary: halving the
    # spacing must at least halve the error.  Measured a/dx = 2 -> 4: -53 -> -15.5 %
    # (eps, tau 1.15), -42 -> -10.4 % (NT, tau 0.7), observed orders 1.8 and 2.0.  The
    # accuracy claim (3 % at a/dx = 8) is the full table's.
    assert errors[2] <= 0.5 * errors[0]
    # ... and each error within MARGIN of its stored value (validation_errors.json)
    signed = [r["rel_error"] for r in rows]
    assert np.allclose(signed, measured_error(f"imb.fast.{weighting}"), rtol=0.0,
                       atol=MARGIN), signed


def test_shipped_settings_are_the_bundled_scenes():
    got = {(s["tau"], s["a_over_dx"]): s for s in shipped_settings()}
    assert set(got) == {(0.98, 4.0), (0.62, 5.0)}
    assert got[(0.98, 4.0)]["scenes"] == ["fracture_10", "fracture_35"]
    assert got[(0.62, 5.0)]["scenes"] == ["default", "five_particles"]
    assert {(s["weighting"], s["operator"], s["subcells"]) for s in got.values()} == {
        ("noble_torczynski", "nbb", 4)}


@pytest.mark.parametrize("tau, phi", SHIPPED_SERIES)
def test_drag_at_the_shipped_tau(tau, phi):
    """The error of K at the scenes' tau within MARGIN of its measured value at each a/dx
    (validation_errors.json): the sign changes between a/dx 5 and 6 at tau 0.62, phi 0.125, so
    each resolution is checked on its own, not a monotone fall."""
    rows = [drag_array_case(phi, a, "noble_torczynski", tau=tau, subcells=SHIPPED_SUBCELLS)
            for a in SHIPPED_RADII]
    assert all(r["converged"] for r in rows)
    signed = [r["rel_error"] for r in rows]
    assert np.allclose(signed, _shipped_measured(tau, phi), rtol=0.0, atol=MARGIN), signed


@pytest.mark.parametrize("weighting", WEIGHTINGS)
def test_drag_independent_of_position_in_cell(weighting):
    """Sub-grid smoothness: K of an a/dx = 4 sphere (phi = 0.064) moved within its cell."""
    offsets = [(0.0, 0.0, 0.0), (0.5, 0.5, 0.5), (0.25, 0.0, 0.0), (0.3, 0.7, 0.15)]
    ks = np.array([drag_array_case(0.064, 4.0, weighting, offset=o)["K"] for o in offsets])
    # the requirement: <= 1 % spread (the point of the sub-grid solid fraction)
    assert np.ptp(ks) / ks.mean() <= 0.01


@pytest.mark.parametrize("weighting", WEIGHTINGS)
@pytest.mark.parametrize("phi", PHIS)
def test_zick_homsy_full_table(phi, weighting):
    """The full table: |error of K| at a/dx = 2, 3, 4, 6, 8 falls with a/dx and is <= 3 % at 8.

    At the default tau of each weighting (B = eps 1.15, NT 0.7; see
    :data:`coupling.checks.imb.DEFAULT_TAU` for why those and what tau 1.0 / 0.6 did) the
    error converges from below in all eight series; measured at a/dx = 8: -0.59, -0.91,
    -1.6, -2.5 % (eps) and -0.48, -0.73, -0.94, -1.7 % (NT) for phi = 0.027 ... 0.216.
    """
    rows = [drag_array_case(phi, a, weighting) for a in RADII]
    errors = [abs(r["rel_error"]) for r in rows]
    # every K is a steady state: K stationary and the fluid no longer accelerating (the
    # run stops only once the momentum imbalance, about the remaining relative change of
    # U, is below 1e-4, so K is steady to < 0.01 %)
    assert all(r["converged"] for r in rows)
    # the error falls monotonically with resolution (the convergence requirement,
    # strict: no tolerance) ...
    assert all(e1 > e2 for e1, e2 in itertools.pairwise(errors)), errors
    # ... and is within 3 % at a/dx = 8 (the accuracy requirement)
    assert errors[-1] <= 0.03, errors


def test_validate_imb_json_output(capsys):
    """`emlbdem validate imb --json` prints parseable JSON (numpy scalars converted)."""
    import argparse
    import json

    from coupling.checks import imb as imb_validation
    from lbm.analytic import zick_homsy_drag_factor

    parser = argparse.ArgumentParser()
    imb_validation.add_arguments(parser)
    args = parser.parse_args(["--json", "--phi", "0.216", "--radii", "2,3",
                              "--weighting", "noble_torczynski"])
    assert imb_validation.main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["a_target"] for r in out["rows"]] == [2.0, 3.0]
    assert all(r["converged"] and r["K_ref"] == zick_homsy_drag_factor(0.216)
               for r in out["rows"])
    (item,) = out["acceptance"]
    assert item["weighting"] == "noble_torczynski" and isinstance(item["within_3_percent"], bool)
    # the a/dx = 2 -> 3 errors of this series (-42 %, -21 % at tau 0.7) fall
    assert item["falls_with_resolution"] is True
    # the shipped tau values, at the requested radii and the scenes' own a/dx, with the
    # error at the default tau beside them (validation_errors.json has the measured numbers)
    shipped = {st["tau"]: st for st in out["shipped"]}
    assert set(shipped) == {0.62, 0.98}
    for tau, a_ship in ((0.62, 5.0), (0.98, 4.0)):
        st = shipped[tau]
        assert st["a_over_dx"] == a_ship and st["default_tau"] == 0.7
        assert sorted({r["a_target"] for r in st["rows"]}) == sorted({2.0, 3.0, a_ship})
        assert all(r["tau"] == tau and r["subcells"] == 4 for r in st["rows"])
        err = st["error_at_shipped"]["0.216"]
        measured = _shipped_measured(tau, 0.216)[SHIPPED_RADII.index(a_ship)]
        assert abs(err - measured) <= MARGIN
        (base,) = st["default_tau_rows"]
        assert base["tau"] == 0.7 and base["a_target"] == a_ship
        assert st["default_tau_error_at_shipped"]["0.216"] == base["rel_error"]
