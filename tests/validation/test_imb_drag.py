"""IMB drag of simple cubic sphere arrays against Zick & Homsy (1982).

See :mod:`coupling.checks.imb` for the normalisation of F and U (the body-force pitfall).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from coupling.checks.imb import PHIS, RADII, drag_array_case
from lbm.imb import WEIGHTINGS


@pytest.mark.parametrize("weighting", WEIGHTINGS)
def test_drag_converges_with_resolution_dense_array(weighting):
    """Fast subset: phi = 0.216 (smallest cells), a/dx = 2, 3, 4."""
    rows = [drag_array_case(0.216, a, weighting) for a in (2.0, 3.0, 4.0)]
    errors = [abs(r["rel_error"]) for r in rows]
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
    for r in rows:
        # at steady state the particle force balances the body force on the fluid; the
        # run only stops once the imbalance is below balance_tol = 1e-4 (mean-flow mode)
        assert abs(r["force_balance"]) < 1e-4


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
    """Issue #4: |error of K| at a/dx = 2, 3, 4, 6, 8 falls with a/dx and is <= 3 % at 8.

    At the default tau of each weighting (B = eps 1.15, NT 0.7; see
    :data:`coupling.checks.imb.DEFAULT_TAU` for why those and what tau 1.0 / 0.6 did) the
    error converges from below in all eight series; measured at a/dx = 8: -0.59, -0.91,
    -1.6, -2.5 % (eps) and -0.48, -0.73, -0.94, -1.7 % (NT) for phi = 0.027 ... 0.216.
    """
    rows = [drag_array_case(phi, a, weighting) for a in RADII]
    errors = [abs(r["rel_error"]) for r in rows]
    # every K is a steady state: K stationary and the fluid no longer accelerating
    assert all(r["converged"] for r in rows)
    for r in rows:
        # the remaining relative change of U is about the momentum imbalance (mean-flow
        # mode); the run stops below 1e-4 of it, so K is steady to < 0.01 %
        assert abs(r["force_balance"]) < 1e-4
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
