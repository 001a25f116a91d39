"""Check a LIGGGHTS deck in a child process before the in-process engine reads it.

A LIGGGHTS ``ERROR`` ends the whole process (``exit(1)``/``MPI_Abort``; no Python
exception, no ``atexit``; see :mod:`coupling.liggghts`).  A deck that may be wrong is
therefore first run by the standalone binary ``/usr/bin/liggghts`` in a child process,
in a temporary directory and with a timeout; an ``ERROR`` line in its screen/log output
becomes a :class:`LiggghtsDeckError` in the caller, which stays alive.

Variables reach the deck as ``-var name value`` (index variables, which a deck's own
``variable name index default`` line then leaves unchanged); :func:`format_variables`
turns Python values into the exact strings that both this check and
:meth:`coupling.liggghts.Liggghts.file` send, so both read identical numbers.

This module is pure Python (no ``ctypes``).
"""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import tempfile
from collections.abc import Mapping
from pathlib import Path

from lbm.arguments import integer, real

#: The standalone LIGGGHTS binary of Debian's ``liggghts`` package.
DEFAULT_BINARY = "/usr/bin/liggghts"

#: Driver deck: ``include ${emlbdem_deck}`` then ``run ${emlbdem_check_steps}``.
CHECK_DRIVER = Path(__file__).resolve().parent.parent / "liggghts_inputs" / "check_driver.in"

_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
# A string value is one LIGGGHTS word: no whitespace, quotes, '$', '#', '&', braces.
_WORD_RE = re.compile(r"^[A-Za-z0-9_.+\-/:=,@%]+$")
#: Variable names the drivers of this project use themselves.
RESERVED_PREFIX = "emlbdem_"

VariableValue = int | float | str | os.PathLike


class LiggghtsDeckError(RuntimeError):
    """A LIGGGHTS deck failed in the child process (``ERROR`` line, crash or timeout).

    Attributes
    ----------
    error_line : str
        The first ``ERROR`` line (empty when the child crashed without one).
    log_path : pathlib.Path
        The child's screen output, kept for inspection.
    """

    def __init__(self, message: str, error_line: str, log_path: Path) -> None:
        super().__init__(message)
        self.error_line = error_line
        self.log_path = log_path


def format_value(name: str, value: VariableValue) -> str:
    """The LIGGGHTS text of one variable value.

    Parameters
    ----------
    name : str
        Variable name (for the error message only).
    value : int, float, str or path-like
        Integers verbatim, floats with 17 significant digits (round-trip exact),
        strings and paths as one word.

    Raises
    ------
    TypeError
        For booleans and other types.
    ValueError
        For non-finite floats and strings that are not a single safe word.
    """
    if isinstance(value, bool):
        raise TypeError(f"variable {name!r}: booleans are not allowed (pass 0 or 1), "
                        f"got {value!r}")
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"variable {name!r}: must be finite, got {value!r}")
        return format(value, ".17g")
    if isinstance(value, os.PathLike):
        value = os.fspath(value)
    if isinstance(value, str):
        if not _WORD_RE.match(value):
            raise ValueError(
                f"variable {name!r}: a string value must be one word of letters, digits "
                f"and _.+-/:=,@% (no spaces, quotes, $, #, &, braces), got {value!r}")
        return value
    raise TypeError(f"variable {name!r}: expected int, float, str or path, "
                    f"got {type(value).__name__}")


def format_variables(variables: Mapping[str, VariableValue] | None,
                     *, allow_reserved: bool = False) -> dict[str, str]:
    """Validate variable names and values; return ``{name: text}``.

    Raises
    ------
    TypeError, ValueError
        For a non-mapping, a bad name, a reserved name (prefix ``emlbdem_``) or a bad value.
    """
    if variables is None:
        return {}
    if not isinstance(variables, Mapping):
        raise TypeError(f"variables must be a mapping name -> value, "
                        f"got {type(variables).__name__}")
    out: dict[str, str] = {}
    for name, value in variables.items():
        if not isinstance(name, str) or not _NAME_RE.match(name):
            raise ValueError(f"variable name must match [A-Za-z_][A-Za-z0-9_]*, got {name!r}")
        if name.startswith(RESERVED_PREFIX) and not allow_reserved:
            raise ValueError(f"variable name {name!r}: the prefix {RESERVED_PREFIX!r} is "
                             f"reserved for the project's driver decks")
        out[name] = format_value(name, value)
    return out


def _deck_path(path: str | os.PathLike) -> Path:
    deck = Path(path).resolve()
    if not deck.is_file():
        raise FileNotFoundError(f"LIGGGHTS deck not found: {deck}")
    if not _WORD_RE.match(str(deck)):
        raise ValueError(f"deck path must be one word (no spaces or special characters), "
                         f"got {str(deck)!r}")
    return deck


#: Prefixes of the variables ``mpirun`` gives its ranks (Open MPI, PMIx, PMI).
_RANK_VARIABLE_PREFIXES = ("OMPI_COMM_", "OMPI_MCA_", "OMPI_FIRST_", "OMPI_APP_",
                           "OMPI_UNIVERSE_", "OMPI_FILE_", "OMPI_NUM_", "OMPI_COMMAND",
                           "OMPI_ARGV", "PMIX_", "PMI_", "ORTE_")


def serial_environment(environ: dict[str, str] | None = None) -> dict[str, str]:
    """The environment for a serial child process (the standalone ``liggghts`` binary of
    :func:`check_deck` and of the fracture packing) started from a rank of an ``mpirun``
    job: ``environ`` (default ``os.environ``) without the variables that tie a process to
    the job, so the child's ``MPI_Init`` starts a job of its own instead of failing to
    join the parent's.  Unchanged outside ``mpirun``.
    """
    environ = dict(os.environ if environ is None else environ)
    if not any(k in environ for k in ("OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_RANK")):
        return environ
    return {k: v for k, v in environ.items() if not k.startswith(_RANK_VARIABLE_PREFIXES)}


def check_deck(path: str | os.PathLike, variables: Mapping[str, VariableValue] | None = None,
               *, run_steps: int = 0, timeout_s: float = 60.0, cwd: str | os.PathLike | None = None,
               binary: str = DEFAULT_BINARY) -> None:
    """Run a deck with the standalone binary in a child process; raise on any error.

    The child reads ``check_driver.in``: ``include <deck>`` followed by
    ``run <run_steps>`` (``run 0`` by default, so that errors found at setup, such as
    a mesh outside the box, are caught as well).

    Parameters
    ----------
    path : path-like
        The deck.
    variables : mapping, optional
        ``name -> value`` as for :meth:`coupling.liggghts.Liggghts.file`.
    run_steps : int
        Steps of the check run (>= 0).
    timeout_s : float
        Wall-clock limit of the child, s (> 0).
    cwd : path-like, optional
        Working directory of the child (for decks that read files by relative path);
        a fresh temporary directory by default.
    binary : str
        The LIGGGHTS executable.

    Raises
    ------
    LiggghtsDeckError
        The message holds the ``ERROR`` line, the end of the output and the path of
        the kept output file (or says the child crashed or timed out).
    FileNotFoundError
        Deck or binary missing.
    TypeError, ValueError
        Bad arguments, before anything runs.
    """
    deck = _deck_path(path)
    texts = format_variables(variables)
    run_steps = integer("run_steps", run_steps, ge=0)
    timeout_s = real("timeout_s", timeout_s, gt=0)
    exe = shutil.which(binary)
    if exe is None:
        raise FileNotFoundError(f"LIGGGHTS binary {binary!r} not found; install it with "
                                f"`apt-get install liggghts libliggghts-dev`")
    workdir = Path(tempfile.mkdtemp(prefix="emlbdem-deck-check-"))
    screen = workdir / "screen.txt"
    argv = [exe, "-in", str(CHECK_DRIVER), "-var", "emlbdem_deck", str(deck),
            "-var", "emlbdem_check_steps", str(run_steps)]
    for name, text in texts.items():
        argv += ["-var", name, text]
    argv += ["-screen", str(screen), "-log", str(workdir / "log.liggghts"), "-echo", "screen"]
    try:
        proc = subprocess.run(argv, cwd=str(cwd) if cwd is not None else str(workdir),
                              capture_output=True, text=True, timeout=timeout_s, check=False,
                              env=serial_environment())
    except subprocess.TimeoutExpired:
        raise LiggghtsDeckError(f"LIGGGHTS deck {deck} did not finish within {timeout_s} s "
                                f"(output kept in {screen})", "", screen) from None
    text = screen.read_text(errors="replace") if screen.exists() else ""
    text += proc.stdout + proc.stderr
    lines = text.splitlines()
    errors = [ln.strip() for ln in lines if ln.lstrip().startswith("ERROR")]
    if errors or proc.returncode != 0:
        first = errors[0] if errors else ""
        excerpt = "\n".join(lines[-15:])
        head = first or f"LIGGGHTS exited with status {proc.returncode} and no ERROR line"
        raise LiggghtsDeckError(f"{head}\n--- deck {deck}; end of output ---\n{excerpt}\n"
                                f"--- full output: {screen}", first, screen)
    shutil.rmtree(workdir, ignore_errors=True)
