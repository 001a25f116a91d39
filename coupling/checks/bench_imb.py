"""``emlbdem bench imb``: cost of the IMB-coupled step against the plain LBM step.

For each particle count (a/dx = 3, non-overlapping sites of a jittered cubic lattice) and
for the case where particles cover a given fraction of the volume, the same run times:

* ``plain_s``: the plain fused stream-collide step on the same grid, the solver's
  :func:`lbm.kernels.stream_collide_pull` (``baseline`` names it);
* ``imb_step_s``: :meth:`lbm.imb.IMBCoupling.step` with the default ``rows`` kernel
  (Eq. 14 + Eqs. 20-21), particles fixed; ``fused_step_s``: the same with the scalar
  ``fused`` reference kernel (``ratio_step_fused``);
* ``with_update_s``: one coupled step as the driver runs it,
  :meth:`~lbm.imb.IMBCoupling.update_particles` then :meth:`~lbm.imb.IMBCoupling.step`,
  every particle moving at its own constant velocity of ``--speed`` dx per step (random
  direction), averaged over ``--window`` consecutive steps so that footprint re-maps
  (every ``remap_tolerance / speed`` steps per particle) are counted at their real rate;
  with ``remap_tolerance`` = ``--remap-tolerance`` (default
  :data:`lbm.imb.SUGGESTED_REMAP_TOLERANCE`); ``with_update_exact_s`` the same with
  ``remap_tolerance = 0`` (every particle re-mapped every step, the class default);
* ``solid_fraction_s`` (``solid_fraction_exact_s``): the part of that per-step mean spent
  in footprint re-maps and the covered-node rebuild; ``solid_state_s``: in the per-node
  B / u_s update;
* ``ratio_step``: the median over repeats of the IMB step time over the plain step time,
  each repeat timing three plain steps and then three IMB steps (interleaved, so that both
  see the same machine state); ``ratio_with_update = with_update_s / plain_s``,
  ``ratio_with_update_exact = with_update_exact_s / plain_s``.

Each number is the median of ``--repeats`` timings (the machine is shared: medians).
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numba
import numpy as np

from lbm.equilibrium import equilibrium
from lbm.imb import SUGGESTED_REMAP_TOLERANCE, IMBCoupling
from lbm.simd import vector_width
from lbm.solver import aligned_empty
from lbm.threadlayer import current_layer

DEFAULT_COUNTS: tuple[int, ...] = (1, 100, 1000, 5000)


def lattice_sites(n_particles: int, size: int, radius: float, seed: int = 0) -> np.ndarray:
    """``n_particles`` non-overlapping centres (lattice units) in a periodic cube ``size``.

    Sites of the finest cubic lattice with at least ``n_particles`` sites whose spacing
    exceeds ``2 radius``, a random subset, jittered by up to a quarter of the gap.
    """
    per_side = math.ceil(n_particles ** (1.0 / 3.0) - 1e-9)
    spacing = size / per_side
    if spacing <= 2.0 * radius:
        raise ValueError(f"{n_particles} particles of radius {radius} do not fit in a cube "
                         f"of side {size} on a cubic lattice (--counts, --coverage, "
                         f"--size, --radius)")
    rng = np.random.default_rng(seed)
    g = (np.arange(per_side) + 0.5) * spacing
    sites = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    sites = sites[rng.choice(sites.shape[0], n_particles, replace=False)]
    jitter = 0.25 * (spacing - 2.0 * radius)
    return sites + rng.uniform(-jitter, jitter, sites.shape)


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def _interleaved(base, other, repeats: int, calls: int = 3) -> tuple[float, float, float]:
    """Median seconds per call of ``base`` and ``other`` and the median of their per-repeat
    ratio, each repeat timing ``calls`` calls of one then of the other, so that both see
    the same machine state (this VM's speed drifts by tens of percent between seconds)."""
    tb, to, ratio = [], [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            base()
        t1 = time.perf_counter()
        for _ in range(calls):
            other()
        t2 = time.perf_counter()
        tb.append((t1 - t0) / calls)
        to.append((t2 - t1) / calls)
        ratio.append((t2 - t1) / (t1 - t0))
    return float(np.median(tb)), float(np.median(to)), float(np.median(ratio))


def _plain_step(shape, tau):
    """(callable(f_src, f_dst), name) of the solver's plain fused step."""
    import inspect

    from lbm.kernels import kernel_constants, stream_collide_pull

    solid = np.zeros(shape, dtype=np.uint8)
    consts = kernel_constants(tau, (1e-6, 0.0, 0.0), "strack_cook", np.float64)
    extra = ()
    if "scratch" in inspect.signature(stream_collide_pull.py_func).parameters:
        from lbm.kernels import make_scratch

        extra = (make_scratch(shape[2], np.float64),)
    return (lambda a, b: stream_collide_pull(a, b, solid, consts, True, True, True, *extra),
            "lbm.kernels.stream_collide_pull")


def bench_case(n_particles: int, size: int, radius: float, tau: float, repeats: int,
               plain, f, f2, weighting: str, operator: str, subcells: int,
               remap_tolerance: float | None = None, speed: float = 0.01,
               window: int = 10) -> dict:
    """Time one particle configuration (see the module docstring)."""
    shape = (size, size, size)
    pos = lattice_sites(n_particles, size, radius)
    rng = np.random.default_rng(1)
    direction = rng.standard_normal((n_particles, 3))
    vel = speed * direction / np.linalg.norm(direction, axis=1, keepdims=True)
    omg = np.zeros((n_particles, 3))
    tolerance = SUGGESTED_REMAP_TOLERANCE if remap_tolerance is None else remap_tolerance
    cps = {k: IMBCoupling(shape, tau, weighting=weighting, operator=operator,
                          subcells=subcells, kernel=k) for k in ("rows", "fused")}
    t0 = time.perf_counter()
    for cp in cps.values():
        cp.set_particles(pos, np.full(n_particles, radius), velocities=vel)
    setup_s = (time.perf_counter() - t0) / 2
    accel = (1e-6, 0.0, 0.0)
    cp = cps["rows"]
    for c in cps.values():
        c.step(f, f2, accel)
    plain_s, imb_s, ratio_step = _interleaved(lambda: plain(f, f2),
                                              lambda: cp.step(f, f2, accel), repeats)
    fused_s = _median_time(lambda: cps["fused"].step(f, f2, accel), repeats)
    state = {"pos": pos.copy(), "remapped": 0}

    def coupled_window():
        for _ in range(window):
            state["pos"] = state["pos"] + vel
            state["remapped"] += cp.update_particles(state["pos"], vel, omg)
            cp.step(f, f2, accel)

    def coupled(tolerance):
        cp.remap_tolerance = tolerance
        state["remapped"] = 0
        windows, sf, ss = [], [], []
        for _ in range(repeats):
            sf0, ss0 = cp.solid_fraction_time_s, cp.solid_state_time_s
            t0 = time.perf_counter()
            coupled_window()
            windows.append((time.perf_counter() - t0) / window)
            sf.append((cp.solid_fraction_time_s - sf0) / window)
            ss.append((cp.solid_state_time_s - ss0) / window)
        return (float(np.median(windows)), float(np.median(sf)), float(np.median(ss)),
                state["remapped"] / (repeats * window))

    exact_s, exact_sf, _, _ = coupled(0.0)
    with_update_s, sf_s, ss_s, remapped = coupled(tolerance)
    return {
        "particles": n_particles, "a_over_dx": radius,
        "volume_fraction": n_particles * 4.0 / 3.0 * math.pi * radius**3 / size**3,
        "covered_node_fraction": cp.n_cov / cp.cov_index.size,
        "entries": int(cp.counts.sum()), "remap_tolerance": tolerance,
        "speed": speed, "remapped_per_step": remapped,
        "plain_s": plain_s, "imb_step_s": imb_s, "fused_step_s": fused_s,
        "with_update_s": with_update_s, "solid_fraction_s": sf_s, "solid_state_s": ss_s,
        "with_update_exact_s": exact_s, "solid_fraction_exact_s": exact_sf,
        "set_particles_s": setup_s,
        "ratio_step": ratio_step, "ratio_step_fused": fused_s / plain_s,
        "ratio_with_update": with_update_s / plain_s,
        "ratio_with_update_exact": exact_s / plain_s,
    }


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``emlbdem bench imb``."""
    parser.add_argument("--json", action="store_true", help="print JSON (default: text)")
    parser.add_argument("--size", type=int, default=128, help="cube side in nodes")
    parser.add_argument("--radius", type=float, default=3.0, help="a/dx of the particles")
    parser.add_argument("--counts", type=lambda s: [int(v) for v in s.split(",") if v],
                        default=list(DEFAULT_COUNTS), help="comma-separated particle counts")
    parser.add_argument("--coverage", type=float, default=0.35,
                        help="volume fraction of the dense case (0 to skip)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--tau", type=float, default=0.8)
    parser.add_argument("--weighting", default="noble_torczynski")
    parser.add_argument("--operator", default="nbb")
    parser.add_argument("--subcells", type=int, default=8)
    parser.add_argument("--remap-tolerance", type=float, default=None,
                        help="dx, for ratio_with_update (ratio_with_update_exact uses 0); "
                        f"default {SUGGESTED_REMAP_TOLERANCE}")
    parser.add_argument("--speed", type=float, default=0.01,
                        help="particle speed in dx per step for the coupled timing")
    parser.add_argument("--window", type=int, default=10,
                        help="consecutive coupled steps averaged per repeat")


def main(args: argparse.Namespace) -> int:
    """Run the benchmark and print the table."""
    if args.size < 8:
        raise ValueError(f"--size must be >= 8; got {args.size}")
    if args.repeats < 1:
        raise ValueError(f"--repeats must be >= 1; got {args.repeats}")
    if args.window < 1:
        raise ValueError(f"--window must be >= 1; got {args.window}")
    if not 0.0 <= args.speed < 0.3:
        raise ValueError(f"--speed must be in [0, 0.3) dx per step; got {args.speed}")
    if not 0.0 <= args.coverage < 0.5:
        raise ValueError(f"--coverage must be in [0, 0.5); got {args.coverage}")
    size = args.size
    counts = list(args.counts)
    vp = 4.0 / 3.0 * math.pi * args.radius**3
    if args.coverage > 0:
        counts.append(round(args.coverage * size**3 / vp))
    for n in counts:  # every case fits, before any work
        lattice_sites(n, size, args.radius)
    # validates the options before the big arrays
    IMBCoupling((8, 8, 8), args.tau, weighting=args.weighting, operator=args.operator,
                subcells=args.subcells,
                **({} if args.remap_tolerance is None
                   else {"remap_tolerance": args.remap_tolerance}))
    shape = (size, size, size)
    # 64-byte aligned, as LBMSolver allocates them (numpy's own buffers are not)
    f = aligned_empty((15,) + shape, np.float64)
    f[...] = equilibrium(np.ones(shape), np.zeros((3,) + shape))
    f2 = aligned_empty((15,) + shape, np.float64)
    f2[...] = f
    plain, baseline = _plain_step(shape, args.tau)
    plain(f, f2)  # compile
    rows = []
    for n in counts:
        row = bench_case(n, size, args.radius, args.tau, args.repeats, plain, f, f2,
                         args.weighting, args.operator, args.subcells,
                         args.remap_tolerance, args.speed, args.window)
        rows.append(row)
        if not args.json:
            print(f"n={n:6d} phi={row['volume_fraction']:.3f}"
                  f" covered={row['covered_node_fraction']:.3f}"
                  f" plain={1e3 * row['plain_s']:.1f}ms imb={1e3 * row['imb_step_s']:.1f}ms"
                  f" ratio={row['ratio_step']:.2f} (fused {row['ratio_step_fused']:.2f},"
                  f" with update {row['ratio_with_update']:.2f})", flush=True)
    if args.json:
        print(json.dumps({"size": size, "tau": args.tau, "weighting": args.weighting,
                          "operator": args.operator, "baseline": baseline,
                          "repeats": args.repeats, "statistic": "median",
                          "numba_threads": numba.get_num_threads(),
                          "vector_width_bits": vector_width(),
                          "threading_layer": current_layer(), "rows": rows},
                         indent=1))
    return 0
