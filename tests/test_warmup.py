"""The compile log and notice (:mod:`coupling.warmup`) and ``emlbdem warmup``."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

import pytest
from numba import njit
from numba.core import event
from scene_fixtures import SMALL_CHARGED_BOX, dump_toml, with_sections

from coupling import run_loop, warmup
from coupling.driver import CoupledSimulation
from coupling.scene import scene_from_dict

NOTICE = "compiling kernels for this machine, once"


def test_compile_log_records_each_new_signature_once():
    @njit
    def inner(x):
        return x * 2

    @njit
    def outer(x):
        return inner(x) + 1

    firsts = []
    with warmup.compile_log(lambda: firsts.append(1)) as log:
        assert outer(1) == 3
        n = len(log.records)
        assert outer(2) == 5  # same signature: no compilation
        assert len(log.records) == n
        assert outer(1.5) == 4.0  # a float64 signature: compiled
    assert firsts == [1]
    names = [r[0].rsplit(".", 1)[-1] for r in log.records]
    assert names.count("outer") == 2 and names.count("inner") == 2
    table = {name.rsplit(".", 1)[-1]: (n, s) for name, n, s, _cpu in log.table()}
    assert table["outer"][0] == 2 and table["inner"][0] == 2
    top = [r for r in log.records if r[3] == 0]
    # the outer compilations hold the inner ones: the total counts each second once
    assert log.seconds == sum(r[1] for r in top)
    assert log.cpu_seconds == sum(r[5] for r in top)
    # ... and every compilation's own CPU second once: the own parts add up to the total
    # (the outer compile's own CPU alone leaves out the inner one's)
    assert log.cpu_seconds == pytest.approx(sum(r[4] for r in log.records), rel=1e-9)
    assert all(r[2] <= r[1] and 0.0 <= r[4] <= r[5] for r in log.records)
    assert outer(3) == 7 and len(log.records) == 4  # uninstalled: nothing more recorded


PROBE = """
import sys
sys.path.insert(0, sys.argv[1])
from coupling import warmup
with warmup.compile_log() as log:
    import probe_mod
    assert probe_mod.plus_one(1) == 2
print(len(log.records))
"""


def test_a_kernel_loaded_from_the_disk_cache_is_not_a_compile(tmp_path):
    (tmp_path / "probe_mod.py").write_text(
        "from numba import njit\n\n\n@njit(cache=True)\ndef plus_one(x):\n    return x + 1\n")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"), NUMBA_NUM_THREADS="1")
    counts = [subprocess.run([sys.executable, "-c", PROBE, str(tmp_path)], env=env,
                             capture_output=True, text=True, check=True, timeout=300).stdout
              for _ in range(2)]
    assert [c.split()[-1] for c in counts] == ["1", "0"]


def _scene():
    return scene_from_dict({**SMALL_CHARGED_BOX, "run": {"seconds": 4 * 9e-4}})


def test_a_run_that_compiles_says_so_once_and_its_bar_leaves_the_compile_out(
        tmp_path, monkeypatch, capsys):
    """The first step compiles (a numba compile event lasting 1.5 s): one notice line, and
    the bar's elapsed time leaves those 1.5 s out."""
    sim = CoupledSimulation(_scene(), tmp_path / "out", progress=True)
    step = sim._coupled_step
    calls = []

    def first_step_compiles(h5, vtk):
        if not calls:
            with event.trigger_event("numba:compile", data={"dispatcher": step}):
                time.sleep(1.5)
        calls.append(1)
        return step(h5, vtk)

    bars = []

    def keep_bar(s):
        bars.append(run_loop._progress_bar.__wrapped__(s))
        return bars[-1]

    keep_bar.__wrapped__ = run_loop._progress_bar
    monkeypatch.setattr(run_loop, "_progress_bar", keep_bar)
    monkeypatch.setattr(sim, "_coupled_step", first_step_compiles)
    with sim:
        summary = sim.run()
    elapsed = bars[0].format_dict["elapsed"]
    assert summary.status == "completed" and len(calls) == sim.n_steps == 4
    assert capsys.readouterr().err.count(NOTICE) == 1
    assert elapsed < 1.5, elapsed


def test_warm_scene_runs_one_step_in_a_scratch_folder(tmp_path, monkeypatch, capsys):
    toml = tmp_path / "small.toml"
    # the shared small scene, without per-step particle output, for 0.1 s
    scene = {k: v for k, v in SMALL_CHARGED_BOX.items() if k != "output"}
    toml.write_text(dump_toml(with_sections(scene, run={"seconds": 0.1})))
    (tmp_path / "scratch").mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "scratch"))
    steps = []
    real = CoupledSimulation._coupled_step

    def compiling_step(self, h5, vtk):  # a step that compiles for 0.2 s
        steps.append(self.step)
        with event.trigger_event("numba:compile", data={"dispatcher": real}):
            time.sleep(0.2)
        return real(self, h5, vtk)

    monkeypatch.setattr(CoupledSimulation, "_coupled_step", compiling_step)
    r = warmup.warm_scene(str(toml))
    assert steps == [0]  # one coupled step of the ~111 the scene asks for
    assert r["scene"] == str(toml) and r["seconds"] > 0.0
    assert r["compile_s"] >= 0.2
    assert any(name.endswith("_coupled_step") and n == 1 for name, n, _s, _c in r["kernels"])
    assert NOTICE not in capsys.readouterr().err  # warmup reports the compilations itself
    assert list((tmp_path / "scratch").iterdir()) == []  # the scratch folder is gone


def test_warmup_refuses_a_bad_scene_before_compiling(tmp_path, capsys):
    from coupling.cli import main

    assert main(["warmup", "--scene", str(tmp_path / "missing.toml")]) == 2
    err = capsys.readouterr().err
    assert "missing.toml" in err and "not a bundled scene (default, " in err
    assert main(["warmup", "--jobs", "0"]) == 2
    assert "--jobs must be an integer >= 1, got 0" in capsys.readouterr().err
