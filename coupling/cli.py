"""The ``emlbdem`` command line.

Each subcommand lives in its own module, imported only when that subcommand runs (so
``emlbdem --version`` does not pay for numba or LIGGGHTS).  A subcommand module
defines::

    def add_arguments(parser: argparse.ArgumentParser) -> None: ...
    def main(args: argparse.Namespace) -> int: ...

and is listed once in :data:`COMMANDS`.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from coupling import __version__

#: (command words) -> (module, one-line help).  One entry a command, spelled out: the
#: table is the CLI's index, so its rows look alike on purpose.
COMMANDS: dict[tuple[str, ...], tuple[str, str]] = {
    ("run",): ("coupling.run_cli", "run a scene (the bundled default without SCENE)"),
    ("validate", "dem"): ("coupling.checks.dem",
                          ("DEM checks against Hertz/Johnson, the standalone binary and "
                           "LAMMPS (JSON)")),
    ("validate", "imb"): ("coupling.checks.imb",
                          "Zick & Homsy drag table for the IMB coupling (JSON)"),
    ("validate", "em"): ("coupling.checks.em", "electromagnetic point-charge checks (JSON)"),
    ("validate", "oscillating"): ("coupling.checks.oscillating",
                                  ("Landau & Lifshitz oscillating sphere through the "
                                   "coupled driver and LIGGGHTS (JSON)")),
    ("validate", "settling"): ("coupling.checks.settling",
                               "ten Cate et al. (2002) settling sphere through the driver (JSON)"),
    ("bench", "lbm"): ("coupling.checks.bench_lbm",
                       "LBM MLUPS against the memory-bandwidth bound (JSON)"),
    ("bench", "imb"): ("coupling.checks.bench_imb",
                       "cost of the IMB coupling against the plain LBM step (JSON)"),
    ("bench", "dem"): ("coupling.checks.bench_dem",
                       "DEM-only driver against LIGGGHTS alone on the same deck (JSON)"),
    ("bench", "coupled"): ("coupling.checks.bench_coupled",
                           "per-part cost of coupled scenes (JSON)"),
    ("bench", "scaling"): ("coupling.checks.bench_scaling",
                           "coupled fracture step on 1 and N MPI ranks, and a model (JSON)"),
    ("reproduce",): ("coupling.studies.reproduce.report",
                     "reproduce the studies of Leonardi et al. (2016)"),
    ("study", "tradeoff"): ("coupling.studies.tradeoff", "speed against accuracy"),
    ("study", "stability"): ("coupling.studies.stability", "stability map at the extremes"),
    ("warmup",): ("coupling.warmup", "compile a scene's numba kernels ahead of its first run"),
}


def _top_level_help() -> str:
    lines = ["commands:"]
    for words, (_module, text) in COMMANDS.items():
        lines.append(f"  {' '.join(words):<20s} {text}")
    return "\n".join(lines)


def _match(argv: Sequence[str]) -> tuple[tuple[str, ...], list[str]] | None:
    for n in (2, 1):
        key = tuple(argv[:n])
        if key in COMMANDS:
            return key, list(argv[n:])
    return None


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``emlbdem`` console script; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    top = argparse.ArgumentParser(
        prog="emlbdem",
        description="Electromagnetic excitation of particle suspensions: LBM-DEM.",
        epilog=_top_level_help(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    top.add_argument("--version", action="version", version=f"emlbdem {__version__}")
    matched = _match(argv)
    if matched is None:
        if not argv or argv[0].startswith("-"):
            top.parse_args(argv)  # handles --version / --help, exits
            top.print_help()
            return 2
        groups = sorted({words[0] for words in COMMANDS})
        if argv[0] in groups:
            subs = sorted(" ".join(w) for w in COMMANDS if w[0] == argv[0])
            top.error(f"{argv[0]!r} needs a subcommand; choose one of: {', '.join(subs)}")
        top.error(f"unknown command {' '.join(argv[:2])!r}; choose one of: {', '.join(groups)}")
    words, rest = matched
    module_name, text = COMMANDS[words]
    module = importlib.import_module(module_name)
    parser = argparse.ArgumentParser(prog="emlbdem " + " ".join(words), description=text)
    module.add_arguments(parser)
    args = parser.parse_args(rest)
    try:
        return int(module.main(args) or 0)
    except ValueError as exc:
        # the commands check their options with ValueError before they start work: one
        # line naming the option, as argparse does, not a traceback
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
