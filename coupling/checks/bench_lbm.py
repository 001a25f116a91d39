"""``emlbdem bench lbm``: MLUPS of the fused LBM step against memory-bandwidth bounds.

For each size (a periodic cube), dtype and scheme it times, in the same process and
interleaved repeat by repeat, the solver step and two bandwidth bounds:

* the **copy bound** :func:`lbm.kernels.copy15`, which only streams 15 arrays in and 15
  out per cell between two buffers: the traffic of a two-array step (15 reads, 15 writes
  and, on write-allocate caches, 15 reads of the destination lines: 45 values per cell);
* the **in-place bound** :func:`rmw15_in_place`, a read-modify-write of the 15 arrays of
  one buffer: the traffic of the ``"aa"`` scheme (:mod:`lbm.aa`), which updates one
  buffer in place (15 reads and 15 writes of lines already read: 30 values per cell,
  2/3 of the copy's).

Each record rates the step against the common copy bound (``fraction_of_bound``, which
may exceed 1 for ``"aa"``: it moves less data than the copy) and against the bound of its
own traffic (``fraction_of_own_bound``: the copy for ``"two_array"``, the in-place pass
for ``"aa"``).  MLUPS is the median over ``--repeats`` repeats (after a warm-up) of
million lattice-node updates per second; the fractions are the medians of the per-repeat
ratios (step MLUPS / bound MLUPS of the same repeat).  One JSON record per (size,
dtype, scheme)::

    size, dtype, scheme, threads, steps_per_repeat, repeats, mlups, mlups_repeats,
    bound_mlups, bound_mlups_repeats, fraction_of_bound, own_bound, own_bound_mlups,
    own_bound_mlups_repeats, fraction_of_own_bound, bytes_per_cell, compile_s,
    vector_width_bits, threading_layer

``own_bound`` names the bound of the scheme's traffic (``"copy15"`` or
``"rmw15_in_place"``).  ``bytes_per_cell`` is the resident population + mask memory per
node; ``compile_s`` is the first call's time beyond one warm step (numba compilation or
loading from the disk cache), reported apart from the timings.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numba
import numpy as np
from numba import njit, prange

from lbm.kernels import copy15
from lbm.simd import vector_width
from lbm.solver import SCHEMES, LBMSolver, aligned_empty
from lbm.threadlayer import current_layer

_DTYPES = {"float64": np.float64, "float32": np.float32}
#: The bound of each scheme's own memory traffic (module docstring).
OWN_BOUND: dict[str, str] = {"two_array": "copy15", "aa": "rmw15_in_place"}


@njit(cache=True, parallel=True)
def rmw15_in_place(buf: np.ndarray, scale: float) -> None:
    """In-place bound: read, scale and write back 15 arrays per cell of one buffer.

    The loop nest of :func:`lbm.kernels.copy15` (prange over z, x innermost) on a single
    buffer: 15 reads and 15 writes per cell, the traffic of the ``"aa"`` scheme's step.
    ``scale`` is a run-time argument (1.0 in the bench) so the compiler cannot drop the
    stores.

    Parameters
    ----------
    buf : array (15, nz, ny, nx), updated in place (``buf *= scale``).
    scale : factor applied to every value.
    """
    nz, ny, nx = buf.shape[1:]
    for k in prange(nz):
        for j in range(ny):
            for i in range(nx):
                for q in range(15):
                    buf[q, k, j, i] = buf[q, k, j, i] * scale


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``emlbdem bench lbm``."""
    parser.add_argument("--sizes", type=int, nargs="+", default=[64, 128, 192],
                        help="cube edge lengths in nodes (default: 64 128 192)")
    parser.add_argument("--dtypes", nargs="+", default=["float64", "float32"],
                        choices=sorted(_DTYPES), help="population precisions")
    parser.add_argument("--schemes", nargs="+", default=list(SCHEMES), choices=SCHEMES,
                        help="streaming schemes")
    parser.add_argument("--repeats", type=int, default=5, help="timed repeats (>= 5 "
                        "recommended; the median is reported)")
    parser.add_argument("--seconds", type=float, default=0.5,
                        help="target duration of one repeat; sets the steps per repeat")
    parser.add_argument("--threads", type=int, default=None,
                        help="numba threads (default: numba's default)")
    parser.add_argument("--tau", type=float, default=0.8, help="relaxation time")
    parser.add_argument("--json", action="store_true", help="print the records as JSON")


def _time_interleaved(fns, cells: int, repeats: int,
                      seconds: float) -> tuple[list[int], list[list[float]]]:
    """Steps per repeat and the MLUPS of each repeat of each ``fn(steps)`` of ``fns``.

    The repeats alternate between the functions (repeat 1 of each, then repeat 2 of
    each, ...), so that a bound and a kernel of the same repeat see the same machine
    state: this shared VM's bandwidth drifts by tens of percent within a minute.
    """
    steps = []
    for fn in fns:
        t0 = time.perf_counter()
        fn(1)
        one = max(time.perf_counter() - t0, 1e-6)
        steps.append(max(1, round(seconds / one)))
        fn(steps[-1])  # warm-up at the timed length
    out: list[list[float]] = [[] for _ in fns]
    for _ in range(repeats):
        for fn, n, res in zip(fns, steps, out):
            t0 = time.perf_counter()
            fn(n)
            res.append(cells * n / (time.perf_counter() - t0) / 1e6)
    return steps, out


def run_benchmark(sizes: list[int], dtypes: list[str], schemes: list[str], repeats: int,
                  seconds: float, tau: float) -> list[dict]:
    """Time every combination; returns the JSON records (see the module docstring)."""
    records = []
    for dtype_name in dtypes:
        for scheme in schemes:
            for n in sizes:
                solver = LBMSolver((n, n, n), tau, periodic=True, body_force=(1e-6, 0.0, 0.0),
                                   dtype=_DTYPES[dtype_name], scheme=scheme)
                cells = n ** 3
                t0 = time.perf_counter()
                solver.step(1)
                first = time.perf_counter() - t0
                t0 = time.perf_counter()
                solver.step(1)
                compile_s = max(first - (time.perf_counter() - t0), 0.0)

                # the bound streams between two buffers of its own (64-byte aligned like
                # the solver's), whichever scheme the solver uses
                bufs = [aligned_empty((15, n, n, n), solver.dtype) for _ in range(2)]
                for b in bufs:
                    b.fill(1.0 / 15.0)

                def run_copy(steps: int, b: list = bufs) -> None:
                    for _ in range(steps):
                        copy15(b[0], b[1])
                        b.reverse()

                def run_in_place(steps: int, b: np.ndarray = bufs[0]) -> None:
                    for _ in range(steps):
                        rmw15_in_place(b, 1.0)

                copy15(bufs[0], bufs[1])  # compile / load
                rmw15_in_place(bufs[0], 1.0)
                (_, _, steps), (bound, in_place, mlups) = _time_interleaved(
                    (run_copy, run_in_place, solver.step), cells, repeats, seconds)
                solver.check_health()
                m, b = statistics.median(mlups), statistics.median(bound)
                fraction = statistics.median(k / c for k, c in zip(mlups, bound))
                own = bound if OWN_BOUND[scheme] == "copy15" else in_place
                own_fraction = statistics.median(k / c for k, c in zip(mlups, own))
                records.append({
                    "size": n, "dtype": dtype_name, "scheme": scheme,
                    "threads": numba.get_num_threads(), "steps_per_repeat": steps,
                    "repeats": repeats, "mlups": m, "mlups_repeats": mlups,
                    "bound_mlups": b, "bound_mlups_repeats": bound,
                    "fraction_of_bound": fraction,
                    "own_bound": OWN_BOUND[scheme],
                    "own_bound_mlups": statistics.median(own),
                    "own_bound_mlups_repeats": own,
                    "fraction_of_own_bound": own_fraction,
                    "bytes_per_cell": solver.bytes_per_cell, "compile_s": compile_s,
                    "vector_width_bits": vector_width(),
                    "threading_layer": current_layer(),
                })
                del solver, bufs, run_copy, run_in_place
    return records


def main(args: argparse.Namespace) -> int:
    """Run the benchmark and print the records (JSON with ``--json``)."""
    if any(n < 2 for n in args.sizes):
        raise ValueError(f"--sizes must all be >= 2; got {args.sizes}")
    if args.repeats < 1:
        raise ValueError(f"--repeats must be >= 1; got {args.repeats}")
    if not args.seconds > 0:
        raise ValueError(f"--seconds must be > 0; got {args.seconds}")
    if args.threads is not None:
        if not 1 <= args.threads <= numba.config.NUMBA_NUM_THREADS:
            raise ValueError(f"--threads must be in [1, {numba.config.NUMBA_NUM_THREADS}]; "
                             f"got {args.threads}")
        numba.set_num_threads(args.threads)
    records = run_benchmark(args.sizes, args.dtypes, args.schemes, args.repeats,
                            args.seconds, args.tau)
    if args.json:
        print(json.dumps(records, indent=1))
    else:
        print(f"{'size':>5} {'dtype':>8} {'scheme':>10} {'thr':>3} {'MLUPS':>8} "
              f"{'copy':>8} {'frac':>6} {'own bound':>15} {'own':>8} {'frac':>6} "
              f"{'B/cell':>7} {'compile_s':>9}")
        for r in records:
            print(f"{r['size']:>5} {r['dtype']:>8} {r['scheme']:>10} {r['threads']:>3} "
                  f"{r['mlups']:>8.1f} {r['bound_mlups']:>8.1f} "
                  f"{r['fraction_of_bound']:>6.3f} {r['own_bound']:>15} "
                  f"{r['own_bound_mlups']:>8.1f} {r['fraction_of_own_bound']:>6.3f} "
                  f"{r['bytes_per_cell']:>7.1f} {r['compile_s']:>9.2f}")
    return 0
