"""Regenerate ``validation_errors.json``: the signed errors against the literature that our
validation runs measure, which the validation tests hold each run to (within a margin the
test states).

    python tests/regression/make_validation_errors.py [--only imb|oscillating]

The errors are of emlbdem's own output (how far our drag or our phase lag is from Zick &
Homsy or Landau & Lifshitz at a coarse resolution), so they are regression values, not
references: a bound on the size of a large error alone lets a wrong model pass (drag x 1.1
moves an error of -15 % to -7 %), so the tests check each error on both sides of the value
stored here.  The runs are deterministic.  Regenerate only when a change is *meant* to move
them (the IMB model, a kernel, the scenes' tau), and say in the commit which moved and why.
It takes 10 to 15 minutes on one core.  ``--only`` recomputes one group and keeps the other
group's stored values.
"""

from __future__ import annotations

import argparse
import datetime
import json
import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
OUTPUT = HERE / "validation_errors.json"
GENERATED_BY = "python tests/regression/make_validation_errors.py [--only imb|oscillating]"

#: Zick & Homsy: the fast subset (phi 0.216 at the default tau of each weighting) ...
FAST_PHI, FAST_RADII = 0.216, (2.0, 3.0, 4.0)
#: ... and the tau and sub-cells of the bundled scenes (NT weighting; tau 0.98: the
#: fracture scenes at a/dx = 4, tau 0.62: the default scene at a/dx = 5).
SHIPPED_SERIES = ((0.98, 0.216), (0.98, 0.125), (0.62, 0.216), (0.62, 0.125))
SHIPPED_RADII = (2.0, 3.0, 4.0, 5.0, 6.0)
SHIPPED_SUBCELLS = 4


def shipped_key(tau: float, phi: float) -> str:
    """The name of a shipped-tau drag series in the file."""
    return f"imb.shipped.tau{tau:g}.phi{phi:g}"


def _fast(weighting: str) -> list[float]:
    from coupling.checks.imb import drag_array_case

    return [drag_array_case(FAST_PHI, a, weighting)["rel_error"] for a in FAST_RADII]


def _shipped(tau: float, phi: float) -> list[float]:
    from coupling.checks.imb import drag_array_case

    return [drag_array_case(phi, a, "noble_torczynski", tau=tau,
                            subcells=SHIPPED_SUBCELLS)["rel_error"]
            for a in SHIPPED_RADII]


def _side_lag_at_2() -> float:
    from coupling.checks.oscillating import driver_case, run_oscillating_sphere

    res = run_oscillating_sphere(driver_case(2.0))
    return res.phase_lag - res.phase_ref


def _driver_phase_at_2() -> float:
    from coupling.checks.oscillating import driver_case, run_driver_case

    with tempfile.TemporaryDirectory(prefix="emlbdem-oscillating-") as tmp:
        row = run_driver_case(driver_case(2.0), tmp)
    if row["status"] != "completed":
        raise RuntimeError(f"the driver run at a/dx = 2 ended {row['status']!r}")
    return row["phase_error"]


#: name -> (group, what it is, how it is computed).
ERRORS: dict[str, tuple[str, str, Callable[[], Any]]] = {
    **{f"imb.fast.{w}": (
        "imb",
        (f"signed relative error of K against Zick & Homsy, phi {FAST_PHI}, a/dx "
         f"{FAST_RADII}, weighting {w} at its default tau (coupling.checks.imb."
         f"drag_array_case)"),
        lambda w=w: _fast(w)) for w in ("epsilon", "noble_torczynski")},
    **{shipped_key(tau, phi): (
        "imb",
        (f"signed relative error of K against Zick & Homsy, phi {phi}, tau {tau}, "
         f"noble_torczynski, {SHIPPED_SUBCELLS} sub-cells, a/dx {SHIPPED_RADII}"),
        lambda tau=tau, phi=phi: _shipped(tau, phi)) for tau, phi in SHIPPED_SERIES},
    "oscillating.side.a2.lag_minus_reference_rad": (
        "oscillating",
        ("velocity phase lag minus Landau & Lifshitz's of the side path "
         "(run_oscillating_sphere) at a/dx = 2, driver_case(2.0) (rad)"),
        _side_lag_at_2),
    "oscillating.driver.a2.phase_error": (
        "oscillating",
        ("relative error of the velocity phase lag against Landau & Lifshitz through "
         "CoupledSimulation + LIGGGHTS (run_driver_case) at a/dx = 2"),
        _driver_phase_at_2),
}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", choices=sorted({g for g, _, _ in ERRORS.values()}))
    args = parser.parse_args(argv)
    values = {}
    if args.only and OUTPUT.exists():
        values = json.loads(OUTPUT.read_text())["values"]
    for name, (group, what, fn) in ERRORS.items():
        if args.only is None or group == args.only:
            values[name] = {"what": what, "value": fn()}
            print(name, values[name]["value"], flush=True)
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                            check=True, cwd=HERE).stdout.strip()
    doc = {"what": ("signed errors against the literature of emlbdem's validation runs at "
                    "coarse resolution (our output; tests/golden.py measured_error)"),
           "generated_by": GENERATED_BY, "generated_at_commit": commit,
           "date": datetime.date.today().isoformat(), "values": values}
    OUTPUT.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    main()
