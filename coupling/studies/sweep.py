"""Parameter sweeps of independent coupled runs, through :mod:`dask.distributed`.

A sweep is a list of :class:`SweepPoint` s, each a complete scene (as the plain dict of
:meth:`coupling.scene.Scene.to_dict`) plus the name of an *analysis* function that turns the
run's ``results.h5`` into a few numbers.  :func:`run_sweep` runs them:

* by default on a :class:`dask.distributed.LocalCluster` of worker **processes**
  (``processes=True``, ``threads_per_worker=1``), or on an existing scheduler
  (``scheduler="tcp://host:port"``), or serially in this process (``serial=True``);
* every point runs in a **fresh Python subprocess** (``python -m coupling.studies.sweep``)
  started by the worker, so a LIGGGHTS fatal error -- any LIGGGHTS ``ERROR`` calls ``exit(1)``
  or ``MPI_Abort`` in the library, with no Python exception to catch -- ends only that
  subprocess and is recorded as that point's failure; the worker and the sweep go on;
* each finished point is written at once to ``OUT/points/<key>.json`` (atomic rename), so an
  interrupted sweep, started again with the same points, reuses the finished ones (matched by
  a hash of the point) and computes only the rest (and, by default, the ``failed`` ones);
* progress is a tqdm bar over the futures as they complete.

A point ends in one of four states (:data:`STATUSES`):

``ok``        the run completed and the analysis returned its measures;
``refused``   the scene was refused before anything ran: the pre-flight checks of
              :mod:`coupling.scene` (:class:`~coupling.scene.SceneError`, e.g. lattice Mach
              too high) or the driver (a ``ValueError``, e.g. a domain it cannot run yet);
``unstable``  the run's health guard stopped it (:class:`~coupling.driver.SimulationError`);
``failed``    anything else: the subprocess died (e.g. a LIGGGHTS ``ERROR``), timed out, or
              the analysis raised.

The message of a refused/unstable/failed point is kept in its record; a sweep never raises
because of one point.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import hashlib
import importlib
import json
import math
import os
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lbm.arguments import integer, real

__all__ = [
    "STATUSES",
    "SweepPoint",
    "load_point_record",
    "point_hash",
    "run_point",
    "run_sweep",
    "write_sweep_csv",
]

#: Final states of a point (see the module docstring).
STATUSES = ("ok", "refused", "unstable", "failed")

_KEY_CHARS = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-.+=")
_STDERR_TAIL = 2000


@dataclass(frozen=True)
class SweepPoint:
    """One independent run of a sweep.

    Attributes
    ----------
    key : unique, file-name-safe name of the point (letters, digits, ``_-.+=``), e.g.
        ``"single_q1e-15_E1e+09_f50"``; the record is ``OUT/points/<key>.json``.
    scene : the scene as plain nested dicts (``Scene.to_dict()``), validated in the
        subprocess (a :class:`~coupling.scene.SceneError` there makes the point ``refused``).
    analysis : ``"module:function"`` called in the subprocess as
        ``function(scene, results_h5_path) -> dict`` after a completed run; its dict (plain
        JSON values) becomes the record's ``measures``.
    params : labels of the point (e.g. ``{"charge_c": 1e-15, "field_n_c": 1e9}``), copied
        into the record for tables and plots.
    """

    key: str
    scene: Mapping[str, Any]
    analysis: str
    params: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.key, str) or not self.key or not set(self.key) <= _KEY_CHARS:
            raise ValueError(f"SweepPoint.key must be a non-empty string of letters, digits and "
                             f"'_-.+=', got {self.key!r}")
        if not isinstance(self.scene, Mapping):
            raise TypeError(f"SweepPoint.scene must be a dict (Scene.to_dict()), got "
                            f"{type(self.scene).__name__}")
        if not isinstance(self.analysis, str) or self.analysis.count(":") != 1:
            raise ValueError(f"SweepPoint.analysis must be 'module:function', got "
                             f"{self.analysis!r}")
        if not isinstance(self.params, Mapping):
            raise TypeError(f"SweepPoint.params must be a dict, got "
                            f"{type(self.params).__name__}")

    def to_dict(self) -> dict[str, Any]:
        """Plain-value dict (JSON-ready)."""
        return {"key": self.key, "scene": dict(self.scene), "analysis": self.analysis,
                "params": dict(self.params)}


#: The name each study analysis carries inside a point's hash.  A hash identifies what a
#: point computes, not where its code lives, so it names the analysis by this registered name
#: and stays the same when the implementing module moves (cached records keep resuming).
ANALYSIS_HASH_NAMES: dict[str, str] = {
    "coupling.studies.reproduce.measures:oscillation_measures":
        "coupling.reproduce:oscillation_measures",
    "coupling.studies.reproduce.measures:wall_measures": "coupling.reproduce:wall_measures",
}


#: Scene keys (section, key) a point's hash leaves out: when a run writes checkpoints
#: changes none of its records, so it is not part of what the point computes.
HASH_FREE_SCENE_KEYS = (("output", "checkpoint_every_s"),)


def point_hash(point: SweepPoint) -> str:
    """SHA-256 of the point's canonical JSON: a finished record is reused only if it matches.

    The analysis enters under its :data:`ANALYSIS_HASH_NAMES` name where it has one; the
    scene without :data:`HASH_FREE_SCENE_KEYS`.
    """
    d = point.to_dict()
    d["analysis"] = ANALYSIS_HASH_NAMES.get(d["analysis"], d["analysis"])
    for section, key in HASH_FREE_SCENE_KEYS:
        if isinstance(d["scene"].get(section), Mapping):
            d["scene"][section] = {k: v for k, v in d["scene"][section].items() if k != key}
    text = json.dumps(d, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


# --------------------------------------------------------------------------- one point


def _resolve(spec: str) -> Callable[..., Any]:
    module, _, name = spec.partition(":")
    return getattr(importlib.import_module(module), name)


def _execute(point: Mapping[str, Any], work_dir: Path) -> dict[str, Any]:
    """Run one point in this process (the subprocess side); returns status/message/measures."""
    from coupling.driver import CoupledSimulation, SimulationError
    from coupling.scene import SceneError, scene_from_dict

    try:
        scene = scene_from_dict(point["scene"], source=f"sweep point {point['key']!r}")
    except SceneError as exc:
        return {"status": "refused", "message": str(exc), "measures": {}}
    try:
        sim = CoupledSimulation(scene, work_dir, progress=False)
    except ValueError as exc:
        return {"status": "refused", "message": str(exc), "measures": {}}
    with sim:
        try:
            summary = sim.run()
        except SimulationError as exc:
            return {"status": "unstable", "message": str(exc), "measures": {},
                    "step": exc.step}
    try:
        measures = _resolve(point["analysis"])(scene, Path(summary.outputs["hdf5"]))
    except Exception as exc:  # noqa: BLE001 - any analysis error is this point's failure
        return {"status": "failed", "message": f"analysis {point['analysis']}: "
                f"{type(exc).__name__}: {exc}", "measures": {}}
    return {"status": "ok", "message": "", "measures": measures,
            "steps": summary.steps, "run_wall_s": summary.wall_s}


def run_point(point: SweepPoint, *, timeout_s: float | None = None,
              keep_dir: str | os.PathLike[str] | None = None,
              concurrent_runs: int = 1) -> dict[str, Any]:
    """Run one point in a fresh Python subprocess and return its record (never raises for
    the point's own failures).

    Parameters
    ----------
    point : the point.
    timeout_s : wall-clock limit of the subprocess [s]; None: none.  Past it the point is
        ``failed``.
    keep_dir : folder for the run's files (``results.h5``, LIGGGHTS log); None: a temporary
        folder removed afterwards (workers of a remote cluster need no shared disk).
    concurrent_runs : how many points run at once on this machine; the subprocess gets
        ``1 / concurrent_runs`` of its cores as numba threads
        (:func:`lbm.threadlayer.child_environment`).

    Returns
    -------
    dict
        ``key``, ``params``, ``hash``, ``status`` (one of :data:`STATUSES`), ``message``,
        ``measures`` (the analysis' dict; empty unless ``ok``), ``wall_s`` (seconds the
        subprocess took) and ``cpu_s`` (its CPU seconds, user + system: on a shared machine
        the honest measure of its cost).
    """
    if not isinstance(point, SweepPoint):
        raise TypeError(f"point must be a SweepPoint, got {type(point).__name__}")
    if timeout_s is not None:
        real("timeout_s", timeout_s, gt=0, allow_inf=True)
    from lbm.threadlayer import child_environment

    env = child_environment(concurrent_runs)  # raises for a bad concurrent_runs
    env.setdefault("PYTHONHASHSEED", "0")
    t0 = time.perf_counter()
    cpu0 = _children_cpu_s()
    with contextlib.ExitStack() as stack:
        if keep_dir is None:
            base = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="emlbdem_pt_")))
        else:
            base = Path(keep_dir)
            base.mkdir(parents=True, exist_ok=True)
        spec_path = base / "point.json"
        out_path = base / "outcome.json"
        spec_path.write_text(json.dumps(point.to_dict(), default=repr))
        cmd = [sys.executable, "-m", "coupling.studies.sweep", str(spec_path), str(out_path),
               str(base / "run")]
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s,
                                  env=env, check=False)
        except subprocess.TimeoutExpired:
            outcome = {"status": "failed", "message": f"timed out after {timeout_s} s",
                       "measures": {}}
        else:
            if out_path.is_file():
                outcome = json.loads(out_path.read_text())
            else:
                tail = (proc.stderr or "")[-_STDERR_TAIL:].strip()
                outcome = {"status": "failed", "measures": {},
                           "message": f"subprocess exited with status {proc.returncode} "
                                      f"without a result (e.g. a LIGGGHTS ERROR): {tail}"}
    record = {"key": point.key, "params": dict(point.params), "hash": point_hash(point)}
    record.update(outcome)
    record["wall_s"] = time.perf_counter() - t0
    record["cpu_s"] = _children_cpu_s() - cpu0
    return record


def _children_cpu_s() -> float:
    """User + system CPU seconds of the finished child processes of this process."""
    import resource

    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _child_main(argv: Sequence[str]) -> int:
    """``python -m coupling.studies.sweep POINT.json OUTCOME.json RUN_DIR``: the subprocess side."""
    parser = argparse.ArgumentParser(prog="python -m coupling.studies.sweep",
                                     description="run one sweep point (internal)")
    parser.add_argument("point")
    parser.add_argument("outcome")
    parser.add_argument("run_dir")
    args = parser.parse_args(argv)
    point = json.loads(Path(args.point).read_text())
    try:
        outcome = _execute(point, Path(args.run_dir))
    except Exception as exc:  # noqa: BLE001 - reported as this point's failure
        outcome = {"status": "failed", "measures": {},
                   "message": f"{type(exc).__name__}: {exc}\n{traceback.format_exc()[-1500:]}"}
    tmp = Path(args.outcome).with_suffix(".tmp")
    tmp.write_text(json.dumps(outcome, default=_json_default))
    tmp.replace(args.outcome)
    return 0


def _json_default(value: Any) -> Any:
    import numpy as np

    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return repr(value)


# --------------------------------------------------------------------------- records


def _record_path(out_dir: Path, key: str) -> Path:
    return out_dir / "points" / f"{key}.json"


def load_point_record(out_dir: str | os.PathLike[str], point: SweepPoint, *,
                      accept_failed: bool = True) -> dict[str, Any] | None:
    """The finished record of ``point`` in ``out_dir``, or None if absent or stale (its hash
    differs: the point changed since) or unreadable, or ``failed`` and not
    ``accept_failed``."""
    path = _record_path(Path(out_dir), point.key)
    if not path.is_file():
        return None
    try:
        record = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    if record.get("hash") != point_hash(point) or record.get("status") not in STATUSES:
        return None
    if record["status"] == "failed" and not accept_failed:
        return None
    return record


def _write_record(out_dir: Path, record: Mapping[str, Any]) -> None:
    path = _record_path(out_dir, str(record["key"]))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(record, indent=1, default=_json_default) + "\n")
    tmp.replace(path)


def _scalar_columns(records: Sequence[Mapping[str, Any]], group: str) -> list[str]:
    names: list[str] = []
    for r in records:
        for k, v in r.get(group, {}).items():
            if k not in names and (v is None or isinstance(v, int | float | str | bool)):
                names.append(k)
    return names


def write_sweep_csv(records: Sequence[Mapping[str, Any]], path: str | os.PathLike[str]) -> Path:
    """One CSV row per record: key, status, the scalar params and measures, wall time, message.

    Non-scalar measures (e.g. time series kept for plots) stay in the JSON records only.
    """
    out = Path(path)
    params = _scalar_columns(records, "params")
    measures = _scalar_columns(records, "measures")
    with out.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["key", "status", *params, *measures, "wall_s", "cpu_s",
                         "message"])
        for r in records:
            row: list[Any] = [r["key"], r["status"]]
            row += [r.get("params", {}).get(k, "") for k in params]
            for k in measures:
                v = r.get("measures", {}).get(k, "")
                row.append(repr(v) if isinstance(v, float) and math.isfinite(v) else v)
            row += [f"{r.get('wall_s', float('nan')):.3f}", f"{r.get('cpu_s', float('nan')):.3f}",
                    " ".join(str(r.get("message", "")).split())[:300]]
            writer.writerow(row)
    return out


# --------------------------------------------------------------------------- the sweep


def run_sweep(points: Sequence[SweepPoint], out_dir: str | os.PathLike[str], *,
              scheduler: str | None = None, workers: int = 2, serial: bool = False,
              progress: bool = True, timeout_s: float | None = None,
              retry_failed: bool = True, desc: str = "sweep") -> list[dict[str, Any]]:
    """Run every point (reusing finished records in ``out_dir``) and return the records.

    Parameters
    ----------
    points : the points; keys must be unique.
    out_dir : folder of the records (``OUT/points/<key>.json``), created.
    scheduler : address of a running dask scheduler (``"tcp://host:port"``); None: start a
        :class:`~dask.distributed.LocalCluster` of ``workers`` single-threaded worker
        processes for this sweep.
    workers : worker processes of the local cluster, >= 1 (ignored with ``scheduler``).
    serial : run the points one after the other in this process (each still in its own
        subprocess); no dask.
    progress : show a tqdm bar over the points as they finish.
    timeout_s : per-point wall-clock limit [s] (see :func:`run_point`).
    retry_failed : run again the points whose stored record is ``failed`` (a failure may be
        transient: a killed worker, a timeout on a loaded machine); ``ok``, ``refused`` and
        ``unstable`` records are deterministic outcomes and always reused.
    desc : label of the progress bar.

    Returns
    -------
    list of dict
        The records, in the order of ``points``.

    Raises
    ------
    ValueError, TypeError
        For bad arguments (duplicate keys, a scheduler address that is not ``tcp://``/
        ``tls://``/``inproc://``, ``workers < 1``), before anything runs.
    """
    pts = list(points)
    for p in pts:
        if not isinstance(p, SweepPoint):
            raise TypeError(f"points must be SweepPoint objects, got {type(p).__name__}")
    keys = [p.key for p in pts]
    dup = sorted({k for k in keys if keys.count(k) > 1})
    if dup:
        raise ValueError(f"points: keys must be unique, repeated: {dup}")
    if scheduler is not None and (not isinstance(scheduler, str) or not scheduler.startswith(
            ("tcp://", "tls://", "inproc://", "ucx://"))):
        raise ValueError(f"scheduler must be an address like 'tcp://host:8786', got "
                         f"{scheduler!r}")
    integer("workers", workers, ge=1)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    records: dict[str, dict[str, Any]] = {}
    todo: list[SweepPoint] = []
    for p in pts:
        rec = load_point_record(out, p, accept_failed=not retry_failed)
        if rec is None:
            todo.append(p)
        else:
            records[p.key] = rec

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(pts), initial=len(pts) - len(todo), desc=desc, unit="point",
                   dynamic_ncols=True)

    def finish(rec: dict[str, Any]) -> None:
        _write_record(out, rec)
        records[rec["key"]] = rec
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(f"{rec['key']}: {rec['status']}")

    try:
        if todo and serial:
            for p in todo:
                finish(run_point(p, timeout_s=timeout_s))
        elif todo:
            _run_dask(todo, finish, scheduler, workers, timeout_s)
    finally:
        if bar is not None:
            bar.close()
    return [records[k] for k in keys]


def _run_dask(todo: Sequence[SweepPoint], finish: Callable[[dict[str, Any]], None],
              scheduler: str | None, workers: int, timeout_s: float | None) -> None:
    from dask.distributed import Client, LocalCluster, as_completed

    with contextlib.ExitStack() as stack:
        if scheduler is None:
            cluster = stack.enter_context(LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True,
                dashboard_address=None, memory_limit=0))
            client = stack.enter_context(Client(cluster))
            concurrent_runs = workers  # the points share this machine's cores
        else:
            client = stack.enter_context(Client(scheduler))
            concurrent_runs = 1  # remote workers run on their own machines
        futures = {client.submit(run_point, p, timeout_s=timeout_s,
                                 concurrent_runs=concurrent_runs,
                                 pure=False,
                                 key=f"emlbdem-point-{p.key}-{point_hash(p)[:12]}"): p
                   for p in todo}
        for fut in as_completed(futures):
            p = futures[fut]
            try:
                rec = fut.result()
            except Exception as exc:  # noqa: BLE001 - a lost worker is this point's failure
                rec = {"key": p.key, "params": dict(p.params), "hash": point_hash(p),
                       "status": "failed", "measures": {}, "wall_s": float("nan"),
                       "cpu_s": float("nan"),
                       "message": f"worker error: {type(exc).__name__}: {exc}"}
            finish(rec)


if __name__ == "__main__":
    raise SystemExit(_child_main(sys.argv[1:]))
