"""The ``emlbdem validate`` and ``emlbdem bench`` commands.

Validations against published references: DEM contacts (:mod:`~coupling.checks.dem`, with the
LAMMPS cross-check :mod:`~coupling.checks.lammps`), electromagnetic point charges
(:mod:`~coupling.checks.em`), IMB drag (:mod:`~coupling.checks.imb`), the oscillating sphere
(:mod:`~coupling.checks.oscillating`) and the settling sphere of ten Cate et al. (2002) through
the coupled driver (:mod:`~coupling.checks.settling`).  Benchmarks: the plain LBM step
(:mod:`~coupling.checks.bench_lbm`), the IMB step (:mod:`~coupling.checks.bench_imb`) and the
coupled scenes (:mod:`~coupling.checks.bench_coupled`).

Checks import the model and its analytic solutions (:mod:`lbm.analytic`); the model never
imports a check.
"""

import json as _json
import re as _re
from typing import Any as _Any

#: A terminal control sequence (CSI), such as the colour reset ``ESC [ 0 m``.
_ANSI_ESCAPE = _re.compile(r"\x1b\[[0-9;?]*[ -/]*[@-~]")


def child_json(stdout: str, what: str) -> _Any:
    """The last JSON line a child process printed.

    Checks that run a child (a LAMMPS deck, ``mpirun``) read the one JSON line it prints.
    Terminal escape codes are dropped first, and lines not starting with ``{`` or ``[``
    are not ours: with colorama installed, numba's error highlighting writes a reset code
    to stdout when a process exits, and under ``mpirun`` another rank's may land before
    rank 0's line.

    Parameters
    ----------
    stdout : str
        Everything the child wrote to standard output.
    what : str
        The child's command line, for the error message.

    Raises
    ------
    RuntimeError
        When no line of ``stdout`` is a JSON object or array.
    """
    text = _ANSI_ESCAPE.sub("", stdout)
    lines = [line for line in text.splitlines() if line.startswith(("{", "["))]
    if not lines:
        raise RuntimeError(f"{what} printed no JSON line; its output ended with:\n"
                           f"{stdout[-3000:]}")
    return _json.loads(lines[-1])
