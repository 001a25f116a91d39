"""``report.md`` and the ``emlbdem reproduce`` command: :func:`run_studies` runs the
studies in order (:mod:`coupling.studies.reproduce.sections`) and writes the report
after each; :func:`add_arguments` and :func:`main` are the command line.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import platform
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from coupling.studies.reproduce.scales import BUNDLED_PHYSICAL, SCALES, STUDIES, Physical, ScaleSpec
from coupling.studies.reproduce.sections import (
    StudyContext,
    fracture_study,
    oscillation_study,
    snr_study,
)
from lbm.arguments import choice


def _machine() -> str:
    cpu = ""
    with contextlib.suppress(OSError), open("/proc/cpuinfo") as fh:
        for line in fh:
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    return (f"{platform.node()} ({platform.system()} {platform.machine()}, "
            f"{os.cpu_count()} logical CPUs{', ' + cpu if cpu else ''}; Python "
            f"{platform.python_version()})")


def _write_report(ctx: StudyContext, studies: Sequence[str], total_s: float) -> Path:
    where = "serial" if ctx.serial else (
        ctx.scheduler or f"LocalCluster, {ctx.workers} worker processes")
    lines = ["# emlbdem reproduce: Leonardi, McCullough, Jones & Williams (2016)", "",
             f"- studies: {', '.join(studies)}; scale: **{ctx.scale.name}**",
             f"- wall time of this invocation: {total_s:.1f} s in all ("
             f"{sum(ctx.reused.values())} sweep points reused from earlier ones); " + ", ".join(
                 f"{k} {v:.1f} s" for k, v in ctx.wall_s.items()),
             f"- machine: {_machine()}",
             (f"- CPU time of all point processes: {sum(ctx.cpu_s.values()):.1f} s "
             "(on a shared machine the wall time above includes waiting for the CPUs)"),
             f"- sweep: {where}",
             f"- written: {time.strftime('%Y-%m-%d %H:%M:%S %Z')}", "",
             ("Particle/fluid values the paper leaves unstated come from the bundled scenes "
             "(coupling/parameters.py: quartz proppant, water-like slickwater); states: ok, "
             "wall-contact (ran, touched a wall: excluded from the findings), refused "
             "(pre-flight check), unstable (stopped by the run's guard), failed."), ""]
    for s in STUDIES:
        if s in ctx.sections:
            lines += ctx.sections[s]
    path = ctx.out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def run_studies(studies: Sequence[str], out_dir: str | os.PathLike[str], *,
                scale: str = "ci", physical: Physical = BUNDLED_PHYSICAL,
                scheduler: str | None = None, workers: int = 2, serial: bool = False,
                progress: bool = True, scale_spec: ScaleSpec | None = None) -> Path:
    """Run the given studies and write the figures, CSVs and ``report.md`` in ``out_dir``.

    Parameters
    ----------
    studies : names from :data:`STUDIES` (``snr`` after ``fracture`` uses its data).
    out_dir : output folder (created; finished sweep points in it are reused).
    scale : ``"ci"`` or ``"paper"`` (:data:`SCALES`).
    physical : particle/fluid overrides.
    scheduler, workers, serial, progress : see :func:`coupling.studies.sweep.run_sweep`.
    scale_spec : a custom :class:`ScaleSpec` instead of ``scale`` (tests use a tiny one).

    Returns
    -------
    pathlib.Path
        The report.
    """
    bad = [s for s in studies if s not in STUDIES]
    if bad or not studies:
        raise ValueError(f"studies must be a non-empty list of {STUDIES}, got {list(studies)}")
    if scale_spec is None:
        spec = SCALES[choice("scale", scale, tuple(SCALES))]
    elif isinstance(scale_spec, ScaleSpec):
        spec = scale_spec
    else:
        raise TypeError(f"scale_spec must be a ScaleSpec, got {type(scale_spec).__name__}")
    if not isinstance(physical, Physical):
        raise TypeError(f"physical must be a Physical, got {type(physical).__name__}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ctx = StudyContext(out, spec, physical, scheduler, workers, serial, progress, {}, {})
    t_all = time.perf_counter()
    for s in STUDIES:
        if s not in studies:
            continue
        t0 = time.perf_counter()
        if s in ("single", "cluster"):
            oscillation_study(ctx, s)
        elif s == "fracture":
            fracture_study(ctx)
        else:
            snr_study(ctx)
        ctx.wall_s[s] = time.perf_counter() - t0
        _write_report(ctx, studies, time.perf_counter() - t_all)  # partial report as we go
    return _write_report(ctx, studies, time.perf_counter() - t_all)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("study", choices=(*STUDIES, "all"), help="which study ('all': every one)")
    parser.add_argument("--scale", choices=tuple(SCALES), default="ci",
                        help="ci: shrunk (minutes); paper: full sizes (default: ci)")
    parser.add_argument("--out", required=True, help="output folder (figures, CSVs, report.md)")
    parser.add_argument("--scheduler", default=None,
                        help="address of a running dask scheduler, e.g. tcp://host:8786 "
                             "(default: a LocalCluster of --workers processes)")
    parser.add_argument("--workers", type=int, default=2,
                        help="worker processes of the LocalCluster (default 2)")
    parser.add_argument("--serial", action="store_true",
                        help="no dask: run the points one after the other")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument("--particle-diameter-m", type=float, default=None)
    parser.add_argument("--particle-density-kg-m3", type=float, default=None)
    parser.add_argument("--fluid-density-kg-m3", type=float, default=None)
    parser.add_argument("--viscosity-pa-s", type=float, default=None)


def main(args: argparse.Namespace) -> int:
    studies = list(STUDIES) if args.study == "all" else [args.study]
    try:
        phys = Physical(args.particle_diameter_m, args.particle_density_kg_m3,
                        args.fluid_density_kg_m3, args.viscosity_pa_s)
        report = run_studies(studies, args.out, scale=args.scale, physical=phys,
                             scheduler=args.scheduler, workers=args.workers,
                             serial=args.serial, progress=not args.no_progress)
    except (TypeError, ValueError) as exc:
        print(f"emlbdem reproduce: {exc}", file=sys.stderr)
        return 2
    print(f"report: {report}")
    return 0
