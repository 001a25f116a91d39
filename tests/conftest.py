"""Shared pytest configuration."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

# Numba kernels are cached on disk; keep the cache inside the clone so CI starts clean.
os.environ.setdefault("NUMBA_CACHE_DIR", os.path.join(os.path.dirname(__file__), "..",
                                                      ".numba_cache"))
# Under pytest-xdist (``-n N``) every worker is one process: one numba thread each, since
# N processes with a thread per core each oversubscribe the machine (OpenMP threads spin).
if os.environ.get("PYTEST_XDIST_WORKER"):
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")

VALIDATION_DIR = Path(__file__).parent / "validation"


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Mark every test under ``tests/validation/`` ``validation``.

    ``tryfirst`` so that the mark is there before pytest's own ``-m`` selection runs.
    """
    for item in items:
        if VALIDATION_DIR in Path(item.path).parents:
            item.add_marker(pytest.mark.validation)
