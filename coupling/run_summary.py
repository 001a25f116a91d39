"""What a coupled run reports: :class:`RunSummary` when it ends, :class:`SimulationError`
when its state went bad.

Both are made by :class:`coupling.driver.CoupledSimulation` and importable from
:mod:`coupling.driver` as well.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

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


@dataclass
class RunSummary:
    """What a run did."""

    status: str
    """``"completed"`` (the whole duration), ``"condition met: <which> at step N"``
    (ended by a stop condition, :data:`CONDITION_MET`) or ``"stopped: <reason>"`` (the
    state went bad)."""
    steps: int
    """Coupled steps done."""
    simulated_s: float
    """Simulated time [s]."""
    wall_s: float
    """Wall-clock time of the stepping loop [s]."""
    active_parts: list[str]
    """Solver parts and force terms that were built and computed."""
    timings_s: dict[str, float]
    """Seconds spent per part (``orchestration`` is the rest of the loop)."""
    outputs: dict[str, str] = field(default_factory=dict)
    """Files written (kind -> path)."""

    def to_dict(self) -> dict[str, Any]:
        """Plain-value dict (JSON-ready)."""
        return {"status": self.status, "steps": self.steps, "simulated_s": self.simulated_s,
                "wall_s": self.wall_s, "active_parts": self.active_parts,
                "timings_s": self.timings_s, "outputs": self.outputs}

    def format(self) -> str:
        """A short human-readable report."""
        lines = [f"status: {self.status}",
                 (f"steps: {self.steps}   simulated: {self.simulated_s:.6g} s   "
                  f"wall: {self.wall_s:.2f} s"),
                 "active: " + (", ".join(self.active_parts) or "nothing")]
        total = max(self.wall_s, 1e-12)
        for name, sec in self.timings_s.items():
            lines.append(f"  {name:<14s} {sec:9.3f} s  {100.0 * sec / total:5.1f} %")
        for kind, path in self.outputs.items():
            lines.append(f"{kind}: {path}")
        return "\n".join(lines)
