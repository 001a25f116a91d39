"""The stepping loop of a coupled run and everything around it that is not physics.

:func:`run_simulation` is :meth:`coupling.driver.CoupledSimulation.run`: it builds the
simulation (or resumes it from a checkpoint, :mod:`coupling.checkpointing`), opens the
outputs, steps with :meth:`~coupling.driver.CoupledSimulation._coupled_step` while
SIGINT/SIGTERM are deferred to the end of a coupled step
(:class:`coupling.lifecycle.DeferredStop`), writes the checkpoints its
:class:`~coupling.checkpointing.CheckpointSchedule` asks for, and ends with exactly one
status in ``summary.json`` and the HDF5 file (:mod:`coupling.run_summary`): ``completed``
only when every step ran, ``condition met: ...`` when a stop condition ended it
(:meth:`~coupling.driver.CoupledSimulation.stop_reason`).  While it steps, a LIGGGHTS ``ERROR`` that ends the process
still marks both ``failed`` (:func:`coupling.lifecycle.on_process_exit`).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from coupling import checkpointing
from coupling.lifecycle import DeferredStop, on_process_exit, remove_exit_handler, step_hook
from coupling.run_summary import (
    CONDITION_MET,
    RunInterrupted,
    RunSummary,
    SimulationError,
    exception_reason,
    liggghts_exit_reason,
    run_step_hook,
)


def _open_vtk(sim: Any) -> Any:
    """The run's :class:`coupling.output.VtkSeries` (continued when resumed), or None."""
    if not sim.scene.output.vtk:
        return None
    from coupling.output import VtkSeries

    dx = sim.scene.lattice.dx_m if sim.scene.lattice is not None else 1.0
    vtk = VtkSeries(Path(sim.out_dir) / "vtk", dx)
    if sim._resumed_from is not None:
        vtk.resume(sim.step, sim.step_dt_s)
    return vtk


def _progress_bar(sim: Any) -> Any:
    if not sim.progress:
        return None
    from tqdm import tqdm

    return tqdm(total=sim.n_steps, initial=sim.step, unit="step", dynamic_ncols=True,
                desc="emlbdem")


def _on_process_exit(sim: Any, code: int, h5: Any, t_start: float) -> None:
    """LIGGGHTS ends the process (an ``ERROR``): mark the results ``failed``."""
    reason = liggghts_exit_reason(sim.dem, code)
    sim._summary(f"failed: {reason} at step {sim.step}", time.perf_counter() - t_start, h5)
    h5.mark_failed(reason, sim.step)
    h5.close()


def run_simulation(sim: Any, resume_from: str | Path | None = None) -> RunSummary:
    """Run ``sim`` (a :class:`coupling.driver.CoupledSimulation`) to the scene's end; see
    :meth:`coupling.driver.CoupledSimulation.run` for what it raises.

    When numba compiles a kernel (not found in its cache) during the build or a step, one
    line on stderr says so before it starts (:func:`coupling.warmup.compile_notice`), and
    the progress bar's clock leaves out the steps that compiled.
    """
    from coupling.warmup import compile_log, compile_notice

    with compile_log(compile_notice()) as compiled:
        return _run_simulation(sim, resume_from, compiled)


def _run_simulation(sim: Any, resume_from: str | Path | None, compiled: Any) -> RunSummary:
    if resume_from is not None:
        sim.restore(resume_from)
    elif not sim.active_parts:
        sim.build()
    hook = step_hook()
    h5 = sim._open_outputs()
    vtk = _open_vtk(sim)
    out = sim.scene.output
    schedule = checkpointing.CheckpointSchedule(out.checkpoint_interval, out.checkpoint_every_s)
    bar = _progress_bar(sim)
    status = "failed: the run loop did not finish"
    loop_s = None
    error: BaseException | None = None
    stop = DeferredStop()
    t_start = time.perf_counter()
    token = on_process_exit(lambda code: _on_process_exit(sim, code, h5, t_start),
                            before_libraries=True)  # HDF5 must still be up
    try:
        with stop:
            t0 = time.perf_counter()
            sim._remember_good()
            sim.timings["health"] += time.perf_counter() - t0
            if resume_from is None and sim.step == 0:
                sim._record(h5, vtk, {})  # the initial state, step 0
            condition = None
            while sim.step < sim.n_steps and not stop.requested:
                n_compiled = len(compiled.records)
                steps = sim._coupled_step(h5, vtk)
                if bar is not None:
                    if len(compiled.records) != n_compiled:
                        bar.unpause()  # the step's compile time is not the run's rate
                    bar.update(steps)
                    if sim.step // 20 != (sim.step - steps) // 20:
                        bar.set_postfix_str(f"t={sim.step * sim.step_dt_s:.4g} s")
                if hook is not None and sim.step - steps < hook[0] <= sim.step:
                    run_step_hook(sim.dem, hook[1])
                met = sim.stop_reason()
                if met is not None:
                    condition = f"{CONDITION_MET}: {met} at step {sim.step}"
                    break
                if schedule.enabled and sim.step < sim.n_steps and schedule.due(sim.step):
                    checkpointing.checkpoint(sim, h5, schedule)
            interrupted = condition is None and stop.requested and sim.step < sim.n_steps
            loop_s = time.perf_counter() - t_start  # the last checkpoint is not timed
            if interrupted or schedule.enabled:
                checkpointing.checkpoint(sim, h5, schedule, timed=False)
            status = (f"interrupted: {stop.name} at step {sim.step}" if interrupted
                      else condition or "completed")
    except SimulationError as exc:
        status, error = f"stopped: {exc}", exc
    except BaseException as exc:  # noqa: BLE001 - recorded as failed, then re-raised
        status, error = f"failed: {exception_reason(exc)} at step {sim.step}", exc
    finally:
        remove_exit_handler(token)
        if bar is not None:
            bar.close()
        wall = loop_s if loop_s is not None else time.perf_counter() - t_start
        summary = sim._summary(status, wall, h5)
        if status == "completed":
            h5.mark_completed()
        elif status.startswith(CONDITION_MET):
            h5.mark_condition(status)
        elif status.startswith("interrupted"):
            h5.mark_interrupted(str(stop.name), sim.step)
        elif error is not None and not isinstance(error, SimulationError):
            h5.mark_failed(exception_reason(error), sim.step)
        h5.close()
    if error is not None:
        raise error
    if status.startswith("interrupted"):
        raise RunInterrupted(int(stop.signum), sim.step,
                             Path(sim.out_dir) / checkpointing.CHECKPOINT_NAME, summary)
    return summary
