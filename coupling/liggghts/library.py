"""The ``ctypes`` binding of ``libliggghts.so.3`` and the zero-copy per-atom array views.

This is the only module of the project that imports :mod:`ctypes`.  :class:`Library`
declares the ``argtypes``/``restype`` of every C function it calls once
(:data:`_SIGNATURES`) and hands plain Python values to the engine
(:class:`coupling.liggghts.Liggghts`): addresses as ``int``, globals as ``int`` or
``float``, a fix's global vector as a NumPy array.  :class:`AtomArrays` wraps the per-atom
arrays as NumPy views and re-validates them (the nmax/nlocal pitfall of
:mod:`coupling.liggghts`).

Over MPI, :meth:`Library.open` takes an ``mpi4py`` communicator and calls
``lammps_open(argc, argv, MPI_Comm, void**)`` with its C handle (as the LAMMPS Python
module does), and :func:`import_mpi` makes ``mpi4py`` bind to the MPI library that
LIGGGHTS links.  Measured facts (Debian 12, Open MPI 4.1.4):

* Debian's ``libliggghts.so.3`` links Open MPI's ``libmpi.so.40``; the program must be
  launched by Open MPI's ``mpirun`` (``/usr/bin/mpirun.openmpi``).  A from-source
  mpi4py build is no way round a foreign MPI where the interpreter's library folder
  holds PyPI's MPICH (``libmpi.so``): the build links that one even with ``MPICC`` set
  to Open MPI's.
* Open MPI's ``MPI_Comm`` is a pointer, MPICH's an ``int``: :func:`comm_handle` reads
  the C handle with the size mpi4py reports.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import numpy as np

#: Debian's ``libliggghts3`` library.
DEFAULT_LIBRARY = "/usr/lib/x86_64-linux-gnu/libliggghts.so.3"
#: Environment variable naming another library path.
LIBRARY_ENV = "EMLBDEM_LIGGGHTS_LIB"

#: An open LIGGGHTS instance (the ``void*`` of ``lammps_open_no_mpi``).
Handle = ctypes.c_void_p

_VP, _CP, _CI = ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int
#: ``name -> (argtypes, restype)`` of every C function called.
_SIGNATURES: dict[str, tuple[list[type], type | None]] = {
    "lammps_open_no_mpi": ([_CI, ctypes.POINTER(_CP), ctypes.POINTER(_VP)], None),
    "lammps_close": ([_VP], None),
    "lammps_file": ([_VP, _CP], None),
    "lammps_command": ([_VP, _CP], _VP),  # char* owned by LIGGGHTS; not read
    "lammps_free": ([_VP], None),
    "lammps_extract_global": ([_VP, _CP], _VP),
    "lammps_extract_atom": ([_VP, _CP], _VP),
    "lammps_extract_fix": ([_VP, _CP, _CI, _CI, _CI, _CI], _VP),
    "lammps_get_natoms": ([_VP], _CI),
}
#: C type of each global read with ``lammps_extract_global``: counts, the box, and over
#: MPI the ghost count, the processor grid, this rank's place in it and its sub-domain.
_GLOBALS: dict[str, type] = {
    "nlocal": ctypes.c_int, "nghost": ctypes.c_int, "ntypes": ctypes.c_int,
    "ntimestep": ctypes.c_int64, "atime": ctypes.c_double, "dt": ctypes.c_double,
    **{f"box{axis}{side}": ctypes.c_double for axis in "xyz" for side in ("lo", "hi")},
    **{f"sub{axis}{side}": ctypes.c_double for axis in "xyz" for side in ("lo", "hi")},
    **{f"proc{axis}": ctypes.c_int for axis in "xyz"},
    **{f"myloc{axis}": ctypes.c_int for axis in "xyz"},
}
#: ``lammps_extract_fix`` (style, type) of a fix's per-atom array and of its global vector.
_FIX_PER_ATOM_ARRAY = (1, 2)
_FIX_GLOBAL_VECTOR = (0, 1)

#: Per-atom arrays viewed by :class:`AtomArrays`: ``double**`` rows of 3, ``double*``, ``int*``.
_VEC_ARRAYS = ("x", "v", "f", "omega", "torque")
_SCALAR_ARRAYS = ("radius", "rmass", "density")
_INT_ARRAYS = ("id", "type")
#: Per-atom arrays of ``fix couple/lb/onetoone``: the external force and torque.
_COUPLING_ARRAYS = ("dragforce", "hdtorque")


class LiggghtsNotFoundError(RuntimeError):
    """The LIGGGHTS shared library could not be found or loaded."""


def find_library(path: str | os.PathLike | None = None) -> Path:
    """Locate ``libliggghts.so.3``: ``path``, else ``$EMLBDEM_LIGGGHTS_LIB``, else Debian's.

    Raises
    ------
    LiggghtsNotFoundError
        With the install command and the environment variable in the message.
    """
    if path is None:
        path = os.environ.get(LIBRARY_ENV) or DEFAULT_LIBRARY
    lib = Path(path)
    if not lib.is_file():
        raise LiggghtsNotFoundError(
            f"LIGGGHTS library not found at {lib}. Install it with "
            f"`apt-get install liggghts libliggghts-dev` (Debian/Ubuntu), or set "
            f"{LIBRARY_ENV} to the path of libliggghts.so.3.")
    return lib


_CDLLS: dict[str, ctypes.CDLL] = {}


def _load(path: Path) -> ctypes.CDLL:
    """Load the library once per path and declare its signatures (:data:`_SIGNATURES`)."""
    key = str(path.resolve())
    if key in _CDLLS:
        return _CDLLS[key]
    try:
        lib = ctypes.CDLL(key, mode=ctypes.RTLD_GLOBAL)
    except OSError as exc:
        raise LiggghtsNotFoundError(
            f"could not load the LIGGGHTS library {key}: {exc}. Install it with "
            f"`apt-get install liggghts libliggghts-dev`, or set {LIBRARY_ENV}.") from exc
    for name, (argtypes, restype) in _SIGNATURES.items():
        function = getattr(lib, name)
        function.argtypes = argtypes
        function.restype = restype
    _CDLLS[key] = lib
    return lib


# --------------------------------------------------------------------------- exit hook

#: ``void handler(int status, void *arg)``, the callback type of glibc's ``on_exit``.
_EXIT_CALLBACK = ctypes.CFUNCTYPE(None, ctypes.c_int, ctypes.c_void_p)
#: The callbacks handed to ``on_exit``, kept alive for the life of the process.
_EXIT_CALLBACKS: list[object] = []


def _libc() -> ctypes.CDLL:
    libc = ctypes.CDLL(None)
    libc.on_exit.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    libc.on_exit.restype = ctypes.c_int
    libc.fflush.argtypes = [ctypes.c_void_p]
    libc.fflush.restype = ctypes.c_int
    return libc


def call_on_exit(function: Callable[[int], None]) -> None:
    """Have the C library call ``function(status)`` when something calls ``exit(status)``.

    This is how a LIGGGHTS ``ERROR`` (which calls ``exit(1)``) still reaches Python: the
    callback runs inside that ``exit`` with the interpreter alive.  A normal end of the
    interpreter also ends in ``exit``, after Python is shut down, when the callback
    could not run: :func:`skip_exit_handlers` must be called at interpreter shutdown
    (:mod:`coupling.lifecycle` registers it with :mod:`atexit`).

    Raises
    ------
    OSError
        ``on_exit`` failed (glibc has no limit on the number of handlers).
    """
    callback = _EXIT_CALLBACK(lambda status, arg: function(status))
    _EXIT_CALLBACKS.append(callback)
    if _libc().on_exit(ctypes.cast(callback, ctypes.c_void_p), None) != 0:
        raise OSError("on_exit failed to register the exit callback")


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
        raise ImportError("running over MPI needs mpi4py (the `mpi` extra: pip install "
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


def comm_ctype() -> type:
    """The ctypes type of the C ``MPI_Comm`` of the MPI that mpi4py was built against."""
    MPI = import_mpi()
    return ctypes.c_int if MPI._sizeof(MPI.Comm) == ctypes.sizeof(ctypes.c_int) \
        else ctypes.c_void_p


def comm_handle(comm: object) -> ctypes._SimpleCData:
    """The C ``MPI_Comm`` handle of the mpi4py communicator ``comm``, as a ctypes value.

    Raises
    ------
    TypeError
        ``comm`` is not an ``mpi4py.MPI.Comm``.
    """
    MPI = import_mpi()
    if not isinstance(comm, MPI.Comm):
        raise TypeError(f"comm must be an mpi4py.MPI.Comm; got {type(comm).__name__}")
    return comm_ctype().from_address(MPI._addressof(comm))


def skip_exit_handlers() -> None:
    """End the process with ``_exit(status)`` as soon as the C library's ``exit`` runs.

    Registered last, ``_exit`` is the first exit handler to run: the callbacks of
    :func:`call_on_exit` (and the C-level handlers of other libraries) are skipped, the
    exit status is kept.  For a normal interpreter shutdown only, where Python can no
    longer be entered.
    """
    libc = _libc()
    libc.on_exit(ctypes.cast(libc._exit, ctypes.c_void_p), None)


class Library:
    """The C API of one ``libliggghts.so.3`` (loaded once per path, shared by instances).

    Parameters
    ----------
    path : path-like, optional
        The library (default: ``$EMLBDEM_LIGGGHTS_LIB`` or Debian's).

    A LIGGGHTS ``ERROR`` inside any call ends the process: the callers validate first.
    """

    def __init__(self, path: str | os.PathLike | None = None) -> None:
        self._lib = _load(find_library(path))

    def open(self, args: Sequence[bytes], comm: object = None) -> Handle | None:
        """Open an instance with command-line ``args`` (``args[0]`` is ignored):
        ``lammps_open_no_mpi``, or ``lammps_open`` over the mpi4py communicator ``comm``
        (collective: every rank of ``comm`` calls it)."""
        argv = (ctypes.c_char_p * len(args))(*args)
        handle = ctypes.c_void_p()
        if comm is None:
            self._lib.lammps_open_no_mpi(len(args), argv, ctypes.byref(handle))
        else:
            c_comm = comm_handle(comm)
            self._lib.lammps_open.argtypes = [_CI, ctypes.POINTER(_CP), type(c_comm),
                                              ctypes.POINTER(_VP)]
            self._lib.lammps_open.restype = None
            self._lib.lammps_open(len(args), argv, c_comm, ctypes.byref(handle))
        return handle if handle.value else None

    def close(self, handle: Handle) -> None:
        """``lammps_close``."""
        self._lib.lammps_close(handle)

    def command(self, handle: Handle, text: str) -> None:
        """``lammps_command``: one command line."""
        self._lib.lammps_command(handle, text.encode())

    def file(self, handle: Handle, path: Path) -> None:
        """``lammps_file``: read a deck."""
        self._lib.lammps_file(handle, os.fsencode(path))

    @contextlib.contextmanager
    def quiet_stdout(self) -> Iterator[None]:
        """Within the block, what the C library prints on standard output (file
        descriptor 1) is dropped; its buffer is flushed before fd 1 comes back."""
        sys.stdout.flush()
        saved = os.dup(1)
        null = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(null, 1)
            try:
                yield
            finally:
                _libc().fflush(None)
                os.dup2(saved, 1)
        finally:
            os.close(null)
            os.close(saved)

    def natoms(self, handle: Handle) -> int:
        """``lammps_get_natoms``."""
        return int(self._lib.lammps_get_natoms(handle))

    def has_global(self, handle: Handle, name: str) -> bool:
        """Whether ``lammps_extract_global`` knows ``name``."""
        return bool(self._lib.lammps_extract_global(handle, name.encode()))

    def global_value(self, handle: Handle, name: str) -> int | float:
        """The global ``name`` (one of :data:`_GLOBALS`).

        Raises
        ------
        RuntimeError
            LIGGGHTS has no such global.
        """
        ptr = self._lib.lammps_extract_global(handle, name.encode())
        if not ptr:
            raise RuntimeError(f"LIGGGHTS has no global {name!r}")
        return ctypes.cast(ptr, ctypes.POINTER(_GLOBALS[name]))[0]

    def atom_array(self, handle: Handle, name: str) -> int:
        """Address of the per-atom array ``name`` (``lammps_extract_atom``), 0 if none."""
        return int(self._lib.lammps_extract_atom(handle, name.encode()) or 0)

    def fix_atom_array(self, handle: Handle, name: str) -> int:
        """Address of the ``double**`` per-atom array ``name`` of a ``fix property/atom``
        (``dragforce``, ``force_<wall>``), 0 if none."""
        return int(self._lib.lammps_extract_fix(handle, name.encode(), *_FIX_PER_ATOM_ARRAY,
                                                0, 0) or 0)

    def fix_vector(self, handle: Handle, fix_id: str, count: int) -> np.ndarray | None:
        """Elements 0..count-1 of the global vector of fix ``fix_id``; None if it has none.

        LIGGGHTS allocates each element it returns; each is freed after reading.
        """
        key = fix_id.encode()
        out = np.empty(count)
        extract, free = self._lib.lammps_extract_fix, self._lib.lammps_free
        for i in range(count):
            ptr = extract(handle, key, *_FIX_GLOBAL_VECTOR, i, 0)
            if not ptr:
                return None
            out[i] = ctypes.c_double.from_address(ptr).value
            free(ptr)
        return out


def _row0(ptr: int, n: int, name: str) -> int:
    """First-row address of a ``double**`` array of ``n`` rows, after checking contiguity."""
    if not ptr or n == 0:
        return 0
    rowp = ctypes.cast(ptr, ctypes.POINTER(ctypes.c_void_p))
    first, last = int(rowp[0] or 0), int(rowp[n - 1] or 0)
    if not first or last != first + 3 * 8 * (n - 1):
        raise RuntimeError(f"per-atom array {name!r} is not one contiguous block")
    return first


def _view(address: int, shape: tuple[int, ...], ctype: type) -> np.ndarray:
    """Zero-copy array of ``shape`` at ``address`` (zeros when there is no array or row)."""
    if not address or shape[0] == 0:
        return np.zeros(shape, dtype=np.float64 if ctype is ctypes.c_double else np.intc)
    return np.ctypeslib.as_array(ctypes.cast(address, ctypes.POINTER(ctype)), shape=shape)


class AtomArrays:
    """Zero-copy NumPy views of an instance's per-atom arrays, re-validated on demand.

    :attr:`views` holds, for the ``nlocal`` local atoms: ``x v f omega torque`` (n, 3)
    float64, ``radius rmass density`` (n,) float64, ``id type`` (n,) int32,
    ``dragforce``/``hdtorque`` (n, 3) of the coupling fix (zeros without one) and
    ``wall:<id>`` (n, 3), the ``force_<id>`` array of each plane wall.  :attr:`order`
    sorts local rows by atom id; :attr:`sorted_ids` are the ids in that order.

    Call :meth:`invalidate` after every command (it may create fixes or atoms),
    :meth:`moved` after every run, and :meth:`refresh` before reading a view.
    """

    def __init__(self, library: Library) -> None:
        self._lib = library
        self._stale = True
        self._keys: tuple[int, ...] = ()
        self.nlocal = 0
        self.views: dict[str, np.ndarray] = {}
        self.order = np.empty(0, dtype=np.intp)
        self.sorted_ids = np.empty(0, dtype=np.int64)

    def invalidate(self) -> None:
        """After a command: the next :meth:`refresh` re-checks every pointer."""
        self._stale = True
        self._keys = ()

    def moved(self) -> None:
        """After a run: the next :meth:`refresh` checks ``nlocal`` and the first row of x."""
        self._stale = True

    def clear(self) -> None:
        """Drop every view (the instance is closed)."""
        self.views = {}

    def refresh(self, handle: Handle, planes: Sequence[str]) -> None:
        """Re-validate pointers and ``nlocal``; rebuild the views only if something moved.

        Parameters
        ----------
        handle : the open instance.
        planes : IDs of the declared plane walls (their ``force_<id>`` arrays are viewed).

        Raises
        ------
        RuntimeError
            A declared plane wall has no ``force_<id>`` any more, or an array is not one
            contiguous block.
        """
        if not self._stale:
            return
        lib = self._lib
        n = int(lib.global_value(handle, "nlocal"))
        # After a run: atom-vector and fix per-atom arrays are (re)allocated together
        # (AtomVec::grow calls every fix's grow_arrays), so nlocal and the first row of x
        # decide.  invalidate() clears _keys and forces the full check below.
        if (self._keys and n == self._keys[0]
                and _row0(lib.atom_array(handle, "x"), n, "x") == self._keys[1]):
            self._stale = False
            return
        ptrs = {name: lib.atom_array(handle, name)
                for name in _VEC_ARRAYS + _SCALAR_ARRAYS + _INT_ARRAYS}
        rows = {name: _row0(ptrs[name], n, name) for name in _VEC_ARRAYS}
        for name in _COUPLING_ARRAYS:
            rows[name] = _row0(lib.fix_atom_array(handle, name), n, name)
        for wall in planes:
            ptr = lib.fix_atom_array(handle, f"force_{wall}")
            if not ptr:
                raise RuntimeError(f"plane wall {wall!r} disappeared (was it unfixed?)")
            rows["wall:" + wall] = _row0(ptr, n, wall)
        keys = (n,) + tuple(rows.values()) + tuple(ptrs[k] for k in _SCALAR_ARRAYS + _INT_ARRAYS)
        if keys != self._keys:
            views = {name: _view(r, (n, 3), ctypes.c_double) for name, r in rows.items()}
            for name in _SCALAR_ARRAYS:
                views[name] = _view(ptrs[name], (n,), ctypes.c_double)
            for name in _INT_ARRAYS:
                views[name] = _view(ptrs[name], (n,), ctypes.c_int)
            self.views = views
            self._keys = keys
            ids = views["id"].astype(np.int64)
            self.order = np.argsort(ids, kind="stable")
            self.sorted_ids = ids[self.order]
        self.nlocal = n
        self._stale = False
