"""The D3Q15 lattice Boltzmann solver (Leonardi et al. 2016, Eqs. 1-9): state and stepping.

:class:`LBMSolver` owns the population buffers, the wall mask and the parameters,
validates everything before allocating, and advances the fluid with the fused kernel of
:mod:`lbm.kernels` (or a kernel supplied by other code, see the class docstring).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from lbm.aa import (
    STREAMED,
    SWAPPED,
    aa_canonical,
    aa_load_swapped,
    aa_step_local,
    aa_step_local_serial,
    aa_step_stream,
    aa_step_stream_serial,
    row_buffer_shape,
)
from lbm.arguments import choice, integer, vector3
from lbm.boundaries import check_solid_mask
from lbm.equilibrium import equilibrium
from lbm.forcing import check_forcing
from lbm.kernels import (
    SERIAL_BELOW_NODES,
    kernel_constants,
    make_scratch,
    stream_collide_pull,
    stream_collide_pull_serial,
)
from lbm.lattice import Q, W
from lbm.macroscopic import health_stats, moments
from lbm.reference import collide_reference
from lbm.units import CS, DEFAULT_MACH_LIMIT, LatticeUnits, check_mach, check_tau

#: Accepted values of ``scheme``.
SCHEMES: tuple[str, ...] = ("two_array", "aa")

#: z slabs converted at a time when an ``"aa"`` solver computes fields (bounded memory).
_AA_BLOCK_SLABS = 8

#: Accepted population dtypes.
DTYPES: tuple[np.dtype, ...] = (np.dtype(np.float64), np.dtype(np.float32))


def check_dtype(dtype: object) -> np.dtype:
    """The population dtype ``dtype`` as a numpy dtype; raises unless it is in :data:`DTYPES`."""
    try:
        dt = np.dtype(dtype)
    except TypeError:
        raise TypeError(f"dtype must be one of float64, float32; got {dtype!r}") from None
    if dt not in DTYPES:
        raise ValueError(f"dtype must be one of float64, float32; got {dt}")
    return dt

#: A step kernel: reads post-collision populations of t from the first array and writes
#: those of t + 1 into the second (both (15, nz, ny, nx), distinct).
StepKernel = Callable[[np.ndarray, np.ndarray], None]


class LBMHealthError(FloatingPointError):
    """The fluid state went bad (NaN, negative density, Mach above the limit).

    Attributes
    ----------
    step : the solver step at which the bad state was detected.
    """

    def __init__(self, message: str, step: int) -> None:
        super().__init__(message)
        self.step = step


def aligned_empty(shape: tuple[int, ...], dtype: np.dtype | type,
                  alignment: int = 64) -> np.ndarray:
    """Uninitialised C-contiguous array whose data starts on an ``alignment``-byte boundary.

    Allocates ``alignment`` bytes more than needed and slices to the boundary (aligned
    population rows let the vectorised kernel use aligned loads and stores: +15-25 %
    measured on the two-array kernel).
    """
    dt = np.dtype(dtype)
    nbytes = int(np.prod(shape)) * dt.itemsize
    raw = np.empty(nbytes + alignment, dtype=np.uint8)
    offset = (-raw.ctypes.data) % alignment
    return raw[offset:offset + nbytes].view(dt).reshape(shape)


def _periodic_flags(periodic: object) -> tuple[bool, bool, bool]:
    if isinstance(periodic, (bool, np.bool_)):
        return (bool(periodic),) * 3
    if (not isinstance(periodic, Sequence) or len(periodic) != 3
            or not all(isinstance(p, (bool, np.bool_)) for p in periodic)):
        raise TypeError("periodic must be a bool or a sequence of 3 bools (x, y, z); "
                        f"got {periodic!r}")
    return tuple(bool(p) for p in periodic)  # type: ignore[return-value]


def _two_array_buffer(name: str, doc: str) -> property:
    """Property ``name`` of :class:`LBMSolver` backed by ``_<name>``: a population buffer
    that only the ``"two_array"`` scheme has (reading or setting it raises otherwise)."""
    attr = "_" + name

    def get(self: LBMSolver) -> np.ndarray:
        if getattr(self, attr) is None:
            self._two_array_only(name)
        return getattr(self, attr)

    def set_(self: LBMSolver, value: np.ndarray) -> None:
        if getattr(self, attr) is None:
            self._two_array_only(name)
        setattr(self, attr, value)

    return property(get, set_, doc=doc)


class LBMSolver:
    """D3Q15 BGK fluid with body force and half-way bounce-back walls, lattice units.

    Parameters
    ----------
    shape : (nz, ny, nx), the number of nodes (each >= 1).
    tau : BGK relaxation time (Eq. 1), > 1/2; ``nu = (tau - 1/2) / 3`` (Eq. 8).
    periodic : bool or (px, py, pz) in physical (x, y, z) order.  A non-periodic axis has
        half-way bounce-back no-slip walls on both domain faces (a closed box when none is
        periodic).  Default: periodic in all axes.
    solid : bool/uint8 array (nz, ny, nx) or None; nonzero nodes are solid (bounce-back
        walls of any shape, half-way between a fluid and a solid node).
    body_force : acceleration G (x, y, z) in lattice units (dx/dt^2); the force density
        is ``rho G`` (Eq. 9).
    forcing : ``"strack_cook"`` (Eq. 9, default) or ``"guo"`` (:mod:`lbm.forcing`).
    dtype : ``np.float64`` (default) or ``np.float32``, the population precision.
    scheme : ``"two_array"`` (default): two population buffers, fused pull kernel
        (:mod:`lbm.kernels`); the reference, and the one the IMB coupling drives.
        ``"aa"``: one buffer updated in place by the AA pattern (:mod:`lbm.aa`): half
        the population memory and no write-allocate traffic; results equal the
        two-array scheme's to round-off.  Its buffer is not in the post-collision form
        at every step, so it has no :attr:`f`; read the state with :meth:`populations`,
        :meth:`get_state` and the field methods, and it takes no replacement kernel.
    mach_limit : largest lattice Mach number ``|u| / c_s`` accepted by :meth:`initialize`
        and :meth:`check_health` (default 0.3).

    Attributes (public, for coupling code)
    ----------------------------------------
    f : array (15, nz, ny, nx), the current state: **post-collision** populations of
        time step :attr:`time_step` (64-byte aligned, C-contiguous, :attr:`dtype`).
        Scheme ``"two_array"`` only (``"aa"`` raises; use :meth:`populations`).
    f_next : array like ``f``, the scratch buffer the next step writes into
        (``"two_array"`` only).
    solid : uint8 array (nz, ny, nx), the wall mask (read by the kernels, do not resize).
    periodic : (px, py, pz) bools.
    tau, omega : relaxation time and ``1 / tau``.
    body_force : float64 array (3,), G; change it with :meth:`set_body_force`.
    forcing : the forcing scheme name.
    consts : the scalar array the default kernel reads (:func:`lbm.kernels.kernel_constants`).
    scratch : per-thread row scratch of the default kernel, (n_threads, 19, nx).
    time_step : steps done since :meth:`initialize`.

    Step protocol (for replacing the kernel, e.g. the IMB coupling)
    ----------------------------------------------------------------
    ``step(n, kernel)`` runs, ``n`` times::

        kernel(self.f, self.f_next)   # read state t from f, write state t + 1 to f_next
        self.swap()                   # f, f_next = f_next, f; time_step += 1

    With ``kernel=None`` the default is
    ``stream_collide_pull(f, f_next, solid, consts, *periodic, scratch)``
    (:mod:`lbm.kernels`; its single-threaded twin below ``SERIAL_BELOW_NODES`` nodes).
    A replacement kernel must follow the same convention: ``f`` holds post-collision
    populations; it pulls ``f*_q(x - c_q)`` (bounce-back ``f*_opp(q)(x)`` from solid nodes
    and non-periodic faces), collides, adds the force with the same scheme (so that
    :meth:`velocity`, ``sum f* c / rho - G/2``, stays the half-force-corrected velocity),
    and writes every node of ``f_next`` (solid nodes: the rest state ``w_q``).  Code that
    runs its own loop may instead call its kernel and then :meth:`swap` itself.
    """

    def __init__(self, shape: Sequence[int], tau: float, *,
                 periodic: bool | Sequence[bool] = True,
                 solid: np.ndarray | None = None,
                 body_force: Sequence[float] = (0.0, 0.0, 0.0),
                 forcing: str = "strack_cook",
                 dtype: np.dtype | type = np.float64,
                 scheme: str = "two_array",
                 mach_limit: float = DEFAULT_MACH_LIMIT) -> None:
        # -- validate everything before allocating ------------------------------------
        if (not isinstance(shape, Sequence) or len(shape) != 3
                or not all(isinstance(n, (int, np.integer)) and not isinstance(n, bool)
                           for n in shape)):
            raise TypeError(f"shape must be 3 ints (nz, ny, nx); got {shape!r}")
        if min(shape) < 1:
            raise ValueError(f"shape must have every entry >= 1; got {tuple(shape)}")
        self.shape: tuple[int, int, int] = tuple(int(n) for n in shape)  # type: ignore
        self.tau = check_tau(tau)
        self.omega = 1.0 / self.tau
        self.periodic = _periodic_flags(periodic)
        g = vector3("body_force", body_force)
        self.forcing = check_forcing(forcing)
        self.dtype = check_dtype(dtype)
        self.scheme = choice("scheme", scheme, SCHEMES)
        check_mach(0.0, mach_limit)  # validates the limit itself
        self.mach_limit = float(mach_limit)
        self.solid = check_solid_mask(solid, self.shape)
        self._fluid = self.solid == 0
        self.body_force = g
        self.consts = kernel_constants(self.tau, tuple(g), self.forcing, self.dtype)
        # -- allocate ------------------------------------------------------------------
        if scheme == "aa":
            self._f = self._f_next = None
            self._buf = aligned_empty((Q,) + self.shape, self.dtype)
            self._aa_row = aligned_empty(row_buffer_shape(self.shape[2]), self.dtype)
            self._aa_row.fill(0)
            self._phase = SWAPPED
            self.scratch = None
        else:
            self._f = aligned_empty((Q,) + self.shape, self.dtype)
            self._f_next = aligned_empty((Q,) + self.shape, self.dtype)
            self._buf = None
            self.scratch = make_scratch(self.shape[2], self.dtype)
        self.time_step = 0
        self.initialize()

    @classmethod
    def from_si(cls, shape: Sequence[int], units: LatticeUnits,
                kinematic_viscosity_m2_s: float,
                body_acceleration_m_s2: Sequence[float] = (0.0, 0.0, 0.0),
                **kwargs: object) -> LBMSolver:
        """Solver for a fluid given in SI: tau from Eq. 8 and G in lattice units.

        Parameters
        ----------
        shape : (nz, ny, nx).
        units : the SI scales (:class:`lbm.units.LatticeUnits`).
        kinematic_viscosity_m2_s : fluid viscosity (m^2/s).
        body_acceleration_m_s2 : body-force acceleration (x, y, z), m/s^2.
        **kwargs : the other :class:`LBMSolver` keywords.
        """
        if not isinstance(units, LatticeUnits):
            raise TypeError(f"units must be a LatticeUnits; got {type(units).__name__}")
        g = vector3("body_acceleration_m_s2", body_acceleration_m_s2)
        return cls(shape, units.tau(kinematic_viscosity_m2_s),
                   body_force=tuple(units.to_lattice(g, "acceleration")), **kwargs)

    # -- state ---------------------------------------------------------------------------
    def _two_array_only(self, what: str) -> None:
        raise AttributeError(
            f"LBMSolver.{what} exists only with scheme='two_array'; this solver uses "
            "scheme='aa', whose single in-place buffer is not in post-collision form at "
            "every step: read the state with populations() or get_state()")

    f = _two_array_buffer("f", "Post-collision populations of the current step (scheme "
                          "``\"two_array\"``).")
    f_next = _two_array_buffer("f_next", "The buffer the next step writes into (scheme "
                               "``\"two_array\"``).")

    def swap(self) -> None:
        """Exchange :attr:`f` and :attr:`f_next` and count one step (see the step protocol)."""
        if self._f is None:
            self._two_array_only("swap()")
        self._f, self._f_next = self._f_next, self._f
        self.time_step += 1

    def _blocks(self):
        """``(k0, f_block)`` over the z slabs: post-collision populations, any scheme.

        Two-array: one view of the whole of :attr:`f`.  AA: copies of
        ``_AA_BLOCK_SLABS`` slabs at a time, converted from the in-place buffer.
        """
        if self._buf is None:
            yield 0, self._f
            return
        nz, ny, nx = self.shape
        out = np.empty((Q, min(_AA_BLOCK_SLABS, nz), ny, nx), dtype=self.dtype)
        for k0 in range(0, nz, _AA_BLOCK_SLABS):
            block = out[:, :min(_AA_BLOCK_SLABS, nz - k0)]
            aa_canonical(self._buf, self._phase, self.solid, *self.periodic, k0, block)
            yield k0, block

    def populations(self) -> np.ndarray:
        """A copy of the post-collision populations ``f*`` (15, nz, ny, nx), any scheme."""
        if self._buf is None:
            return self._f.copy()
        f = np.empty((Q,) + self.shape, dtype=self.dtype)
        for k0, block in self._blocks():
            f[:, k0:k0 + block.shape[1]] = block
        return f

    def set_body_force(self, body_force: Sequence[float]) -> None:
        """Change G (lattice units, x, y, z); takes effect at the next step."""
        self.body_force = vector3("body_force", body_force)
        self.consts = kernel_constants(self.tau, tuple(self.body_force), self.forcing,
                                       self.dtype)

    def initialize(self, rho: float | np.ndarray = 1.0, u: np.ndarray | None = None) -> None:
        """Set the fluid to density ``rho`` and (half-force-corrected) velocity ``u``.

        The pre-collision populations are taken as the equilibrium (Eqs. 4-6) at the
        momentum ``rho u - F/2`` and collided once, so that :meth:`density` and
        :meth:`velocity` return exactly ``rho`` and ``u`` at the fluid nodes.  Solid
        nodes get the rest state.  Resets :attr:`time_step` to 0.

        Parameters
        ----------
        rho : scalar or array (nz, ny, nx), > 0 (lattice units).
        u : array (3, nz, ny, nx) or None (rest), lattice units; Mach number checked.
        """
        rho_a = np.broadcast_to(np.asarray(rho, dtype=np.float64), self.shape) \
            if np.ndim(rho) == 0 else np.asarray(rho, dtype=np.float64)
        if rho_a.shape != self.shape:
            raise ValueError(f"rho must be a scalar or of shape {self.shape}; "
                             f"got {rho_a.shape}")
        if not np.isfinite(rho_a).all() or (rho_a[self._fluid] <= 0).any():
            raise ValueError("rho must be finite and > 0 at every fluid node")
        if u is None:
            u_a = np.zeros((3,) + self.shape)
        else:
            u_a = np.asarray(u, dtype=np.float64)
            if u_a.shape != (3,) + self.shape:
                raise ValueError(f"u must have shape (3, nz, ny, nx) = {(3,) + self.shape}; "
                                 f"got {u_a.shape}")
            if not np.isfinite(u_a).all():
                raise ValueError("u must be finite")
            speed = np.sqrt((u_a * u_a).sum(axis=0))[self._fluid]
            check_mach(float(speed.max()) if speed.size else 0.0, self.mach_limit,
                       what="initial velocity")
        rest = W.reshape(-1, 1, 1)
        half_g = 0.5 * self.body_force.reshape(3, 1, 1, 1)
        for k in range(self.shape[0]):  # slab by slab: bounded temporary memory
            fluid = self._fluid[k:k + 1]
            f_pre = equilibrium(np.where(fluid, rho_a[k:k + 1], 1.0), u_a[:, k:k + 1] - half_g)
            f_post = collide_reference(f_pre, self.tau, self.body_force, self.forcing)
            slab = np.where(fluid[None], f_post, rest[..., None])
            if self._buf is None:
                self._f[:, k] = slab[:, 0]
            else:
                aa_load_swapped(slab, self._buf, k)
        if self._buf is None:
            self._f_next[...] = self._f
        else:
            self._phase = SWAPPED
        self.time_step = 0

    def get_state(self) -> tuple[int, np.ndarray]:
        """A copy ``(time_step, f)`` of the current state (post-collision populations)."""
        return self.time_step, self.populations()

    def set_state(self, state: tuple[int, np.ndarray]) -> None:
        """Restore a state returned by :meth:`get_state`."""
        step, f = state
        f = np.asarray(f)
        if f.shape != (Q,) + self.shape:
            raise ValueError(f"state populations must have shape {(Q,) + self.shape}; "
                             f"got {f.shape}")
        if self._buf is None:
            self._f[...] = f
        else:
            aa_load_swapped(f, self._buf)
            self._phase = SWAPPED
        self.time_step = int(step)

    # -- stepping --------------------------------------------------------------------------
    def step(self, n: int = 1, kernel: StepKernel | None = None) -> None:
        """Advance ``n`` time steps (see the step protocol in the class docstring).

        Parameters
        ----------
        n : number of steps, >= 0.
        kernel : ``kernel(f_src, f_dst)`` replacing the default fused kernel, or None.
        """
        n = integer("n", n, ge=0)
        if kernel is not None and not callable(kernel):
            raise TypeError(f"kernel must be callable(f_src, f_dst) or None; got {kernel!r}")
        if kernel is not None and self._buf is not None:
            raise ValueError("a replacement kernel needs scheme='two_array' (it reads f and "
                             "writes f_next); this solver uses scheme='aa'")
        px, py, pz = self.periodic
        if self._buf is not None:
            self._step_aa(n)
            return
        default = (stream_collide_pull_serial if math.prod(self.shape) < SERIAL_BELOW_NODES
                   else stream_collide_pull)
        for _ in range(n):
            if kernel is None:
                default(self._f, self._f_next, self.solid, self.consts, px, py, pz,
                                    self.scratch)
            else:
                kernel(self._f, self._f_next)
            self.swap()

    def _step_aa(self, n: int) -> None:
        """``n`` AA steps, alternating the streaming and the local kernel."""
        serial = math.prod(self.shape) < SERIAL_BELOW_NODES
        stream = aa_step_stream_serial if serial else aa_step_stream
        local = aa_step_local_serial if serial else aa_step_local
        buf, solid, consts = self._buf, self.solid, self.consts
        px, py, pz = self.periodic
        for _ in range(n):
            if self._phase == SWAPPED:
                stream(buf, solid, consts, px, py, pz, self._aa_row)
                self._phase = STREAMED
            else:
                local(buf, solid, consts)
                self._phase = SWAPPED
            self.time_step += 1

    # -- macroscopic fields ------------------------------------------------------------------
    def _moments(self) -> tuple[np.ndarray, np.ndarray]:
        rho = np.empty(self.shape, dtype=self.dtype)
        u = np.empty((3,) + self.shape, dtype=self.dtype)
        g = self.body_force
        for k0, f in self._blocks():
            k1 = k0 + f.shape[1]
            if k0 == 0 and k1 == self.shape[0]:
                moments(f, self.solid, g[0], g[1], g[2], rho, u)
            else:
                r, v = np.empty(f.shape[1:], dtype=self.dtype), np.empty((3,) + f.shape[1:],
                                                                        dtype=self.dtype)
                moments(f, self.solid[k0:k1], g[0], g[1], g[2], r, v)
                rho[k0:k1], u[:, k0:k1] = r, v
        return rho, u

    def density(self) -> np.ndarray:
        """Density rho[z, y, x] (Eq. 2, lattice units); 0 at solid nodes."""
        return self._moments()[0]

    def velocity(self) -> np.ndarray:
        """Half-force-corrected velocity u[3, z, y, x] (Eq. 3, lattice units); 0 at solids."""
        return self._moments()[1]

    def total_mass(self) -> float:
        """Sum of the density over the fluid nodes (float64 accumulation)."""
        return float(self.density().sum(dtype=np.float64))

    def total_momentum(self) -> np.ndarray:
        """Sum of ``rho u`` over the fluid nodes, array (3,) (x, y, z), float64."""
        rho, u = self._moments()
        return (rho[None].astype(np.float64) * u).reshape(3, -1).sum(axis=1)

    def check_health(self, step: int | None = None) -> float:
        """Raise :class:`LBMHealthError` on NaN/inf, density <= 0 or Mach above the limit.

        Parameters
        ----------
        step : step number for the message (default :attr:`time_step`).

        Returns
        -------
        The largest lattice Mach number ``|u| / c_s`` over the fluid nodes.
        """
        step = self.time_step if step is None else int(step)
        g = self.body_force
        stats = np.empty((self.shape[0], 4))
        for k0, f in self._blocks():  # one pass, no fields
            k1 = k0 + f.shape[1]
            health_stats(f, self.solid[k0:k1], g[0], g[1], g[2], stats[k0:k1])
        bad = int(stats[:, 0].sum())
        if bad:
            raise LBMHealthError(f"step {step}: density or velocity is NaN/inf at {bad} "
                                 "fluid nodes; the fluid diverged (lower the Mach number "
                                 "or the body force, or raise tau)", step)
        rmin = float(stats[:, 2].min())
        if rmin <= 0:
            raise LBMHealthError(f"step {step}: density <= 0 (min {rmin:.4g}) at "
                                 f"{int(stats[:, 1].sum())} fluid nodes", step)
        speed_max = math.sqrt(float(stats[:, 3].max()))
        ma = speed_max / CS
        if not ma <= self.mach_limit:
            raise LBMHealthError(f"step {step}: lattice Mach number {ma:.4g} exceeds the "
                                 f"limit {self.mach_limit:.4g} (|u| = {ma * CS:.4g}); "
                                 "reduce the driving or refine the time step", step)
        return ma

    @property
    def bytes_per_cell(self) -> float:
        """Resident bytes per node of the populations and the mask."""
        buffers = ((self._buf,) if self._buf is not None else (self._f, self._f_next))
        return (sum(b.nbytes for b in buffers) + self.solid.nbytes) / math.prod(self.shape)
