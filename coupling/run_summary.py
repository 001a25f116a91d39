"""What a coupled run reports: :class:`RunSummary` when it ends, :class:`SimulationError`
when its state went bad, :class:`RunInterrupted` when a signal stopped it.

All are made by :class:`coupling.driver.CoupledSimulation` and importable from
:mod:`coupling.driver` as well.  A run's status (in the summary, ``summary.json`` and the
HDF5 ``status`` attribute) is one of ``completed``, ``condition met: <which> at step N``
(a stop condition ended it, :data:`CONDITION_MET`), ``stopped: <reason> at step N`` (the
state went bad), ``interrupted: <signal> at step N`` (resumable) and ``failed: <reason>
at step N`` (LIGGGHTS ended the process, or an error in the program); it says
``completed`` only when every step ran.
"""

from __future__ import annotations

import json
import os
import signal
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from coupling.lifecycle import Interrupted, atomic_write_text

#: Status prefix of a run that a ``[run.stop_when]`` condition (or a ``stop_when``
#: callable) ended: ``"condition met: <which> at step N"``.  Not a failure: the run did
#: what it was asked to, but not to the end of its duration.
CONDITION_MET = "condition met"


class SimulationError(RuntimeError):
    """A run stopped because its state went bad.

    Attributes
    ----------
    step : coupled step at which the problem was detected.
    checkpoint : path of the last good state written, or None.
    """

    def __init__(self, message: str, step: int, checkpoint: Path | None = None) -> None:
        super().__init__(message)
        self.step = step
        self.checkpoint = checkpoint


class RunInterrupted(Interrupted):
    """SIGINT or SIGTERM stopped a run at the end of a coupled step, with a checkpoint.

    Attributes
    ----------
    signum, exit_status : the signal and 128 + its number (130 SIGINT, 143 SIGTERM).
    step : the coupled step the run stopped after.
    checkpoint : the checkpoint written there (resume with ``--resume``).
    summary : the :class:`RunSummary` written to ``summary.json``.
    """

    def __init__(self, signum: int, step: int, checkpoint: Path,
                 summary: RunSummary) -> None:
        super().__init__(signum, f"interrupted by {signal.Signals(signum).name} at step "
                                 f"{step}; checkpoint {checkpoint}")
        self.step = step
        self.checkpoint = checkpoint
        self.summary = summary


@dataclass
class RunSummary:
    """What a run did."""

    status: str
    """``completed``, ``condition met: <which> at step N`` (ended by a stop condition,
    :data:`CONDITION_MET`), or ``stopped: ...``, ``interrupted: ...``, ``failed: ...``
    (see the module docstring)."""
    steps: int
    """Coupled steps done (counted from the start of the run, also when resumed)."""
    simulated_s: float
    """Simulated time [s]."""
    wall_s: float
    """Wall-clock time of the stepping loop of this process [s]."""
    active_parts: list[str]
    """Solver parts and force terms that were built and computed."""
    timings_s: dict[str, float]
    """Seconds spent per part (``orchestration`` is the rest of the loop)."""
    outputs: dict[str, str] = field(default_factory=dict)
    """Files written (kind -> path)."""
    threads: int | None = None
    """numba threads of the run's parallel kernels."""
    threading_layer: str | None = None
    """numba threading layer that ran them (``none``: no parallel kernel ran)."""
    resumed_from_step: int | None = None
    """Step of the checkpoint this run resumed from, or None."""
    checkpoints: list[dict[str, float]] = field(default_factory=list)
    """Checkpoints written: step, wall-clock seconds, bytes (with the restart file)."""

    def to_dict(self) -> dict[str, Any]:
        """Plain-value dict (JSON-ready)."""
        return {"status": self.status, "steps": self.steps, "simulated_s": self.simulated_s,
                "wall_s": self.wall_s, "active_parts": self.active_parts,
                "timings_s": self.timings_s, "outputs": self.outputs,
                "threads": self.threads, "threading_layer": self.threading_layer,
                "resumed_from_step": self.resumed_from_step,
                "checkpoints": self.checkpoints}

    def write(self, path: str | os.PathLike[str]) -> Path:
        """Write :meth:`to_dict` as JSON to ``path`` atomically (``outputs.summary``)."""
        self.outputs["summary"] = str(path)
        return atomic_write_text(path, json.dumps(self.to_dict(), indent=2) + "\n")

    def format(self) -> str:
        """A short human-readable report."""
        lines = [f"status: {self.status}",
                 (f"steps: {self.steps}   simulated: {self.simulated_s:.6g} s   "
                  f"wall: {self.wall_s:.2f} s"),
                 "active: " + (", ".join(self.active_parts) or "nothing")]
        if self.threads is not None:
            lines.append(f"threads: {self.threads} ({self.threading_layer})")
        total = max(self.wall_s, 1e-12)
        for name, sec in self.timings_s.items():
            lines.append(f"  {name:<14s} {sec:9.3f} s  {100.0 * sec / total:5.1f} %")
        for kind, path in self.outputs.items():
            lines.append(f"{kind}: {path}")
        return "\n".join(lines)


def summarize(sim: Any, status: str, wall_s: float, h5: Any) -> RunSummary:
    """The :class:`RunSummary` of a :class:`coupling.driver.CoupledSimulation`, written to
    ``OUT/summary.json``; the thread count and threading layer also go to the HDF5 file
    ``h5`` (attributes ``threads``, ``threading_layer``) while it is open."""
    import numba

    from coupling.checkpointing import CHECKPOINT_NAME
    from lbm.threadlayer import current_layer

    timings = {k: v for k, v in sim.timings.items() if v > 0.0}
    timings["orchestration"] = max(0.0, wall_s - sum(timings.values()))
    outputs = {"hdf5": str(h5.path)}
    if sim.dem is not None:
        outputs["liggghts_log"] = str(sim.dem.log_path)
    if sim._checkpoint_step is not None:
        outputs["checkpoint"] = str(Path(sim.out_dir) / CHECKPOINT_NAME)
    summary = RunSummary(status=status, steps=sim.step, simulated_s=sim.step * sim.step_dt_s,
                         wall_s=wall_s, active_parts=list(sim.active_parts),
                         timings_s=timings, outputs=outputs, threads=numba.get_num_threads(),
                         threading_layer=current_layer() or "none",
                         resumed_from_step=sim._resumed_from,
                         checkpoints=list(sim._checkpoints))
    if not h5._closed:
        h5.set_attributes({"threads": summary.threads,
                           "threading_layer": summary.threading_layer})
    summary.write(Path(sim.out_dir) / "summary.json")
    return summary


def exception_reason(exc: BaseException) -> str:
    """``Type: first line of the message`` of an exception, for a ``failed`` status."""
    text = str(exc).splitlines()[0] if str(exc) else ""
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def liggghts_exit_reason(dem: Any, code: int) -> str:
    """``LIGGGHTS: <its ERROR message>`` for a run LIGGGHTS ended with ``exit(code)``."""
    line = dem.last_error() if dem is not None else None
    if line:
        return "LIGGGHTS: " + line[len("ERROR"):].lstrip(": ")
    log = dem.log_path if dem is not None else "(no LIGGGHTS instance)"
    return f"LIGGGHTS: exit status {code} with no ERROR line in {log}"


def run_step_hook(dem: Any, action: str) -> None:
    """Do the test-only :data:`coupling.lifecycle.TEST_HOOK_ENV` action now."""
    if action.startswith("liggghts:"):
        dem._send(action[len("liggghts:"):].strip())
    else:
        os.kill(os.getpid(), getattr(signal, action))
