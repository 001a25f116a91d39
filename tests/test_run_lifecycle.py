"""`emlbdem run` as a user meets it: interrupts, kills, resumes, LIGGGHTS errors, bad paths.

The runs are the real command line in a subprocess (``python -m coupling.cli run``).
Signals at a given step come from the test-only hook ``EMLBDEM_TEST_STEP_ACTION``
(:mod:`coupling.lifecycle`), which makes the run send them to itself with ``os.kill``;
one test sends SIGINT from outside, while it watches the results file grow.
"""

from __future__ import annotations

import copy
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import h5py
import numpy as np
import pytest
from scene_fixtures import SMALL_CHARGED_BOX

from coupling.lifecycle import TEST_HOOK_ENV
from coupling.output import open_results
from coupling.scene import Output, bundled_scene_text, scene_from_dict

REPO = Path(__file__).resolve().parents[1]
#: 0.9 ms coupled steps of SMALL_CHARGED_BOX (tau 0.62, dx 150 um).
STEP_S = 0.9e-3
N_STEPS = 200


def scene_dict(steps: int = N_STEPS, **output: object) -> dict:
    """SMALL_CHARGED_BOX for ``steps`` coupled steps.  Footprints are re-mapped only after
    a move of 0.05 dx (as in the bundled fracture scenes; the particle moves ~0.02 dx a
    step), so the IMB state depends on the history and a resume must restore it."""
    d = copy.deepcopy(SMALL_CHARGED_BOX)
    d["lattice"]["remap_tolerance"] = 0.05
    d["run"] = {"seconds": steps * STEP_S}
    d["output"] = {"particles_interval": 1, "fields_interval": 50, **output}
    return d


def _value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(f"no TOML for {v!r}")


def toml_text(d: dict, prefix: str = "") -> str:
    """TOML of a scene dict (tables, arrays of tables, scalars and number arrays)."""
    scalars, arrays, tables = [], [], []
    for key, value in d.items():
        if isinstance(value, dict):
            tables.append((key, value))
        elif isinstance(value, list) and value and isinstance(value[0], dict):
            arrays.append((key, value))
        else:
            scalars.append(f"{key} = {_value(value)}")
    lines = ([f"[{prefix}]"] if prefix else []) + scalars
    for key, items in arrays:
        for item in items:
            lines.append(f"[[{prefix + '.' if prefix else ''}{key}]]")
            lines += [f"{k} = {_value(v)}" for k, v in item.items()]
    text = "\n".join(lines) + "\n"
    for key, value in tables:
        text += toml_text(value, f"{prefix}.{key}" if prefix else key)
    return text


def write_scene(folder: Path, d: dict, name: str = "scene.toml") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(toml_text(d))
    assert scene_from_dict(tomllib.loads(path.read_text())).to_dict() == \
        scene_from_dict(d).to_dict()
    return path


def cli_command(*args: object) -> list[str]:
    return [sys.executable, "-m", "coupling.cli", "run", *map(str, args),
            "--no-progress", "--no-plot"]


def run_cli(*args: object, hook: str | None = None, prefix: tuple[str, ...] = (),
            timeout: float = 900) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO), NUMBA_NUM_THREADS="1")
    env.pop(TEST_HOOK_ENV, None)
    if hook is not None:
        env[TEST_HOOK_ENV] = hook
    return subprocess.run([*prefix, *cli_command(*args)], capture_output=True, text=True,
                          env=env, timeout=timeout, check=False)


def summary_of(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def status_of(out: Path) -> str:
    with open_results(out / "results.h5") as f:
        return str(f.attrs["status"])


def records(out: Path) -> dict[str, np.ndarray]:
    """Every record dataset of a results file (particles, walls, fields)."""
    found: dict[str, np.ndarray] = {}
    with open_results(out / "results.h5") as f:
        def visit(name: str, obj: object) -> None:
            if isinstance(obj, h5py.Dataset):
                found[name] = obj[...]
        f.visititems(visit)
    return found


def assert_same_records(a: Path, b: Path, steps: int = N_STEPS) -> None:
    ra, rb = records(a), records(b)
    assert sorted(ra) == sorted(rb)
    assert np.array_equal(rb["particles/step"], np.arange(0, steps + 1))  # no gap, no dup
    assert np.array_equal(rb["walls/step"], np.arange(1, steps + 1))
    for name in ra:
        assert ra[name].dtype == rb[name].dtype and np.array_equal(ra[name], rb[name]), name


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted run (``--out A``) of the scene the interrupted runs repeat."""
    root = tmp_path_factory.mktemp("lifecycle")
    # by step count only: a first step that compiles kernels may outlast any wall clock
    scene = write_scene(root, scene_dict(checkpoint_interval=50, checkpoint_every_s=0.0))
    res = run_cli(scene, "--out", root / "A", "--threads", "1")
    assert res.returncode == 0, res.stderr[-3000:]
    return root, scene, root / "A"


def test_uninterrupted_run_records_threads_and_checkpoints(reference):
    """The reference completes; summary.json and the HDF5 attributes record the thread
    count and threading layer; checkpoints were written at the interval and at the end."""
    _, _, a = reference
    s = summary_of(a)
    assert s["status"] == "completed" and s["steps"] == N_STEPS
    assert s["threads"] == 1 and s["threading_layer"] not in (None, "none")
    assert [c["step"] for c in s["checkpoints"]] == [50, 100, 150, 200]
    with open_results(a / "results.h5") as f:
        assert f.attrs["status"] == "completed"
        assert int(f.attrs["threads"]) == 1
        assert f.attrs["threading_layer"] == s["threading_layer"]


def test_sigint_at_half_stops_cleanly_and_resumes_bitwise(reference, tmp_path):
    """Ctrl-C (SIGINT from outside) about half way: exit 130, `interrupted` in the summary
    and the HDF5 status, one line saying how to resume; the resumed run's records equal
    the uninterrupted run's bit for bit, with no gap and no duplicate."""
    _, scene, a = reference
    b = tmp_path / "B"
    env = dict(os.environ, PYTHONPATH=str(REPO), NUMBA_NUM_THREADS="1")
    env.pop(TEST_HOOK_ENV, None)
    proc = subprocess.Popen(cli_command(scene, "--out", b), env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 600
        while time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.2)
            try:
                with open_results(b / "results.h5") as f:
                    done = f["particles/step"].shape[0]
            except (OSError, KeyError):
                continue
            if done >= N_STEPS // 4:  # flushed once a second: the run is a bit further
                proc.send_signal(signal.SIGINT)
                break
        out, err = proc.communicate(timeout=600)
    finally:
        proc.kill()
    assert proc.returncode == 130, err[-3000:]
    s = summary_of(b)
    step = s["steps"]
    assert 0 < step < N_STEPS  # stopped part way, at the end of a coupled step
    assert s["status"] == f"interrupted: SIGINT at step {step}" == status_of(b)
    assert "completed" not in out
    hint = [ln for ln in err.splitlines() if "resume with:" in ln]
    assert len(hint) == 1 and hint[0].endswith(f"--out {b} --resume --no-progress --no-plot")
    assert json.loads((b / "summary.json").read_text())["checkpoints"][-1]["step"] == step
    res = run_cli(scene, "--out", b, "--resume")
    assert res.returncode == 0, res.stderr[-3000:]
    assert summary_of(b)["status"] == "completed" and summary_of(b)["resumed_from_step"] == step
    assert_same_records(a, b)


def test_sigterm_stops_like_sigint(reference, tmp_path):
    _, scene, a = reference
    b = tmp_path / "B"
    res = run_cli(scene, "--out", b, hook="77:SIGTERM")
    assert res.returncode == 143, res.stderr[-3000:]
    assert summary_of(b)["status"] == "interrupted: SIGTERM at step 77" == status_of(b)
    assert "interrupted by SIGTERM at step 77" in res.stderr
    res = run_cli(scene, "--out", b, "--resume")
    assert res.returncode == 0, res.stderr[-3000:]
    assert summary_of(b)["resumed_from_step"] == 77  # the checkpoint of the stop
    assert_same_records(a, b)


def test_sigkill_resumes_from_the_periodic_checkpoint(reference, tmp_path):
    """SIGKILL at step 130: no handler runs, the file says `running`; `--resume` starts
    from the checkpoint at step 100, drops the records written after it and writes them
    again: the finished file equals the uninterrupted one."""
    _, scene, a = reference
    b = tmp_path / "B"
    res = run_cli(scene, "--out", b, hook="130:SIGKILL")
    assert res.returncode == -signal.SIGKILL
    assert status_of(b) == "running"
    res = run_cli(scene, "--out", b, "--resume")
    assert res.returncode == 0, res.stderr[-3000:]
    assert summary_of(b)["resumed_from_step"] == 100
    assert_same_records(a, b)


def test_checkpoints_are_on_by_default_by_wall_clock(tmp_path):
    """Without any checkpoint setting a run writes one every 600 s and at the end; with a
    short wall-clock interval a SIGKILLed run resumes from the last one written."""
    assert Output().checkpoint_every_s == 600.0 and Output().checkpoint_interval == 0
    d = scene_dict(steps=60)
    d["output"].pop("checkpoint_interval", None)
    scene = write_scene(tmp_path, d)
    res = run_cli(scene, "--out", tmp_path / "A")
    assert res.returncode == 0, res.stderr[-3000:]
    assert [c["step"] for c in summary_of(tmp_path / "A")["checkpoints"]] == [60]
    d["output"]["checkpoint_every_s"] = 1e-3  # about every coupled step
    fast = write_scene(tmp_path, d, "fast.toml")
    b = tmp_path / "B"
    res = run_cli(fast, "--out", b, hook="45:SIGKILL")
    assert res.returncode == -signal.SIGKILL
    res = run_cli(fast, "--out", b, "--resume")
    assert res.returncode == 0, res.stderr[-3000:]
    assert 30 <= summary_of(b)["resumed_from_step"] <= 45
    assert_same_records(tmp_path / "A", b, steps=60)


def test_resume_with_another_scene_is_refused_naming_the_keys(tmp_path):
    d = scene_dict(steps=40)
    scene = write_scene(tmp_path, d)
    b = tmp_path / "B"
    assert run_cli(scene, "--out", b, hook="10:SIGINT").returncode == 130
    d["fields"]["electric"]["amplitude_n_c"] = [1.1e9, 0.0, 0.0]  # start-up Mach still < 0.1
    d["materials"]["q"]["friction"] = 0.4
    d["run"] = {"seconds": 80 * STEP_S}  # the end may change: it is not the state
    other = write_scene(tmp_path, d, "other.toml")
    res = run_cli(other, "--out", b, "--resume")
    assert res.returncode == 2
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in res.stderr
    assert "fields.electric.amplitude_n_c" in lines[0] and "materials.q.friction" in lines[0]
    assert "run." not in lines[0]
    assert status_of(b).startswith("interrupted")  # refused before anything changed


def test_liggghts_error_is_shown_and_recorded(tmp_path):
    """A LIGGGHTS ERROR that still ends the process (here an unknown fix style sent by the
    test hook at step 5): its line on stderr, `failed: LIGGGHTS: ...` in the HDF5 status
    and summary.json, never `running` or `completed`."""
    scene = write_scene(tmp_path, scene_dict(steps=20))
    b = tmp_path / "B"
    res = run_cli(scene, "--out", b, hook="5:liggghts:fix broken all no_such_fix_style")
    assert res.returncode == 1
    log = (b / "liggghts.log").read_bytes().decode(errors="replace")  # LIGGGHTS writes
    logged = [ln.strip() for ln in log.splitlines() if ln.startswith("ERROR")]  # junk too
    assert len(logged) == 1 and "no_such_fix_style" in logged[0]
    assert logged[0] in res.stderr
    message = logged[0][len("ERROR: "):]
    assert status_of(b) == f"failed: LIGGGHTS: {message} at step 5"
    assert summary_of(b)["status"] == f"failed: LIGGGHTS: {message} at step 5"


def _no_dac_prefix() -> tuple[str, ...]:
    """A command prefix under which permission bits hold (root drops its override)."""
    if os.geteuid() != 0:
        return ()
    exe = shutil.which("setpriv")
    if exe is None:
        pytest.skip("root without setpriv: permission bits cannot deny anything here")
    caps = "-dac_override,-dac_read_search"
    return (exe, f"--inh-caps={caps}", f"--bounding-set={caps}")


def test_unreadable_scene_and_unwritable_out_are_one_line(tmp_path):
    prefix = _no_dac_prefix()
    scene = write_scene(tmp_path, scene_dict(steps=5))
    locked = tmp_path / "locked.toml"
    shutil.copy(scene, locked)
    locked.chmod(0)
    res = run_cli(locked, "--out", tmp_path / "o", prefix=prefix)
    assert res.returncode == 2 and res.stderr.strip().count("\n") == 0
    assert "cannot be read: permission denied" in res.stderr
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    res = run_cli(scene, "--out", ro / "out", prefix=prefix)
    assert res.returncode == 2 and res.stderr.strip().count("\n") == 0
    assert "is not writable" in res.stderr and "ermission denied" in res.stderr


# ------------------------------------------------------------------ in-process refusals

def run_main(argv: list[str]) -> int:
    import argparse

    from coupling.run_cli import add_arguments, main

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    return main(parser.parse_args([*map(str, argv), "--no-progress", "--no-plot"]))


def test_out_path_problems_are_one_line(tmp_path, capsys):
    scene = write_scene(tmp_path, scene_dict(steps=5))
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    for out, words in ((a_file, "is a file, not a folder"),
                       (a_file / "sub" / "out", "is a file, so no folder can be made")):
        assert run_main([scene, "--out", out]) == 2
        err = capsys.readouterr().err
        assert words in err and err.strip().count("\n") == 0 and "Traceback" not in err
    assert run_main([scene, "--out", tmp_path / "x", "--resume", "--overwrite"]) == 2
    assert "exclude each other" in capsys.readouterr().err


def test_scene_file_problems_are_one_line(tmp_path, capsys):
    folder = tmp_path / "scene_dir"
    folder.mkdir()
    latin1 = tmp_path / "latin1.toml"
    latin1.write_bytes('description = "d\xe9j\xe0 vu"\n'.encode("latin-1"))
    for path, words in ((folder, "is a directory"), (latin1, "is not UTF-8 text (byte 0xe9"),
                        (tmp_path / "missing.toml", "does not exist")):
        assert run_main([path, "--out", tmp_path / "o"]) == 2
        err = capsys.readouterr().err
        assert words in err and err.strip().count("\n") == 0 and "Traceback" not in err


def test_second_run_into_the_same_out_is_refused_or_overwritten(reference, tmp_path, capsys):
    _, scene, a = reference
    assert run_main([scene, "--out", a]) == 2
    err = capsys.readouterr().err
    assert "already holds a run" in err and "--resume" in err and "--overwrite" in err
    # --overwrite removes what a run wrote, keeps the packing cache and foreign files
    out = tmp_path / "old"
    shutil.copytree(a, out)
    (out / "particle_response.png").write_bytes(b"png")
    (out / "packed_state.npz").write_bytes(b"cache")
    (out / "notes.txt").write_text("mine")
    from coupling.run_cli import prepare_out

    assert prepare_out(out, resume=False, overwrite=True) is None
    err = capsys.readouterr().err
    assert "removed" in err and "checkpoint.npz" in err and "particle_response.png" in err
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "packed_state.npz"]
    assert "packed_state.npz (packing cache)" in err and "notes.txt (not written" in err
    problem = prepare_out(out, resume=False, overwrite=False)  # still not empty
    assert problem is not None and "notes.txt" in problem
    (out / "notes.txt").unlink()  # a packing cache alone is no reason to refuse
    assert prepare_out(out, resume=False, overwrite=False) is None


def test_threads_beyond_numbas_pool_are_refused(tmp_path, capsys):
    import numba

    scene = write_scene(tmp_path, scene_dict(steps=5))
    too_many = int(numba.config.NUMBA_NUM_THREADS) + 1
    assert run_main([scene, "--out", tmp_path / "o", "--threads", too_many]) == 2
    assert "exceeds numba's thread pool" in capsys.readouterr().err
    assert run_main([scene, "--out", tmp_path / "o", "--threads", 0]) == 2
    assert "--threads must be an integer >= 1" in capsys.readouterr().err


# ------------------------------------------------------------------ contacts

#: DEM step of the bundled fracture scenes [s] (0.15 Rayleigh times).
FRACTURE_DT_S = 6.666666666666667e-8


def fracture_contact_dict(steps: int, checkpoint_interval: int = 70) -> dict:
    """The bundled 10 % fracture scene without fluid, all 86 particles pushed onto the
    lower rough wall (E_z = -1e11 cos(w t) N/C, Coulomb off): they reach it after ~270
    DEM steps and touch it, on and off, from then on."""
    d = tomllib.loads(bundled_scene_text("fracture_10"))
    d["fluid"] = {"enabled": False}
    for key in ("lattice", "body_force"):
        d.pop(key)
    d["dem"] = {"dt_s": FRACTURE_DT_S}
    d["run"] = {"seconds": steps * FRACTURE_DT_S}
    d["output"] = {"particles_interval": 10, "fields_interval": 0,
                   "checkpoint_interval": checkpoint_interval, "checkpoint_every_s": 0.0}
    d["fields"]["electric"].update(amplitude_n_c=[0.0, 0.0, 1e11], phase_rad=-0.5 * np.pi)
    d["coulomb"]["enabled"] = False
    return d


@pytest.mark.parametrize("interval, kill, resumed", [(70, 450, 420), (65, 460, 455)])
def test_fracture_with_wall_contacts_killed_and_resumed_is_bitwise(tmp_path, interval, kill,
                                                                   resumed):
    """SIGKILL at step ``kill`` of 500, resume from the checkpoint at step ``resumed``,
    written while particles press on the rough mesh wall: LIGGGHTS' contact history comes
    back from its restart file and the records equal the uninterrupted run's bit for bit.
    At 455 the checkpoint falls between two records (every 10 steps), so the mean wall
    force recorded at 460 needs the sums over 451-455 that the checkpoint keeps."""
    steps = 500
    scene = write_scene(tmp_path, fracture_contact_dict(steps, interval))
    a, b = tmp_path / "A", tmp_path / "B"
    res = run_cli(scene, "--out", a)
    assert res.returncode == 0, res.stderr[-3000:]
    with open_results(a / "results.h5") as f:
        lower = f["walls/lower"][...]
        wall_steps = f["walls/step"][...]
    # DEM-only walls are recorded with the particles: each record is the mean force over
    # the 10 steps up to it, so the records at steps 420-450 show contact in 411-450
    touching = np.abs(lower).sum(axis=1) > 0
    assert touching[(wall_steps >= 420) & (wall_steps <= 450)].all()
    b.mkdir()
    shutil.copy(a / "packed_state.npz", b)  # the same packing, without packing again
    res = run_cli(scene, "--out", b, hook=f"{kill}:SIGKILL")
    assert res.returncode == -signal.SIGKILL
    res = run_cli(scene, "--out", b, "--resume")
    assert res.returncode == 0, res.stderr[-3000:]
    assert summary_of(b)["resumed_from_step"] == resumed
    ra, rb = records(a), records(b)
    assert np.array_equal(rb["walls/step"], np.arange(10, steps + 1, 10))
    assert np.array_equal(rb["particles/step"], np.arange(0, steps + 1, 10))
    for name in ra:
        assert np.array_equal(ra[name], rb[name]), name
