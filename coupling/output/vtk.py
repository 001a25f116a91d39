"""ParaView files: XML ImageData (``.vti``) for the fluid, PolyData (``.vtp``) for particles.

:func:`write_vti` writes the fluid as point data at the node positions (origin ``dx/2``),
:func:`write_vtp` the particles as vertices, :class:`PvdCollection` and
:class:`VtkSeries` the ``.pvd`` collections of time series.  Arrays are inline base64
(``format="binary"``, UInt64 size header), readable by ParaView and by
:mod:`xml.etree.ElementTree` + :mod:`base64`.
"""

from __future__ import annotations

import base64
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

import numpy as np

from coupling.output.arrays import numeric_array
from lbm.arguments import integer, real

_VTK_TYPES = {"f4": "Float32", "f8": "Float64", "i4": "Int32", "i8": "Int64",
              "u1": "UInt8", "u4": "UInt32", "u8": "UInt64"}


def _field_data(name: str, value: float) -> str:
    """``<FieldData>`` with one Float64 value (VTK needs ``NumberOfTuples`` there)."""
    array = _data_array(name, np.array([value], dtype=np.float64), 1)
    return ("    <FieldData>" + array.replace("<DataArray ", '<DataArray NumberOfTuples="1" ', 1)
            + "</FieldData>\n")


def _data_array(name: str, values: np.ndarray, components: int) -> str:
    """One inline base64 ``DataArray``: UInt64 byte-count header, then the data, each
    base64-encoded separately (the VTK XML "binary" format)."""
    arr = np.ascontiguousarray(values)
    if arr.dtype.kind == "b":
        arr = arr.astype(np.uint8)
    arr = arr.astype(arr.dtype.newbyteorder("<"), copy=False)
    key = f"{arr.dtype.kind}{arr.dtype.itemsize}"
    if key not in _VTK_TYPES:
        arr = arr.astype(np.float64)
        key = "f8"
    header = np.array([arr.nbytes], dtype="<u8").tobytes()
    payload = base64.b64encode(header).decode() + base64.b64encode(arr.tobytes()).decode()
    return (f'<DataArray type="{_VTK_TYPES[key]}" Name={quoteattr(name)} '
            f'NumberOfComponents="{components}" format="binary">{payload}</DataArray>')


def _write_text_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _write_vtk(path: str | os.PathLike[str], kind: str, attributes: str,
               time_s: float | None, piece: str, scalars: str, arrays: Sequence[str],
               piece_end: Sequence[str]) -> Path:
    """Write one VTK XML dataset file of type ``kind`` (``ImageData``, ``PolyData``).

    ``attributes`` go into the dataset element, ``piece`` into its one ``<Piece>``;
    ``arrays`` are the point-data ``DataArray`` elements (``scalars`` names the active
    scalar, ``velocity`` is the active vector); ``piece_end`` lines close the piece;
    ``time_s`` is stored as the ``TimeValue`` field data when given.
    """
    parts = ['<?xml version="1.0"?>\n',
             (f'<VTKFile type="{kind}" version="1.0" byte_order="LittleEndian" '
              'header_type="UInt64">\n'),
             f"  <{kind}{attributes}>\n"]
    if time_s is not None:
        parts.append(_field_data("TimeValue", real("time_s", time_s)))
    parts += [f"    <Piece {piece}>\n",
              f'      <PointData Scalars="{scalars}" Vectors="velocity">\n']
    parts += [f"        {a}\n" for a in arrays]
    parts += ["      </PointData>\n", *piece_end, "    </Piece>\n", f"  </{kind}>\n",
              "</VTKFile>\n"]
    out = Path(path)
    _write_text_atomic(out, "".join(parts))
    return out


def write_vti(path: str | os.PathLike[str], rho: Any, u: Any, dx_m: float,
              origin_m: Sequence[float] = (0.0, 0.0, 0.0), *,
              point_data: Mapping[str, Any] | None = None,
              time_s: float | None = None) -> Path:
    """Write a fluid snapshot as VTK XML ImageData (``.vti``); returns the file written.

    Parameters
    ----------
    path
        Output file.
    rho
        Density ``rho[z, y, x]``, shape ``(nz, ny, nx)``.
    u
        Velocity ``u[d, z, y, x]``, shape ``(3, nz, ny, nx)``.
    dx_m
        Lattice spacing [m] (the image spacing).
    origin_m
        Position of the domain corner; the first node is at ``origin + dx/2`` (see
        :mod:`lbm`).
    point_data
        Further scalar fields ``[z, y, x]`` (e.g. the solid fraction) by name.
    time_s
        Stored as the ``TimeValue`` field data when given.
    """
    rho_a = np.asarray(rho)
    if rho_a.ndim != 3:
        raise ValueError(f"rho must have shape (nz, ny, nx), got {rho_a.shape}")
    nz, ny, nx = rho_a.shape
    u_a = numeric_array("u", u, (3, nz, ny, nx), np.asarray(u).dtype)
    dx = real("dx_m", dx_m, gt=0)
    origin = numeric_array("origin_m", origin_m, (3,))
    first = [float(v) for v in origin + 0.5 * dx]
    arrays = [_data_array("rho", rho_a.ravel(), 1),
              _data_array("velocity", np.moveaxis(u_a, 0, -1).reshape(-1, 3), 3)]
    for name, value in (point_data or {}).items():
        field = numeric_array(f"point_data[{name!r}]", value, (nz, ny, nx),
                              np.asarray(value).dtype)
        arrays.append(_data_array(name, field.ravel(), 1))
    extent = f"0 {nx - 1} 0 {ny - 1} 0 {nz - 1}"
    image = (f' WholeExtent="{extent}" Origin="{first[0]!r} {first[1]!r} {first[2]!r}" '
             f'Spacing="{dx!r} {dx!r} {dx!r}"')
    return _write_vtk(path, "ImageData", image, time_s, f'Extent="{extent}"', "rho", arrays,
                      ["      <CellData/>\n"])


def write_vtp(path: str | os.PathLike[str], position_m: Any, radius_m: Any, ids: Any,
              velocity_m_s: Any, force_n: Any, *,
              point_data: Mapping[str, Any] | None = None,
              time_s: float | None = None) -> Path:
    """Write particles as VTK XML PolyData vertices (``.vtp``); returns the file written.

    ``path`` and ``time_s`` as in :func:`write_vti`.  ``position_m`` (P, 3) are the centres
    [m], ``radius_m`` (P,) the radii [m] (use ParaView's Glyph filter, scale by
    ``radius``), ``ids`` (P,) the particle ids, ``velocity_m_s`` (P, 3) [m/s], ``force_n``
    (P, 3) [N] (e.g. hydrodynamic + electromagnetic); ``point_data`` holds further
    per-particle arrays, shape (P,) or (P, k), by name.
    """
    pos = np.asarray(position_m, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ValueError(f"position_m must have shape (P, 3), got {pos.shape}")
    n = pos.shape[0]
    arrays = [_data_array("radius", numeric_array("radius_m", radius_m, (n,)), 1),
              _data_array("id", numeric_array("ids", ids, (n,), np.int64), 1),
              _data_array("velocity", numeric_array("velocity_m_s", velocity_m_s, (n, 3)), 3),
              _data_array("force", numeric_array("force_n", force_n, (n, 3)), 3)]
    for name, value in (point_data or {}).items():
        arr = np.asarray(value)
        if arr.shape[:1] != (n,) or arr.ndim > 2:
            raise ValueError(f"point_data[{name!r}] must have shape (P,) or (P, k) with "
                             f"P = {n}, got {arr.shape}")
        arrays.append(_data_array(name, arr, 1 if arr.ndim == 1 else arr.shape[1]))
    piece = (f'NumberOfPoints="{n}" NumberOfVerts="{n}" NumberOfLines="0" '
             'NumberOfStrips="0" NumberOfPolys="0"')
    verts = (_data_array("connectivity", np.arange(n, dtype=np.int64), 1)
             + _data_array("offsets", np.arange(1, n + 1, dtype=np.int64), 1))
    return _write_vtk(path, "PolyData", "", time_s, piece, "radius", arrays,
                      ["      <Points>" + _data_array("Points", pos, 3) + "</Points>\n",
                       "      <Verts>" + verts + "</Verts>\n"])


class PvdCollection:
    """A ParaView ``.pvd`` time-series collection, rewritten (atomically) on every add so
    an interrupted run still leaves a valid collection.

    Parameters
    ----------
    path
        The ``.pvd`` file; dataset files are referenced relative to its folder.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.entries: list[tuple[float, str]] = []

    def add(self, time_s: float, file: str | os.PathLike[str]) -> None:
        """Add the dataset ``file`` at time ``time_s`` [s] and rewrite the collection."""
        t = real("time_s", time_s)
        rel = os.path.relpath(Path(file), self.path.parent)
        self.entries.append((t, Path(rel).as_posix()))
        self._write()

    def _write(self) -> None:
        lines = ['<?xml version="1.0"?>\n',
                 '<VTKFile type="Collection" version="1.0" byte_order="LittleEndian">\n',
                 "  <Collection>\n"]
        lines += [f'    <DataSet timestep="{t!r}" group="" part="0" file={quoteattr(f)}/>\n'
                  for t, f in self.entries]
        lines += ["  </Collection>\n", "</VTKFile>\n"]
        _write_text_atomic(self.path, "".join(lines))


class VtkSeries:
    """Fluid and particle VTK time series in one folder: ``fluid_<step>.vti`` +
    ``fluid.pvd`` and ``particles_<step>.vtp`` + ``particles.pvd``.

    Parameters
    ----------
    directory
        Folder (created).
    dx_m
        Lattice spacing [m] for the fluid files.
    origin_m
        Domain corner [m].
    """

    def __init__(self, directory: str | os.PathLike[str], dx_m: float,
                 origin_m: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.dx_m = real("dx_m", dx_m, gt=0)
        self.origin_m = tuple(float(v) for v in numeric_array("origin_m", origin_m, (3,)))
        self.fluid = PvdCollection(self.directory / "fluid.pvd")
        self.particles = PvdCollection(self.directory / "particles.pvd")

    def resume(self, step: int, step_dt_s: float) -> None:
        """Continue a series after a restart at coupled ``step``: the files of steps up to
        it are listed again (at time ``step * step_dt_s``, as written), later ones
        deleted (the resumed run writes them again)."""
        step_i = integer("step", step, ge=0)
        dt = real("step_dt_s", step_dt_s, gt=0)
        for collection, stem, suffix in ((self.fluid, "fluid_", ".vti"),
                                         (self.particles, "particles_", ".vtp")):
            kept = []
            for path in self.directory.glob(f"{stem}*{suffix}"):
                number = path.name[len(stem):-len(suffix)]
                if not number.isdigit():
                    continue
                if int(number) > step_i:
                    path.unlink()
                else:
                    kept.append((int(number), path.name))
            collection.entries = [(n * dt, name) for n, name in sorted(kept)]
            collection._write()

    def write_fluid(self, step: int, time_s: float, rho: Any, u: Any,
                    point_data: Mapping[str, Any] | None = None) -> Path:
        """Write ``fluid_<step>.vti`` and add it to ``fluid.pvd``."""
        step_i = integer("step", step, ge=0)
        out = write_vti(self.directory / f"fluid_{step_i:08d}.vti", rho, u, self.dx_m,
                        self.origin_m, point_data=point_data, time_s=time_s)
        self.fluid.add(time_s, out)
        return out

    def write_particles(self, step: int, time_s: float, position_m: Any, radius_m: Any,
                        ids: Any, velocity_m_s: Any, force_n: Any,
                        point_data: Mapping[str, Any] | None = None) -> Path:
        """Write ``particles_<step>.vtp`` and add it to ``particles.pvd``."""
        step_i = integer("step", step, ge=0)
        out = write_vtp(self.directory / f"particles_{step_i:08d}.vtp", position_m, radius_m,
                        ids, velocity_m_s, force_n, point_data=point_data, time_s=time_s)
        self.particles.add(time_s, out)
        return out
