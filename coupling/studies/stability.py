"""``emlbdem study stability --out DIR [--scale ci|paper]``: where the coupled model stays stable.

Two maps of a single charged sphere (d = 0.6 mm, quartz-like, contact modulus 1e7 Pa) in
a closed 2.4 mm box of water, driven by E(t) = E0 sin(2 pi f t) along x:

* ``qE0_f``: force amplitude q E0 [N] against frequency f [Hz] on a fixed lattice
  (dx = 150 um, a/dx = 2, tau = 0.62, dt = 0.9 ms, 16^3 nodes);
* ``tau_a_dx``: relaxation time tau against resolution a/dx at q E0 = 5e-7 N, f = 50 Hz
  (dx = a / (a/dx), dt from Eq. 8 at the water viscosity).

For each point the **pre-flight** (the scene validation of :mod:`coupling.scene`: tau,
the lattice Mach number of the start-up speed estimate, the DEM step against the
Rayleigh time -- the DEM substeps are always chosen to pass it) gives a prediction, and
the point is then **run anyway**.  The only bypass, used by this study alone, is a
scene with ``lattice.mach_limit = 1.0`` (the largest the scene accepts) instead of the
default 0.1: the pre-flight Mach refusal is lifted and the run-time guard stops only at
lattice Mach 1, NaN, negative density or a particle leaving the box.  A point whose
estimate exceeds Mach 1 cannot be run even so (``not_runnable``).  Each run is a child
process (a fatal LIGGGHTS error ends its process, not the study) with a time limit.
Each run lasts one field cycle (clipped to the scale's step range) and records the
particle and the fluid every step, so the start-up peak is measured: the largest
particle and fluid lattice Mach numbers over the run against the steady and the start-up
estimates (:func:`startup_peaks`; the factors of the pre-flight's
:func:`coupling.scene.startup_mach_factor` come from it).

Outcomes: ``stable`` (completed, finite, largest particle and fluid lattice Mach
observed <= 0.1), ``exceeded`` (completed, but the observed Mach went above 0.1: the
default guard would have stopped it), ``blew_up`` (stopped by the guard: NaN, density,
Mach >= 1, left the box), ``crashed`` (the child died or raised something else),
``timeout``.  Disagreements: pre-flight refused but the run was ``stable``
(conservative), or accepted but the run was not ``stable`` (missed).

A third map, :mod:`coupling.studies.dem_step`, measures where the DEM step goes wrong
against the Rayleigh time (head-on impacts; the scene's default
``dem.rayleigh_fraction_limit`` comes from it).

Writes ``stability.csv``, ``stability_dem.csv``, ``stability_qE0_f.png``,
``stability_tau_a_dx.png``, ``stability.md`` and ``stability_summary.json`` (the
measured start-up peaks and DEM-step limit, the source of
``tests/regression/stability_ci.json``) into ``--out``.  ``--scale ci`` (5 x 5
and 6 x 4 points of at most 160 steps, 176 impacts) took 10 minutes on the shared 2-core
machine under load (2026-12-20).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import csv
import json
import math
import re
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from coupling.studies import dem_step
from lbm.arguments import integer

#: Default lattice Mach limit (scene default) and the study's bypass value.
MACH_LIMIT = 0.1
BYPASS_MACH_LIMIT = 1.0

BOX_M = 2.4e-3
DIAMETER_M = 6e-4
RHO_F, MU = 1000.0, 1e-3
YOUNG_PA = 1e7
#: DEM step fraction of the Rayleigh time used to choose the substeps (under the scene's
#: default limit, coupling.scene.RAYLEIGH_FRACTION_LIMIT).
RAYLEIGH_FRACTION = 0.15
E0_N_C = 1e9

SCALES: dict[str, dict[str, Any]] = {
    "ci": {"forces_n": [1e-7, 3e-7, 1e-6, 3e-6, 1e-5],
           "freqs_hz": [10.0, 25.0, 50.0, 100.0, 200.0],
           "taus": [0.505, 0.55, 0.62, 0.8, 1.2, 2.0],
           "a_dx": [1.0, 1.5, 2.0, 3.0],
           "max_steps": 160, "min_steps": 20, "timeout_s": 300,
           "warmup_timeout_s": 900},
    "paper": {"forces_n": [3e-8, 1e-7, 3e-7, 1e-6, 3e-6, 1e-5, 3e-5, 1e-4],
              "freqs_hz": [5.0, 10.0, 25.0, 50.0, 100.0, 200.0, 500.0],
              "taus": [0.502, 0.51, 0.55, 0.62, 0.8, 1.0, 1.5, 2.0, 3.0],
              "a_dx": [1.0, 1.5, 2.0, 3.0, 4.0],
              "max_steps": 400, "min_steps": 40, "timeout_s": 1800,
              "warmup_timeout_s": 1800},
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--scale", default="ci", help="ci (default, ~10 min) or paper")
    parser.add_argument("--workers", type=int, default=1,
                        help="points run in parallel (child processes, default 1)")


@dataclass
class Point:
    """One point of a map and what happened to it."""

    map: str
    x_name: str
    x: float
    y_name: str
    y: float
    mach_estimate: float | None = None
    preflight: str = ""
    preflight_reason: str = ""
    outcome: str = ""
    max_particle_mach: float | None = None
    max_fluid_mach: float | None = None
    mach_steady: float | None = None
    mach_startup: float | None = None
    cycles_run: float | None = None
    radius_dx: float | None = None
    steps_run: int = 0
    steps_planned: int = 0
    steps_per_cycle: float | None = None
    wall_s: float = 0.0
    detail: str = ""

    @property
    def disagreement(self) -> str:
        if self.preflight == "refused" and self.outcome == "stable":
            return "conservative"
        if self.preflight == "accepted" and self.outcome not in ("stable", ""):
            return "missed"
        return ""


def point_scene(force_n: float, freq_hz: float, tau: float, a_dx: float,
                mach_limit: float, max_steps: int, min_steps: int) -> dict[str, Any]:
    """Scene dict of one point (one cycle of the field, clipped to [min, max] steps)."""
    dx = 0.5 * DIAMETER_M / a_dx
    nu = MU / RHO_F
    dt = (tau - 0.5) * dx ** 2 / (3.0 * nu)
    shear = YOUNG_PA / (2.0 * (1.0 + 0.17))
    t_r = math.pi * 0.5 * DIAMETER_M * math.sqrt(2650.0 / shear) / (0.1631 * 0.17 + 0.8766)
    substeps = max(1, math.ceil(dt / (RAYLEIGH_FRACTION * t_r)))
    steps = min(max_steps, max(min_steps, math.ceil(1.0 / (freq_hz * dt))))
    return {
        "description": f"stability point qE0={force_n:g} N f={freq_hz:g} Hz tau={tau:g} "
                       f"a/dx={a_dx:g}",
        "domain": {"kind": "box", "size_m": [BOX_M] * 3, "wall_material": "q"},
        "fluid": {"density_kg_m3": RHO_F, "viscosity_pa_s": MU},
        "lattice": {"dx_m": dx, "tau": tau, "mach_limit": mach_limit},
        "particles": [{"position_m": [0.5 * BOX_M] * 3, "diameter_m": DIAMETER_M,
                       "density_kg_m3": 2650.0, "charge_c": force_n / E0_N_C,
                       "material": "q"}],
        "materials": {"q": {"youngs_modulus_pa": YOUNG_PA, "poisson_ratio": 0.17,
                            "restitution": 0.9, "friction": 0.5}},
        "dem": {"substeps": substeps},
        "fields": {"electric": {"amplitude_n_c": [E0_N_C, 0.0, 0.0], "frequency_hz": freq_hz}},
        "run": {"seconds": steps * dt},
        # every step: the peak particle and fluid speeds of the start-up are measured
        "output": {"particles_interval": 1, "fields_interval": 1},
    }


def build_points(scale: dict[str, Any]) -> list[tuple[Point, dict[str, Any]]]:
    """Every point with its (unbypassed) scene parameters."""
    pts = []
    common = {"max_steps": scale["max_steps"], "min_steps": scale["min_steps"]}
    for f0 in scale["forces_n"]:
        for fr in scale["freqs_hz"]:
            pts.append((Point("qE0_f", "qE0_N", f0, "f_hz", fr),
                        dict(force_n=f0, freq_hz=fr, tau=0.62, a_dx=2.0, **common)))
    for tau in scale["taus"]:
        for a in scale["a_dx"]:
            pts.append((Point("tau_a_dx", "tau", tau, "a_dx", a),
                        dict(force_n=5e-7, freq_hz=50.0, tau=tau, a_dx=a, **common)))
    return pts


def preflight(point: Point, params: dict[str, Any]) -> dict[str, Any] | None:
    """Fill the prediction; return the bypassed scene dict to run, or None."""
    from coupling.scene import SceneError, scene_from_dict

    d = point_scene(mach_limit=MACH_LIMIT, **params)
    try:
        s = scene_from_dict(d)
        point.preflight = "accepted"
        point.mach_estimate = s.derived.startup_mach_estimate
        point.steps_planned = s.derived.n_steps
    except SceneError as exc:
        point.preflight = "refused"
        point.preflight_reason = "; ".join(f"{k}: {m}" for k, m in exc.problems)
    bypass = point_scene(mach_limit=BYPASS_MACH_LIMIT, **params)
    try:
        s = scene_from_dict(bypass)
    except SceneError as exc:
        point.outcome = "not_runnable"
        point.detail = "; ".join(f"{k}: {m}" for k, m in exc.problems)
        return None
    point.mach_estimate = s.derived.startup_mach_estimate
    point.steps_planned = s.derived.n_steps
    point.steps_per_cycle = 1.0 / (s.derived.lbm_dt_s * params["freq_hz"])
    point.mach_steady, point.mach_startup = _estimate_machs(s)
    point.radius_dx = params["a_dx"]
    return bypass


def _estimate_machs(scene: Any) -> tuple[float, float]:
    """Lattice Mach numbers of the steady amplitude and of the start-up peak estimate
    (:func:`coupling.scene.particle_speed_estimate`,
    :func:`coupling.scene.startup_speed_estimate`) of a point's sphere, without the
    pre-flight's margin."""
    from coupling.scene import lattice_mach, particle_speed_estimate, startup_speed_estimate

    bodies = [(pt.diameter_m, pt.density_kg_m3, pt.charge_c, 0.0) for pt in scene.particles]
    dt, dx = scene.derived.lbm_dt_s, scene.lattice.dx_m
    return (lattice_mach(particle_speed_estimate(scene, bodies), dt, dx),
            lattice_mach(startup_speed_estimate(scene, bodies), dt, dx))


def _child(spec_path: str) -> None:
    """Run one bypassed scene (in a child process); write the result JSON."""
    import numpy as np

    from coupling.driver import CoupledSimulation, SimulationError
    from coupling.output import open_results
    from coupling.scene import lattice_mach, scene_from_dict

    spec = json.loads(Path(spec_path).read_text())
    out = Path(spec["out"])
    scene = scene_from_dict(spec["scene"])
    res: dict[str, Any] = {"outcome": "", "steps_run": 0, "detail": ""}
    t0 = time.perf_counter()
    sim = CoupledSimulation(scene, out, progress=False, health_interval=1)
    try:
        summary = sim.run()
        res.update(outcome="completed", steps_run=summary.steps)
    except SimulationError as exc:
        res.update(outcome="blew_up", steps_run=exc.step, detail=str(exc).split(": ", 1)[-1])
    finally:
        sim.close()
    res["wall_s"] = time.perf_counter() - t0
    with open_results(out / "results.h5") as h5:
        vel = h5["particles/velocity_m_s"][...]
        # the fluid's largest speed of each recorded step, one record at a time
        u_max = [float(np.sqrt((u.astype(float) ** 2).sum(axis=0)).max())
                 for u in h5["fields/u"]] if "fields/u" in h5 else []
    finite = bool(np.isfinite(vel).all()) and all(map(math.isfinite, u_max))
    speed = float(np.sqrt((vel ** 2).sum(axis=-1)).max()) if vel.size and finite else math.nan
    d = scene.derived
    res["max_particle_mach"] = lattice_mach(speed, d.lbm_dt_s, scene.lattice.dx_m)
    res["max_fluid_mach"] = (lattice_mach(max(u_max), d.lbm_dt_s, scene.lattice.dx_m)
                             if u_max and finite else math.nan)
    # the step that tripped the guard is not recorded; take its Mach from the message
    tripped = re.search(r"lattice Mach ([0-9.eE+-]+) >", res["detail"])
    if tripped:
        res["max_particle_mach"] = max(float(tripped.group(1)),
                                       res["max_particle_mach"]
                                       if math.isfinite(res["max_particle_mach"]) else 0.0)
    res["cycles_run"] = res["steps_run"] * d.lbm_dt_s * scene.electric.frequency_hz
    if res["outcome"] == "completed":
        peak = max(res["max_particle_mach"], res["max_fluid_mach"])
        res["outcome"] = "stable" if finite and peak <= MACH_LIMIT else "exceeded"
    Path(spec["result"]).write_text(json.dumps(res))


def run_point(point: Point, scene: dict[str, Any], work: Path, timeout_s: float,
              concurrent_runs: int = 1) -> Point:
    """Run one point in a child process and fill its outcome; ``concurrent_runs`` children
    run at once and share the cores (:func:`lbm.threadlayer.child_environment`)."""
    from lbm.threadlayer import child_environment

    work.mkdir(parents=True, exist_ok=True)
    spec = {"scene": scene, "out": str(work), "result": str(work / "result.json")}
    spec_path = work / "spec.json"
    spec_path.write_text(json.dumps(spec))
    code = f"from coupling.studies.stability import _child; _child({str(spec_path)!r})"
    t0 = time.perf_counter()
    try:
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              timeout=timeout_s, check=False,
                              env=child_environment(concurrent_runs))
    except subprocess.TimeoutExpired:
        point.outcome, point.detail = "timeout", f"no result within {timeout_s:g} s"
        point.wall_s = time.perf_counter() - t0
        return point
    point.wall_s = time.perf_counter() - t0
    result = work / "result.json"
    if proc.returncode == 0 and result.is_file():
        res = json.loads(result.read_text())
        point.outcome = res["outcome"]
        point.steps_run = res["steps_run"]
        point.max_particle_mach = res["max_particle_mach"]
        point.max_fluid_mach = res["max_fluid_mach"]
        point.cycles_run = res["cycles_run"]
        point.detail = res["detail"]
        return point
    tail = (proc.stderr or "").strip().splitlines()[-1:] or [""]
    log = work / "liggghts.log"
    errors = [ln for ln in log.read_text(errors="replace").splitlines()
              if ln.startswith("ERROR")] if log.is_file() else []
    point.outcome = "crashed"
    point.detail = f"exit {proc.returncode}: " + (errors[-1] if errors else tail[0])
    return point


def write_csv(points: list[Point], path: Path) -> None:
    names = [*asdict(points[0]).keys(), "disagreement"]
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=names)
        w.writeheader()
        for p in points:
            w.writerow({**asdict(p), "disagreement": p.disagreement})


OUTCOME_COLOURS = {"stable": "#4daf4a", "exceeded": "#ffbf00", "blew_up": "#e41a1c",
                   "crashed": "#7f0000", "timeout": "#984ea3", "not_runnable": "#999999"}


def plot_map(points: list[Point], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    xs = sorted({p.x for p in points})
    ys = sorted({p.y for p in points})
    fig, ax = plt.subplots(figsize=(1.1 * len(xs) + 3.5, 0.8 * len(ys) + 2.0))
    for p in points:
        i, j = xs.index(p.x), ys.index(p.y)
        ax.add_patch(plt.Rectangle((i - 0.5, j - 0.5), 1, 1,
                                   color=OUTCOME_COLOURS.get(p.outcome, "white")))
        if p.preflight == "refused":
            ax.add_patch(plt.Rectangle((i - 0.5, j - 0.5), 1, 1, fill=False, hatch="//",
                                       edgecolor="black", linewidth=0))
        label = "" if p.max_particle_mach is None or math.isnan(p.max_particle_mach) \
            else f"{p.max_particle_mach:.2g}"
        if p.disagreement:
            label += "\n" + p.disagreement
        if p.steps_per_cycle is not None and p.steps_per_cycle < 2.0:
            label += "\nundersampled"
        ax.text(i, j, label, ha="center", va="center", fontsize=7)
    ax.set_xlim(-0.5, len(xs) - 0.5)
    ax.set_ylim(-0.5, len(ys) - 0.5)
    ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs])
    ax.set_yticks(range(len(ys)), [f"{y:g}" for y in ys])
    ax.set_xlabel(points[0].x_name)
    ax.set_ylabel(points[0].y_name)
    ax.set_title(title + "\n(cell text: largest particle lattice Mach; hatched: pre-flight "
                 "refuses)", fontsize=9)
    handles = [Patch(color=c, label=k) for k, c in OUTCOME_COLOURS.items()]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


#: Shortest run, in field cycles, whose peak counts in :func:`startup_peaks`: the first
#: maximum of the speed of a sphere started from rest comes within half a cycle, at
#: ``(phi + 90 deg) / 360 deg`` (:func:`lbm.analytic.peak_speed_estimate`).
STARTUP_MIN_CYCLES = 0.6


def startup_peaks(points: list[Point]) -> dict[str, Any]:
    """The observed start-up peak against the pre-flight's estimates, over the completed
    runs that lasted :data:`STARTUP_MIN_CYCLES` or more.

    The peak is the larger of the particle and the fluid lattice Mach number over the
    run; ``over_steady`` divides it by the Mach number of the steady amplitude,
    ``over_startup`` by that of the start-up estimate
    (:func:`coupling.scene.startup_speed_estimate`).  Returns ``{"n": count,
    "over_steady": stats, "over_startup": stats, "resolved": group, "coarse": group}``
    with ``stats = {"min", "median", "max", "worst"}`` (``worst``: the point of the
    largest ratio, as ``map x y``) and each group ``{"n", "over_steady",
    "over_startup"}`` over the runs of at least
    :data:`coupling.scene.RESOLVED_STEPS_PER_CYCLE` steps per field period and
    :data:`coupling.scene.RESOLVED_A_DX` spacings per radius, or the others: the two
    factors of :func:`coupling.scene.startup_mach_factor` come from their maxima.
    """
    from coupling.scene import RESOLVED_A_DX, RESOLVED_STEPS_PER_CYCLE

    rows = []
    for p in points:
        if (p.outcome in ("stable", "exceeded") and p.cycles_run is not None
                and p.cycles_run >= STARTUP_MIN_CYCLES and p.mach_steady and p.mach_startup
                and p.max_particle_mach is not None and p.max_fluid_mach is not None):
            peak = max(p.max_particle_mach, p.max_fluid_mach)
            resolved = ((p.steps_per_cycle or 0.0) >= RESOLVED_STEPS_PER_CYCLE
                        and (p.radius_dx or 0.0) >= RESOLVED_A_DX)
            rows.append((p, peak / p.mach_steady, peak / p.mach_startup, resolved))

    def stats(group: list[tuple[Any, ...]]) -> dict[str, Any]:
        out: dict[str, Any] = {"n": len(group)}
        for k, name in ((1, "over_steady"), (2, "over_startup")):
            if not group:
                out[name] = {}
                continue
            values = sorted(r[k] for r in group)
            worst = max(group, key=lambda r: r[k])[0]
            out[name] = {"min": values[0], "median": values[len(values) // 2],
                         "max": values[-1], "worst": f"{worst.map} {worst.x:g} {worst.y:g}"}
        return out

    result = stats(rows)
    result["resolved"] = stats([r for r in rows if r[3]])
    result["coarse"] = stats([r for r in rows if not r[3]])
    return result


def write_markdown(points: list[Point], path: Path, scale: str, wall_s: float,
                   dem_points: list[dem_step.DemPoint] | None = None) -> None:
    lines = [f"# Stability map (scale {scale}, {wall_s:.0f} s)", "",
             ("Pre-flight: the scene validation at the default lattice.mach_limit = "
              f"{MACH_LIMIT}. Runs: the same scene with lattice.mach_limit = "
              f"{BYPASS_MACH_LIMIT} (study-only bypass), guard every step."), ""]
    for name in ("qE0_f", "tau_a_dx"):
        pts = [p for p in points if p.map == name]
        counts: dict[str, int] = {}
        for p in pts:
            counts[p.outcome] = counts.get(p.outcome, 0) + 1
        refused = sum(p.preflight == "refused" for p in pts)
        lines += [f"## {name} ({len(pts)} points)", "",
                  f"pre-flight refused {refused}; outcomes: "
                  + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())), ""]
        dis = [p for p in pts if p.disagreement]
        if dis:
            lines += ["| disagreement | " + pts[0].x_name + " | " + pts[0].y_name
                      + " | Mach estimate | observed Mach | outcome | detail |",
                      "|---|---|---|---|---|---|---|"]
            for p in dis:
                est = "" if p.mach_estimate is None else f"{p.mach_estimate:.3g}"
                obs = "" if p.max_particle_mach is None else f"{p.max_particle_mach:.3g}"
                lines.append(f"| {p.disagreement} | {p.x:g} | {p.y:g} | {est} | {obs} | "
                             f"{p.outcome} | {p.detail[:120]} |")
        else:
            lines.append("No disagreements.")
        under = [p for p in pts if p.steps_per_cycle is not None and p.steps_per_cycle < 2.0]
        if under:
            lines += ["", "Field under-sampled (dt >= half a period, fewer than 2 steps per "
                      "cycle; the force is sampled near its zeros, so a 'stable' run there "
                      "says nothing -- the pre-flight does not check dt against 1/f): "
                      + ", ".join(f"({p.x:g}, {p.y:g}): {p.steps_per_cycle:.2g}"
                                  for p in under)]
        lines.append("")
    lines += [("conservative: refused, yet the run stayed below the limit; missed: accepted, "
               "yet the run exceeded the limit or blew up."), ""]
    peaks = startup_peaks(points)
    lines += ["## Start-up peak against the pre-flight estimate", "",
              (f"Completed runs of at least {STARTUP_MIN_CYCLES} field cycles: {peaks['n']}. "
               "Peak: the larger of the particle and the fluid lattice Mach number over the "
               "run, divided by the Mach number of the steady amplitude (over_steady) and of "
               "the start-up estimate (over_startup, lbm.analytic.peak_speed_estimate)."), "",
              "| runs | n | ratio | min | median | max | worst point |",
              "|---|---|---|---|---|---|---|"]
    for group, st_group in (("all", peaks), ("resolved", peaks["resolved"]),
                            ("coarse", peaks["coarse"])):
        for name in ("over_steady", "over_startup"):
            st = st_group[name]
            if st:
                lines.append(f"| {group} | {st_group['n']} | {name} | {st['min']:.3g} | "
                             f"{st['median']:.3g} | {st['max']:.4g} | {st['worst']} |")
    lines += ["", "| map | x | y | steady | start-up | particle peak | fluid peak | cycles |",
              "|---|---|---|---|---|---|---|---|"]
    for p in points:
        if p.cycles_run is not None and p.max_fluid_mach is not None and p.mach_steady:
            lines.append(f"| {p.map} | {p.x:g} | {p.y:g} | {p.mach_steady:.3g} | "
                         f"{p.mach_startup:.3g} | {p.max_particle_mach:.3g} | "
                         f"{p.max_fluid_mach:.3g} | {p.cycles_run:.2f} |")
    lines.append("")
    if dem_points:
        lines += dem_step.markdown(dem_points)
    path.write_text("\n".join(lines))


def run_study(out: Path, scale_name: str, workers: int = 1) -> list[Point]:
    """Run both maps; write CSV, PNGs and markdown into ``out``; return the points."""
    scale = SCALES[scale_name]
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    todo = []
    points = []
    for k, (point, params) in enumerate(build_points(scale)):
        scene = preflight(point, params)
        points.append(point)
        if scene is not None:
            todo.append((point, scene, out / "runs" / f"{point.map}_{k:03d}"))
    if todo:
        # the first run alone fills numba's on-disk cache, so that parallel children do
        # not all compile the kernels at once (minutes on a loaded 2-core machine)
        first = todo.pop(0)
        run_point(*first, scale["warmup_timeout_s"])
    with concurrent.futures.ThreadPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(run_point, p, s, w, scale["timeout_s"], workers)
                   for p, s, w in todo]
        for fut in concurrent.futures.as_completed(futures):
            p = fut.result()
            print(f"{p.map} {p.x_name}={p.x:g} {p.y_name}={p.y:g}: pre-flight {p.preflight}, "
                  f"{p.outcome} ({p.wall_s:.1f} s)", file=sys.stderr, flush=True)
    dem_points = dem_step.run_map(out, scale_name)
    (out / "stability_summary.json").write_text(json.dumps(
        {"scale": scale_name, "startup_peak": startup_peaks(points),
         "dem_step": dem_step.summary(dem_points)}, indent=2) + "\n")
    wall = time.perf_counter() - t0
    write_csv(points, out / "stability.csv")
    dem_step.write_csv(dem_points, out / "stability_dem.csv")
    for name, title in (("qE0_f", "force amplitude vs frequency (tau 0.62, a/dx 2)"),
                        ("tau_a_dx", "tau vs a/dx (qE0 5e-7 N, 50 Hz)")):
        plot_map([p for p in points if p.map == name], out / f"stability_{name}.png", title)
    write_markdown(points, out / "stability.md", scale_name, wall, dem_points)
    return points


def main(args: argparse.Namespace) -> int:
    try:
        if args.scale not in SCALES:
            raise ValueError(f"--scale must be one of {', '.join(SCALES)}, got {args.scale!r}")
        integer("--workers", args.workers, ge=1)
    except (TypeError, ValueError) as exc:
        print(f"emlbdem study stability: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    points = run_study(out, args.scale, args.workers)
    dis = [p for p in points if p.disagreement]
    print(json.dumps({"points": len(points), "disagreements": len(dis),
                      "outputs": [str(out / n) for n in ("stability.csv", "stability_dem.csv",
                                                         "stability_summary.json",
                                                         "stability.md",
                                                         "stability_qE0_f.png",
                                                         "stability_tau_a_dx.png")]},
                     indent=2))
    return 0

