"""``mpirun -n N python -m coupling.checks.mpi {lattice,liggghts} --json``: the MPI checks.

Each is an MPI program: every rank runs it, rank 0 prints one JSON object.

``lattice``
    A small flow (16 x 12 x 20 nodes, solid bottom and top layers, an obstacle across
    the slab planes, a body force, a random initial state) split into one z slab per
    rank (:class:`lbm.parallel.MpiLattice`), run, gathered to rank 0 and compared with
    the single-process :class:`lbm.solver.LBMSolver` run there: ``equal`` says whether
    the populations are bitwise the same.  Also the halo bytes each rank sends per step,
    the exchange time per step and the step times.
``liggghts``
    The project's box deck (``liggghts_inputs/box.in``, ``processors 1 1 *``) with a
    lattice of falling spheres, run over all ranks (:class:`coupling.liggghts.Liggghts` with the communicator)
    and, on rank 0, over ``MPI.COMM_SELF``: the largest position difference by atom id
    at each checkpoint, the sub-domain planes against :func:`coupling.parallel.z_planes`,
    and how many atoms changed rank.
``coupled``
    One coupled run (:class:`coupling.mpi_run.MpiCoupledSimulation`) against one
    process: :mod:`coupling.checks.mpi_coupled`.

Needs mpi4py (the ``mpi`` extra, ``docs/mpi-design.md``), imported through
:func:`coupling.parallel.import_mpi` so that it binds to LIGGGHTS' Open MPI; launch with
``/usr/bin/mpirun.openmpi`` (as root also ``OMPI_ALLOW_RUN_AS_ROOT=1
OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1``) and ``NUMBA_NUM_THREADS=1`` per rank on a small
machine.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from lbm.boundaries import plane_walls
from lbm.parallel import MpiLattice
from lbm.solver import LBMSolver

#: The lattice case: (nz, ny, nx), tau, body force (lattice units), steps.
LATTICE_SHAPE = (20, 12, 16)
LATTICE_TAU = 0.8
LATTICE_FORCE = (3e-5, 1e-5, 0.0)
LATTICE_STEPS = 50

#: The DEM case: box.in with a 20 mm tall box and spheres of 1 mm on a 1.5 mm lattice;
#: the spheres above the plane z = 10 mm (the 2-rank sub-domain plane) move down, those
#: below move up, both with a sideways drift, so that they collide across the plane;
#: gravity; checkpoints every DEM_CHUNK steps.
BOX_DECK = Path(__file__).resolve().parent.parent.parent / "liggghts_inputs" / "box.in"
DEM_VARIABLES = {"box_size_m": 0.01, "box_z_m": 0.02, "lattice_spacing_m": 0.0015,
                 "particle_diameter_m": 0.001, "gravity_m_s2": 9.81, "timestep_s": 1e-6}
DEM_STREAMS = ("region emlbdem_upper block INF INF INF INF 0.01 INF units box",
               "group emlbdem_upper region emlbdem_upper",
               "group emlbdem_lower subtract all emlbdem_upper",
               "velocity emlbdem_upper set 0.3 0.2 -1.0",
               "velocity emlbdem_lower set -0.2 0.1 1.0")
DEM_CHUNK = 500
DEM_CHUNKS = 8


def _lattice_case() -> dict:
    rng = np.random.default_rng(7)
    shape = LATTICE_SHAPE
    solid = plane_walls(shape, axis=2, lower=1, upper=2)
    solid[6:15, 4:8, 5:11] = 1
    fluid = solid == 0
    rho = np.where(fluid, 1.0 + 0.01 * rng.standard_normal(shape), 1.0)
    u = np.where(fluid[None], 0.02 * rng.standard_normal((3,) + shape), 0.0)
    return {"solid": solid, "rho": rho, "u": u}


def lattice_check(comm) -> dict | None:
    """The lattice over ``comm``'s ranks against one process (see the module docstring)."""
    case = _lattice_case()
    rank = comm.Get_rank()
    ref_s = None
    if rank == 0:  # the single-process reference first, the other ranks waiting
        ref = LBMSolver(LATTICE_SHAPE, LATTICE_TAU, periodic=True, solid=case["solid"],
                        body_force=LATTICE_FORCE)
        ref.initialize(case["rho"], case["u"])
        ref.step(1)  # compile / load the kernel outside the timing
        ref.initialize(case["rho"], case["u"])
        t0 = time.perf_counter()
        ref.step(LATTICE_STEPS)
        ref_s = time.perf_counter() - t0
        expected = ref.populations()
    comm.Barrier()
    lat = MpiLattice(comm, LATTICE_SHAPE, LATTICE_TAU, periodic=(True, True, True),
                     solid=case["solid"], body_force=LATTICE_FORCE)
    k0, k1 = lat.slab.k0, lat.slab.k1
    lat.initialize(case["rho"][k0:k1], case["u"][:, k0:k1])
    lat.step(1)  # compile / warm up, then start again from the same state
    lat.initialize(case["rho"][k0:k1], case["u"][:, k0:k1])
    comm.Barrier()
    exchange = np.empty(LATTICE_STEPS)
    t0 = time.perf_counter()
    for n in range(LATTICE_STEPS):
        before = lat.exchange_s
        lat.step(1)
        exchange[n] = lat.exchange_s - before
    step_s = time.perf_counter() - t0
    got = lat.gather(root=0)
    ma = lat.check_health()
    per_rank = comm.gather({"rank": rank, "bounds": [k0, k1],
                            "halo_bytes_sent_per_step": lat.halo_bytes_sent,
                            "exchange_us_median": float(np.median(exchange) * 1e6),
                            "exchange_us_mean": float(exchange.mean() * 1e6),
                            "steps_s": step_s}, root=0)
    if rank != 0:
        return None
    return {"check": "lattice", "ranks": comm.Get_size(), "shape_zyx": list(LATTICE_SHAPE),
            "steps": LATTICE_STEPS, "equal": bool(np.array_equal(got, expected)),
            "max_abs_diff": float(np.max(np.abs(got - expected))),
            "mach": ma, "single_process_steps_s": ref_s, "per_rank": per_rank}


def _dem_run(comm, log: str) -> dict:
    """Run the DEM case over ``comm``; positions by id at each checkpoint (on its rank 0)."""
    from mpi4py import MPI

    from coupling.liggghts import Liggghts
    from coupling.parallel import z_planes

    with Liggghts(comm=comm, log_path=log) as dem:
        dem.command("processors 1 1 *")
        dem.file(BOX_DECK, DEM_VARIABLES)
        for cmd in DEM_STREAMS:
            dem.command(cmd)
        planes = dem.z_planes
        box = dem.box
        expected = z_planes(box[2, 0], box[2, 1], comm.Get_size())
        z = dem.positions[:, 2]
        lo, hi = dem.sub_domain[2]
        inside = bool(np.all((z >= lo) & (z < hi)))
        start_ids = set(dem.sorted_ids.tolist())
        frames = [dem.gather_by_id("x", root=0)]
        ghosts = []
        t0 = time.perf_counter()
        for _ in range(DEM_CHUNKS):
            dem.run(DEM_CHUNK, walls="off")
            ghosts.append(dem.nghost)
            frames.append(dem.gather_by_id("x", root=0))
        run_s = time.perf_counter() - t0
        omega = dem.gather_by_id("omega", root=0)
        moved = len(start_ids - set(dem.sorted_ids.tolist()))
        all_inside = comm.allreduce(inside, op=MPI.LAND)
        moved = comm.allreduce(moved)
        ghosts_min = comm.allreduce(min(ghosts), op=MPI.MIN)
        natoms = dem.natoms
        grid = dem.proc_grid
    return {"frames": frames, "omega": omega, "planes": planes, "planes_expected": expected,
            "owned_inside": all_inside, "atoms_changed_rank": moved, "natoms": natoms,
            "grid": grid, "min_ghosts": ghosts_min, "run_s": run_s}


def liggghts_check(comm, log_dir: Path) -> dict | None:
    """The DEM case over ``comm``'s ranks against one rank (see the module docstring)."""
    from mpi4py import MPI

    rank = comm.Get_rank()
    many = _dem_run(comm, str(log_dir / "liggghts-world-{rank}.log"))
    one = _dem_run(MPI.COMM_SELF, str(log_dir / "liggghts-self.log")) if rank == 0 else None
    comm.Barrier()
    if rank != 0:
        return None
    diffs, rels = [], []
    for a, b in zip(many["frames"], one["frames"], strict=True):
        d = np.linalg.norm(a - b, axis=1)
        diffs.append(float(d.max()))
        rels.append(float((d / np.linalg.norm(b, axis=1)).max()))
    travel = float(np.max(np.linalg.norm(one["frames"][-1] - one["frames"][0], axis=1)))
    return {"check": "liggghts", "ranks": comm.Get_size(), "natoms": many["natoms"],
            "grid": list(many["grid"]), "steps": DEM_CHUNK * DEM_CHUNKS,
            "planes_m": many["planes"].tolist(),
            "planes_match_formula": bool(np.array_equal(many["planes"],
                                                        many["planes_expected"])),
            "owned_atoms_inside_sub_domain": many["owned_inside"],
            "atoms_changed_rank": many["atoms_changed_rank"],
            "min_ghost_atoms": many["min_ghosts"],
            "initial_positions_equal": bool(np.array_equal(many["frames"][0],
                                                           one["frames"][0])),
            "max_position_diff_m": diffs, "max_position_rel_diff": rels,
            "max_travel_m": travel, "grid_one": list(one["grid"]),
            "max_omega_rad_s": float(np.max(np.abs(one["omega"]))),
            "omega_equal": bool(np.array_equal(many["omega"], one["omega"])),
            "run_s_many": many["run_s"], "run_s_one": one["run_s"]}


def main(argv: list[str] | None = None) -> int:
    """Run one check over ``MPI.COMM_WORLD``; rank 0 prints its JSON object."""
    p = argparse.ArgumentParser(prog="python -m coupling.checks.mpi",
                                description="MPI checks of the lattice slabs and LIGGGHTS")
    p.add_argument("check", choices=("lattice", "liggghts", "coupled"))
    p.add_argument("--json", action="store_true", help="print JSON (the only format)")
    p.add_argument("--log-dir", type=Path, default=Path("."),
                   help="folder for the LIGGGHTS logs (liggghts check) and the run "
                        "folders (coupled check)")
    a = p.parse_args(argv)
    from coupling.parallel import import_mpi

    MPI = import_mpi()
    comm = MPI.COMM_WORLD
    if a.check == "lattice":
        out = lattice_check(comm)
    elif a.check == "coupled":
        from coupling.checks.mpi_coupled import coupled_check

        a.log_dir.mkdir(parents=True, exist_ok=True)
        out = coupled_check(comm, a.log_dir)
    else:
        a.log_dir.mkdir(parents=True, exist_ok=True)
        out = liggghts_check(comm, a.log_dir)
    if out is not None:
        json.dump(out, sys.stdout)
        sys.stdout.write("\n")
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
