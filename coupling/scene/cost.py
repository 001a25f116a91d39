"""What a scene will cost before it runs: work, memory, disk and an estimate of wall time.

:func:`estimate_cost` counts the work of a validated :class:`~coupling.scene.Scene`
(lattice node updates, particle DEM steps, Coulomb pair evaluations, a packing run),
the memory of its large arrays and its output on disk, and turns the work into a wall-time
range with the measured rates below.  ``emlbdem run --dry-run`` prints it
(:meth:`SceneCost.format`), and the driver refuses a scene whose memory does not fit in
what the machine has available (:func:`memory_problem`) before it allocates anything.

The byte counts are those of the arrays the driver builds (``tests/test_scene_cost.py``
holds the estimate to the arrays of built scenes): float populations ``f[q, z, y, x]`` in
two buffers plus the driver's third (the last good state, :mod:`coupling.driver`), the
solid masks, the IMB per-node arrays and footprint tables (:class:`lbm.imb.IMBCoupling`),
LIGGGHTS' per-atom memory, and the largest temporary arrays of a health check or a
field snapshot.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from coupling.em import CELL_LIST_THRESHOLD
from coupling.fracture import PACK_GROW_STEPS, PACK_RELAX_STEPS, PACK_STAGES, packing_count
from coupling.scene.liggghts_limits import dem_box_m, neighbour_bins, skin_bounds_m

if TYPE_CHECKING:
    from coupling.scene.validation import Scene

__all__ = [
    "DEM_S_PER_PARTICLE_STEP",
    "DEM_S_PER_STEP",
    "EM_S_PER_PAIR",
    "LBM_S_PER_NODE_UPDATE",
    "MEMORY_FRACTION",
    "SceneCost",
    "available_memory_bytes",
    "estimate_cost",
    "memory_problem",
    "scene_particle_count",
]

#: Wall time of one lattice node update of a coupled step [s], fast and slow end.  Fast:
#: the IMB step at 1.5x the plain two-array step (``emlbdem bench imb``: 1.46-1.53) of
#: ``emlbdem bench lbm`` (68 MLUPS float64 at 128^3, two threads; docs/performance.md,
#: 2026-12-14), 45e6 updates/s.  Slow: the bundled default scene on one numba thread of
#: the loaded 2-core machine, 1.1e8 updates in 21.7 s of ``lbm`` (2026-12-20), 5.1e6/s.
LBM_S_PER_NODE_UPDATE = (1.0 / 45e6, 1.0 / 5.1e6)
#: Wall time of one particle's DEM step [s]: 40 ns (1000 spheres, 40-65 us per step,
#: measured with the in-process library) to 1.2 us (1e5 spheres in the box deck with
#: ``neighbor`` skin d/4 on the loaded 2-core machine, 2026-12-20).
DEM_S_PER_PARTICLE_STEP = (4.0e-8, 1.2e-6)
#: Wall time of one DEM step apart from its particles [s]: ``run N pre no post no``
#: calls and the wall-force sampling; 2 us to 8.3 us (the default scene's one sphere,
#: 3.3 s for 4e5 DEM steps on the loaded machine, 2026-12-20).
DEM_S_PER_STEP = (2.0e-6, 8.3e-6)
#: Wall time of one Coulomb / Biot-Savart pair evaluation [s]: 301^2 pairs in 0.20-0.28 ms
#: (``fracture_35``, direct sum, docs/performance.md).
EM_S_PER_PAIR = (2.2e-9, 3.1e-9)
#: A pair evaluation of the cell-list kernel (:func:`coupling.em.pair_fields_cells`, used
#: from :data:`coupling.em.CELL_LIST_THRESHOLD` particles with a finite cutoff) costs about
#: 12 of the direct kernel's: at that threshold (8000 particles, solid fraction 0.1,
#: cutoff 10 radii) both took the same time, 8000^2 direct evaluations against 8000 x 644
#: (the spheres in the 27 cells of cutoff width around each).
EM_CELL_PAIR_COST = 12.0

#: Bytes per lattice node of the dense IMB arrays (cov_index int32, node_b, node_us
#: float64 x 4, node_owner int32), and per footprint entry of its tables (entry, covered
#: node and segment arrays): 195-197 B measured on scenes of 64 and 512 spheres.
IMB_BYTES_PER_NODE = 40
IMB_BYTES_PER_ENTRY = 200
#: LIGGGHTS memory per atom after its first run (atom arrays, neighbour lists, contact
#: history): 2.3 kB measured for 1e5 spheres (``VmRSS``, 2026-12-20).
DEM_BYTES_PER_ATOM = 2500
#: Bytes per particle of one HDF5 particle record (id int64 and four float64 vectors)
#: and per node of one fluid snapshot (rho and u as float32).
RECORD_BYTES_PER_PARTICLE = 8 + 4 * 3 * 8
SNAPSHOT_BYTES_PER_NODE = 4 * 4
#: A scene is refused when its estimated memory exceeds this fraction of the available
#: memory: the estimate counts the large arrays only (interpreter, numba and LIGGGHTS
#: code take a few hundred MB more).
MEMORY_FRACTION = 0.9
#: DEM steps of a packing run (the defaults of :func:`coupling.fracture.pack_fracture`).
PACKING_DEM_STEPS = PACK_STAGES * PACK_GROW_STEPS + PACK_RELAX_STEPS
#: Bytes per bin of LIGGGHTS' neighbour binning (``binhead``, a C ``int``).
DEM_BYTES_PER_BIN = 4


@dataclass(frozen=True)
class SceneCost:
    """The estimated cost of one run of a scene (see :func:`estimate_cost`)."""

    nodes: int
    """Lattice nodes (0 without a fluid)."""
    steps: int
    """Coupled steps."""
    particles: int | None
    """Particles (from the packing's target for a ``[packing]``; None when unknown)."""
    dem_steps: int
    """DEM steps (steps x substeps)."""
    em_pair_evaluations: int
    """Coulomb / Biot-Savart pair evaluations over the run (0 without them)."""
    packing_dem_steps: int
    """DEM steps of the packing run that comes first (0: none)."""
    memory_bytes: dict[str, int] = field(default_factory=dict)
    """Bytes of the large arrays by part (populations, masks, IMB, DEM, temporaries)."""
    disk_bytes: int = 0
    """Bytes of the HDF5 output (particle records and field snapshots)."""
    wall_s: tuple[float, float] = (0.0, 0.0)
    """Estimated wall time [s] from the fast and the slow measured rates."""

    @property
    def node_updates(self) -> int:
        """Lattice node updates, nodes x steps."""
        return self.nodes * self.steps

    @property
    def particle_steps(self) -> int:
        """Particle DEM steps, particles x DEM steps (the packing run not included)."""
        return (self.particles or 0) * self.dem_steps

    @property
    def total_memory_bytes(self) -> int:
        """Sum of :attr:`memory_bytes`."""
        return sum(self.memory_bytes.values())

    def to_dict(self) -> dict[str, Any]:
        """Plain values (JSON-ready)."""
        return {"nodes": self.nodes, "steps": self.steps, "node_updates": self.node_updates,
                "particles": self.particles, "dem_steps": self.dem_steps,
                "particle_steps": self.particle_steps,
                "em_pair_evaluations": self.em_pair_evaluations,
                "packing_dem_steps": self.packing_dem_steps,
                "memory_bytes": dict(self.memory_bytes),
                "total_memory_bytes": self.total_memory_bytes, "disk_bytes": self.disk_bytes,
                "wall_s": list(self.wall_s)}

    def format(self) -> str:
        """Several lines for a terminal."""
        n = "unknown" if self.particles is None else f"{self.particles:,}"
        lines = [(f"lattice: {self.nodes:,} nodes x {self.steps:,} steps = "
                 f"{self.node_updates:.3g} node updates"),
                 (f"particles: {n} x {self.dem_steps:,} DEM steps = "
                 f"{self.particle_steps:.3g} particle steps")]
        if self.em_pair_evaluations:
            lines.append(f"EM pairs: {self.em_pair_evaluations:.3g} pair evaluations")
        if self.packing_dem_steps:
            lines.append(f"packing run first: {n} particles x {self.packing_dem_steps:,} "
                         "DEM steps")
        parts = ", ".join(f"{k} {_size(v)}" for k, v in self.memory_bytes.items() if v)
        lines.append(f"memory: {_size(self.total_memory_bytes)} ({parts or 'none'})")
        lines.append(f"output on disk: {_size(self.disk_bytes)}")
        lo, hi = self.wall_s
        lines.append(f"wall time estimate: {_duration(lo)} to {_duration(hi)} (measured "
                     "rates of a fast and a loaded machine)")
        return "\n".join(lines)


def _size(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB"):
        if abs(n) < 1000.0 or unit == "TB":
            return f"{n:.3g} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1000.0
    return f"{n:.3g} TB"  # pragma: no cover - the loop returns


def _duration(s: float) -> str:
    if s < 120.0:
        return f"{s:.2g} s"
    if s < 7200.0:
        return f"{s / 60.0:.3g} min"
    if s < 2 * 86400.0:
        return f"{s / 3600.0:.3g} h"
    return f"{s / 86400.0:.3g} days"


def scene_particle_count(scene: Scene, base_dir: str | os.PathLike[str] | None = None
                         ) -> int | None:
    """Particles a scene will have: its ``[[particles]]``, the count its ``[packing]``
    packs (:func:`coupling.fracture.packing_count`), or the ids of the state file a
    ``packing.state_path`` names (relative to ``base_dir``); None when that file is not
    there."""
    diameters = _diameters_m(scene, base_dir)
    return None if diameters is None else len(diameters)


def _diameters_m(scene: Scene, base_dir: str | os.PathLike[str] | None) -> np.ndarray | None:
    """Diameters [m] of the particles a scene will have (see :func:`scene_particle_count`),
    shape (n,); None when a ``packing.state_path`` file is not there."""
    if scene.particles:
        return np.array([pt.diameter_m for pt in scene.particles])
    pk = scene.packing
    if pk is None:
        return np.zeros(0)
    if pk.state_path is None:
        assert pk.solid_fraction is not None and pk.diameter_m is not None
        return np.full(packing_count(scene.domain.geometry, pk.solid_fraction,
                                     pk.diameter_m), pk.diameter_m)
    path = Path(pk.state_path)
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    if not path.is_file():
        return None
    with np.load(path) as data:
        return 2.0 * np.asarray(data["radii_m"], dtype=float)


def _charged(scene: Scene, count: int) -> int:
    """Particles carrying a charge (explicit ones, or all ``count`` of a charged packing)."""
    if scene.particles:
        return sum(pt.charge_c != 0.0 for pt in scene.particles)
    return count if scene.packing is not None and scene.packing.charge_c != 0.0 else 0


def _cell_list_pairs(scene: Scene, count: int, cutoff_m: float) -> int:
    """Pair evaluations of one cell-list sum (:meth:`coupling.em.ElectromagneticForces`):
    each of ``count`` particles, spread evenly over the domain, against those of the up to
    3 cells along each axis around its own, ``max(1, floor(L / cutoff))`` cells per axis."""
    share = 1.0
    for length in scene.domain.extent_m:
        cells = max(1, int(float(length) / cutoff_m))
        share *= min(cells, 3) / cells
    return int(count * math.ceil(count * share))


def estimate_cost(scene: Scene, n_particles: int | None = None, *,
                  base_dir: str | os.PathLike[str] | None = None) -> SceneCost:
    """The estimated cost of a run of ``scene`` (from step 0).

    Parameters
    ----------
    scene : a validated :class:`~coupling.scene.Scene`.
    n_particles : the particle count if known (the driver's loaded particles); default
        :func:`scene_particle_count`.
    base_dir : folder that a relative ``packing.state_path`` is taken from.
    """
    d = scene.derived
    diameters = _diameters_m(scene, base_dir)
    n = (None if diameters is None else len(diameters)) if n_particles is None \
        else int(n_particles)
    count = n or 0
    sizes = diameters if diameters is not None and len(diameters) else None
    nodes = math.prod(d.nodes) if d.nodes is not None else 0
    steps = d.n_steps
    dem_steps = steps * d.dem_substeps if scene.has_particles else 0

    memory: dict[str, int] = {}
    if nodes:
        assert scene.lattice is not None
        item = 4 if scene.lattice.precision == "float32" else 8
        memory["populations"] = 3 * 15 * item * nodes  # f, f_next and the last good state
        memory["masks"] = 2 * nodes
        # the largest temporaries: a health check's rho and u (solver dtype), a field
        # snapshot's SI copies (float64)
        memory["temporaries"] = (4 * item + (32 if scene.output.fields_interval else 0)) * nodes
        if count:
            # footprint entries: the (ceil(d / dx) + 1)^3 nodes around each sphere
            side = (np.ceil(sizes / scene.lattice.dx_m) + 1.0 if sizes is not None
                    else np.ones(1))
            entries = float((side ** 3).sum()) * (count / len(side))
            memory["imb"] = int(IMB_BYTES_PER_NODE * nodes + IMB_BYTES_PER_ENTRY * entries)
    if count:
        bins = 0
        if sizes is not None:
            bins = neighbour_bins(dem_box_m(scene.domain), float(sizes.max()),
                                  skin_bounds_m(float(sizes.min()))[0])
        memory["dem"] = DEM_BYTES_PER_ATOM * count + DEM_BYTES_PER_BIN * bins

    # the applied fields' force is per particle (in the DEM rate); pairs are the cost
    em_pairs = cell_pairs = 0
    if _charged(scene, count) >= 2 and (scene.coulomb.enabled or scene.biot_savart.enabled):
        evaluations = max(1, dem_steps // max(1, d.em_interval))
        cutoff = scene.coulomb.cutoff_m
        if cutoff is not None and count >= CELL_LIST_THRESHOLD:
            cell_pairs = evaluations * _cell_list_pairs(scene, count, cutoff)
        else:
            em_pairs = evaluations * count * count  # every particle's row over all
    packing_steps = (PACKING_DEM_STEPS if scene.packing is not None
                     and scene.packing.state_path is None else 0)

    disk = 0
    if count:
        disk += (steps // scene.output.particles_interval + 1) * count \
            * RECORD_BYTES_PER_PARTICLE
    if nodes and scene.output.fields_interval:
        disk += (steps // scene.output.fields_interval + 1) * nodes * SNAPSHOT_BYTES_PER_NODE

    def wall(k: int) -> float:
        t = nodes * steps * LBM_S_PER_NODE_UPDATE[k]
        t += dem_steps * (DEM_S_PER_STEP[k] + count * DEM_S_PER_PARTICLE_STEP[k])
        t += (em_pairs + EM_CELL_PAIR_COST * cell_pairs) * EM_S_PER_PAIR[k]
        t += packing_steps * count * DEM_S_PER_PARTICLE_STEP[k]
        return t

    return SceneCost(nodes=nodes, steps=steps, particles=n, dem_steps=dem_steps,
                     em_pair_evaluations=em_pairs + cell_pairs, packing_dem_steps=packing_steps,
                     memory_bytes=memory, disk_bytes=disk, wall_s=(wall(0), wall(1)))


def available_memory_bytes() -> int | None:
    """Memory available to a new allocation [bytes]: ``MemAvailable`` of ``/proc/meminfo``
    (Linux), else :func:`psutil.virtual_memory` if psutil is installed, else None."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        import psutil
    except ImportError:
        return None
    return int(psutil.virtual_memory().available)


def memory_problem(cost: SceneCost, available: int | None = None) -> str | None:
    """The refusal of a scene whose memory estimate exceeds :data:`MEMORY_FRACTION` of the
    available memory (:func:`available_memory_bytes` unless given), with the numbers; None
    when it fits or the available memory is unknown."""
    have = available_memory_bytes() if available is None else available
    need = cost.total_memory_bytes
    if have is None or need <= MEMORY_FRACTION * have:
        return None
    parts = ", ".join(f"{k} {_size(v)}" for k, v in cost.memory_bytes.items() if v)
    return (f"the scene needs about {_size(need)} of memory ({parts}), more than "
            f"{MEMORY_FRACTION:g} of the {_size(have)} available; use a coarser lattice "
            "(larger dx_m), a smaller domain or fewer particles")
