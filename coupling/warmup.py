"""Say when a run compiles its numba kernels.

numba compiles a kernel on its first call with a new type signature and keeps the machine
code in its disk cache (``cache=True``).  On a fresh install the
first coupled step of a scene therefore spends minutes in LLVM (docs/performance.md lists
the kernels and their compile times).  Here:

* :class:`CompileLog` listens to numba's ``numba:compile`` events, which numba raises only
  when it really compiles (a signature found in the disk cache raises none).  Its first
  event calls a callback; :func:`compile_notice` is the one a run installs, printing one
  line on stderr before the compilation starts.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TextIO

from numba.core import event as _event

#: Seconds the first coupled step of the bundled default scene spends compiling from an
#: empty cache on the 2-core machine of docs/performance.md: the "~N s" of the notice.
COMPILE_ESTIMATE_S = 170


def _kernel_name(dispatcher: Any) -> str:
    """``module.qualname`` of the Python function a numba dispatcher compiles."""
    fn = getattr(dispatcher, "py_func", dispatcher)
    qualname = getattr(fn, "__qualname__", None)
    if qualname is None:
        return repr(dispatcher)
    return f"{fn.__module__}.{qualname}"


class CompileLog(_event.Listener):
    """The numba compilations seen while installed (:func:`compile_log`).

    ``records`` holds ``(kernel, seconds, own_seconds, depth)`` per compiled signature, in
    the order they finished: ``seconds`` includes the kernels it called that were compiled
    inside it (``depth`` > 0 for those), ``own_seconds`` does not.  ``on_first()`` runs
    just before the first compilation starts.
    """

    def __init__(self, on_first: Callable[[], None] | None = None) -> None:
        self.on_first = on_first
        self.records: list[tuple[str, float, float, int]] = []
        self._stack: list[list[Any]] = []

    def on_start(self, event: Any) -> None:
        if self.on_first is not None:
            first, self.on_first = self.on_first, None
            first()
        self._stack.append([_kernel_name(event.data["dispatcher"]), time.perf_counter(), 0.0])

    def on_end(self, event: Any) -> None:
        name, t0, inner = self._stack.pop()
        seconds = time.perf_counter() - t0
        if self._stack:
            self._stack[-1][2] += seconds
        self.records.append((name, seconds, seconds - inner, len(self._stack)))

    @property
    def seconds(self) -> float:
        """Wall time spent compiling (the outermost compilations)."""
        return sum(r[1] for r in self.records if r[3] == 0)

    def table(self) -> list[tuple[str, int, float]]:
        """``(kernel, signatures compiled, own seconds)``, longest first."""
        out: dict[str, list[float]] = {}
        for name, _s, own, _d in self.records:
            n_s = out.setdefault(name, [0, 0.0])
            n_s[0] += 1
            n_s[1] += own
        return sorted(((k, int(n), s) for k, (n, s) in out.items()), key=lambda r: -r[2])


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


def compile_notice(stream: TextIO | None = None) -> Callable[[], None]:
    """A :class:`CompileLog` callback printing the one-line notice of a first compile
    (through tqdm, so that a progress bar on the same stream stays intact)."""
    def notice() -> None:
        from tqdm import tqdm

        tqdm.write(f"emlbdem: compiling kernels for this machine, once: ~{COMPILE_ESTIMATE_S} s"
                   "", file=stream or sys.stderr)
    return notice
