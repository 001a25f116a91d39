"""A scene's particles as arrays, and their insertion into LIGGGHTS.

:func:`scene_particles` collects the explicit or packed particles of a scene
(:class:`ParticleSet`, id order, id = index + 1 in LIGGGHTS); :func:`insert_spheres` and
:func:`set_initial_motion` put them into a DEM box whose deck is read;
:func:`particle_properties` gives the per-particle constants the results file stores.
:class:`coupling.driver.CoupledSimulation` uses all four (:class:`ParticleSet` and
:func:`scene_particles` are importable from :mod:`coupling.driver` too).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from coupling.scene import Scene

__all__ = ["ParticleSet", "insert_spheres", "particle_properties", "scene_particles",
           "set_initial_motion"]


@dataclass(frozen=True)
class ParticleSet:
    """The scene's particles as arrays in id order (id = index + 1 in LIGGGHTS)."""

    positions_m: np.ndarray
    velocities_m_s: np.ndarray
    diameters_m: np.ndarray
    densities_kg_m3: np.ndarray
    charges_c: np.ndarray
    material: str | None
    #: Initial angular velocities [rad/s], (n, 3); None: all zero.
    omegas_rad_s: np.ndarray | None = None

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
            material=materials[0],
            omegas_rad_s=np.array([p.angular_velocity_rad_s for p in pts], dtype=float))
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


def insert_spheres(dem: Any, particles: ParticleSet,
                   periodic: tuple[bool, bool, bool]) -> None:
    """Insert the particles into a DEM box with periodic axes (ids 1..n in order).

    :meth:`coupling.liggghts.Liggghts.add_sphere` requires the whole sphere inside the
    box on every axis; on a periodic axis a sphere may straddle the seam, so insert with
    the same two commands, checking the centre in ``[lo, hi)`` on periodic axes and the
    whole sphere on the others.

    Raises
    ------
    ValueError
        A particle outside the box (before anything is sent for it).
    RuntimeError
        LIGGGHTS holds other atoms than the n inserted.
    """
    p = particles
    box = dem.box
    for i in range(p.n):
        c = [float(v) for v in p.positions_m[i]]
        r = 0.5 * float(p.diameters_m[i])
        inside = all((lo <= x < hi) if per else (lo <= x - r and x + r <= hi)
                     for x, (lo, hi), per in zip(c, box, periodic, strict=True))
        if not inside:
            raise ValueError(f"particle {i + 1} at {c} m (radius {r} m) is not inside the "
                             f"DEM box {box.tolist()} m (periodic axes {list(periodic)}: "
                             "centre in [lo, hi))")
        dem.command(f"create_atoms 1 single {c[0]:.17g} {c[1]:.17g} {c[2]:.17g} units box")
        dem.command(f"set atom {i + 1} diameter {p.diameters_m[i]:.17g} density "
                    f"{p.densities_kg_m3[i]:.17g}")
    if dem.natoms != p.n or not np.array_equal(dem.sorted_ids, np.arange(1, p.n + 1)):
        raise RuntimeError(f"LIGGGHTS holds {dem.natoms} atoms after inserting {p.n} "
                           f"(log: {dem.log_path})")


def set_initial_motion(dem: Any, particles: ParticleSet) -> None:
    """Write the initial velocities and angular velocities into LIGGGHTS (in place)."""
    p = particles
    for i in range(p.n):
        if np.any(p.velocities_m_s[i]):
            dem.set_velocity(i + 1, p.velocities_m_s[i])
    if p.omegas_rad_s is not None and p.omegas_rad_s.any():
        dem.omega[dem.index_of_id(np.arange(1, p.n + 1))] = p.omegas_rad_s


def particle_properties(particles: ParticleSet) -> dict[str, Any]:
    """Per-particle constants for the results file (id order; the ``particle_properties``
    of :class:`coupling.output.H5Writer`): radius [m], density [kg/m^3], charge [C] and
    LIGGGHTS atom type (1: the decks take one particle material), with the material's
    name for the type."""
    p = particles
    return {"radius_m": 0.5 * p.diameters_m, "density_kg_m3": p.densities_kg_m3,
            "charge_c": p.charges_c, "type": np.ones(p.n, dtype=np.int64),
            "type_materials": {1: p.material} if p.material is not None else {}}
