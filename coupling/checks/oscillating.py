"""The driven oscillating sphere: a free sphere under ``F0 sin(omega t)`` in a periodic box.

The reference problem of Landau & Lifshitz, *Fluid Mechanics*, Sec. 24, problem 5
(:func:`lbm.analytic.oscillating_sphere_response`; valid for ``|X| << a`` in a container much
larger than ``a`` and the penetration depth ``delta``), which is also the physics of the seed
paper's single-particle test (Leonardi et al. 2016, Sec. 3.1: a charge ``q`` driven by
``q E0 sin(omega t)``, Eq. 22).

Why a lattice-unit set-up and not :class:`coupling.driver.CoupledSimulation`
-------------------------------------------------------------------------------
The coupled driver runs closed boxes only (``BoxDomain`` has six no-slip walls; the
fracture domain is not wired in), and walls are exactly what the reference excludes.  So
this module uses the same kernels as the driver -- :class:`lbm.imb.IMBCoupling` (Eqs. 14-21)
for the fluid and the hydrodynamic force, on populations of the fluid at rest
(:func:`lbm.equilibrium.equilibrium`) -- in a box periodic on all axes, and replaces LIGGGHTS with
the rigid-body update a single free sphere needs (no contacts: DEM substeps and the contact
stiffness play no part).  Everything here is in lattice units (dx = dt = 1, rho_f = 1).

Set-up
------
* A sphere of radius ``a`` (``radius`` lattice spacings) at the box centre, a cube of side
  ``L = round(box_over_radius * a)`` nodes, periodic on all axes.
* ``tau`` gives ``nu = (tau - 1/2) / 3`` (Eq. 8); the frequency follows from the chosen
  ``a / delta`` (``delta = sqrt(2 nu / omega)``), ``omega = 2 nu (a/delta)^2 / a^2``, so the
  physics (``a/delta``, density ratio, ``L/a``, ``|X|/a``) is the same at every resolution
  and every ``tau``.
* ``F0`` is chosen so that the reference amplitude is ``amplitude_over_radius * a``
  (``|X| << a``, the linear regime of the reference).
* The sphere moves along x only (y, z and the rotation are zero by symmetry; holding them
  keeps the lattice noise of the footprint out of the fit).  Per LBM step ``n``::

      F_n     = IMB force of step n (Eq. 20, momentum per step) + interior correction
      v_{n+1} = v_n + (F0 sin(omega (n + 1/2)) + F_n) / m_upd
      x_{n+1} = x_n + v_{n+1}

  **Interior fluid** (``interior``).  At covered nodes the solid operator drives the fluid
  inside the sphere towards the particle velocity and charges that momentum to the
  particle, so the IMB force also pays for accelerating the fluid the particle carries;
  the reference's ``m_p`` excludes it.  ``"measured"`` (default) gives the change of that
  momentum, ``P_int = sum_n B_n sum_q c_qx f_q(n)`` over the covered nodes, back to the
  particle each step (one step late: explicit, stable while ``P_int / v < m_p``) and
  uses ``m_upd = m_p``; ``"sphere"`` and ``"weights"`` instead use the constant mass
  ``m_upd = m_p - m_int`` with ``m_int = rho_f (4/3) pi a^3`` or ``sum_n B_n`` (Ladd's
  correction); ``"none"`` ignores it (the particle then carries ``m_p + P_int / v``).
  With Noble-Torczynski weights at small ``tau``, ``sum B`` is only 60-80 % of the sphere
  volume (partly covered nodes have ``B < eps``), which is why the measured momentum is
  the default.  The discrete momentum balance is exact in every model:
  ``m_p v + P_ext = I(t)``, ``P_ext = P_fluid - P_int`` and ``I = integral of F0 sin``.

Finite periodic box
-------------------
In a periodic box nothing holds the fluid: the total momentum equals the impulse ``I(t)``
given to the particle, so the exterior fluid moves with mean velocity
``U_f = P_ext / (M_fluid - sum B)`` (of order ``m_p / M_fluid`` of the
particle speed, ~1 % at ``L = 8 a``), and ``I(t) = F0 (1 - cos omega t) / omega`` has a mean
that makes everything drift.  The reference assumes the fluid at rest far away, so the
amplitude is measured **relative to the fluid's mean motion**: ``x_rel = x_p - X_f``,
``X_f = sum U_f``, and ``x_rel`` is fitted over the last ``fit_cycles`` cycles with
``A sin(omega t) + B cos(omega t) + c0 + c1 t`` (sinusoid + drift: the start-up transient
decays slowly because of the Basset memory).  The periodic images act through the dipole
far field of the oscillatory flow (the Stokeslet part is screened beyond ``delta``), a
correction of order ``(a/L)^3`` (0.2 % at ``L = 8 a``).  Measured at a/dx = 3: -3.5 % at
``L = 6 a`` and -3.0 % at ``L = 8 a`` (tests/validation/test_oscillating_sphere.py).

Compressibility
---------------
The lattice fluid has the sound speed ``c_s = 1/sqrt(3)``; the reference is incompressible.
The box's lowest sound mode ``2 pi c_s / L`` must lie well above ``omega``:
:attr:`OscillatingSphereCase.acoustic_ratio` ``= omega L / (2 pi c_s)``.  Measured at
a/dx = 4, ``L = 8 a``: +10 % error at tau = 1 (ratio 0.55); with ``interior = "sphere"``
+13 % at tau = 1, +5 % at tau = 0.7 (ratio 0.22) and +18 % with ``L = 12 a`` at tau = 1
(ratio 0.83): the error grows with the ratio, not with the box.
:meth:`OscillatingSphereCase.at_acoustic_ratio` chooses tau so the ratio is fixed (0.1 by
default) whatever the resolution.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np

from coupling.signals import fit_sinusoid_drift
from lbm.analytic import OscillatingSphereResponse, oscillating_sphere_response
from lbm.arguments import choice, integer, real
from lbm.equilibrium import equilibrium
from lbm.imb import OPERATORS, SOLID_FRACTION_METHODS, WEIGHTINGS, IMBCoupling
from lbm.lattice import C

__all__ = [
    "OscillatingSphereCase",
    "OscillatingSphereResult",
    "run_oscillating_sphere",
]

_CX = C[:, 0].astype(np.float64)
_CS = 1.0 / math.sqrt(3.0)

#: How the momentum of the fluid inside the sphere is given back to it (module docstring).
INTERIOR_MODELS: tuple[str, ...] = ("measured", "sphere", "weights", "none")
#: Population dtypes of :attr:`OscillatingSphereCase.precision`.
PRECISIONS: tuple[str, ...] = ("float64", "float32")


@dataclass(frozen=True)
class OscillatingSphereCase:
    """Parameters of one oscillating-sphere run (lattice units; validated on creation).

    Attributes
    ----------
    radius : sphere radius ``a`` in lattice spacings (> 0.5).
    a_over_delta : ``a / delta``, delta the viscous penetration depth ``sqrt(2 nu / omega)``;
        sets ``omega``.
    tau : BGK relaxation time (> 1/2, Eq. 8).
    box_over_radius : box side over ``a``; the side is rounded to whole nodes.
    density_ratio : ``rho_p / rho_f`` (> 1: the explicit update with ``m_p - m_int``).
    amplitude_over_radius : target reference amplitude ``|X| / a`` (sets ``F0``).
    cycles : driving cycles simulated.
    fit_cycles : the last cycles fitted (< ``cycles``).
    weighting, operator, solid_fraction, subcells : the IMB options of
        :class:`lbm.imb.IMBCoupling` (Eq. 15/16; Eq. 17/18/19; sub-cell or distance).
    interior : how the interior fluid's momentum is handled, one of
        :data:`INTERIOR_MODELS` (module docstring).
    force_interval : LBM steps between re-evaluations of the driving force (the EM force of
        the coupled driver, ``dem.em_interval / dem.substeps``); held constant in between
        at its value at the start of the interval.  1 evaluates it every step (midpoint).
    """

    radius: float = 4.0
    a_over_delta: float = 2.0
    tau: float = 1.0
    box_over_radius: float = 8.0
    density_ratio: float = 2.65
    amplitude_over_radius: float = 0.05
    cycles: float = 8.0
    fit_cycles: float = 4.0
    weighting: str = "noble_torczynski"
    operator: str = "nbb"
    solid_fraction: str = "subcell"
    subcells: int = 8
    force_interval: int = 1
    interior: str = "measured"
    precision: str = "float64"

    def __post_init__(self) -> None:
        real("radius", self.radius, gt=0.5)
        real("a_over_delta", self.a_over_delta, gt=0.0)
        t = real("tau", self.tau, gt=0.5)
        if t > 5.0:
            raise ValueError(f"tau must be <= 5 (BGK accuracy); got {self.tau!r}")
        real("box_over_radius", self.box_over_radius, gt=2.0)
        real("density_ratio", self.density_ratio, gt=1.0)
        x = real("amplitude_over_radius", self.amplitude_over_radius, gt=0.0)
        if x > 0.5:
            raise ValueError("amplitude_over_radius must be <= 0.5 (the reference is linear, "
                             f"|X| << a); got {self.amplitude_over_radius!r}")
        cyc = real("cycles", self.cycles, gt=0.0)
        fit = real("fit_cycles", self.fit_cycles, gt=0.0)
        if fit >= cyc:
            raise ValueError(f"fit_cycles must be < cycles = {cyc}; got {self.fit_cycles!r}")
        choice("weighting", self.weighting, WEIGHTINGS)
        choice("operator", self.operator, OPERATORS)
        choice("solid_fraction", self.solid_fraction, SOLID_FRACTION_METHODS)
        integer("subcells", self.subcells, ge=1)
        integer("force_interval", self.force_interval, ge=1)
        choice("interior", self.interior, INTERIOR_MODELS)
        choice("precision", self.precision, PRECISIONS)
        side = self.box_nodes
        if side < math.ceil(2.0 * self.radius) + 3:
            raise ValueError(f"box_over_radius: the box of {side} nodes is too small for a "
                             f"sphere of radius {self.radius} (need >= ceil(2a) + 3)")
        if self.omega * self.force_interval > 0.5 * math.pi:
            raise ValueError(f"force_interval = {self.force_interval} steps is more than a "
                             f"quarter period ({2 * math.pi / self.omega:.1f} steps)")

    @classmethod
    def at_acoustic_ratio(cls, radius: float, acoustic_ratio: float = 0.1,
                          **kwargs: object) -> OscillatingSphereCase:
        """The case whose ``tau`` makes :attr:`acoustic_ratio` equal ``acoustic_ratio``.

        The lattice fluid is weakly compressible (sound speed ``c_s = 1/sqrt(3)``); the
        reference is incompressible, which needs the box's lowest acoustic mode
        ``2 pi c_s / L`` well above ``omega``.  At fixed ``a/delta`` and ``L/a``,
        ``omega L / (2 pi c_s)`` is proportional to ``nu / a``, so a resolution study at
        fixed ``tau`` would mix the compressibility error into the resolution trend;
        fixing this ratio instead keeps the physics identical and sets
        ``nu = acoustic_ratio * 2 pi c_s a^2 / ((a/delta)^2 2 L)``.

        Parameters
        ----------
        radius : sphere radius (lattice spacings).
        acoustic_ratio : ``omega L / (2 pi c_s)``, in (0, 1).
        **kwargs : the other fields (not ``tau``).
        """
        r = real("acoustic_ratio", acoustic_ratio, gt=0.0)
        if r >= 1.0:
            raise ValueError(f"acoustic_ratio must be < 1 (below the first box mode); got {r}")
        if "tau" in kwargs:
            raise ValueError("at_acoustic_ratio chooses tau; do not pass tau")
        probe = cls(radius=radius, tau=1.0, **kwargs)  # validates the other fields
        side = probe.box_nodes
        nu = r * 2.0 * math.pi * _CS * probe.radius**2 / (probe.a_over_delta**2 * 2.0 * side)
        return cls(radius=radius, tau=0.5 + 3.0 * nu, **kwargs)

    # -- derived -------------------------------------------------------------------------
    @property
    def acoustic_ratio(self) -> float:
        """``omega L / (2 pi c_s)``: driving frequency over the box's lowest sound mode."""
        return self.omega * self.box_nodes / (2.0 * math.pi * _CS)

    @property
    def nu(self) -> float:
        """Kinematic viscosity ``(tau - 1/2) / 3`` (Eq. 8, lattice units)."""
        return (self.tau - 0.5) / 3.0

    @property
    def delta(self) -> float:
        """Viscous penetration depth ``a / (a/delta)`` (lattice spacings)."""
        return self.radius / self.a_over_delta

    @property
    def omega(self) -> float:
        """Angular frequency ``2 nu / delta^2`` (rad per step)."""
        return 2.0 * self.nu / (self.delta * self.delta)

    @property
    def period_steps(self) -> float:
        """Steps per driving cycle."""
        return 2.0 * math.pi / self.omega

    @property
    def box_nodes(self) -> int:
        """Side of the periodic cube (nodes)."""
        return round(self.box_over_radius * self.radius)

    @property
    def n_steps(self) -> int:
        """LBM steps of the run."""
        return math.ceil(self.cycles * self.period_steps)

    def reference(self, force_amplitude: float = 1.0) -> OscillatingSphereResponse:
        """Landau & Lifshitz response (lattice units) to ``force_amplitude``."""
        return oscillating_sphere_response(force_amplitude, self.omega, self.radius,
                                           self.density_ratio, 1.0, self.nu)

    @property
    def force_amplitude(self) -> float:
        """``F0`` giving the reference amplitude ``amplitude_over_radius * a``."""
        unit = self.reference(1.0).displacement_amplitude_m
        return self.amplitude_over_radius * self.radius / unit


@dataclass(frozen=True)
class OscillatingSphereResult:
    """Measured steady response of one :class:`OscillatingSphereCase`.

    Attributes
    ----------
    amplitude : fitted displacement amplitude relative to the fluid's mean motion (dx).
    amplitude_ref : Landau & Lifshitz ``|X|`` (dx).
    rel_error : ``amplitude / amplitude_ref - 1``.
    amplitude_absolute : the same fit of the particle's own displacement (dx), which
        includes the fluid's mean motion (diagnostic of the finite-box effect).
    phase_lag : fitted lag of the velocity behind the force (rad); reference ``phase_ref``.
    phase_ref : ``atan(omega M / R)`` (rad).
    drift : fitted drift velocity of ``x_rel`` over the fit window (dx per step).
    fit_residual : rms residual of the fit over the amplitude.
    max_mach : largest particle lattice Mach number ``|v| sqrt(3)``.
    steps, nodes : LBM steps and lattice nodes.
    wall_s : wall time of the stepping loop (s); mlups : nodes * steps / wall_s / 1e6.
    case : the case as a dict.
    """

    amplitude: float
    amplitude_ref: float
    rel_error: float
    amplitude_absolute: float
    phase_lag: float
    phase_ref: float
    drift: float
    fit_residual: float
    max_mach: float
    steps: int
    nodes: int
    wall_s: float
    mlups: float
    case: dict

    def to_dict(self) -> dict:
        """Plain-value dict (JSON-ready)."""
        return asdict(self)


def _interior_momentum(f: np.ndarray, imb: IMBCoupling) -> float:
    """x momentum of the fluid the particle carries, ``sum_n B_n sum_q c_qx f_q(n)``."""
    nodes = imb.cov_node[:imb.n_cov]
    flat = f.reshape(f.shape[0], -1)[:, nodes].astype(np.float64)
    return float(imb.cov_bsum[:imb.n_cov] @ (_CX @ flat))


def run_oscillating_sphere(case: OscillatingSphereCase) -> OscillatingSphereResult:
    """Run one case to its last cycle and fit the steady amplitude (see module docstring).

    Parameters
    ----------
    case : the parameters (lattice units).

    Returns
    -------
    OscillatingSphereResult

    Raises
    ------
    TypeError
        ``case`` is not an :class:`OscillatingSphereCase`.
    FloatingPointError
        The particle or the fluid went non-finite, or the particle's lattice Mach number
        exceeded 0.3, with the step number.
    """
    if not isinstance(case, OscillatingSphereCase):
        raise TypeError(f"case must be an OscillatingSphereCase; got {type(case).__name__}")
    n = case.box_nodes
    shape = (n, n, n)
    a = float(case.radius)
    omega = case.omega
    dtype = np.dtype(case.precision)
    f = equilibrium(np.ones(shape), np.zeros((3,) + shape)).astype(dtype)  # fluid at rest
    f_next = np.empty_like(f)
    imb = IMBCoupling(shape, case.tau, periodic=(True, True, True), weighting=case.weighting,
                      operator=case.operator, solid_fraction=case.solid_fraction,
                      subcells=case.subcells, dtype=dtype)
    centre = np.full((1, 3), 0.5 * n)
    pos = centre.copy()
    vel = np.zeros((1, 3))
    omegas = np.zeros((1, 3))
    imb.set_particles(pos, [a], vel, omegas)
    volume = 4.0 / 3.0 * math.pi * a**3
    m_p = case.density_ratio * volume
    if case.interior == "sphere":
        m_int = volume  # rho_f = 1
    elif case.interior == "weights":
        m_int = float(imb.weight_field().sum())
    else:  # "measured" (momentum given back each step) or "none"
        m_int = 0.0
    measured = case.interior == "measured"
    m_upd = m_p - m_int
    p_int = 0.0
    m_bsum = float(imb.weight_field().sum())
    mass_total = float(f.sum(dtype=np.float64))
    f0 = case.force_amplitude
    steps = case.n_steps
    x_p = np.empty(steps + 1)
    x_f = np.empty(steps + 1)
    x_p[0] = 0.0
    x_f[0] = 0.0
    xf = 0.0
    v = 0.0
    vmax = 0.0
    k = case.force_interval
    drive = 0.0
    t0 = time.perf_counter()
    for s in range(steps):
        if k == 1:
            drive = f0 * math.sin(omega * (s + 0.5))
        elif s % k == 0:
            drive = f0 * math.sin(omega * s)
        imb.step(f, f_next)
        f, f_next = f_next, f
        force = drive + imb.force[0, 0]
        if measured:
            p_new = _interior_momentum(f, imb)
            force += p_new - p_int
            p_int = p_new
        v += force / m_upd
        if not math.isfinite(v) or abs(v) * math.sqrt(3.0) > 0.3:
            raise FloatingPointError(f"oscillating sphere: particle velocity {v!r} (lattice "
                                     f"Mach > 0.3 or non-finite) at step {s + 1}")
        vmax = max(vmax, abs(v))
        pos[0, 0] = centre[0, 0] + x_p[s] + v
        vel[0, 0] = v
        imb.update_particles(pos, vel, omegas)
        p_fluid = float(f.sum(axis=(1, 2, 3), dtype=np.float64) @ _CX)
        if measured:
            u_f = (p_fluid - p_int) / (mass_total - m_bsum)
        else:
            u_f = (p_fluid - m_int * v) / (mass_total - m_int)
        xf += u_f
        x_p[s + 1] = x_p[s] + v
        x_f[s + 1] = xf
    wall = time.perf_counter() - t0
    if not np.isfinite(f).all():
        raise FloatingPointError(f"oscillating sphere: the fluid diverged by step {steps}")
    first = math.floor((case.cycles - case.fit_cycles) * case.period_steps)
    t = np.arange(first, steps + 1, dtype=np.float64)
    amp, psi, drift, resid = fit_sinusoid_drift(t, x_p[first:] - x_f[first:], omega)
    amp_abs, *_ = fit_sinusoid_drift(t, x_p[first:], omega)
    ref = case.reference(f0)
    lag = (psi - 0.5 * math.pi + math.pi) % (2.0 * math.pi) - math.pi
    return OscillatingSphereResult(
        amplitude=amp, amplitude_ref=ref.displacement_amplitude_m,
        rel_error=amp / ref.displacement_amplitude_m - 1.0, amplitude_absolute=amp_abs,
        phase_lag=lag, phase_ref=ref.phase_lag_rad, drift=drift, fit_residual=resid,
        max_mach=vmax * math.sqrt(3.0), steps=steps, nodes=n**3, wall_s=wall,
        mlups=n**3 * steps / wall / 1e6 if wall > 0 else math.inf, case=asdict(case))
