"""``mpirun -n N python -m coupling.checks.mpi coupled --json``: one coupled run over N
ranks against one process.

The scene (:data:`SCENE_TOML`): two charged spheres (radius 5 dx) in a closed 32 x 24 x
24 node water box, both straddling the 2-rank slab plane z = 12 dx, under an oblique
electric field with Coulomb attraction between them, six coupled steps of 400 DEM steps.
Every rank runs it with :class:`coupling.mpi_run.MpiCoupledSimulation`; then rank 0 runs
it alone with :class:`coupling.driver.CoupledSimulation` (LIGGGHTS over
``MPI.COMM_SELF``) while the others wait.  Rank 0 compares the populations (the slabs
gathered) after the first and the last step, and the particle positions and velocities
by id: ``first_step_populations_equal`` says whether the first step's are bitwise the
same (the lattice and IMB step itself), ``populations_equal`` the last step's (after the
hydrodynamic forces, summed by slab, fed back through the DEM); ``max_*_rel_diff`` are
the largest ``|a_N - a_1| / |a_1|``.  Also the halo bytes per step and both runs'
seconds per coupled step.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from coupling.driver import CoupledSimulation
from coupling.mpi_run import MpiCoupledSimulation

#: The scene of the check (see the module docstring); dt 1e-4 s -> tau 0.62 (Eq. 8).
SCENE_TOML = """\
description = "Two charged spheres across the 2-rank slab plane of a closed water box"

[domain]
kind = "box"
size_m = [1.6e-3, 1.2e-3, 1.2e-3]
wall_material = "quartz"

[fluid]
density_kg_m3 = 1000.0
viscosity_pa_s = 1.0e-3

[lattice]
dx_m = 5.0e-5
dt_s = 1.0e-4
precision = "float64"
imb_weighting = "noble_torczynski"
solid_operator = "nbb"
subcell_resolution = 4
mach_limit = 0.1

[[particles]]
position_m = [4.5e-4, 6.0e-4, 6.1e-4]
diameter_m = 5.0e-4
density_kg_m3 = 2650.0
charge_c = 1.0e-15
material = "quartz"

[[particles]]
position_m = [1.15e-3, 5.7e-4, 5.8e-4]
diameter_m = 5.0e-4
density_kg_m3 = 2650.0
charge_c = -1.0e-15
material = "quartz"

[materials.quartz]
youngs_modulus_pa = 1.0e9
poisson_ratio = 0.17
restitution = 0.9
friction = 0.5

[dem]
substeps = 400
em_interval = 400

[fields.electric]
amplitude_n_c = [1.0e9, 3.0e8, 2.0e8]
frequency_hz = 50.0
phase_rad = 1.0

[coulomb]
enabled = true
k_n_m2_c2 = 8.9875517923e9

[biot_savart]
enabled = false

[run]
seconds = 6.0e-4

[output]
particles_interval = 1
fields_interval = 3
vtk = false
checkpoint_interval = 0
"""


def _populations(sim: Any) -> np.ndarray | None:
    """The global populations of ``sim`` (gathered on rank 0 over MPI, collective)."""
    fluid = sim.fluid
    return fluid.gather(root=0) if hasattr(fluid, "gather") else fluid.populations()


class _FirstStep:
    """Keeps the populations after the first coupled step (:attr:`first_f`)."""

    first_f: np.ndarray | None = None

    def _coupled_step(self, h5: Any, vtk: Any) -> None:
        super()._coupled_step(h5, vtk)
        if self.step == 1:
            self.first_f = _populations(self)


class _RankSimulation(_FirstStep, MpiCoupledSimulation):
    """The run over the ranks."""


class _SelfSimulation(_FirstStep, CoupledSimulation):
    """The single-process run inside an MPI program: LIGGGHTS over ``COMM_SELF``."""

    def _open_dem(self) -> Any:
        from mpi4py import MPI

        from coupling.liggghts import Liggghts

        self.out_dir.mkdir(parents=True, exist_ok=True)
        return Liggghts(log_path=self.out_dir / "liggghts.log", comm=MPI.COMM_SELF)


def _wait(comm: Any) -> None:
    """Barrier that sleeps instead of spinning (the other ranks wait for rank 0)."""
    req = comm.Ibarrier()
    while not req.Test():
        time.sleep(0.01)


def coupled_check(comm: Any, out_dir: Path, scene_toml: str = SCENE_TOML) -> dict | None:
    """The coupled run over ``comm``'s ranks against one process (module docstring)."""
    from coupling.scene import scene_from_toml

    scene = scene_from_toml(scene_toml, source="coupling.checks.mpi_coupled")
    rank = comm.Get_rank()
    with _RankSimulation(scene, out_dir / "ranks", comm=comm, scene_toml=scene_toml,
                              progress=False) as sim:
        summary = sim.run()
        f_many = sim.fluid.gather(root=0)
        x_many = sim.dem.positions_by_id()
        v_many = sim.dem.velocities_by_id()
        first_many = sim.first_f
        halo = sim.fluid.halo_bytes_sent
        bounds = [list(b) for b in sim.fluid.bounds]
        exchange_s = sim.fluid.exchange_s
        steps = sim.step
    halos = comm.gather(halo, root=0)
    exchanges = comm.gather(exchange_s, root=0)
    if rank != 0:
        _wait(comm)
        return None
    with _SelfSimulation(scene, out_dir / "one", scene_toml=scene_toml,
                         progress=False) as one:
        ref = one.run()
        f_one = one.fluid.populations()
        x_one = one.dem.positions_by_id()
        v_one = one.dem.velocities_by_id()
        first_one = one.first_f
        x_start = one.particles.positions_m
    _wait(comm)
    d = np.linalg.norm(x_many - x_one, axis=1)
    return {"check": "coupled", "ranks": comm.Get_size(), "steps": steps,
            "status": summary.status, "status_one": ref.status, "slab_bounds": bounds,
            "first_step_populations_equal": bool(np.array_equal(first_many, first_one)),
            "populations_equal": bool(np.array_equal(f_many, f_one)),
            "max_population_rel_diff": float(np.max(np.abs(f_many - f_one) / np.abs(f_one))),
            "max_population_abs_diff": float(np.max(np.abs(f_many - f_one))),
            "planes_differing": np.flatnonzero((f_many != f_one).any(axis=(0, 2, 3))
                                               ).tolist(),
            "max_position_diff_m": float(d.max()),
            "max_position_rel_diff": float((d / np.linalg.norm(x_one, axis=1)).max()),
            "max_velocity_rel_diff": float(
                (np.linalg.norm(v_many - v_one, axis=1) / np.linalg.norm(v_one, axis=1)).max()),
            "max_travel_m": float(np.linalg.norm(x_one - x_start, axis=1).max()),
            "halo_bytes_sent_per_step": halos,
            "exchange_s_per_step": [e / max(steps, 1) for e in exchanges],
            "s_per_step_ranks": summary.wall_s / max(steps, 1),
            "s_per_step_one": ref.wall_s / max(ref.steps, 1)}
