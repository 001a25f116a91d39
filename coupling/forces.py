"""Forces on the particles besides the IMB and EM ones: gravity and the inner fluid.

The coupled driver (:class:`coupling.driver.CoupledSimulation`) adds them to the
hydrodynamic (Eqs. 20-21) and electromagnetic (Eqs. 22-24) forces it injects into
LIGGGHTS every coupled step.

Gravity (``[gravity]``, :class:`coupling.scene.Gravity`)
    With a fluid each particle feels its buoyant weight ``(rho_p - rho_f) V g``
    (:func:`buoyant_weight_n`); the fluid feels no net body force from gravity: its
    weight is balanced by a hydrostatic pressure gradient, which is not simulated (the
    lattice pressure is the dynamic part only), and that gradient's force on a particle,
    ``-rho_f V g``, is the buoyancy already in its weight.  Along a periodic axis nothing
    carries the load, so the fluid gets the uniform body force that makes the total
    external force zero (:func:`periodic_weight_balance_m_s2`).  Without a fluid the
    particles feel ``m g`` through LIGGGHTS' ``fix gravity``.

Inner fluid (``lattice.inner_fluid``, :class:`InnerFluid`)
    The IMB force charges a particle for accelerating the fluid inside it; a rigid
    particle carries none, so the change of that fluid's momentum is given back.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from coupling.scene import FractureDomain

if TYPE_CHECKING:
    from coupling.driver import ParticleSet
    from coupling.scene import Scene

__all__ = ["InnerFluid", "buoyant_weight_n", "periodic_weight_balance_m_s2"]


def _volumes_m3(particles: ParticleSet) -> np.ndarray:
    return np.pi / 6.0 * particles.diameters_m ** 3


def buoyant_weight_n(scene: Scene, particles: ParticleSet) -> np.ndarray:
    """Buoyant weight ``(rho_p - rho_f) V g`` [N] of each particle, (n, 3) in id order
    (zeros without ``[gravity]`` or without a fluid: a DEM-only weight is LIGGGHTS')."""
    if scene.gravity is None or not scene.fluid.enabled:
        return np.zeros((particles.n, 3))
    g = np.asarray(scene.gravity.acceleration_m_s2, dtype=float)
    excess = (particles.densities_kg_m3 - scene.fluid.density_kg_m3) * _volumes_m3(particles)
    return excess[:, None] * g[None, :]


def periodic_weight_balance_m_s2(scene: Scene, particles: ParticleSet) -> np.ndarray:
    """Acceleration [m/s^2] of the fluid that balances the particles' buoyant weight
    along the periodic axes (0 on axes with walls, and without ``[gravity]``).

    Along an axis with walls the walls carry the load (through the fluid's pressure,
    whose hydrostatic part is not simulated); along a periodic axis nothing does and the
    whole suspension would accelerate.  As in simulations of sedimentation in periodic
    boxes (Ladd 1994, J. Fluid Mech. 271:311, Sec. 3) the fluid then feels the uniform
    body force that makes the total external force zero:
    ``rho_f a (V_fluid_space - V_particles) = - sum (rho_p - rho_f) V g``.
    """
    if scene.gravity is None or not scene.fluid.enabled or not particles.n:
        return np.zeros(3)
    weight = buoyant_weight_n(scene, particles).sum(axis=0)
    if isinstance(scene.domain, FractureDomain):
        from coupling.fracture import fluid_volume_m3

        space = fluid_volume_m3(scene.domain.geometry)
    else:
        space = float(np.prod(scene.domain.extent_m))
    fluid_volume = space - float(_volumes_m3(particles).sum())
    per = np.asarray(scene.domain.periodic, dtype=float)
    return -per * weight / (scene.fluid.density_kg_m3 * fluid_volume)


class InnerFluid:
    """``lattice.inner_fluid = "measured"``: the change of the momentum of the fluid
    inside each particle, given back to it every step.

    The IMB force of step n (Eq. 20) is minus the momentum the solid term of Eq. 14 gave
    the fluid at the covered nodes, which includes accelerating the fluid the particle
    covers.  In lattice units, with :meth:`lbm.imb.IMBCoupling.interior_momentum` after
    step n (``B_{d,k}`` the particle's weight at node k, ``r`` the lever arm)::

        P_n = sum_k B_{d,k} sum_q c_q f_q(k),     L_n = sum_k B_{d,k} r_k x sum_q c_q f_q(k)
        F_n <- F_n + (P_n - P_{n-1}) / dt,        T_n <- T_n + (L_n - L_{n-1}) / dt

    so that the discrete momentum balance holds for the particle and the exterior fluid
    alone (``m_p v + P_fluid - P_int`` changes by the external forces and the walls
    only), as in the validated oscillating-sphere model (:mod:`coupling.checks.oscillating`,
    ``interior = "measured"``).

    Stability.  The interior momentum follows the particle velocity within the step
    that sets it (at a fully covered node the solid operator leaves ``rho u_s``), so
    the correction cancels the interior's share of the IMB force in the same step: what
    remains is the force of the exterior fluid, whose explicit update is stable while
    the fluid mass dragged along in one step stays below about twice the particle mass.
    The correction is therefore stable for light particles too; measured at
    ``rho_p / rho_f`` = 1.17, 1.0 and 0.8 (tests/test_inner_fluid.py).

    Parameters
    ----------
    imb : the driver's :class:`lbm.imb.IMBCoupling`, particles set.
    f : the populations (15, nz, ny, nx) the particles are mapped on.
    """

    def __init__(self, imb: Any, f: np.ndarray) -> None:
        self.imb = imb
        self.reset(f)

    def reset(self, f: np.ndarray) -> None:
        """Take the interior momentum of ``f`` (with the current footprints) as the last
        step's."""
        self.momentum, self.angular = self.imb.interior_momentum(f)

    def state(self) -> dict[str, np.ndarray]:
        """The last step's interior momentum, for a checkpoint (copies)."""
        return {"inner_momentum": self.momentum.copy(), "inner_angular": self.angular.copy()}

    def restore(self, arrays: dict[str, np.ndarray], f: np.ndarray) -> None:
        """Continue from a checkpoint: its interior momentum (measured with the footprints
        of the step that wrote it, so the run continues exactly), or that of ``f`` with
        the current footprints for a checkpoint without one."""
        if "inner_momentum" in arrays and "inner_angular" in arrays:
            self.momentum = np.array(arrays["inner_momentum"], dtype=float)
            self.angular = np.array(arrays["inner_angular"], dtype=float)
        else:
            self.reset(f)

    def correction(self, f: np.ndarray, dx_m: float, dt_s: float,
                   rho_kg_m3: float) -> tuple[np.ndarray, np.ndarray]:
        """Force [N] and torque [N m], (n, 3) each, to add to the IMB force of the step
        just done (``f`` after it); remembers the interior momentum for the next."""
        from lbm.imb import force_to_si, torque_to_si

        p_new, l_new = self.imb.interior_momentum(f)
        dp = p_new - self.momentum
        dl = l_new - self.angular
        self.momentum, self.angular = p_new, l_new
        return (force_to_si(dp, dx_m, dt_s, rho_kg_m3),
                torque_to_si(dl, dx_m, dt_s, rho_kg_m3))
