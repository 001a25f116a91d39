"""One section of ``report.md`` per study: run its sweep, draw its figures, write its
CSV and put our numbers beside the paper's.

:func:`oscillation_study` (``single``, ``cluster``), :func:`fracture_study` and
:func:`snr_study` each add their Markdown lines to :attr:`StudyContext.sections`;
:func:`coupling.studies.reproduce.report.run_studies` calls them in order.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from coupling.studies.reproduce.figures import plot_fig3, plot_fig5, plot_fig6
from coupling.studies.reproduce.findings import finding_checks, state_label
from coupling.studies.reproduce.points import (
    fracture_availability,
    fracture_points,
    oscillation_points,
)
from coupling.studies.reproduce.scales import (
    CYCLES,
    FIT_CYCLES,
    FRACTURE_CHARGE_C,
    FRACTURE_FIELD_N_C,
    FRACTURE_FREQUENCIES_HZ,
    FRACTURE_SCENES,
    PAPER_CHARGES_C,
    PAPER_FORCE_10PCT_N,
    Physical,
    ScaleSpec,
)


@dataclass
class StudyContext:
    """What the studies of one invocation share.

    Attributes
    ----------
    out : the output folder.
    scale, phys : the sizes and the particle/fluid overrides.
    scheduler, workers, serial, progress : how the sweeps run
        (:func:`coupling.studies.sweep.run_sweep`).
    sections : study -> its Markdown lines of ``report.md``.
    wall_s : study -> wall time of the study [s].
    fracture_records : the ``ok`` records of the fracture study for the ``snr`` study; None
        when the fracture study did not run or produced none.
    fracture_reason : why the fracture study did not run ("" when it ran).
    cpu_s, cpu_missing : study -> CPU seconds of its point processes, and how many records
        have none.
    reused : study -> points whose finished records were reused.
    """

    out: Path
    scale: ScaleSpec
    phys: Physical
    scheduler: str | None
    workers: int
    serial: bool
    progress: bool
    sections: dict[str, list[str]]
    wall_s: dict[str, float]
    fracture_records: list[dict[str, Any]] | None = None
    fracture_reason: str = ""
    cpu_s: dict[str, float] = dataclasses.field(default_factory=dict)
    cpu_missing: dict[str, int] = dataclasses.field(default_factory=dict)
    reused: dict[str, int] = dataclasses.field(default_factory=dict)


def _fmt(x: Any, spec: str = ".3g") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return format(x, spec)


def _sweep(ctx: StudyContext, study: str, points: Sequence[Any]) -> list[dict[str, Any]]:
    from coupling.studies.sweep import load_point_record, run_sweep, write_sweep_csv

    folder = ctx.out / study
    ctx.reused[study] = sum(load_point_record(folder, p, accept_failed=False) is not None
                            for p in points)
    records = run_sweep(points, folder, scheduler=ctx.scheduler, workers=ctx.workers,
                        serial=ctx.serial, progress=ctx.progress, desc=study)
    write_sweep_csv(records, ctx.out / f"{study}.csv")
    cpu = [r.get("cpu_s") for r in records]
    ctx.cpu_s[study] = float(sum(c for c in cpu if c is not None and math.isfinite(c)))
    ctx.cpu_missing[study] = sum(1 for c in cpu if c is None or not math.isfinite(c))
    return records


def _cost_line(ctx: StudyContext, study: str, records: Sequence[Mapping[str, Any]]) -> str:
    counts = {s: sum(1 for r in records if r["status"] == s) for s in
              ("ok", "refused", "unstable", "failed")}
    return (f"Cost: {len(records)} points ({', '.join(f'{v} {k}' for k, v in counts.items())}); "
            f"{ctx.reused.get(study, 0)} reused from an earlier invocation; CPU time of the "
            f"point processes {ctx.cpu_s.get(study, math.nan):.1f} s in all (over the runs "
            f"that made the records"
            + (f"; not recorded for {ctx.cpu_missing[study]}" if ctx.cpu_missing.get(study)
               else "")
            + "), sum of their wall times "
            f"{float(np.nansum([r.get('wall_s', math.nan) for r in records])):.1f} s.")


def oscillation_study(ctx: StudyContext, study: str) -> None:
    """The ``single`` or ``cluster`` study: its sweep, Fig. 3 or 4, ``<study>.csv``,
    ``<study>_findings.json`` and its section of the report."""
    from coupling.scene import scene_from_dict

    points = oscillation_points(study, ctx.scale, ctx.phys)
    records = _sweep(ctx, study, points)
    # the weakest forcing passes the pre-flight whenever any point does: describes the setup
    scene0 = scene_from_dict(min(points, key=lambda p: p.params["force_n"]).scene)
    p0 = scene0.particles[0]
    radius = 0.5 * p0.diameter_m
    fig = "fig3" if study == "single" else "fig4"
    name = "Sec. 3.1, Fig. 3" if study == "single" else "Sec. 3.2, Fig. 4"
    plot_fig3(records, ctx.out / f"{fig}_{study}.png",
               f"{study}: {len(scene0.particles)} particle(s), scale {ctx.scale.name} "
               f"(cf. Leonardi et al. 2016, {name})", radius, p0.density_kg_m3,
               scene0.fluid.density_kg_m3, scene0.fluid.viscosity_pa_s)
    checks = finding_checks(records, radius)
    with (ctx.out / f"{study}_findings.json").open("w") as fh:
        json.dump(checks, fh, indent=1)
    d = scene0.derived
    lines = [f"## {study} ({name})", "",
             (f"{len(scene0.particles)} particle(s), d = {p0.diameter_m:g} m, rho_p = "
             f"{p0.density_kg_m3:g} kg/m^3; fluid rho_f = {scene0.fluid.density_kg_m3:g} "
             f"kg/m^3, mu = {scene0.fluid.viscosity_pa_s:g} Pa s; box "
             f"{scene0.domain.extent_m[0]:g} m, lattice {d.nodes} (dx = "
             f"{scene0.lattice.dx_m:g} m, a/dx = {radius / scene0.lattice.dx_m:g}), "
             f"dt = {d.lbm_dt_s:g} s, tau = {d.tau:.4g}, {d.dem_substeps} DEM substeps, "
             f"DEM modulus {scene0.materials[p0.material].youngs_modulus_pa:g} Pa; "
             f"{CYCLES:g} cycles, amplitudes fitted over the last {FIT_CYCLES:g}."), "",
             f"Figure: `{fig}_{study}.png`; data: `{study}.csv`, `{study}/points/*.json`.", "",
             _cost_line(ctx, study, records), "",
             ("X, U: steady amplitudes along the field (mean over the particles); analytic: "
             "one free sphere in unbounded fluid (Landau & Lifshitz Sec. 24, "
             "lbm.analytic.oscillating_sphere_response), without the box walls or "
             "neighbours."), "",
             ("| q [C] | E0 [N/C] | f [Hz] | state | X [m] | X analytic [m] | X/analytic "
             "| U [m/s] | U analytic [m/s] | fit resid. |"),
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in records:
        pr, m = r["params"], r["measures"]
        row = [f"{pr['charge_c']:.0e}", f"{pr['field_n_c']:.0e}", f"{pr['frequency_hz']:g}",
               state_label(r)]
        if r["status"] == "ok":
            row += [_fmt(m["displacement_amplitude_m"]), _fmt(m["analytic_displacement_m"]),
                    _fmt(m["displacement_amplitude_m"] / m["analytic_displacement_m"]),
                    _fmt(m["velocity_amplitude_m_s"]), _fmt(m["analytic_velocity_m_s"]),
                    _fmt(m["fit_residual_rel"], ".2g")]
        else:
            row += ["-"] * 6
        lines.append("| " + " | ".join(row) + " |")
    bad = [r for r in records if r["status"] != "ok"]
    if bad:
        lines += ["", "Points without data (first line of the reason):", ""]
        for r in bad:
            msg = " ".join(str(r["message"]).split())
            lines.append(f"- `{r['key']}` **{r['status']}**: {msg[:260]}")
    lines += ["", f"### Findings (i)-(iv), {study}", "",
              "| finding | criterion | ours | result |", "|---|---|---|---|"]
    for c in checks:
        res = {True: "PASS", False: "FAIL", None: "n/a"}[c["passed"]]
        cells = [str(x).replace("|", "\\|") for x in (c["finding"], c["criterion"],
                                                        c["value"])]
        lines.append("| " + " | ".join(cells) + f" | {res} |")
    lines.append("")
    note = _coulomb_note(scene0)
    if note:
        lines += [note, ""]
    ctx.sections[study] = lines


def _coulomb_note(scene: Any) -> str:
    """With several charges the Coulomb force (Eq. 23) scales as q^2, not q E0: how large it
    is against the field force, for each charge of the sweep (finding (i) context)."""
    if len(scene.particles) < 2 or not scene.coulomb.enabled:
        return ""
    pos = np.array([p.position_m for p in scene.particles])
    dist = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)
    r_min = float(dist[dist > 0].min())
    parts = []
    for q in PAPER_CHARGES_C:
        f_c = scene.coulomb.k_n_m2_c2 * q * q / r_min ** 2
        parts.append(f"q = {q:g} C: k q^2 / r^2 = {f_c:.2g} N")
    return ("Coulomb forces between the particles (Eq. 23) scale as q^2, so in a cluster "
            "equal q*E0 is not the same physics: at the nearest-neighbour distance "
            f"{r_min:.3g} m, " + "; ".join(parts) + f" (against q*E0 = "
            f"{PAPER_FORCE_10PCT_N:g} N: {scene.coulomb.k_n_m2_c2 * 1e-24 / r_min ** 2 / 1e-6:.2g}"
            " of it at q = 1e-12 C).  Finding (i) therefore holds only to that order here.")


def _fracture_setup_line(ctx: StudyContext, points: Sequence[Any]) -> str:
    from coupling.scene import scene_from_dict

    s = scene_from_dict(points[0].scene)
    d, lat = s.derived, s.lattice
    mat = next(iter(s.materials.values()))
    first_svf = points[0].params["svf"]
    steps = ", ".join(f"{p.params['frequency_hz']:g} Hz: "
                      f"{scene_from_dict(p.scene).derived.n_steps} steps"
                      for p in points if p.params["svf"] == first_svf)
    return (f"Setup (scale {ctx.scale.name}): slot {s.domain.length_x_m * 1e3:g} x "
            f"{s.domain.length_y_m * 1e3:g} mm, aperture {s.domain.aperture_m * 1e3:g} mm, "
            f"periodic x, y; lattice {d.nodes} nodes, dx = {lat.dx_m:g} m, dt = "
            f"{d.lbm_dt_s:g} s, tau = {d.tau:.3g}; DEM modulus {mat.youngs_modulus_pa:g} Pa, "
            f"{d.dem_substeps} substeps; E0 = {FRACTURE_FIELD_N_C:g} N/C along z, q = "
            f"{FRACTURE_CHARGE_C:g} C, {ctx.scale.fracture_cycles:g} field cycle(s) per run "
            f"(the paper: five; {steps}); fluid rho_f = {s.fluid.density_kg_m3:g} kg/m^3, "
            f"mu = {s.fluid.viscosity_pa_s:g} Pa s -- a gel, not water: the bundled scenes "
            "need it for the lattice Mach pre-flight to pass (see fracture_35.toml); body "
            f"force {list(s.body_force.acceleration_m_s2)} m/s^2.  Pressures are the "
            f"wall-normal force over the plan area {s.domain.length_x_m * s.domain.length_y_m:g}"
            " m^2 (the paper's 'extrapolation to a unit area'), trimmed = mean over the "
            "samples with nonzero contact force, impulse = time integral of the pressure over "
            "the run.")


def _pack_fracture(ctx: StudyContext) -> tuple[dict[float, Path] | None, str]:
    """Pack (or reuse) both bundled fracture packings once and draw Fig. 5.

    Returns
    -------
    (dict or None, str)
        Solid fraction -> ``packed_state.npz`` (None when the packing failed) and the report
        line about Fig. 5.
    """
    from coupling.scene import bundled_scene
    from coupling.scene.fracture import packed_state_for_scene

    states, paths = {}, {}
    try:
        for svf, name in FRACTURE_SCENES.items():
            states[svf], path = packed_state_for_scene(
                bundled_scene(name), cache_dir=ctx.out / "fracture" / f"packing_{name}")
            assert path is not None  # a cache_dir was given
            paths[svf] = path
    except (RuntimeError, ValueError, OSError) as exc:
        return None, f"Figure 5: not drawn, the packing failed: {exc}"
    plot_fig5(states, ctx.out / "fig5_packing.png")
    counts = ", ".join(f"{100 * k:.0f} %: {v.n_particles} particles (solid fraction "
                       f"{v.solid_fraction:.3f})" for k, v in states.items())
    return paths, (f"Figure 5: `fig5_packing.png` (packings of the bundled scenes, {counts}; "
                   "`fracture/packing_*/packed_state.npz`, loaded by every run of that "
                   "fraction).")


def fracture_study(ctx: StudyContext) -> None:
    """The ``fracture`` study: the packings (Fig. 5), the sweep, Fig. 6 and Tables 1-3 beside
    the paper's (``fracture_tables.csv``) in its section of the report, which says NOT RUN and
    why when the study cannot run."""
    from coupling.studies.snr import PAPER_TABLE_MEASURES, PAPER_TABLES

    lines = ["## fracture (Sec. 4, Figs. 5-6, Tables 1-3)", ""]
    ok, reason = fracture_availability()
    records: list[dict[str, Any]] = []
    fig5 = ""
    if ok:
        paths, fig5 = _pack_fracture(ctx)
        if paths is None:
            ok, reason = False, fig5
    if ok:
        points = fracture_points(ctx.scale, paths)
        lines += [_fracture_setup_line(ctx, points), ""]
        records = _sweep(ctx, "fracture", points)
        lines += [_cost_line(ctx, "fracture", records), ""]
        good = [r for r in records if r["status"] == "ok"]
        if not good:
            first = " ".join(str(records[0]["message"]).split())[:400] if records else ""
            reason = f"every fracture point ended {sorted({r['status'] for r in records})}: " \
                     f"{first}"
            ok = False
        lines += ["### Runs", "",
                  ("| SVF | f [Hz] | state | upper: avg / trimmed P [Pa], impulse [Pa s], "
                   "contact | lower: avg / trimmed P [Pa], impulse [Pa s], contact |"),
                  "|---|---|---|---|---|"]
        for r in records:
            pr = r["params"]
            row = [f"{100 * pr['svf']:.0f} %", f"{pr['frequency_hz']:g}", r["status"]]
            for wall in ("upper", "lower"):
                if r["status"] != "ok":
                    row.append("-")
                    continue
                m = r["measures"]
                row.append(f"{m[f'{wall}_average_pressure_pa']:.4g} / "
                           f"{m[f'{wall}_trimmed_pressure_pa']:.4g}, "
                           f"{m[f'{wall}_impulse_per_area_pa_s']:.4g}, "
                           f"{100 * m.get(f'{wall}_contact_fraction', math.nan):.0f} %")
            lines.append("| " + " | ".join(row) + " |")
        lines.append("")
        for r in records:
            if r["status"] != "ok":
                msg = " ".join(str(r["message"]).split())
                lines.append(f"- `{r['key']}` **{r['status']}**: {msg[:260]}")
        lines.append("")
    if not ok:
        ctx.fracture_reason = reason
        lines += [f"**NOT RUN**: {reason}.", "",
                  ("No fracture numbers are reported; the paper's Tables 1-3 are listed for "
                  "reference only."), ""]
    ctx.fracture_records = [r for r in records if r["status"] == "ok"] if ok else None
    ours: dict[tuple[float, str, str, float], float] = {}
    for r in ctx.fracture_records or []:
        for wall in ("upper", "lower"):
            for m in PAPER_TABLE_MEASURES:
                ours[(r["params"]["svf"], m, wall, r["params"]["frequency_hz"])] = \
                    r["measures"][f"{wall}_{m}"]
    rows_csv = []
    for ti, svf in ((1, 0.10), (2, 0.35)):
        lines += [f"### Table {ti}: SVF {100 * svf:.0f} %", "",
                  "| measure | wall | f [Hz] | paper | ours |", "|---|---|---|---|---|"]
        for m in PAPER_TABLE_MEASURES:
            for wall in ("upper", "lower"):
                for f in FRACTURE_FREQUENCIES_HZ:
                    pv = PAPER_TABLES[svf][m][wall][f]
                    ov = ours.get((svf, m, wall, f))
                    lines.append(f"| {m} | {wall} | {f:g} | {pv:g} | "
                                 f"{_fmt(ov, '.4g') if ov is not None else 'NOT RUN'} |")
                    rows_csv.append([f"table{ti}", svf, m, wall, f, pv,
                                     "" if ov is None else repr(ov)])
        lines.append("")
    lines += ["### Table 3: ratios SVF 35 % / 10 %", "",
              ("'paper' is Table 3 as printed; 'paper, Tables 1-2' the ratio of the printed "
               "Table 1-2 values (they differ in the impulse rows, see coupling.studies.snr."
               "PAPER_TABLES); 'ours' the ratio of our two runs ('-': our 10 % value is 0)."), "",
              "| measure | wall | f [Hz] | paper | paper, Tables 1-2 | ours |",
              "|---|---|---|---|---|---|"]
    for m in PAPER_TABLE_MEASURES:
        for wall in ("upper", "lower"):
            for f in FRACTURE_FREQUENCIES_HZ:
                pv = PAPER_TABLES["scaling_35_over_10"][m][wall][f]
                p35, p10 = PAPER_TABLES[0.35][m][wall][f], PAPER_TABLES[0.10][m][wall][f]
                pr = None if p10 == 0.0 else p35 / p10
                a, b = ours.get((0.35, m, wall, f)), ours.get((0.10, m, wall, f))
                ov = None if a is None or b is None or b == 0.0 else a / b
                txt = "NOT RUN" if a is None or b is None else _fmt(ov, ".3g")
                lines.append(f"| {m} | {wall} | {f:g} | {pv:g} | {_fmt(pr, '.3g')} | {txt} |")
                rows_csv.append(["table3", "35/10", m, wall, f, pv,
                                 "" if ov is None else repr(ov)])
    lines.append("")
    with (ctx.out / "fracture_tables.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["table", "svf", "measure", "wall", "frequency_hz", "paper", "ours"])
        w.writerows(rows_csv)
    if ctx.fracture_records:
        plot_fig6(ctx.fracture_records, ctx.out / "fig6_wall_forces.png")
        lines += [("Figure 6: `fig6_wall_forces.png` (wall-normal force on both walls, "
                   "field E_z dotted)."), ""]
    if fig5:
        lines += [fig5, ""]
    lines.append("Data: `fracture_tables.csv`" + (", `fracture.csv`, `fracture/points/*.json`."
                                                 if records else "."))
    lines.append("")
    ctx.sections["fracture"] = lines


def _detect_text(rows: Sequence[Sequence[Any]]) -> str:
    """'some/none is detectable (best X dB at D m)' for SNR rows [label, d, v, V, dB, det]."""
    best = max(rows, key=lambda r: r[4])
    word = "some estimate is detectable" if any(r[5] for r in rows) else "none is detectable"
    return f"{word} (best {best[4]:.1f} dB, {best[0]} at {best[1]:g} m)"


def snr_study(ctx: StudyContext) -> None:
    """The ``snr`` study: Eqs. 25-28 on our 50 Hz fracture wall data (when the fracture study
    ran in this invocation) and on the paper's Tables 1-2; Fig. 7, ``snr.csv`` and its section
    of the report."""
    from coupling.studies.parameters import SHALE
    from coupling.studies.snr import (
        DETECTION_THRESHOLD_DB,
        impulse_method,
        paper_snr,
        plot_snr,
        pressure_method,
    )

    lines = ["## snr (Sec. 4.2, Fig. 7)", ""]
    results: dict[str, list[dict[str, Any]]] = {}
    if ctx.fracture_records is None and "fracture" not in ctx.sections:
        ok, why = fracture_availability()
        ctx.fracture_reason = why if not ok else ("the fracture study was not run in this "
                                                  "invocation (run 'reproduce fracture')")
    ours_n = 0
    if ctx.fracture_records:
        lines.append("Sources: **our fracture wall data** (50 Hz run; the lower wall as in the "
                     "paper, the upper where our lower wall had no contact; shale E = "
                     f"{SHALE.youngs_modulus_pa:g} Pa, rho = {SHALE.density_kg_m3:g} kg/m^3; "
                     "estimate I from the trimmed pressure, II from the impulse per field "
                     "cycle), with the same estimates from **the paper's Tables 1-2** beside.")
        for r in ctx.fracture_records:
            if r["params"]["frequency_hz"] != 50.0:
                continue
            m, svf = r["measures"], r["params"]["svf"]
            wall = "lower" if m["lower_trimmed_pressure_pa"] != 0.0 else "upper"
            p = abs(m[f"{wall}_trimmed_pressure_pa"])
            imp = abs(m[f"{wall}_impulse_per_cycle_pa_s"])
            if p > 0:
                results[f"I (pressure), SVF {100 * svf:.0f} %, ours ({wall})"] = \
                    pressure_method(p, 50.0, SHALE.youngs_modulus_pa)
                ours_n += 1
            if imp > 0:
                results[f"II (impulse), SVF {100 * svf:.0f} %, ours ({wall})"] = \
                    impulse_method(imp, SHALE.density_kg_m3)
                ours_n += 1
        if not ours_n:
            lines.append("Our 50 Hz runs had no wall contact on either wall: no signal of ours "
                         "to estimate.")
    else:
        lines.append("Source: **the paper's Tables 1-2** only (lower wall, 50 Hz), because our "
                     f"fracture study did not run: {ctx.fracture_reason}.")
    for svf in (0.10, 0.35):
        results[f"I (pressure), SVF {100 * svf:.0f} %, paper tables"] = paper_snr(
            svf, "pressure")
        results[f"II (impulse), SVF {100 * svf:.0f} %, paper tables"] = paper_snr(
            svf, "impulse")
    lines += ["", ("| estimate | distance [m] | velocity [m/s] | signal [V] | SNR [dB] | "
              f"detectable (>= {DETECTION_THRESHOLD_DB:g} dB) |"), "|---|---|---|---|---|---|"]
    rows = []
    for label, table in results.items():
        for row in table:
            lines.append(f"| {label} | {row['distance_m']:g} | {row['velocity_m_s']:.3g} | "
                         f"{row['signal_v']:.3g} | {row['snr_db']:.2f} | "
                         f"{'yes' if row['detectable'] else 'no'} |")
            rows.append([label, row["distance_m"], row["velocity_m_s"], row["signal_v"],
                         row["snr_db"], row["detectable"]])
    ours_rows = [r for r in rows if ", ours" in r[0]]
    paper_rows = [r for r in rows if r[0].endswith("paper tables")]
    lines += ["", (f"Paper (Sec. 4.2): no estimate reaches {DETECTION_THRESHOLD_DB:g} dB at any "
              "fraction or distance.  The paper's tables through our Eqs. 25-28: "
              f"{_detect_text(paper_rows)}.")]
    if ours_rows:
        det = any(r[5] for r in ours_rows)
        lines.append(f"Our wall data: {_detect_text(ours_rows)}; "
                     f"{'differs from' if det else 'agrees with'} the paper's conclusion.")
    lines.append("")
    if results:
        plot_snr(results, ctx.out / "fig7_snr.png")
        lines.append("Figure: `fig7_snr.png`; data: `snr.csv`.")
    with (ctx.out / "snr.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["estimate", "distance_m", "velocity_m_s", "signal_v", "snr_db",
                    "detectable"])
        w.writerows(rows)
    lines.append("")
    ctx.sections["snr"] = lines
