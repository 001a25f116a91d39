"""``emlbdem bench scaling``: the coupled fracture step on 1 and N MPI ranks, and a model.

Each rank count runs the bundled ``fracture_35`` scene (its packing cached once in the
work folder) for ``--steps`` coupled steps after a two-step warm-up run, in a child
process: one plain process (:class:`coupling.driver.CoupledSimulation`, no MPI) for 1,
``mpirun.openmpi -n N`` (:class:`coupling.mpi_run.MpiCoupledSimulation`) for more.  It
reports seconds per coupled step, the per-part seconds per step of rank 0, and the halo
bytes each rank sends per step.

The model (:func:`model`) predicts the time per coupled step at N ranks from the 1-rank
parts, for the measured scene and for a slot with ``--model-particles`` particles (the
lattice widened in x and y in proportion, the aperture and so ``nz`` unchanged):

- lattice and IMB (``lbm``, ``imb_map``, ``imb_force``): per slab ``nz / N + 2`` planes
  of the 1-rank time over ``nz`` planes (the two ghost planes are computed too);
- DEM: 1/N of the 1-rank time (LIGGGHTS' own decomposition; its messages left out);
- EM: not divided (every rank computes every pair sum over the all-gathered
  particles); with the scene's Coulomb cut-off the pairs per particle stay constant at
  a fixed packing density, so the large slot scales it with n;
- the rest (health, output, orchestration): not divided, scaled with n;
- messages at ``beta`` = 25 Gb/s and ``alpha`` = 2 us each: the halo,
  ``2 (alpha + 5 nx ny 8 B / beta)``; the all-gathers of positions, velocities and
  angular velocities (``GATHERS_PER_STEP`` calls of 3 x 3 x 8 n bytes, ring:
  ``log2 N alpha + (N - 1)/N bytes / beta``); the force and torque sums chained rank to
  rank and broadcast (:meth:`lbm.parallel_imb.SlabIMB.reduced_forces`),
  ``(N - 1 + log2 N) (alpha + 48 n / beta)``.

``nz / N`` must be at least one plane (z slabs): above ``nz`` ranks the model says
``infeasible``: in a slot the aperture is the short axis, so z slabs cap the rank count
at the ~46 planes across it.  The chained force sums grow with N: that is the price of
the reduction that keeps the run bitwise equal to one process (``docs/mpi-design.md``).
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from coupling.checks import child_json

MPIRUN = Path("/usr/bin/mpirun.openmpi")
#: Network model: bandwidth 25 Gb/s, latency per message.
BETA_B_S = 25e9 / 8
ALPHA_S = 2e-6
#: Calls of the all-gathered particle state per coupled step (IMB update, EM, and the
#: health check / output every step at most).
GATHERS_PER_STEP = 3
MODEL_RANKS = (1, 2, 8, 64, 512)
LATTICE_PARTS = ("lbm", "imb_map", "imb_force")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``emlbdem bench scaling``."""
    parser.add_argument("--steps", type=int, default=10, help="timed coupled steps")
    parser.add_argument("--ranks", type=int, nargs="+", default=[1, 2],
                        help="rank counts to run (default: 1 2)")
    parser.add_argument("--model-particles", type=float, default=1e5,
                        help="particles of the modelled large slot (default 1e5)")
    parser.add_argument("--work", type=Path, default=None,
                        help="work folder (default: a temporary one)")
    parser.add_argument("--json", action="store_true", help="print JSON")
    parser.add_argument("--worker", type=Path, default=None, help=argparse.SUPPRESS)


def _scene_dict(work: Path, steps: int) -> dict[str, Any]:
    from coupling.checks.bench_coupled import fracture_35_scene_dict, variants, with_packed_state

    base = with_packed_state(fracture_35_scene_dict(), work / "packing")
    return variants(base, steps)["full"]


def _worker(spec_path: Path) -> int:
    """Run the warm-up and the timed run of ``spec_path`` (JSON) and print one JSON line
    on rank 0."""
    spec = json.loads(spec_path.read_text())
    from coupling.mpi_run import launched_ranks, simulation_class
    from coupling.scene import scene_from_dict

    cls = simulation_class()
    out: dict[str, Any] = {}
    for label in ("warm", "timed"):
        d = copy.deepcopy(spec["scene"])
        if label == "warm":
            dt = scene_from_dict(d).derived.step_dt_s
            d["run"] = {"seconds": 2 * dt}
        scene = scene_from_dict(d)
        work = Path(spec["work"]) / f"{label}-{launched_ranks()}"
        with cls(scene, work, progress=False, health_interval=50) as sim:
            summary = sim.run()
            steps = max(sim.step, 1)
            fluid = sim.fluid
            halo = int(getattr(fluid, "halo_bytes_sent", 0))
            nz, ny, nx = fluid.shape
            n = sim.particles.n
        out = {"ranks": launched_ranks(), "status": summary.status, "steps": sim.step,
               "s_per_step": summary.wall_s / steps,
               "parts_s_per_step": {k: v / steps for k, v in summary.timings_s.items()},
               "halo_bytes_sent_per_step": halo, "nodes_zyx": [nz, ny, nx],
               "particles": n}
    from coupling.mpi_run import is_root

    if is_root():
        print(json.dumps(out))
    return 0


def _run_ranks(ranks: int, spec_path: Path) -> dict[str, Any]:
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH")
                                else "")
    argv = [sys.executable, "-m", "coupling.checks.bench_scaling", "--worker",
            str(spec_path)]
    if ranks > 1:
        if os.geteuid() == 0:
            env.update(OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
        argv = [str(MPIRUN), "-n", str(ranks), "--oversubscribe"] + argv
    t0 = time.perf_counter()
    proc = subprocess.run(argv, env=env, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)} failed ({proc.returncode}):\n"
                           f"{proc.stderr[-3000:]}")
    res = child_json(proc.stdout, ' '.join(argv))
    res["process_s"] = time.perf_counter() - t0
    return res


def model(one: dict[str, Any], ranks: int, particles: float | None = None) -> dict[str, Any]:
    """Predicted seconds per coupled step at ``ranks`` ranks from the 1-rank record
    ``one`` (see the module docstring); ``particles`` rescales the slot."""
    nz, ny, nx = one["nodes_zyx"]
    n = float(one["particles"])
    parts = dict(one["parts_s_per_step"])
    scale = 1.0 if particles is None else particles / n
    if particles is not None:
        n = particles
        ny, nx = ny * math.sqrt(scale), nx * math.sqrt(scale)
    if ranks > nz:
        return {"ranks": ranks, "infeasible": f"{ranks} z slabs need >= {ranks} planes; "
                                              f"nz = {nz}"}
    lattice = sum(parts.get(k, 0.0) for k in LATTICE_PARTS) * scale
    lattice *= (nz / ranks + (2 if ranks > 1 else 0)) / nz
    dem = parts.get("dem", 0.0) * scale / ranks
    em = parts.get("em", 0.0) * scale
    rest = sum(v for k, v in parts.items() if k not in LATTICE_PARTS + ("dem", "em"))
    rest *= scale
    halo = gather = reduce = 0.0
    if ranks > 1:
        halo = 2 * (ALPHA_S + 5 * nx * ny * 8 / BETA_B_S)
        ring = math.log2(ranks) * ALPHA_S
        gather = GATHERS_PER_STEP * 3 * (ring + (ranks - 1) / ranks * 72 * n / BETA_B_S)
        reduce = (ranks - 1 + math.log2(ranks)) * (ALPHA_S + 48 * n / BETA_B_S)
    total = lattice + dem + em + rest + halo + gather + reduce
    return {"ranks": ranks, "particles": n, "nodes_zyx": [nz, round(ny), round(nx)],
            "lattice_s": lattice, "dem_s": dem, "em_s": em, "rest_s": rest,
            "halo_s": halo, "gather_s": gather, "force_reduce_s": reduce,
            "total_s": total}


def main(args: argparse.Namespace) -> int:
    """Run the rank counts, then print the measurements and the model."""
    if args.worker is not None:
        return _worker(args.worker)
    if args.steps < 1:
        raise ValueError(f"--steps must be >= 1; got {args.steps}")
    if any(r < 1 for r in args.ranks) or 1 not in args.ranks:
        raise ValueError(f"--ranks must be >= 1 and include 1; got {args.ranks}")
    if any(r > 1 for r in args.ranks) and not MPIRUN.is_file():
        raise ValueError(f"--ranks above 1 need Open MPI's launcher {MPIRUN}")
    tmp = None
    if args.work is None:
        tmp = tempfile.TemporaryDirectory(prefix="emlbdem-scaling-")
        work = Path(tmp.name)
    else:
        work = args.work
        work.mkdir(parents=True, exist_ok=True)
    spec = {"scene": _scene_dict(work, args.steps), "work": str(work)}
    spec_path = work / "scaling_spec.json"
    spec_path.write_text(json.dumps(spec))
    runs = [_run_ranks(r, spec_path) for r in sorted(set(args.ranks))]
    one = next(r for r in runs if r["ranks"] == 1)
    result = {"bench": "scaling", "scene": "fracture_35", "steps": args.steps,
              "runs": runs,
              "speedup": {str(r["ranks"]): one["s_per_step"] / r["s_per_step"]
                          for r in runs},
              "model": {"beta_b_s": BETA_B_S, "alpha_s": ALPHA_S,
                        "scene": [model(one, r) for r in MODEL_RANKS],
                        "large": [model(one, r, args.model_particles)
                                  for r in MODEL_RANKS]}}
    if tmp is not None:
        tmp.cleanup()
    if args.json:
        print(json.dumps(result))
    else:
        for r in runs:
            print(f"{r['ranks']} rank(s): {r['s_per_step'] * 1e3:.2f} ms per coupled step, "
                  f"halo {r['halo_bytes_sent_per_step']} B per step")
        for m in result["model"]["scene"] + result["model"]["large"]:
            text = m.get("infeasible") or f"{m['total_s'] * 1e3:.3f} ms per step"
            print(f"model {m['ranks']} ranks: {text}")
    return 0


if __name__ == "__main__":
    p = argparse.ArgumentParser(prog="python -m coupling.checks.bench_scaling")
    add_arguments(p)
    raise SystemExit(main(p.parse_args()))
