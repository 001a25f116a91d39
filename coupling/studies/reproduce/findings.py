"""The paper's findings (i)-(iv) of Sec. 3.1-3.2 checked on the records of a sweep.

Leonardi et al. (2016), end of Sec. 3.2:

i.   for feasible charges the motion is almost identical at a constant product q E0 --
     "this assumption will collapse at large values of charge when the field acting on a
     particle due to Coulomb's law will dominate" (Sec. 3.1);
ii.  a force of at least 1e-6 N moves a particle by about 10 % of its radius;
iii. lower frequencies give larger motion;
iv.  on logarithmic axes the response is linear in the force, away from the walls.

Each check compares the runs with a reference and a stated tolerance, so each can fail
(``tests/test_reproduce.py`` makes each fail once):

* (i) needs particles that interact: the model sees q and E0 of a lone particle only
  through the force q E(t) (Eq. 22), and one particle has no Coulomb partner, so for one
  particle (i) holds by construction and is reported as such (n/a).  In a cluster the
  Coulomb force (Eq. 23) scales as q^2: equal q E0 must give the same amplitude *and* the
  same change of the cluster's spread (:func:`coupling.studies.reproduce.measures.
  oscillation_measures`), within :data:`TOL_I_AMPLITUDE` and :data:`TOL_I_SPREAD`.  At
  q = 1e-12 C the five-particle cluster spreads (the paper's collapse), and (i) fails.
* (ii) the paper's particle and fluid are unstated, so the force for |X| = 10 % of the
  radius is checked against the Landau & Lifshitz response of *this* particle and fluid
  (one free sphere, :func:`lbm.analytic.oscillating_sphere_response`), within
  :data:`TOL_REFERENCE`; the paper's 1e-6 N is printed beside it.
* (iii) the amplitude ratio between neighbouring frequencies against the same reference,
  within :data:`TOL_REFERENCE`, and above 1.
* (iv) the log-log slope within :data:`TOL_SLOPE` of 1.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from coupling.studies.reproduce.scales import FREQUENCY_SERIES_CHARGE_C, PAPER_FORCE_10PCT_N

#: (i), cluster: relative spread of |X| within a group of equal q E0.  At q = 1e-15 and
#: 1e-18 C the Coulomb force between neighbours 0.85 mm apart is 1.2e-8 and 1.2e-14 of
#: the field force at q E0 = 1e-6 N; the five-particle runs of such a group differ by
#: 5e-8 (q E0 = 1e-6 N) and 3e-10 (1e-9 N) measured at ci scale, so 1e-4 leaves a factor
#: 2000 for that difference; at q = 1e-12 C (Coulomb 1.2 % of the field force) |X| moved
#: by 3e-3.
TOL_I_AMPLITUDE = 1e-4
#: (i), cluster: range of the relative change of the cluster's spread within a group.
#: Measured at ci scale (q E0 = 1e-6 N): -0.277 % at q = 1e-15 and at 1e-18 C, equal to
#: 7e-8; +12.0 % at q = 1e-12 C, whose Coulomb push (1.2e-8 N) moves the outer particles
#: apart by ~0.3 mm in five cycles.  1e-4 lies far from both.
TOL_I_SPREAD = 1e-4
#: (ii), (iii): the amplitude against Landau & Lifshitz for one free sphere in unbounded
#: fluid.  ``one``: a single particle at the centre of the closed box (walls 12 delta
#: away); at ci scale (a/dx = 2.5) |X| is 4.9-10.5 % below the reference, (ii) came out
#: +6.3 % and the (iii) ratios -5.9, +2.0 and +0.6 % (measured): 15 %.  ``cluster``: the
#: mean over five particles 1.7 d apart, whose neighbours and the nearer walls (0.35 mm)
#: change the response of each: |X| 9-10 % above the single-sphere reference at 50 Hz,
#: (ii) -8.7 %, the (iii) ratios -20.7, +19.5 and +17.3 % (measured, ci): 30 %.
TOL_REFERENCE: dict[str, float] = {"one": 0.15, "cluster": 0.30}
#: (iv): in the linear (unsteady Stokes) regime |X| is proportional to F; the lattice's
#: nonlinear terms change the response by O(Ma^2) < 1 % at Mach < 0.1, so a slope within
#: 0.05 of 1 is linear response, a larger deviation is not.
TOL_SLOPE = 0.05


def _ok(rec: Mapping[str, Any]) -> bool:
    """Whether a record counts for the findings: ``ok`` and without wall contact."""
    return rec["status"] == "ok" and not rec["measures"].get("wall_contact", False)


def state_label(rec: Mapping[str, Any]) -> str:
    """How a record is reported: its status, or ``wall-contact`` for an ``ok`` run that
    touched a wall (:func:`coupling.studies.reproduce.measures.oscillation_measures`)."""
    if rec["status"] == "ok":
        return "wall-contact" if rec["measures"].get("wall_contact") else "ok"
    return rec["status"]


def _n_particles(rec: Mapping[str, Any]) -> int:
    return len(rec["measures"].get("displacement_per_particle_m") or [0])


def _finding_i(at50: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    name = "(i) equal q*E0 gives the same response"
    groups: dict[float, list[Mapping[str, Any]]] = {}
    for r in at50:
        groups.setdefault(float(f"{r['params']['force_n']:.12e}"), []).append(r)
    groups = {f: v for f, v in groups.items() if len(v) >= 2}
    if not groups:
        return {"finding": name, "criterion": "needs two usable runs of equal q*E0",
                "value": "no such pair", "passed": None}
    parts, worst_x, worst_s = [], 0.0, 0.0
    spread_known = True
    for f, runs in groups.items():
        x = [r["measures"]["displacement_amplitude_m"] for r in runs]
        dx = (max(x) - min(x)) / max(x)
        worst_x = max(worst_x, dx)
        charges = ", ".join(f"{r['params']['charge_c']:.0e}" for r in runs)
        text = f"q*E0 = {f:.0e} N (q = {charges} C): |X| spread {dx:.2e}"
        changes = [r["measures"].get("spread_change_rel") for r in runs]
        if all(c is not None for c in changes):
            ds = max(changes) - min(changes)
            worst_s = max(worst_s, ds)
            text += f", cluster spread change {min(changes):+.2e}..{max(changes):+.2e}"
        else:
            spread_known = False
        parts.append(text)
    if all(_n_particles(r) == 1 for runs in groups.values() for r in runs):
        return {"finding": name, "criterion": (
            "not a check for one particle: the model sees q and E0 only through q E(t) "
            "(Eq. 22) and a lone particle has no Coulomb partner, so it holds by "
            "construction (it can fail only in a cluster)"),
            "value": "; ".join(parts), "passed": None}
    criterion = (f"within each equal-q*E0 group: relative spread of |X| <= "
                 f"{TOL_I_AMPLITUDE:g} and range of the cluster's spread change <= "
                 f"{TOL_I_SPREAD:g} (Coulomb, Eq. 23, scales as q^2)")
    passed = worst_x <= TOL_I_AMPLITUDE and (not spread_known or worst_s <= TOL_I_SPREAD)
    if not spread_known:
        criterion += "; the records hold no spread (cached before it was measured)"
    return {"finding": name, "criterion": criterion, "value": "; ".join(parts),
            "passed": bool(passed)}


def finding_checks(records: Sequence[Mapping[str, Any]], radius_m: float,
                   ) -> list[dict[str, Any]]:
    """The paper's findings (i)-(iv) (Sec. 3.1-3.2) checked on sweep records.

    Only ``ok`` points without wall contact count.  Each check is a dict with ``finding``,
    ``criterion``, ``value`` (text), ``passed`` (True/False, or None when the data do not
    allow the check -- too few usable points, or (i) for one particle -- which the report
    prints as n/a); (ii) adds ``force_n`` and ``reference_force_n``, (iv) ``slope``.
    """
    good = [r for r in records if _ok(r)]
    at50 = [r for r in good if r["params"]["frequency_hz"] == 50.0]
    cluster = any(_n_particles(r) > 1 for r in good)
    tol_ref = TOL_REFERENCE["cluster" if cluster else "one"]
    out: list[dict[str, Any]] = [_finding_i(at50)]

    # (ii) force to move the particle by 10 % of its radius, from a log-log fit of |X| over
    # q E0 at 50 Hz, against the same force for one free sphere (Landau & Lifshitz: linear,
    # so F_ref = 0.1 a F / X_analytic of any run)
    target = 0.1 * radius_m
    pairs = sorted((r["params"]["force_n"], r["measures"]["displacement_amplitude_m"])
                   for r in at50)
    forces = np.array([p[0] for p in pairs])
    disps = np.array([p[1] for p in pairs])
    # equal products q E0 can differ in the last bits (1e-15 x 1e9 vs 1e-18 x 1e12)
    distinct = len({f"{f:.9e}" for f in forces})
    if distinct >= 2:
        slope, icpt = np.polyfit(np.log10(forces), np.log10(disps), 1)
        f10 = 10.0 ** ((math.log10(target) - icpt) / slope)
        ref = at50[0]
        f_ref = target * ref["params"]["force_n"] / ref["measures"]["analytic_displacement_m"]
        err = f10 / f_ref - 1.0
        out.append({"finding": "(ii) force for |X| = 10 % of the radius",
                    "criterion": (f"within {100 * tol_ref:g} % of the Landau & Lifshitz "
                                  f"force for one free sphere of this particle and fluid"),
                    "value": (f"{f10:.3g} N against {f_ref:.3g} N ({100 * err:+.1f} %; "
                              f"log-log fit of |X|(q*E0) at 50 Hz, {forces.size} runs; "
                              f"target |X| = {target:.3g} m); the paper's particle needed "
                              f"{PAPER_FORCE_10PCT_N:g} N"),
                    "passed": bool(abs(err) <= tol_ref), "force_n": f10,
                    "reference_force_n": f_ref})
    else:
        out.append({"finding": "(ii) force for |X| = 10 % of the radius", "criterion":
                    "needs two usable forces at 50 Hz", "value": "too few runs",
                    "passed": None})

    # (iii) amplitude grows as frequency falls: at each E0 of the frequency series, the
    # ratio of |X| between neighbouring frequencies against that of the reference
    series: dict[float, list[tuple[float, float, float]]] = {}
    for r in good:
        if r["params"]["charge_c"] == FREQUENCY_SERIES_CHARGE_C:
            series.setdefault(r["params"]["field_n_c"], []).append(
                (r["params"]["frequency_hz"], r["measures"]["displacement_amplitude_m"],
                 r["measures"]["analytic_displacement_m"]))
    checks = {e0: sorted(v) for e0, v in series.items() if len(v) >= 2}
    if checks:
        texts, passed = [], True
        for e0, v in checks.items():
            for (f1, x1, a1), (f2, x2, a2) in itertools.pairwise(v):
                ratio, ref_ratio = x1 / x2, a1 / a2
                dev = ratio / ref_ratio - 1.0
                passed = passed and ratio > 1.0 and abs(dev) <= tol_ref
                texts.append(f"E0 = {e0:.0e}: |X({f1:g} Hz)|/|X({f2:g} Hz)| = {ratio:.3g} "
                             f"(reference {ref_ratio:.3g}, {100 * dev:+.1f} %)")
        out.append({"finding": "(iii) amplitude grows as frequency falls",
                    "criterion": (f"|X| ratio of neighbouring frequencies > 1 and within "
                                  f"{100 * tol_ref:g} % of the Landau & Lifshitz ratio"),
                    "value": "; ".join(texts), "passed": bool(passed)})
    else:
        out.append({"finding": "(iii) amplitude grows as frequency falls", "criterion":
                    "needs >= 2 usable frequencies at one E0", "value": "too few runs",
                    "passed": None})

    # (iv) log-log slope ~ 1 away from walls and the drag threshold
    if distinct >= 2:
        slope = float(np.polyfit(np.log10(forces), np.log10(disps), 1)[0])
        out.append({"finding": "(iv) log-log slope ~ 1", "criterion":
                    f"|slope of log|X| vs log(q*E0) at 50 Hz - 1| <= {TOL_SLOPE:g}",
                    "value": f"slope {slope:.4f} over F = {forces.min():.0e}..."
                             f"{forces.max():.0e} N ({forces.size} runs)",
                    "passed": bool(abs(slope - 1.0) <= TOL_SLOPE), "slope": slope})
    else:
        out.append({"finding": "(iv) log-log slope ~ 1", "criterion":
                    "needs two usable forces at 50 Hz", "value": "too few runs",
                    "passed": None})
    return out
