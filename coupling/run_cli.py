"""``emlbdem run [SCENE] [--out DIR] [--resume | --overwrite] [--threads N] [--dry-run]``: run a scene
(default: the bundled one), or with ``--dry-run`` print what it would cost.

Every problem with the scene file, the output folder, a resume or the thread count is
one line on stderr and exit status 2, before any work starts.  Exit status: 0 completed,
2 refused, 3 stopped on a bad state (:class:`coupling.driver.SimulationError`), 130 / 143
interrupted by SIGINT / SIGTERM (a checkpoint is written; the line printed says how to
resume), 1 when LIGGGHTS ended the process on an ``ERROR`` (its line is printed and the
results say ``failed``).  An output folder that holds more than a packing cache is
refused unless ``--resume`` continues the run in it or ``--overwrite`` first removes what
emlbdem wrote there (:data:`RUN_OUTPUTS`; the packing cache and files emlbdem did not
write are kept).
"""

from __future__ import annotations

import argparse
import shlex
import shutil
import sys
import tempfile
from pathlib import Path

#: Files and folders a run writes into its output folder (``--overwrite`` removes them).
RUN_OUTPUTS = ("results.h5", "summary.json", "checkpoint.npz", "last_good_state.npz",
               "liggghts-*.restart", "liggghts.log", "liggghts.log.stderr",
               "particle_response.png", "lower.stl", "upper.stl", "vtk", ".*.tmp")
#: What ``--overwrite`` keeps: the packing cache (reused only for the same packing).
KEPT_CACHES = ("packed_state.npz",)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scene", nargs="?", default=None,
                        help="scene TOML file (default: the bundled default scene)")
    parser.add_argument("--out", default="out", help="output folder (default: ./out)")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run in OUT from OUT/checkpoint.npz")
    parser.add_argument("--overwrite", action="store_true",
                        help="run in a non-empty OUT, first removing what emlbdem wrote there")
    parser.add_argument("--threads", type=int, default=None, metavar="N",
                        help="numba threads (default: the cores not already busy)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--no-plot", action="store_true",
                        help="skip the displacement/velocity PNG")
    parser.add_argument("--dry-run", action="store_true",
                        help="print the scene's cost (work, memory, disk, wall-time "
                             "estimate) and whether it fits in memory; run nothing")


def _fail(message: str) -> int:
    print(f"emlbdem run: {message}", file=sys.stderr)
    return 2


def read_scene_file(path: Path) -> tuple[str | None, str | None]:
    """``(text, None)`` of a UTF-8 scene file, or ``(None, one-line problem)``."""
    if path.is_dir():
        return None, f"scene file {path} is a directory, not a TOML file"
    if not path.exists():
        return None, f"scene file {path} does not exist"
    try:
        data = path.read_bytes()
    except PermissionError:
        return None, f"scene file {path} cannot be read: permission denied"
    except OSError as exc:
        return None, f"scene file {path} cannot be read: {exc.strerror or exc}"
    try:
        return data.decode("utf-8"), None
    except UnicodeDecodeError as exc:
        return None, (f"scene file {path} is not UTF-8 text (byte 0x{data[exc.start]:02x} "
                      f"at offset {exc.start}); save it as UTF-8")


def out_problem(out: Path) -> str | None:
    """A one-line problem with the output folder ``out`` (creating it), or None."""
    if out.exists() and not out.is_dir():
        return f"--out {out} is a file, not a folder"
    above = out
    while not above.exists() and above != above.parent:
        above = above.parent
    if above != out and not above.is_dir():
        return f"--out {out}: {above} is a file, so no folder can be made below it"
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as exc:
        return f"--out {out} is not writable: {exc.strerror or exc}"
    return None


def _emlbdem_entries(out: Path) -> tuple[list[Path], list[Path], list[Path]]:
    """The entries of ``out``: (written by a run, kept caches, others)."""
    ours = {p for pattern in RUN_OUTPUTS for p in out.glob(pattern)}
    caches = {out / name for name in KEPT_CACHES if (out / name).exists()}
    others = [p for p in out.iterdir() if p not in ours and p not in caches]
    return sorted(ours), sorted(caches), sorted(others)


def _names(paths: list[Path], limit: int = 8) -> str:
    names = [p.name + ("/" if p.is_dir() else "") for p in paths]
    return ", ".join(names[:limit]) + (f" and {len(names) - limit} more"
                                       if len(names) > limit else "")


def prepare_out(out: Path, *, resume: bool, overwrite: bool) -> str | None:
    """Check (and with ``overwrite`` clear) the output folder; a one-line problem or None."""
    problem = out_problem(out)
    if problem is not None or resume:
        return problem
    ours, caches, others = _emlbdem_entries(out)
    if not overwrite:
        if ours:
            return (f"--out {out} already holds a run ({_names(ours)}): --resume continues "
                    "it, --overwrite replaces it (removing what emlbdem wrote there)")
        if others:
            return (f"--out {out} is not empty ({_names(others)}): use an empty folder, "
                    "or --overwrite to run there anyway (it keeps files emlbdem did not "
                    "write)")
        return None  # empty, or only a packing cache a run may use
    for p in ours:
        if p.is_dir():
            shutil.rmtree(p)
        else:
            p.unlink()
    kept = [f"{_names(caches)} (packing cache)"] if caches else []
    kept += [f"{_names(others)} (not written by emlbdem)"] if others else []
    print(f"emlbdem run: --overwrite: removed {_names(ours) or 'nothing'} from {out}"
          + (f"; kept {'; '.join(kept)}" if kept else ""), file=sys.stderr)
    return None


def choose_threads(requested: int | None) -> tuple[int | None, str | None]:
    """``(threads, None)`` set for numba, or ``(None, problem)``; warns on stderr when the
    machine is oversubscribed (:func:`coupling.lifecycle.oversubscription_warning`)."""
    import numba

    from coupling.lifecycle import default_threads, oversubscription_warning

    pool = int(numba.config.NUMBA_NUM_THREADS)
    if requested is None:
        threads = default_threads(limit=pool)
    elif requested < 1:
        return None, f"--threads must be an integer >= 1, got {requested}"
    elif requested > pool:
        return None, (f"--threads {requested} exceeds numba's thread pool of {pool} "
                      f"(NUMBA_NUM_THREADS = {pool}); raise NUMBA_NUM_THREADS or ask for "
                      "fewer")
    else:
        threads = requested
    numba.set_num_threads(threads)
    warning = oversubscription_warning(threads)
    if warning is not None:
        print(f"emlbdem run: warning: {warning}", file=sys.stderr)
    return threads, None


def resume_command(args: argparse.Namespace) -> str:
    """The command line that resumes this run."""
    words = ["emlbdem", "run"]
    if args.scene is not None:
        words.append(args.scene)
    words += ["--out", args.out, "--resume"]
    if args.threads is not None:
        words += ["--threads", str(args.threads)]
    words += [flag for flag, on in (("--no-progress", args.no_progress),
                                    ("--no-plot", args.no_plot)) if on]
    return shlex.join(words)


def _version_note(ck_code: dict, now: dict) -> str | None:
    keys = ("emlbdem", "git_commit")
    if all(ck_code.get(k) == now.get(k) for k in keys):
        return None
    was = " ".join(str(ck_code.get(k, "?")) for k in keys)
    return (f"warning: the checkpoint was written by emlbdem {was}, this is "
            f"{' '.join(str(now.get(k, '?')) for k in keys)}; the resumed steps may differ "
            "from an uninterrupted run in round-off")


def main(args: argparse.Namespace) -> int:
    from coupling.scene import SceneError, bundled_scene_text, scene_from_toml

    if args.resume and args.overwrite:
        return _fail("--resume and --overwrite exclude each other")
    if args.scene is None:
        name, text, base = "bundled scene 'default'", bundled_scene_text("default"), None
    else:
        path = Path(args.scene)
        text, problem = read_scene_file(path)
        if problem is not None:
            return _fail(problem)
        name, base = str(path), path.parent
    try:
        scene = scene_from_toml(text, source=name)
    except (SceneError, ValueError) as exc:
        print(f"emlbdem run: invalid scene {name}:\n{exc}", file=sys.stderr)
        return 2
    if args.dry_run:
        return _dry_run(scene, name, base)
    out = Path(args.out)
    from coupling import mpi_run

    if args.resume and mpi_run.launched_ranks() > 1:
        return _fail("--resume: a run over MPI ranks cannot resume a checkpoint")
    # over MPI ranks rank 0 prepares the folder and every rank ends on its problem
    problem = (prepare_out(out, resume=args.resume, overwrite=args.overwrite)
               if mpi_run.is_root() else None)
    problem = mpi_run.agree(problem)
    if problem is not None:
        return _fail(problem)
    from coupling import checkpointing

    if args.resume:
        try:
            ck = checkpointing.read_for_resume(out, scene)
        except checkpointing.ResumeError as exc:
            return _fail(f"--resume refused: {exc}")
        note = _version_note(ck.meta.get("code", {}), checkpointing.code_version())
        if note is not None:
            print(f"emlbdem run: {note}", file=sys.stderr)
    _, problem = choose_threads(args.threads)
    if problem is not None:
        return _fail(problem)
    return _run(args, scene, text, base, out)


def _run(args: argparse.Namespace, scene: object, text: str, base: Path | None,
         out: Path) -> int:
    from coupling.checkpointing import ResumeError
    from coupling.driver import RunInterrupted, SimulationError
    from coupling.lifecycle import Interrupted, signals_raise
    from coupling.mpi_run import is_root, simulation_class

    try:
        with signals_raise():
            try:
                sim = simulation_class()(scene, out, scene_toml=text, base_dir=base,
                                        progress=not args.no_progress)
            except ValueError as exc:
                return _fail(str(exc))
            with sim:
                summary = sim.run(resume_from=out if args.resume else None)
    except RunInterrupted as exc:
        print(f"emlbdem run: interrupted by {exc.signal_name} at step {exc.step} of "
              f"{scene.derived.n_steps}; checkpoint {exc.checkpoint}; resume with: "
              f"{resume_command(args)}", file=sys.stderr)
        return exc.exit_status
    except Interrupted as exc:
        where = (f"before stepping; {out / 'checkpoint.npz'} is unchanged, resume with: "
                 f"{resume_command(args)}" if args.resume
                 else "before the first step; nothing to resume")
        print(f"emlbdem run: interrupted by {exc.signal_name} {where}", file=sys.stderr)
        return exc.exit_status
    except ResumeError as exc:
        return _fail(f"--resume refused: {exc}")
    except SimulationError as exc:
        print(f"emlbdem run: {exc}", file=sys.stderr)
        return 3
    if not is_root():  # over MPI ranks rank 0 reports
        return 0
    print(summary.format())
    if not args.no_plot and scene.has_particles:
        from coupling.plots import plot_particle_response

        png = plot_particle_response(Path(summary.outputs["hdf5"]), scene,
                                     out / "particle_response.png")
        print(f"plot: {png}")
    return 0


def _dry_run(scene: object, name: str, base: Path | None) -> int:
    """``--dry-run``: the cost of ``scene`` (:func:`coupling.scene.estimate_cost`); exit 0,
    or 2 when it would be refused for its memory."""
    from coupling.scene import estimate_cost, memory_problem

    cost = estimate_cost(scene, base_dir=base)
    print(f"emlbdem run --dry-run: {name} (nothing run)")
    print(cost.format())
    problem = memory_problem(cost)
    if problem is not None:
        print(f"emlbdem run: refused: {problem}", file=sys.stderr)
        return 2
    print("fits in the available memory")
    return 0
