"""A scene's particles as arrays.

:func:`scene_particles` collects the explicit or packed particles of a scene
(:class:`ParticleSet`, id order, id = index + 1 in LIGGGHTS) for
:class:`coupling.driver.CoupledSimulation` (both are importable from
:mod:`coupling.driver` too).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from coupling.scene import Scene

__all__ = ["ParticleSet", "scene_particles"]


@dataclass(frozen=True)
class ParticleSet:
    """The scene's particles as arrays in id order (id = index + 1 in LIGGGHTS)."""

    positions_m: np.ndarray
    velocities_m_s: np.ndarray
    diameters_m: np.ndarray
    densities_kg_m3: np.ndarray
    charges_c: np.ndarray
    material: str | None

    @property
    def n(self) -> int:
        return int(self.diameters_m.size)


def scene_particles(scene: Scene, base_dir: Path | None = None,
                    cache_dir: Path | None = None) -> ParticleSet:
    """Collect explicit or packed particles of a scene into arrays.

    Packed particles come from :func:`coupling.scene.fracture.packed_state_for_scene`:
    ``packing.state_path`` (relative to ``base_dir``), else a matching
    ``packed_state.npz`` in ``cache_dir``, else a fresh packing run cached there.

    Raises
    ------
    ValueError
        Particles of several materials (the bundled decks have one particle material).
    """
    if scene.particles:
        pts = scene.particles
        materials = sorted({p.material for p in pts})
        if len(materials) > 1:
            raise ValueError(f"particles[*].material: the bundled LIGGGHTS decks take one "
                             f"particle material, got {materials}")
        return ParticleSet(
            positions_m=np.array([p.position_m for p in pts], dtype=float),
            velocities_m_s=np.array([p.velocity_m_s for p in pts], dtype=float),
            diameters_m=np.array([p.diameter_m for p in pts], dtype=float),
            densities_kg_m3=np.array([p.density_kg_m3 for p in pts], dtype=float),
            charges_c=np.array([p.charge_c for p in pts], dtype=float),
            material=materials[0])
    if scene.packing is not None:
        from coupling.scene.fracture import packed_state_for_scene

        pk = scene.packing
        state, _ = packed_state_for_scene(scene, base_dir=base_dir, cache_dir=cache_dir)
        n = state.n_particles
        return ParticleSet(
            positions_m=np.asarray(state.positions_m, dtype=float),
            velocities_m_s=np.zeros((n, 3)),
            diameters_m=2.0 * np.asarray(state.radii_m, dtype=float),
            densities_kg_m3=np.full(n, pk.density_kg_m3),
            charges_c=np.full(n, pk.charge_c),
            material=pk.material)
    empty = np.zeros((0, 3))
    return ParticleSet(empty, empty.copy(), np.zeros(0), np.zeros(0), np.zeros(0), None)

