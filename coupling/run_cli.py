"""``emlbdem run [SCENE] [--out DIR] [--resume] [--dry-run]``: run a scene (default: the
bundled one), or with ``--dry-run`` print what it would cost."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scene", nargs="?", default=None,
                        help="scene TOML file (default: the bundled default scene)")
    parser.add_argument("--out", default="out", help="output folder (default: ./out)")
    parser.add_argument("--resume", action="store_true",
                        help="continue from OUT/checkpoint.npz")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--no-plot", action="store_true",
                        help="skip the displacement/velocity PNG")
    parser.add_argument("--dry-run", action="store_true",
                        help="print the scene's cost (work, memory, disk, wall-time "
                             "estimate) and whether it fits in memory; run nothing")


def main(args: argparse.Namespace) -> int:
    from coupling.scene import SceneError, bundled_scene_text, scene_from_toml

    if args.scene is None:
        name, text, base = "bundled scene 'default'", bundled_scene_text("default"), None
    else:
        path = Path(args.scene)
        if not path.is_file():
            print(f"emlbdem run: scene file {path} does not exist", file=sys.stderr)
            return 2
        name, text, base = str(path), path.read_text(), path.parent
    try:
        scene = scene_from_toml(text, source=name)
    except (SceneError, ValueError) as exc:
        print(f"emlbdem run: invalid scene {name}:\n{exc}", file=sys.stderr)
        return 2
    if args.dry_run:
        return _dry_run(scene, name, base)
    from coupling.driver import CoupledSimulation, SimulationError

    out = Path(args.out)
    resume = out / "checkpoint.npz" if args.resume else None
    if resume is not None and not resume.is_file():
        print(f"emlbdem run: --resume needs {resume}, which does not exist", file=sys.stderr)
        return 2
    try:
        sim = CoupledSimulation(scene, out, scene_toml=text, base_dir=base,
                                progress=not args.no_progress)
    except ValueError as exc:
        print(f"emlbdem run: {exc}", file=sys.stderr)
        return 2
    with sim:
        try:
            summary = sim.run(resume_from=resume)
        except SimulationError as exc:
            print(f"emlbdem run: {exc}", file=sys.stderr)
            return 3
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
