"""``emlbdem bench coupled [--json] [--steps N] [--repeats R]``: per-part cost of coupled scenes.

Measures, from :attr:`coupling.driver.RunSummary.timings_s`, the time per coupled step of
each solver part (LBM, IMB mapping and forces, EM, DEM, output, health checks, the Python
orchestration that is the rest of the loop) for

* ``default``: the bundled default scene (one charged sphere, 48^3 closed water box,
  400 DEM substeps);
* ``fracture_35``: the bundled ``fracture_35.toml`` itself (301 quartz spheres, d = 0.1 mm,
  q = 1e-15 C, in the periodic rough-walled gel-filled slot: IMB on the voxelised walls,
  mesh walls ``lower``/``upper``, 80 x 80 x 46 lattice, dx = 12.5 um, tau = 0.98, 4 DEM
  substeps, 1e10 N/C at 50 Hz across the slot, body force), shortened to ``--steps``
  coupled steps.  The packing is made once (``coupling.scene.fracture.
  packed_state_for_scene``) and every run loads it through ``packing.state_path``;
* ``fracture_box_35`` (on request only): the same physics in a closed 1 x 1 x 0.6 mm box
  with 401 spheres on a cubic arrangement, a closed-box stand-in for the slot;

and the saving from switching parts off: Coulomb off (``coulomb.enabled = false``), EM
off (no field, no Coulomb), and wall-force sampling off (measured on the run's own
LIGGGHTS instance, ``Liggghts.run(walls="off")`` against ``"mean"``, because scenes have
no switch for it).  The ``moving`` variant runs the full scene with every particle at the
scene's estimated speed (:func:`coupling.scene.particle_speed_estimate` of the loaded
particles) along its electric force, with the field at its peak so that it keeps them
drifting (:func:`set_moving`; particles without one in seeded random directions), and so
footprints are re-mapped as in a run (``remapped_particles_per_step``,
``remap_step_fraction``).

For every scene it reports, measured in the same process, the performance targets set for
``fracture_35``: the Python orchestration share of the wall time (target
:data:`ORCHESTRATION_TARGET`) and the coupled step relative to the plain LBM step of the
same lattice and scheme, at rest (:data:`COUPLED_OVER_LBM_TARGET`) and moving
(:data:`MOVING_OVER_LBM_TARGET`).  The plain step is the driver's own fluid
(``CoupledSimulation._build_fluid``: shape, periodicity, solid voxel mask of the rock, body
force, dtype, tau and streaming scheme as the coupled run; ``scheme`` gives both).  It is
timed (``max(--steps, 50)`` steps) right before and right after each repeat of the
at-rest and the moving variant, the pair's mean is that repeat's plain step
(``plain_lbm_step_ms_before_after``), and ``coupled_over_lbm`` is the median of the
per-repeat ratios (``coupled_over_lbm_repeats``; the moving variant's under ``moving``):
on a shared machine whose speed drifts by tens of percent within minutes, a plain step
timed minutes away from the coupled one moved the ratio between 3.1 and 6.2 over four
runs of the same code, and 20 plain steps timed only after each repeat gave per-repeat
ratios of 1.41-3.25 within one run.  The relative change of the plain step across each
repeat is reported (``plain_drift_repeats``), with the median ratio of the repeats where
it stayed within :data:`STEADY_DRIFT` (``coupled_over_lbm_steady``, None if none did), so
a run taken while the machine changed speed shows it; the verdicts (:func:`targets`) use
every repeat.  One invocation reports its own medians; the acceptance number is the
median over three invocations on the same machine.  Every number is the median of
``--repeats`` pairs of runs of ``--steps`` and ``3 --steps`` coupled steps after one
warm-up run (numba compilation, caches); the per-step costs are the differences, so that
one-off setup costs (LIGGGHTS ``run 0``, the first footprint mapping) do not count.

``roofline`` (:mod:`coupling.checks.roofline`) sets each part against its bound measured
in the same process: the plain step and Eq. 14 on the covered rows against the copy
bandwidth and the FMA rate, the DEM part against LIGGGHTS stepping alone with and
without its mesh walls (``dem_alone``), each with the fraction of the bound reached.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from lbm.arguments import integer

#: Performance targets of the fracture scene at 35 %: orchestration share of the wall time,
#: and the coupled step over the plain LBM step of the same scheme, with the particles at
#: rest and moving at the scene's estimated speed.
ORCHESTRATION_TARGET = 0.02
COUPLED_OVER_LBM_TARGET = 2.0
MOVING_OVER_LBM_TARGET = 2.5
#: Seed of the moving variant's random directions (particles without an electric force).
MOVING_SEED = 24
#: Fewest plain LBM steps timed on each side of a repeat (~0.1 s at the fracture lattice;
#: 20 steps, ~50 ms, sampled the machine's drifting speed too briefly).
PLAIN_MIN_STEPS = 50
#: Largest change of the plain step between the two sides of a repeat, relative to their
#: mean, for the repeat to count as steady: the repeat's ratio, taken against that mean,
#: is then within about half of it (+-7.5 %, +-0.19 at the 2.5x target) of the ratio at
#: either side's speed.  In one run on 2026-12-15 the machine's plain step went from 5.1
#: to 2.0 ms within one repeat (drift 0.88), and that repeat's ratio was 1.97 against
#: 2.96 and 3.14 for the two steady ones.
STEADY_DRIFT = 0.15


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    parser.add_argument("--steps", type=int, default=20,
                        help="coupled steps per timed run (default 20)")
    parser.add_argument("--repeats", type=int, default=5,
                        help="timed runs per variant; medians are reported (default 5)")
    parser.add_argument("--scenes", default="default,fracture_35",
                        help="comma-separated scenes: default, fracture_35, fracture_box_35 "
                             "(default: default,fracture_35)")


def fracture_box_scene_dict() -> dict[str, Any]:
    """The ``fracture_box_35`` scene as a dict (see the module docstring)."""
    import tomllib

    from coupling.scene import bundled_scene_text

    src = tomllib.loads(bundled_scene_text("fracture_35"))
    d = {k: copy.deepcopy(v) for k, v in src.items()
         if k not in ("domain", "packing", "description")}
    lx, ly, lz = 1.0e-3, 1.0e-3, 0.6e-3
    material = src["packing"]["material"]
    d["domain"] = {"kind": "box", "size_m": [lx, ly, lz],
                   "wall_material": src["domain"]["wall_material"]}
    diameter = float(src["packing"]["diameter_m"])
    n_target = round(0.35 * lx * ly * lz / (math.pi / 6.0 * diameter ** 3))
    nx, ny, nz = 9, 9, 5
    spacing = [(length - diameter) / (n - 1) for length, n in ((lx, nx), (ly, ny), (lz, nz))]
    particles = []
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                if len(particles) == n_target:
                    break
                pos = [0.5 * diameter + i * spacing[0], 0.5 * diameter + j * spacing[1],
                       0.5 * diameter + k * spacing[2]]
                particles.append({"position_m": pos, "diameter_m": diameter,
                                  "density_kg_m3": src["packing"]["density_kg_m3"],
                                  "charge_c": src["packing"]["charge_c"],
                                  "material": material})
    d["particles"] = particles
    d["description"] = (f"fracture_35 physics in a closed {lx * 1e3:g} x {ly * 1e3:g} x "
                        f"{lz * 1e3:g} mm box: {len(particles)} spheres, "
                        f"{100 * len(particles) * math.pi / 6 * diameter ** 3 / (lx * ly * lz):.1f}"
                        " % solid fraction")
    return d


def default_scene_dict() -> dict[str, Any]:
    import tomllib

    from coupling.scene import bundled_scene_text

    return tomllib.loads(bundled_scene_text("default"))


def fracture_35_scene_dict() -> dict[str, Any]:
    """The bundled ``fracture_35`` scene as a dict, unchanged."""
    import tomllib

    from coupling.scene import bundled_scene_text

    return tomllib.loads(bundled_scene_text("fracture_35"))


SCENES = {"default": default_scene_dict, "fracture_35": fracture_35_scene_dict,
          "fracture_box_35": fracture_box_scene_dict}
#: Scenes whose targets the result lists (the targets are set for the fracture scene at 35 %).
TARGET_SCENES = ("fracture_35", "fracture_box_35")


def with_packed_state(scene_dict: dict[str, Any], cache_dir: Path) -> dict[str, Any]:
    """A fracture scene that loads its packing from ``cache_dir`` (packed there once).

    Scenes without a ``[packing]`` section, or with a ``state_path`` already, are returned
    unchanged (a copy).
    """
    from coupling.scene import scene_from_dict
    from coupling.scene.fracture import packed_state_for_scene

    d = copy.deepcopy(scene_dict)
    pk = d.get("packing")
    if pk is None or "state_path" in pk:
        return d
    _, path = packed_state_for_scene(scene_from_dict(d), cache_dir=cache_dir)
    d["packing"] = {k: v for k, v in pk.items() if k not in ("solid_fraction", "diameter_m")}
    d["packing"]["state_path"] = str(Path(path).resolve())
    return d


def variants(base: dict[str, Any], steps: int) -> dict[str, dict[str, Any]]:
    """The scene and its parts-off variants, each run for ``steps`` coupled steps."""
    from coupling.scene import scene_from_dict

    full = copy.deepcopy(base)
    dt = scene_from_dict(full).derived.step_dt_s
    full["run"] = {"seconds": steps * dt}
    full["output"] = {"particles_interval": steps, "fields_interval": 0, "vtk": False,
                      "checkpoint_interval": 0}
    out = {"full": full}
    no_coulomb = copy.deepcopy(full)
    no_coulomb["coulomb"] = dict(no_coulomb.get("coulomb", {}), enabled=False)
    out["coulomb_off"] = no_coulomb
    no_em = copy.deepcopy(no_coulomb)
    no_em.pop("fields", None)
    out["em_off"] = no_em
    moving = copy.deepcopy(full)  # run by _time_run with moving particles (set_moving)
    electric = moving.get("fields", {}).get("electric")
    if electric is not None and electric.get("frequency_hz", 0.0) > 0.0:
        electric["phase_rad"] = 0.5 * math.pi  # the field at its peak over the short run
    out["moving"] = moving
    return out


def set_moving(sim: Any, seed: int = MOVING_SEED) -> float:
    """Start every particle of a built simulation at the scene's estimated speed
    (:func:`coupling.scene.particle_speed_estimate` of the loaded particles): along its
    electric force ``q E`` where it has one (the field's drift, which the field then keeps
    up: the ``moving`` variant runs at the field's peak), else in a random direction
    (seeded).  Returns that speed [m/s]."""
    import numpy as np

    from coupling.scene import particle_speed_estimate

    p = sim.particles
    speed = particle_speed_estimate(sim.scene, zip(
        p.diameters_m.tolist(), p.densities_kg_m3.tolist(), p.charges_c.tolist(),
        [0.0] * p.n, strict=True))
    if not (math.isfinite(speed) and speed > 0.0):
        raise ValueError(f"the scene's speed estimate is {speed} m/s: no moving variant")
    d = np.random.default_rng(seed).normal(size=(p.n, 3))
    electric = sim.scene.electric
    if electric is not None and any(electric.amplitude_n_c):
        drift = np.sign(p.charges_c)[:, None] * np.asarray(electric.amplitude_n_c)
        d = np.where(np.any(drift != 0.0, axis=1)[:, None], drift, d)
    idx = sim.dem.index_of_id(np.arange(1, p.n + 1))
    sim.dem.velocities[idx] = speed * d / np.linalg.norm(d, axis=1)[:, None]
    return speed


def _count_remaps(imb: Any) -> dict[str, int]:
    """Count the particles :meth:`lbm.imb.IMBCoupling.update_particles` re-maps (and the
    steps it re-maps on) from now on."""
    counts = {"remapped": 0, "remap_steps": 0, "steps": 0}
    update = imb.update_particles

    def counted(*args: Any) -> int:
        n = update(*args)
        counts["steps"] += 1
        counts["remapped"] += int(n)
        counts["remap_steps"] += int(n > 0)
        return n

    imb.update_particles = counted
    return counts


def _time_run(scene_dict: dict[str, Any], work: Path, wall_probe_steps: int = 0,
              moving: bool = False, dem_probe: bool = False) -> dict[str, Any]:
    from coupling.driver import CoupledSimulation
    from coupling.scene import scene_from_dict

    scene = scene_from_dict(scene_dict)
    with CoupledSimulation(scene, work, progress=False, health_interval=50) as sim:
        res: dict[str, Any] = {}
        sim.build()
        if moving:
            res["speed_m_s"] = set_moving(sim)
        if sim.imb is not None:
            res["remaps"] = _count_remaps(sim.imb)
            res["covered_row_nodes"] = _covered_row_nodes(sim.imb)
        res["summary"] = sim.run()
        res["scheme"] = getattr(sim.fluid, "scheme", None)
        if wall_probe_steps and sim.dem is not None:
            n = wall_probe_steps
            chunk = max(1, scene.derived.dem_substeps)
            times = {}
            for mode in ("mean", "off", "mean", "off"):
                t0 = time.perf_counter()
                for _ in range(n):
                    sim.dem.run(chunk, walls=mode)
                times.setdefault(mode, []).append((time.perf_counter() - t0) / n)
            res["walls_probe_s"] = {m: min(v) for m, v in times.items()}
        if dem_probe and sim.dem is not None:
            from coupling.checks.roofline import mesh_contact_probe

            res["dem_alone"] = mesh_contact_probe(sim.dem, scene.derived.dem_substeps, 10,
                                                  "walls" if sim.dem.mesh_walls else None)
    return res


def _covered_row_nodes(imb: Any) -> int | None:
    """Nodes of the x rows that hold a covered node (``row_cov``), None if the coupling
    has no such flags."""
    rows = getattr(imb, "row_cov", None)
    if rows is None:
        return None
    return int(rows.astype(bool).sum()) * int(imb.shape[2])


def _plain_solver(scene_dict: dict[str, Any]) -> Any:
    """The plain :class:`lbm.solver.LBMSolver` of a scene's lattice, compiled and warm.

    Built by the driver itself (``CoupledSimulation._build_fluid``): the same shape,
    periodicity, rock mask, body force, dtype, tau and streaming scheme as the coupled
    run, so the ratio compares the coupled step with the plain step of its own scheme.
    """
    from coupling.driver import CoupledSimulation
    from coupling.scene import scene_from_dict

    d = {k: copy.deepcopy(v) for k, v in scene_dict.items() if k not in ("particles",
                                                                          "packing")}
    with tempfile.TemporaryDirectory(prefix="emlbdem_plain_") as tmp:
        # the lattice alone: the particles (a packing to load or make) play no part in it
        sim = CoupledSimulation(scene_from_dict(d), tmp, progress=False)
        sim._build_fluid()
        fl = sim.fluid
    fl.step(2)  # compile / warm caches
    return fl


def _time_plain(fl: Any, steps: int) -> float:
    """Seconds per plain step of ``fl`` over ``steps`` steps."""
    t0 = time.perf_counter()
    fl.step(steps)
    return (time.perf_counter() - t0) / steps


def _steady_per_step(short: dict[str, Any], long: dict[str, Any]) -> tuple[float, dict]:
    """Wall time and part times per step (s) from a short and a long run of one variant.

    The difference of the two runs cancels what every run pays once (LIGGGHTS setup, the
    first footprint mapping, the wall-mean fix, output files), which in runs of a few tens of
    steps was up to half of the per-step figure.
    """
    a, b = short["summary"], long["summary"]
    n = b.steps - a.steps
    parts = sorted(set(a.timings_s) | set(b.timings_s))
    return ((b.wall_s - a.wall_s) / n,
            {k: (b.timings_s.get(k, 0.0) - a.timings_s.get(k, 0.0)) / n for k in parts})


def steady_ratios(ratios: list[float], plain_pairs: list[tuple[float, float]],
                  limit: float = STEADY_DRIFT) -> tuple[list[float], float | None, int]:
    """The drift of the plain step over each repeat and the median ratio of the steady ones.

    Parameters
    ----------
    ratios : coupled / plain step of each repeat.
    plain_pairs : the plain step [s or ms] timed before and after each repeat.
    limit : largest ``|after - before| / mean(before, after)`` of a steady repeat.

    Returns
    -------
    drifts : that relative change, per repeat.
    median : the median of the steady repeats' ratios; None when no repeat was steady.
    n_steady : how many repeats were steady.
    """
    drifts = [abs(b - a) / (0.5 * (a + b)) for a, b in plain_pairs]
    steady = [r for r, d in zip(ratios, drifts, strict=True) if d <= limit]
    return drifts, (statistics.median(steady) if steady else None), len(steady)


#: Variants whose step is compared with the plain step timed around each of their repeats.
RATIO_VARIANTS = ("full", "moving")


def ratio_block(ratios: list[float], plain_pairs: list[tuple[float, float]],
                shares: dict[str, float]) -> dict[str, Any]:
    """The coupled / plain fields of one variant: the median over its repeats, over its
    steady repeats, each repeat's plain step (ms) before and after, coupled step and drift,
    and the orchestration share of its step."""
    plain_s = [0.5 * (a + b) for a, b in plain_pairs]
    drifts, steady, n_steady = steady_ratios(ratios, plain_pairs)
    return {
        "plain_lbm_step_ms": 1e3 * statistics.median(plain_s),
        "coupled_over_lbm": statistics.median(ratios),
        "coupled_over_lbm_repeats": ratios,
        "plain_lbm_step_ms_before_after": [[1e3 * a, 1e3 * b] for a, b in plain_pairs],
        "coupled_step_ms_repeats": [r * p * 1e3 for r, p in zip(ratios, plain_s,
                                                                 strict=True)],
        "plain_drift_repeats": drifts,
        "coupled_over_lbm_steady": steady,
        "steady_repeats": n_steady,
        "orchestration_share": shares.get("orchestration", 0.0),
        "non_kernel_share_upper": sum(shares.get(k, 0.0)
                                      for k in ("orchestration", "output", "health")),
    }


def _remaps_per_step(short: dict[str, Any], long: dict[str, Any]) -> dict[str, float]:
    """Re-mapped particles and re-mapping steps per coupled step, long run less short."""
    a, b = short.get("remaps"), long.get("remaps")
    if a is None or b is None or b["steps"] == a["steps"]:
        return {}
    n = b["steps"] - a["steps"]
    return {"remapped_particles_per_step": (b["remapped"] - a["remapped"]) / n,
            "remap_step_fraction": (b["remap_steps"] - a["remap_steps"]) / n}


def bench_scene(name: str, steps: int, repeats: int, work: Path) -> dict[str, Any]:
    """Per-part cost of one scene and its variants (medians over repeats).

    Each repeat runs the variant for ``steps`` and for ``3 steps`` coupled steps; the
    per-step costs are the differences (see :func:`_steady_per_step`).  The plain step
    is timed before and after every repeat of the at-rest (``full``) and the ``moving``
    variants; the roofline table (:mod:`coupling.checks.roofline`) is built for both.
    """
    from coupling.checks import roofline
    from coupling.driver import scene_particles
    from coupling.scene import scene_from_dict

    base = with_packed_state(SCENES[name](), work / f"{name}_packing")
    scene = scene_from_dict(base)
    result: dict[str, Any] = {
        "description": scene.description, "nodes_xyz": list(scene.derived.nodes),
        "particles": scene_particles(scene).n, "dem_substeps": scene.derived.dem_substeps,
        "steps_per_run": [steps, 3 * steps], "repeats": repeats,
        "method": "per-step costs = (run of 3 N steps - run of N steps) / 2 N, medians over "
                  "repeats", "variants": {}}
    vs = variants(base, steps)
    vs_long = variants(base, 3 * steps)
    warm = copy.deepcopy(vs["full"])
    warm["run"] = {"seconds": 2 * scene.derived.step_dt_s}
    _time_run(warm, work / f"{name}_warm")
    plain = _plain_solver(vs["full"])
    plain_steps = max(steps, PLAIN_MIN_STEPS)
    pairs: dict[str, list[tuple[float, float]]] = {v: [] for v in RATIO_VARIANTS}
    ratios: dict[str, list[float]] = {v: [] for v in RATIO_VARIANTS}
    extra: dict[str, dict[str, Any]] = {}
    for vname in vs:
        walls, parts_runs, probes, remaps, dem_alone = [], [], [], [], []
        moving = vname == "moving"
        for r in range(repeats):
            if vname in RATIO_VARIANTS:  # the plain step on both sides of the pair of runs
                before = _time_plain(plain, plain_steps)
            short = _time_run(vs[vname], work / f"{name}_{vname}_{r}_short", moving=moving)
            long = _time_run(vs_long[vname], work / f"{name}_{vname}_{r}_long",
                             wall_probe_steps=min(steps, 10) if vname == "full" else 0,
                             moving=moving, dem_probe=vname == "full")
            wall_s, parts_s = _steady_per_step(short, long)
            if vname in RATIO_VARIANTS:
                after = _time_plain(plain, plain_steps)
                pairs[vname].append((before, after))
                ratios[vname].append(wall_s / (0.5 * (before + after)))
            walls.append(wall_s)
            parts_runs.append(parts_s)
            remaps.append(_remaps_per_step(short, long))
            if "walls_probe_s" in long:
                probes.append(long["walls_probe_s"])
            if "dem_alone" in long:
                dem_alone.append(long["dem_alone"])
        parts = sorted({k for p in parts_runs for k in p})
        per_step = {k: 1e3 * statistics.median(p.get(k, 0.0) for p in parts_runs)
                    for k in parts}
        wall = statistics.median(walls)
        entry: dict[str, Any] = {
            "active_parts": long["summary"].active_parts,
            "step_ms": 1e3 * wall,
            "parts_ms_per_step": per_step,
            "parts_share": {k: v / (1e3 * wall) for k, v in per_step.items()},
        }
        for key in sorted({k for m in remaps for k in m}):
            entry[key] = statistics.median(m[key] for m in remaps if key in m)
        if moving:
            entry["speed_m_s"] = long["speed_m_s"]
        if probes:
            mean = statistics.median(p["mean"] for p in probes)
            off = statistics.median(p["off"] for p in probes)
            result["wall_sampling"] = {
                "dem_chunk_ms_with_walls": 1e3 * mean, "dem_chunk_ms_walls_off": 1e3 * off,
                "saving_ms_per_step": 1e3 * (mean - off),
                "saving_pct_of_step": 100.0 * (mean - off) / wall,
                "how": "same LIGGGHTS instance after the run: Liggghts.run(substeps, "
                       "walls='mean' | 'off'); scenes have no switch for it"}
        if dem_alone:
            extra["dem_alone"] = {k: None if dem_alone[0][k] is None else
                                  statistics.median(d[k] for d in dem_alone)
                                  for k in dem_alone[0]}
        extra.setdefault("covered_row_nodes", {})[vname] = long.get("covered_row_nodes")
        extra["scheme"] = long.get("scheme")
        result["variants"][vname] = entry
    full_ms = result["variants"]["full"]["step_ms"]
    for vname, entry in result["variants"].items():
        if vname == "moving":
            entry["extra_over_at_rest_ms_per_step"] = entry["step_ms"] - full_ms
        elif vname != "full":
            entry["saving_ms_per_step"] = full_ms - entry["step_ms"]
            entry["saving_pct"] = 100.0 * (full_ms - entry["step_ms"]) / full_ms
    # at rest: the fields at the top level; moving: the same fields under "moving"
    result.update(ratio_block(ratios["full"], pairs["full"],
                              result["variants"]["full"]["parts_share"]))
    result["moving"] = ratio_block(ratios["moving"], pairs["moving"],
                                   result["variants"]["moving"]["parts_share"])
    result["moving"]["speed_m_s"] = result["variants"]["moving"]["speed_m_s"]
    result["scheme"] = {"coupled": extra.get("scheme"), "plain": plain.scheme}
    result["roofline"] = _roofline(scene, plain, result, extra, roofline)
    return result


def _roofline(scene: Any, plain: Any, result: dict[str, Any], extra: dict[str, Any],
              roofline: Any) -> dict[str, Any]:
    """The roofline tables of the at-rest and moving variants, with the bounds used."""
    nz, ny, nx = plain.shape
    bandwidth = roofline.copy_bandwidth((nz, ny, nx), plain.dtype)
    peak = roofline.fma_peak()
    out: dict[str, Any] = {"copy_bandwidth_gb_s": bandwidth, "fma_peak_gflops": peak,
                           "dem_alone": extra.get("dem_alone"),
                           "eq14_flops_per_covered_row_node": roofline.EQ14_FLOPS_PER_NODE,
                           "eq14_bytes_per_covered_row_node": roofline.eq14_bytes_per_node(
                               plain.dtype.itemsize, plain.scheme),
                           "plain_bytes_per_node": roofline.population_bytes(
                               plain.dtype.itemsize, plain.scheme)}
    for vname, key in (("full", "at_rest"), ("moving", "moving")):
        block = result if vname == "full" else result["moving"]
        out[key] = roofline.roofline_table(
            nodes=nx * ny * nz, covered_row_nodes=extra["covered_row_nodes"].get(vname),
            itemsize=plain.dtype.itemsize, scheme=plain.scheme,
            plain_ms=block["plain_lbm_step_ms"],
            parts_ms=result["variants"][vname]["parts_ms_per_step"],
            bandwidth_gb_s=bandwidth, peak_gflops=peak,
            substeps=scene.derived.dem_substeps, dem_alone=extra.get("dem_alone"))
    return out


def machine_info() -> dict[str, Any]:
    """Python, CPU count, platform, numba threads, vector width and the 1-minute load."""
    info: dict[str, Any] = {"python": platform.python_version(), "cpus": os.cpu_count(),
                            "platform": platform.platform()}
    import numba

    from lbm.simd import vector_width

    info["numba_threads"] = numba.get_num_threads()
    info["vector_width_bits"] = vector_width()
    try:
        info["load_average_1min"] = os.getloadavg()[0]
    except OSError:  # pragma: no cover
        pass
    return info


def run_bench(scenes: list[str], steps: int, repeats: int) -> dict[str, Any]:
    """Run the benchmark; returns the JSON-ready result."""
    with tempfile.TemporaryDirectory(prefix="emlbdem_bench_") as tmp:
        work = Path(tmp)
        out: dict[str, Any] = {"benchmark": "coupled", "machine": machine_info(), "scenes": {}}
        for name in scenes:
            out["scenes"][name] = bench_scene(name, steps, repeats, work)
    for tname in TARGET_SCENES:
        frac = out["scenes"].get(tname)
        if frac is not None:
            out[f"targets_{tname}"] = targets(frac)
    out["machine"]["load_average_1min_end"] = os.getloadavg()[0]
    from lbm.threadlayer import current_layer

    out["machine"]["threading_layer"] = current_layer()  # chosen at the first kernel
    return out


def targets(r: dict[str, Any]) -> dict[str, Any]:
    """One invocation's verdicts against the targets (:data:`COUPLED_OVER_LBM_TARGET` at
    rest, :data:`MOVING_OVER_LBM_TARGET` moving, :data:`ORCHESTRATION_TARGET`) from a
    scene's result.  The acceptance number is the median of ``coupled_over_lbm`` (and of
    ``moving_over_lbm``) over three invocations on the same machine; the verdicts here use
    every repeat of this one, and the ``_steady`` medians the repeats whose plain step held
    still (:data:`STEADY_DRIFT`): a machine whose speed changes within a repeat makes that
    repeat's ratio meaningless, in either direction."""
    mv = r["moving"]
    orchestration = max(r["orchestration_share"], mv["orchestration_share"])
    return {
        "scheme": r["scheme"],
        "coupled_over_lbm": r["coupled_over_lbm"],
        "coupled_over_lbm_target": COUPLED_OVER_LBM_TARGET,
        "coupled_over_lbm_met": r["coupled_over_lbm"] <= COUPLED_OVER_LBM_TARGET,
        "coupled_over_lbm_steady": r["coupled_over_lbm_steady"],
        "steady_repeats": r["steady_repeats"],
        "moving_over_lbm": mv["coupled_over_lbm"],
        "moving_over_lbm_target": MOVING_OVER_LBM_TARGET,
        "moving_over_lbm_met": mv["coupled_over_lbm"] <= MOVING_OVER_LBM_TARGET,
        "moving_over_lbm_steady": mv["coupled_over_lbm_steady"],
        "moving_steady_repeats": mv["steady_repeats"],
        "orchestration_share": r["orchestration_share"],
        "moving_orchestration_share": mv["orchestration_share"],
        "orchestration_target": ORCHESTRATION_TARGET,
        "orchestration_met": orchestration <= ORCHESTRATION_TARGET,
        "repeats": r["repeats"],
        "plain_lbm_step_ms": r["plain_lbm_step_ms"],
        "plain_drift_max": max(r["plain_drift_repeats"] + mv["plain_drift_repeats"]),
        "slowest_parts_ms_per_step": dict(sorted(
            r["variants"]["full"]["parts_ms_per_step"].items(),
            key=lambda kv: -kv[1])[:3]),
        "moving_slowest_parts_ms_per_step": dict(sorted(
            r["variants"]["moving"]["parts_ms_per_step"].items(),
            key=lambda kv: -kv[1])[:3]),
    }


def _check_args(args: argparse.Namespace) -> list[str]:
    for name in ("steps", "repeats"):
        integer(f"--{name}", getattr(args, name), ge=1)
    scenes = [s.strip() for s in args.scenes.split(",") if s.strip()]
    unknown = [s for s in scenes if s not in SCENES]
    if unknown or not scenes:
        raise ValueError(f"--scenes: unknown {unknown or scenes!r} (allowed: "
                         f"{', '.join(SCENES)})")
    return scenes


def _ratio_line(label: str, r: dict[str, Any]) -> str:
    steady = r["coupled_over_lbm_steady"]
    steady_s = "none" if steady is None else f"{steady:.2f}x"
    return (f"  {label}: plain LBM {r['plain_lbm_step_ms']:.2f} ms/step; coupled/LBM "
            f"{r['coupled_over_lbm']:.2f}x (steady repeats {r['steady_repeats']}"
            f"/{len(r['coupled_over_lbm_repeats'])}: {steady_s}); orchestration "
            f"{100 * r['orchestration_share']:.1f} %")


def _text(result: dict[str, Any]) -> str:
    lines = []
    for name, r in result["scenes"].items():
        lines.append(f"{name}: {r['description']} (scheme: coupled "
                     f"{r['scheme']['coupled']}, plain {r['scheme']['plain']})")
        for vname, v in r["variants"].items():
            parts = ", ".join(f"{k} {ms:.2f}" for k, ms in v["parts_ms_per_step"].items())
            save = f"  (saves {v['saving_pct']:.1f} %)" if "saving_pct" in v else ""
            lines.append(f"  {vname:<12s} {v['step_ms']:8.2f} ms/step{save}: {parts}")
        if "wall_sampling" in r:
            w = r["wall_sampling"]
            lines.append(f"  wall sampling: {w['saving_ms_per_step']:.3f} ms/step "
                         f"({w['saving_pct_of_step']:.1f} %)")
        lines.append(_ratio_line("at rest", r))
        lines.append(_ratio_line(f"moving at {r['moving']['speed_m_s']:.3g} m/s",
                                 r["moving"]))
        roof = r["roofline"]
        lines.append(f"  roofline (copy bound {roof['copy_bandwidth_gb_s']:.1f} GB/s, FMA "
                     f"peak {roof['fma_peak_gflops']:.1f} GFLOP/s; fraction = bound / time):")
        for key in ("at_rest", "moving"):
            for row in roof[key]:
                frac = row["fraction_of_bound"]
                frac_s = "" if frac is None else (f", {row['bound']} bound "
                                                  f"{row['bound_ms']:.3f} ms, {frac:.2f}")
                lines.append(f"    {key:<8s}{row['part']:<62s} {row['ms']:7.3f} ms "
                             f"({row['plain_steps']:.2f} plain){frac_s}")
    return "\n".join(lines)


def main(args: argparse.Namespace) -> int:
    try:
        scenes = _check_args(args)
    except ValueError as exc:
        print(f"emlbdem bench coupled: {exc}", file=sys.stderr)
        return 2
    result = run_bench(scenes, args.steps, args.repeats)
    print(json.dumps(result, indent=2) if args.json else _text(result))
    return 0
