"""SI <-> lattice unit conversion: the one place that does it (Leonardi et al. 2016, Eqs. 7-8).

Lattice units have ``dx = dt = 1`` and the reference density 1.  A :class:`LatticeUnits`
holds the three SI scales ``dx_m`` (m), ``dt_s`` (s) and ``rho_kg_m3`` (kg/m^3); every
other scale follows from them:

==================  ==========================  ======================
quantity            SI unit                     scale (SI per lattice)
==================  ==========================  ======================
length              m                           dx
time                s                           dt
velocity            m/s                         dx / dt
acceleration        m/s^2                       dx / dt^2
density             kg/m^3                      rho
mass                kg                          rho dx^3
force               N                           rho dx^4 / dt^2
torque              N m                         rho dx^5 / dt^2
force_density       N/m^3                       rho dx / dt^2
pressure            Pa                          rho dx^2 / dt^2
kinematic_viscosity m^2/s                       dx^2 / dt
dynamic_viscosity   Pa s                        rho dx^2 / dt
==================  ==========================  ======================

Pressure converts as a gauge value (Eq. 7 gives the lattice ``p = rho / 3``; subtract
the reference ``1/3`` first).  The relaxation time follows Eq. 8,
``nu = (tau - 1/2) dx^2 / (3 dt)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lbm.arguments import real

#: Default upper limit of the lattice Mach number ``Ma = u / c_s`` (c_s = 1/sqrt(3)).
DEFAULT_MACH_LIMIT: float = 0.3

#: Lattice speed of sound, ``c_s = c / sqrt(3)`` with ``c = dx / dt = 1``.
CS: float = 1.0 / math.sqrt(3.0)

# quantity -> exponents (length, time, density) of its SI scale
_DIMENSIONS: dict[str, tuple[int, int, int]] = {
    "length": (1, 0, 0),
    "time": (0, 1, 0),
    "velocity": (1, -1, 0),
    "acceleration": (1, -2, 0),
    "density": (0, 0, 1),
    "mass": (3, 0, 1),
    "force": (4, -2, 1),
    "torque": (5, -2, 1),
    "force_density": (1, -2, 1),
    "pressure": (2, -2, 1),
    "kinematic_viscosity": (2, -1, 0),
    "dynamic_viscosity": (2, -1, 1),
}

#: The quantity names accepted by :meth:`LatticeUnits.to_lattice` / ``to_si``.
QUANTITIES: tuple[str, ...] = tuple(_DIMENSIONS)


def _positive(name: str, value: object) -> float:
    """``value`` as a float, finite and > 0 (type and finiteness checked by
    :func:`lbm.arguments.real`)."""
    out = real(name, value)
    if out <= 0.0:
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return out


def check_tau(tau: float) -> float:
    """Return ``tau`` as a float, or raise ``ValueError`` if ``tau <= 1/2`` (Eq. 8).

    ``nu = (tau - 1/2) / 3`` must be positive; ``tau`` close to 1/2 is also unstable.
    """
    t = _positive("tau", tau)
    if t <= 0.5:
        raise ValueError(f"tau must be > 1/2 (Eq. 8: nu = (tau - 1/2) dx^2 / (3 dt) > 0); "
                         f"got tau = {t!r}; increase dt_s (at fixed viscosity and dx_m) or "
                         f"choose a larger tau")
    return t


def check_mach(u_lattice: float, limit: float = DEFAULT_MACH_LIMIT,
               what: str = "velocity") -> float:
    """Return the lattice Mach number ``|u| / c_s``; raise ``ValueError`` above ``limit``.

    Parameters
    ----------
    u_lattice : speed in lattice units (dx / dt).
    limit : largest allowed Mach number (default 0.3: compressibility errors ~ Ma^2).
    what : name of the speed, for the message.
    """
    lim = _positive("mach_limit", limit)
    ma = abs(float(u_lattice)) / CS
    if not math.isfinite(ma) or ma > lim:
        raise ValueError(f"lattice Mach number of the {what} Ma = |u|/c_s = {ma:.4g} "
                         f"(u = {float(u_lattice):.4g} dx/dt) exceeds the limit {lim:.4g}; "
                         f"reduce dt_s (or refine dx_m at fixed tau), or lower the speed")
    return ma


@dataclass(frozen=True)
class LatticeUnits:
    """SI scales of the lattice: ``dx_m`` (m), ``dt_s`` (s), ``rho_kg_m3`` (kg/m^3).

    Use :meth:`from_viscosity` to choose ``dt_s`` from a kinematic viscosity and ``tau``.

    Attributes
    ----------
    dx_m : lattice spacing (m), > 0.
    dt_s : time step (s), > 0.
    rho_kg_m3 : fluid density represented by lattice density 1 (kg/m^3), > 0.
    """

    dx_m: float
    dt_s: float
    rho_kg_m3: float

    def __post_init__(self) -> None:
        for name in ("dx_m", "dt_s", "rho_kg_m3"):
            object.__setattr__(self, name, _positive(name, getattr(self, name)))

    @classmethod
    def from_viscosity(cls, dx_m: float, kinematic_viscosity_m2_s: float, tau: float,
                       rho_kg_m3: float) -> LatticeUnits:
        """Units with ``dt_s = (tau - 1/2) dx^2 / (3 nu)`` (Eq. 8).

        Parameters
        ----------
        dx_m : lattice spacing (m).
        kinematic_viscosity_m2_s : fluid kinematic viscosity (m^2/s).
        tau : relaxation time, > 1/2.
        rho_kg_m3 : fluid density (kg/m^3).
        """
        dx = _positive("dx_m", dx_m)
        nu = _positive("kinematic_viscosity_m2_s", kinematic_viscosity_m2_s)
        t = check_tau(tau)
        return cls(dx, (t - 0.5) * dx * dx / (3.0 * nu), rho_kg_m3)

    # -- scales ------------------------------------------------------------------------
    def scale(self, quantity: str) -> float:
        """SI value of one lattice unit of ``quantity`` (one of :data:`QUANTITIES`)."""
        if quantity not in _DIMENSIONS:
            raise ValueError(f"quantity must be one of {QUANTITIES}; got {quantity!r}")
        a, b, c = _DIMENSIONS[quantity]
        return self.dx_m ** a * self.dt_s ** b * self.rho_kg_m3 ** c

    def to_lattice(self, value: float | np.ndarray, quantity: str) -> float | np.ndarray:
        """Convert an SI ``value`` of ``quantity`` to lattice units."""
        return value / self.scale(quantity)

    def to_si(self, value: float | np.ndarray, quantity: str) -> float | np.ndarray:
        """Convert a lattice-unit ``value`` of ``quantity`` to SI."""
        return value * self.scale(quantity)

    # -- physics -----------------------------------------------------------------------
    def tau(self, kinematic_viscosity_m2_s: float) -> float:
        """Relaxation time of a fluid (Eq. 8): ``1/2 + 3 nu dt / dx^2``; checked > 1/2."""
        nu = _positive("kinematic_viscosity_m2_s", kinematic_viscosity_m2_s)
        return check_tau(0.5 + 3.0 * self.to_lattice(nu, "kinematic_viscosity"))

    def viscosity_m2_s(self, tau: float) -> float:
        """Kinematic viscosity (m^2/s) of relaxation time ``tau`` (Eq. 8)."""
        return self.to_si((check_tau(tau) - 0.5) / 3.0, "kinematic_viscosity")

    def pressure_pa(self, rho_lattice: float | np.ndarray) -> float | np.ndarray:
        """Gauge pressure (Pa) of a lattice density, ``(rho - 1) c_s^2`` (Eq. 7)."""
        return self.to_si((np.asarray(rho_lattice) - 1.0) / 3.0, "pressure")

    def check_velocity(self, speed_m_s: float, limit: float = DEFAULT_MACH_LIMIT) -> float:
        """Lattice Mach number of an SI speed; raises ``ValueError`` above ``limit``."""
        u = abs(float(speed_m_s))
        return check_mach(self.to_lattice(u, "velocity"), limit,
                          what=f"speed {u:.4g} m/s")
