"""Where numba caches the compiled kernels (:func:`lbm.numba_cache_fallback`)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import lbm

PROBE = '''from numba import njit


@njit(cache=True)
def plus_one(x):
    return x + 1
'''


def test_user_choice_and_writable_package_keep_numbas_default(tmp_path):
    assert lbm.numba_cache_fallback({"NUMBA_CACHE_DIR": str(tmp_path)}, tmp_path,
                                    writable=lambda folder: False) is None
    assert lbm.numba_cache_fallback({}, tmp_path, writable=lambda folder: True) is None


def test_read_only_package_falls_back_to_the_user_cache(tmp_path):
    seen = []

    def read_only(folder):
        seen.append(folder)
        return False

    env = {"XDG_CACHE_HOME": str(tmp_path / "xdg")}
    got = lbm.numba_cache_fallback(env, tmp_path / "pkg", writable=read_only)
    assert got == tmp_path / "xdg" / "emlbdem" / "numba"
    assert seen == [tmp_path / "pkg" / "__pycache__"]
    home = lbm.numba_cache_fallback({}, tmp_path / "pkg", writable=read_only)
    assert home == Path.home() / ".cache" / "emlbdem" / "numba"


def test_a_file_in_the_way_of_pycache_is_not_writable(tmp_path):
    (tmp_path / "__pycache__").write_text("")
    assert not lbm._writable(tmp_path / "__pycache__")
    assert lbm._writable(tmp_path / "fresh" / "__pycache__")


def _run_probe(pkg: Path, xdg: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env.update(PYTHONPATH=str(pkg), XDG_CACHE_HOME=str(xdg), NUMBA_NUM_THREADS="1")
    # numba first: lbm then sets the folder in numba.config as well as in the environment
    code = "import numba, lbm, lbm._probe; assert lbm._probe.plus_one(1) == 2"
    # cwd: python -c puts it first on sys.path, ahead of PYTHONPATH
    return subprocess.run([sys.executable, "-c", code], env=env, cwd=pkg,
                          capture_output=True, text=True, timeout=300, check=True)


def test_kernels_of_a_read_only_package_are_cached_in_the_user_folder(tmp_path):
    """A copy of the package whose ``__pycache__`` cannot be created (a file is in the
    way, which stops root too): the kernels land below ``$XDG_CACHE_HOME``, and the
    first process says where, the next one does not."""
    pkg = tmp_path / "site"
    shutil.copytree(Path(lbm.__file__).parent, pkg / "lbm",
                    ignore=shutil.ignore_patterns("__pycache__"))
    (pkg / "lbm" / "_probe.py").write_text(PROBE)
    (pkg / "lbm" / "__pycache__").write_text("")
    xdg = tmp_path / "xdg"
    folder = xdg / "emlbdem" / "numba"
    first = _run_probe(pkg, xdg)
    assert "is not writable" in first.stderr and str(folder) in first.stderr
    assert list(folder.rglob("_probe.plus_one-*.nbi")), list(xdg.rglob("*"))
    second = _run_probe(pkg, xdg)
    assert "is not writable" not in second.stderr
