"""Spheres into LIGGGHTS: one (:meth:`coupling.liggghts.Liggghts.add_sphere`, a
``create_atoms``/``set atom`` pair), and many at once
(:meth:`~coupling.liggghts.Liggghts.add_spheres`): their checks and the LIGGGHTS data
files (``read_data ... add``) that insert them.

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

from lbm.arguments import integer, real

if TYPE_CHECKING:
    from coupling.liggghts.engine import Liggghts

__all__ = ["READ_DATA_CHUNK", "check_spheres", "data_text", "insert_many", "insert_one"]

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


def insert_many(dem: Liggghts, positions_m: object, diameters_m: object,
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
    first = dem._max_id() + 1 if before else 1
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


def insert_one(dem: Liggghts, centre_m: Sequence[float], diameter_m: float,
               density_kg_m3: float, type: int = 1) -> int:
    """Insert one sphere at rest into ``dem`` and return its atom id
    (:meth:`coupling.liggghts.Liggghts.add_sphere`).

    Parameters
    ----------
    dem : the engine, its deck read.
    centre_m : (x, y, z), m; the whole sphere must lie inside the simulation box.
    diameter_m : float
        Diameter, m (> 0).
    density_kg_m3 : float
        Density, kg/m^3 (> 0); the mass is (pi/6) d^3 rho.
    type : int
        Atom (material) type, 1..ntypes.

    Raises
    ------
    TypeError, ValueError
        Before anything is sent to LIGGGHTS.
    """
    c = np.array([real(n, v) for n, v in zip(("x", "y", "z"), centre_m, strict=True)])
    d = real("diameter_m", diameter_m, gt=0)
    rho = real("density_kg_m3", density_kg_m3, gt=0)
    has_ntypes = dem._lib.has_global(dem._handle(), "ntypes")
    ntypes = int(dem._global("ntypes")) if has_ntypes else 1
    atom_type = integer("type", type)
    if not 1 <= atom_type <= ntypes:
        raise ValueError(f"type must be an int in 1..{ntypes}, got {type!r}")
    box = dem.box
    r = 0.5 * d
    if np.any(c - r < box[:, 0]) or np.any(c + r > box[:, 1]):
        raise ValueError(f"sphere at {c.tolist()} m with diameter {d} m is not inside "
                         f"the box {box.tolist()} m")
    before = dem.natoms
    dem._send(f"create_atoms {atom_type} single {_num(c[0])} {_num(c[1])} {_num(c[2])} "
              f"units box")
    if dem.natoms != before + 1:
        raise RuntimeError(f"create_atoms did not insert the sphere at {c.tolist()} "
                           f"(log: {dem.log_path})")
    new_id = dem._max_id()
    dem._send(f"set atom {new_id} diameter {_num(d)} density {_num(rho)}")
    return new_id


def _num(x: float) -> str:
    """A float as LIGGGHTS text, round-trip exact (as the data files write them)."""
    return format(float(x), ".17g")
