"""One coupled run over MPI ranks: ``mpirun -n N python -m coupling.cli run SCENE --out DIR``.

:func:`launched_ranks` reads Open MPI's (or PMI's) environment, so a run started without
``mpirun`` (or with one rank) stays :class:`coupling.driver.CoupledSimulation` in one
process and never imports MPI.  Under ``mpirun`` with several ranks the CLI uses
:class:`MpiCoupledSimulation`; every rank runs the same scene and the same calls:

- **DEM**: one LIGGGHTS instance over ``COMM_WORLD``
  (:class:`coupling.liggghts.Liggghts` with ``comm``), ``processors 1 1 *`` sent before
  the deck creates its box, so LIGGGHTS splits the box in z sub-domains.
  :class:`RankDem` all-gathers positions, velocities and angular velocities by id, so
  every rank sees every particle in id order, and hands each rank's owned rows of the
  external force and torque to LIGGGHTS.
- **Lattice**: :class:`lbm.parallel.MpiLattice` in z slabs cut at LIGGGHTS' sub-domain
  planes (:attr:`coupling.liggghts.Liggghts.z_planes` in lattice units, the outer two
  moved to the lattice's faces), with the halo exchange after every step.
- **IMB**: :class:`lbm.parallel_imb.SlabIMB`: every rank maps every particle onto its own
  planes; the partial Eqs. 20-21 of a footprint that straddles a slab plane (and the
  fluid momentum inside it, ``lattice.inner_fluid = "measured"``) are chained through
  the ranks in slab order and broadcast, so every rank holds the same totals as one
  process (the simplest correct reduction; ``docs/mpi-design.md``).
- **EM**: the pair sums (Eqs. 23-24) run on every rank over the all-gathered particles,
  in id order as in one process, so the EM forces are those of one process bit for bit.
- **Outputs**: rank 0 writes ``results.h5``, VTK and ``summary.json``; the fluid fields
  are gathered to it plane slab by slab (collective), the particles are already there.
  The other ranks get :class:`_RankOutputs`, which writes nothing.
- **Pre-flight and stopping**: the scene and its checks are the same on every rank;
  :func:`agree` makes the CLI's file-system checks end every rank with the first
  rank's problem.  The health check reduces the fluid figures over the ranks and tests
  the gathered particles, so every rank stops on the same step.

Not supported over MPI (refused before any work): ``--resume``; checkpoints are switched
off (``output.checkpoint_interval = 0``, ``checkpoint_every_s = 0``) because the
wall-clock schedule would differ between ranks.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

import numpy as np

from coupling.driver import _WEIGHTING_NAMES, CoupledSimulation, scene_particles
from coupling.run_summary import RunSummary, SimulationError, summarize

#: Environment variables that name the rank count and the rank (Open MPI, then PMI).
_SIZE_VARIABLES = ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE")
_RANK_VARIABLES = ("OMPI_COMM_WORLD_RANK", "PMI_RANK")


def _env_int(names: tuple[str, ...], default: int) -> int:
    for name in names:
        value = os.environ.get(name)
        if value is not None and value.strip().isdigit():
            return int(value)
    return default


def launched_ranks() -> int:
    """Number of ranks ``mpirun`` started (1 without ``mpirun``); imports nothing."""
    return _env_int(_SIZE_VARIABLES, 1)


def launched_rank() -> int:
    """This process's rank under ``mpirun`` (0 without it); imports nothing."""
    return _env_int(_RANK_VARIABLES, 0)


def is_root() -> bool:
    """Whether this process prints and writes the run's results (rank 0 or alone)."""
    return launched_rank() == 0


def _world() -> Any:
    from coupling.parallel import import_mpi

    return import_mpi().COMM_WORLD


def agree(problem: str | None) -> str | None:
    """The first rank's problem if any rank has one, else None (collective under
    ``mpirun`` with several ranks; ``problem`` itself otherwise)."""
    if launched_ranks() <= 1:
        return problem
    problems = _world().allgather(problem)
    return next((p for p in problems if p is not None), None)


def simulation_class() -> type[CoupledSimulation]:
    """:class:`MpiCoupledSimulation` under ``mpirun`` with several ranks, else
    :class:`coupling.driver.CoupledSimulation`."""
    return MpiCoupledSimulation if launched_ranks() > 1 else CoupledSimulation


class RankDem:
    """A :class:`coupling.liggghts.Liggghts` over a communicator, seen by the driver as
    one holding every atom: the ``*_by_id`` state of **every** atom (all-gathered,
    collective) and :meth:`set_external` of every atom (each rank passes on its own
    rows).  Everything else goes to the instance."""

    def __init__(self, dem: Any) -> None:
        self._dem = dem

    def __getattr__(self, name: str) -> Any:
        return getattr(self._dem, name)

    def positions_by_id(self) -> np.ndarray:
        """Centres of every atom (natoms, 3), m, id order (collective)."""
        return self._dem.gather_by_id("x")

    def velocities_by_id(self) -> np.ndarray:
        """Velocities of every atom (natoms, 3), m/s, id order (collective)."""
        return self._dem.gather_by_id("v")

    def omega_by_id(self) -> np.ndarray:
        """Angular velocities of every atom (natoms, 3), rad/s, id order (collective)."""
        return self._dem.gather_by_id("omega")

    def set_external(self, force_n: np.ndarray, torque_nm: np.ndarray) -> None:
        """Hold the external force and torque of every atom (natoms, 3) in id order (ids
        ``1 .. natoms``); this rank passes on the rows of the atoms it owns."""
        rows = self._dem.sorted_ids - 1
        self._dem.set_external(np.asarray(force_n)[rows], np.asarray(torque_nm)[rows])


class _RankOutputs:
    """The results writer of a rank other than 0: every call does nothing."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._closed = True

    def __getattr__(self, name: str) -> Any:
        return lambda *args, **kwargs: None


class MpiCoupledSimulation(CoupledSimulation):
    """:class:`coupling.driver.CoupledSimulation` over the ranks of ``comm`` (default
    ``COMM_WORLD``); see the module docstring.  Same parameters, plus ``comm``."""

    def __init__(self, scene: Any, out_dir: str | Path, *, comm: Any = None,
                 **kwargs: Any) -> None:
        self.comm = _world() if comm is None else comm
        self.rank = int(self.comm.Get_rank())
        self.ranks = int(self.comm.Get_size())
        out = scene.output
        off = {"checkpoint_interval": 0, "checkpoint_every_s": 0.0}
        if self.rank != 0:
            off["vtk"] = False
        scene = dataclasses.replace(scene, output=dataclasses.replace(out, **off))
        if self.rank != 0:
            kwargs["progress"] = False
        # a packing runs once, on rank 0, and is cached in the run folder for the others
        problem = None
        if self.rank == 0 and scene.packing is not None and not scene.particles:
            base = kwargs.get("base_dir")
            try:
                scene_particles(scene, Path(base) if base is not None else None,
                                Path(out_dir))
            except (OSError, RuntimeError, ValueError) as exc:  # e.g. LIGGGHTS' packing
                problem = f"{type(exc).__name__}: {exc}"
        problem = self.comm.bcast(problem, root=0)
        if problem is not None:
            raise ValueError(f"packing on rank 0 failed: {problem}")
        super().__init__(scene, out_dir, **kwargs)

    # ------------------------------------------------------------------ build
    def _open_dem(self) -> Any:
        from coupling.liggghts import Liggghts

        self.out_dir.mkdir(parents=True, exist_ok=True)
        dem = Liggghts(log_path=self.out_dir / "liggghts.log", comm=self.comm)
        dem.command("processors 1 1 *")
        return RankDem(dem)

    def _slab_planes(self, nz: int) -> np.ndarray | None:
        """LIGGGHTS' sub-domain planes in lattice units, the outer two at the lattice's
        faces; None (an even split) without particles."""
        if self.dem is None:
            return None
        from coupling.parallel import lattice_planes

        planes = lattice_planes(self.dem.z_planes, float(self._origin_m[2]),
                                self.scene.lattice.dx_m)
        planes[0] = min(planes[0], 0.0)
        planes[-1] = max(planes[-1], float(nz))
        return planes

    def _make_fluid(self, shape: tuple[int, int, int], g: np.ndarray,
                    solid: np.ndarray | None) -> Any:
        """This rank's slab of the lattice (:class:`lbm.parallel.MpiLattice`)."""
        from lbm.parallel import MpiLattice

        s = self.scene
        lat = s.lattice
        return MpiLattice(self.comm, shape, s.derived.tau, planes=self._slab_planes(shape[0]),
                          periodic=tuple(bool(p) for p in s.domain.periodic),
                          solid=solid, body_force=tuple(g),
                          dtype=np.dtype(lat.precision), mach_limit=lat.mach_limit)

    def _build_imb(self) -> None:
        from lbm.parallel_imb import SlabIMB

        lat = self.scene.lattice
        dx = lat.dx_m
        self.imb = SlabIMB(self.fluid, weighting=_WEIGHTING_NAMES[lat.imb_weighting],
                           operator=lat.solid_operator, solid_fraction="subcell",
                           subcells=lat.subcell_resolution,
                           remap_tolerance=lat.remap_tolerance)
        pos, vel, om = self._dem_state()
        self.imb.set_particles((pos - self._origin_m) / dx,
                               0.5 * self.particles.diameters_m / dx,
                               vel * self.units.dt_s / dx, om * self.units.dt_s,
                               ids=np.arange(1, self.particles.n + 1))
        if lat.inner_fluid == "measured":  # SlabIMB.interior_momentum sums over the slabs
            from coupling.forces import InnerFluid

            self._inner = InnerFluid(self.imb, self.fluid.f)

    # ------------------------------------------------------------------ outputs
    def _open_outputs(self) -> Any:
        if self.rank == 0:
            return super()._open_outputs()
        return _RankOutputs(self.out_dir / "results.h5")

    def _summary(self, status: str, wall: float, h5: Any) -> RunSummary:
        if self.rank == 0:
            summary = summarize(self, status, wall, h5)
            summary.outputs["ranks"] = str(self.ranks)
            return summary
        return RunSummary(status=status, steps=self.step,
                          simulated_s=self.step * self.step_dt_s, wall_s=wall,
                          active_parts=list(self.active_parts),
                          timings_s={k: v for k, v in self.timings.items() if v > 0.0})

    def _stop(self, reason: str, h5: Any) -> SimulationError:
        """Every rank stops on the same step; rank 0 writes the last good state with the
        populations gathered from the slabs (collective)."""
        from coupling.checkpointing import stop_error

        good = dict(self._last_good or {})
        if "f" in good:
            own = self.fluid.slab.own
            good["f"] = self.fluid.gather_planes(np.asarray(good["f"])[:, own], 0)
        if self.rank != 0:
            return SimulationError(f"run stopped at coupled step {self.step}: {reason}",
                                   self.step, None)
        self._last_good = good
        return stop_error(self, reason, h5)

    def restore(self, checkpoint: str | Path) -> int:
        """Refused: a run over MPI ranks neither writes nor resumes checkpoints."""
        raise ValueError("--resume: a run over MPI ranks cannot resume a checkpoint "
                         "(checkpoints are written by one process only)")
