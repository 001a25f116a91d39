"""Scene checks that keep a run from dying in LIGGGHTS, and that report every fault at once.

* All problems in one error: the cross-section checks run on every section that could be
  built, so a scene with ten faults (``tests/scenes/ten_faults.toml``) lists ten.
* The limits LIGGGHTS 3.8 ends the process for (``coupling.scene.liggghts_limits``,
  ``material_problems``) are scene errors with their key paths; the decks set
  ``hard_particles yes``, so real moduli (quartz, 7e10 Pa) run.
* Particles inside the domain and clear of each other for all particles at once
  (``coupling.scene.placement``), checked against the pairwise definition.
"""

from __future__ import annotations

import copy
import itertools
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scene_fixtures import dem_wall_impact, dump_toml

from coupling.scene import SceneError, bundled_scene, load_scene, scene_from_dict
from coupling.scene.placement import MAX_LISTED, inside_box_problems, overlap_problems
from lbm.analytic import rayleigh_time_step
from liggghts_inputs import deck_path

HERE = Path(__file__).parent
REPO = HERE.parent


def default_dict() -> dict:
    return copy.deepcopy(bundled_scene().to_dict())


def problems_of(d: dict) -> dict[str, str]:
    with pytest.raises(SceneError) as info:
        scene_from_dict(d)
    return dict(info.value.problems)


# ----------------------------------------------------------------------- all in one error

#: The ten faults of tests/scenes/ten_faults.toml, one key path each (see its header).
TEN_FAULTS = {
    "materials.quartz.poisson_ratio": "must be >= 0",
    "materials.quartz.restitution": "must be > 0.05",
    "particles[0].diameter_m": "must be > 0",
    "particles[1].position_m": "x = 0.003 not in [r, L - r]",
    "particles[2].position_m": "x = 0.0001 not in [r, L - r]",
    "run.cycles": "frequency_hz > 0 (got 0.0)",
    "lattice.tua": "did you mean 'tau'",
    "output.particles_interval": "must be an integer >= 1",
    "dem.em_interval": "must be an integer >= 1",
    "domain.wall_material": "unknown material 'granite'",
}


def test_ten_fault_scene_lists_all_ten_in_one_error():
    """The faults only the cross-section checks find (a particle outside the box, one in a
    wall, cycles of a static field, the unknown wall material) are listed with the faults
    of the sections, not hidden behind them (5 of the 10 without check_partial)."""
    with pytest.raises(SceneError) as info:
        load_scene(HERE / "scenes" / "ten_faults.toml")
    problems = dict(info.value.problems)
    assert len(info.value.problems) == 10, info.value
    assert set(problems) == set(TEN_FAULTS)
    for path, words in TEN_FAULTS.items():
        assert words in problems[path], (path, problems[path])


def test_faults_of_a_broken_section_do_not_hide_the_others():
    """A broken lattice (tau <= 1/2) skips only the checks that need it: the particle
    outside the box is still reported, and no spurious 'lattice missing'."""
    d = default_dict()
    d["lattice"].pop("dt_s")
    d["lattice"]["tau"] = 0.4
    d["particles"][0]["position_m"] = [3e-3, 1.2e-3, 1.2e-3]
    problems = problems_of(d)
    assert set(problems) == {"lattice.tau", "particles[0].position_m"}, problems


def test_broken_particle_keeps_the_indices_of_the_others():
    d = default_dict()
    p0 = d["particles"][0]
    d["particles"] = [dict(p0, density_kg_m3=-1.0),
                      dict(p0, position_m=[3e-3, 1.2e-3, 1.2e-3])]
    problems = problems_of(d)
    assert set(problems) == {"particles[0].density_kg_m3", "particles[1].position_m"}


# ----------------------------------------------------------------------- LIGGGHTS limits

def test_poisson_minus_half_refused_with_its_key_path():
    """LIGGGHTS ends the process on '0 <= poissonsRatio <= 0.5 required'; nu = -0.5 is a
    valid Material (-1 < nu < 0.5) but a scene error."""
    d = default_dict()
    d["materials"]["quartz"]["poisson_ratio"] = -0.5
    problems = problems_of(d)
    assert list(problems) == ["materials.quartz.poisson_ratio"]
    assert "must be >= 0" in problems["materials.quartz.poisson_ratio"]
    assert "got -0.5" in problems["materials.quartz.poisson_ratio"]


def test_restitution_at_liggghts_floor_refused():
    """LIGGGHTS ends the process on '0.05 < coefficientRestitution <= 1 required'."""
    d = default_dict()
    d["materials"]["quartz"]["restitution"] = 0.05
    problems = problems_of(d)
    assert "must be > 0.05" in problems["materials.quartz.restitution"]
    d["materials"]["quartz"]["restitution"] = 0.0501
    scene_from_dict(d)


def test_every_deck_with_moduli_allows_hard_particles():
    """``hard_particles yes`` before the first ``fix property/global youngsModulus`` of every
    LIGGGHTS deck: without it LIGGGHTS 3.8 ends the process for E > 1e9 Pa."""
    decks = [p for p in deck_path("box.in").parent.glob("*.in")
             if "youngsModulus" in p.read_text() and not p.name.startswith("lammps_")]
    assert {p.name for p in decks} >= {"box.in", "fracture_run.in", "fracture_pack.in"}
    for deck in decks:
        lines = [ln.split("#")[0].split() for ln in deck.read_text().splitlines()]
        words = [ln for ln in lines if ln]
        hard = next(i for i, ln in enumerate(words) if ln[:2] == ["hard_particles", "yes"])
        moduli = next(i for i, ln in enumerate(words) if "youngsModulus" in ln)
        assert hard < moduli, deck.name


def quartz_dem_only(substeps_fraction: float = 0.15) -> dict:
    """One real-quartz sphere (E = 7e10 Pa) bouncing off a box wall, no fluid, with the DEM
    step a fraction of its Rayleigh time."""
    dt = substeps_fraction * rayleigh_time_step(2.5e-4, 2650.0, 7e10, 0.17)
    return dem_wall_impact("quartz", 7e10, 5e-4, 5e-7, 0.05, dt, 4000 * dt, 100)


def write_toml(d: dict, path: Path) -> Path:
    path.write_text(dump_toml(d))
    return path


def test_real_quartz_modulus_runs(tmp_path):
    """E = 7e10 Pa (real quartz): a wall bounce runs to completion in a child ``emlbdem
    run`` (without hard_particles LIGGGHTS ends that process: 'youngsModulus <= 1e9
    required for SI units'), and the sphere comes back off the wall."""
    scene = write_toml(quartz_dem_only(), tmp_path / "quartz.toml")
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(REPO), NUMBA_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-m", "coupling.cli", "run", str(scene),
                           "--out", str(out), "--no-progress", "--no-plot"],
                          capture_output=True, text=True, env=env, timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed"
    from coupling.output import open_results

    with open_results(out / "results.h5") as h5:
        vx = h5["particles/velocity_m_s"][-1, 0, 0]
    assert vx > 0.0  # rebounded off the x = 0 wall


def test_rayleigh_step_uses_the_real_modulus():
    """The default scene's 400 substeps are 0.12 of the Rayleigh time at its softened
    E = 1e9 Pa; at the real 7e10 Pa the Rayleigh time is sqrt(70) shorter and the same
    substeps are refused, naming dem.substeps."""
    d = default_dict()
    d["materials"]["quartz"]["youngs_modulus_pa"] = 7e10
    problems = problems_of(d)
    assert list(problems) == ["dem.substeps"]
    assert "Rayleigh time" in problems["dem.substeps"]
    t_r = rayleigh_time_step(2.5e-4, 2650.0, 7e10, 0.17)
    limit = scene_from_dict(default_dict()).dem.rayleigh_fraction_limit
    d["dem"]["substeps"] = math.ceil(1e-4 / (limit * t_r))
    d["dem"]["em_interval"] = d["dem"]["substeps"]
    assert scene_from_dict(d).derived.dem_dt_s <= limit * t_r


def test_too_many_neighbour_bins_refused():
    """LIGGGHTS ends the process on 'Too many neighbor bins' (> 2^31 - 1): a 1 m DEM-only
    box of 0.1 mm spheres would need (1 m / 0.05 mm)^3 = 8e12 bins."""
    d = quartz_dem_only()
    d["domain"]["size_m"] = [1.0, 1.0, 1.0]
    d["particles"][0]["diameter_m"] = 1e-4
    d["dem"]["dt_s"] = 1e-9
    problems = problems_of(d)
    assert "Too many neighbor bins" in problems["domain.size_m"]
    d["domain"]["size_m"] = [0.02, 0.02, 0.02]  # 6.4e7 bins
    scene_from_dict(d)


def test_too_many_wall_triangles_per_particle_refused():
    """'mesh neighbor list overflow': a 0.1 mm sphere over a wall of 2 um vertex spacing
    would be near ~10^4 triangles (LIGGGHTS' limit: 2000)."""
    import tomllib

    from coupling.scene import bundled_scene_text

    d = tomllib.loads(bundled_scene_text("fracture_10"))
    d["domain"]["surface_nx"] = d["domain"]["surface_ny"] = 500
    d["domain"]["correlation_length_m"] = 2e-4
    problems = problems_of(d)
    assert "mesh neighbor list overflow" in problems["domain.surface_nx"]


# ----------------------------------------------------------------------- placement

def brute_overlaps(pos, radii, ext, per):
    found = []
    for i, j in itertools.combinations(range(len(pos)), 2):
        d = pos[j] - pos[i]
        for a in range(3):
            if per[a]:
                d[a] -= ext[a] * round(d[a] / ext[a])
        if math.sqrt(float(d @ d)) < radii[i] + radii[j]:
            found.append((i, j))
    return found


@pytest.mark.parametrize("periodic", [(False, False, False), (True, True, False)])
def test_overlaps_match_all_pairs(periodic):
    rng = np.random.default_rng(4)
    ext = np.array([1e-3, 1.2e-3, 0.8e-3])
    n = 400
    pos = rng.uniform(0.0, 1.0, (n, 3)) * ext
    radii = rng.uniform(2e-5, 6e-5, n)
    expected = brute_overlaps(pos, radii, ext, periodic)
    assert len(expected) > 20  # the set has overlaps, across the seams too when periodic
    items = overlap_problems(list(range(n)), pos, radii, ext, periodic)
    if len(expected) > MAX_LISTED:
        assert items[-1] == ("particles", (f"{len(expected) - MAX_LISTED} more overlapping "
                                          "pairs not listed"))
        items = items[:-1]
    got = [(int(msg.split("overlaps particles[")[1].split("]")[0]),
            int(path.split("[")[1].split("]")[0])) for path, msg in items]
    assert got == sorted(expected, key=lambda ij: (ij[1], ij[0]))[:MAX_LISTED]


def test_inside_box_matches_the_definition():
    rng = np.random.default_rng(5)
    ext = np.array([1e-3, 1e-3, 1e-3])
    pos = rng.uniform(-1e-4, 1.1e-3, (300, 3))
    radii = np.full(300, 5e-5)
    per = (True, False, False)
    bad = [k for k in range(300)
           if not (0.0 <= pos[k, 0] < ext[0])
           or not all(radii[k] <= pos[k, a] <= ext[a] - radii[k] for a in (1, 2))]
    items = inside_box_problems(list(range(300)), pos, radii, ext, per)
    assert len(items) == MAX_LISTED + 1
    assert [p for p, _ in items[:-1]] == [f"particles[{k}].position_m" for k in bad[:MAX_LISTED]]
    assert items[-1][1] == f"{len(bad) - MAX_LISTED} more particles outside the domain not listed"
