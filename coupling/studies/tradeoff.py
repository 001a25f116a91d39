"""``emlbdem study tradeoff``: error against cost, one knob at a time, for two reference problems.

Problems (each with a known answer)
-----------------------------------
``drag``
    Stokes drag on a simple cubic array of spheres against Zick & Homsy (1982), J. Fluid
    Mech. 115:13, Table 2 (:func:`coupling.checks.imb.drag_array_case`, which states how the
    force and the velocity are normalised).  Error: ``|K / K_ref - 1|`` of the steady drag
    factor.
``oscillating``
    A free sphere driven by ``F0 sin(omega t)`` in a periodic box against Landau &
    Lifshitz, *Fluid Mechanics*, Sec. 24, problem 5 (:mod:`coupling.checks.oscillating`).  Error:
    ``|X / X_ref - 1|`` of the steady displacement amplitude relative to the fluid's mean
    motion.

Knobs (varied one at a time from each problem's baseline)
--------------------------------------------------------
``resolution`` (a/dx), ``tau``, ``weighting`` (Eq. 15 ``epsilon`` vs Eq. 16
``noble_torczynski``), ``operator`` (NBB Eq. 17, SP Eq. 18, HBB Eq. 19), ``solid_fraction``
(sub-cell sampling with 1, 2, 4, 8 points per edge, or the ``distance`` estimate),
``precision`` (float32 populations against the float64 baseline), ``dem_substeps``,
``youngs_modulus`` and ``em_interval``.  A knob a problem cannot vary gets a row whose
``status`` says ``not supported`` or ``not applicable`` and why, never a made-up number.

Cost
----
``cost_s = steps * step_s``: the steps the case needed (to steady state, or the driving
cycles) times the median wall time of one coupled IMB step (footprint update + fused
kernel + force) of the same lattice and options, timed over several short blocks after a
warm-up (medians because the machine is shared and timings are noisy).  ``mlups`` is
``nodes / step_s / 1e6``.  The whole-run wall time is kept as ``wall_s``.

Output (in ``--out DIR``)
-------------------------
``tradeoff.csv`` (one row per problem and knob value), ``pareto_<problem>.png`` (error
against cost, the Pareto front, the targets), ``recommendations.md`` (per problem the
cheapest measured setting with error <= 2 %, 5 %, 10 %) and ``summary.json``; the same
summary is printed as JSON on stdout.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from lbm.arguments import choice, integer

#: Accuracy targets (relative error) of the recommendations.
TARGETS: tuple[float, ...] = (0.02, 0.05, 0.10)
#: The problems, in output order.
PROBLEMS: tuple[str, ...] = ("drag", "oscillating")
#: The knobs, in output order.
KNOBS: tuple[str, ...] = ("baseline", "resolution", "tau", "weighting", "operator",
                          "solid_fraction", "precision", "dem_substeps", "youngs_modulus",
                          "em_interval")
#: CSV columns.
COLUMNS: tuple[str, ...] = ("problem", "knob", "value", "status", "error", "signed_error",
                            "cost_s", "steps", "nodes", "step_s", "mlups", "wall_s",
                            "settings", "note")

_NO_DEM = ("not applicable: the reference problems have no contacts and the study runs "
           "them with the lattice kernels and an explicit rigid-body update (the side path "
           "of coupling.checks.oscillating; emlbdem validate oscillating runs the driver); "
           "the DEM substeps only subdivide a force held constant over the LBM step (exact "
           "impulse injection), and the contact modulus enters only through contacts")
_NO_EM = ("not applicable: the drag problem has no electromagnetic force")


@dataclass(frozen=True)
class Scale:
    """What one ``--scale`` runs.

    Attributes
    ----------
    drag_phi : solid fraction of the drag array (a Zick & Homsy table point).
    drag_baseline : keyword arguments of :func:`coupling.checks.imb.drag_array_case`.
    drag_radii, drag_taus, drag_subcells : the values of the knobs.
    osc_radius : baseline a/dx of the oscillating sphere; osc_acoustic_ratio fixes tau.
    osc_baseline : other :class:`coupling.checks.oscillating.OscillatingSphereCase` fields.
    osc_radii, osc_taus, osc_subcells, osc_force_intervals : knob values.
    repeats, block : timing blocks per configuration and steps per block.
    """

    drag_phi: float
    drag_baseline: dict[str, Any]
    drag_radii: tuple[float, ...]
    drag_taus: tuple[float, ...]
    drag_subcells: tuple[int, ...]
    osc_radius: float
    osc_acoustic_ratio: float
    osc_baseline: dict[str, Any]
    osc_radii: tuple[float, ...]
    osc_taus: tuple[float, ...]
    osc_subcells: tuple[int, ...]
    osc_force_intervals: tuple[int, ...]
    repeats: int = 5
    block: int = 10


#: The two scales.  ``ci`` fits in ~10 minutes on the shared 2-core machine.
SCALES: dict[str, Scale] = {
    "ci": Scale(
        drag_phi=0.216,
        drag_baseline={"a_over_dx": 3.0, "weighting": "noble_torczynski", "tau": 0.6,
                       "operator": "nbb", "subcells": 8, "tol": 1e-4},
        drag_radii=(2.0, 3.0, 4.0), drag_taus=(0.6, 0.8),
        drag_subcells=(1, 4, 8),
        osc_radius=2.0, osc_acoustic_ratio=0.1,
        osc_baseline={"box_over_radius": 6.0, "cycles": 5.0, "fit_cycles": 2.0},
        osc_radii=(2.0, 3.0), osc_taus=(0.6, 0.7),
        osc_subcells=(1, 4, 8), osc_force_intervals=(1, 4, 16), repeats=5, block=10),
    "paper": Scale(
        drag_phi=0.125,
        drag_baseline={"a_over_dx": 4.0, "weighting": "noble_torczynski", "tau": 0.6,
                           "operator": "nbb", "subcells": 8, "tol": 1e-5},
        drag_radii=(2.0, 3.0, 4.0, 6.0, 8.0), drag_taus=(0.55, 0.6, 0.8, 1.0),
        drag_subcells=(1, 2, 4, 8),
        osc_radius=4.0, osc_acoustic_ratio=0.1,
        osc_baseline={"box_over_radius": 8.0, "cycles": 8.0, "fit_cycles": 4.0},
        osc_radii=(2.0, 3.0, 4.0, 6.0, 8.0), osc_taus=(0.6, 0.7, 0.8),
        osc_subcells=(1, 2, 4, 8), osc_force_intervals=(1, 2, 4, 8, 16), repeats=7,
        block=20),
}


# ----------------------------------------------------------------------------- timing

def median_step_seconds(shape: tuple[int, int, int], radius: float, tau: float,
                        imb_options: dict[str, Any], *, repeats: int = 5,
                        block: int = 10, moving: bool = True,
                        precision: str = "float64") -> float:
    """Median wall time (s) of one IMB coupled step on a lattice with one sphere.

    One step is :meth:`lbm.imb.IMBCoupling.update_particles` (re-mapping a sphere that
    moves by 0.01 dx per step when ``moving``) plus :meth:`~lbm.imb.IMBCoupling.step`.
    One warm-up block (compilation, caches), then ``repeats`` blocks of ``block`` steps;
    returns the median of the per-step times of the blocks.

    Parameters
    ----------
    shape : (nz, ny, nx) nodes, periodic.
    radius : sphere radius (lattice units).
    tau : relaxation time.
    imb_options : ``weighting``, ``operator``, ``solid_fraction``, ``subcells``.
    repeats, block : timing blocks and steps per block (each >= 1).
    moving : re-map the sphere every step (the oscillating sphere) or keep it fixed
        (the drag array).
    precision : population dtype, ``"float64"`` or ``"float32"``.
    """
    from lbm.equilibrium import equilibrium
    from lbm.imb import IMBCoupling

    integer("repeats", repeats, ge=1)
    integer("block", block, ge=1)
    dtype = np.dtype(choice("precision", precision, ("float64", "float32")))
    cp = IMBCoupling(shape, tau, dtype=dtype, **imb_options)
    centre = np.array([[0.5 * n for n in shape[::-1]]], dtype=float)
    zeros = np.zeros((1, 3))
    cp.set_particles(centre, [radius])
    f = equilibrium(np.ones(shape), np.zeros((3, *shape))).astype(dtype)
    g = np.empty_like(f)
    times = []
    s = 0
    for rep in range(repeats + 1):
        t0 = time.perf_counter()
        for _ in range(block):
            if moving:
                s += 1
                centre[0, 0] = 0.5 * shape[2] + 0.01 * s
                cp.update_particles(centre, zeros, zeros)
            cp.step(f, g)
            f, g = g, f
        if rep:
            times.append((time.perf_counter() - t0) / block)
    return float(statistics.median(times))


# ----------------------------------------------------------------------------- rows

def _row(problem: str, knob: str, value: object, **kw: Any) -> dict[str, Any]:
    row: dict[str, Any] = dict.fromkeys(COLUMNS, "")
    row.update(problem=problem, knob=knob, value=str(value), status="ok")
    row.update(kw)
    return row


def drag_rows(scale: Scale, log: Callable[[str], None]) -> list[dict[str, Any]]:
    """Rows of the drag problem (Zick & Homsy) for ``scale``."""
    from coupling.checks.imb import drag_array_case

    base = dict(scale.drag_baseline)
    phi = scale.drag_phi
    variants: list[tuple[str, object, dict[str, Any]]] = [("baseline", "baseline", {})]
    variants += [("resolution", a, {"a_over_dx": a}) for a in scale.drag_radii
                 if a != base["a_over_dx"]]
    variants += [("tau", t, {"tau": t}) for t in scale.drag_taus if t != base["tau"]]
    variants += [("weighting", "epsilon", {"weighting": "epsilon", "tau": base["tau"]})]
    variants += [("operator", op, {"operator": op}) for op in ("sp", "hbb")]
    variants += [("solid_fraction", f"subcell{n}", {"subcells": n})
                 for n in scale.drag_subcells if n != base["subcells"]]
    variants += [("precision", "float32", {"precision": "float32"})]
    rows: list[dict[str, Any]] = []
    for knob, value, change in variants:
        kw = {**base, **change}
        log(f"drag {knob}={value}")
        res = drag_array_case(phi, **kw)
        n = int(res["L"])
        step_s = median_step_seconds(
            (n, n, n), float(res["a_over_dx"]), float(res["tau"]),
            {"weighting": kw["weighting"], "operator": kw["operator"],
             "subcells": kw["subcells"]}, repeats=scale.repeats, block=scale.block,
            moving=False, precision=res["precision"])
        status = "ok" if res["converged"] else "ok (not converged to tol)"
        rows.append(_row("drag", knob, value, status=status, error=abs(res["rel_error"]),
                         signed_error=res["rel_error"], cost_s=res["steps"] * step_s,
                         steps=res["steps"], nodes=n**3, step_s=step_s,
                         mlups=n**3 / step_s / 1e6, wall_s=res["seconds"],
                         settings=json.dumps({"phi": phi, **kw, "tau": res["tau"],
                                              "precision": res["precision"],
                                              "a_over_dx_actual": res["a_over_dx"]}),
                         note=f"K={res['K']:.4f} K_ref={res['K_ref']}"))
    rows.append(_row("drag", "solid_fraction", "distance",
                     status="not supported: coupling.checks.imb.drag_array_case has no "
                            "solid_fraction option (it always uses sub-cell sampling)"))
    rows.append(_row("drag", "dem_substeps", "-", status=_NO_DEM))
    rows.append(_row("drag", "youngs_modulus", "-", status=_NO_DEM))
    rows.append(_row("drag", "em_interval", "-", status=_NO_EM))
    return rows


def oscillating_rows(scale: Scale, log: Callable[[str], None]) -> list[dict[str, Any]]:
    """Rows of the oscillating-sphere problem (Landau & Lifshitz) for ``scale``."""
    from coupling.checks.oscillating import OscillatingSphereCase, run_oscillating_sphere

    base = OscillatingSphereCase.at_acoustic_ratio(scale.osc_radius, scale.osc_acoustic_ratio,
                                                   **scale.osc_baseline)
    variants: list[tuple[str, object, OscillatingSphereCase]] = [("baseline", "baseline",
                                                                  base)]
    variants += [("resolution", a, OscillatingSphereCase.at_acoustic_ratio(
        a, scale.osc_acoustic_ratio, **scale.osc_baseline))
        for a in scale.osc_radii if a != base.radius]
    variants += [("tau", t, replace(base, tau=t)) for t in scale.osc_taus]
    variants += [("weighting", "epsilon", replace(base, weighting="epsilon"))]
    variants += [("operator", op, replace(base, operator=op)) for op in ("sp", "hbb")]
    variants += [("solid_fraction", f"subcell{n}", replace(base, subcells=n))
                 for n in scale.osc_subcells if n != base.subcells]
    variants += [("solid_fraction", "distance", replace(base, solid_fraction="distance"))]
    variants += [("precision", "float32", replace(base, precision="float32"))]
    variants += [("em_interval", k, replace(base, force_interval=k))
                 for k in scale.osc_force_intervals if k != base.force_interval]
    rows: list[dict[str, Any]] = []
    for knob, value, case in variants:
        log(f"oscillating {knob}={value}")
        res = run_oscillating_sphere(case)
        n = case.box_nodes
        step_s = median_step_seconds(
            (n, n, n), case.radius, case.tau,
            {"weighting": case.weighting, "operator": case.operator,
             "solid_fraction": case.solid_fraction, "subcells": case.subcells},
            repeats=scale.repeats, block=scale.block, moving=True, precision=case.precision)
        settings = {k: v for k, v in res.case.items()}
        settings["acoustic_ratio"] = case.acoustic_ratio
        rows.append(_row("oscillating", knob, value, error=abs(res.rel_error),
                         signed_error=res.rel_error, cost_s=res.steps * step_s,
                         steps=res.steps, nodes=res.nodes, step_s=step_s,
                         mlups=res.nodes / step_s / 1e6, wall_s=res.wall_s,
                         settings=json.dumps(settings),
                         note=(f"X={res.amplitude:.5g} X_ref={res.amplitude_ref:.5g} "
                               f"lag={res.phase_lag:.4f} ref={res.phase_ref:.4f} "
                               f"tau={case.tau:.4f}")))
    rows.append(_row("oscillating", "dem_substeps", "-", status=_NO_DEM))
    rows.append(_row("oscillating", "youngs_modulus", "-", status=_NO_DEM))
    return rows


# ----------------------------------------------------------------------------- analysis

def _measured(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [r for r in rows if str(r["status"]).startswith("ok")
            and isinstance(r["error"], float) and math.isfinite(r["error"])]


def pareto_front(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Measured rows not dominated in (cost_s, error), sorted by cost."""
    pts = sorted(_measured(rows), key=lambda r: (r["cost_s"], r["error"]))
    front: list[dict[str, Any]] = []
    best = math.inf
    for r in pts:
        if r["error"] < best:
            front.append(r)
            best = r["error"]
    return front


def recommend(rows: list[dict[str, Any]],
              targets: tuple[float, ...] = TARGETS) -> dict[str, dict[str, Any] | None]:
    """Cheapest measured row with ``error <= target`` for each target (None if none)."""
    out: dict[str, dict[str, Any] | None] = {}
    for t in targets:
        ok = [r for r in _measured(rows) if r["error"] <= t]
        out[f"{100 * t:g}%"] = min(ok, key=lambda r: r["cost_s"]) if ok else None
    return out


def plot_pareto(rows: list[dict[str, Any]], problem: str, path: Path) -> None:
    """PNG of error against cost for one problem, by knob, with its Pareto front."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 5.0))
    pts = _measured(rows)
    for knob in KNOBS:
        sel = [r for r in pts if r["knob"] == knob]
        if sel:
            ax.scatter([r["cost_s"] for r in sel], [100 * max(r["error"], 1e-4) for r in sel],
                       label=knob, s=40 if knob != "baseline" else 90,
                       marker="o" if knob != "baseline" else "*")
            for r in sel:
                if knob != "baseline":
                    ax.annotate(str(r["value"]), (r["cost_s"], 100 * max(r["error"], 1e-4)),
                                fontsize=7, xytext=(3, 3), textcoords="offset points")
    front = pareto_front(rows)
    if front:
        ax.plot([r["cost_s"] for r in front], [100 * max(r["error"], 1e-4) for r in front],
                "k--", lw=1, label="Pareto front")
    for t in TARGETS:
        ax.axhline(100 * t, color="grey", lw=0.6, ls=":")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("cost: steps x median step time [s]")
    ax.set_ylabel("|relative error| [%]")
    ref = {"drag": "Stokes drag of a simple cubic array vs Zick & Homsy (1982)",
           "oscillating": "oscillating sphere amplitude vs Landau & Lifshitz"}[problem]
    ax.set_title(ref, fontsize=10)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _fmt_setting(row: dict[str, Any]) -> str:
    s = json.loads(row["settings"]) if row["settings"] else {}
    keys = ("a_over_dx", "radius", "tau", "weighting", "operator", "solid_fraction",
            "subcells", "force_interval", "box_over_radius", "precision")
    parts = []
    for k in keys:
        if k in s:
            v = s[k]
            parts.append(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}")
    return ", ".join(parts)


def write_recommendations(rows: list[dict[str, Any]], path: Path, scale: str) -> None:
    """``recommendations.md``: per problem and target the cheapest setting measured."""
    lines = [f"# Speed against accuracy: recommended settings (`--scale {scale}`)", "",
             ("Measured by `emlbdem study tradeoff` (one knob varied at a time from a baseline; "
             "cost = steps x median step time on the machine that ran it).  The "
             "recommendation for a target is the cheapest *measured* setting whose error is "
             "within it; combinations of knobs were not measured."), ""]
    for problem in PROBLEMS:
        prow = [r for r in rows if r["problem"] == problem]
        if not prow:
            continue
        title = {"drag": "Stokes drag on a simple cubic array (Zick & Homsy 1982)",
                 "oscillating": "Oscillating sphere (Landau & Lifshitz), periodic box"}[problem]
        lines += [f"## {title}", "", "| target | knob = value | error | cost [s] | setting |",
                  "|---|---|---|---|---|"]
        for target, r in recommend(prow).items():
            if r is None:
                lines.append(f"| <= {target} | none measured | | | |")
            else:
                lines.append(f"| <= {target} error at least cost | {r['knob']} = {r['value']} "
                             f"| {100 * r['error']:.2f} % | {r['cost_s']:.3g} | "
                             f"{_fmt_setting(r)} |")
        base = [r for r in prow if r["knob"] == "baseline"]
        if base:
            lines += ["", (f"Baseline: {_fmt_setting(base[0])}, error "
                      f"{100 * base[0]['error']:.2f} %.")]
        res = [r for r in _measured(prow) if r["knob"] == "resolution"] + base[:1]
        if res:
            key = "a_over_dx" if problem == "drag" else "radius"
            pts = sorted((json.loads(r["settings"])[key], r["signed_error"]) for r in res)
            lines += ["", "Resolution trend (signed error; a sign change means a small error "
                      "at one resolution can be a crossing, not convergence): "
                      + ", ".join(f"a/dx = {a:g}: {100 * e:+.2f} %" for a, e in pts) + "."]
        skipped = [r for r in prow if not str(r["status"]).startswith("ok")]
        if skipped:
            lines += ["", "Not measured:"]
            lines += [f"- {r['knob']} ({r['value']}): {r['status']}" for r in skipped]
        lines.append("")
    path.write_text("\n".join(lines))


def write_csv(rows: list[dict[str, Any]], path: Path) -> None:
    """The table, one row per problem and knob value (columns :data:`COLUMNS`)."""
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(COLUMNS))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


def run_study(scale: str, out_dir: str | Path, *, problems: tuple[str, ...] = PROBLEMS,
              log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run the study and write its files; returns the JSON summary.

    Parameters
    ----------
    scale : ``"ci"`` or ``"paper"`` (:data:`SCALES`).
    out_dir : output folder (created).
    problems : a subset of :data:`PROBLEMS`.
    log : progress messages (default: stderr).
    """
    choice("scale", scale, tuple(SCALES))
    bad = [p for p in problems if p not in PROBLEMS]
    if bad or not problems:
        raise ValueError(f"problems must be a non-empty subset of {list(PROBLEMS)}; "
                         f"got {list(problems)}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    say = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    sc = SCALES[scale]
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    if "drag" in problems:
        rows += drag_rows(sc, say)
    if "oscillating" in problems:
        rows += oscillating_rows(sc, say)
    files = {"csv": out / "tradeoff.csv", "recommendations": out / "recommendations.md",
             "summary": out / "summary.json"}
    write_csv(rows, files["csv"])
    for problem in problems:
        files[f"pareto_{problem}"] = out / f"pareto_{problem}.png"
        plot_pareto([r for r in rows if r["problem"] == problem], problem,
                    files[f"pareto_{problem}"])
    write_recommendations(rows, files["recommendations"], scale)
    summary: dict[str, Any] = {"scale": scale, "wall_s": time.perf_counter() - t0,
                               "problems": {}, "files": {k: str(v) for k, v in files.items()}}
    for problem in problems:
        prow = [r for r in rows if r["problem"] == problem]
        base = next((r for r in prow if r["knob"] == "baseline"), None)
        summary["problems"][problem] = {
            "rows": len(prow),
            "baseline_error": base["error"] if base else None,
            "recommendations": {
                t: (None if r is None else {"knob": r["knob"], "value": r["value"],
                                            "error": r["error"], "cost_s": r["cost_s"],
                                            "setting": _fmt_setting(r)})
                for t, r in recommend(prow).items()},
            "not_measured": {f"{r['knob']}={r['value']}": r["status"] for r in prow
                             if not str(r["status"]).startswith("ok")},
        }
    files["summary"].write_text(json.dumps(summary, indent=1) + "\n")
    return summary


# ----------------------------------------------------------------------------- CLI

def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``emlbdem study tradeoff``."""
    parser.add_argument("--scale", choices=list(SCALES), default="ci",
                        help="ci: ~10 min on 2 cores; paper: finer lattices and more values")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--problems", default=",".join(PROBLEMS),
                        help=f"comma-separated subset of {','.join(PROBLEMS)}")


def main(args: argparse.Namespace) -> int:
    """Run the study; print the JSON summary on stdout."""
    problems = tuple(p.strip() for p in str(args.problems).split(",") if p.strip())
    summary = run_study(args.scale, args.out, problems=problems)
    print(json.dumps(summary, indent=1))
    return 0
