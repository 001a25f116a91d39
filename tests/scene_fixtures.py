"""Scene dicts shared by several test modules (deep-copy before changing them)."""

from __future__ import annotations

import copy
import json
from typing import Any

#: A small coupled scene: 2.4 mm water box on 16^3 nodes (dx = 150 um), one quartz-like
#: sphere of d = 0.6 mm (a/dx = 2) at the centre, 50 Hz field; tau = 0.62 gives
#: dt = 0.12 dx^2 / (3 nu) = 0.9 ms.  The contact modulus 1e7 Pa gives a Rayleigh time of
#: 26 us, so 200 DEM substeps (4.5 us = 0.17 t_R) pass the pre-flight.  q E0 = 5e-7 N:
#: steady lattice Mach 0.038 (the start-up transient peaks near twice that, < 0.1).
SMALL_CHARGED_BOX: dict[str, Any] = {
    "domain": {"kind": "box", "size_m": [2.4e-3] * 3, "wall_material": "q"},
    "fluid": {"density_kg_m3": 1000.0, "viscosity_pa_s": 1e-3},
    "lattice": {"dx_m": 1.5e-4, "tau": 0.62},
    "particles": [{"position_m": [1.2e-3] * 3, "diameter_m": 6e-4, "density_kg_m3": 2650.0,
                   "charge_c": 5e-16, "material": "q"}],
    "materials": {"q": {"youngs_modulus_pa": 1e7, "poisson_ratio": 0.17,
                        "restitution": 0.9, "friction": 0.5}},
    "dem": {"substeps": 200},
    "fields": {"electric": {"amplitude_n_c": [1e9, 0.0, 0.0], "frequency_hz": 50.0}},
    "output": {"particles_interval": 1},
}

#: DEM step of the DEM-only variants of SMALL_CHARGED_BOX [s]: the coupled scene's DEM step,
#: 0.9 ms / 200 substeps.
DEM_ONLY_DT_S = 4.5e-6


def with_sections(base: dict[str, Any], **changes: Any) -> dict[str, Any]:
    """A deep copy of ``base`` with top-level sections replaced by (copies of) ``changes``."""
    d = copy.deepcopy(base)
    d.update(copy.deepcopy(changes))
    return d


def without_fluid(d: dict[str, Any]) -> dict[str, Any]:
    """``d``, changed in place: no fluid and no lattice, stepped by DEM steps of
    :data:`DEM_ONLY_DT_S` (a DEM-only scene)."""
    d.pop("lattice")
    d["fluid"] = {"enabled": False}
    d["dem"] = {"dt_s": DEM_ONLY_DT_S}
    return d


def dump_toml(d: dict[str, Any], prefix: str = "") -> str:
    """A scene dict as TOML text: keys of plain values and lists of numbers, tables and
    arrays of tables, to any depth (what scene dicts hold)."""
    def value(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list | tuple):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(float(v)) if isinstance(v, float) else str(v)

    lines = [f"{k} = {value(v)}" for k, v in d.items()
             if not isinstance(v, dict) and not (isinstance(v, list) and v
                                                 and isinstance(v[0], dict))]
    for k, v in d.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            lines += ["", f"[{name}]", dump_toml(v, name + ".")]
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for item in v:
                lines += ["", f"[[{name}]]", dump_toml(item, name + ".")]
    return "\n".join(line for line in lines if line is not None) + "\n"


def dem_wall_impact(material: str, youngs_modulus_pa: float, diameter_m: float, gap_m: float,
                    speed_m_s: float, dt_s: float, seconds: float,
                    particles_interval: int) -> dict[str, Any]:
    """One sphere of ``material`` (density 2650 kg/m^3, Poisson 0.17, restitution 0.9,
    friction 0.5) ``gap_m`` clear of the x-low wall of a 2.4 mm box, moving onto it at
    ``speed_m_s``; no fluid, DEM steps of ``dt_s``."""
    r = 0.5 * diameter_m
    return {
        "domain": {"kind": "box", "size_m": [2.4e-3] * 3, "wall_material": material},
        "fluid": {"enabled": False},
        "particles": [{"position_m": [r + gap_m, 1.2e-3, 1.2e-3],
                       "diameter_m": diameter_m, "density_kg_m3": 2650.0,
                       "material": material, "velocity_m_s": [-speed_m_s, 0.0, 0.0]}],
        "materials": {material: {"youngs_modulus_pa": youngs_modulus_pa,
                                 "poisson_ratio": 0.17, "restitution": 0.9,
                                 "friction": 0.5}},
        "dem": {"dt_s": dt_s},
        "run": {"seconds": seconds},
        "output": {"particles_interval": particles_interval},
    }
