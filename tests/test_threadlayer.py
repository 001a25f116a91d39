"""numba threading layer: OpenMP first, the user's own setting respected (lbm.threadlayer)."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys

import numba
import numpy as np
import pytest

from lbm import threadlayer

_CHILD = """
import numba, numpy as np
import lbm
from lbm.kernels import copy15
a = np.ones((15, 2, 2, 8)); b = np.empty_like(a)
copy15(a, b)                      # a parallel kernel of the package
print(numba.threading_layer())
"""


def _layer_in_child(**env_values: str) -> str:
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_THREADING")}
    env.update(env_values)
    out = subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True,
                         env=env, check=True, timeout=300)
    return out.stdout.strip().splitlines()[-1]


def _omp_available() -> bool:
    return importlib.util.find_spec("numba.np.ufunc.omppool") is not None


def test_user_settings_win():
    for name in ("NUMBA_THREADING_LAYER", "NUMBA_THREADING_LAYER_PRIORITY"):
        assert threadlayer.configure({name: "tbb"}) is False


def test_no_change_once_a_layer_is_chosen():
    # the test process has run kernels already (conftest imports lbm; other tests ran):
    # make sure one launch happened, then configure must leave numba alone
    from lbm.kernels import copy15

    a = np.ones((15, 1, 1, 4))
    copy15(a, np.empty_like(a))
    before = list(numba.config.THREADING_LAYER_PRIORITY)
    assert threadlayer.configure({}) is False
    assert numba.config.THREADING_LAYER_PRIORITY == before
    assert threadlayer.current_layer() == numba.threading_layer()


def test_import_puts_openmp_first():
    expected = "omp" if _omp_available() else "workqueue"
    assert _layer_in_child() == expected
    assert _layer_in_child(NUMBA_THREADING_LAYER="workqueue") == "workqueue"


def test_child_environment_shares_the_cores():
    env = threadlayer.child_environment(2, {"PATH": "/bin"}, cpus=16)
    assert env == {"PATH": "/bin", "NUMBA_NUM_THREADS": "8"}
    assert threadlayer.child_environment(3, {}, cpus=2)["NUMBA_NUM_THREADS"] == "1"
    assert threadlayer.child_environment(1, {}, cpus=2)["NUMBA_NUM_THREADS"] == "2"
    # the user's own setting wins
    assert threadlayer.child_environment(2, {"NUMBA_NUM_THREADS": "4"},
                                         cpus=2)["NUMBA_NUM_THREADS"] == "4"
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(ValueError, match="concurrent_runs must be an int >= 1"):
            threadlayer.child_environment(bad, {})


def test_sweep_points_get_their_share_of_the_cores(monkeypatch):
    """run_point hands the subprocess 1 / concurrent_runs of the cores (no subprocess is
    started here: subprocess.run is replaced)."""
    from coupling.studies import sweep

    seen = {}

    def fake_run(cmd, **kwargs):
        seen["env"] = kwargs["env"]
        raise sweep.subprocess.TimeoutExpired(cmd, 1.0)

    monkeypatch.delenv("NUMBA_NUM_THREADS", raising=False)
    monkeypatch.setattr(sweep.subprocess, "run", fake_run)
    point = sweep.SweepPoint(key="p", scene={}, analysis="x:y")
    rec = sweep.run_point(point, timeout_s=1.0, concurrent_runs=os.cpu_count() or 1)
    assert rec["status"] == "failed" and seen["env"]["NUMBA_NUM_THREADS"] == "1"
