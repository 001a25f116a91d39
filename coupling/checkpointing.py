"""Checkpoints of a coupled run: when they are written, what they hold, how a run resumes.

When
    :class:`CheckpointSchedule`: every ``output.checkpoint_interval`` coupled steps and
    every ``output.checkpoint_every_s`` seconds of wall-clock time (default 600), each
    off at 0; with either on, also when the run ends, is stopped by SIGINT/SIGTERM, or
    stops because its state went bad (then the last good state, :data:`LAST_GOOD_NAME`).

What (``OUT/checkpoint.npz``, :func:`coupling.output.write_checkpoint`, atomic)
    Everything the next coupled step depends on: the fluid populations and step count;
    every array and counter of the IMB coupling (footprints, covered-node tables and the
    reference positions of the footprints, so that re-maps happen at the same steps and
    sums run in the same order); the hydrodynamic and electromagnetic forces carried
    between steps; LIGGGHTS' state in its own restart file ``liggghts-<step>.restart``
    next to it (contact history included) plus the force state the file lacks
    (:mod:`coupling.liggghts.restart`).  The header holds the scene (:func:`scene_identity`),
    its SHA-256 and the code version.  The restart file is written first under a name of
    its own, then ``checkpoint.npz`` naming it (with its size and SHA-256) replaces the old
    one, then older restart files are deleted: a kill at any moment leaves a complete,
    matching pair.  The HDF5 file is flushed before, so its records reach the
    checkpoint's step.

How a run resumes
    :func:`read_for_resume` refuses a checkpoint of another scene (naming the keys that
    differ, :func:`scene_differences`), :func:`restore` puts the state back into a
    :class:`coupling.driver.CoupledSimulation` whose DEM was built from the restart file.
    The resumed run reproduces the run that wrote the checkpoint bit for bit.  A
    checkpoint rebuilds LIGGGHTS' neighbour lists (:mod:`coupling.liggghts.restart`): where
    particles touch, runs whose checkpoints fall on different steps agree to round-off
    only; ``checkpoint_interval`` without ``checkpoint_every_s`` makes that schedule
    independent of the wall clock.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import subprocess
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from coupling.output import Checkpoint, read_checkpoint, write_checkpoint

#: The checkpoint file in a run folder.
CHECKPOINT_NAME = "checkpoint.npz"
#: The last good state written when a run stops on a bad state (for inspection).
LAST_GOOD_NAME = "last_good_state.npz"
#: Name of the LIGGGHTS restart file of the checkpoint at a step.
RESTART_GLOB = "liggghts-*.restart"
#: Kind of checkpoint this module writes (its header ``meta.kind``).
KIND = "emlbdem-run-checkpoint"
#: Scene keys a resumed run may change: they decide when it ends, when it writes
#: checkpoints and how it is described, not its state.
RESUME_FREE_KEYS = ("description", "run", "output.checkpoint_interval",
                    "output.checkpoint_every_s")


class ResumeError(ValueError):
    """A checkpoint cannot be resumed by this scene or from this folder."""


def restart_name(step: int) -> str:
    """File name of the LIGGGHTS restart file of the checkpoint at ``step``."""
    return f"liggghts-{int(step):010d}.restart"


# --------------------------------------------------------------------------- identity

def scene_identity(scene: Any) -> dict[str, Any]:
    """The scene as a dict without :data:`RESUME_FREE_KEYS` (a Scene or its to_dict())."""
    d = copy.deepcopy(scene.to_dict() if hasattr(scene, "to_dict") else dict(scene))
    for key in RESUME_FREE_KEYS:
        *parents, last = key.split(".")
        node = d
        for part in parents:
            node = node.get(part, {}) if isinstance(node, dict) else {}
        if isinstance(node, dict):
            node.pop(last, None)
    return d


def scene_sha256(identity: Mapping[str, Any]) -> str:
    """SHA-256 of the canonical JSON of :func:`scene_identity`."""
    text = json.dumps(identity, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def scene_differences(old: Any, new: Any, path: str = "") -> list[str]:
    """Dotted key paths (``fields.electric.amplitude_n_c``, ``particles[0].charge_c``)
    where two scene dicts differ, each with both values."""
    if isinstance(old, dict) and isinstance(new, dict):
        out: list[str] = []
        for key in sorted(set(old) | set(new)):
            sub = f"{path}.{key}" if path else str(key)
            if key not in old:
                out.append(f"{sub} (only in the scene: {new[key]!r})")
            elif key not in new:
                out.append(f"{sub} (only in the checkpoint: {old[key]!r})")
            else:
                out += scene_differences(old[key], new[key], sub)
        return out
    if (isinstance(old, list) and isinstance(new, list) and len(old) == len(new)
            and any(isinstance(v, dict) for v in old)):
        out = []
        for i, (a, b) in enumerate(zip(old, new, strict=True)):
            out += scene_differences(a, b, f"{path}[{i}]")
        return out
    if old != new:
        return [f"{path or '<scene>'} (checkpoint {old!r}, scene {new!r})"]
    return []


def code_version() -> dict[str, str]:
    """emlbdem's version, its git commit when run from a checkout, and the versions of
    the libraries (:func:`coupling.output.software_versions`)."""
    from coupling import __version__
    from coupling.output import software_versions

    out = {"emlbdem": __version__}
    here = Path(__file__).resolve().parent
    try:
        res = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"],
                             capture_output=True, text=True, timeout=5, check=False)
        if res.returncode == 0 and res.stdout.strip():
            out["git_commit"] = res.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    out.update({f"lib_{k}": v for k, v in software_versions().items() if k != "emlbdem"})
    return out


# --------------------------------------------------------------------------- schedule

class CheckpointSchedule:
    """When a run writes checkpoints (see the module docstring).

    Parameters
    ----------
    interval_steps : coupled steps between checkpoints; 0: none by step count.
    every_s : wall-clock seconds between checkpoints; 0: none by time.
    """

    def __init__(self, interval_steps: int, every_s: float) -> None:
        self.interval_steps = int(interval_steps)
        self.every_s = float(every_s)
        self._last = time.monotonic()

    @property
    def enabled(self) -> bool:
        """Whether the run writes checkpoints at all."""
        return self.interval_steps > 0 or self.every_s > 0.0

    def due(self, step: int) -> bool:
        """Whether a checkpoint is due after coupled step ``step``."""
        if self.interval_steps and step % self.interval_steps == 0:
            return True
        return self.every_s > 0.0 and time.monotonic() - self._last >= self.every_s

    def written(self) -> None:
        """A checkpoint was just written: the wall-clock interval starts again."""
        self._last = time.monotonic()


# --------------------------------------------------------------------------- object state

def _state_attributes(obj: Any) -> dict[str, Any]:
    return {k: v for k, v in vars(obj).items()
            if isinstance(v, np.ndarray) or (isinstance(v, int | float | np.number)
                                              and not isinstance(v, bool))}


def object_state(obj: Any, prefix: str) -> dict[str, np.ndarray]:
    """Every array and number attribute of ``obj`` as ``{prefix + name: array}``."""
    return {prefix + k: np.array(v, copy=True) for k, v in _state_attributes(obj).items()}


def load_object_state(obj: Any, arrays: Mapping[str, np.ndarray], prefix: str) -> None:
    """Set the attributes :func:`object_state` saved: arrays in place where shape and
    type match (views of them stay valid), else replaced; numbers by value.

    Raises
    ------
    ResumeError
        An attribute of ``obj`` is missing from ``arrays`` (another code version).
    """
    current = _state_attributes(obj)
    missing = [k for k in current if prefix + k not in arrays]
    if missing:
        raise ResumeError(f"checkpoint lacks {type(obj).__name__} state "
                          f"{', '.join(sorted(missing))} (written by another code version?)")
    for name, now in current.items():
        saved = arrays[prefix + name]
        if isinstance(now, np.ndarray):
            if now.shape == saved.shape and now.dtype == saved.dtype:
                now[...] = saved
            else:
                setattr(obj, name, np.array(saved, dtype=saved.dtype, copy=True))
        else:
            setattr(obj, name, type(now)(saved[()]))


# --------------------------------------------------------------------------- write / read

def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write(sim: Any) -> tuple[Path, int]:
    """Write the checkpoint of ``sim`` at its current step (see the module docstring).

    Returns
    -------
    (path, bytes)
        ``checkpoint.npz`` and the size of it and its restart file together.
    """
    out = Path(sim.out_dir)
    step = int(sim.step)
    arrays: dict[str, np.ndarray] = {}
    meta: dict[str, Any] = {"kind": KIND}
    identity = scene_identity(sim.scene)
    meta.update(scene=identity, scene_sha256=scene_sha256(identity), code=code_version())
    restart = None
    if sim.dem is not None:
        restart = out / restart_name(step)
        forces = sim.dem.write_restart(restart)
        arrays.update({f"dem_{k}": v for k, v in forces.items()})
        pos, vel, om = sim._dem_state()
        arrays.update(dem_positions_m=pos, dem_velocities_m_s=vel, dem_omega_rad_s=om)
        meta["liggghts_restart"] = {"file": restart.name, "bytes": restart.stat().st_size,
                                    "sha256": _sha256_file(restart)}
    if sim.fluid is not None:
        time_step, f = sim.fluid.get_state()
        arrays.update(fluid_f=f, fluid_time_step=np.array(time_step))
    if sim.imb is not None:
        arrays.update(object_state(sim.imb, "imb_"))
    inner = getattr(sim, "_inner", None)  # coupling.forces.InnerFluid, when on
    if inner is not None:
        arrays.update(object_state(inner, "inner_"))
    walls = getattr(sim, "_walls", None)  # coupling.dem_only.WallRecorder, DEM-only
    if walls is not None:
        arrays.update(walls.state())
    arrays.update(hydro_force_n=sim._hydro_force, hydro_torque_nm=sim._hydro_torque,
                  em_force_n=sim._em_force, em_force_time_s=np.array(sim._em_force_time))
    path = write_checkpoint(out / CHECKPOINT_NAME, arrays, step, step * sim.step_dt_s,
                            meta=meta)
    for old in out.glob(RESTART_GLOB):
        if restart is None or old.name != restart.name:
            old.unlink(missing_ok=True)
    size = path.stat().st_size + (restart.stat().st_size if restart is not None else 0)
    return path, size


def write_last_good(out_dir: Path, arrays: Mapping[str, np.ndarray], step: int,
                    step_dt_s: float) -> Path:
    """The last good state of a run that stopped on a bad state (for inspection; not
    resumable: LIGGGHTS' state of that step is gone)."""
    return write_checkpoint(Path(out_dir) / LAST_GOOD_NAME, arrays, step, step * step_dt_s,
                            meta={"kind": "emlbdem-last-good-state"})


def read_for_resume(out_dir: str | Path, scene: Any) -> Checkpoint:
    """Read ``OUT/checkpoint.npz`` and check it can be resumed by ``scene``.

    Raises
    ------
    ResumeError
        No checkpoint, one of another kind or scene (the message names the keys that
        differ), a missing or changed restart file, or a checkpoint past the scene's end.
    """
    out = Path(out_dir)
    path = out / CHECKPOINT_NAME
    if not path.is_file():
        raise ResumeError(f"--resume needs {path}, which does not exist")
    try:
        ck = read_checkpoint(path)
    except (OSError, ValueError, KeyError) as exc:
        raise ResumeError(f"{path} cannot be read as a checkpoint: {exc}") from None
    if ck.meta.get("kind") != KIND:
        raise ResumeError(f"{path} is not a resumable run checkpoint (it has no scene "
                          "identity; written by an older emlbdem?)")
    identity = scene_identity(scene)
    if ck.meta.get("scene_sha256") != scene_sha256(identity):
        diffs = scene_differences(ck.meta.get("scene", {}), identity)
        raise ResumeError(f"{path} was written for another scene; keys that differ: "
                          + "; ".join(diffs or ["(the scene hash)"]))
    info = ck.meta.get("liggghts_restart")
    if info is not None:
        restart = out / info["file"]
        if not restart.is_file():
            raise ResumeError(f"{path} needs the LIGGGHTS restart file {restart}, which "
                              "does not exist")
        if restart.stat().st_size != info["bytes"] or _sha256_file(restart) != info["sha256"]:
            raise ResumeError(f"the LIGGGHTS restart file {restart} is not the one {path} "
                              "was written with")
    n_steps = scene.derived.n_steps
    if ck.step > n_steps:
        raise ResumeError(f"{path} is at step {ck.step}, past the scene's end at step "
                          f"{n_steps}")
    return ck


def restart_file(out_dir: str | Path, ck: Checkpoint) -> Path | None:
    """The LIGGGHTS restart file of a checkpoint read by :func:`read_for_resume`."""
    info = ck.meta.get("liggghts_restart")
    return None if info is None else Path(out_dir) / info["file"]


def restore(sim: Any, ck: Checkpoint) -> None:
    """Put a checkpoint's state into ``sim``, built with its DEM from the restart file.

    Raises
    ------
    ResumeError
        The arrays do not fit the built simulation, or LIGGGHTS read another state.
    """
    a = ck.arrays
    if sim.fluid is not None:
        f = a.get("fluid_f")
        if f is None or f.shape != sim.fluid.populations().shape:
            raise ResumeError("the checkpoint holds no fluid state of this lattice")
        sim.fluid.set_state((int(a["fluid_time_step"]), f))
    if sim.imb is not None:
        load_object_state(sim.imb, a, "imb_")
    inner = getattr(sim, "_inner", None)
    if inner is not None:
        load_object_state(inner, a, "inner_")
    if sim.dem is not None:
        pos, vel, om = sim._dem_state()
        for name, now in (("dem_positions_m", pos), ("dem_velocities_m_s", vel),
                          ("dem_omega_rad_s", om)):
            if name not in a or not np.array_equal(a[name], now):
                raise ResumeError(f"LIGGGHTS read another state from its restart file "
                                  f"than the checkpoint holds ({name})")
        from coupling.liggghts.restart import FORCE_STATE, SAMPLING_STATE

        sim.dem.resume_forces({k: a[f"dem_{k}"] for k in FORCE_STATE + SAMPLING_STATE
                               if f"dem_{k}" in a})
        if "walls_steps" in a:  # a DEM-only run's wall sums since its last record
            from coupling.dem_only import WallRecorder

            sim._walls = WallRecorder(sim.dem)
            try:
                sim._walls.load_state(a)
            except ValueError as exc:
                raise ResumeError(str(exc)) from None
    sim._hydro_force = np.array(a["hydro_force_n"], copy=True)
    sim._hydro_torque = np.array(a["hydro_torque_nm"], copy=True)
    sim._em_force = np.array(a["em_force_n"], copy=True)
    t = float(a["em_force_time_s"])
    sim._em_force_time = t if math.isfinite(t) else -math.inf
    sim.step = int(ck.step)


# --------------------------------------------------------------------------- driver side

def resume(sim: Any, checkpoint: str | Path) -> None:
    """Build ``sim`` from the checkpoint of a run folder (or its ``checkpoint.npz``):
    LIGGGHTS read from the restart file, then :func:`restore`.

    Raises
    ------
    ResumeError
        See :func:`read_for_resume`; also a missing ``results.h5`` (its records before
        the checkpoint would be lost) or parts built already.
    """
    path = Path(checkpoint)
    folder = path.parent if path.name == CHECKPOINT_NAME else path
    if sim.active_parts:
        raise ResumeError("restore() must come before build(): LIGGGHTS is built from the "
                          "checkpoint's restart file")
    ck = read_for_resume(folder, sim.scene)
    results = Path(sim.out_dir) / "results.h5"
    if not results.is_file():
        raise ResumeError(f"{results} does not exist: the records before step {ck.step} "
                          "are lost (start afresh with --overwrite)")
    restart = restart_file(folder, ck)
    cleanup = None
    if restart is not None:
        from coupling.liggghts.restart import restart_variables

        sim._restart_variables, cleanup = restart_variables(restart)
    try:
        sim.build()
    finally:
        sim._restart_variables = {}
        if cleanup is not None:
            cleanup.unlink(missing_ok=True)
    restore(sim, ck)


def expected_records(sim: Any) -> dict[str, int]:
    """The last record of each kind a results file must hold at ``sim``'s step: the
    initial state at step 0, then particles and fields every ``output.*_interval`` steps;
    walls after every step with a fluid, with the particle records without one
    (:mod:`coupling.dem_only`)."""
    n, out = int(sim.step), sim.scene.output
    expect = {}
    if sim.dem is not None and sim.dem.walls:
        last = n if sim.fluid is not None else n - n % out.particles_interval
        if last:
            expect["walls"] = last
    if sim.particles.n:
        expect["particles"] = n - n % out.particles_interval
    if sim.fluid is not None and out.fields_interval:
        expect["fields"] = n - n % out.fields_interval
    return expect


def checkpoint(sim: Any, h5: Any, schedule: CheckpointSchedule, *, timed: bool = True
               ) -> None:
    """Write ``sim``'s checkpoint at its step (once per step) after a health check that
    passes (else the run stops as on any bad state), the HDF5 records flushed first.
    ``timed``: count its time in ``sim.timings["output"]`` (not for the one after the
    stepping loop, which the loop's wall time leaves out too)."""
    if sim._checkpoint_step == sim.step:
        return
    t0 = time.perf_counter()
    reason = sim._health()
    if reason is not None:
        raise sim._stop(reason, h5)
    sim._remember_good()
    h5.flush()
    _, size = write(sim)
    seconds = time.perf_counter() - t0
    if timed:
        sim.timings["output"] += seconds
    sim._checkpoints.append({"step": sim.step, "wall_s": seconds, "bytes": size})
    sim._checkpoint_step = sim.step
    schedule.written()


def stop_error(sim: Any, reason: str, h5: Any) -> Any:
    """The :class:`coupling.driver.SimulationError` of a run stopped on a bad state: its
    last good state written to :data:`LAST_GOOD_NAME`, the HDF5 file marked stopped."""
    from coupling.run_summary import SimulationError

    good = sim._last_good or {}
    path = None
    arrays = {k: v for k, v in good.items() if k != "step"}
    if arrays:
        path = write_last_good(Path(sim.out_dir), arrays, int(good.get("step", 0)),
                               sim.step_dt_s)
    h5.mark_stopped(reason, sim.step)
    msg = (f"run stopped at coupled step {sim.step} (t = {sim.step * sim.step_dt_s:.6g} s): "
           f"{reason}")
    if path is not None:
        msg += f"; last good state (step {good.get('step')}) written to {path}"
    return SimulationError(msg, sim.step, path)
