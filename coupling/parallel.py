"""LIGGGHTS 3.8 over an MPI communicator: its own domain decomposition, driven from mpi4py.

:class:`MpiLiggghts` opens one LIGGGHTS instance over an ``mpi4py`` communicator with the
library's ``lammps_open(argc, argv, MPI_Comm, void**)`` (the in-process engine
:class:`coupling.liggghts.Liggghts` opens with ``lammps_open_no_mpi``, a singleton).
Every rank of the communicator runs this code and sends the same commands; LIGGGHTS
splits the box into ``procx x procy x procz`` sub-domains (a deck with ``processors 1 1
*`` splits it along z only, into the planes of :func:`z_planes`) and each rank owns the
atoms whose centre lies in its sub-domain, ``lo <= x < hi``, plus ghost copies of its
neighbours' atoms within the cut-off.

Measured facts this module is built on (Debian 12, Open MPI 4.1.4):

* Debian's ``libliggghts.so.3`` links Open MPI's ``libmpi.so.40``: mpi4py must use the
  same MPI (:func:`import_mpi`) and the program be launched by Open MPI's ``mpirun``
  (``/usr/bin/mpirun.openmpi``); see ``docs/mpi-design.md``.  A from-source mpi4py
  build is no way round it where the interpreter's library folder holds PyPI's MPICH
  (``libmpi.so``): the build links that one even with ``MPICC`` set to Open MPI's.
* Open MPI's ``MPI_Comm`` is a pointer, MPICH's an ``int``: :func:`comm_handle` reads the
  C handle of an mpi4py communicator with the size mpi4py reports.
* Per-atom arrays hold the rank's ``nlocal`` owned atoms first, then ghosts; a LIGGGHTS
  ``ERROR`` on any rank calls ``MPI_Abort`` and ends every rank.

The library itself is found and loaded by :mod:`coupling.liggghts` (one ``ctypes.CDLL``
per path, with its argtypes); this module declares only the entry point it adds.
"""

from __future__ import annotations

import ctypes
import os
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Self

import numpy as np

from coupling.deck_check import VariableValue, format_variables
from coupling.liggghts.library import _load, find_library
from lbm.arguments import integer, real

#: Per-atom vector arrays :meth:`MpiLiggghts.owned` and :meth:`MpiLiggghts.gather_by_id` read.
VECTOR_ARRAYS = ("x", "v", "f", "omega", "torque")


def import_mpi(library: str | os.PathLike | None = None):
    """``mpi4py.MPI``, bound to the MPI library that LIGGGHTS links.

    Loads ``libliggghts.so.3`` (with ``RTLD_GLOBAL``, so its ``libmpi`` is in the
    process) before the first ``from mpi4py import MPI``: the binary mpi4py wheels
    (>= 4.1) bind to an MPI already loaded in the process, so they pick LIGGGHTS' Open
    MPI even where another MPI (e.g. PyPI's ``mpich``, which the test extra's ``lammps``
    needs) sits in the interpreter's library folder.  Call it before any other import
    of ``mpi4py.MPI``.

    Raises
    ------
    ImportError
        mpi4py is not installed (the ``mpi`` extra).
    RuntimeError
        mpi4py was bound to another MPI than LIGGGHTS' (imported before this call).
    """
    lib = _load(find_library(library))
    try:
        from mpi4py import MPI
    except ImportError as exc:  # the optional extra
        raise ImportError("coupling.parallel needs mpi4py (the `mpi` extra: pip install "
                          "'.[mpi]', see docs/mpi-design.md)") from exc
    version = MPI.Get_library_version().strip().splitlines()[0]
    # a data symbol of Open MPI's libmpi, found through LIGGGHTS' dependencies
    liggghts_open_mpi = hasattr(lib, "ompi_mpi_comm_world")
    if liggghts_open_mpi and not version.startswith("Open MPI"):
        raise RuntimeError(f"LIGGGHTS links Open MPI but mpi4py uses {version!r}: call "
                           "coupling.parallel.import_mpi() before any `from mpi4py import "
                           "MPI`, or set MPI4PY_MPIABI=openmpi, and launch with Open MPI's "
                           "mpirun (/usr/bin/mpirun.openmpi)")
    return MPI


def _mpi():
    return import_mpi()


def comm_ctype() -> type:
    """The ctypes type of the C ``MPI_Comm`` of the MPI that mpi4py was built against."""
    MPI = _mpi()
    return ctypes.c_int if MPI._sizeof(MPI.Comm) == ctypes.sizeof(ctypes.c_int) \
        else ctypes.c_void_p


def comm_handle(comm: object) -> ctypes._SimpleCData:
    """The C ``MPI_Comm`` handle of the mpi4py communicator ``comm``, as a ctypes value."""
    MPI = _mpi()
    if not isinstance(comm, MPI.Comm):
        raise TypeError(f"comm must be an mpi4py.MPI.Comm; got {type(comm).__name__}")
    return comm_ctype().from_address(MPI._addressof(comm))


def z_planes(zlo_m: float, zhi_m: float, n: int) -> np.ndarray:
    """The ``n + 1`` z planes of LIGGGHTS' uniform ``processors 1 1 n`` grid, m.

    ``sublo = boxlo + (boxhi - boxlo) * (r * 1.0 / n)`` for rank ``r`` (LIGGGHTS
    ``Comm::set_proc_grid``, ``Domain::set_local_box``) and the box top last: the same
    floating-point arithmetic, so the planes equal the instance's ``subzlo``/``subzhi``.
    """
    lo = real("zlo_m", zlo_m)
    hi = real("zhi_m", zhi_m, gt=lo)
    n = integer("n", n, ge=1)
    prd = hi - lo
    return np.array([lo + prd * (r * 1.0 / n) for r in range(n)] + [hi])


def lattice_planes(z_planes_m: Iterable[float], origin_z_m: float, dx_m: float) -> np.ndarray:
    """SI z planes in lattice units from the lattice's low face (see lbm.parallel.slab_bounds).

    Parameters
    ----------
    z_planes_m : the planes, m (e.g. :func:`z_planes` or :attr:`MpiLiggghts.z_planes`).
    origin_z_m : z of the lattice's low face, m (node ``k`` is centred at
        ``origin_z_m + (k + 1/2) dx_m``, :mod:`lbm`).
    dx_m : lattice spacing, m.
    """
    origin = real("origin_z_m", origin_z_m)
    dx = real("dx_m", dx_m, gt=0.0)
    return (np.asarray(list(z_planes_m), dtype=np.float64) - origin) / dx


class MpiLiggghts:
    """One LIGGGHTS instance over the ranks of an mpi4py communicator (SI units).

    Every rank of ``comm`` must construct it and make the same calls in the same order
    (each LIGGGHTS command is collective).

    Parameters
    ----------
    comm : ``mpi4py.MPI.Comm``, e.g. ``MPI.COMM_WORLD`` (or ``MPI.COMM_SELF`` for a
        single-rank instance inside an MPI program).
    log_path : path-like or None.  Each rank writes its own log: a ``{rank}`` in the
        path is replaced by the rank, else ``.<rank>`` is appended when ``comm`` has
        more than one rank.  Default: a temporary file per rank, deleted by
        :meth:`close` (kept if LIGGGHTS aborts, holding the message).
    library : path of ``libliggghts.so.3`` (default as :func:`coupling.liggghts.find_library`).
    """

    def __init__(self, comm: object, *, log_path: str | os.PathLike | None = None,
                 library: str | os.PathLike | None = None) -> None:
        handle_c = comm_handle(comm)
        self.comm = comm
        self.rank, self.size = comm.Get_rank(), comm.Get_size()
        self._lib = _load(find_library(library))
        vp, cp = ctypes.c_void_p, ctypes.c_char_p
        self._lib.lammps_open.argtypes = [ctypes.c_int, ctypes.POINTER(cp), comm_ctype(),
                                          ctypes.POINTER(vp)]
        self._lib.lammps_open.restype = None
        self._owns_log = log_path is None
        if log_path is None:
            fd, name = tempfile.mkstemp(prefix=f"emlbdem-liggghts-mpi{self.rank}-",
                                        suffix=".log")
            os.close(fd)
            path = Path(name)
        else:
            text = os.fspath(log_path)
            if "{rank}" in text:
                text = text.replace("{rank}", str(self.rank))
            elif self.size > 1:
                text = f"{text}.{self.rank}"
            path = Path(text)
        self.log_path = path.resolve()
        args = [b"emlbdem", b"-screen", b"/dev/null", b"-log", os.fsencode(self.log_path),
                b"-echo", b"none"]
        argv = (ctypes.c_char_p * len(args))(*args)
        handle = ctypes.c_void_p()
        self._lib.lammps_open(len(args), argv, handle_c, ctypes.byref(handle))
        if not handle.value:
            raise RuntimeError(f"lammps_open returned no instance (log: {self.log_path})")
        self._h: ctypes.c_void_p | None = handle

    # ------------------------------------------------------------------ lifetime
    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the instance on every rank (collective; idempotent)."""
        if self._h is None:
            return
        self._lib.lammps_close(self._h)
        self._h = None
        if self._owns_log:
            self.log_path.unlink(missing_ok=True)

    def _handle(self) -> ctypes.c_void_p:
        if self._h is None:
            raise RuntimeError("this MpiLiggghts instance is closed")
        return self._h

    # ------------------------------------------------------------------ commands
    def command(self, cmd: str) -> None:
        """Send one LIGGGHTS command (collective; must be valid: an ERROR aborts all ranks)."""
        if not isinstance(cmd, str):
            raise TypeError(f"command must be a str, got {type(cmd).__name__}")
        text = cmd.strip()
        if not text or "\n" in text or "\r" in text or "\0" in text:
            raise ValueError(f"command must be one non-empty line, got {cmd!r}")
        self._lib.lammps_command(self._handle(), text.encode())

    def file(self, path: str | os.PathLike,
             variables: Mapping[str, VariableValue] | None = None) -> None:
        """Define ``variables`` (``variable name index value``), then read the deck ``path``."""
        deck = Path(path).resolve()
        if not deck.is_file():
            raise FileNotFoundError(f"LIGGGHTS deck not found: {deck}")
        for name, text in format_variables(variables).items():
            self.command(f"variable {name} index {text}")
        self._lib.lammps_file(self._handle(), os.fsencode(deck))

    def run(self, nsteps: int) -> None:
        """``run nsteps`` (collective)."""
        n = integer("nsteps", nsteps, ge=0, le=2**31 - 1)
        self.command(f"run {n}")

    # ------------------------------------------------------------------ globals
    def _global(self, name: str, ctype: type) -> float | int:
        ptr = self._lib.lammps_extract_global(self._handle(), name.encode())
        if not ptr:
            raise RuntimeError(f"LIGGGHTS has no global {name!r}")
        return ctypes.cast(ptr, ctypes.POINTER(ctype))[0]

    @property
    def natoms(self) -> int:
        """Number of atoms in the whole system."""
        return int(self._lib.lammps_get_natoms(self._handle()))

    @property
    def nlocal(self) -> int:
        """Number of atoms this rank owns."""
        return int(self._global("nlocal", ctypes.c_int))

    @property
    def nghost(self) -> int:
        """Number of ghost atoms this rank holds (copies of its neighbours' atoms)."""
        return int(self._global("nghost", ctypes.c_int))

    @property
    def proc_grid(self) -> tuple[int, int, int]:
        """LIGGGHTS' processor grid ``(procx, procy, procz)`` (after the box exists)."""
        return tuple(int(self._global(f"proc{a}", ctypes.c_int)) for a in "xyz")  # type: ignore

    @property
    def box(self) -> np.ndarray:
        """Simulation box ``[[xlo, xhi], [ylo, yhi], [zlo, zhi]]``, m; shape (3, 2)."""
        return np.array([[self._global(f"box{a}{s}", ctypes.c_double) for s in ("lo", "hi")]
                         for a in "xyz"])

    @property
    def sub_domain(self) -> np.ndarray:
        """This rank's sub-domain ``[[xlo, xhi], [ylo, yhi], [zlo, zhi]]``, m; shape (3, 2)."""
        return np.array([[self._global(f"sub{a}{s}", ctypes.c_double) for s in ("lo", "hi")]
                         for a in "xyz"])

    @property
    def z_planes(self) -> np.ndarray:
        """Every rank's ``subzlo`` in rank order, then the last ``subzhi`` (collective), m.

        For a ``1 x 1 x comm.size`` grid in which rank ``r`` holds the ``r``-th sub-domain
        from the bottom (LIGGGHTS' default mapping): slab ``r`` of
        :class:`lbm.parallel.MpiLattice` is then the fluid of rank ``r``'s sub-domain.

        Raises
        ------
        RuntimeError
            The grid is not ``1 x 1 x comm.size``, or the ranks are not stacked in order.
        """
        grid = self.proc_grid
        if grid != (1, 1, self.size):
            raise RuntimeError(f"the processor grid is {grid}, not (1, 1, {self.size}): use "
                               "`processors 1 1 *` before the box is created")
        mine = (int(self._global("mylocz", ctypes.c_int)),) + tuple(self.sub_domain[2])
        rows = self.comm.allgather(mine)
        if [r[0] for r in rows] != list(range(self.size)):
            raise RuntimeError(f"rank r does not hold the r-th z sub-domain: mylocz by rank "
                               f"{[r[0] for r in rows]}")
        return np.array([r[1] for r in rows] + [rows[-1][2]])

    # ------------------------------------------------------------------ per-atom data
    def _rows(self, name: str, n: int) -> np.ndarray:
        """A copy of the first ``n`` rows of the ``double**`` per-atom array ``name``."""
        ptr = self._lib.lammps_extract_atom(self._handle(), name.encode())
        if not ptr or n == 0:
            return np.zeros((n, 3))
        rows = ctypes.cast(ptr, ctypes.POINTER(ctypes.c_void_p))
        first, last = int(rows[0] or 0), int(rows[n - 1] or 0)
        if not first or last != first + 3 * 8 * (n - 1):
            raise RuntimeError(f"per-atom array {name!r} is not one contiguous block")
        view = np.ctypeslib.as_array(ctypes.cast(first, ctypes.POINTER(ctypes.c_double)),
                                     shape=(n, 3))
        return view.copy()

    def owned_ids(self) -> np.ndarray:
        """Atom ids of this rank's owned atoms, local order, int64 (nlocal,)."""
        n = self.nlocal
        ptr = self._lib.lammps_extract_atom(self._handle(), b"id")
        if not ptr or n == 0:
            return np.zeros(0, dtype=np.int64)
        return np.ctypeslib.as_array(ctypes.cast(ptr, ctypes.POINTER(ctypes.c_int)),
                                     shape=(n,)).astype(np.int64)

    def owned(self, name: str) -> np.ndarray:
        """A copy of per-atom ``name`` (one of :data:`VECTOR_ARRAYS`) for the owned atoms."""
        if name not in VECTOR_ARRAYS:
            raise ValueError(f"name must be one of {list(VECTOR_ARRAYS)}, got {name!r}")
        return self._rows(name, self.nlocal)

    def gather_by_id(self, name: str, root: int = 0) -> np.ndarray | None:
        """Per-atom ``name`` of every atom, rows sorted by id, on ``root`` (else None).

        Collective.  Shape ``(natoms, 3)``.
        """
        values = self.owned(name)
        parts = self.comm.gather((self.owned_ids(), values), root=root)
        if parts is None:
            return None
        ids = np.concatenate([p[0] for p in parts])
        rows = np.concatenate([p[1] for p in parts])
        order = np.argsort(ids, kind="stable")
        if not np.array_equal(ids[order], np.arange(1, ids.size + 1)):
            raise RuntimeError("the owned atoms of the ranks are not the ids 1..natoms once each")
        return rows[order]
