"""The driven oscillating sphere: a free sphere under ``F0 sin(omega t)`` in a periodic box.

The reference problem of Landau & Lifshitz, *Fluid Mechanics*, Sec. 24, problem 5
(:func:`lbm.analytic.oscillating_sphere_response`; valid for ``|X| << a`` in a container much
larger than ``a`` and the penetration depth ``delta``), which is also the physics of the seed
paper's single-particle test (Leonardi et al. 2016, Sec. 3.1: a charge ``q`` driven by
``q E0 sin(omega t)``, Eq. 22).

Two paths
---------
``emlbdem validate oscillating`` (:func:`run_driver_case`, :func:`main`) runs the problem
through what users run: :class:`coupling.driver.CoupledSimulation` and LIGGGHTS, in a box
periodic on all axes (``[domain] periodic``) with the inner-fluid correction
(``lattice.inner_fluid = "measured"``), the scene built in SI units from the lattice case
(:func:`driver_scene`).  The side path (:func:`run_oscillating_sphere`) keeps the same
kernels -- :class:`lbm.imb.IMBCoupling` (Eqs. 14-21) on populations of the fluid at rest
(:func:`lbm.equilibrium.equilibrium`) -- and replaces LIGGGHTS with the rigid-body update a
single free sphere needs (no contacts: DEM substeps and the contact stiffness play no
part); it is kept as a cross-check of the driver and for the trade-off study's knobs
(tests/validation/test_oscillating_sphere.py checks that both agree).  The side path is
in lattice units (dx = dt = 1, rho_f = 1).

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

import argparse
import json
import math
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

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


# ----------------------------------------------------------------------------------
# The product path: ``emlbdem validate oscillating`` through CoupledSimulation + LIGGGHTS
# ----------------------------------------------------------------------------------

#: a/dx of ``validate oscillating`` (its JSON table).
DRIVER_RADII: tuple[float, ...] = (2.0, 3.0, 4.0, 6.0)
#: Acceptance: amplitude and velocity lag within 5 % of Landau & Lifshitz at a/dx = 4.
DRIVER_TARGET = 0.05
DRIVER_TARGET_RADIUS = 4.0
#: The physics of the driver runs (that of the side path's tests): a periodic cube of
#: side 6 a, a/delta = 2, rho_p/rho_f = 2.65, |X| = 0.05 a, omega L / (2 pi c_s) = 0.1,
#: six cycles with the last three fitted.
DRIVER_CASE = {"box_over_radius": 6.0, "cycles": 6.0, "fit_cycles": 3.0}
#: SI frame of the driver runs: a quartz-sand particle in water (d = 0.5 mm, the default
#: scene's) with q = 1e-15 C; the lattice spacing, step, frequency and field follow from
#: the lattice case (:func:`driver_scene`).
DRIVER_SI = {"radius_m": 2.5e-4, "fluid_density_kg_m3": 1000.0, "viscosity_pa_s": 1.0e-3,
             "charge_c": 1.0e-15, "youngs_modulus_pa": 1.0e7, "poisson_ratio": 0.17}


def driver_case(radius: float) -> OscillatingSphereCase:
    """The lattice case of the driver run at ``radius`` = a/dx (:data:`DRIVER_CASE`, tau
    from the acoustic ratio 0.1)."""
    return OscillatingSphereCase.at_acoustic_ratio(radius, 0.1, **DRIVER_CASE)


def driver_scene(case: OscillatingSphereCase) -> dict:
    """The scene dict (:func:`coupling.scene.scene_from_dict`) of ``case`` in SI units.

    ``dx = a / radius``, ``dt = (tau - 1/2) dx^2 / (3 nu)`` (Eq. 8), the field frequency
    ``omega / dt``, the field ``E0 = F0 / q`` with ``F0`` the case's force amplitude in
    ``rho dx^4 / dt^2``.  The driver holds ``q E(t_n)`` over the LBM step that starts at
    ``t_n``; the phase ``omega dt / 2`` makes that the midpoint value, as in the side
    path.  A box periodic on all axes (no walls), the inner-fluid correction
    (``lattice.inner_fluid = "measured"``), no Coulomb force (one particle), a soft DEM
    material (no contacts) with substeps that keep dt_DEM below 0.15 of its Rayleigh
    time, every step recorded.
    """
    from lbm.analytic import rayleigh_time_step

    si = DRIVER_SI
    a_m = si["radius_m"]
    rho = si["fluid_density_kg_m3"]
    nu = si["viscosity_pa_s"] / rho
    dx = a_m / case.radius
    dt = (case.tau - 0.5) * dx * dx / (3.0 * nu)
    omega = case.omega / dt
    f0_n = case.force_amplitude * rho * dx ** 4 / dt ** 2
    side = case.box_nodes * dx
    rho_p = case.density_ratio * rho
    material = {"youngs_modulus_pa": si["youngs_modulus_pa"],
                "poisson_ratio": si["poisson_ratio"], "restitution": 0.9, "friction": 0.5}
    t_r = rayleigh_time_step(a_m, rho_p, material["youngs_modulus_pa"],
                             material["poisson_ratio"])
    substeps = max(1, math.ceil(dt / (0.15 * t_r)))
    return {
        "description": (f"Landau & Lifshitz oscillating sphere, a/dx = {case.radius:g}, "
                        f"periodic cube of {case.box_nodes} nodes"),
        "domain": {"kind": "box", "size_m": [side] * 3, "periodic": [True, True, True],
                   "wall_material": "sand"},
        "fluid": {"density_kg_m3": rho, "viscosity_pa_s": si["viscosity_pa_s"]},
        "lattice": {"dx_m": dx, "dt_s": dt, "imb_weighting": case.weighting,
                    "solid_operator": case.operator, "subcell_resolution": case.subcells,
                    "inner_fluid": "measured"},
        "particles": [{"position_m": [0.5 * side] * 3, "diameter_m": 2.0 * a_m,
                       "density_kg_m3": rho_p, "charge_c": si["charge_c"],
                       "material": "sand"}],
        "materials": {"sand": material},
        "dem": {"substeps": substeps, "em_interval": substeps},
        "fields": {"electric": {"amplitude_n_c": [f0_n / si["charge_c"], 0.0, 0.0],
                                "frequency_hz": omega / (2.0 * math.pi),
                                "phase_rad": 0.5 * omega * dt}},
        # one particle: no Coulomb force; the periodic box still asks for a minimum-image
        # cutoff (at most half the side)
        "coulomb": {"enabled": False, "cutoff_m": 0.25 * side},
        "run": {"seconds": case.n_steps * dt},
        "output": {"particles_interval": 1, "fields_interval": 0, "checkpoint_interval": 0},
    }


def run_driver_case(case: OscillatingSphereCase, out_dir: str | Path) -> dict:
    """Run ``case`` through :class:`coupling.driver.CoupledSimulation` and LIGGGHTS and fit
    its steady response (as :func:`run_oscillating_sphere` does on the side path).

    The periodic box does not hold the fluid: after every step the exterior fluid's mean
    velocity ``U_f = (P_fluid - P_int) / (M_fluid - sum B)`` (lattice momentum of all
    fluid minus that inside the particle, over the exterior mass) is recorded through
    the driver's ``stop_when`` hook, and the particle's displacement is fitted relative
    to ``X_f = sum U_f dt``.

    Returns
    -------
    dict with ``a_over_dx``, ``tau``, ``box_nodes``, ``steps``, ``status``,
    ``amplitude_m`` / ``amplitude_ref_m`` / ``amplitude_error``, ``phase_lag_rad`` /
    ``phase_ref_rad`` / ``phase_error`` (relative), ``fit_residual``, ``dem_substeps``
    and ``wall_s``.
    """
    from coupling.driver import CoupledSimulation
    from coupling.output import open_results
    from coupling.scene import scene_from_dict

    scene = scene_from_dict(driver_scene(case), source=f"oscillating a/dx={case.radius:g}")
    u_f: list[float] = []
    state: dict[str, float] = {}

    def observe(sim: Any) -> None:
        if not state:
            state["exterior_mass"] = (sim.fluid.total_mass()
                                      - float(sim.imb.weight_field().sum()))
        p_fluid = float(sim.fluid.total_momentum()[0])
        p_int = float(sim.imb.interior_momentum(sim.fluid.f)[0][0, 0])
        u_f.append((p_fluid - p_int) / state["exterior_mass"])

    out = Path(out_dir)
    t0 = time.perf_counter()
    with CoupledSimulation(scene, out, progress=False, health_interval=100,
                           stop_when=observe) as sim:
        summary = sim.run()
        dx, dt = sim.units.dx_m, sim.units.dt_s
    wall = time.perf_counter() - t0
    with open_results(out / "results.h5") as h5:
        steps = h5["particles/step"][:]
        x = h5["particles/position_m"][:, 0, 0]
    x_rel_dx = np.zeros(case.n_steps + 1)
    x_rel_dx[steps] = (x - scene.particles[0].position_m[0]) / dx
    x_f = np.concatenate([[0.0], np.cumsum(u_f)])[: case.n_steps + 1]
    first = math.floor((case.cycles - case.fit_cycles) * case.period_steps)
    t = np.arange(first, case.n_steps + 1, dtype=np.float64)
    amp, psi, _drift, resid = fit_sinusoid_drift(t, x_rel_dx[first:] - x_f[first:],
                                                 case.omega)
    ref = case.reference(case.force_amplitude)
    lag = (psi - 0.5 * math.pi + math.pi) % (2.0 * math.pi) - math.pi
    return {"a_over_dx": case.radius, "tau": case.tau, "box_nodes": case.box_nodes,
            "acoustic_ratio": case.acoustic_ratio, "steps": summary.steps,
            "status": summary.status, "dem_substeps": scene.derived.dem_substeps,
            "amplitude_m": amp * dx, "amplitude_ref_m": ref.displacement_amplitude_m * dx,
            "amplitude_error": amp / ref.displacement_amplitude_m - 1.0,
            "phase_lag_rad": lag, "phase_ref_rad": ref.phase_lag_rad,
            "phase_error": lag / ref.phase_lag_rad - 1.0, "fit_residual": resid,
            "dt_s": dt, "dx_m": dx, "wall_s": wall}


def driver_acceptance(rows: list[dict]) -> dict:
    """The acceptance of ``validate oscillating``: |amplitude error| and |phase error|
    <= :data:`DRIVER_TARGET` at a/dx = :data:`DRIVER_TARGET_RADIUS` (None without that
    row)."""
    at = [r for r in rows if r["a_over_dx"] == DRIVER_TARGET_RADIUS]
    if not at:
        return {"a_over_dx": DRIVER_TARGET_RADIUS, "target": DRIVER_TARGET, "passed": None}
    r = at[0]
    return {"a_over_dx": DRIVER_TARGET_RADIUS, "target": DRIVER_TARGET,
            "amplitude_error": r["amplitude_error"], "phase_error": r["phase_error"],
            "passed": bool(r["status"] == "completed"
                           and abs(r["amplitude_error"]) <= DRIVER_TARGET
                           and abs(r["phase_error"]) <= DRIVER_TARGET)}


def _radii(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--radii: expected comma-separated numbers, got "
                                         f"{text!r}") from None
    if not values or any(not v > 0.5 for v in values):
        raise argparse.ArgumentTypeError(f"--radii: each a/dx must be > 0.5, got {text!r}")
    return values


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``emlbdem validate oscillating``."""
    parser.add_argument("--json", action="store_true", help="print the table as JSON")
    parser.add_argument("--radii", type=_radii, default=list(DRIVER_RADII),
                        help=f"comma-separated a/dx (default {DRIVER_RADII})")
    parser.add_argument("--out", type=Path, default=None,
                        help="folder for the runs' outputs (default: a temporary one)")


def _row_line(row: dict) -> str:
    """One driver row of ``validate oscillating`` as a line of text."""
    return (f"a/dx={row['a_over_dx']:g} tau={row['tau']:.4f} L={row['box_nodes']} "
            f"|X| {100 * row['amplitude_error']:+.2f} %, lag "
            f"{row['phase_lag_rad']:.4f} / {row['phase_ref_rad']:.4f} rad "
            f"({100 * row['phase_error']:+.2f} %) [{row['steps']} steps, "
            f"{row['wall_s']:.0f} s]")


def main(args: argparse.Namespace) -> int:
    """Run the radii through the driver; JSON (``--json``) or a text table; 1 if the
    acceptance at a/dx = 4 is missed."""
    cases = [driver_case(a) for a in args.radii]  # validated before any run
    rows = []
    with tempfile.TemporaryDirectory(prefix="emlbdem-oscillating-") as tmp:
        base = Path(args.out) if args.out is not None else Path(tmp)
        for case in cases:
            row = run_driver_case(case, base / f"a{case.radius:g}")
            rows.append(row)
            if not args.json:
                print(_row_line(row), flush=True)
    accept = driver_acceptance(rows)
    if args.json:
        print(json.dumps({"reference": "Landau & Lifshitz, Fluid Mechanics, Sec. 24, "
                                       "problem 5 (free sphere under F0 sin(omega t))",
                          "path": "coupling.driver.CoupledSimulation + LIGGGHTS, periodic "
                                  "box, lattice.inner_fluid = measured",
                          "case": DRIVER_CASE, "si": DRIVER_SI, "rows": rows,
                          "acceptance": accept}, indent=1))
    return 0 if accept["passed"] is not False else 1
