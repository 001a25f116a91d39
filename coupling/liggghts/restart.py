"""LIGGGHTS restart files that continue a run bit for bit, and the ``ERROR`` of a log.

A checkpoint of a coupled run (:mod:`coupling.checkpointing`) keeps LIGGGHTS' own state
in a LIGGGHTS restart file (``write_restart`` / ``read_restart``): positions, velocities,
angular velocities, image flags, and the per-atom data of the fixes that store it --
above all the tangential contact history of particle pairs, plane walls and mesh walls,
which nothing else can read or set.  Two things the next step depends on are not in it:

* the per-atom total force and torque of the last step (``f``, ``torque``), which the
  first half-kick of a ``run N pre no`` chunk uses (:mod:`coupling.liggghts`);
* the external force and torque held in ``couple/lb/onetoone``'s ``dragforce`` and
  ``hdtorque``, which :meth:`Liggghts.set_external` updates by adding F_new - F_old;
* the wrapper's wall-sampling fixes (their period): creating one later costs a setup,
  which would recompute ``f`` without the held external force.

:func:`write_restart` returns them (the arrays by atom id) with the restart file, and
:func:`resume_forces` puts them back into an instance built from that file.

``write_restart`` moves atoms back into a periodic box and rebuilds the ghost atoms, so
the writing instance needs a setup (``run 0``) afterwards, which also rebuilds the
neighbour lists; :func:`write_restart` does it and then puts ``f`` and ``torque`` back.
The instance that reads the file makes the same setup at the same step, so the two go
on identically (bit for bit, contacts included).  While particles touch, a neighbour-
list rebuild at a step where LIGGGHTS would not have rebuilt changes the order in which
contact forces are summed and when it rebuilds next: a run that wrote a restart file at
step N and one that did not differ by round-off, which contacts amplify (measured, 75
spheres piled on the floor of ``box.in``, restart after chunk 20 of 50 steps: equal to
chunk 22, then 1.4e-8 of a diameter at chunk 23 and 1.8e-4 at chunk 39).  Without
contacts the rebuild changes nothing, except that in a periodic box it moves a particle
that has crossed the seam back into the box earlier (round-off in its position).

Over MPI (:class:`~coupling.liggghts.Liggghts` with a communicator) ``write_restart`` is
collective and LIGGGHTS' first rank writes the one file; the force state is gathered by
id (every rank gets every atom's rows) and written back into the atoms each rank owns.
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from coupling.liggghts.engine import Liggghts

#: Characters of a path LIGGGHTS can take as one unquoted word.
SAFE_PATH_RE = re.compile(r"^[A-Za-z0-9_./+-]+$")
#: The per-atom arrays :func:`write_restart` returns besides the restart file (by id).
FORCE_STATE = ("f", "torque", "dragforce", "hdtorque")
#: The sampling state it returns too: the period of the wall-mean fix (0: none) and
#: whether the per-step wall trace is on (0 / 1).
SAMPLING_STATE = ("wall_mean_period", "wall_trace")


def last_error(log_path: str | os.PathLike[str]) -> str | None:
    """The last ``ERROR`` line of a LIGGGHTS log (stripped), or None (no such line, no log)."""
    try:
        text = Path(log_path).read_bytes().decode(errors="replace")
    except OSError:
        return None
    errors = [ln.strip() for ln in text.splitlines() if ln.lstrip().startswith("ERROR")]
    return errors[-1] if errors else None


def _safe_path(path: Path) -> bool:
    return bool(SAFE_PATH_RE.match(str(path)))


def write_restart(dem: Liggghts, path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """Write a restart file of ``dem`` at ``path`` (fsynced) and keep ``dem`` on course.

    Returns
    -------
    dict
        :data:`FORCE_STATE` arrays, shape (natoms, 3), rows in atom-id order (every atom,
        on every rank over MPI), and the
        :data:`SAMPLING_STATE` numbers (0-d int arrays): what :func:`resume_forces` needs
        besides the file.
    """
    from coupling.lifecycle import fsync_file

    target = Path(path).resolve()
    state = {name: dem.gather_by_id(name) for name in FORCE_STATE}
    state["wall_mean_period"] = np.array(dem._mean_period)
    state["wall_trace"] = np.array(int(dem._trace_path is not None))
    first = dem.rank == 0  # the rank LIGGGHTS writes the file on
    tmp_dir = None
    written = target
    if not _safe_path(target):  # LIGGGHTS takes the path as one unquoted word
        name = tempfile.mkdtemp(prefix="emlbdem-restart-") if first else ""
        tmp_dir = Path(name if dem.comm is None else dem.comm.bcast(name, root=0))
        written = tmp_dir / "liggghts.restart"
    try:
        dem._send(f"write_restart {written}")
        problem = None
        if first:
            if not written.is_file():
                problem = f"LIGGGHTS wrote no restart file {written} (log: {dem.log_path})"
            else:
                if tmp_dir is not None:
                    shutil.copyfile(written, target)
                fsync_file(target)
        if dem.comm is not None:
            problem = dem.comm.bcast(problem, root=0)
        if problem is not None:
            raise RuntimeError(problem)
    finally:
        if tmp_dir is not None and first:
            shutil.rmtree(tmp_dir, ignore_errors=True)
    dem._setup()
    if dem.natoms != state["f"].shape[0]:
        raise RuntimeError(f"LIGGGHTS holds {dem.natoms} atoms after write_restart, "
                           f"{state['f'].shape[0]} before (log: {dem.log_path})")
    dem.scatter_by_id("f", state["f"])
    dem.scatter_by_id("torque", state["torque"])
    return state


def restart_variables(path: str | os.PathLike[str]) -> tuple[dict[str, object], Path | None]:
    """The deck variables that make a bundled deck read the restart file ``path``
    (``from_restart = 1``, ``restart_file``), and a temporary copy to delete after the
    deck was read (None when ``path`` itself can be given to LIGGGHTS)."""
    source = Path(path).resolve()
    if not source.is_file():
        raise FileNotFoundError(f"LIGGGHTS restart file not found: {source}")
    if _safe_path(source):
        return {"from_restart": 1, "restart_file": str(source)}, None
    fd, name = tempfile.mkstemp(prefix="emlbdem-restart-", suffix=".restart")
    os.close(fd)
    shutil.copyfile(source, name)
    return {"from_restart": 1, "restart_file": name}, Path(name)


def resume_forces(dem: Liggghts, state: dict[str, np.ndarray]) -> None:
    """Put the force state of :func:`write_restart` into an instance read from its file.

    Call it after every command and just before the first run: the wall-sampling fixes
    are created as they were, then a setup, then the arrays are written.

    Raises
    ------
    ValueError
        An array missing or not of shape (natoms, 3); sampling without declared walls.
    """
    n = dem.natoms
    for name in FORCE_STATE:
        arr = state.get(name)
        if arr is None or np.shape(arr) != (n, 3):
            raise ValueError(f"force state {name!r} must have shape ({n}, 3), got "
                             f"{None if arr is None else np.shape(arr)}")
    period = int(state.get("wall_mean_period", 0))
    trace = bool(int(state.get("wall_trace", 0)))
    if (period or trace) and not dem._wall_values:
        raise ValueError("the force state samples walls, but this instance declares none")
    if period and dem._mean_period != period:
        dem._start_mean(period)
    if trace and dem._trace_path is None:
        dem._start_trace()
    dem._setup()
    for name in FORCE_STATE:
        dem.scatter_by_id(name, state[name])
