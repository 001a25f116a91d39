"""Checkpoints of a run's state: ``.npz`` files written atomically.

:func:`write_checkpoint` writes to a temporary name in the target folder, fsyncs and
renames it into place (:func:`coupling.lifecycle.atomic_write`), so a checkpoint on disk
is always complete; :func:`read_checkpoint` reads one back as a :class:`Checkpoint`.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from coupling.lifecycle import atomic_write
from coupling.output.hdf5 import FORMAT_VERSION
from lbm.arguments import integer, real

_CKPT_META = "__emlbdem_checkpoint__"


@dataclass(frozen=True)
class Checkpoint:
    """A checkpoint read back by :func:`read_checkpoint`."""

    step: int
    """Coupled step the state belongs to."""
    time_s: float
    """Simulated time [s]."""
    arrays: dict[str, np.ndarray]
    """The state arrays by name."""
    meta: dict[str, Any]
    """JSON metadata given at writing (e.g. the scene), {} if none."""


def write_checkpoint(path: str | os.PathLike[str], state: Mapping[str, Any], step: int,
                     time_s: float, *, meta: Mapping[str, Any] | None = None) -> Path:
    """Write ``state`` atomically: to a temporary file in the same folder, fsync, rename.

    Parameters
    ----------
    path
        Target file; ``.npz`` is appended if missing.
    state
        Arrays by name (e.g. ``{"f": f, "x": positions}``); names must be identifiers.
    step, time_s
        Coupled step (>= 0) and simulated time [s].
    meta
        JSON-serialisable metadata (e.g. the scene dict).

    Returns
    -------
    Path
        The file written.
    """
    step_i = integer("step", step, ge=0)
    t = real("time_s", time_s)
    if not isinstance(state, Mapping) or not state:
        raise ValueError("state must be a non-empty mapping of name -> array")
    arrays: dict[str, np.ndarray] = {}
    for name, value in state.items():
        if not isinstance(name, str) or not name.isidentifier() or name.startswith("__"):
            raise ValueError(f"state names must be identifiers not starting with '__', "
                             f"got {name!r}")
        arr = np.asarray(value)
        if arr.dtype.kind not in "biufc":
            raise TypeError(f"state[{name!r}] must be numeric, got dtype {arr.dtype}")
        arrays[name] = arr
    header = {"step": step_i, "time_s": t, "format_version": FORMAT_VERSION,
              "meta": dict(meta) if meta is not None else {}}
    try:
        header_text = json.dumps(header)
    except (TypeError, ValueError) as err:
        raise TypeError(f"meta must be JSON-serialisable: {err}") from None
    target = Path(path)
    if target.suffix != ".npz":
        target = target.with_name(target.name + ".npz")
    return atomic_write(target, lambda fh: np.savez(fh, **arrays,
                                                     **{_CKPT_META: np.array(header_text)}))


def read_checkpoint(path: str | os.PathLike[str]) -> Checkpoint:
    """Read a checkpoint written by :func:`write_checkpoint`.

    Raises
    ------
    ValueError
        If the file is not an emlbdem checkpoint.
    """
    with np.load(Path(path), allow_pickle=False) as data:
        if _CKPT_META not in data.files:
            raise ValueError(f"{path} is not an emlbdem checkpoint (no {_CKPT_META} entry)")
        header = json.loads(str(data[_CKPT_META][()]))
        arrays = {k: data[k] for k in data.files if k != _CKPT_META}
    return Checkpoint(step=int(header["step"]), time_s=float(header["time_s"]),
                      arrays=arrays, meta=header.get("meta", {}))

