"""Forces on the particles besides the IMB and EM ones: gravity.

The coupled driver (:class:`coupling.driver.CoupledSimulation`) adds them to the
hydrodynamic (Eqs. 20-21) and electromagnetic (Eqs. 22-24) forces it injects into
LIGGGHTS every coupled step.

Gravity (``[gravity]``, :class:`coupling.scene.Gravity`)
    With a fluid each particle feels its buoyant weight ``(rho_p - rho_f) V g``
    (:func:`buoyant_weight_n`); the fluid feels no net body force from gravity: its
    weight is balanced by a hydrostatic pressure gradient, which is not simulated (the
    lattice pressure is the dynamic part only), and that gradient's force on a particle,
    ``-rho_f V g``, is the buoyancy already in its weight.  Without a fluid the
    particles feel ``m g`` through LIGGGHTS' ``fix gravity``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from coupling.driver import ParticleSet
    from coupling.scene import Scene

__all__ = ["buoyant_weight_n"]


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

