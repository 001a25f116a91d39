"""How a run process starts, stops and ends: signals, exit hooks, atomic files, threads.

Signals
    :class:`DeferredStop` turns SIGINT and SIGTERM into a request that the coupled driver
    reads at the end of each coupled step (it then writes a checkpoint and ends the run
    as ``interrupted``); :func:`signals_raise` turns them into an :class:`Interrupted`
    exception at once, for the parts of a command before the stepping loop.  Exit status
    of an interrupted command: 128 + the signal number (:data:`EXIT_STATUS`: 130 for
    SIGINT, 143 for SIGTERM), as a shell reports a process ended by that signal.

LIGGGHTS' ``exit()``
    A LIGGGHTS ``ERROR`` calls the C library's ``exit(1)``: no Python exception, no
    ``finally``.  :func:`on_process_exit` registers a Python callable that then still
    runs (through glibc's ``on_exit``, :func:`coupling.liggghts.library.call_on_exit`),
    with the interpreter alive: the engine prints the ``ERROR`` line of its log, the
    driver marks its HDF5 file and ``summary.json`` ``failed``.  The same C hook would run
    after a normal interpreter shutdown, when Python can no longer be entered (that
    crashes the process), so at the normal end of a process that armed it an ``atexit``
    callback makes the C library end the process with ``_exit(status)`` just after
    Python has shut down (:func:`coupling.liggghts.library.skip_exit_handlers`): the
    status is kept, the C-level exit handlers of other libraries are skipped (HDF5
    closes its files at interpreter shutdown already).

Atomic files
    :func:`atomic_write_bytes` / :func:`atomic_write_text` write to a temporary name in
    the target's folder, fsync, rename and fsync the folder: a reader (or a run killed
    mid-write) sees the old file or the new one, never a part.

Threads
    :func:`busy_cores` and :func:`default_threads` pick numba's thread count for a run
    from the cores this process may use (``os.sched_getaffinity``) and how many of them
    are busy (the one-minute load average); :func:`oversubscription_warning` says when
    more threads would run than there are cores (OpenMP threads spin: such runs slow
    down many times, see :mod:`lbm.threadlayer`).

Test hook
    :data:`TEST_HOOK_ENV` (``EMLBDEM_TEST_STEP_ACTION``), for the test suite only: the
    coupled driver, after coupled step ``N``, sends itself a signal (``N:SIGINT``,
    ``N:SIGTERM``, ``N:SIGKILL``) or sends LIGGGHTS one raw command (``N:liggghts:CMD``,
    to reach a LIGGGHTS ``ERROR``), so that tests interrupt and kill real runs at a
    known step.  :func:`step_hook` parses it.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import signal
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from types import FrameType
from typing import Self

#: The signals that stop a run gracefully.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: Exit status of a command ended by each stop signal (128 + the signal number).
EXIT_STATUS = {sig: 128 + int(sig) for sig in STOP_SIGNALS}
#: Environment variable of the test-only step hook (see the module docstring).
TEST_HOOK_ENV = "EMLBDEM_TEST_STEP_ACTION"


def signal_name(signum: int) -> str:
    """``"SIGINT"`` etc. for a signal number."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


class Interrupted(KeyboardInterrupt):
    """A stop signal (SIGINT, SIGTERM) arrived where the work cannot stop gracefully.

    A :class:`KeyboardInterrupt`, so that ``except Exception`` does not swallow it.

    Attributes
    ----------
    signum : the signal number.
    exit_status : 128 + ``signum``.
    """

    def __init__(self, signum: int, message: str | None = None) -> None:
        self.signum = int(signum)
        self.exit_status = 128 + self.signum
        super().__init__(message or f"interrupted by {signal_name(signum)}")

    @property
    def signal_name(self) -> str:
        """``"SIGINT"`` or ``"SIGTERM"``."""
        return signal_name(self.signum)


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextlib.contextmanager
def signals_raise() -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM raise :class:`Interrupted` at once.

    Outside the main thread (where Python cannot install signal handlers) it does nothing.
    """
    if not _in_main_thread():
        yield
        return

    def handler(signum: int, frame: FrameType | None) -> None:
        raise Interrupted(signum)

    previous = {sig: signal.signal(sig, handler) for sig in STOP_SIGNALS}
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


class DeferredStop:
    """Within ``with DeferredStop() as stop:``, SIGINT and SIGTERM only set :attr:`signum`.

    The code in the block polls :attr:`requested` at points where it can stop with
    everything saved.  Signals after the first are noted on stderr and otherwise
    ignored (the stop under way writes one checkpoint and ends).  Outside the main
    thread nothing is installed and :attr:`requested` stays False.
    """

    def __init__(self) -> None:
        self.signum: int | None = None
        self._previous: dict[int, object] = {}

    @property
    def requested(self) -> bool:
        """Whether a stop signal arrived."""
        return self.signum is not None

    @property
    def name(self) -> str | None:
        """Name of the first signal received, or None."""
        return None if self.signum is None else signal_name(self.signum)

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        if self.signum is None:
            self.signum = signum
            return
        os.write(2, (f"emlbdem: {signal_name(signum)} received while stopping after "
                     f"{signal_name(self.signum)}; the checkpoint is being written, the run "
                     "ends in a moment\n").encode())

    def __enter__(self) -> Self:
        if _in_main_thread():
            self._previous = {sig: signal.signal(sig, self._handler) for sig in STOP_SIGNALS}
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._previous.items():
            signal.signal(sig, old)  # type: ignore[arg-type]
        self._previous = {}


# --------------------------------------------------------------------------- exit hooks

_exit_handlers: dict[int, Callable[[int], None]] = {}
_next_token = 0
_armed = False
_dispatched = False


def _dispatch(status: int) -> None:
    """Run every registered exit handler (C ``exit()`` inside a library), once; never
    raises."""
    global _dispatched
    if _dispatched:
        return
    _dispatched = True
    for handler in list(_exit_handlers.values()):
        try:
            handler(int(status))
        except BaseException as exc:  # noqa: BLE001 - nothing may escape into C
            with contextlib.suppress(BaseException):
                os.write(2, f"emlbdem: an exit handler failed: {type(exc).__name__}: "
                            f"{exc}\n".encode())
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(BaseException):
            stream.flush()


def on_process_exit(handler: Callable[[int], None], *, before_libraries: bool = False) -> int:
    """Run ``handler(status)`` if a C library ends the process with ``exit(status)``.

    Returns a token for :func:`remove_exit_handler`.  The handler runs with the
    interpreter alive but from inside the C call that exits: it must be quick, must not
    start new LIGGGHTS calls, and anything it raises is reported on stderr and dropped.
    Handlers run in the order they were registered.  It does not run at a normal end
    of the Python process (see the module docstring).

    The C library runs its exit handlers in the reverse order of their registration,
    and HDF5 closes itself in one.  ``before_libraries=True`` hands the C library one
    more callback (the first of them to run does the work, the others nothing), so that
    the handlers run before any library that registered an exit handler until now shuts
    down, e.g. while an HDF5 file opened before this call can still be written.
    """
    global _next_token, _armed
    if not callable(handler):
        raise TypeError(f"handler must be callable, got {type(handler).__name__}")
    from coupling.liggghts.library import call_on_exit, skip_exit_handlers

    if before_libraries or not _armed:
        call_on_exit(_dispatch)
    if not _armed:
        atexit.register(skip_exit_handlers)
        _armed = True
    _next_token += 1
    _exit_handlers[_next_token] = handler
    return _next_token


def remove_exit_handler(token: int) -> None:
    """Forget a handler registered by :func:`on_process_exit` (unknown tokens are ignored)."""
    _exit_handlers.pop(token, None)


# --------------------------------------------------------------------------- atomic files

def fsync_dir(path: str | os.PathLike[str]) -> None:
    """fsync a folder (makes a rename in it durable); folders that cannot be opened are
    left alone."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def fsync_file(path: str | os.PathLike[str]) -> None:
    """fsync a file written by someone else (e.g. LIGGGHTS' ``write_restart``)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(path: str | os.PathLike[str], write: Callable[[object], None]) -> Path:
    """Write ``path`` atomically: ``write(binary_file)`` fills a temporary file in the
    same folder, which is fsynced and renamed onto ``path``; on any error the
    temporary file is removed and ``path`` is left as it was."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    fsync_dir(target.parent)
    return target


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_write`)."""
    return atomic_write(path, lambda fh: fh.write(data))  # type: ignore[attr-defined]


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically (:func:`atomic_write`)."""
    return atomic_write_bytes(path, text.encode("utf-8"))


# --------------------------------------------------------------------------- threads

def usable_cores() -> int:
    """Cores this process may run on (``os.sched_getaffinity``, else ``os.cpu_count``)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def busy_cores(cores: int | None = None) -> int:
    """Cores already busy: the one-minute load average, rounded, at most ``cores``."""
    n = usable_cores() if cores is None else cores
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):
        return 0
    return min(n, max(0, round(load)))


def default_threads(limit: int | None = None) -> int:
    """The cores not already busy (at least 1, at most ``limit``)."""
    cores = usable_cores()
    free = max(1, cores - busy_cores(cores))
    return free if limit is None else max(1, min(free, limit))


def oversubscription_warning(threads: int) -> str | None:
    """A warning when ``threads`` more threads would oversubscribe the machine, or None."""
    cores = usable_cores()
    busy = busy_cores(cores)
    if busy + threads <= cores:
        return None
    free = max(1, cores - busy)
    advice = (f"use --threads {free}" if free < threads
              else "other processes keep every core busy; run fewer at once")
    return (f"{threads} thread{'s' if threads != 1 else ''} on {cores} usable core"
            f"{'s' if cores != 1 else ''} of which {busy} are busy (one-minute load "
            f"average): more threads than cores; spinning OpenMP threads can slow every "
            f"run on the machine many times ({advice})")


# --------------------------------------------------------------------------- test hook

def step_hook(environ: dict[str, str] | None = None) -> tuple[int, str] | None:
    """The :data:`TEST_HOOK_ENV` action ``(step, action)``, or None when unset.

    Raises
    ------
    ValueError
        A value that is not ``N:ACTION`` with N >= 1 and a known action.
    """
    text = (os.environ if environ is None else environ).get(TEST_HOOK_ENV)
    if not text:
        return None
    step_text, _, action = text.partition(":")
    try:
        step = int(step_text)
    except ValueError:
        step = 0
    known = action in ("SIGINT", "SIGTERM", "SIGKILL") or (
        action.startswith("liggghts:") and action[len("liggghts:"):].strip())
    if step < 1 or not known:
        raise ValueError(f"{TEST_HOOK_ENV} must be N:SIGINT, N:SIGTERM, N:SIGKILL or "
                         f"N:liggghts:COMMAND with N >= 1, got {text!r}")
    return step, action
