"""Where the DEM time step goes wrong: head-on impacts against the Rayleigh time, for
``emlbdem study stability``.

A sphere (the stability study's: d = 0.6 mm, rho = 2650 kg/m^3, nu = 0.17, restitution
0.9) hits a plane wall, or a second sphere, head on at speed v, in LIGGGHTS with the
bundled box deck and DEM steps of a fraction of its Rayleigh time
(:func:`lbm.analytic.rayleigh_time_step`, the quantity of the scene's
``dem.rayleigh_fraction_limit``).  Each impact runs until the contact has ended; the
measured restitution ``e = v_out / v_in`` (normal relative speeds) is compared with the
material's.  Outcomes: ``ok`` (within :data:`RESTITUTION_RTOL` of it), ``inaccurate``
(off by more), ``wrong`` (energy gained, e > 1, or the contact did not end), ``lost``
(LIGGGHTS lost the sphere, non-finite state, or the child process died).

:func:`measured_limit` is the largest fraction whose every impact is ``ok``; the scene's
default ``rayleigh_fraction_limit`` is set from it (:mod:`coupling.scene.sections`).
"""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

__all__ = ["RESTITUTION_RTOL", "DemPoint", "measured_limit", "run_map", "summary",
           "write_csv"]

#: Relative restitution error up to which an impact is ``ok``: 1 % of e, 2 % of the
#: rebound's kinetic energy (the converged LIGGGHTS result is within 1.3e-4 of e, from
#: head-on bounces of e = 0.8 giving 0.8001).
RESTITUTION_RTOL = 0.01

DIAMETER_M = 6e-4
DENSITY_KG_M3 = 2650.0
POISSON = 0.17
RESTITUTION = 0.9

SCALES: dict[str, dict[str, list[float]]] = {
    "ci": {"fractions": [0.1, 0.2, 0.3, 0.35, 0.4, 0.45, 0.5, 0.75, 1.0, 1.5, 2.0],
           "speeds_m_s": [1e-3, 1e-2, 0.1, 1.0], "moduli_pa": [1e7, 7e10]},
    "paper": {"fractions": [0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.75, 1.0, 1.25, 1.5, 2.0, 3.0],
              "speeds_m_s": [1e-4, 1e-3, 1e-2, 0.1, 1.0, 3.0],
              "moduli_pa": [1e7, 1e9, 7e10]},
}


@dataclass
class DemPoint:
    """One impact and what happened to it."""

    contact: str
    youngs_modulus_pa: float
    speed_m_s: float
    fraction: float
    steps_per_contact: float = 0.0
    restitution: float | None = None
    error: float | None = None
    outcome: str = ""


def build_points(scale: dict[str, list[float]]) -> list[DemPoint]:
    """Every impact of a scale: wall and pair, each modulus, speed and step fraction."""
    return [DemPoint(c, e, v, f) for c in ("wall", "pair") for e in scale["moduli_pa"]
            for v in scale["speeds_m_s"] for f in scale["fractions"]]


def impact(point: DemPoint) -> DemPoint:
    """Run one impact in this process (LIGGGHTS in-process) and fill its outcome."""
    import numpy as np

    from coupling.liggghts import Liggghts
    from lbm.analytic import (
        effective_modulus,
        hertz_impact,
        rayleigh_time_step,
    )
    from liggghts_inputs import deck_path

    r = 0.5 * DIAMETER_M
    e_mod = point.youngs_modulus_pa
    v = point.speed_m_s
    mass = DENSITY_KG_M3 * 4.0 / 3.0 * math.pi * r ** 3
    dt = point.fraction * rayleigh_time_step(r, DENSITY_KG_M3, e_mod, POISSON)
    wall = point.contact == "wall"
    hz = hertz_impact(v, mass if wall else 0.5 * mass, r if wall else 0.5 * r,
                      effective_modulus(e_mod, POISSON, e_mod, POISSON))
    point.steps_per_contact = hz.contact_time_s / dt
    box = 20.0 * r
    mid = 0.5 * box
    if wall:  # the first contact falls within the first step
        pos = np.array([[mid, mid, r + 0.5 * v * dt]])
        vel = np.array([[0.0, 0.0, -v]])
    else:
        gap = 0.25 * v * dt
        pos = np.array([[mid - r - gap, mid, mid], [mid + r + gap, mid, mid]])
        vel = np.array([[0.5 * v, 0.0, 0.0], [-0.5 * v, 0.0, 0.0]])
    with Liggghts() as dem:
        dem.file(deck_path("box.in"), {
            "box_size_m": box, "youngs_modulus_pa": e_mod, "poisson_ratio": POISSON,
            "restitution": RESTITUTION, "friction": 0.5, "timestep_s": dt,
            "skin_m": 0.25 * DIAMETER_M, "inner_margin_m": 0.25 * box})
        dem.add_spheres(pos, np.full(len(pos), DIAMETER_M), np.full(len(pos), DENSITY_KG_M3))
        dem.velocities[dem.index_of_id(np.arange(1, len(pos) + 1))] = vel
        chunk = max(1, math.ceil(hz.contact_time_s / dt))
        done = 0
        separated = False
        while done * dt < 20.0 * hz.contact_time_s + 5.0 * dt:
            dem.run(chunk, walls="off")
            done += chunk
            if dem.natoms != len(pos):
                point.outcome = "lost"
                return point
            x, u = dem.positions_by_id(), dem.velocities_by_id()
            if not (np.isfinite(x).all() and np.isfinite(u).all()):
                point.outcome = "lost"
                return point
            if wall:
                separated = x[0, 2] > r and u[0, 2] > 0.0
                rebound = u[0, 2] / v
            else:
                separated = x[1, 0] - x[0, 0] > DIAMETER_M and u[1, 0] - u[0, 0] > 0.0
                rebound = (u[1, 0] - u[0, 0]) / v
            if separated:
                break
    point.restitution = float(rebound)
    point.error = float(rebound / RESTITUTION - 1.0)
    if not separated or rebound > 1.0:
        point.outcome = "wrong"
    elif abs(point.error) <= RESTITUTION_RTOL:
        point.outcome = "ok"
    else:
        point.outcome = "inaccurate"
    return point


def _child(spec_path: str) -> None:
    """Run every impact of a spec (in a child process); write the results as JSON."""
    spec = json.loads(Path(spec_path).read_text())
    points = [impact(DemPoint(**p)) for p in spec["points"]]
    Path(spec["result"]).write_text(json.dumps([asdict(p) for p in points]))


def run_map(out: Path, scale_name: str, timeout_s: float = 900.0) -> list[DemPoint]:
    """Run the impacts of a scale in a child process (a LIGGGHTS error ends that process,
    not the study; then every impact of the child is ``lost``)."""
    from lbm.threadlayer import child_environment

    points = build_points(SCALES[scale_name])
    work = out / "runs" / "dem_step"
    work.mkdir(parents=True, exist_ok=True)
    spec = {"points": [asdict(p) for p in points], "result": str(work / "result.json")}
    (work / "spec.json").write_text(json.dumps(spec))
    code = (f"from coupling.studies.dem_step import _child; "
            f"_child({str(work / 'spec.json')!r})")
    try:
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              timeout=timeout_s, check=False, env=child_environment(1))
    except subprocess.TimeoutExpired:
        proc = None
    result = work / "result.json"
    if proc is None or proc.returncode != 0 or not result.is_file():
        for p in points:
            p.outcome = "lost"
        return points
    return [DemPoint(**row) for row in json.loads(result.read_text())]


def measured_limit(points: list[DemPoint]) -> float | None:
    """The largest step fraction up to which every impact (each contact, modulus, speed
    and every smaller fraction) is ``ok``; None when the smallest fraction is not."""
    fractions = sorted({p.fraction for p in points})
    best = None
    for f in fractions:
        if all(p.outcome == "ok" for p in points if p.fraction <= f):
            best = f
        else:
            break
    return best


def summary(points: list[DemPoint]) -> dict[str, Any]:
    """The measured limit, the worst restitution error up to it and at the next fraction,
    and the first fraction with an energy gain (``wrong``)."""
    limit = measured_limit(points)
    fractions = sorted({p.fraction for p in points})

    def worst(f: float | None) -> float | None:
        errs = [abs(p.error) for p in points if p.fraction == f and p.error is not None]
        return max(errs) if errs else None

    above = next((f for f in fractions if limit is not None and f > limit), None)
    wrong = next((f for f in fractions if any(p.fraction == f and p.outcome == "wrong"
                                              for p in points)), None)
    return {"impacts": len(points), "restitution_rtol": RESTITUTION_RTOL,
            "measured_limit": limit, "worst_error_at_limit": worst(limit),
            "next_fraction": above, "worst_error_at_next": worst(above),
            "first_energy_gain": wrong}


def write_csv(points: list[DemPoint], path: Path) -> None:
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(asdict(points[0])))
        w.writeheader()
        for p in points:
            w.writerow(asdict(p))


def markdown(points: list[DemPoint]) -> list[str]:
    """The DEM-step section of ``stability.md``."""
    limit = measured_limit(points)
    lines = ["## DEM time step against the Rayleigh time", "",
             (f"Head-on impacts (wall and pair, d = {DIAMETER_M * 1e3:g} mm, e = "
              f"{RESTITUTION:g}) at DEM steps of a fraction of the Rayleigh time; ok: "
              f"restitution within {RESTITUTION_RTOL:.0%} of e.  Every impact is ok up to "
              f"a fraction of {limit if limit is not None else 'none'}."), "",
             "| fraction | ok | inaccurate | wrong | lost | worst error | its steps per contact |",
             "|---|---|---|---|---|---|---|"]
    for f in sorted({p.fraction for p in points}):
        pts = [p for p in points if p.fraction == f]
        count = {k: sum(p.outcome == k for p in pts) for k in ("ok", "inaccurate", "wrong",
                                                                "lost")}
        errs = [p for p in pts if p.error is not None]
        worst: Any = max(errs, key=lambda p: abs(p.error)) if errs else None
        w = "" if worst is None else f"{worst.error:+.3g}"
        spc = "" if worst is None else f"{worst.steps_per_contact:.3g}"
        lines.append(f"| {f:g} | {count['ok']} | {count['inaccurate']} | {count['wrong']} | "
                     f"{count['lost']} | {w} | {spc} |")
    lines.append("")
    return lines
