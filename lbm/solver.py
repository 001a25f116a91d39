"""The D3Q15 lattice Boltzmann solver (Leonardi et al. 2016, Eqs. 1-9): state and stepping.

:class:`LBMSolver` owns the population buffers, the wall mask and the parameters,
validates everything before allocating, and advances the fluid with the fused kernel of
:mod:`lbm.kernels` (or a kernel supplied by other code, see the class docstring).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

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
SCHEMES: tuple[str, ...] = ("two_array",)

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


def _vector3(name: str, value: object) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be 3 real numbers (x, y, z); got {value!r}") from None
    if v.shape != (3,) or not np.isfinite(v).all():
        raise ValueError(f"{name} must be 3 finite numbers (x, y, z); got {value!r}")
    return v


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
    scheme : ``"two_array"``: two population buffers, fused pull kernel.
    mach_limit : largest lattice Mach number ``|u| / c_s`` accepted by :meth:`initialize`
        and :meth:`check_health` (default 0.3).

    Attributes (public, for coupling code)
    ----------------------------------------
    f : array (15, nz, ny, nx), the current state: **post-collision** populations of
        time step :attr:`time_step` (64-byte aligned, C-contiguous, :attr:`dtype`).
    f_next : array like ``f``, the scratch buffer the next step writes into.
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
        g = _vector3("body_force", body_force)
        self.forcing = check_forcing(forcing)
        self.dtype = check_dtype(dtype)
        if not isinstance(scheme, str) or scheme not in SCHEMES:
            raise ValueError(f"scheme must be one of {SCHEMES}; got {scheme!r}")
        self.scheme = scheme
        check_mach(0.0, mach_limit)  # validates the limit itself
        self.mach_limit = float(mach_limit)
        self.solid = check_solid_mask(solid, self.shape)
        self._fluid = self.solid == 0
        self.body_force = g
        self.consts = kernel_constants(self.tau, tuple(g), self.forcing, self.dtype)
        # -- allocate ------------------------------------------------------------------
        self.f = aligned_empty((Q,) + self.shape, self.dtype)
        self.f_next = aligned_empty((Q,) + self.shape, self.dtype)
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
        g = _vector3("body_acceleration_m_s2", body_acceleration_m_s2)
        return cls(shape, units.tau(kinematic_viscosity_m2_s),
                   body_force=tuple(units.to_lattice(g, "acceleration")), **kwargs)

    # -- state ---------------------------------------------------------------------------
    def swap(self) -> None:
        """Exchange :attr:`f` and :attr:`f_next` and count one step (see the step protocol)."""
        self.f, self.f_next = self.f_next, self.f
        self.time_step += 1

    def set_body_force(self, body_force: Sequence[float]) -> None:
        """Change G (lattice units, x, y, z); takes effect at the next step."""
        self.body_force = _vector3("body_force", body_force)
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
            self.f[:, k] = np.where(fluid[None], f_post, rest[..., None])[:, 0]
        self.f_next[...] = self.f
        self.time_step = 0

    def get_state(self) -> tuple[int, np.ndarray]:
        """A copy ``(time_step, f)`` of the current state, to keep the last good one."""
        return self.time_step, self.f.copy()

    def set_state(self, state: tuple[int, np.ndarray]) -> None:
        """Restore a state returned by :meth:`get_state`."""
        step, f = state
        f = np.asarray(f)
        if f.shape != self.f.shape:
            raise ValueError(f"state populations must have shape {self.f.shape}; "
                             f"got {f.shape}")
        self.f[...] = f
        self.time_step = int(step)

    # -- stepping --------------------------------------------------------------------------
    def step(self, n: int = 1, kernel: StepKernel | None = None) -> None:
        """Advance ``n`` time steps (see the step protocol in the class docstring).

        Parameters
        ----------
        n : number of steps, >= 0.
        kernel : ``kernel(f_src, f_dst)`` replacing the default fused kernel, or None.
        """
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f"n must be an int >= 0; got {n!r}")
        if kernel is not None and not callable(kernel):
            raise TypeError(f"kernel must be callable(f_src, f_dst) or None; got {kernel!r}")
        px, py, pz = self.periodic
        default = (stream_collide_pull_serial if math.prod(self.shape) < SERIAL_BELOW_NODES
                   else stream_collide_pull)
        for _ in range(int(n)):
            if kernel is None:
                default(self.f, self.f_next, self.solid, self.consts, px, py, pz,
                                    self.scratch)
            else:
                kernel(self.f, self.f_next)
            self.swap()

    # -- macroscopic fields ------------------------------------------------------------------
    def _moments(self) -> tuple[np.ndarray, np.ndarray]:
        rho = np.empty(self.shape, dtype=self.dtype)
        u = np.empty((3,) + self.shape, dtype=self.dtype)
        g = self.body_force
        moments(self.f, self.solid, g[0], g[1], g[2], rho, u)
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
        health_stats(self.f, self.solid, g[0], g[1], g[2], stats)  # one pass, no fields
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
        return (self.f.nbytes + self.f_next.nbytes + self.solid.nbytes) / math.prod(self.shape)
