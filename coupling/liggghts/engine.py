"""The :class:`Liggghts` engine: one in-process LIGGGHTS instance (SI units).

How it keeps the external impulse exact, the per-atom views valid and the wall forces
sampled inside LIGGGHTS is explained in :mod:`coupling.liggghts`; the C calls go through
:mod:`coupling.liggghts.library`.

Over MPI (``Liggghts(comm=...)``) every rank holds the instance and makes the same calls;
the sub-domains, owned atoms and by-id gathers are in :mod:`coupling.liggghts.ranks`, the
wall read-outs in :mod:`coupling.liggghts.walls`.
"""

from __future__ import annotations

import math
import os
import re
import tempfile
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Literal, Self

import numpy as np

from coupling.deck_check import VariableValue, format_variables
from coupling.liggghts import restart
from coupling.liggghts.library import AtomArrays, Handle, Library, comm_handle
from coupling.liggghts.ranks import RankedAtoms
from coupling.liggghts.spheres import insert_many, insert_one
from coupling.liggghts.walls import WallReadouts
from lbm.arguments import choice, integer, real, vector3

#: Fix ID of ``couple/lb/onetoone`` in the bundled decks.
COUPLING_FIX_ID = "lbcoupling"
#: Plane-wall fix IDs of ``liggghts_inputs/box.in``.
BOX_WALLS = ("xlo", "xhi", "ylo", "yhi", "zlo", "zhi")

_ID_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
#: Commands :meth:`Liggghts.command` refuses (the wrapper owns runs and the instance).
_FORBIDDEN = frozenset({"run", "rerun", "minimize", "quit", "clear"})
_WALL_MODES = ("off", "mean", "trace")
#: IDs the wrapper creates for wall sampling (the ``emlbdem_`` prefix is reserved).
_WALL_SUM_ID = "emlbdem_wallsum"
_WALL_MEAN_ID = "emlbdem_wallmean"
_WALL_TRACE_ID = "emlbdem_walltrace"
#: Largest step count LIGGGHTS accepts in one ``run`` (its ``int``).
_MAX_RUN = 2**31 - 1
#: Keep a usable ave/time period p < gcd(t0, n) while a chunk needs at most this many
#: readouts (re-creating the fix costs one setup, ~0.6 ms).
_MAX_SUBCHUNKS = 8
#: Characters allowed in a file path sent to LIGGGHTS unquoted.
_PATH_RE = re.compile(r"^[A-Za-z0-9_./+-]+$")

WallMode = Literal["off", "mean", "trace"]


def _num(x: float) -> str:
    """A float as LIGGGHTS text, round-trip exact."""
    return format(float(x), ".17g")



def _step_count(name: str, value: object) -> int:
    """``value`` as a step count for one ``run``, 1 .. 2**31 - 1."""
    n = integer(name, value)
    if not 0 < n <= _MAX_RUN:
        raise ValueError(f"{name} must be in 1..{_MAX_RUN}, got {value}")
    return n


def _atom_view(array: str, doc: str) -> property:
    """A property returning the fresh zero-copy view of the per-atom ``array``."""
    def view(self: Liggghts) -> np.ndarray:
        return self._get(array)
    return property(view, doc=doc)


def _atoms_by_id(array: str, doc: str) -> Callable[[Liggghts], np.ndarray]:
    """A method returning a copy of the per-atom ``array``, rows in increasing id order."""
    def by_id(self: Liggghts) -> np.ndarray:
        # np.take: a fifth of the time of fancy indexing for (1000, 3) rows
        return np.take(self._get(array), self._atoms.order, axis=0)
    by_id.__doc__ = doc
    return by_id


class Liggghts(RankedAtoms, WallReadouts):
    """One in-process LIGGGHTS instance (SI units).

    Parameters
    ----------
    log_path : path-like, optional
        LIGGGHTS log file.  By default a temporary file that :meth:`close` deletes; if
        LIGGGHTS exits on an ``ERROR`` it is left behind, holding the message.
    library : path-like, optional
        Path of ``libliggghts.so.3`` (default: ``$EMLBDEM_LIGGGHTS_LIB`` or Debian's).
    coupling_fix : str
        ID of the deck's ``fix couple/lb/onetoone`` used by :meth:`set_external`.
    comm : ``mpi4py.MPI.Comm``, optional
        Run LIGGGHTS over the ranks of this communicator (see the module docstring;
        every rank constructs the instance).  Each rank then writes its own log: a
        ``{rank}`` in ``log_path`` is replaced by the rank, else ``.<rank>`` is
        appended when ``comm`` has more than one rank.  Default: one process, no MPI.

    Examples
    --------
    >>> with Liggghts() as dem:                                   # doctest: +SKIP
    ...     dem.file("liggghts_inputs/box.in", {"gravity_m_s2": 9.81})
    ...     i = dem.add_sphere(0.005, 0.005, 0.005, 1e-3, 2500.0)
    ...     dem.declare_walls(plane=BOX_WALLS)
    ...     dem.run(1000)
    ...     dem.wall_force_mean("zlo")
    """

    def __init__(self, *, log_path: str | os.PathLike | None = None,
                 library: str | os.PathLike | None = None,
                 coupling_fix: str = COUPLING_FIX_ID, comm: object = None) -> None:
        if not isinstance(coupling_fix, str) or not _ID_RE.match(coupling_fix):
            raise ValueError(f"coupling_fix must be a LIGGGHTS ID, got {coupling_fix!r}")
        self._lib = Library(library)
        self.comm = comm
        if comm is None:
            self.rank, self.size = 0, 1
        else:
            comm_handle(comm)  # TypeError before anything opens
            self.rank, self.size = int(comm.Get_rank()), int(comm.Get_size())
        self._owns_log = log_path is None
        if log_path is None:
            prefix = "emlbdem-liggghts-" if comm is None else f"emlbdem-liggghts-{self.rank}-"
            fd, name = tempfile.mkstemp(prefix=prefix, suffix=".log")
            os.close(fd)
            log_path = name
        elif comm is not None:
            text = os.fspath(log_path)
            if "{rank}" in text:
                log_path = text.replace("{rank}", str(self.rank))
            elif self.size > 1:
                log_path = f"{text}.{self.rank}"
        self.log_path = Path(log_path).resolve()
        self.coupling_fix = coupling_fix
        handle = self._open_quietly([b"emlbdem", b"-screen", b"/dev/null", b"-log",
                                     os.fsencode(self.log_path), b"-echo", b"none"])
        if handle is None:
            raise RuntimeError(f"lammps_open_no_mpi returned no instance (log: {self.log_path})")
        self._h: Handle | None = handle
        self._variables: set[str] = set()
        self._needs_setup = True
        self._atoms = AtomArrays(self._lib)
        self._gravity_on = False
        self._planes: list[str] = []
        self._meshes: list[str] = []
        self._wall_mean: dict[str, np.ndarray] = {}
        self._wall_trace: dict[str, np.ndarray] = {}
        self._wall_values: list[str] = []  # LIGGGHTS references, 3 per declared wall
        self._has_wall_sum = False
        self._mean_period = 0  # period p of the live fix ave/time 1 p p; 0: none
        self._trace_path: Path | None = None  # file of the live fix print; None: none
        self._trace_offset = 0
        from coupling.lifecycle import on_process_exit

        self._exit_token = on_process_exit(self._report_exit)

    def _open_quietly(self, args: list[bytes]) -> Handle | None:
        """Open, holding back the ~240 harmless "collision detected" lines on stderr.

        From the second instance in a process on, LIGGGHTS' contact-model factory
        re-registers its styles and says so on file descriptor 2.  During the open,
        fd 2 goes to ``<log>.stderr`` (kept if LIGGGHTS exits); every other line is
        passed on to the real stderr afterwards.
        """
        side = self.log_path.with_name(self.log_path.name + ".stderr")
        saved = os.dup(2)
        try:
            with open(side, "wb") as tmp:
                os.dup2(tmp.fileno(), 2)
                try:
                    handle = self._lib.open(args, self.comm)
                finally:
                    os.dup2(saved, 2)
        finally:
            os.close(saved)
        text = side.read_bytes().decode(errors="replace")
        side.unlink()
        rest = [ln for ln in text.splitlines() if "collision detected" not in ln]
        if rest:
            os.write(2, ("\n".join(rest) + "\n").encode())
        return handle

    # ------------------------------------------------------------------ lifetime
    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the instance (idempotent); delete the log if the wrapper created it."""
        if self._h is None:
            return
        from coupling.lifecycle import remove_exit_handler

        remove_exit_handler(self._exit_token)
        self._lib.close(self._h)
        self._h = None
        self._atoms.clear()
        if self._trace_path is not None:
            if self.rank == 0:
                self._trace_path.unlink(missing_ok=True)
            self._trace_path = None
        if self._owns_log:
            try:
                self.log_path.unlink()
            except FileNotFoundError:
                pass

    def last_error(self) -> str | None:
        """The last ``ERROR`` line of the log, or None."""
        return restart.last_error(self.log_path)

    def _report_exit(self, status: int) -> None:
        """Exit handler (:func:`coupling.lifecycle.on_process_exit`): LIGGGHTS is ending
        the process; show its ``ERROR`` line, which went only to the log."""
        if self._h is None:
            return
        line = self.last_error()
        if line is None and status == 0:
            return
        what = line or f"exit status {status} and no ERROR line in the log"
        os.write(2, f"emlbdem: LIGGGHTS ended the process: {what} (log: {self.log_path})\n"
                 .encode(errors="replace"))

    def write_restart(self, path: str | os.PathLike) -> dict[str, np.ndarray]:
        """Write a LIGGGHTS restart file and return the force state it lacks
        (:func:`coupling.liggghts.restart.write_restart`); the run goes on unchanged."""
        return restart.write_restart(self, path)

    def resume_forces(self, state: Mapping[str, np.ndarray]) -> None:
        """After a deck read from a restart file: the force state :meth:`write_restart`
        returned (:func:`coupling.liggghts.restart.resume_forces`)."""
        restart.resume_forces(self, dict(state))

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has run."""
        return self._h is None

    def _handle(self) -> Handle:
        if self._h is None:
            raise RuntimeError("this Liggghts instance is closed")
        return self._h

    # ------------------------------------------------------------------ commands
    def command(self, cmd: str) -> None:
        """Send one LIGGGHTS command.

        The wrapper cannot catch a LIGGGHTS ``ERROR`` (it ends the process): send only
        commands whose arguments are known to be valid.  ``run``, ``rerun``,
        ``minimize``, ``quit`` and ``clear`` are refused (use :meth:`run`).

        Raises
        ------
        TypeError, ValueError
            Not a string, empty, several lines, or a refused command.
        """
        if not isinstance(cmd, str):
            raise TypeError(f"command must be a str, got {type(cmd).__name__}")
        text = cmd.strip()
        if not text or "\n" in text or "\r" in text or "\0" in text:
            raise ValueError(f"command must be one non-empty line, got {cmd!r}")
        word = text.split()[0].lower()
        if word in _FORBIDDEN:
            raise ValueError(f"command {word!r} is not allowed through command(); "
                             f"use Liggghts.run() (refused: {sorted(_FORBIDDEN)})")
        self._send(text)

    def _send(self, text: str) -> None:
        self._lib.command(self._handle(), text)
        self._needs_setup = True
        self._atoms.invalidate()  # a command may create fixes or atoms: full re-check

    def file(self, path: str | os.PathLike,
             variables: Mapping[str, VariableValue] | None = None) -> None:
        """Read a deck after defining its ``${name}`` variables.

        Each variable is defined as ``variable name index value`` before the deck is
        read (a deck's own ``variable name index default`` then keeps the caller's
        value); a variable this instance defined before is deleted and redefined.
        Use :func:`coupling.deck_check.check_deck` first for decks that may be wrong.

        Parameters
        ----------
        path : path-like
            Deck file.
        variables : mapping, optional
            ``name -> int | float | str | path`` (floats sent with 17 digits).

        Raises
        ------
        FileNotFoundError, TypeError, ValueError
            Before anything is sent.
        """
        deck = Path(path).resolve()
        if not deck.is_file():
            raise FileNotFoundError(f"LIGGGHTS deck not found: {deck}")
        texts = format_variables(variables)
        for name, text in texts.items():
            if name in self._variables:
                self._send(f"variable {name} delete")
            self._send(f"variable {name} index {text}")
            self._variables.add(name)
        if texts.get("from_restart", "0") != "0":
            with self._lib.quiet_stdout():  # read_restart printf()s "version 3 8"
                self._lib.file(self._handle(), deck)
        else:
            self._lib.file(self._handle(), deck)
        self._needs_setup = True
        self._atoms.invalidate()

    # ------------------------------------------------------------------ globals
    def _global(self, name: str) -> float | int:
        return self._lib.global_value(self._handle(), name)

    @property
    def natoms(self) -> int:
        """Number of atoms."""
        return self._lib.natoms(self._handle())

    @property
    def ntimestep(self) -> int:
        """Current step number."""
        return int(self._global("ntimestep"))

    @property
    def time(self) -> float:
        """Simulated time, s (LIGGGHTS ``atime``, updated at the end of each run)."""
        return float(self._global("atime"))

    @property
    def timestep(self) -> float:
        """DEM time step, s."""
        return float(self._global("dt"))

    @timestep.setter
    def timestep(self, dt_s: float) -> None:
        dt = real("timestep", dt_s, gt=0)
        self._send(f"timestep {_num(dt)}")

    @property
    def box(self) -> np.ndarray:
        """Simulation box ``[[xlo, xhi], [ylo, yhi], [zlo, zhi]]``, m; shape (3, 2)."""
        return np.array([[self._global(f"box{a}{s}") for s in ("lo", "hi")] for a in "xyz"])

    # ------------------------------------------------------------------ per-atom views
    def _refresh(self) -> None:
        """Re-validate the per-atom views (:meth:`AtomArrays.refresh`)."""
        self._atoms.refresh(self._handle(), self._planes)

    def _get(self, name: str) -> np.ndarray:
        self._refresh()
        return self._atoms.views[name]

    # Zero-copy views, local order; do not keep one across a run, a command or
    # add_sphere (see coupling.liggghts).
    positions = _atom_view("x", "Zero-copy view of ``x``, m, shape (nlocal, 3), local order.")
    velocities = _atom_view("v", "Zero-copy view of ``v``, m/s, shape (nlocal, 3), local order.")
    omega = _atom_view("omega", "Zero-copy view of the angular velocity, rad/s, shape (nlocal, 3).")
    forces = _atom_view("f", "Zero-copy view of ``f`` (total force of the last step), N, "
                             "shape (nlocal, 3).")
    radius = _atom_view("radius", "Zero-copy view of the radii, m, shape (nlocal,).")

    # Copies with rows in increasing atom-id order (row k belongs to sorted_ids[k]).
    positions_by_id = _atoms_by_id("x", "Positions, m, shape (natoms, 3), rows in id order.")
    velocities_by_id = _atoms_by_id("v", "Velocities, m/s, shape (natoms, 3), rows in id order.")
    omega_by_id = _atoms_by_id("omega", "Angular velocities, rad/s, shape (natoms, 3), rows in "
                                        "id order.")
    radius_by_id = _atoms_by_id("radius", "Radii, m, shape (natoms,), increasing id order.")
    rmass_by_id = _atoms_by_id("rmass", "Masses, kg, shape (natoms,), increasing id order.")

    @property
    def sorted_ids(self) -> np.ndarray:
        """Atom ids in increasing order, shape (nlocal,): the row labels of ``*_by_id``
        (over MPI: of this rank's owned atoms)."""
        self._refresh()
        return self._atoms.sorted_ids

    def index_of_id(self, atom_ids: int | Sequence[int] | np.ndarray) -> np.ndarray:
        """Local indices of the given atom ids.

        Raises
        ------
        KeyError
            An id that does not exist.
        """
        self._refresh()
        ids, order = self._atoms.sorted_ids, self._atoms.order
        want = np.atleast_1d(np.asarray(atom_ids, dtype=np.int64))
        pos = np.searchsorted(ids, want)
        pos_c = np.minimum(pos, max(len(ids) - 1, 0))
        if len(ids) == 0 or np.any(ids[pos_c] != want):
            missing = want[(len(ids) == 0) | (ids[pos_c] != want)]
            raise KeyError(f"no atom with id {missing.tolist()}; ids range "
                           f"{ids[:1].tolist()}..{ids[-1:].tolist()}")
        return order[pos_c]

    def set_velocity(self, atom_id: int, velocity_m_s: Sequence[float]) -> None:
        """Set the velocity of one atom (written in place; no setup needed).

        Over MPI every rank calls it and the rank that owns the atom writes it.
        """
        v = vector3("velocity_m_s", velocity_m_s)
        if self.comm is not None:
            self._refresh()
            ids = self._atoms.sorted_ids
            at = int(np.searchsorted(ids, int(atom_id)))
            if at < ids.size and ids[at] == int(atom_id):
                self._get("v")[self._atoms.order[at]] = v
            return
        self._get("v")[self.index_of_id(atom_id)[0]] = v

    # ------------------------------------------------------------------ particles
    def add_sphere(self, x: float, y: float, z: float, diameter_m: float,
                   density_kg_m3: float, type: int = 1) -> int:
        """Insert one sphere at rest and return its atom id
        (:func:`coupling.liggghts.spheres.insert_one` gives the parameters and errors)."""
        return insert_one(self, (x, y, z), diameter_m, density_kg_m3, type)

    def add_spheres(self, positions_m: np.ndarray, diameters_m: np.ndarray,
                    densities_kg_m3: np.ndarray, *,
                    periodic: Sequence[bool] = (False, False, False),
                    progress: Callable[[int], object] | None = None) -> np.ndarray:
        """Insert many spheres at rest (atom type 1), the same as :meth:`add_sphere` gives,
        in O(N); return their atom ids in order (:func:`coupling.liggghts.spheres.insert_many`
        gives the parameters and errors)."""
        return insert_many(self, positions_m, diameters_m, densities_kg_m3, periodic,
                           progress, _PATH_RE)

    def set_gravity(self, acceleration_m_s2: Sequence[float] | None) -> None:
        """Switch the wrapper's gravity on (a vector, m/s^2) or off (``None`` or zero).

        Uses its own ``fix emlbdem_gravity``, which adds to any gravity of the deck.
        """
        g = None if acceleration_m_s2 is None else vector3(
            "acceleration_m_s2", acceleration_m_s2)
        if self._gravity_on:
            self._send("unfix emlbdem_gravity")
            self._gravity_on = False
        if g is not None and np.any(g != 0.0):
            mag = float(np.linalg.norm(g))
            u = g / mag
            self._send(f"fix emlbdem_gravity all gravity {_num(mag)} vector "
                       f"{_num(u[0])} {_num(u[1])} {_num(u[2])}")
            self._gravity_on = True

    # ------------------------------------------------------------------ external force
    def _has_coupling(self) -> bool:
        return bool(self._lib.fix_atom_array(self._handle(), "dragforce"))

    def set_external(self, force_n: np.ndarray, torque_nm: np.ndarray) -> None:
        """Hold a per-atom external force and torque from the next step on.

        Parameters
        ----------
        force_n : ndarray, shape (nlocal, 3)
            Force on each atom, N; row k belongs to the atom ``sorted_ids[k]`` (over MPI,
            the atoms this rank owns).
        torque_nm : ndarray, shape (nlocal, 3)
            Torque on each atom, N m, same row order.

        The values are held until the next call; the impulse over a run of N steps is
        exactly force N dt (see :mod:`coupling.liggghts`).

        Raises
        ------
        ValueError
            Wrong shape, non-finite values, or no ``couple/lb/onetoone`` fix in the deck.
        """
        self._refresh()
        n = self._atoms.nlocal
        force = np.asarray(force_n, dtype=float)
        torque = np.asarray(torque_nm, dtype=float)
        for name, arr in (("force_n", force), ("torque_nm", torque)):
            if arr.shape != (n, 3):
                rows = "natoms" if self.comm is None else "nlocal"
                raise ValueError(f"{name} must have shape ({rows}, 3) = ({n}, 3), "
                                 f"got {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} must be finite")
        if not self._has_coupling():
            raise ValueError(f"the deck has no `fix {self.coupling_fix} all "
                             f"couple/lb/onetoone`: external forces need it")
        if self._needs_setup:
            self._setup()
        views, order = self._atoms.views, self._atoms.order
        drag, hdt = views["dragforce"], views["hdtorque"]
        f, t = views["f"], views["torque"]
        local_force = np.empty_like(force)
        local_torque = np.empty_like(torque)
        local_force[order] = force
        local_torque[order] = torque
        # f already holds the old external force (invariant): add only the change.
        f += local_force - drag
        t += local_torque - hdt
        drag[:] = local_force
        hdt[:] = local_torque

    def external_by_id(self) -> tuple[np.ndarray, np.ndarray]:
        """The held external force (N) and torque (N m), shape (natoms, 3) each, id order."""
        if not self._has_coupling():
            raise ValueError("the deck has no couple/lb/onetoone fix")
        self._refresh()
        views, order = self._atoms.views, self._atoms.order
        return views["dragforce"][order], views["hdtorque"][order]

    def _setup(self) -> None:
        """``run 0`` (setup), then restore the external force the setup left out of f."""
        self._lib.command(self._handle(), "run 0")
        self._atoms.invalidate()
        self._needs_setup = False
        self._refresh()
        views = self._atoms.views
        if "dragforce" in views and views["dragforce"].shape[0] and self._has_coupling():
            views["f"] += views["dragforce"]
            views["torque"] += views["hdtorque"]

    # ------------------------------------------------------------------ runs
    def run(self, nsteps: int, *, walls: WallMode = "mean") -> None:
        """Advance ``nsteps`` DEM steps.

        Parameters
        ----------
        nsteps : int
            Number of steps (1 .. 2**31 - 1).
        walls : {"mean", "trace", "off"}
            What to record of the declared walls (:meth:`declare_walls`):

            ``"mean"``
                The mean over the run's steps of the force on each wall
                (:meth:`wall_force_mean`), averaged inside LIGGGHTS by a
                ``fix ave/time 1 p p`` over ``compute reduce sum`` of the plane walls'
                ``force_<id>`` and the meshes' global force vectors, and read once per
                ``p`` steps.  ``p = n`` when the run starts on a multiple of ``n``
                (equal chunks from step 0, as the coupled driver does): one
                ``run n pre no post no`` and one readout.  Otherwise ``p`` is the
                largest period that divides both the start step and ``n``; a period
                that still divides both is kept while it needs at most
                ``_MAX_SUBCHUNKS`` readouts.  Creating or re-creating the fix costs one
                setup (``run 0``, ~0.6 ms) which, like the setup after any command,
                re-evaluates the contact forces (tangential history) and so is not
                bitwise neutral while particles touch: keep the chunk length fixed
                (and give it to :meth:`declare_walls` as ``chunk_steps``).  Measured
                on the shared 2-core machine (six walls): 12-17 us per step with one
                sphere (step-by-step sampling: 260 us), 235-250 us with 729 spheres
                (step-by-step: 980 us; no sampling: 140 us), chunks of 100-1000.
            ``"trace"``
                Also the force on each wall after every step
                (:meth:`wall_force_trace`), written by a ``fix print`` with
                ``%.20g`` (exact doubles) to a file read back after the run; ~100 us
                per step with six walls and one sphere.  The mean is then the mean of
                the trace.
            ``"off"``
                Nothing recorded: :meth:`wall_force_mean` and :meth:`wall_force_trace`
                raise until the next recording run.

            Without declared walls every mode runs in one command.

        The exact-impulse invariant (:mod:`coupling.liggghts`) holds in every mode: sampling
        fixes are created before the setup that precedes the run, and chunks advance
        with ``pre no`` only.

        Raises
        ------
        TypeError, ValueError
            Bad ``nsteps`` or ``walls`` (before anything is sent).
        """
        nsteps = _step_count("nsteps", nsteps)
        choice("walls", walls, _WALL_MODES)
        names = self.walls
        self._wall_mean = {}
        self._wall_trace = {}
        if walls != "trace" and self._trace_path is not None:
            self._stop_trace()
        if walls == "off" or not names:
            self._advance(nsteps)
            return
        if walls == "trace":
            self._run_trace(nsteps, names)
            return
        t0 = self.ntimestep
        period = self._mean_period
        g = math.gcd(t0, nsteps)
        usable = period > 0 and t0 % period == 0 and nsteps % period == 0
        if not usable or (period != g and nsteps // period > _MAX_SUBCHUNKS):
            self._start_mean(g)
            period = g
        total = np.zeros(len(self._wall_values))
        for _ in range(nsteps // period):
            self._advance(period)
            total += self._read_wall_means()
        means = self._to_wall_forces(total / (nsteps // period))
        self._wall_mean = {name: means[i] for i, name in enumerate(names)}

    def _advance(self, nsteps: int) -> None:
        """Set up if needed, then ``run nsteps pre no post no``."""
        if self._needs_setup:
            self._setup()
        self._lib.command(self._handle(), f"run {nsteps} pre no post no")
        self._atoms.moved()

    def _start_mean(self, period: int) -> None:
        """(Re-)create ``fix ave/time 1 period period`` over the wall values."""
        if self._mean_period:
            self._send(f"unfix {_WALL_MEAN_ID}")
            self._mean_period = 0
        self._send(f"fix {_WALL_MEAN_ID} all ave/time 1 {period} {period} "
                   + " ".join(self._wall_values))
        self._mean_period = period

    def _run_trace(self, nsteps: int, names: tuple[str, ...]) -> None:
        """Run with the per-step ``fix print`` trace on; read the new rows back."""
        if self._trace_path is None:
            self._start_trace()
        t0 = self.ntimestep
        self._advance(nsteps)
        text = b""
        if self.rank == 0:  # LIGGGHTS' fix print writes on its first rank only
            with open(self._trace_path, "rb") as fh:
                fh.seek(self._trace_offset)
                text = fh.read()
        if self.comm is not None:
            text = self.comm.bcast(text, root=0)
        self._trace_offset += len(text)
        rows = np.array(text.split(), dtype=float).reshape(-1, 1 + len(self._wall_values))
        steps = t0 + 1 + np.arange(nsteps)
        if rows.shape[0] != nsteps or not np.array_equal(rows[:, 0], steps):
            raise RuntimeError(f"wall trace {self._trace_path} has {rows.shape[0]} new rows "
                               f"for steps {t0 + 1}..{t0 + nsteps} (log: {self.log_path})")
        trace = self._to_wall_forces(rows[:, 1:])
        means = trace.mean(axis=0)
        self._wall_mean = {name: means[i] for i, name in enumerate(names)}
        self._wall_trace = {name: trace[:, i] for i, name in enumerate(names)}

    def _start_trace(self) -> None:
        """Create the per-step ``fix print`` of the wall values into a temporary file."""
        name = ""
        if self.rank == 0:
            fd, name = tempfile.mkstemp(prefix="emlbdem-walltrace-", suffix=".txt")
            os.close(fd)
        if self.comm is not None:  # one file, named alike in every rank's command
            name = self.comm.bcast(name, root=0)
        path = Path(name)
        if not _PATH_RE.match(str(path)):
            if self.rank == 0:
                path.unlink()
            raise ValueError(f"the temporary directory gives a trace path LIGGGHTS "
                             f"cannot take unquoted: {path} (allowed: {_PATH_RE.pattern})")
        fields = " ".join(f"$({v})" for v in ["step", *self._wall_values])
        self._send(f'fix {_WALL_TRACE_ID} all print 1 "{fields}" file {path} '
                   f'screen no title none')
        self._trace_path = path
        self._trace_offset = 0

    def _stop_trace(self) -> None:
        self._send(f"unfix {_WALL_TRACE_ID}")
        if self._trace_path is not None and self.rank == 0:
            self._trace_path.unlink(missing_ok=True)
        self._trace_path = None
        self._trace_offset = 0

    def _read_wall_means(self) -> np.ndarray:
        """The averaging fix's global vector: the mean of each wall value, shape (3 nwalls,)."""
        out = self._lib.fix_vector(self._handle(), _WALL_MEAN_ID, len(self._wall_values))
        if out is None:
            raise RuntimeError(f"fix {_WALL_MEAN_ID} has no global vector "
                               f"(log: {self.log_path})")
        return out

    def _to_wall_forces(self, values: np.ndarray) -> np.ndarray:
        """Sampled values (..., 3 nwalls) -> force ON each wall, N, shape (..., nwalls, 3).

        Plane values are ``force_<id>`` summed over atoms, the force on the particles
        from the wall: reversed.  Mesh values are already the force on the mesh.
        """
        out = values.reshape(values.shape[:-1] + (-1, 3)).copy()
        out[..., :len(self._planes), :] *= -1.0
        return out

    # ------------------------------------------------------------------ walls
    def declare_walls(self, plane: Iterable[str] = (), mesh: Iterable[str] = (), *,
                      chunk_steps: int | None = None) -> None:
        """Name the walls whose force is read.

        Parameters
        ----------
        plane : iterable of str
            IDs of ``wall/gran ... primitive ... store_force yes`` fixes.
        mesh : iterable of str
            IDs of ``fix mesh/surface/stress`` meshes used by a ``wall/gran``.
        chunk_steps : int, optional
            The chunk length that ``run(n, walls="mean")`` will use.  Given, the
            averaging fix is created now, so its setup coincides with the one that the
            commands before the first run need anyway; otherwise the first
            ``walls="mean"`` run creates it, at the cost of one more setup.

        For the sampling of :meth:`run` the wrapper defines ``compute
        emlbdem_wallsum`` (one ``reduce sum`` over the plane walls' ``force_<id>``) and
        ``fix emlbdem_wallmean`` / ``fix emlbdem_walltrace`` when needed; a deck must
        not use these IDs.  Declaring again replaces them.

        Raises
        ------
        ValueError, TypeError
            An ID that is not such a wall in the current deck (checked safely: the
            lookup returns NULL, LIGGGHTS raises nothing), or a bad ``chunk_steps``.
        """
        if chunk_steps is not None:
            chunk_steps = _step_count("chunk_steps", chunk_steps)
        plane = [plane] if isinstance(plane, str) else list(plane)
        mesh = [mesh] if isinstance(mesh, str) else list(mesh)
        for name in plane + mesh:
            if not isinstance(name, str) or not _ID_RE.match(name):
                raise ValueError(f"wall name must be a LIGGGHTS ID, got {name!r}")
        if len(set(plane + mesh)) != len(plane + mesh):
            raise ValueError(f"wall names repeat: {plane + mesh}")
        h = self._handle()
        for name in plane:
            if not self._lib.fix_atom_array(h, f"force_{name}"):
                raise ValueError(f"plane wall {name!r}: no per-atom force_{name}; is it a "
                                 f"`wall/gran ... primitive` fix with `store_force yes`?")
        for name in mesh:
            if self._lib.fix_vector(h, name, 3) is None:
                raise ValueError(f"mesh wall {name!r}: not a `fix mesh/surface/stress` "
                                 f"with a global force vector")
        if self._trace_path is not None:
            self._stop_trace()
        if self._mean_period:
            self._send(f"unfix {_WALL_MEAN_ID}")
            self._mean_period = 0
        if self._has_wall_sum:
            self._send(f"uncompute {_WALL_SUM_ID}")
            self._has_wall_sum = False
        values = []
        if plane:
            refs = [f"f_force_{name}[{k}]" for name in plane for k in (1, 2, 3)]
            self._send(f"compute {_WALL_SUM_ID} all reduce sum " + " ".join(refs))
            self._has_wall_sum = True
            values += [f"c_{_WALL_SUM_ID}[{k}]" for k in range(1, len(refs) + 1)]
        values += [f"f_{name}[{k}]" for name in mesh for k in (1, 2, 3)]
        self._wall_values = values
        self._planes = plane
        self._meshes = mesh
        self._atoms.invalidate()
        self._wall_mean = {}
        self._wall_trace = {}
        if chunk_steps is not None and values:
            self._start_mean(math.gcd(self.ntimestep, chunk_steps))

