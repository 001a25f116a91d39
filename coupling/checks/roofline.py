"""Roofline of the coupled step's parts, for ``emlbdem bench coupled``.

Each part of a coupled step (:data:`coupling.driver.PARTS`) is set against the bound of
the resource it is expected to be limited by, measured on the machine in the same
process:

* **memory bandwidth**: :func:`copy_bandwidth` times :func:`lbm.kernels.copy15` (15
  arrays in and 15 out per node, the ``bench lbm`` copy bound) on the scene's lattice and
  counts its DRAM traffic as 3 x 15 populations per node (read, write, and the
  write-allocate read of the destination);
* **floating-point rate**: :func:`fma_peak` times :func:`_fma_rounds`, fused multiply-adds
  on a 128-value row held in L1 (vectorised, independent chains);
* **LIGGGHTS' own cost**: the DEM part against the same LIGGGHTS instance stepping
  alone (``run n pre no post no``), with and without its mesh walls
  (:func:`mesh_contact_probe`).

Eq. 14 at the nodes of covered rows (``lbm.imb``'s ``_imb_row``, with ``_imb_pair`` and
the segment sums of ``_row_segment_sums``), counted from the code as written (a
multiplication by a constant 0 or 1 counted as one: an upper bound of what the compiler
keeps; a fused multiply-add as two):

============================  =====================================================
per node of a covered row     count
============================  =====================================================
moments (rho, u; 1 division)  14 + 1 + 3 x 10 = 45 flops
``1 - 3/2 u.u``, ``u_s``      2 x 7 = 14
rest population, B factors    17
7 population pairs            7 x 59 = 413
``sum Omega c`` (3 rows)      12
segment sums (covered nodes)  10
**total**                     **511 flops**
populations                   15 loads + 15 stores (two-array: + 15 write-allocate
                              reads; AA in place: none) x itemsize
B, u_s, segment weight        5 x 8 bytes (float64)
============================  =====================================================
"""

from __future__ import annotations

import statistics
import time
from typing import Any

import numpy as np
from numba import njit

#: Floating-point operations of Eq. 14 per node of a covered row (module docstring).
EQ14_FLOPS_PER_NODE = 511
#: Bytes per node of a covered row besides the populations: B, u_s (3) and the
#: segment weight, float64.
EQ14_EXTRA_BYTES = 5 * 8
#: Values updated per round by :func:`_fma_rounds` (16 vectors of 512 bits, in L1).
_ROW = 128


def population_bytes(itemsize: int, scheme: str) -> int:
    """DRAM bytes per node of one step's populations: 15 loads and 15 stores, plus 15
    write-allocate reads for the two-array scheme (none in place, ``"aa"``)."""
    return 15 * itemsize * (2 if scheme == "aa" else 3)


def eq14_bytes_per_node(itemsize: int, scheme: str) -> int:
    """DRAM bytes per node of a covered row in the Eq. 14 loop."""
    return population_bytes(itemsize, scheme) + EQ14_EXTRA_BYTES


@njit(cache=True, fastmath={"contract"})
def _fma_rounds(n: int, a: float, b: float) -> float:
    """``n`` rounds of ``x = x a + b`` over a local row of :data:`_ROW` values (vector
    FMAs, independent chains, in L1); returns their sum.  2 x _ROW flops per round."""
    x = np.ones(_ROW)
    for _ in range(n):
        for i in range(_ROW):
            x[i] = x[i] * a + b
    return x.sum()


def fma_peak(seconds: float = 0.2, repeats: int = 3) -> float:
    """Measured fused multiply-add rate, GFLOP/s, one thread (median of ``repeats``)."""
    a, b = 0.999999, 1e-6
    _fma_rounds(10, a, b)
    t0 = time.perf_counter()
    _fma_rounds(10_000, a, b)
    one = max(time.perf_counter() - t0, 1e-6) / 10_000
    n = max(1000, round(seconds / one))
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        _fma_rounds(n, a, b)
        rates.append(2.0 * _ROW * n / (time.perf_counter() - t0) / 1e9)
    return statistics.median(rates)


def copy_bandwidth(shape: tuple[int, int, int], dtype: Any, steps: int = 20,
                   repeats: int = 3) -> float:
    """DRAM bandwidth of :func:`lbm.kernels.copy15` on ``shape`` (nz, ny, nx), GB/s:
    3 x 15 values per node (read, write, write-allocate), median of ``repeats``."""
    from lbm.kernels import copy15
    from lbm.solver import aligned_empty

    bufs = [aligned_empty((15, *shape), np.dtype(dtype)) for _ in range(2)]
    for buf in bufs:
        buf.fill(1.0 / 15.0)
    copy15(bufs[0], bufs[1])
    nodes = int(np.prod(shape))
    per_node = 3 * 15 * np.dtype(dtype).itemsize
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            copy15(bufs[0], bufs[1])
            bufs.reverse()
        rates.append(per_node * nodes * steps / (time.perf_counter() - t0) / 1e9)
    return statistics.median(rates)


def mesh_contact_probe(dem: Any, substeps: int, chunks: int,
                       wall_fix: str | None = "walls") -> dict[str, float | None]:
    """LIGGGHTS alone per DEM step [us], with its mesh walls and without them.

    Times ``chunks`` runs of ``substeps`` steps (``walls="off"``), then removes the
    deck's ``wall/gran`` mesh fix ``wall_fix`` and times them again (``None``: no mesh
    walls, the first timing only).  Destructive: call it last on an instance.
    """
    def per_step() -> float:
        dem.run(substeps, walls="off")  # set up after the previous command
        t0 = time.perf_counter()
        for _ in range(chunks):
            dem.run(substeps, walls="off")
        return 1e6 * (time.perf_counter() - t0) / (chunks * substeps)

    with_walls = min(per_step(), per_step())
    if wall_fix is None:
        return {"liggghts_us_per_dem_step": with_walls,
                "liggghts_us_per_dem_step_without_mesh_walls": None,
                "mesh_contact_us_per_dem_step": None}
    dem.command(f"unfix {wall_fix}")
    without = min(per_step(), per_step())
    return {"liggghts_us_per_dem_step": with_walls,
            "liggghts_us_per_dem_step_without_mesh_walls": without,
            "mesh_contact_us_per_dem_step": with_walls - without}


def roofline_table(*, nodes: int, covered_row_nodes: int | None, itemsize: int,
                   scheme: str, plain_ms: float, parts_ms: dict[str, float],
                   bandwidth_gb_s: float, peak_gflops: float, substeps: int,
                   dem_alone: dict[str, float] | None) -> list[dict[str, Any]]:
    """Rows of the roofline table: each part's time per coupled step, its bound and the
    fraction of the bound reached (bound / time; 1 = at the bound).

    Parameters
    ----------
    nodes : lattice nodes.
    covered_row_nodes : nodes of the x rows that hold a covered node (Eq. 14 rows); None
        when the coupling does not say.
    itemsize, scheme : population bytes and streaming scheme of the coupled run.
    plain_ms : plain LBM step of the same lattice and scheme [ms].
    parts_ms : the coupled step's parts [ms per coupled step].
    bandwidth_gb_s, peak_gflops : measured bounds (:func:`copy_bandwidth`,
        :func:`fma_peak`).
    substeps : DEM steps per coupled step.
    dem_alone : :func:`mesh_contact_probe` of the run's LIGGGHTS instance, or None.
    """
    rows: list[dict[str, Any]] = []
    plain_bytes = population_bytes(itemsize, scheme)
    plain_bound = nodes * plain_bytes / bandwidth_gb_s * 1e-6
    rows.append({"part": "plain LBM step (reference)", "ms": plain_ms,
                 "bytes_per_node": plain_bytes, "bound": "memory",
                 "bound_ms": plain_bound, "fraction_of_bound": plain_bound / plain_ms})
    lbm_ms = parts_ms.get("lbm", 0.0)
    if covered_row_nodes is not None and lbm_ms > 0.0:
        rest = nodes - covered_row_nodes
        eq14_bytes = eq14_bytes_per_node(itemsize, scheme)
        mem = (rest * plain_bytes + covered_row_nodes * eq14_bytes) / bandwidth_gb_s * 1e-6
        flop = covered_row_nodes * EQ14_FLOPS_PER_NODE / peak_gflops * 1e-6
        # the covered rows' own time: the IMB step less the plain step's other rows
        rows_ms = lbm_ms - plain_ms * rest / nodes
        rows.append({
            "part": "IMB stream-collide (Eq. 14 on covered rows, plain elsewhere)",
            "ms": lbm_ms, "covered_row_nodes": covered_row_nodes,
            "bytes_per_covered_row_node": eq14_bytes,
            "flops_per_covered_row_node": EQ14_FLOPS_PER_NODE,
            "covered_rows_ms": rows_ms,
            "covered_rows_gb_s": covered_row_nodes * eq14_bytes / rows_ms * 1e-6,
            "covered_rows_gflops": covered_row_nodes * EQ14_FLOPS_PER_NODE / rows_ms * 1e-6,
            "bound": "memory" if mem >= flop else "flops",
            "bound_ms": max(mem, flop), "memory_bound_ms": mem, "flop_bound_ms": flop,
            "fraction_of_bound": max(mem, flop) / lbm_ms})
    dem_ms = parts_ms.get("dem", 0.0)
    if dem_alone is not None and dem_ms > 0.0:
        alone = substeps * dem_alone["liggghts_us_per_dem_step"] * 1e-3
        mesh_us = dem_alone["mesh_contact_us_per_dem_step"]
        mesh = None if mesh_us is None else substeps * mesh_us * 1e-3
        rows.append({"part": "DEM (LIGGGHTS, injection, wall sampling)", "ms": dem_ms,
                     "bound": "LIGGGHTS alone", "bound_ms": alone,
                     "mesh_contact_ms": mesh, "fraction_of_bound": alone / dem_ms})
    for part in ("imb_map", "imb_force", "em", "output", "health", "orchestration"):
        if parts_ms.get(part, 0.0) > 0.0:
            rows.append({"part": part, "ms": parts_ms[part], "bound": None,
                         "bound_ms": None, "fraction_of_bound": None})
    for row in rows:
        row["plain_steps"] = row["ms"] / plain_ms
    return rows
