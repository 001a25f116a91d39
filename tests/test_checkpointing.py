"""The parts of a run's lifecycle that need no run: scene identity, checkpoint pairing,
HDF5 status and resume checks, exit hooks, signals, threads (coupling.checkpointing,
coupling.lifecycle, coupling.output)."""

from __future__ import annotations

import copy
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from scene_fixtures import SMALL_CHARGED_BOX

from coupling import checkpointing as ckp
from coupling import lifecycle
from coupling.output import H5Writer, VtkSeries, open_results, read_checkpoint
from coupling.scene import scene_from_dict

REPO = Path(__file__).resolve().parents[1]
VERSIONS = {"emlbdem": "test"}


def small_scene(**changes):
    d = copy.deepcopy(SMALL_CHARGED_BOX)
    d["run"] = {"seconds": 10 * 0.9e-3}
    d.update(changes)
    return scene_from_dict(d)


# --------------------------------------------------------------------------- identity

def test_scene_identity_leaves_out_only_the_end_and_the_checkpoint_schedule():
    base = small_scene()
    longer = small_scene(run={"seconds": 20 * 0.9e-3}, description="longer",
                         output={"particles_interval": 1, "checkpoint_interval": 7,
                                 "checkpoint_every_s": 5.0})
    assert ckp.scene_sha256(ckp.scene_identity(base)) == \
        ckp.scene_sha256(ckp.scene_identity(longer))
    d = copy.deepcopy(SMALL_CHARGED_BOX)
    d["run"] = {"seconds": 10 * 0.9e-3}
    d["particles"][0]["charge_c"] = 6e-16
    d["output"]["particles_interval"] = 2  # changes the records: part of the identity
    other = scene_from_dict(d)
    diffs = ckp.scene_differences(ckp.scene_identity(base), ckp.scene_identity(other))
    assert [x.split(" ")[0] for x in diffs] == ["output.particles_interval",
                                                "particles[0].charge_c"]
    assert "checkpoint 5e-16, scene 6e-16" in diffs[1]


# --------------------------------------------------------------------------- pairing

class _FakeSim:
    """What checkpointing.write reads of a CoupledSimulation, without LIGGGHTS."""

    def __init__(self, out: Path, step: int) -> None:
        self.out_dir, self.step, self.step_dt_s = out, step, 1e-3
        self.scene = small_scene()
        self.dem = self.fluid = self.imb = None
        self._hydro_force = self._hydro_torque = self._em_force = np.zeros((1, 3))
        self._em_force_time = -np.inf


def test_checkpoint_names_its_restart_file_and_refuses_another(tmp_path):
    sim = _FakeSim(tmp_path, 3)
    ckp.write(sim)
    ck = ckp.read_for_resume(tmp_path, sim.scene)
    assert ck.step == 3 and ck.meta["kind"] == ckp.KIND and "liggghts_restart" not in ck.meta
    # the same with a restart file: a kill while LIGGGHTS writes the next one (a partial
    # file of a later step) leaves the pair intact
    restart = tmp_path / ckp.restart_name(3)
    restart.write_bytes(b"restart of step 3")
    meta = dict(ck.meta, liggghts_restart={"file": restart.name, "bytes": restart.stat().st_size,
                                           "sha256": ckp._sha256_file(restart)})
    ckp.write_checkpoint(tmp_path / ckp.CHECKPOINT_NAME, ck.arrays, 3, 3e-3, meta=meta)
    (tmp_path / ckp.restart_name(9)).write_bytes(b"half writ")
    ck = ckp.read_for_resume(tmp_path, sim.scene)
    assert ckp.restart_file(tmp_path, ck) == restart
    restart.write_bytes(b"restart of step 4")  # same size, other content
    with pytest.raises(ckp.ResumeError, match="is not the one"):
        ckp.read_for_resume(tmp_path, sim.scene)
    restart.unlink()
    with pytest.raises(ckp.ResumeError, match="does not exist"):
        ckp.read_for_resume(tmp_path, sim.scene)


def test_resume_refuses_foreign_old_and_past_the_end_checkpoints(tmp_path):
    sim = _FakeSim(tmp_path, 12)
    ckp.write(sim)
    with pytest.raises(ckp.ResumeError, match="past the scene's end at step 10"):
        ckp.read_for_resume(tmp_path, sim.scene)
    d = copy.deepcopy(SMALL_CHARGED_BOX)
    d["run"] = {"seconds": 10 * 0.9e-3}
    d["fields"]["electric"]["amplitude_n_c"] = [1.1e9, 0.0, 0.0]  # start-up Mach < 0.1
    with pytest.raises(ckp.ResumeError, match=r"fields\.electric\.amplitude_n_c"):
        ckp.read_for_resume(tmp_path, scene_from_dict(d))
    ckp.write_checkpoint(tmp_path / ckp.CHECKPOINT_NAME, {"f": np.zeros(3)}, 2, 2e-3)
    with pytest.raises(ckp.ResumeError, match="no scene identity"):
        ckp.read_for_resume(tmp_path, sim.scene)
    with pytest.raises(ckp.ResumeError, match="does not exist"):
        ckp.read_for_resume(tmp_path / "empty", sim.scene)


def test_a_failed_checkpoint_write_keeps_the_previous_one(tmp_path, monkeypatch):
    sim = _FakeSim(tmp_path, 3)
    ckp.write(sim)
    sim.step = 6

    def broken_savez(fh, **arrays):
        fh.write(b"PK\x03\x04 half a zip")
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", broken_savez)
    with pytest.raises(OSError, match="disk full"):
        ckp.write(sim)
    monkeypatch.undo()
    assert read_checkpoint(tmp_path / ckp.CHECKPOINT_NAME).step == 3
    assert [p.name for p in tmp_path.iterdir()] == [ckp.CHECKPOINT_NAME]


def test_schedule_by_steps_and_by_wall_clock(monkeypatch):
    now = [100.0]
    monkeypatch.setattr(ckp.time, "monotonic", lambda: now[0])
    off = ckp.CheckpointSchedule(0, 0.0)
    assert not off.enabled and not off.due(600)
    steps = ckp.CheckpointSchedule(50, 0.0)
    assert [s for s in range(1, 151) if steps.due(s)] == [50, 100, 150]
    clock = ckp.CheckpointSchedule(0, 600.0)
    assert clock.enabled and not clock.due(1)
    now[0] += 600.0
    assert clock.due(2)
    clock.written()
    assert not clock.due(3)


def test_object_state_round_trip_and_missing_attributes():
    class Thing:
        def __init__(self) -> None:
            self.a = np.arange(4.0)
            self.grown = np.zeros(2)
            self.count = 3
            self.name = "not saved"

    src, dst = Thing(), Thing()
    src.a += 1.0
    src.grown = np.ones(5)
    src.count = 7
    view = dst.a[1:]
    ckp.load_object_state(dst, ckp.object_state(src, "t_"), "t_")
    assert np.array_equal(dst.a, src.a) and np.array_equal(view, src.a[1:])  # in place
    assert np.array_equal(dst.grown, np.ones(5)) and dst.count == 7
    with pytest.raises(ckp.ResumeError, match="lacks Thing state a"):
        ckp.load_object_state(dst, {"t_grown": np.ones(5), "t_count": np.array(1)}, "t_")


# --------------------------------------------------------------------------- HDF5

def _writer(path: Path) -> H5Writer:
    return H5Writer(path, n_particles=1, wall_names=["w"], versions=VERSIONS,
                    flush_interval_s=0.0)


def _append(w: H5Writer, steps: range) -> None:
    for s in steps:
        w.append_walls(s, s * 1e-3, {"w": np.zeros(3)})
        w.append_particles(s, s * 1e-3, [1], np.zeros((1, 3)), np.zeros((1, 3)),
                           np.zeros((1, 3)), np.zeros((1, 3)))


def test_h5_statuses_and_run_attributes(tmp_path):
    for mark, expected in (
            (lambda w: w.mark_interrupted("SIGINT", 4), "interrupted: SIGINT at step 4"),
            (lambda w: w.mark_failed("LIGGGHTS: Invalid fix style", 4),
             "failed: LIGGGHTS: Invalid fix style at step 4")):
        path = tmp_path / f"{len(expected)}.h5"
        with _writer(path) as w:
            _append(w, range(1, 5))
            w.set_attributes({"threads": 2, "threading_layer": "omp"})
            mark(w)
        with open_results(path) as f:
            assert f.attrs["status"] == expected
            assert f.attrs["threads"] == 2 and f.attrs["threading_layer"] == "omp"
    with _writer(tmp_path / "x.h5") as w, pytest.raises(ValueError, match="writer's own"):
        w.set_attributes({"status": "completed"})


def test_h5_resume_refuses_a_gap_before_changing_the_file(tmp_path):
    path = tmp_path / "r.h5"
    with _writer(path) as w:
        _append(w, range(1, 8))  # records 1..7, then killed before 8..10 were flushed
    before = path.read_bytes()
    with pytest.raises(ValueError, match="end at step 7 but the checkpoint at step 10"):
        H5Writer.resume(path, 10, versions=VERSIONS,
                        expect_last={"walls": 10, "particles": 10})
    assert path.read_bytes() == before
    with H5Writer.resume(path, 5, versions=VERSIONS,
                         expect_last={"walls": 5, "particles": 5}) as w:
        _append(w, range(6, 8))
    with open_results(path) as f:
        assert list(f["walls/step"]) == list(range(1, 8))


def test_vtk_series_resumes_its_collections(tmp_path):
    vtk = VtkSeries(tmp_path, 1e-4)
    for step in (5, 10, 15):
        vtk.write_particles(step, step * 1e-3, np.zeros((1, 3)), [1e-4], [1], np.zeros((1, 3)),
                            np.zeros((1, 3)))
    again = VtkSeries(tmp_path, 1e-4)
    again.resume(10, 1e-3)
    again.write_particles(15, 15 * 1e-3, np.zeros((1, 3)), [1e-4], [1], np.zeros((1, 3)),
                          np.zeros((1, 3)))
    assert again.particles.entries == vtk.particles.entries
    assert (tmp_path / "particles.pvd").read_text().count("<DataSet") == 3


# --------------------------------------------------------------------------- exit hooks

def _python(script: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.run([sys.executable, "-c", textwrap.dedent(script)],
                          capture_output=True, text=True, env=env, timeout=120, check=False)


@pytest.mark.parametrize("end, status", [("pass", 0), ("raise SystemExit(3)", 3),
                                         ("raise RuntimeError('boom')", 1)])
def test_exit_hook_keeps_a_normal_exit_as_it_was(end, status):
    """The C exit hook must not touch a normal end of Python (entering the interpreter
    after it shut down crashes: status -11), whatever the exit status."""
    res = _python(f"""
        import sys
        from coupling import lifecycle
        lifecycle.on_process_exit(lambda code: print("HANDLER", code, file=sys.stderr))
        print("done", flush=True)
        {end}
    """)
    assert res.returncode == status, res.stderr[-2000:]
    assert res.stdout == "done\n" and "HANDLER" not in res.stderr


def test_exit_hook_runs_on_a_c_exit_and_survives_a_failing_handler():
    res = _python("""
        import ctypes, sys
        from coupling import lifecycle
        def broken(code):
            raise ValueError("handler bug")
        lifecycle.on_process_exit(broken)
        token = lifecycle.on_process_exit(lambda code: print("REMOVED", file=sys.stderr))
        lifecycle.on_process_exit(lambda code: print("HANDLER", code, file=sys.stderr),
                                  before_libraries=True)
        lifecycle.remove_exit_handler(token)
        print("pending output", end="")
        ctypes.CDLL(None).exit(7)
    """)
    assert res.returncode == 7
    assert res.stdout == "pending output"  # flushed by the hook
    assert "an exit handler failed: ValueError: handler bug" in res.stderr
    assert "HANDLER 7" in res.stderr and "REMOVED" not in res.stderr
    assert res.stderr.count("HANDLER") == 1  # once, although handed to the C library twice


# --------------------------------------------------------------------------- signals

def test_deferred_stop_records_the_first_signal_only(capfd):
    with lifecycle.DeferredStop() as stop:
        assert not stop.requested
        os.kill(os.getpid(), signal.SIGTERM)
        os.kill(os.getpid(), signal.SIGINT)
    assert stop.requested and stop.signum == signal.SIGTERM and stop.name == "SIGTERM"
    assert "SIGINT received while stopping after SIGTERM" in capfd.readouterr().err
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # handlers restored


def test_signals_raise_turns_sigterm_into_interrupted():
    with pytest.raises(lifecycle.Interrupted) as info, lifecycle.signals_raise():
        os.kill(os.getpid(), signal.SIGTERM)
        for _ in range(100):  # the handler runs between bytecodes
            pass
    assert info.value.exit_status == 143 and info.value.signal_name == "SIGTERM"
    assert lifecycle.EXIT_STATUS == {signal.SIGINT: 130, signal.SIGTERM: 143}


def test_step_hook_parsing():
    env = lifecycle.TEST_HOOK_ENV
    assert lifecycle.step_hook({}) is None
    assert lifecycle.step_hook({env: "12:SIGKILL"}) == (12, "SIGKILL")
    assert lifecycle.step_hook({env: "3:liggghts:fix x all y"}) == (3, "liggghts:fix x all y")
    for bad in ("0:SIGINT", "x:SIGINT", "4:SIGHUP", "4:liggghts: "):
        with pytest.raises(ValueError, match=env):
            lifecycle.step_hook({env: bad})


# --------------------------------------------------------------------------- threads

def test_threads_default_and_oversubscription(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1, 2, 3})
    monkeypatch.setattr(os, "getloadavg", lambda: (1.4, 0.0, 0.0))
    assert lifecycle.usable_cores() == 4 and lifecycle.busy_cores() == 1
    assert lifecycle.default_threads() == 3 and lifecycle.default_threads(limit=2) == 2
    assert lifecycle.oversubscription_warning(3) is None
    warning = lifecycle.oversubscription_warning(4)
    assert "4 threads on 4 usable cores of which 1 are busy" in warning
    assert "use --threads 3" in warning
    monkeypatch.setattr(os, "getloadavg", lambda: (7.0, 0.0, 0.0))
    assert lifecycle.default_threads() == 1
    assert "run fewer at once" in lifecycle.oversubscription_warning(1)


# --------------------------------------------------------------------------- a real run

def test_restore_puts_back_every_array_the_next_step_reads(tmp_path):
    """A checkpoint written at step 30 and restored into a new simulation: the IMB
    coupling's tables and reference positions (re-maps only after a move of 0.05 dx,
    so they depend on the history), the fluid populations, LIGGGHTS' state and the
    carried forces are the checkpoint's, bit for bit."""
    from coupling.driver import CoupledSimulation

    d = copy.deepcopy(SMALL_CHARGED_BOX)
    d["lattice"]["remap_tolerance"] = 0.05
    d["run"] = {"seconds": 30 * 0.9e-3}
    d["output"] = {"particles_interval": 1, "checkpoint_interval": 30,
                   "checkpoint_every_s": 0.0}
    with CoupledSimulation(scene_from_dict(d), tmp_path, progress=False) as sim:
        sim.run()
        mapped = sim.imb._mapped.copy()
        positions = sim.dem.positions_by_id()
    assert not np.array_equal(mapped, sim.imb.positions)  # footprints lag the particle
    ck = read_checkpoint(tmp_path / ckp.CHECKPOINT_NAME)
    d["run"] = {"seconds": 40 * 0.9e-3}
    with CoupledSimulation(scene_from_dict(d), tmp_path, progress=False) as again:
        assert again.restore(tmp_path) == 30
        state = ckp.object_state(again.imb, "imb_")
        for name, value in state.items():
            if name.startswith("imb__scratch") or name.endswith("_time_s"):
                continue  # work space and timers: not state
            assert np.array_equal(value, ck.arrays[name]), name
        assert np.array_equal(again.imb._mapped, mapped)
        assert np.array_equal(again.fluid.populations(), ck.arrays["fluid_f"])
        assert np.array_equal(again.dem.positions_by_id(), positions)
        assert np.array_equal(again._em_force, ck.arrays["em_force_n"])
