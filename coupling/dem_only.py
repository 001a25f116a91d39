"""The stepping of DEM-only scenes in :class:`coupling.driver.CoupledSimulation`.

A DEM-only scene has one DEM step per coupled step.  The driver runs every step up to the
next particle record, checkpoint or EM update (``em_interval``, when EM forces act) as
one LIGGGHTS ``run N pre no post no`` (:func:`pass_steps`), so no Python work is done per
DEM step; the EM force is set at the start of a pass and held over it.

The walls are recorded with the particles (:class:`WallRecorder`):

* mesh walls (``fix mesh/surface/stress``): the mean force over the steps since the
  previous record, averaged inside LIGGGHTS every step (``Liggghts.run(walls="mean")``
  over the meshes' global force vectors, next to free), so the records hold each wall's
  impulse; a checkpoint between two records keeps the partial sums
  (:meth:`WallRecorder.state`);
* plane walls: the force of the record's step, read from the per-atom ``force_<id>``
  arrays.  A mean over every step would cost LIGGGHTS a reduce of 18 per-atom values per
  step, measured at 4-6 ns per atom and value, as much as the whole DEM step (27, 1000
  and 8000 spheres in a closed box).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def pass_steps(step: int, n_steps: int, output: Any, em_interval: int | None) -> int:
    """DEM steps of the pass that starts at ``step``: up to the next multiple of the
    particle-record and checkpoint intervals (``output``, a :class:`coupling.scene.Output`)
    and of ``em_interval`` (None without EM forces), or to ``n_steps``."""
    period = math.gcd(output.particles_interval, output.checkpoint_interval, em_interval or 0)
    return min(period - step % period, n_steps - step)


class WallRecorder:
    """Runs the passes of one LIGGGHTS instance and keeps what its walls record.

    Parameters
    ----------
    dem : a :class:`coupling.liggghts.Liggghts` with its walls declared.
    """

    def __init__(self, dem: Any) -> None:
        self.dem = dem
        #: ``"mean"`` when every wall is a mesh (averaged in LIGGGHTS), else ``"off"``.
        self.mode = "mean" if dem.mesh_walls and not dem.plane_walls else "off"
        self._sum = {w: np.zeros(3) for w in dem.walls}
        self._steps = 0

    def run(self, steps: int, record: bool) -> dict[str, np.ndarray]:
        """Advance ``steps`` DEM steps in one run; returns the wall forces [N] to record
        (``{name: (3,)}``) when ``record``, else ``{}``."""
        dem = self.dem
        dem.run(steps, walls=self.mode)
        if self.mode == "mean":
            for w, total in self._sum.items():
                total += steps * dem.wall_force_mean(w)
            self._steps += steps
        if not record:
            return {}
        if self.mode == "off":
            return dem.wall_forces()
        means = {w: total / self._steps for w, total in self._sum.items()}
        for total in self._sum.values():
            total[:] = 0.0
        self._steps = 0
        return means

    def state(self) -> dict[str, np.ndarray]:
        """The sums since the last record, for a checkpoint: ``walls_sum`` (n_walls, 3)
        [N steps] in the order of ``dem.walls`` and ``walls_steps``."""
        return {"walls_sum": np.array([self._sum[w] for w in self.dem.walls]).reshape(-1, 3),
                "walls_steps": np.array(self._steps)}

    def load_state(self, arrays: Any) -> None:
        """Continue the sums of :meth:`state` (a checkpoint taken between two records)."""
        sums = np.asarray(arrays["walls_sum"], dtype=float).reshape(-1, 3)
        if sums.shape[0] != len(self._sum):
            raise ValueError(f"the checkpoint holds sums of {sums.shape[0]} walls, the "
                             f"scene has {len(self._sum)}")
        for w, total in zip(self.dem.walls, sums, strict=True):
            self._sum[w][:] = total
        self._steps = int(arrays["walls_steps"])
