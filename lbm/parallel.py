"""The lattice split into z slabs, one per MPI rank, with one ghost plane on each side.

Decomposition
-------------
The global lattice ``f[q, z, y, x]`` (layout of :mod:`lbm`, shape ``(15, nz, ny, nx)``)
is cut along z at the planes that bound the DEM engine's sub-domains (LIGGGHTS
``processors 1 1 N``): node ``k``, whose centre lies at ``k + 1/2`` (lattice units from
the lattice's low face), belongs to slab ``r`` when ``planes[r] <= k + 1/2 <
planes[r + 1]`` (:func:`slab_bounds`; LIGGGHTS owns an atom on the same half-open rule).
Slab ``r`` holds the nodes ``k0 <= k < k1`` and stores them in an extended array of
``k1 - k0 + 2`` planes: plane 0 is a ghost copy of global plane ``k0 - 1``, plane
``k1 - k0 + 1`` one of global plane ``k1``, and planes ``1 .. k1 - k0`` are its own.

Reusing the two-array kernel unchanged
--------------------------------------
Each slab is an ordinary :class:`lbm.solver.LBMSolver` (scheme ``"two_array"``) over the
extended array, periodic in z.  The pull kernel :func:`lbm.kernels.stream_collide_pull`
then reads, for an own node next to a ghost plane, exactly what the single-process
solver reads from the neighbouring global plane, provided the ghost plane holds

* in its solid mask: the global mask of the plane it copies, or 1 (solid) where it lies
  beyond a non-periodic global z face.  Half-way bounce-back from a solid node and from
  beyond a non-periodic face both return the node's own opposite population, so the
  walls at the global z ends come out the same; periodic z wraps between the first and
  the last slab;
* in its populations: the post-collision populations of that plane **for the five
  directions that cross the face into the slab** (:data:`UP_Q` into the plane above a
  lower ghost, :data:`DOWN_Q` into the plane below an upper ghost).  No own node reads
  the other ten populations of a ghost plane.

The ghost planes' own outputs are meaningless (they wrap onto each other) and are
overwritten by the next exchange; every node of the own planes is computed by the same
code path and arithmetic as in the single-process solver, so the result is bitwise the
same (``tests/test_lbm_parallel.py``).

Exchange (:meth:`MpiLattice.exchange`, once after every step and after initialisation):
each rank packs ``f[UP_Q, top own plane]`` and ``f[DOWN_Q, bottom own plane]`` into two
contiguous buffers of ``5 ny nx`` values, posts non-blocking receives from its lower and
upper neighbour and non-blocking sends to them, waits, and unpacks into its ghost planes.
A rank at a non-periodic global end has ``MPI.PROC_NULL`` there (no message).

:class:`LatticeSlab` holds one slab and its buffers and knows nothing of MPI (so the
exchange can be driven in one process, as the tests do); :class:`MpiLattice` adds the
communicator, and offers the part of :class:`lbm.solver.LBMSolver`'s interface that a
coupled driver uses (``f``/``f_next``/``swap`` of the extended slab with the exchange in
``swap``, the health check reduced over the ranks, fields gathered on one rank; the IMB
on a slab is :class:`lbm.parallel_imb.SlabIMB`).  ``mpi4py`` is imported only by
:class:`MpiLattice`; where LIGGGHTS shares
the process, import it first through ``coupling.parallel.import_mpi`` so that both use
the same MPI library.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np
from numba import njit

from lbm.arguments import integer, real_array
from lbm.lattice import CZ, Q
from lbm.macroscopic import health_stats
from lbm.solver import LBMHealthError, LBMSolver
from lbm.units import CS, DEFAULT_MACH_LIMIT

#: Directions with ``c_z = +1``: what a lower ghost plane must hold (5 of 15).
UP_Q: np.ndarray = np.flatnonzero(CZ == 1).astype(np.int64)
#: Directions with ``c_z = -1``: what an upper ghost plane must hold (5 of 15).
DOWN_Q: np.ndarray = np.flatnonzero(CZ == -1).astype(np.int64)

#: Message tags: data moving up (to the upper neighbour's lower ghost) and down.
TAG_UP, TAG_DOWN = 1, 2


def uniform_planes(nz: int, n_slabs: int) -> np.ndarray:
    """The ``n_slabs + 1`` planes of an even split of ``[0, nz]`` (lattice units).

    The same arithmetic as LIGGGHTS' uniform ``processors 1 1 N`` grid
    (``lo + L * (r * 1.0 / N)``, the last plane the box top) for a DEM box that
    coincides with the lattice.
    """
    nz = integer("nz", nz, ge=1)
    n = integer("n_slabs", n_slabs, ge=1)
    planes = np.array([nz * (r * 1.0 / n) for r in range(n)] + [float(nz)])
    return planes


def slab_bounds(nz: int, planes: Sequence[float] | np.ndarray) -> tuple[tuple[int, int], ...]:
    """The node range ``(k0, k1)`` of each slab between consecutive ``planes``.

    Parameters
    ----------
    nz : number of lattice nodes along z.
    planes : increasing z planes (lattice units from the lattice's low face, so node
        ``k`` is centred at ``k + 1/2``), one more than the slabs; node ``k`` belongs to
        slab ``r`` when ``planes[r] <= k + 1/2 < planes[r + 1]``.  The first must lie at
        or below ``1/2`` and the last above ``nz - 1/2`` so that every node is in a slab.

    Returns
    -------
    ``((k0, k1), ...)``, one per slab, ``k0 < k1``, covering ``0 .. nz`` in order.

    Raises
    ------
    ValueError
        Planes not increasing, not covering every node, or a slab without a node (a
        slab must hold at least one plane of nodes).
    """
    nz = integer("nz", nz, ge=1)
    p = real_array("planes", planes)
    if p.ndim != 1 or p.size < 2:
        raise ValueError(f"planes must be 1-D with at least 2 entries, got shape {p.shape}")
    if np.any(np.diff(p) <= 0.0):
        raise ValueError(f"planes must be strictly increasing, got {p.tolist()}")
    if not (p[0] <= 0.5 and p[-1] > nz - 0.5):
        raise ValueError(f"planes must span every node centre 0.5 .. {nz - 0.5} (first <= "
                         f"0.5, last > {nz - 0.5}), got first {p[0]!r}, last {p[-1]!r}")
    centres = np.arange(nz) + 0.5
    owner = np.searchsorted(p, centres, side="right") - 1  # planes[r] <= c < planes[r + 1]
    bounds = []
    for r in range(p.size - 1):
        ks = np.flatnonzero(owner == r)
        if ks.size == 0:
            raise ValueError(f"slab {r} between planes {p[r]!r} and {p[r + 1]!r} holds no "
                             f"node centre (lattice of {nz} planes); use fewer slabs or "
                             "a finer lattice")
        bounds.append((int(ks[0]), int(ks[-1]) + 1))
    return tuple(bounds)


def neighbour_ranks(rank: int, size: int, periodic_z: bool) -> tuple[int | None, int | None]:
    """The slabs below and above slab ``rank`` of ``size`` (None beyond a z wall).

    With periodic z the first and the last slab are neighbours (one slab is its own).
    """
    size = integer("size", size, ge=1)
    rank = integer("rank", rank, ge=0, le=size - 1)
    lower = rank - 1 if rank > 0 else (size - 1 if periodic_z else None)
    upper = rank + 1 if rank < size - 1 else (0 if periodic_z else None)
    return lower, upper


@njit(cache=True)
def pack_planes(f: np.ndarray, qs: np.ndarray, k: int, buf: np.ndarray) -> None:
    """``buf[i] = f[qs[i], k]`` for each listed direction: one contiguous face buffer.

    Parameters
    ----------
    f : array (15, nz, ny, nx).
    qs : int64 array (m,), the directions.
    k : the z plane.
    buf : array (m, ny, nx) of ``f``'s dtype, written.
    """
    ny, nx = f.shape[2], f.shape[3]
    for i in range(qs.size):
        q = qs[i]
        for j in range(ny):
            for x in range(nx):
                buf[i, j, x] = f[q, k, j, x]


@njit(cache=True)
def unpack_planes(buf: np.ndarray, qs: np.ndarray, k: int, f: np.ndarray) -> None:
    """``f[qs[i], k] = buf[i]``: the inverse of :func:`pack_planes`."""
    ny, nx = f.shape[2], f.shape[3]
    for i in range(qs.size):
        q = qs[i]
        for j in range(ny):
            for x in range(nx):
                f[q, k, j, x] = buf[i, j, x]


class LatticeSlab:
    """One z slab of the lattice with a ghost plane below and above (no MPI here).

    Parameters
    ----------
    shape : (nz, ny, nx) of the **global** lattice.
    bounds : (k0, k1), the own global planes ``k0 <= k < k1`` (:func:`slab_bounds`).
    tau : BGK relaxation time (Eq. 1).
    periodic : (px, py, pz) of the global lattice, as :class:`lbm.solver.LBMSolver`.
    solid : the **global** solid mask (nz, ny, nx) or None; the slab keeps its own planes
        and the two it copies into its ghost planes.
    body_force, forcing, dtype, mach_limit : as :class:`lbm.solver.LBMSolver`.

    Attributes
    ----------
    solver : the :class:`~lbm.solver.LBMSolver` over the extended slab,
        ``(k1 - k0 + 2, ny, nx)``, periodic in z; its ``f[:, 1:-1]`` are the own planes.
    k0, k1, n_own : the global node range and its length.
    lower_is_wall, upper_is_wall : the ghost plane lies beyond a non-periodic global z
        face (solid; nothing is received there).
    send_up, send_down, recv_lower, recv_upper : contiguous face buffers (5, ny, nx):
        :data:`UP_Q` of the top own plane, :data:`DOWN_Q` of the bottom own plane, and
        what the lower and upper ghost planes receive.
    """

    def __init__(self, shape: Sequence[int], bounds: Sequence[int], tau: float, *,
                 periodic: Sequence[bool] = (True, True, True),
                 solid: np.ndarray | None = None,
                 body_force: Sequence[float] = (0.0, 0.0, 0.0),
                 forcing: str = "strack_cook",
                 dtype: np.dtype | type = np.float64,
                 mach_limit: float = DEFAULT_MACH_LIMIT) -> None:
        if (not isinstance(shape, Sequence) or len(shape) != 3):
            raise TypeError(f"shape must be 3 ints (nz, ny, nx); got {shape!r}")
        nz, ny, nx = (integer(f"shape[{i}]", n, ge=1) for i, n in enumerate(shape))
        if not isinstance(bounds, Sequence) or len(bounds) != 2:
            raise TypeError(f"bounds must be 2 ints (k0, k1); got {bounds!r}")
        k0 = integer("bounds[0]", bounds[0], ge=0)
        k1 = integer("bounds[1]", bounds[1], ge=k0 + 1)
        if k1 > nz:
            raise ValueError(f"bounds[1] must be <= nz = {nz}, got {k1}")
        if (not isinstance(periodic, Sequence) or len(periodic) != 3
                or not all(isinstance(p, bool | np.bool_) for p in periodic)):
            raise TypeError(f"periodic must be 3 bools (x, y, z); got {periodic!r}")
        px, py, pz = (bool(p) for p in periodic)
        if solid is None:
            solid = np.zeros((nz, ny, nx), dtype=np.uint8)
        if not isinstance(solid, np.ndarray) or solid.shape != (nz, ny, nx):
            raise ValueError(f"solid must be the global mask of shape {(nz, ny, nx)} or None; "
                             f"got {getattr(solid, 'shape', type(solid).__name__)}")
        self.global_shape = (nz, ny, nx)
        self.k0, self.k1, self.n_own = k0, k1, k1 - k0
        self.periodic = (px, py, pz)
        self.lower_is_wall = k0 == 0 and not pz
        self.upper_is_wall = k1 == nz and not pz
        ext = np.empty((self.n_own + 2, ny, nx), dtype=np.uint8)
        ext[1:-1] = solid[k0:k1] != 0
        ext[0] = 1 if self.lower_is_wall else solid[(k0 - 1) % nz] != 0
        ext[-1] = 1 if self.upper_is_wall else solid[k1 % nz] != 0
        self.solver = LBMSolver((self.n_own + 2, ny, nx), tau, periodic=(px, py, True),
                                solid=ext, body_force=body_force, forcing=forcing,
                                dtype=dtype, scheme="two_array", mach_limit=mach_limit)
        face = (UP_Q.size, ny, nx)
        dt = self.solver.dtype
        self.send_up = np.zeros(face, dtype=dt)
        self.send_down = np.zeros(face, dtype=dt)
        self.recv_lower = np.zeros(face, dtype=dt)
        self.recv_upper = np.zeros(face, dtype=dt)

    @property
    def own(self) -> slice:
        """The own planes in the extended arrays, ``slice(1, n_own + 1)``."""
        return slice(1, self.n_own + 1)

    @property
    def face_bytes(self) -> int:
        """Bytes of one face buffer (5 ny nx populations)."""
        return self.send_up.nbytes

    def initialize(self, rho: float | np.ndarray = 1.0, u: np.ndarray | None = None) -> None:
        """Set the own nodes as :meth:`lbm.solver.LBMSolver.initialize` does globally.

        Parameters
        ----------
        rho : scalar or array (n_own, ny, nx) of the own planes (lattice units).
        u : array (3, n_own, ny, nx) or None (rest).

        The ghost planes get the rest state until the next exchange fills them.
        """
        shape = (self.n_own,) + self.global_shape[1:]
        ext = (self.n_own + 2,) + self.global_shape[1:]
        rho_e = np.ones(ext)
        if np.ndim(rho) == 0:
            rho_e[self.own] = float(rho)
        else:
            r = np.asarray(rho, dtype=np.float64)
            if r.shape != shape:
                raise ValueError(f"rho must be a scalar or of the own shape {shape}; "
                                 f"got {r.shape}")
            rho_e[self.own] = r
        u_e = None
        if u is not None:
            u_a = np.asarray(u, dtype=np.float64)
            if u_a.shape != (3,) + shape:
                raise ValueError(f"u must have the own shape {(3,) + shape}; got {u_a.shape}")
            u_e = np.zeros((3,) + ext)
            u_e[:, self.own] = u_a
        self.solver.initialize(rho_e, u_e)

    def pack(self) -> None:
        """Fill :attr:`send_up` and :attr:`send_down` from the current populations."""
        f = self.solver.f
        pack_planes(f, UP_Q, self.n_own, self.send_up)
        pack_planes(f, DOWN_Q, 1, self.send_down)

    def unpack(self) -> None:
        """Copy :attr:`recv_lower` / :attr:`recv_upper` into the ghost planes (not walls)."""
        f = self.solver.f
        if not self.lower_is_wall:
            unpack_planes(self.recv_lower, UP_Q, 0, f)
        if not self.upper_is_wall:
            unpack_planes(self.recv_upper, DOWN_Q, self.n_own + 1, f)

    def populations(self) -> np.ndarray:
        """A contiguous copy of the own post-collision populations (15, n_own, ny, nx)."""
        return np.ascontiguousarray(self.solver.f[:, self.own])

    def health_stats(self) -> np.ndarray:
        """``[bad, nonpositive, rho_min, u2_max]`` over the own fluid nodes.

        The per-slab figures of :func:`lbm.macroscopic.health_stats` reduced over the own
        planes: the counts of NaN/inf and of ``rho <= 0`` nodes, the smallest finite rho
        and the largest ``|u|^2`` (lattice units).
        """
        s = self.solver
        g = s.body_force
        stats = np.empty((self.n_own, 4))
        health_stats(s.f[:, self.own], s.solid[self.own], g[0], g[1], g[2], stats)
        return np.array([stats[:, 0].sum(), stats[:, 1].sum(), stats[:, 2].min(),
                         stats[:, 3].max()])


def _raise_unhealthy(stats: np.ndarray, step: int, mach_limit: float) -> float:
    """The decision of :meth:`lbm.solver.LBMSolver.check_health` on reduced figures."""
    bad, nonpos, rmin, u2max = (float(v) for v in stats)
    if bad:
        raise LBMHealthError(f"step {step}: density or velocity is NaN/inf at {int(bad)} "
                             "fluid nodes; the fluid diverged (lower the Mach number or the "
                             "body force, or raise tau)", step)
    if rmin <= 0:
        raise LBMHealthError(f"step {step}: density <= 0 (min {rmin:.4g}) at {int(nonpos)} "
                             "fluid nodes", step)
    ma = math.sqrt(u2max) / CS
    if not ma <= mach_limit:
        raise LBMHealthError(f"step {step}: lattice Mach number {ma:.4g} exceeds the limit "
                             f"{mach_limit:.4g} (|u| = {ma * CS:.4g}); reduce the driving "
                             "or refine the time step", step)
    return ma


def _slab_buffer(name: str, doc: str) -> property:
    """A read-write property of :class:`MpiLattice` that is the extended slab solver's
    population buffer ``name`` (``f`` or ``f_next``), so a coupled driver's step kernels
    and :meth:`lbm.solver.LBMSolver.swap` act on the slab's arrays."""
    def get(self: MpiLattice) -> np.ndarray:
        return getattr(self.slab.solver, name)

    def put(self: MpiLattice, value: np.ndarray) -> None:
        setattr(self.slab.solver, name, value)

    return property(get, put, doc=doc)


class MpiLattice:
    """The lattice over the ranks of an mpi4py communicator, one z slab per rank.

    Parameters
    ----------
    comm : ``mpi4py.MPI.Comm`` (e.g. ``MPI.COMM_WORLD``, the one LIGGGHTS was opened with).
    shape : (nz, ny, nx) of the global lattice.
    tau : BGK relaxation time (Eq. 1).
    planes : the ``comm.size + 1`` slab planes (lattice units, see :func:`slab_bounds`),
        e.g. LIGGGHTS' sub-domain bounds converted to lattice units; default
        :func:`uniform_planes`.  Every rank must pass the same planes.
    **kwargs : ``periodic``, ``solid`` (global mask), ``body_force``, ``forcing``,
        ``dtype``, ``mach_limit`` of :class:`LatticeSlab`.

    Attributes
    ----------
    slab : this rank's :class:`LatticeSlab`.
    bounds : every rank's ``(k0, k1)``.
    lower, upper : the neighbour ranks (``MPI.PROC_NULL`` at a non-periodic end).
    exchange_s : wall time spent in :meth:`exchange` so far, s.
    exchanges : number of exchanges so far.
    shape : (nz, ny, nx) of the **global** lattice; ``tau``, ``periodic``, ``dtype``,
        ``body_force``, ``mach_limit``: as :class:`lbm.solver.LBMSolver` (``periodic``
        the global flags).
    """

    def __init__(self, comm: object, shape: Sequence[int], tau: float, *,
                 planes: Sequence[float] | np.ndarray | None = None,
                 **kwargs: object) -> None:
        try:
            from mpi4py import MPI
        except ImportError as exc:  # the optional extra
            raise ImportError("MpiLattice needs mpi4py (the `mpi` extra: pip install "
                              "'.[mpi]', see docs/mpi-design.md)") from exc
        if not isinstance(comm, MPI.Comm):
            raise TypeError(f"comm must be an mpi4py.MPI.Comm; got {type(comm).__name__}")
        self._mpi = MPI
        self.comm = comm
        rank, size = comm.Get_rank(), comm.Get_size()
        if not isinstance(shape, Sequence) or len(shape) != 3:
            raise TypeError(f"shape must be 3 ints (nz, ny, nx); got {shape!r}")
        nz = integer("shape[0]", shape[0], ge=1)
        p = uniform_planes(nz, size) if planes is None else real_array("planes", planes)
        if p.shape != (size + 1,):
            raise ValueError(f"planes must hold comm.size + 1 = {size + 1} values; "
                             f"got shape {p.shape}")
        self.bounds = slab_bounds(nz, p)
        self.slab = LatticeSlab(shape, self.bounds[rank], tau, **kwargs)
        lower, upper = neighbour_ranks(rank, size, self.slab.periodic[2])
        self.lower = MPI.PROC_NULL if lower is None else lower
        self.upper = MPI.PROC_NULL if upper is None else upper
        self.exchange_s = 0.0
        self.exchanges = 0
        self.shape = self.slab.global_shape
        solver = self.slab.solver
        self.tau, self.dtype, self.mach_limit = solver.tau, solver.dtype, solver.mach_limit
        self.periodic = self.slab.periodic
        self.exchange()  # the ghost planes of the rest state the solver starts in

    @property
    def body_force(self) -> np.ndarray:
        """G (lattice units, x, y, z), as :attr:`lbm.solver.LBMSolver.body_force`."""
        return self.slab.solver.body_force

    @property
    def root(self) -> bool:
        """Whether this is rank 0 (the rank :meth:`density` and :meth:`velocity` fill)."""
        return self.comm.Get_rank() == 0

    # -- the LBMSolver interface of a coupled driver ----------------------------------
    f = _slab_buffer("f", "Post-collision populations of the extended slab, "
                          "(15, n_own + 2, ny, nx).")
    f_next = _slab_buffer("f_next", "The buffer the next step of the extended slab writes "
                                    "into.")

    def swap(self) -> None:
        """:meth:`lbm.solver.LBMSolver.swap` of the extended slab, then :meth:`exchange`
        (collective): after a step kernel the caller ran on :attr:`f` / :attr:`f_next`
        (e.g. the IMB step of :class:`lbm.parallel_imb.SlabIMB`)."""
        self.slab.solver.swap()
        self.exchange()

    def populations(self) -> np.ndarray:
        """A copy of this rank's own post-collision populations (15, n_own, ny, nx)."""
        return self.slab.populations()

    def get_state(self) -> tuple[int, np.ndarray]:
        """``(time_step, own populations)`` of this rank (its share of a checkpoint)."""
        return self.time_step, self.populations()

    def set_state(self, state: tuple[int, np.ndarray]) -> None:
        """Restore this rank's :meth:`get_state`, then :meth:`exchange` (collective)."""
        step, f = state
        f = np.asarray(f)
        s = self.slab
        want = (Q, s.n_own) + s.global_shape[1:]
        if f.shape != want:
            raise ValueError(f"state populations must have this rank's own shape {want}; "
                             f"got {f.shape}")
        s.solver.f[:, s.own] = f
        s.solver.time_step = int(step)
        self.exchange()

    def gather_planes(self, own: np.ndarray, root: int = 0) -> np.ndarray:
        """The global (..., nz, ny, nx) field of every rank's ``own`` (..., n_own, ny, nx)
        on ``root``; an empty array (0,) on the others (collective)."""
        mine = np.ascontiguousarray(own)
        lead = mine.shape[:-3]
        nz, ny, nx = self.shape
        counts = [int(np.prod(lead, dtype=np.int64)) * (k1 - k0) * ny * nx
                  for k0, k1 in self.bounds]
        if self.comm.Get_rank() != root:
            self.comm.Gatherv(mine.reshape(-1), None, root=root)
            return np.zeros(0, dtype=mine.dtype)
        flat = np.empty(sum(counts), dtype=mine.dtype)
        self.comm.Gatherv(mine.reshape(-1), (flat, counts), root=root)
        out = np.empty(lead + (nz, ny, nx), dtype=mine.dtype)
        start = 0
        for (k0, k1), c in zip(self.bounds, counts, strict=True):
            out[..., k0:k1, :, :] = flat[start:start + c].reshape(lead + (k1 - k0, ny, nx))
            start += c
        return out

    def density(self, root: int = 0) -> np.ndarray:
        """Density rho[z, y, x] of the global lattice on ``root`` (Eq. 2, lattice units; 0
        at solid nodes), an empty array on the other ranks (collective)."""
        return self.gather_planes(self.slab.solver.density()[self.slab.own], root)

    def velocity(self, root: int = 0) -> np.ndarray:
        """Velocity u[3, z, y, x] of the global lattice on ``root`` (Eq. 3, lattice units),
        an empty array on the other ranks (collective)."""
        return self.gather_planes(self.slab.solver.velocity()[:, self.slab.own], root)

    @property
    def solver(self) -> LBMSolver:
        """The extended slab's solver (see :class:`LatticeSlab`)."""
        return self.slab.solver

    @property
    def time_step(self) -> int:
        """Steps done since :meth:`initialize`."""
        return self.slab.solver.time_step

    @property
    def halo_bytes_sent(self) -> int:
        """Bytes this rank sends per exchange (one face buffer per neighbour)."""
        n = (self.lower != self._mpi.PROC_NULL) + (self.upper != self._mpi.PROC_NULL)
        return int(n) * self.slab.face_bytes

    def initialize(self, rho: float | np.ndarray = 1.0, u: np.ndarray | None = None) -> None:
        """:meth:`LatticeSlab.initialize` on the own planes, then one exchange."""
        self.slab.initialize(rho, u)
        self.exchange()

    def exchange(self) -> None:
        """Fill the ghost planes from the neighbours (non-blocking, both faces at once)."""
        MPI, s = self._mpi, self.slab
        t0 = time.perf_counter()
        reqs = [self.comm.Irecv(s.recv_lower, source=self.lower, tag=TAG_UP),
                self.comm.Irecv(s.recv_upper, source=self.upper, tag=TAG_DOWN)]
        s.pack()
        reqs.append(self.comm.Isend(s.send_up, dest=self.upper, tag=TAG_UP))
        reqs.append(self.comm.Isend(s.send_down, dest=self.lower, tag=TAG_DOWN))
        MPI.Request.Waitall(reqs)
        s.unpack()
        self.exchange_s += time.perf_counter() - t0
        self.exchanges += 1

    def step(self, n: int = 1, kernel: object = None) -> None:
        """``n`` steps: each a step of the extended slab, then :meth:`exchange`.

        ``kernel`` is passed to :meth:`lbm.solver.LBMSolver.step` (the same protocol,
        on the extended slab's arrays).
        """
        n = integer("n", n, ge=0)
        for _ in range(n):
            self.slab.solver.step(1, kernel)
            self.exchange()

    def gather(self, root: int = 0) -> np.ndarray | None:
        """The global post-collision populations (15, nz, ny, nx) on ``root``, else None."""
        out = self.gather_planes(self.slab.populations(), root)
        return out if self.comm.Get_rank() == root else None

    def check_health(self, step: int | None = None) -> float:
        """:meth:`lbm.solver.LBMSolver.check_health` over all ranks (collective).

        The four figures of :meth:`LatticeSlab.health_stats` are reduced over the ranks
        (sum, sum, min, max), so every rank takes the same decision at the same step and
        raises the same :class:`~lbm.solver.LBMHealthError`, or returns the same Mach.
        """
        MPI = self._mpi
        local = self.slab.health_stats()
        counts = np.empty(2)
        self.comm.Allreduce(np.ascontiguousarray(local[:2]), counts, op=MPI.SUM)
        extremes = np.empty(2)
        self.comm.Allreduce(np.array([-local[2], local[3]]), extremes, op=MPI.MAX)
        stats = np.array([counts[0], counts[1], -extremes[0], extremes[1]])
        step = self.time_step if step is None else int(step)
        return _raise_unhealthy(stats, step, self.slab.solver.mach_limit)
