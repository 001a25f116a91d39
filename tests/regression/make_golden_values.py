"""Regenerate ``golden_values.json``: numbers the tests compare with that come from the
code's own output (not from the literature).

    python tests/regression/make_golden_values.py

Every entry of :data:`VALUES` names what it is and the expression that computes it; the
tests evaluate the same expression and compare it with the stored value through
``tests/golden.py``.  A test failing against this file means the code now computes
something else: if that is meant (a scene, an estimate or a model changed), rerun this
script and say in the commit which values moved and why; if not, it is a regression.
Checks against published references (Zick & Homsy, Landau & Lifshitz, Johnson, the
paper's tables) are not here: they live in the tests with their tolerances.
"""

from __future__ import annotations

import datetime
import json
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
OUTPUT = HERE / "golden_values.json"


def _scene(name: str) -> Any:
    from coupling.scene import bundled_scene

    return bundled_scene(name)


def _ci_fracture_nodes() -> list[int]:
    from coupling.scene import scene_from_dict
    from coupling.studies.reproduce import SCALES, fracture_points

    (point, *_) = fracture_points(SCALES["ci"])
    return list(scene_from_dict(point.scene).derived.nodes)


def _paper_snr_db(method: str) -> float:
    from coupling.studies import snr

    return float(snr.paper_snr(0.35, method)[0]["snr_db"])


def _softened_impact() -> Any:
    from coupling.studies.parameters import PaperDefaults
    from lbm import analytic as an

    d = PaperDefaults()
    p, soft = d.particle, d.dem_particle_material()
    e_star = an.effective_modulus(soft.youngs_modulus_pa, soft.poisson_ratio,
                                  soft.youngs_modulus_pa, soft.poisson_ratio)
    return an.hertz_impact(1.0, p.mass_kg / 2, p.radius_m / 2, e_star), p.radius_m


#: name -> (what it is, how it is computed).
VALUES: dict[str, tuple[str, Callable[[], Any]]] = {
    "scene.fracture_10.nodes": (
        ("lattice nodes (nx, ny, nz) of the bundled fracture_10 scene (the rough walls' "
         "z range plus one solid layer each side, coupling.fracture.lattice_frame)"),
        lambda: list(_scene("fracture_10").derived.nodes)),
    "scene.fracture_35.nodes": (
        "lattice nodes (nx, ny, nz) of the bundled fracture_35 scene",
        lambda: list(_scene("fracture_35").derived.nodes)),
    **{f"scene.{name}.particle_speed_estimate_m_s": (
        f"pre-flight speed estimate of {name} (oscillating-sphere amplitude, m/s)",
        lambda name=name: _scene(name).derived.particle_speed_estimate_m_s)
       for name in ("fracture_10", "fracture_35")},
    **{f"scene.{name}.mach_estimate": (
        f"pre-flight lattice Mach estimate of {name}",
        lambda name=name: _scene(name).derived.mach_estimate)
       for name in ("fracture_10", "fracture_35")},
    "reproduce.ci.fracture_nodes": (
        "lattice nodes (nx, ny, nz) of the reproduce fracture points at --scale ci",
        _ci_fracture_nodes),
    "snr.paper_snr.svf35.pressure.50m_db": (
        ("SNR at 50 m of estimate I (Eq. 25, trimmed pressure, lower wall) from the paper's "
         "Table 2 at 35 % SVF through our Eqs. 25-28 (dB)"),
        lambda: _paper_snr_db("pressure")),
    "snr.paper_snr.svf35.impulse.50m_db": (
        "SNR at 50 m of estimate II (Eq. 26, impulse) from the paper's Table 2 (dB)",
        lambda: _paper_snr_db("impulse")),
    "parameters.softened_pair_impact.max_overlap_over_radius": (
        ("largest overlap over the radius of a 1 m/s pair impact of the softened DEM quartz "
         "(coupling.studies.parameters.PaperDefaults)"),
        lambda: _softened_impact()[0].max_overlap_m / _softened_impact()[1]),
    "parameters.softened_pair_impact.contact_time_s": (
        "contact time of that impact (s)",
        lambda: _softened_impact()[0].contact_time_s),
}


def current_values() -> dict[str, dict[str, Any]]:
    """``name -> {"value", "what"}`` for every entry of :data:`VALUES`."""
    return {name: {"value": fn(), "what": what} for name, (what, fn) in VALUES.items()}


def main() -> None:
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                            check=True, cwd=HERE).stdout.strip()
    doc = {"what": ("numbers from emlbdem's own output that tests compare with "
                    "(tests/golden.py); not checks against the literature"),
           "generated_by": "python tests/regression/make_golden_values.py",
           "generated_at_commit": commit, "date": datetime.date.today().isoformat(),
           "values": current_values()}
    OUTPUT.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    main()
