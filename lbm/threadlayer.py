"""Which numba threading layer runs the ``parallel=True`` kernels: OpenMP first.

numba picks its threading layer at the first parallel launch of a process, by default in
the order TBB, OpenMP, workqueue.  Debian's ``liggghts`` package pulls in VTK, and VTK
pulls in ``libtbb12``, so on the machines this package is installed on numba picks TBB.
With that TBB (Debian 12, 2021.8) and numba 0.68, the cost of *launching* a parallel
region grows with every launch, without bound. Measured on a 2-core VM, for a
``prange`` over 512 doubles, in blocks of 5000 calls:

=========  ============  =============  ==============
layer      calls 1-5k    calls 45-50k   calls 115-120k
=========  ============  =============  ==============
tbb        104 us        3.1 ms         12.6 ms
omp        2.5 us        2.5 us         --
workqueue  28 us         30 us          --
=========  ============  =============  ==============

A coupled step launches about ten parallel kernels, so with TBB a run slows down step
after step: an 8^3 IMB box took 1.8 ms per step over its first thousand steps and 8 ms
per step by its eighth thousand, all of it in kernel launches. OpenMP costs a constant
2.5 us a launch.

:func:`configure` therefore puts OpenMP first (then workqueue, then TBB) in
``numba.config.THREADING_LAYER_PRIORITY``; :mod:`lbm` calls it on import, before it
defines any kernel. It changes nothing when

* the user set ``NUMBA_THREADING_LAYER`` or ``NUMBA_THREADING_LAYER_PRIORITY`` (their
  choice wins);
* a threading layer was already chosen in this process (some other code ran a parallel
  kernel first): :func:`current_layer` then reports which one.

The GNU OpenMP runtime is not fork-safe: a process that forks after running a parallel
kernel must not run parallel kernels in the child. This package starts its child
processes with ``subprocess`` (a fresh interpreter) and dask's worker processes are
spawned, so neither forks a process that has run kernels.
"""

from __future__ import annotations

import os

import numba

#: The order in which :func:`configure` asks numba to try the threading layers.
PREFERRED_ORDER: list[str] = ["omp", "workqueue", "tbb"]

_USER_SETTINGS = ("NUMBA_THREADING_LAYER", "NUMBA_THREADING_LAYER_PRIORITY")


def _layer_chosen() -> bool:
    from numba.np.ufunc import parallel
    return bool(parallel._is_initialized)


def configure(environ: dict | None = None) -> bool:
    """Put OpenMP first in numba's threading-layer priority (see the module docstring
    for when it does nothing).

    Parameters
    ----------
    environ : dict, optional
        The environment to look for the user's own numba settings in
        (``os.environ`` by default).

    Returns
    -------
    bool
        Whether the priority was changed.
    """
    env = os.environ if environ is None else environ
    if any(name in env for name in _USER_SETTINGS):
        return False
    if str(numba.config.THREADING_LAYER).lower() != "default" or _layer_chosen():
        return False
    numba.config.THREADING_LAYER_PRIORITY = list(PREFERRED_ORDER)
    return True


def current_layer() -> str | None:
    """The threading layer numba chose in this process, or None before the first
    parallel launch."""
    if not _layer_chosen():
        return None
    return numba.threading_layer()
