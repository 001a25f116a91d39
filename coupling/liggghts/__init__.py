"""In-process LIGGGHTS 3.8 DEM engine, driven through its C library with ``ctypes``.

:class:`Liggghts` (:mod:`coupling.liggghts.engine`) is the engine: decks, commands,
particles, external forces, runs and wall forces.  :mod:`coupling.liggghts.library` is its
``ctypes`` binding and per-atom array views, the only module of the project that imports
:mod:`ctypes`; :mod:`coupling.liggghts.spheres` checks many spheres and writes the data
files that insert them at once.  The facts they are built on (measured with Debian's
LIGGGHTS 3.8.0):

* ``libliggghts.so.3`` exports only the old LAMMPS C API (``lammps_open_no_mpi``,
  ``lammps_command``, ``lammps_file``, ``lammps_extract_*``, ``lammps_free``, ...).
* A LIGGGHTS ``ERROR`` calls ``exit()``: the Python process ends with no exception.
  Every parameter this wrapper sends is validated in Python first; decks that may be
  wrong are checked in a child process by :func:`coupling.deck_check.check_deck`.  For
  an ``ERROR`` that still happens, each open instance's exit handler
  (:func:`coupling.lifecycle.on_process_exit`) prints the ``ERROR`` line of its log on
  stderr.  Errors LIGGGHTS raises on one process only (``error->one``: "Neighbor list
  overflow", "Too many neighbor bins") end the process through ``MPI_Abort``, which
  runs no exit handler and writes only to the screen (``/dev/null``): those end with
  exit status 1 and no message.
* :mod:`coupling.liggghts.restart`: restart files (``write_restart`` / ``read_restart``
  through the bundled decks' ``from_restart`` variable) that continue a run bit for
  bit, contact history included.
* Output is silenced with ``-screen /dev/null -log <file> -echo none`` (``-screen
  none`` segfaults with STL meshes); :attr:`Liggghts.log_path` keeps the log.

Per-atom arrays and the nmax/nlocal pitfall
-------------------------------------------
LIGGGHTS allocates per-atom arrays with ``nmax >= nlocal`` rows; only the first
``nlocal`` are atoms.  The ``double**`` arrays (``x``, ``v``, ``f``, ``omega``,
``torque``) are contiguous row blocks, so a zero-copy ``(nlocal, 3)`` NumPy view of the
first row's buffer is exact (the wrapper checks that the last row lies where
contiguity says).  Inserting atoms past ``nmax`` reallocates *every* array: views taken
before are then dangling.  The wrapper re-validates its pointers and ``nlocal`` after
every run and command (a few microseconds) and hands out fresh views; **do not keep a
view across** :meth:`Liggghts.run`, :meth:`Liggghts.command` or
:meth:`Liggghts.add_sphere`.  Local order is not id order in general: use
:meth:`Liggghts.positions_by_id` etc., which return rows sorted by atom id.

Exact external force and torque (``fix couple/lb/onetoone``)
-----------------------------------------------------------
The fix owns the per-atom arrays ``dragforce`` and ``hdtorque`` and adds them to ``f``
and ``torque`` in ``post_force``.  It has no ``setup()``, so a run that starts with a
setup (``pre yes``) would miss the external force in the first half-kick.  The wrapper
therefore (i) does ``run 0`` (a setup) whenever a command may have changed the system,
then adds the held external force to ``f``/``torque`` itself, (ii) advances with
``run N pre no post no`` only, and (iii) when the external force changes from F_old to
F_new between chunks, writes F_new into ``dragforce`` and adds F_new - F_old to ``f``
(the first half-kick of a ``pre no`` chunk uses the previous step's ``f``).  The
impulse of a force held over a chunk of N steps is then exactly F N dt.

Wall forces without per-step Python calls
-----------------------------------------
:meth:`Liggghts.run` with ``walls="mean"`` lets LIGGGHTS average the wall forces: one
``compute reduce sum`` over the plane walls' per-atom ``force_<id>`` plus the meshes'
``fix mesh/surface/stress`` global vectors, averaged by ``fix ave/time 1 p p`` and read
with ``lammps_extract_fix`` once per ``p`` steps.  ave/time averages windows that end
on multiples of ``p``, so ``p`` must divide the chunk's start step and length: ``p =
gcd(start, n)``, which is ``n`` for equal chunks from step 0.  ``walls="trace"`` adds a
``fix print`` of every step's values with ``%.20g`` (exact) into a file read back after
the chunk.  The mean equals the mean of the per-step forces to rounding, and the
sampling fixes leave the trajectory bitwise unchanged.
"""

from coupling.liggghts.engine import BOX_WALLS, COUPLING_FIX_ID, Liggghts, WallMode
from coupling.liggghts.library import (
    DEFAULT_LIBRARY,
    LIBRARY_ENV,
    LiggghtsNotFoundError,
    find_library,
)

__all__ = [
    "BOX_WALLS",
    "COUPLING_FIX_ID",
    "DEFAULT_LIBRARY",
    "LIBRARY_ENV",
    "Liggghts",
    "LiggghtsNotFoundError",
    "WallMode",
    "find_library",
]
