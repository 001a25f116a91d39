"""``emlbdem bench dem [--json] [--particles 1000,10000] [--intervals 10,100] [--repeats R]``:
the DEM-only driver against LIGGGHTS alone on the same deck.

For each particle count and particle record interval it builds a DEM-only scene
(:func:`scene_dict`: a closed box of quartz-like spheres, d = 1 mm, on a simple cubic
arrangement of pitch 1.2 d, each moving at :data:`SPEED_M_S` in a seeded random
direction, so that they collide with each other and with the six plane walls; records
every ``--intervals`` DEM steps, 10 being the scene default) and times, in alternating
repeats in one process, in wall-clock and in process CPU time:

* ``driver``: :meth:`coupling.driver.CoupledSimulation.run` of the scene, as
  ``emlbdem run`` runs it (records, health checks, HDF5 file), from its outputs opened
  to its return: the stepping loop and the writing of the records still buffered at the
  end (:func:`_time_driver`);
* ``liggghts``: LIGGGHTS alone on the same deck: a second instance built by the driver
  from the same scene (same deck, variables, particles, velocities, neighbour skin), its
  wall-sampling compute removed, advanced by the same number of steps in one
  ``run N pre no post no`` after its setup, as the driver's first pass also sets up.

Both start from the same state and integrate the same steps, so their final particle
states agree (``final_state_max_diff_m``, bitwise 0 when the driver's chunks of
``run n pre no post no`` reproduce the single run).  ``ratio`` (``ratio_cpu``) is the
median of the per-repeat ratios driver / LIGGGHTS of wall (CPU) time; the target is
:data:`RATIO_TARGET`.  The CPU-time ratio is the one to read on a shared machine, where
the wall clock also counts the time other processes hold the core.  The record interval
matters: each record of 1000 spheres is about 100 kB through h5py, and LIGGGHTS' own
caches refill after the Python work between passes.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from lbm.arguments import integer

#: Largest driver / LIGGGHTS-alone time per DEM step of a DEM-only scene.
RATIO_TARGET = 1.3
#: Speed of every sphere at the start [m/s].
SPEED_M_S = 0.2
#: DEM time step [s]: 0.05 of the spheres' Rayleigh time (43 us for d = 1 mm at E = 1e7 Pa).
DT_S = 2e-6
#: Sphere diameter [m] and the pitch of their arrangement, in diameters.
DIAMETER_M = 1e-3
PITCH_D = 1.2
#: DEM steps timed per run, by particle count (about 0.2 s of LIGGGHTS each on a quiet
#: core; 2000 steps of 1000 spheres left the final HDF5 flush a fifth of the window).
DEFAULT_STEPS = {1000: 4000, 10000: 400}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    parser.add_argument("--particles", default="1000,10000",
                        help="comma-separated particle counts (default 1000,10000)")
    parser.add_argument("--steps", type=int, default=None,
                        help="DEM steps per timed run (default: 4000 for 1000 spheres, "
                             "400 for 10000, 4e6 / n otherwise)")
    parser.add_argument("--intervals", default="10,100",
                        help="comma-separated particle record intervals in DEM steps "
                             "(default 10,100: the scene default and a sparser one)")
    parser.add_argument("--repeats", type=int, default=5,
                        help="timed pairs of runs per case; medians are reported (default 5)")


def scene_dict(n_particles: int, steps: int, seed: int = 1,
               particles_interval: int = 10) -> dict[str, Any]:
    """The DEM-only bench scene of ``n_particles`` spheres run for ``steps`` DEM steps,
    recording the particles (and walls) every ``particles_interval`` steps."""
    n = integer("n_particles", n_particles, ge=1)
    side = math.ceil(round(n ** (1.0 / 3.0), 9))
    pitch = PITCH_D * DIAMETER_M
    length = side * pitch
    rng = np.random.default_rng(seed)
    directions = rng.normal(size=(n, 3))
    velocities = SPEED_M_S * directions / np.linalg.norm(directions, axis=1)[:, None]
    particles = []
    for idx in range(n):
        i, j, k = idx % side, (idx // side) % side, idx // (side * side)
        particles.append({"position_m": [(i + 0.5) * pitch, (j + 0.5) * pitch,
                                         (k + 0.5) * pitch],
                          "diameter_m": DIAMETER_M, "density_kg_m3": 2650.0,
                          "charge_c": 0.0, "material": "quartz",
                          "velocity_m_s": velocities[idx].tolist()})
    return {
        "description": f"DEM-only bench: {n} spheres of d = {DIAMETER_M * 1e3:g} mm at "
                       f"{SPEED_M_S:g} m/s in a closed {length * 1e3:.4g} mm box",
        "domain": {"kind": "box", "size_m": [length] * 3, "wall_material": "quartz"},
        "fluid": {"enabled": False},
        "particles": particles,
        "materials": {"quartz": {"youngs_modulus_pa": 1e7, "poisson_ratio": 0.17,
                                 "restitution": 0.9, "friction": 0.5}},
        "dem": {"dt_s": DT_S},
        "run": {"seconds": steps * DT_S},
        "output": {"particles_interval": integer("particles_interval", particles_interval,
                                                 ge=1)},
    }


def _loop_timed_simulation() -> type:
    """:class:`coupling.driver.CoupledSimulation` that notes the wall and CPU clocks once
    its outputs are open (:attr:`opened`): the run from there on is its stepping loop
    and the writing of the records still buffered at the end."""
    from coupling.driver import CoupledSimulation

    class LoopTimed(CoupledSimulation):
        opened = (math.nan, math.nan)

        def _open_outputs(self) -> Any:
            h5 = super()._open_outputs()
            self.opened = (time.perf_counter(), time.process_time())
            return h5

    return LoopTimed


def _time_driver(scene: Any, work: Path) -> dict[str, Any]:
    """Wall and CPU seconds per DEM step of the driver's run (from its outputs opened to
    its return: the loop and the last records written), its parts per step (wall), the
    final positions."""
    with _loop_timed_simulation()(scene, work, progress=False) as sim:
        summary = sim.run()
        wall, cpu = time.perf_counter(), time.process_time()
        pos = sim.dem.positions_by_id()
        wall, cpu = wall - sim.opened[0], cpu - sim.opened[1]
    n = summary.steps
    return {"wall": wall / n, "cpu": cpu / n, "pos": pos,
            "parts": {k: v / n for k, v in summary.timings_s.items()}}


def _time_alone(scene: Any, work: Path) -> dict[str, Any]:
    """Wall and CPU seconds per DEM step of LIGGGHTS alone on the driver's deck, final
    positions."""
    from coupling.driver import CoupledSimulation

    with CoupledSimulation(scene, work, progress=False) as sim:
        sim.build()
        dem = sim.dem
        dem.declare_walls()  # drop the wrapper's wall-sampling compute: the deck alone
        n = scene.derived.n_steps
        t0, c0 = time.perf_counter(), time.process_time()
        dem.run(n, walls="off")
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        if dem.ntimestep != n:  # pragma: no cover - LIGGGHTS runs what it is told
            raise RuntimeError(f"LIGGGHTS ran {dem.ntimestep} steps, not {n}")
        return {"wall": wall / n, "cpu": cpu / n, "pos": dem.positions_by_id()}


def bench_count(n_particles: int, steps: int, repeats: int, work: Path,
                particles_interval: int = 10) -> dict[str, Any]:
    """Driver and LIGGGHTS alone for one particle count and record interval, ``repeats``
    alternating pairs."""
    from coupling.scene import scene_from_dict

    scene = scene_from_dict(scene_dict(n_particles, steps,
                                       particles_interval=particles_interval))
    tag = f"{n_particles}_{particles_interval}"
    runs: dict[str, list[dict[str, Any]]] = {"driver": [], "liggghts": []}
    for r in range(repeats):
        order = ("driver", "liggghts") if r % 2 == 0 else ("liggghts", "driver")
        for which in order:
            timer = _time_driver if which == "driver" else _time_alone
            runs[which].append(timer(scene, work / f"{tag}_{which}_{r}"))
    drv, lig = runs["driver"], runs["liggghts"]
    ratios = [d["wall"] / a["wall"] for d, a in zip(drv, lig, strict=True)]
    ratios_cpu = [d["cpu"] / a["cpu"] for d, a in zip(drv, lig, strict=True)]
    ratio = statistics.median(ratios)
    names = sorted({k for d in drv for k in d["parts"]})

    def us(runs_: list[dict[str, Any]], key: str) -> list[float]:
        return [1e6 * x[key] for x in runs_]

    return {
        "particles": n_particles, "steps": scene.derived.n_steps,
        "dem_dt_s": scene.derived.dem_dt_s, "repeats": repeats,
        "description": scene.description,
        "particles_interval": scene.output.particles_interval,
        "driver_us_per_step": statistics.median(us(drv, "wall")),
        "liggghts_us_per_step": statistics.median(us(lig, "wall")),
        "ratio": ratio, "ratio_repeats": ratios,
        "driver_cpu_us_per_step": statistics.median(us(drv, "cpu")),
        "liggghts_cpu_us_per_step": statistics.median(us(lig, "cpu")),
        "ratio_cpu": statistics.median(ratios_cpu), "ratio_cpu_repeats": ratios_cpu,
        "driver_us_per_step_repeats": us(drv, "wall"),
        "liggghts_us_per_step_repeats": us(lig, "wall"),
        "driver_parts_us_per_step": {k: 1e6 * statistics.median(d["parts"].get(k, 0.0)
                                                                for d in drv)
                                     for k in names},
        "final_state_max_diff_m": max(float(np.abs(d["pos"] - a["pos"]).max())
                                      for d, a in zip(drv, lig, strict=True)),
        "ratio_target": RATIO_TARGET, "ratio_met": ratio <= RATIO_TARGET,
    }


def _steps_for(n: int, steps: int | None) -> int:
    if steps is not None:
        return steps
    return DEFAULT_STEPS.get(n, max(20, round(4e6 / n)))


def run_bench(counts: list[int], intervals: list[int], steps: int | None,
              repeats: int) -> dict[str, Any]:
    """Run the benchmark; returns the JSON-ready result (``cases`` keyed
    ``"<particles>@<particles_interval>"``)."""
    from coupling.checks.bench_coupled import machine_info

    out: dict[str, Any] = {"benchmark": "dem", "machine": machine_info(),
                           "method": "medians over alternating repeats of the driver's run "
                                     "(outputs open to return) and one `run N` of the same "
                                     "deck; ratio = median of the per-repeat ratios",
                           "cases": {}}
    with tempfile.TemporaryDirectory(prefix="emlbdem_bench_dem_") as tmp:
        for n in counts:
            for interval in intervals:
                out["cases"][f"{n}@{interval}"] = bench_count(
                    n, _steps_for(n, steps), repeats, Path(tmp), particles_interval=interval)
    return out


def _counts(name: str, text: str) -> list[int]:
    try:
        values = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        values = []
    if not values or min(values) < 1:
        raise ValueError(f"{name} must be comma-separated integers >= 1, got {text!r}")
    return values


def _check_args(args: argparse.Namespace) -> tuple[list[int], list[int]]:
    integer("--repeats", args.repeats, ge=1)
    if args.steps is not None:
        integer("--steps", args.steps, ge=1)
    return _counts("--particles", args.particles), _counts("--intervals", args.intervals)


def _text(result: dict[str, Any]) -> str:
    lines = []
    for case in result["cases"].values():
        lines.append(f"{case['particles']} spheres, records every "
                     f"{case['particles_interval']} of {case['steps']} DEM steps: driver "
                     f"{case['driver_us_per_step']:.1f} us/step, LIGGGHTS alone "
                     f"{case['liggghts_us_per_step']:.1f} us/step, ratio "
                     f"{case['ratio']:.3f} (CPU time {case['ratio_cpu']:.3f}; target <= "
                     f"{case['ratio_target']:g}); final states differ by "
                     f"{case['final_state_max_diff_m']:.3g} m")
    return "\n".join(lines)


def main(args: argparse.Namespace) -> int:
    try:
        counts, intervals = _check_args(args)
    except (TypeError, ValueError) as exc:
        print(f"emlbdem bench dem: {exc}", file=sys.stderr)
        return 2
    result = run_bench(counts, intervals, args.steps, args.repeats)
    print(json.dumps(result, indent=2) if args.json else _text(result))
    return 0
