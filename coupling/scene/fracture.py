"""Fracture scenes: from a scene's ``[domain] kind = "fracture"`` and ``[packing]`` to the
slot geometry, the packed particles and the LIGGGHTS deck of a coupled run.

Leonardi et al. (2016), Sec. 4: a periodic slot between two irregular walls filled with
particle packs of 10 % and 35 % solid volume fraction, excited by an oscillating electric
field while a body force drives the fluid along the slot.

One convention for scene and geometry (that of :class:`coupling.fracture.FractureGeometry`):
``roughness_amplitude_m`` is the RMS height of each wall, the lower wall has its mean plane
at ``z = 0`` and the upper wall at ``z = aperture_m``; the aperture must exceed six RMS
heights.  Particle positions, the STL meshes and the DEM box are all in that frame; the
lattice starts one solid layer below the lowest wall point, at the origin returned by
:func:`coupling.fracture.lattice_frame`, and IMB positions are ``(x - origin) / dx``.

The geometry of a scene domain is built once, when its
:class:`~coupling.scene.sections.FractureDomain` is validated
(:func:`coupling.scene.sections.geometry_from_domain`, kept as ``domain.geometry``).  The
driver (:class:`coupling.driver.CoupledSimulation`) uses:

* :func:`packed_state_for_scene` -- the packed particles: ``packing.state_path`` loaded and
  checked against the domain's walls, or a cached ``packed_state.npz`` in the run folder
  that matches the packing request, or a fresh :func:`coupling.fracture.pack_fracture`
  run (then cached);
* :func:`fracture_run_variables` -- the variables of ``liggghts_inputs/fracture_run.in``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from coupling.fracture import (
    FractureGeometry,
    PackedState,
    check_packing_material,
    load_packed_state,
    pack_fracture,
)
from coupling.materials import Material, contact_pair
from coupling.scene.sections import FractureDomain
from coupling.scene.validation import Scene

__all__ = [
    "PACK_CACHE_NAME",
    "fracture_run_variables",
    "packed_state_for_scene",
    "packing_material",
]

#: File name of the packed state cached in a run's output folder.
PACK_CACHE_NAME = "packed_state.npz"


def _fracture_scene(scene: Scene) -> tuple[FractureDomain, FractureGeometry]:
    if not isinstance(scene, Scene):
        raise TypeError(f"scene must be a coupling.scene.Scene, got {type(scene).__name__}")
    if not isinstance(scene.domain, FractureDomain):
        raise TypeError(f'domain.kind: a fracture scene is needed, got "{scene.domain.KIND}"')
    return scene.domain, scene.domain.geometry


def packing_material(scene: Scene) -> Material:
    """The packing run's contact material: the scene's particle material (``packing.material``).

    Raises
    ------
    ValueError
        No ``[packing]``, or a material the packer cannot take (Poisson ratio <= 0).
    """
    _fracture_scene(scene)
    if scene.packing is None:
        raise ValueError("packing: the scene has no [packing] section")
    try:
        return check_packing_material(scene.materials[scene.packing.material])
    except ValueError as err:
        raise ValueError(f"materials.{scene.packing.material}: the packer needs {err}") from None


def _same_walls(a: FractureGeometry, b: FractureGeometry) -> bool:
    return (a == b and np.array_equal(a.lower_heights_m, b.lower_heights_m)
            and np.array_equal(a.upper_heights_m, b.upper_heights_m))


def _cache_matches(state: PackedState, scene: Scene, geometry: FractureGeometry,
                   material: Material) -> bool:
    pk = scene.packing
    assert pk is not None and pk.diameter_m is not None and pk.solid_fraction is not None
    return (_same_walls(state.geometry, geometry)
            and state.target_solid_fraction == pk.solid_fraction
            and state.seed == pk.seed and state.material == material
            and bool(np.all(state.radii_m == 0.5 * pk.diameter_m))
            and bool(np.all(state.densities_kg_m3 == pk.density_kg_m3)))


def packed_state_for_scene(scene: Scene, *, base_dir: str | os.PathLike[str] | None = None,
                           cache_dir: str | os.PathLike[str] | None = None,
                           progress: bool = False) -> tuple[PackedState, Path | None]:
    """The packed particles of a fracture scene and the file they came from.

    * ``packing.state_path`` given: load it (relative to ``base_dir``) and check that its
      walls are the domain's (parameters and vertex heights).
    * otherwise, if ``cache_dir / packed_state.npz`` exists and was packed for the same
      walls, solid fraction, diameter, density, seed and material: reuse it;
    * otherwise pack with :func:`coupling.fracture.pack_fracture` (material:
      :func:`packing_material`, no gravity) and, with a ``cache_dir``, save it there;
      ``progress`` shows its progress bars.

    Returns
    -------
    (PackedState, pathlib.Path or None)
        The state and the ``.npz`` it was read from or written to (None: packed, not saved).

    Raises
    ------
    ValueError
        A state file for other walls; bad packing input (from ``pack_fracture``, before it
        starts LIGGGHTS).
    RuntimeError
        The packing run failed (message names the LIGGGHTS log).
    """
    _, geometry = _fracture_scene(scene)
    pk = scene.packing
    if pk is None:
        raise ValueError("packing: the scene has no [packing] section")
    if pk.state_path is not None:
        path = Path(pk.state_path)
        if not path.is_absolute() and base_dir is not None:
            path = Path(base_dir) / path
        if not path.is_file():
            raise ValueError(f"packing.state_path: no file {str(path)!r}")
        state = load_packed_state(path)
        if not _same_walls(state.geometry, geometry):
            raise ValueError(
                f"packing.state_path: {str(path)!r} was packed for other walls "
                f"({state.geometry.parameters()}) than [domain] ({geometry.parameters()})")
        return state, path
    material = packing_material(scene)
    cache = None if cache_dir is None else Path(cache_dir) / PACK_CACHE_NAME
    if cache is not None and cache.is_file():
        try:
            state = load_packed_state(cache)
        except (KeyError, ValueError, OSError):
            state = None  # unreadable or stale format: pack again
        if state is not None and _cache_matches(state, scene, geometry, material):
            return state, cache
    assert pk.solid_fraction is not None and pk.diameter_m is not None
    if cache is not None:
        cache.parent.mkdir(parents=True, exist_ok=True)
    state = pack_fracture(geometry, pk.solid_fraction, diameter_m=pk.diameter_m,
                          density_kg_m3=pk.density_kg_m3, material=material, seed=pk.seed,
                          out_path=cache, progress=progress)
    return state, cache


def fracture_run_variables(scene: Scene, lower_stl: str | os.PathLike[str],
                           upper_stl: str | os.PathLike[str],
                           skin_m: float) -> dict[str, float | str]:
    """Variables of ``liggghts_inputs/fracture_run.in`` for a fracture scene.

    Parameters
    ----------
    scene : a fracture scene with particles (``packing.material`` or the particles'
        material, and ``domain.wall_material``).
    lower_stl, upper_stl : the wall meshes written by :meth:`FractureGeometry.write_stl`.
    skin_m : LIGGGHTS neighbour skin [m] (the driver's choice,
        :func:`coupling.scene.neighbor_skin_m`).

    Returns
    -------
    dict
        SI values; the box is ``[0, Lx) x [0, Ly)`` (periodic) times
        :attr:`FractureGeometry.dem_box_z_m` (the walls' z range plus a quarter aperture on
        each side, so no mesh triangle leaves the box).
    """
    domain, geometry = _fracture_scene(scene)
    if scene.packing is not None:
        particle_material = scene.packing.material
    elif scene.particles:
        particle_material = scene.particles[0].material
    else:
        raise ValueError("a fracture DEM run needs particles ([packing] or [[particles]])")
    if domain.wall_material is None:
        raise ValueError("domain.wall_material: missing (required with particles)")
    mat = scene.materials[particle_material]
    wall = scene.materials[domain.wall_material]
    if scene.derived.dem_dt_s is None:
        raise ValueError("dem: the scene has no DEM time step")
    zlo, zhi = geometry.dem_box_z_m
    pair = contact_pair(mat, wall)
    return {
        "lower_stl": str(Path(lower_stl).resolve()),
        "upper_stl": str(Path(upper_stl).resolve()),
        "lx_m": geometry.lx_m, "ly_m": geometry.ly_m, "zlo_m": zlo, "zhi_m": zhi,
        "youngs_modulus_pa": mat.youngs_modulus_pa, "poisson_ratio": mat.poisson_ratio,
        "restitution": mat.restitution, "friction": mat.friction,
        "wall_youngs_modulus_pa": wall.youngs_modulus_pa,
        "wall_poisson_ratio": wall.poisson_ratio,
        "wall_restitution": pair[0], "wall_friction": pair[1],
        "timestep_s": scene.derived.dem_dt_s,
        "skin_m": float(skin_m),
        "gravity_m_s2": 0.0,
    }
