"""The sweep points of the studies: one complete scene dict per run.

Each point is a bundled scene with the scale's lattice and DEM sizes
(:class:`~coupling.studies.reproduce.scales.ScaleSpec`) and the charge, field and
frequency of one run of the paper; its analysis is a function of
:mod:`coupling.studies.reproduce.measures`.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from coupling.studies.reproduce.scales import (
    BUNDLED_PHYSICAL,
    CYCLES,
    FRACTURE_CHARGE_C,
    FRACTURE_FIELD_N_C,
    FRACTURE_SCENES,
    FREQUENCY_SERIES_CHARGE_C,
    PAPER_CHARGES_C,
    Physical,
    ScaleSpec,
)

#: The ``analysis`` of the points (:mod:`coupling.studies.reproduce.measures`); their names
#: in a point's hash are :data:`coupling.studies.sweep.ANALYSIS_HASH_NAMES`.
_OSCILLATION_ANALYSIS = "coupling.studies.reproduce.measures:oscillation_measures"
_WALL_ANALYSIS = "coupling.studies.reproduce.measures:wall_measures"


def _override_steps(d: dict[str, Any], dx_m: float | None, dt_s: float | None,
                    dem_substeps: int | None) -> None:
    """Set a scene dict's lattice spacing, LBM step and DEM substeps (None: keep the scene's).

    A given ``dt_s`` replaces ``lattice.tau``; given substeps replace ``dem.dt_s`` and set
    the EM interval to one evaluation per LBM step.
    """
    if dx_m is not None:
        d["lattice"]["dx_m"] = dx_m
    if dt_s is not None:
        d["lattice"].pop("tau", None)
        d["lattice"]["dt_s"] = dt_s
    if dem_substeps is not None:
        d["dem"].pop("dt_s", None)
        d["dem"]["substeps"] = dem_substeps
        d["dem"]["em_interval"] = dem_substeps


def _base_scene(name: str, scale: ScaleSpec, phys: Physical) -> dict[str, Any]:
    from coupling.scene import bundled_scene

    d = copy.deepcopy(bundled_scene(name).to_dict())
    _override_steps(d, scale.dx_m, scale.dt_s, scale.dem_substeps)
    if scale.dem_youngs_modulus_pa is not None:
        for m in d["materials"].values():
            m["youngs_modulus_pa"] = scale.dem_youngs_modulus_pa
    if phys.fluid_density_kg_m3 is not None:
        d["fluid"]["density_kg_m3"] = phys.fluid_density_kg_m3
    if phys.viscosity_pa_s is not None:
        d["fluid"]["viscosity_pa_s"] = phys.viscosity_pa_s
    for p in d.get("particles", []):
        if phys.particle_diameter_m is not None:
            p["diameter_m"] = phys.particle_diameter_m
        if phys.particle_density_kg_m3 is not None:
            p["density_kg_m3"] = phys.particle_density_kg_m3
    d["output"].update(fields_interval=0, vtk=False, checkpoint_interval=0)
    return d


def _tag(x: float) -> str:
    return f"{x:.0e}".replace("e-0", "e-").replace("e+0", "e+")


def oscillation_points(study: str, scale: ScaleSpec, phys: Physical = BUNDLED_PHYSICAL,
                       ) -> list[Any]:
    """Sweep points of the ``single`` or ``cluster`` study.

    ``q x E0`` at 50 Hz for q in :data:`PAPER_CHARGES_C`, and ``E0 x f`` at
    :data:`FREQUENCY_SERIES_CHARGE_C`; each (q, E0, f) once.
    """
    from coupling.studies.sweep import SweepPoint

    if study not in ("single", "cluster"):
        raise ValueError(f"study must be 'single' or 'cluster', got {study!r}")
    base = _base_scene("default" if study == "single" else "five_particles", scale, phys)
    combos: list[tuple[float, float, float]] = []
    for q in PAPER_CHARGES_C:
        combos += [(q, e0, 50.0) for e0 in scale.fields_n_c]
    for f in scale.frequencies_hz:
        combos += [(FREQUENCY_SERIES_CHARGE_C, e0, f) for e0 in scale.fields_n_c]
    seen: set[tuple[float, float, float]] = set()
    points = []
    for q, e0, f in combos:
        if (q, e0, f) in seen:
            continue
        seen.add((q, e0, f))
        d = copy.deepcopy(base)
        for p in d["particles"]:
            p["charge_c"] = q
        d["fields"]["electric"].update(amplitude_n_c=[e0, 0.0, 0.0], frequency_hz=f,
                                       phase_rad=0.0)
        d["run"] = {"cycles": CYCLES}
        dt = d["lattice"]["dt_s"]
        steps_per_cycle = 1.0 / (f * dt)
        d["output"]["particles_interval"] = max(1, int(steps_per_cycle // 40))
        key = f"{study}_q{_tag(q)}_E{_tag(e0)}_f{f:g}"
        points.append(SweepPoint(key=key, scene=d, analysis=_OSCILLATION_ANALYSIS,
                                 params={"charge_c": q, "field_n_c": e0, "frequency_hz": f,
                                         "force_n": q * e0}))
    return points


def fracture_availability() -> tuple[bool, str]:
    """Whether both bundled fracture scenes exist; the reason when not."""
    from coupling.scene import bundled_scene_names

    names = bundled_scene_names()
    missing = [n for n in FRACTURE_SCENES.values() if n not in names]
    if missing:
        return False, (f"the bundled fracture scenes {missing} do not exist yet "
                       f"(bundled: {', '.join(names)})")
    return True, ""


def fracture_points(scale: ScaleSpec,
                    packed_states: Mapping[float, str | os.PathLike[str]] | None = None,
                    ) -> list[Any]:
    """Sweep points of the fracture study (both fractions x the scale's frequencies).

    Each point is a bundled fracture scene with E0 = :data:`FRACTURE_FIELD_N_C` along z (across
    the slot), q = :data:`FRACTURE_CHARGE_C`, ``scale.fracture_cycles`` field cycles, and the
    scale's fracture lattice and DEM modulus (:class:`ScaleSpec`).

    Parameters
    ----------
    scale : the sizes.
    packed_states : solid fraction -> ``packed_state.npz`` of that fraction's packing; the
        points load it (``packing.state_path``) instead of each packing the slot again.  None:
        each point packs (the driver caches the packing in the point's folder).
    """
    from coupling.scene import bundled_scene
    from coupling.studies.sweep import SweepPoint

    points = []
    for svf, name in FRACTURE_SCENES.items():
        base = copy.deepcopy(bundled_scene(name).to_dict())
        if scale.dem_youngs_modulus_pa is not None:
            for m in base["materials"].values():
                m["youngs_modulus_pa"] = min(m["youngs_modulus_pa"],
                                             scale.dem_youngs_modulus_pa)
        _override_steps(base, scale.fracture_dx_m, scale.fracture_dt_s,
                        scale.fracture_dem_substeps)
        base["packing"]["charge_c"] = FRACTURE_CHARGE_C
        if packed_states is not None:
            base["packing"] = {k: v for k, v in base["packing"].items()
                               if k not in ("solid_fraction", "diameter_m")}
            base["packing"]["state_path"] = str(Path(packed_states[svf]).resolve())
        dt = float(base["lattice"]["dt_s"])
        for f in scale.fracture_frequencies_hz:
            d = copy.deepcopy(base)
            d.setdefault("fields", {})["electric"] = {
                "amplitude_n_c": [0.0, 0.0, FRACTURE_FIELD_N_C], "frequency_hz": f,
                "phase_rad": 0.0}
            d["run"] = {"cycles": scale.fracture_cycles}
            # particle records: ~200 per run (the wall forces are written every step anyway)
            steps = scale.fracture_cycles / (f * dt)
            d["output"].update(fields_interval=0, vtk=False, checkpoint_interval=0,
                               particles_interval=max(1, int(steps // 200)))
            points.append(SweepPoint(key=f"fracture_svf{round(100 * svf)}_f{f:g}", scene=d,
                                     analysis=_WALL_ANALYSIS,
                                     params={"svf": svf, "frequency_hz": f}))
    return points
