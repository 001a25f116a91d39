"""Many spheres at once for :meth:`coupling.liggghts.Liggghts.add_spheres`: their checks
and the LIGGGHTS data files (``read_data ... add``) that insert them.

A ``create_atoms``/``set atom`` pair per sphere walks every atom each time (O(N^2): 1e4
spheres took 15 s); a data file inserts them in O(N) with the same radii and masses bit for
bit (``radius = d/2``, ``rmass = 4/3 pi r^3 rho`` in both, ``src/atom_vec_sphere.cpp`` and
``src/set.cpp``).
"""

from __future__ import annotations

import re
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from coupling.liggghts.engine import Liggghts

__all__ = ["READ_DATA_CHUNK", "check_spheres", "data_text", "insert"]

#: Spheres per ``read_data ... add`` file.  Each call walks every atom once, and inside
#: one call LIGGGHTS re-initialises the per-atom fix values of all the file's atoms read
#: so far after each block of 1024 lines (O(k^2 / 1024) for k atoms): 1e5 spheres took
#: 13 s in one file, 4.9 s in files of 1e4, 4.7 s of 3000 (loaded 2-core machine).
READ_DATA_CHUNK = 10_000


def check_spheres(box_m: np.ndarray, positions_m: object, diameters_m: object,
                  densities_kg_m3: object, periodic: Sequence[bool]
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The spheres as float arrays ``(positions (n, 3), diameters (n,), densities (n,))``
    after checking them: finite, diameters and densities > 0, each centre in ``[lo, hi)``
    of the box ``box_m`` (3, 2) on a periodic axis, the whole sphere inside it on the
    others.

    Raises
    ------
    ValueError
        Naming the first sphere that is not inside, and how many are not.
    """
    pos = np.asarray(positions_m, dtype=float)
    d = np.asarray(diameters_m, dtype=float)
    rho = np.asarray(densities_kg_m3, dtype=float)
    if pos.ndim != 2 or pos.shape[1] != 3 or d.shape != (len(pos),) or rho.shape != d.shape:
        raise ValueError(f"positions_m must have shape (n, 3) and diameters_m, "
                         f"densities_kg_m3 shape (n,), got {pos.shape}, {d.shape}, {rho.shape}")
    if not (np.isfinite(pos).all() and np.isfinite(d).all() and np.isfinite(rho).all()
            and (d > 0).all() and (rho > 0).all()):
        raise ValueError("positions_m, diameters_m and densities_kg_m3 must be finite, "
                         "with diameters and densities > 0")
    per = np.asarray([bool(x) for x in periodic])
    r = 0.5 * d[:, None]
    inside = np.where(per, (pos >= box_m[:, 0]) & (pos < box_m[:, 1]),
                      (pos - r >= box_m[:, 0]) & (pos + r <= box_m[:, 1]))
    bad = np.flatnonzero(~inside.all(axis=1))
    if bad.size:
        k = int(bad[0])
        raise ValueError(f"{bad.size} spheres not inside the box {box_m.tolist()} m "
                         f"(periodic {per.tolist()}), the first at {pos[k].tolist()} m with "
                         f"diameter {d[k]} m")
    return pos, d, rho


def data_text(first_id: int, positions_m: np.ndarray, diameters_m: np.ndarray,
              densities_kg_m3: np.ndarray) -> str:
    """A LIGGGHTS data file (granular atom style, atom type 1) of the spheres, ids from
    ``first_id`` in order, every number round-trip exact (``%.17g``)."""
    values = np.column_stack([diameters_m, densities_kg_m3, positions_m]).tolist()
    line = "%d 1 %.17g %.17g %.17g %.17g %.17g\n"  # id type diameter density x y z
    return (f"emlbdem spheres\n\n{len(values)} atoms\n\nAtoms\n\n"
            + "".join([line % (first_id + k, *v) for k, v in enumerate(values)]))


def insert(dem: Liggghts, positions_m: object, diameters_m: object,
           densities_kg_m3: object, periodic: Sequence[bool],
           progress: Callable[[int], object] | None, path_re: re.Pattern[str]
           ) -> np.ndarray:
    """Insert spheres at rest (atom type 1) into ``dem`` and return their atom ids, in
    order: one ``read_data ... add`` per :data:`READ_DATA_CHUNK` spheres
    (:meth:`coupling.liggghts.Liggghts.add_spheres`).

    Parameters
    ----------
    dem : the engine, its deck read.
    positions_m : centres [m], shape (n, 3); on a ``periodic`` axis in ``[lo, hi)`` of
        the box, on the others the whole sphere inside the box.
    diameters_m, densities_kg_m3 : shape (n,), each > 0.
    periodic : whether the box is periodic in x, y, z (as the deck made it).
    progress : called with the number of spheres inserted after each file, e.g. a
        progress bar's ``update``; or None.
    path_re : the file paths LIGGGHTS reads unquoted.

    Raises
    ------
    ValueError
        Before anything is sent to LIGGGHTS (:func:`check_spheres`, or a temporary folder
        whose path ``path_re`` does not match).
    RuntimeError
        LIGGGHTS inserted another number of spheres.
    """
    pos, d, rho = check_spheres(dem.box, positions_m, diameters_m, densities_kg_m3,
                                periodic)
    before = dem.natoms
    first = int(dem.sorted_ids[-1]) + 1 if before else 1
    folder = Path(tempfile.mkdtemp(prefix="emlbdem-spheres-"))
    data = folder / "spheres.data"
    try:
        if not path_re.match(str(data)):
            raise ValueError(f"temporary data file path {str(data)!r} has characters "
                             "LIGGGHTS cannot read unquoted")
        for k in range(0, len(pos), READ_DATA_CHUNK):
            part = slice(k, k + READ_DATA_CHUNK)
            data.write_text(data_text(first + k, pos[part], d[part], rho[part]))
            dem.command(f"read_data {data} add")
            if progress is not None:
                progress(len(pos[part]))
    finally:
        data.unlink(missing_ok=True)
        folder.rmdir()
    if dem.natoms != before + len(pos):
        raise RuntimeError(f"read_data inserted {dem.natoms - before} of {len(pos)} "
                           f"spheres (log: {dem.log_path})")
    return np.arange(first, first + len(pos), dtype=np.int64)
