"""``emlbdem bench lbm``: MLUPS of the fused LBM step against the memory-bandwidth bound.

For each size (a periodic cube), dtype and scheme it times, in the same process, (1)
:func:`lbm.kernels.copy15`, which only streams 15 arrays in and 15 out per cell between
two buffers (the bandwidth ceiling of a two-array step), and (2) the solver step.  The
``"aa"`` scheme (:mod:`lbm.aa`) updates one buffer in place and skips the write-allocate
reads of a second one, so its ``fraction_of_bound`` may exceed 1.  MLUPS is the
median over ``--repeats`` repeats (after a warm-up) of million lattice-node updates per
second; the repeats of the bound and of the step alternate, and ``fraction_of_bound`` is
the median of the per-repeat ratios (step MLUPS / bound MLUPS of the same repeat).  One
JSON record per (size, dtype, scheme)::

    size, dtype, scheme, threads, steps_per_repeat, repeats, mlups, mlups_repeats,
    bound_mlups, fraction_of_bound, bytes_per_cell, compile_s, vector_width_bits

``bytes_per_cell`` is the resident population + mask memory per node; ``compile_s`` is
the first call's time beyond one warm step (numba compilation or loading from the disk
cache), reported apart from the timings.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numba
import numpy as np

from lbm.kernels import copy15
from lbm.simd import vector_width
from lbm.solver import SCHEMES, LBMSolver, aligned_empty
from lbm.threadlayer import current_layer

_DTYPES = {"float64": np.float64, "float32": np.float32}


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

                copy15(bufs[0], bufs[1])  # compile / load
                (_, steps), (bound, mlups) = _time_interleaved(
                    (run_copy, solver.step), cells, repeats, seconds)
                solver.check_health()
                m, b = statistics.median(mlups), statistics.median(bound)
                fraction = statistics.median(k / c for k, c in zip(mlups, bound))
                records.append({
                    "size": n, "dtype": dtype_name, "scheme": scheme,
                    "threads": numba.get_num_threads(), "steps_per_repeat": steps,
                    "repeats": repeats, "mlups": m, "mlups_repeats": mlups,
                    "bound_mlups": b, "bound_mlups_repeats": bound,
                    "fraction_of_bound": fraction,
                    "bytes_per_cell": solver.bytes_per_cell, "compile_s": compile_s,
                    "vector_width_bits": vector_width(),
                    "threading_layer": current_layer(),
                })
                del solver, bufs, run_copy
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
              f"{'bound':>8} {'frac':>6} {'B/cell':>7} {'compile_s':>9}")
        for r in records:
            print(f"{r['size']:>5} {r['dtype']:>8} {r['scheme']:>10} {r['threads']:>3} "
                  f"{r['mlups']:>8.1f} {r['bound_mlups']:>8.1f} "
                  f"{r['fraction_of_bound']:>6.3f} {r['bytes_per_cell']:>7.1f} "
                  f"{r['compile_s']:>9.2f}")
    return 0
