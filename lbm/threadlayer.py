"""Which numba threading layer runs the ``parallel=True`` kernels: OpenMP first.

numba picks its threading layer at the first parallel launch of a process, by default in
the order TBB, OpenMP, workqueue.  Debian's ``liggghts`` package pulls in VTK, and VTK
pulls in ``libtbb12``, so on the machines this package is installed on numba picks TBB.
With that TBB (Debian 12, 2021.8) and numba 0.68 a parallel launch costs about 100 us
from the start, and for small loops the cost grows with every launch, without bound.
Measured on a 2-core VM, a ``prange`` adding 1 to an array, mean per call over blocks of
5000 calls:

===================  ============  ============  ==============
layer, array size    calls 1-5k    calls 20-25k  calls 115-120k
===================  ============  ============  ==============
tbb, 512             104-124 us    1.1-1.6 ms    12.6 ms
tbb, 100 000         101 us        486 us        --
tbb, 2 000 000       552 us        561 us        --
omp, 512             2.5 us        2.5 us        --
workqueue, 512       28 us         32 us         --
===================  ============  ============  ==============

Small lattices pay most: an 8^3 IMB box took 1.8 ms per step over its first thousand
steps and 8 ms per step by its eighth thousand (0.1 ms with OpenMP), and the test suite,
full of small cases, took about 9 minutes (with a kernel module recompiling) against
1 min 52 s with OpenMP (warm cache).  On the fracture_35 lattice
(80 x 80 x 46) the coupled step was 8.1-8.6 ms with TBB and 7.5-7.7 ms with OpenMP over
3000 steps, without growth.

:func:`configure` therefore puts OpenMP first (then workqueue, then TBB) in
``numba.config.THREADING_LAYER_PRIORITY``; :mod:`lbm` calls it on import, before it
defines any kernel. It changes nothing when

* the user set ``NUMBA_THREADING_LAYER`` or ``NUMBA_THREADING_LAYER_PRIORITY`` (their
  choice wins);
* a threading layer was already chosen in this process (some other code ran a parallel
  kernel first): :func:`current_layer` then reports which one.

OpenMP's worker threads spin for a while after each parallel region (``GOMP_SPINCOUNT``),
which makes back-to-back launches cheap but is ruinous when more threads want to run
than there are cores.  Two processes running the same 3000-step 8^3 IMB loop at once on
two cores took 45.8 s each with two threads apiece, against 0.45 s for one alone and
0.46 s each with one thread apiece.  ``OMP_WAIT_POLICY=PASSIVE`` avoids that but made
the fracture_35 coupled step 16 % slower alone (median 9.2 vs 7.9 ms per step, three
alternating runs of 500 steps each).  The default stays active; the package's own
parallel runs (:mod:`coupling.studies.sweep`,
:mod:`coupling.studies.stability`) give each child process its share of the cores with
:func:`child_environment` instead.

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
    try:
        numba.threading_layer()  # raises ValueError before the first parallel launch
    except ValueError:
        return False
    return True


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
    try:
        return numba.threading_layer()
    except ValueError:  # not chosen yet
        return None


def child_environment(concurrent_runs: int, environ: dict | None = None,
                      cpus: int | None = None) -> dict[str, str]:
    """Environment for one of ``concurrent_runs`` child processes that run at the same
    time: ``NUMBA_NUM_THREADS`` = max(1, cpus // concurrent_runs), so that together they do
    not ask for more threads than there are cores (see the module docstring).

    Parameters
    ----------
    concurrent_runs : int >= 1, how many such children run at once.
    environ : the environment to copy (``os.environ`` by default); a
        ``NUMBA_NUM_THREADS`` already in it is kept (the user's choice wins).
    cpus : cores to share (``os.cpu_count()`` by default).
    """
    if isinstance(concurrent_runs, bool) or not isinstance(concurrent_runs, int) \
            or concurrent_runs < 1:
        raise ValueError(f"concurrent_runs must be an int >= 1, got {concurrent_runs!r}")
    env = dict(os.environ if environ is None else environ)
    if "NUMBA_NUM_THREADS" not in env:
        n = cpus if cpus is not None else (os.cpu_count() or 1)
        env["NUMBA_NUM_THREADS"] = str(max(1, n // concurrent_runs))
    return env
