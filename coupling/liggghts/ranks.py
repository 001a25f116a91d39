"""The parts of :class:`coupling.liggghts.Liggghts` that run over MPI ranks.

Over MPI (``Liggghts(comm=...)``, an ``mpi4py`` communicator) every rank of the
communicator holds the instance and makes the same calls in the same order (each
LIGGGHTS command is collective).  A deck with ``processors 1 1 *`` before its box splits
the box along z into the sub-domains of :attr:`RankedAtoms.z_planes`; each rank owns the
atoms whose centre lay in its sub-domain at the last re-neighbouring (``nlocal``, the
first rows of every per-atom array), followed by ``nghost`` ghost copies of its
neighbours' atoms within the cut-off.  The views, the ``*_by_id`` copies, ``sorted_ids``
and ``set_external`` then cover the **owned** atoms of the rank;
:meth:`RankedAtoms.gather_by_id` collects an array of every atom by id.  A LIGGGHTS
``ERROR`` on any rank calls ``MPI_Abort`` and ends every rank.  Without a communicator
every method here is the one-process case (all atoms owned).
"""

from __future__ import annotations

import numpy as np

__all__ = ["RankedAtoms", "gather_rows_by_id"]


def _mpi_max() -> object:
    """``mpi4py.MPI.MAX`` (mpi4py is imported only by runs over MPI)."""
    from coupling.liggghts.library import import_mpi

    return import_mpi().MAX


def gather_rows_by_id(comm: object, ids: np.ndarray, rows: np.ndarray,
                      root: int | None = None) -> tuple[np.ndarray, np.ndarray] | None:
    """Rows held by the ranks of ``comm``, collected and sorted by id (collective).

    Parameters
    ----------
    comm : ``mpi4py.MPI.Comm``.
    ids : (m,) int ids of this rank's rows (distinct over all ranks).
    rows : (m, ...) float64, this rank's rows.
    root : the rank that receives them, or None for every rank.

    Returns
    -------
    ``(ids, rows)`` of every rank, sorted by id, on ``root`` (every rank when None);
    None on the other ranks.

    Raises
    ------
    RuntimeError
        An id held by two ranks.
    """
    ids = np.ascontiguousarray(ids, dtype=np.int64)
    rows = np.ascontiguousarray(rows, dtype=np.float64)
    width = int(np.prod(rows.shape[1:], dtype=np.int64))
    counts = comm.allgather(int(ids.size))
    total = sum(counts)
    every = root is None
    if not every and comm.Get_rank() != root:
        comm.Gatherv(ids, None, root=root)
        comm.Gatherv(rows.reshape(-1), None, root=root)
        return None
    all_ids = np.empty(total, dtype=np.int64)
    all_rows = np.empty(total * width, dtype=np.float64)
    if every:
        comm.Allgatherv(ids, (all_ids, counts))
        comm.Allgatherv(rows.reshape(-1), (all_rows, [c * width for c in counts]))
    else:
        comm.Gatherv(ids, (all_ids, counts), root=root)
        comm.Gatherv(rows.reshape(-1), (all_rows, [c * width for c in counts]), root=root)
    order = np.argsort(all_ids, kind="stable")
    all_ids = all_ids[order]
    if total > 1 and np.any(all_ids[1:] == all_ids[:-1]):
        raise RuntimeError("an atom id is owned by two ranks")
    return all_ids, all_rows.reshape((total,) + rows.shape[1:])[order]


class RankedAtoms:
    """Mixin of :class:`coupling.liggghts.Liggghts`: the sub-domains, owned atoms and
    by-id gathers of a run over MPI ranks (see the module docstring).

    Its properties read LIGGGHTS globals as :class:`coupling.liggghts.engine.Liggghts`'s
    do (one ``_global`` call each, typed and documented), so the two look alike on purpose.
    """

    @property
    def nlocal(self) -> int:
        """Number of atoms this rank owns (all of them without a communicator)."""
        return int(self._global("nlocal"))

    @property
    def nghost(self) -> int:
        """Number of ghost atoms this rank holds (copies of atoms within the cut-off)."""
        return int(self._global("nghost"))

    @property
    def proc_grid(self) -> tuple[int, int, int]:
        """LIGGGHTS' processor grid ``(procx, procy, procz)`` (after the box exists)."""
        return tuple(int(self._global(f"proc{a}")) for a in "xyz")  # type: ignore[return-value]

    @property
    def sub_domain(self) -> np.ndarray:
        """This rank's sub-domain ``[[xlo, xhi], [ylo, yhi], [zlo, zhi]]``, m; shape (3, 2)."""
        return np.array([[self._global(f"sub{a}{s}") for s in ("lo", "hi")] for a in "xyz"])

    @property
    def z_planes(self) -> np.ndarray:
        """Every rank's ``subzlo`` in rank order, then the last ``subzhi``, m (collective).

        For a ``1 x 1 x size`` grid in which rank ``r`` holds the ``r``-th sub-domain
        from the bottom (LIGGGHTS' default mapping): slab ``r`` of
        :class:`lbm.parallel.MpiLattice` is then the fluid of rank ``r``'s sub-domain.

        Raises
        ------
        RuntimeError
            The grid is not ``1 x 1 x size``, or the ranks are not stacked in order.
        """
        grid = self.proc_grid
        if grid != (1, 1, self.size):
            raise RuntimeError(f"the processor grid is {grid}, not (1, 1, {self.size}): use "
                               "`processors 1 1 *` before the box is created")
        mine = (int(self._global("mylocz")),) + tuple(float(v) for v in self.sub_domain[2])
        rows = [mine] if self.comm is None else self.comm.allgather(mine)
        if [r[0] for r in rows] != list(range(self.size)):
            raise RuntimeError(f"rank r does not hold the r-th z sub-domain: mylocz by rank "
                               f"{[r[0] for r in rows]}")
        return np.array([r[1] for r in rows] + [rows[-1][2]])

    def gather_by_id(self, name: str, root: int | None = None) -> np.ndarray | None:
        """A copy of the per-atom array ``name`` for every atom, rows in id order.

        Parameters
        ----------
        name : a per-atom array (``x``, ``v``, ``f``, ``omega``, ``torque``, ``radius``,
            ``rmass``, ``density``, ``dragforce``, ``hdtorque``).
        root : over MPI, the rank that receives the array (None: every rank).

        Returns
        -------
        Shape (natoms, 3) or (natoms,), float64; None on the ranks other than ``root``.
        Without a communicator the same as the ``*_by_id`` copy (all atoms are owned).
        Collective over MPI.

        Raises
        ------
        ValueError
            An unknown array name.
        """
        self._refresh()
        views = self._atoms.views
        if name not in views or name in ("id", "type") or name.startswith("wall:"):
            known = sorted(k for k in views if k not in ("id", "type")
                           and not k.startswith("wall:"))
            raise ValueError(f"name must be one of {known}, got {name!r}")
        local = views[name][self._atoms.order]
        if self.comm is None:
            return np.array(local, dtype=np.float64)
        out = gather_rows_by_id(self.comm, self._atoms.sorted_ids, local, root)
        return None if out is None else out[1]

    def scatter_by_id(self, name: str, values: np.ndarray) -> None:
        """Write rows of every atom (id order, as :meth:`gather_by_id` returns them)
        into the per-atom array ``name`` of the atoms this rank owns (collective over
        MPI: the global ids are gathered).

        Raises
        ------
        ValueError
            ``values`` not of the array's shape for ``natoms`` atoms.
        """
        self._refresh()
        view = self._atoms.views[name]
        values = np.asarray(values, dtype=np.float64)
        if values.shape != (self.natoms,) + view.shape[1:]:
            raise ValueError(f"values must have shape {(self.natoms,) + view.shape[1:]} "
                             f"(every atom), got {values.shape}")
        if self.comm is None:
            view[self._atoms.order] = values
            return
        mine = self._atoms.sorted_ids
        out = gather_rows_by_id(self.comm, mine, np.zeros((mine.size, 0)))
        all_ids = out[0] if out is not None else mine
        view[self._atoms.order] = values[np.searchsorted(all_ids, mine)]

    def _max_id(self) -> int:
        """The largest atom id (over every rank; 0 without atoms)."""
        ids = self.sorted_ids
        mine = int(ids[-1]) if ids.size else 0
        if self.comm is None:
            return mine
        return int(self.comm.allreduce(mine, op=_mpi_max()))
