"""Read-outs of the wall forces of :class:`coupling.liggghts.Liggghts`.

:meth:`coupling.liggghts.Liggghts.declare_walls` names the walls and sets up their
sampling; the methods here read what LIGGGHTS holds for them (over MPI ranks the
plane-wall sums of the ranks' owned atoms are all-reduced, so every rank reads the same
force).
"""

from __future__ import annotations

import numpy as np

__all__ = ["WallReadouts"]


class WallReadouts:
    """Mixin of :class:`coupling.liggghts.Liggghts`: the declared walls and their forces."""

    @property
    def walls(self) -> tuple[str, ...]:
        """Declared wall names (plane walls first)."""
        return tuple(self._planes + self._meshes)

    @property
    def plane_walls(self) -> tuple[str, ...]:
        """Declared plane walls (``wall/gran ... primitive`` fix IDs)."""
        return tuple(self._planes)

    @property
    def mesh_walls(self) -> tuple[str, ...]:
        """Declared mesh walls (``fix mesh/surface/stress`` IDs)."""
        return tuple(self._meshes)

    def _check_wall(self, name: str) -> None:
        if name not in self._planes and name not in self._meshes:
            raise KeyError(f"unknown wall {name!r}; known walls: {list(self.walls)} "
                           f"(declare them with declare_walls)")

    def _read_walls(self) -> np.ndarray:
        """Force exerted by the particles on each declared wall, N, shape (nwalls, 3)."""
        self._refresh()
        out = np.empty((len(self._planes) + len(self._meshes), 3))
        n = self._atoms.nlocal
        for i, name in enumerate(self._planes):
            # force_<id> is the force ON the particles FROM the wall: reverse it.  Summed
            # column by column, without a copy: (1000, 3).sum(axis=0) took 4x as long.
            view = self._atoms.views["wall:" + name]
            out[i] = [-view[:, k].sum() for k in range(3)] if n else 0.0
        if self.comm is not None and self._planes:  # each rank holds its own atoms' share
            planes = np.ascontiguousarray(out[:len(self._planes)])
            out[:len(self._planes)] = self.comm.allreduce(planes)
        h = self._handle()
        for j, name in enumerate(self._meshes):
            vec = self._lib.fix_vector(h, name, 3)
            if vec is None:
                raise RuntimeError(f"mesh wall {name!r} disappeared")
            out[len(self._planes) + j] = vec
        return out

    def wall_force(self, name: str) -> np.ndarray:
        """Force exerted by the particles on wall ``name`` at the last step, N, shape (3,)."""
        self._check_wall(name)
        return self._read_walls()[self.walls.index(name)]

    def wall_forces(self) -> dict[str, np.ndarray]:
        """Force exerted by the particles on each declared wall at the last step, N:
        ``{name: (3,) array}``, read from LIGGGHTS' arrays after any run (``walls="off"``
        included; no sampling fix needed)."""
        return dict(zip(self.walls, self._read_walls(), strict=True))

    def wall_force_mean(self, name: str) -> np.ndarray:
        """Mean over the last run's steps of the force on wall ``name``, N, shape (3,).

        Equal to the mean of the per-step forces (:meth:`wall_force_trace`) to
        rounding, so ``nsteps * dt * mean`` is the impulse the particles gave the wall.
        """
        self._check_wall(name)
        if name not in self._wall_mean:
            raise RuntimeError("no wall samples: the last run must be run(n) with "
                               "walls='mean' or 'trace'")
        return self._wall_mean[name].copy()

    def wall_force_trace(self, name: str) -> np.ndarray:
        """Force on wall ``name`` after each step of the last run, N, shape (nsteps, 3)."""
        self._check_wall(name)
        if name not in self._wall_trace:
            raise RuntimeError("no wall trace: run(n, walls='trace') first")
        return self._wall_trace[name].copy()
