"""The paper's findings (i)-(iv) of Sec. 3.1-3.2 checked on the records of a sweep."""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from coupling.studies.reproduce.scales import FREQUENCY_SERIES_CHARGE_C, PAPER_FORCE_10PCT_N


def _ok(rec: Mapping[str, Any]) -> bool:
    """Whether a record counts for the findings: ``ok`` and without wall contact."""
    return rec["status"] == "ok" and not rec["measures"].get("wall_contact", False)


def state_label(rec: Mapping[str, Any]) -> str:
    """How a record is reported: its status, or ``wall-contact`` for an ``ok`` run that
    touched a wall (:func:`coupling.studies.reproduce.measures.oscillation_measures`)."""
    if rec["status"] == "ok":
        return "wall-contact" if rec["measures"].get("wall_contact") else "ok"
    return rec["status"]


def finding_checks(records: Sequence[Mapping[str, Any]], radius_m: float,
                   ) -> list[dict[str, Any]]:
    """The paper's findings (i)-(iv) (Sec. 3.1-3.2) checked on sweep records.

    Only ``ok`` points without wall contact count.  Each check is a dict with ``finding``,
    ``criterion``, ``value`` (text), ``passed`` (True/False, or None when the data do not
    allow the check -- too few usable points -- which the report prints as n/a).
    """
    good = [r for r in records if _ok(r)]
    at50 = [r for r in good if r["params"]["frequency_hz"] == 50.0]
    out: list[dict[str, Any]] = []

    # (i) equal q E0 gives the same response.  The model sees q and E0 only through the
    # force q E(t) (Eq. 22), so equal products give the same run up to the rounding of the
    # product (1e-16 relative); 1e-6 allows that rounding to be amplified over the run.
    groups: dict[float, list[float]] = {}
    for r in at50:
        groups.setdefault(float(f"{r['params']['force_n']:.12e}"), []).append(
            r["measures"]["displacement_amplitude_m"])
    spreads = {f: (max(v) - min(v)) / max(v) for f, v in groups.items() if len(v) >= 2}
    tol_i = 1e-6
    if spreads:
        worst = max(spreads.values())
        out.append({"finding": "(i) equal q*E0 gives the same response",
                    "criterion": f"relative spread of |X| within each equal-q*E0 group <= "
                                 f"{tol_i:g}",
                    "value": "; ".join(f"q*E0 = {f:.0e} N: spread {s:.2e} "
                                       f"({len(groups[f])} runs)" for f, s in spreads.items()),
                    "passed": bool(worst <= tol_i)})
    else:
        out.append({"finding": "(i) equal q*E0 gives the same response", "criterion":
                    "needs two usable runs of equal q*E0", "value": "no such pair",
                    "passed": None})

    # (ii) force to move the particle by 10 % of its radius.  The paper's particle size and
    # fluid are unstated, so only the order of magnitude is comparable: pass if within a
    # factor 10^0.5 of 1e-6 N (log10 distance <= 0.5).
    target = 0.1 * radius_m
    pairs = sorted((r["params"]["force_n"], r["measures"]["displacement_amplitude_m"])
                   for r in at50)
    forces = np.array([p[0] for p in pairs])
    disps = np.array([p[1] for p in pairs])
    if forces.size >= 2 and np.unique(forces).size >= 2:
        slope, icpt = np.polyfit(np.log10(forces), np.log10(disps), 1)
        f10 = 10.0 ** ((math.log10(target) - icpt) / slope)
        out.append({"finding": "(ii) force for |X| = 10 % of the radius",
                    "criterion": "within a factor sqrt(10) of the paper's 1e-6 N "
                                 "(|log10(F/1e-6 N)| <= 0.5)",
                    "value": f"{f10:.3g} N (log-log fit of |X|(q*E0) at 50 Hz, "
                             f"{forces.size} runs; target |X| = {target:.3g} m)",
                    "passed": bool(abs(math.log10(f10 / PAPER_FORCE_10PCT_N)) <= 0.5),
                    "force_n": f10})
    else:
        out.append({"finding": "(ii) force for |X| = 10 % of the radius", "criterion":
                    "needs two usable forces at 50 Hz", "value": "too few runs",
                    "passed": None})

    # (iii) amplitude grows as frequency falls: at each E0 of the frequency series, |X|
    # strictly decreasing in f.  No tolerance: the analytic response changes by > 30 %
    # between the series' neighbouring frequencies, far above the fit noise.
    series: dict[float, list[tuple[float, float]]] = {}
    for r in good:
        if r["params"]["charge_c"] == FREQUENCY_SERIES_CHARGE_C:
            series.setdefault(r["params"]["field_n_c"], []).append(
                (r["params"]["frequency_hz"], r["measures"]["displacement_amplitude_m"]))
    checks = {e0: sorted(v) for e0, v in series.items() if len(v) >= 2}
    if checks:
        mono = {e0: all(a[1] > b[1] for a, b in itertools.pairwise(v))
                for e0, v in checks.items()}
        out.append({"finding": "(iii) amplitude grows as frequency falls",
                    "criterion": "|X| strictly decreasing in f at every E0 with >= 2 "
                                 "frequencies",
                    "value": "; ".join(f"E0 = {e0:.0e}: " + ", ".join(
                        f"{f:g} Hz {x:.3g} m" for f, x in v) for e0, v in checks.items()),
                    "passed": bool(all(mono.values()))})
    else:
        out.append({"finding": "(iii) amplitude grows as frequency falls", "criterion":
                    "needs >= 2 usable frequencies at one E0", "value": "too few runs",
                    "passed": None})

    # (iv) log-log slope ~ 1 away from walls and the drag threshold.  In the linear
    # (unsteady Stokes) regime |X| is proportional to F; the lattice's nonlinear terms
    # change the response by O(Ma^2) < 1 % at Mach < 0.1, so a slope within 0.05 of 1
    # is linear response, a larger deviation is not.
    if forces.size >= 2 and np.unique(forces).size >= 2:
        slope = float(np.polyfit(np.log10(forces), np.log10(disps), 1)[0])
        out.append({"finding": "(iv) log-log slope ~ 1", "criterion":
                    "|slope of log|X| vs log(q*E0) at 50 Hz - 1| <= 0.05",
                    "value": f"slope {slope:.4f} over F = {forces.min():.0e}..."
                             f"{forces.max():.0e} N ({forces.size} runs)",
                    "passed": bool(abs(slope - 1.0) <= 0.05), "slope": slope})
    else:
        out.append({"finding": "(iv) log-log slope ~ 1", "criterion":
                    "needs two usable forces at 50 Hz", "value": "too few runs",
                    "passed": None})
    return out
