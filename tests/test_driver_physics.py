"""The physics users expect, through the coupled driver: gravity and buoyancy, the
inner-fluid correction, stop conditions, spin and units in the results file, static
fields, periodic boxes and wall materials."""

from __future__ import annotations

import copy

import numpy as np

from coupling.driver import CoupledSimulation
from coupling.output import open_results
from coupling.scene import scene_from_dict
from tests.scene_fixtures import SMALL_CHARGED_BOX, with_sections, without_fluid

#: A stiff-enough, dissipative contact: Rayleigh time 26 us (E = 1e7 Pa, d = 0.6 mm).
SOFT = {"youngs_modulus_pa": 1e7, "poisson_ratio": 0.17, "restitution": 0.5, "friction": 0.5}


def box_scene(**changes):
    """SMALL_CHARGED_BOX (16^3 nodes, d = 0.6 mm, a/dx = 2) without charge or field, in
    a fluid 10x more viscous than water: dt = 90 us, Stokes settling speed of quartz
    32 mm/s (lattice Mach 0.033)."""
    d = with_sections(SMALL_CHARGED_BOX, fluid={"density_kg_m3": 1000.0,
                                                "viscosity_pa_s": 0.01},
                      dem={"substeps": 20}, materials={"q": dict(SOFT)},
                      run={"seconds": 0.01})
    d["particles"][0]["charge_c"] = 0.0
    del d["fields"]
    d.update(copy.deepcopy(changes))
    return d


def run(d, path, **kwargs):
    scene = scene_from_dict(d)
    with CoupledSimulation(scene, path, progress=False, **kwargs) as sim:
        summary = sim.run()
    return scene, summary


def records(path, *names):
    with open_results(path / "results.h5") as f:
        return [f[name][:] for name in names]


def test_dem_only_gravity_goes_to_liggghts(tmp_path):
    d = without_fluid(box_scene(gravity={"acceleration_m_s2": [0.0, 0.0, -9.81]},
                                run={"seconds": 2e-3}))
    d["output"] = {"particles_interval": 1}
    run(d, tmp_path)
    t, vz = records(tmp_path, "particles/time_s", "particles/velocity_m_s")
    # free fall from rest, exactly g t (velocity Verlet; before any contact)
    np.testing.assert_allclose(vz[:, 0, 2], -9.81 * t, rtol=1e-9, atol=1e-15)


