"""Compile a scene's numba kernels ahead of its run (``emlbdem warmup``), and say when a
run compiles them.

numba compiles a kernel on its first call with a new type signature and keeps the machine
code in its disk cache (``cache=True``; :mod:`lbm` says where).  On a fresh install the
first coupled step of a scene therefore spends minutes in LLVM (docs/performance.md lists
the kernels and their compile times).  Two things here make that visible and optional:

* :class:`CompileLog` listens to numba's ``numba:compile`` events, which numba raises only
  when it really compiles (a signature found in the disk cache raises none).  Its first
  event calls a callback; :func:`compile_notice` is the one a run installs, printing one
  line on stderr before the compilation starts.
* :func:`warm_scene` runs one coupled step of a scene (its own lattice, so the same
  serial or threaded kernels and specialisations as the real run) in a scratch folder,
  which fills the cache; ``emlbdem warmup`` runs it for one or more scenes, in parallel
  processes with ``--jobs``, and prints what was compiled and how long it took.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TextIO

from numba.core import event as _event

import lbm  # noqa: F401 - sets the cache folder when the package's is read-only

#: Seconds the first coupled step of the bundled default scene spends compiling from an
#: empty cache on the 2-core machine of docs/performance.md (95 to 165 s of compile CPU
#: over several measurements, numba compiling in one thread; the spread is the
#: machine's): the "~N s" of the notice.
COMPILE_ESTIMATE_S = 150


def _kernel_name(dispatcher: Any) -> str:
    """``module.qualname`` of the Python function a numba dispatcher compiles."""
    fn = getattr(dispatcher, "py_func", dispatcher)
    qualname = getattr(fn, "__qualname__", None)
    if qualname is None:
        return repr(dispatcher)
    return f"{fn.__module__}.{qualname}"


class CompileLog(_event.Listener):
    """The numba compilations seen while installed (:func:`compile_log`).

    ``records`` holds ``(kernel, seconds, own_seconds, depth, own_cpu_seconds,
    cpu_seconds)`` per compiled signature, in the order they finished: ``seconds`` (wall)
    includes the kernels it called that were compiled inside it (``depth`` > 0 for those),
    ``own_seconds`` does not; ``cpu_seconds`` and ``own_cpu_seconds`` are the process's
    CPU time over the same spans (numba compiles
    in one thread, so on a loaded machine this is the figure that compares).  ``on_first()`` runs
    just before the first compilation starts.
    """

    def __init__(self, on_first: Callable[[], None] | None = None) -> None:
        self.on_first = on_first
        self.records: list[tuple[str, float, float, int, float, float]] = []
        self._stack: list[list[Any]] = []

    def on_start(self, event: Any) -> None:
        if self.on_first is not None:
            first, self.on_first = self.on_first, None
            first()
        self._stack.append([_kernel_name(event.data["dispatcher"]), time.perf_counter(), 0.0,
                            time.process_time(), 0.0])

    def on_end(self, event: Any) -> None:
        name, t0, inner, c0, inner_cpu = self._stack.pop()
        seconds = time.perf_counter() - t0
        cpu = time.process_time() - c0
        if self._stack:
            self._stack[-1][2] += seconds
            self._stack[-1][4] += cpu
        self.records.append((name, seconds, seconds - inner, len(self._stack), cpu - inner_cpu,
                             cpu))

    @property
    def seconds(self) -> float:
        """Wall time spent compiling (the outermost compilations)."""
        return sum(r[1] for r in self.records if r[3] == 0)

    @property
    def cpu_seconds(self) -> float:
        """CPU time spent compiling (the outermost compilations)."""
        return sum(r[5] for r in self.records if r[3] == 0)

    def table(self) -> list[tuple[str, int, float, float]]:
        """``(kernel, signatures compiled, own seconds, own CPU seconds)``, longest first."""
        out: dict[str, list[float]] = {}
        for name, _s, own, _d, own_cpu, _cpu in self.records:
            row = out.setdefault(name, [0, 0.0, 0.0])
            row[0] += 1
            row[1] += own
            row[2] += own_cpu
        return sorted(((k, int(n), s, c) for k, (n, s, c) in out.items()),
                      key=lambda r: -r[3])


@contextmanager
def compile_log(on_first: Callable[[], None] | None = None) -> Iterator[CompileLog]:
    """Record numba's compilations inside the block; ``on_first()`` runs just before the
    first one starts."""
    log = CompileLog(on_first)
    _event.register("numba:compile", log)
    try:
        yield log
    finally:
        _event.unregister("numba:compile", log)


#: True while :func:`warm_scene` runs: it reports the compilations itself.
_quiet = False


def compile_notice(stream: TextIO | None = None) -> Callable[[], None]:
    """A :class:`CompileLog` callback printing the one-line notice of a first compile
    (through tqdm, so that a progress bar on the same stream stays intact)."""
    def notice() -> None:
        from tqdm import tqdm

        if _quiet:
            return

        tqdm.write(f"emlbdem: compiling kernels for this machine, once: ~{COMPILE_ESTIMATE_S} s"
                   " ('emlbdem warmup' does it ahead)", file=stream or sys.stderr)
    return notice


def cache_location() -> str:
    """Where numba caches the compiled kernels of this process."""
    import numba

    return numba.config.CACHE_DIR or "__pycache__ next to the package's sources"


def _load(scene: str | None) -> tuple[str, Any, str, Any]:
    """(name, Scene, TOML text, base folder) of a bundled scene name or a TOML path."""
    from pathlib import Path

    from coupling.scene import bundled_scene_names, bundled_scene_text, scene_from_toml

    if scene is None or scene in bundled_scene_names():
        name = scene or "default"
        text = bundled_scene_text(name)
        return name, scene_from_toml(text, source=f"bundled scene {name!r}"), text, None
    path = Path(scene)
    if not path.is_file():
        raise ValueError(f"not a bundled scene ({', '.join(bundled_scene_names())}) nor a "
                         f"file: {scene!r}")
    text = path.read_text(encoding="utf-8")
    return str(path), scene_from_toml(text, source=str(path)), text, path.parent


def warm_scene(scene: str | None = None) -> dict[str, Any]:
    """Compile the kernels of ``scene`` (a bundled name or a TOML path; default the bundled
    default scene) by running its first coupled step in a scratch folder.

    Returns ``{"scene", "seconds", "compile_s", "compile_cpu_s",
    "kernels": [(name, signatures, s, cpu_s)]}`` (wall and CPU seconds).
    """
    from coupling.driver import CoupledSimulation

    global _quiet
    t0 = time.perf_counter()
    name, sc, text, base = _load(scene)
    _quiet = True
    try:
        with (tempfile.TemporaryDirectory(prefix="emlbdem-warmup-") as out,
              compile_log() as log,
              CoupledSimulation(sc, out, scene_toml=text, base_dir=base,
                                progress=False) as sim):
            sim.n_steps = min(sim.n_steps, 1)
            sim.run()
    finally:
        _quiet = False
    return {"scene": name, "seconds": time.perf_counter() - t0, "compile_s": log.seconds,
            "compile_cpu_s": log.cpu_seconds, "kernels": log.table()}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scene", action="append", default=None, metavar="S",
                        help="bundled scene name or TOML file (repeatable; default: the "
                             "bundled default scene)")
    parser.add_argument("--jobs", type=int, default=1, metavar="N",
                        help="scenes compiled at once, in separate processes (default 1)")


def _report(result: dict[str, Any], stream: TextIO) -> None:
    kernels = result["kernels"]
    print(f"{result['scene']}: compiled {sum(k[1] for k in kernels)} kernel signatures in "
          f"{result['compile_s']:.1f} s wall, {result['compile_cpu_s']:.1f} s CPU "
          f"({result['seconds']:.1f} s in all)", file=stream)
    if kernels:
        print("     wall s     CPU s  signatures  kernel", file=stream)
    for name, n, s, cpu in kernels:
        print(f"  {s:9.1f} {cpu:9.1f}  {n:10d}  {name}", file=stream)


def main(args: argparse.Namespace) -> int:
    from coupling.scene import SceneError

    scenes = args.scene or [None]
    if not isinstance(args.jobs, int) or args.jobs < 1:
        print(f"emlbdem warmup: --jobs must be an integer >= 1, got {args.jobs!r}",
              file=sys.stderr)
        return 2
    for s in scenes:  # every scene readable and valid before any compiles
        try:
            _load(s)
        except (OSError, SceneError, ValueError) as exc:
            print(f"emlbdem warmup: scene {s!r}: {exc}", file=sys.stderr)
            return 2
    print(f"numba cache: {cache_location()}")
    print(f"compiling the kernels of {', '.join(s or 'default' for s in scenes)} "
          f"(one coupled step each; ~{COMPILE_ESTIMATE_S} s per scene from an empty cache)",
          flush=True)
    if args.jobs == 1 or len(scenes) == 1:
        results = [warm_scene(s) for s in scenes]
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        # spawn: LIGGGHTS and numba's thread pool do not survive a fork
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(args.jobs, len(scenes)),
                                 mp_context=ctx) as pool:
            results = list(pool.map(warm_scene, scenes))
    for r in results:
        _report(r, sys.stdout)
    return 0
