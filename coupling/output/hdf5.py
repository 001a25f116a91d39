"""The HDF5 results file of a run: :class:`H5Writer` writes it, :func:`open_results` reads it.

Layout (``n`` records, ``P`` particles, fields on the lattice of :mod:`lbm`, arrays
``[z, y, x]``)::

    /                      attrs: format="emlbdem-results", format_version, status,
                                  scene_json, scene_toml (when given), versions_json,
                                  version_<package>, created_utc
    /particles/step        (n,)          int64   coupled step of each record
    /particles/time_s      (n,)          float64 simulated time [s]
    /particles/id          (n, P)        int64
    /particles/position_m  (n, P, 3)     float64 [m]
    /particles/velocity_m_s, hydro_force_n, em_force_n   (n, P, 3)  [m/s], [N], [N]
    /particles/omega_rad_s, hydro_torque_n_m  (n, P, 3)  [rad/s], [N m]   (``spin``)
    /particles/radius_m, density_kg_m3, charge_c, type   (P,)  [m], [kg m^-3], [C], [1]
                           (``particle_properties``: per particle, in id order, not
                           per record; ``type`` is the LIGGGHTS atom type, the group
                           attribute ``type_materials`` maps it to the material name)
    /walls/step, /walls/time_s           (n,)
    /walls/<name>          (n, 3)        float64 force on that wall [N] (one per name)
    /fields/step, /fields/time_s         (n,)
    /fields/rho            (n, nz, ny, nx)      fluid density [kg m^-3] (or lattice units,
                                                 see the ``units`` attribute)
    /fields/u              (n, 3, nz, ny, nx)   fluid velocity [m/s] (or lattice units)

Every dataset carries a ``units`` attribute (:data:`UNITS`; ``"1"`` for counts and
ids).  The per-record datasets are chunked and resizable along their first axis.  The file is opened in
HDF5 single-writer/multiple-reader (SWMR) mode once its layout is made, so readers may
open it (``h5py.File(path, "r", swmr=True)``) while a run writes, and a run that is
killed leaves the file readable with every record up to the last flush.  The ``status``
attribute is ``"running"`` while writing, then ``"completed"``, ``"condition met: <which>
at step N"`` (a ``[run.stop_when]`` condition ended the run) or ``"stopped: <reason> at
step N"`` (its state went bad); a killed run leaves ``"running"``.  Open results with
:func:`open_results` (read-only, SWMR): a file whose writer was killed keeps HDF5's
"open for write" flag, which a plain ``h5py.File(path, "r")`` refuses (``h5clear -s``
clears it) but an SWMR reader accepts.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import os
import shutil
import subprocess
import time
from collections.abc import Mapping, Sequence
from importlib import metadata
from pathlib import Path
from types import TracebackType
from typing import Any, Self

import numpy as np

from coupling.output.arrays import numeric_array
from lbm.arguments import boolean, choice, integer, real

#: Version of the layout above (and of the checkpoint header); bump on incompatible changes.
FORMAT_VERSION = 1

_RESERVED_WALL_NAMES = ("step", "time_s")
#: The ``units`` attribute of each dataset (walls: every ``/walls/<name>`` is a force).
UNITS: dict[str, str] = {
    "step": "1", "time_s": "s", "id": "1", "position_m": "m", "velocity_m_s": "m/s",
    "hydro_force_n": "N", "em_force_n": "N", "omega_rad_s": "rad/s",
    "hydro_torque_n_m": "N m", "radius_m": "m", "density_kg_m3": "kg/m^3",
    "charge_c": "C", "type": "1", "wall": "N",
}
#: Units of the field snapshots for ``field_units = "si"`` and ``"lattice"``.
FIELD_UNITS: dict[str, dict[str, str]] = {
    "si": {"rho": "kg/m^3", "u": "m/s"},
    "lattice": {"rho": "lattice density (reference density 1)", "u": "dx/dt (lattice)"},
}
#: The per-particle (not per-record) datasets of ``particle_properties``.
PARTICLE_PROPERTIES: tuple[str, ...] = ("radius_m", "density_kg_m3", "charge_c", "type")
#: The per-record particle datasets of ``spin = True``.
SPIN_DATASETS: tuple[str, ...] = ("omega_rad_s", "hydro_torque_n_m")
_CHUNK_TARGET_BYTES = 1 << 20  # ~1 MiB per chunk: good h5py throughput, small partial loss


def software_versions() -> dict[str, str]:
    """Versions of emlbdem, Python, numpy, numba, h5py and LIGGGHTS.

    LIGGGHTS has no version query in its C API; its version is the installed Debian
    package's (``dpkg-query``), or ``"3.8 (package version not found)"`` when that cannot
    be asked.
    """
    import platform

    out = {"emlbdem": _pkg_version("emlbdem"), "python": platform.python_version()}
    for name in ("numpy", "numba", "h5py"):
        out[name] = _pkg_version(name)
    out["liggghts"] = _liggghts_version()
    return out


def _pkg_version(name: str) -> str:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "not installed"


def _liggghts_version() -> str:
    exe = shutil.which("dpkg-query")
    if exe is not None:
        for package in ("libliggghts3", "liggghts"):
            try:
                res = subprocess.run([exe, "-W", "-f", "${Version}", package],
                                     capture_output=True, text=True, timeout=5, check=False)
            except (OSError, subprocess.SubprocessError):
                break
            if res.returncode == 0 and res.stdout.strip():
                return res.stdout.strip()
    return "3.8 (package version not found)"

def _units(dataset: Any, units: str) -> Any:
    """Set the ``units`` attribute of an h5py dataset; returns it."""
    dataset.attrs["units"] = units
    return dataset


def _rows_per_chunk(row_bytes: int, cap: int = 4096) -> int:
    return int(max(1, min(cap, _CHUNK_TARGET_BYTES // max(row_bytes, 1))))



class H5Writer:
    """Streams a run's results into one HDF5 file (layout in the module docstring).

    The layout is fixed up front from the counts given here (then SWMR is switched on);
    a record kind whose count is 0 / None is not written.

    Parameters
    ----------
    path
        File to create.
    scene
        The run's scene (:class:`coupling.scene.Scene` or its ``to_dict()``), stored as
        JSON in the ``scene_json`` attribute; optional.
    scene_toml
        The scene's TOML text as read, stored in ``scene_toml``; optional.
    n_particles
        Particles per record (P); 0: no particle series.
    wall_names
        Walls whose force is recorded every coupled step (e.g. ``scene.domain.wall_names``).
    field_shape
        Lattice shape ``(nz, ny, nx)`` of the field snapshots; None: no snapshots.
    field_dtype
        Storage type of the snapshots, ``"float32"`` (default, half the size) or
        ``"float64"``.
    field_units
        Stored in the ``units`` attribute of ``/fields``: ``"si"`` (default) or
        ``"lattice"`` (and the datasets' ``units`` follow, :data:`FIELD_UNITS`).
    spin
        Also record each particle's angular velocity and hydrodynamic torque
        (``omega_rad_s``, ``hydro_torque_n_m``; then :meth:`append_particles` needs
        them).
    particle_properties
        Per-particle constants, ``{name: (P,) array}`` for every name of
        :data:`PARTICLE_PROPERTIES`, and optionally ``"type_materials"``, a
        ``{type: material name}`` mapping; written once.
    flush_interval_s
        Wall-clock seconds between automatic flushes (0: flush after every append).
        Field snapshots are always flushed at once.
    overwrite
        Replace an existing file; otherwise an existing ``path`` raises FileExistsError.
    versions
        Software versions to store; default :func:`software_versions`.

    Raises
    ------
    ValueError, TypeError
        For bad counts, names or shapes, before the file is created.
    """

    def __init__(self, path: str | os.PathLike[str], *, scene: Any = None,
                 scene_toml: str | None = None, n_particles: int = 0,
                 wall_names: Sequence[str] = (), field_shape: Sequence[int] | None = None,
                 field_dtype: str = "float32", field_units: str = "si",
                 flush_interval_s: float = 1.0, overwrite: bool = False,
                 versions: Mapping[str, str] | None = None, spin: bool = False,
                 particle_properties: Mapping[str, Any] | None = None,
                 _extra_attrs: Mapping[str, Any] | None = None) -> None:
        import h5py

        self.path = Path(path)
        self.n_particles = integer("n_particles", n_particles, ge=0)
        names = tuple(wall_names)
        for name in names:
            if not isinstance(name, str) or not name or "/" in name:
                raise ValueError(f"wall_names: each must be a non-empty string without '/', "
                                 f"got {name!r}")
            if name in _RESERVED_WALL_NAMES:
                raise ValueError(f"wall_names: {name!r} is reserved (the /walls group holds "
                                 f"{', '.join(_RESERVED_WALL_NAMES)}); rename the wall")
        if len(set(names)) != len(names):
            raise ValueError(f"wall_names must be unique, got {list(names)}")
        self.wall_names = names
        if field_shape is not None:
            shape = tuple(integer("field_shape", n, ge=1) for n in field_shape)
            if len(shape) != 3:
                raise ValueError(f"field_shape must be (nz, ny, nx), got {tuple(field_shape)}")
            self.field_shape: tuple[int, int, int] | None = (shape[0], shape[1], shape[2])
        else:
            self.field_shape = None
        self.spin = boolean("spin", spin)
        props = self._check_properties(particle_properties)
        choice("field_dtype", field_dtype, ("float32", "float64"))
        choice("field_units", field_units, ("si", "lattice"))
        self.flush_interval_s = real("flush_interval_s", flush_interval_s, ge=0)
        scene_json = None
        if scene is not None:
            data = scene.to_dict() if hasattr(scene, "to_dict") else scene
            if not isinstance(data, Mapping):
                raise TypeError(f"scene must be a Scene or a dict, got {type(scene).__name__}")
            scene_json = json.dumps(data, sort_keys=False)
        if scene_toml is not None and not isinstance(scene_toml, str):
            raise TypeError(f"scene_toml must be a string, got {type(scene_toml).__name__}")
        if self.path.exists() and not overwrite:
            raise FileExistsError(f"{self.path} exists; pass overwrite=True to replace it")

        self._file = h5py.File(self.path, "w", libver="latest")
        f = self._file
        attrs = f.attrs
        attrs["format"] = "emlbdem-results"
        attrs["format_version"] = FORMAT_VERSION
        attrs["status"] = "running"
        attrs["created_utc"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
        if scene_json is not None:
            attrs["scene_json"] = scene_json
        if scene_toml is not None:
            attrs["scene_toml"] = scene_toml
        vers = dict(software_versions() if versions is None else versions)
        attrs["versions_json"] = json.dumps(vers)
        for key, value in vers.items():
            attrs[f"version_{key}"] = str(value)
        for key, value in (_extra_attrs or {}).items():
            attrs[key] = value

        self._last_step: dict[str, int] = {}
        self._count: dict[str, int] = {"particles": 0, "walls": 0, "fields": 0}
        if self.n_particles:
            g = f.create_group("particles")
            p = self.n_particles
            rows = _rows_per_chunk(p * 3 * 8)
            self._series(g, rows)
            _units(g.create_dataset("id", shape=(0, p), maxshape=(None, p), dtype="i8",
                                    chunks=(rows, p)), UNITS["id"])
            for name in self._vector_names():
                _units(g.create_dataset(name, shape=(0, p, 3), maxshape=(None, p, 3),
                                        dtype="f8", chunks=(rows, p, 3)), UNITS[name])
            if props is not None:
                for name in PARTICLE_PROPERTIES:
                    _units(g.create_dataset(name, data=props[name]), UNITS[name])
                g.attrs["type_materials"] = json.dumps(props["type_materials"])
        if self.wall_names:
            g = f.create_group("walls")
            self._series(g, 4096)
            for name in self.wall_names:
                _units(g.create_dataset(name, shape=(0, 3), maxshape=(None, 3), dtype="f8",
                                        chunks=(4096, 3)), UNITS["wall"])
            g.attrs["names"] = json.dumps(list(self.wall_names))
        if self.field_shape is not None:
            g = f.create_group("fields")
            g.attrs["units"] = field_units
            self._series(g, 64)
            nz, ny, nx = self.field_shape
            cz = max(1, min(nz, _CHUNK_TARGET_BYTES * 4 // max(ny * nx * 8, 1)))
            units = FIELD_UNITS[field_units]
            _units(g.create_dataset("rho", shape=(0, nz, ny, nx),
                                    maxshape=(None, nz, ny, nx), dtype=field_dtype,
                                    chunks=(1, cz, ny, nx)), units["rho"])
            _units(g.create_dataset("u", shape=(0, 3, nz, ny, nx),
                                    maxshape=(None, 3, nz, ny, nx), dtype=field_dtype,
                                    chunks=(1, 1, cz, ny, nx)), units["u"])
        f.swmr_mode = True
        self._file.flush()
        self._last_flush = time.monotonic()
        self._closed = False
        self.status = "running"
        #: Small records (particles, walls) waiting to be written in one block at the next
        #: flush: one resize per dataset per flush instead of per record (a per-record
        #: resize of ~10 datasets cost ~7 ms a coupled step).
        self._pending: dict[str, list[tuple[int, float, dict[str, np.ndarray]]]] = {}

    @classmethod
    def resume(cls, path: str | os.PathLike[str], step: int, *,
               flush_interval_s: float = 1.0,
               versions: Mapping[str, str] | None = None) -> H5Writer:
        """Continue a results file after a restart from the checkpoint at ``step``.

        The records with step <= ``step`` are copied (with the layout, scene and
        creation time) into a new file that then replaces ``path`` atomically; the
        returned writer appends to it with ``status = "running"``.  This works for
        files whose writer completed, stopped or was killed (HDF5 cannot reopen the
        latter for writing, hence the copy).  Attributes ``resumed_from_step`` and
        ``versions_before_resume_json`` record the restart.

        Raises
        ------
        ValueError
            If ``path`` is not an emlbdem results file.
        """
        src = Path(path)
        step_i = integer("step", step, ge=0)
        with open_results(src) as old:
            attrs = dict(old.attrs)
            if attrs.get("format") != "emlbdem-results":
                raise ValueError(f"{src} is not an emlbdem results file")
            layout: dict[str, Any] = {"n_particles": 0, "wall_names": (), "field_shape": None}
            if "particles" in old:
                group = old["particles"]
                layout["n_particles"] = int(group["id"].shape[1])
                layout["spin"] = all(name in group for name in SPIN_DATASETS)
                if all(name in group for name in PARTICLE_PROPERTIES):
                    layout["particle_properties"] = {
                        **{name: group[name][:] for name in PARTICLE_PROPERTIES},
                        "type_materials": json.loads(group.attrs.get("type_materials",
                                                                     "{}"))}
            if "walls" in old:
                layout["wall_names"] = tuple(json.loads(old["walls"].attrs["names"]))
            if "fields" in old:
                layout["field_shape"] = tuple(old["fields/rho"].shape[1:])
                layout["field_dtype"] = str(old["fields/rho"].dtype)
                layout["field_units"] = str(old["fields"].attrs["units"])
            extra = {"created_utc": attrs.get("created_utc", ""), "resumed_from_step": step_i,
                     "versions_before_resume_json": attrs.get("versions_json", "{}")}
            scene = json.loads(attrs["scene_json"]) if "scene_json" in attrs else None
            tmp = src.with_name(f".{src.name}.resume-{os.getpid()}.tmp")
            writer = cls(tmp, scene=scene, scene_toml=attrs.get("scene_toml"),
                         flush_interval_s=flush_interval_s, overwrite=True, versions=versions,
                         _extra_attrs=extra, **layout)
            try:
                for kind in ("particles", "walls", "fields"):
                    if kind not in old:
                        continue
                    steps = old[kind]["step"][:]
                    n = int(np.searchsorted(steps, step_i, side="right"))
                    group = writer._file[kind]
                    for name, ds in old[kind].items():
                        if kind == "particles" and name in PARTICLE_PROPERTIES:
                            continue  # per particle, written by the constructor
                        group[name].resize((n, *ds.shape[1:]))
                        for row in range(n):   # row by row: snapshots may be large
                            group[name][row] = ds[row]
                    writer._count[kind] = n
                    if n:
                        writer._last_step[kind] = int(steps[n - 1])
                writer.flush()
                os.replace(tmp, src)
            except BaseException:
                writer.close()
                tmp.unlink(missing_ok=True)
                raise
        writer.path = src
        return writer

    @staticmethod
    def _series(group: Any, rows: int) -> None:
        _units(group.create_dataset("step", shape=(0,), maxshape=(None,), dtype="i8",
                                    chunks=(rows,)), UNITS["step"])
        _units(group.create_dataset("time_s", shape=(0,), maxshape=(None,), dtype="f8",
                                    chunks=(rows,)), UNITS["time_s"])

    def _vector_names(self) -> tuple[str, ...]:
        """The (n, P, 3) per-record particle datasets of this writer."""
        base = ("position_m", "velocity_m_s", "hydro_force_n", "em_force_n")
        return base + SPIN_DATASETS if self.spin else base

    def _check_properties(self, props: Mapping[str, Any] | None
                          ) -> dict[str, Any] | None:
        """``particle_properties`` as arrays of shape (P,) (see the class docstring)."""
        if props is None:
            return None
        if not isinstance(props, Mapping):
            raise TypeError(f"particle_properties must be a mapping, got "
                            f"{type(props).__name__}")
        missing = [name for name in PARTICLE_PROPERTIES if name not in props]
        if missing:
            raise ValueError(f"particle_properties: missing {missing} (needs "
                             f"{list(PARTICLE_PROPERTIES)})")
        p = self.n_particles
        out: dict[str, Any] = {
            name: numeric_array(f"particle_properties[{name!r}]", props[name], (p,),
                                np.int64 if name == "type" else np.float64)
            for name in PARTICLE_PROPERTIES}
        types = props.get("type_materials", {})
        if not isinstance(types, Mapping):
            raise TypeError("particle_properties['type_materials'] must map type -> name")
        out["type_materials"] = {str(k): str(v) for k, v in types.items()}
        return out

    # -- appending
    def _open_check(self) -> None:
        if self._closed:
            raise ValueError(f"{self.path}: the writer is closed")

    def _next_row(self, kind: str, step: Any, time_s: Any) -> tuple[int, int, float]:
        self._open_check()
        step_i = integer("step", step, ge=0)
        t = real("time_s", time_s)
        last = self._last_step.get(kind)
        if last is not None and step_i <= last:
            raise ValueError(f"{kind}: step must increase, got {step_i} after {last}")
        return self._count[kind], step_i, t

    def _buffer(self, kind: str, step: int, t: float,
                arrays: Mapping[str, np.ndarray]) -> None:
        # copies: callers may pass views of buffers they update in place
        self._pending.setdefault(kind, []).append(
            (step, t, {k: np.array(v, copy=True) for k, v in arrays.items()}))

    def _write_pending(self) -> None:
        for kind, rows in self._pending.items():
            if not rows:
                continue
            group = self._file[kind]
            n0 = group["step"].shape[0]
            n1 = n0 + len(rows)
            group["step"].resize((n1,))
            group["time_s"].resize((n1,))
            group["step"][n0:n1] = np.array([r[0] for r in rows], dtype=np.int64)
            group["time_s"][n0:n1] = np.array([r[1] for r in rows], dtype=np.float64)
            for name in rows[0][2]:
                ds = group[name]
                ds.resize((n1, *ds.shape[1:]))
                ds[n0:n1] = np.stack([r[2][name] for r in rows])
            rows.clear()

    def _grow(self, group: Any, row: int, step: int, t: float,
              arrays: Mapping[str, np.ndarray]) -> None:
        group["step"].resize((row + 1,))
        group["time_s"].resize((row + 1,))
        for name, value in arrays.items():
            ds = group[name]
            ds.resize((row + 1, *ds.shape[1:]))
            ds[row] = value
        group["step"][row] = step
        group["time_s"][row] = t

    def append_particles(self, step: int, time_s: float, ids: Any, position_m: Any,
                         velocity_m_s: Any, hydro_force_n: Any, em_force_n: Any, *,
                         omega_rad_s: Any = None, hydro_torque_n_m: Any = None) -> None:
        """Append one particle record.

        Parameters
        ----------
        step, time_s
            Coupled step (increasing) and simulated time [s].
        ids
            Particle ids, shape ``(P,)``.
        position_m, velocity_m_s, hydro_force_n, em_force_n
            Shape ``(P, 3)``: centre [m], velocity [m/s], hydrodynamic force (Eq. 20)
            [N] and electromagnetic force (Eqs. 22-24) [N].
        omega_rad_s, hydro_torque_n_m
            Shape ``(P, 3)``: angular velocity [rad/s] and hydrodynamic torque (Eq. 21)
            [N m]; required with ``spin = True``, not allowed without.
        """
        if not self.n_particles:
            raise ValueError("this writer records no particles (n_particles = 0)")
        spin = {"omega_rad_s": omega_rad_s, "hydro_torque_n_m": hydro_torque_n_m}
        for name, value in spin.items():
            if self.spin and value is None:
                raise ValueError(f"{name} is required: this writer records spin")
            if not self.spin and value is not None:
                raise ValueError(f"{name} given, but this writer records no spin "
                                 "(H5Writer(..., spin=True))")
        _, step_i, t = self._next_row("particles", step, time_s)
        p = self.n_particles
        arrays = {"id": numeric_array("ids", ids, (p,), np.int64)}
        values = {"position_m": position_m, "velocity_m_s": velocity_m_s,
                  "hydro_force_n": hydro_force_n, "em_force_n": em_force_n, **spin}
        for name in self._vector_names():
            arrays[name] = numeric_array(name, values[name], (p, 3))
        self._buffer("particles", step_i, t, arrays)
        self._done("particles", step_i)

    def append_walls(self, step: int, time_s: float, forces_n: Mapping[str, Any]) -> None:
        """Append the force [N] on each wall, ``{name: (3,) array}``, every coupled step.

        The names must be exactly ``wall_names``.
        """
        if not self.wall_names:
            raise ValueError("this writer records no walls (wall_names is empty)")
        if not isinstance(forces_n, Mapping) or set(forces_n) != set(self.wall_names):
            given = sorted(forces_n) if isinstance(forces_n, Mapping) else type(forces_n)
            raise ValueError(f"forces_n must map exactly the walls {list(self.wall_names)}, "
                             f"got {given}")
        _, step_i, t = self._next_row("walls", step, time_s)
        arrays = {name: numeric_array(f"forces_n[{name!r}]", forces_n[name], (3,))
                  for name in self.wall_names}
        self._buffer("walls", step_i, t, arrays)
        self._done("walls", step_i)

    def append_fields(self, step: int, time_s: float, rho: Any, u: Any) -> None:
        """Append a fluid snapshot: ``rho[z, y, x]`` and ``u[d, z, y, x]``; always flushed."""
        if self.field_shape is None:
            raise ValueError("this writer records no fields (field_shape is None)")
        row, step_i, t = self._next_row("fields", step, time_s)
        arrays = {"rho": numeric_array("rho", rho, self.field_shape),
                  "u": numeric_array("u", u, (3, *self.field_shape))}
        self._grow(self._file["fields"], row, step_i, t, arrays)
        self._done("fields", step_i, force_flush=True)

    def _done(self, kind: str, step: int, force_flush: bool = False) -> None:
        self._count[kind] += 1
        self._last_step[kind] = step
        if force_flush or time.monotonic() - self._last_flush >= self.flush_interval_s:
            self.flush()

    @property
    def last_step(self) -> int | None:
        """Largest step written in any series (None before the first record)."""
        return max(self._last_step.values()) if self._last_step else None

    def flush(self) -> None:
        """Write everything buffered to disk (readers then see it)."""
        self._open_check()
        self._write_pending()
        self._file.flush()
        self._last_flush = time.monotonic()

    # -- status and closing
    def _set_status(self, status: str) -> None:
        self._open_check()
        self.status = status
        self._file.attrs["status"] = status
        self.flush()

    def mark_completed(self) -> None:
        """Set ``status = "completed"``."""
        self._set_status("completed")

    def mark_condition(self, status: str) -> None:
        """Set ``status`` to that of a run a stop condition ended, ``"condition met:
        <which> at step N"`` (:data:`coupling.run_summary.CONDITION_MET`)."""
        from coupling.run_summary import CONDITION_MET

        if not isinstance(status, str) or not status.startswith(CONDITION_MET + ":"):
            raise ValueError(f"status must start with {CONDITION_MET + ':'!r}, got {status!r}")
        self._set_status(status)

    def mark_stopped(self, reason: str, step: int | None = None) -> None:
        """Set ``status = "stopped: <reason> at step N"`` (N: ``step`` or the last step)."""
        if not isinstance(reason, str) or not reason.strip():
            raise ValueError(f"reason must be a non-empty string, got {reason!r}")
        at = self.last_step if step is None else integer("step", step, ge=0)
        self._set_status(f"stopped: {reason.strip()} at step {at if at is not None else 0}")

    def close(self) -> None:
        """Flush and close (idempotent); the status is left as it is."""
        if not self._closed:
            self._write_pending()
            self._file.flush()
            self._file.close()
            self._closed = True

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if not self._closed and self.status == "running":
            if exc_type is None:
                self.mark_completed()
            else:
                message = str(exc).splitlines()[0] if exc is not None and str(exc) else ""
                reason = f"{exc_type.__name__}: {message}" if message else exc_type.__name__
                # never let a failing status write mask the exception that stopped the run
                with contextlib.suppress(Exception):
                    self.mark_stopped(reason)
        if exc_type is None:
            self.close()
        else:
            with contextlib.suppress(Exception):
                self.close()


def open_results(path: str | os.PathLike[str]) -> Any:
    """Open a results file read-only as an SWMR reader (``h5py.File``; use ``with``).

    Works while a run is still writing it, after it completed, and after its writer was
    killed (see the module docstring).  Call ``.refresh()`` on a dataset to see records
    appended since it was opened.
    """
    import h5py

    return h5py.File(Path(path), "r", libver="latest", swmr=True)


