"""In-place D3Q15 step with one population buffer: the AA pattern (Bailey et al. 2009).

The same physics as :func:`lbm.kernels.stream_collide_pull` (BGK, Eq. 1; body force,
Eq. 9 or Guo; half-way bounce-back walls; periodic axes), with the same arithmetic per
node, but the populations live in **one** buffer that two alternating kernels update in
place.  Each node reads exactly the memory locations it writes, so no step needs a
second array, nodes never conflict between threads, and main-memory traffic per node
update is 15 loads + 15 stores, without the write-allocate reads that a two-array step
pays for its destination.

Buffer phases (``buf`` has the layout of :mod:`lbm`, ``buf[q, z, y, x]``)
-------------------------------------------------------------------------
``SWAPPED``
    ``buf[opp(q), x] = f*_q(x)``: the post-collision populations of the current time,
    each stored in the slot of its opposite direction.  :func:`aa_step_stream` advances
    it to ``STREAMED``.
``STREAMED``
    ``buf[q, x + c_q] = f*_q(x)`` for every fluid ``x`` whose neighbour ``x + c_q`` is a
    fluid node inside the domain (periodic axes wrap); ``buf[opp(q), x] = f*_q(x)`` where
    that neighbour is a wall (half-way bounce-back).  The buffer thus holds, at each node,
    the populations that the next collision reads.  :func:`aa_step_local` advances it to
    ``SWAPPED``.

Solid nodes are never read as a source and never written by :func:`aa_step_stream`;
they hold the rest state ``w_q`` (symmetric, so valid in either phase).  The post-
collision populations of the two-array scheme follow from either phase with
:func:`aa_canonical`; :func:`aa_load_swapped` goes the other way.  Results equal the
two-array kernel's to round-off (``tests/test_lbm_aa.py``).

Vectorisation (measured at 128^3, 2 threads, alternating repeats)
-----------------------------------------------------------------
:func:`aa_step_local` touches only the node itself: one x loop, contiguous loads and
stores.  :func:`aa_step_stream` pulls with the periodic x neighbour chosen by a
conditional (as the two-array kernel does), writes the 15 post-collision rows to a
per-thread row buffer at offset 1 with one wrap element at each end, and then copies
each row to its destination row with **aligned** stores and shifted loads from the row
buffer.  Storing the shifted rows directly (``buf[q, k, j, i + 1] = ...``) measured
slower: float32 92 vs 138 MLUPS for this kernel (float64 74 vs 72).
"""

from __future__ import annotations

import numba
import numpy as np
from numba import njit, prange

from lbm.kernels import _gather, _node, _renamed, _row_neighbours, _unpack
from lbm.lattice import CX, CY, CZ, OPPOSITE, W

#: Buffer phases (see the module docstring).
SWAPPED, STREAMED = 0, 1

_OPTS = {"cache": True, "fastmath": {"contract"}, "error_model": "numpy"}


def row_buffer_shape(nx: int) -> tuple[int, int, int, int]:
    """Shape of the per-thread row buffer of :func:`aa_step_stream`.

    ``(15, n_threads, 1, width)`` with ``width >= nx + 2`` a multiple of 16 elements, so
    that every row starts on a 64-byte boundary when the buffer does.
    """
    width = -(-(nx + 2) // 16) * 16
    return (15, numba.config.NUMBA_NUM_THREADS, 1, width)


# The helpers of the general (wall) path are ordinary jitted functions, not numba-inlined:
# LLVM still inlines them, and numba compiles them once instead of 15 times per kernel.
@njit(**_OPTS)
def _wrap(n, v, periodic):
    """Index ``v`` on an axis of ``n`` nodes: wrapped if periodic; -1 if beyond a face."""
    if v < 0:
        return v + n if periodic else -1
    if v >= n:
        return v - n if periodic else -1
    return v


@njit(**_OPTS)
def _neighbour(solid, q, sign, k, j, i, px, py, pz):
    """Node ``x + sign c_q`` as ``(ok, kk, jj, ii)``; ``ok`` False for a wall or a face."""
    nz, ny, nx = solid.shape
    k = np.int64(k)  # a prange index may be unsigned; int64 keeps the sums integral
    j = np.int64(j)
    i = np.int64(i)
    kk = _wrap(nz, k + sign * CZ[q], pz)
    jj = _wrap(ny, j + sign * CY[q], py)
    ii = _wrap(nx, i + sign * CX[q], px)
    if kk < 0 or jj < 0 or ii < 0:
        return False, k, j, i
    return solid[kk, jj, ii] == 0, kk, jj, ii


@njit(**_OPTS)
def _pulled(src, q, at):
    """``f_q(x)`` at node ``at = (k, j, i)`` of ``src = (buf, solid, (px, py, pz))`` in
    phase SWAPPED: ``f*_q(x - c_q)``, or ``f*_opp(q)(x)`` at a wall."""
    buf, solid, periodic = src
    k, j, i = at
    px, py, pz = periodic
    ok, kk, jj, ii = _neighbour(solid, q, -1, k, j, i, px, py, pz)
    if ok:
        return buf[OPPOSITE[q], kk, jj, ii]
    return buf[q, k, j, i]


@njit(**_OPTS)
def _row_general(buf, solid, row, tid, k, j, px, py, pz, cs):
    """:func:`aa_step_stream` for a row near a wall or a non-periodic face, node by node."""
    nx = solid.shape[2]
    src = (buf, solid, (px, py, pz))
    for i in range(nx):
        if solid[k, j, i] != 0:
            continue
        at = (k, j, i)
        fs = (_pulled(src, 0, at), _pulled(src, 1, at), _pulled(src, 2, at), _pulled(src, 3, at),
              _pulled(src, 4, at), _pulled(src, 5, at), _pulled(src, 6, at), _pulled(src, 7, at),
              _pulled(src, 8, at), _pulled(src, 9, at), _pulled(src, 10, at),
              _pulled(src, 11, at), _pulled(src, 12, at), _pulled(src, 13, at),
              _pulled(src, 14, at))
        _node(row, (tid, 0, i + 1), False, fs, cs)
    # all reads of the row's nodes are done: their locations may now be overwritten
    for i in range(nx):
        if solid[k, j, i] != 0:
            continue
        for q in range(15):
            ok, kk, jj, ii = _neighbour(solid, q, 1, k, j, i, px, py, pz)
            if ok:
                buf[q, kk, jj, ii] = row[q, tid, 0, i + 1]
            else:
                buf[OPPOSITE[q], k, j, i] = row[q, tid, 0, i + 1]


@njit(inline="always", **_OPTS)
def _push(buf, row, tid, q, kd, jd, cx):
    """``buf[q, kd, jd, x + cx] = f*_q(x)`` for the whole row (x periodic): aligned stores.

    The row buffer holds ``f*_q(x)`` at index ``x + 1``, ``f*_q(nx - 1)`` at 0 and
    ``f*_q(0)`` at ``nx + 1``, so destination ``i`` reads index ``i + 1 - cx``.
    """
    nx = buf.shape[3]
    s = 1 - cx
    for i in range(nx):
        buf[q, kd, jd, i] = row[q, tid, 0, i + s]


@njit(parallel=True, **_OPTS)
def aa_step_stream(buf: np.ndarray, solid: np.ndarray, consts: np.ndarray,
                   periodic_x: bool, periodic_y: bool, periodic_z: bool,
                   row: np.ndarray) -> None:
    """One time step from phase SWAPPED to phase STREAMED, in place.

    Every fluid node pulls ``f_q = f*_q(x - c_q)`` from ``buf[opp(q), x - c_q]`` (or
    ``f*_opp(q)(x)`` from ``buf[q, x]`` where ``x - c_q`` is a wall or beyond a
    non-periodic face), collides exactly as the two-array kernel does, and pushes
    ``f*_q`` to ``buf[q, x + c_q]`` (or ``buf[opp(q), x]`` at a wall).

    Parameters
    ----------
    buf : array (15, nz, ny, nx), phase SWAPPED on entry, STREAMED on return.
    solid : uint8 array (nz, ny, nx), nonzero at wall nodes.
    consts : array (N_CONSTS,) of the population dtype (:func:`lbm.kernels.kernel_constants`).
    periodic_x, periodic_y, periodic_z : per-axis periodicity.
    row : array :func:`row_buffer_shape` ``(nx)`` of the population dtype; overwritten.
    """
    nz, ny, nx = solid.shape
    cs = _unpack(consts)
    periodic = (periodic_x, periodic_y, periodic_z)
    for k in prange(nz):
        tid = numba.get_thread_id()
        for j in range(ny):
            nb = _row_neighbours(solid, k, j, periodic)
            if not nb[0]:
                _row_general(buf, solid, row, tid, k, j, periodic_x, periodic_y,
                             periodic_z, cs)
                continue
            km, kp, jm, jp = nb[1], nb[2], nb[3], nb[4]
            for i in range(nx):  # f_q = f*_q(x - c_q), stored in slot opp(q)
                _node(row, (tid, 0, i + 1), False, _gather(buf, k, j, i, nb, 1), cs)
            for q in range(1, 15):  # wrap elements for the shifted copies
                row[q, tid, 0, 0] = row[q, tid, 0, nx]
                row[q, tid, 0, nx + 1] = row[q, tid, 0, 1]
            _push(buf, row, tid, 0, k, j, 0)
            _push(buf, row, tid, 1, k, j, 1)
            _push(buf, row, tid, 2, k, j, -1)
            _push(buf, row, tid, 3, k, jp, 0)
            _push(buf, row, tid, 4, k, jm, 0)
            _push(buf, row, tid, 5, kp, j, 0)
            _push(buf, row, tid, 6, km, j, 0)
            _push(buf, row, tid, 7, kp, jp, 1)
            _push(buf, row, tid, 8, km, jm, -1)
            _push(buf, row, tid, 9, km, jp, 1)
            _push(buf, row, tid, 10, kp, jm, -1)
            _push(buf, row, tid, 11, kp, jm, 1)
            _push(buf, row, tid, 12, km, jp, -1)
            _push(buf, row, tid, 13, kp, jp, -1)
            _push(buf, row, tid, 14, km, jm, 1)


@njit(inline="always", **_OPTS)
def _local(buf, k, j, i):
    """The 15 populations ``buf[0:15, k, j, i]`` of one node."""
    return (buf[0, k, j, i], buf[1, k, j, i], buf[2, k, j, i], buf[3, k, j, i],
            buf[4, k, j, i], buf[5, k, j, i], buf[6, k, j, i], buf[7, k, j, i],
            buf[8, k, j, i], buf[9, k, j, i], buf[10, k, j, i], buf[11, k, j, i],
            buf[12, k, j, i], buf[13, k, j, i], buf[14, k, j, i])


@njit(inline="always", **_OPTS)
def _row_fluid(solid, k, j):
    """True when row (k, j) holds no solid node."""
    acc = 0
    for i in range(solid.shape[2]):
        acc |= solid[k, j, i]
    return acc == 0


@njit(parallel=True, **_OPTS)
def aa_step_local(buf: np.ndarray, solid: np.ndarray, consts: np.ndarray) -> None:
    """One time step from phase STREAMED to phase SWAPPED, in place.

    Every fluid node reads its pulled populations ``buf[q, x]``, collides, and writes
    ``f*_q`` to ``buf[opp(q), x]``; walls and faces were handled by the streaming step.
    Wall nodes are left as they are (rest state).

    Parameters
    ----------
    buf : array (15, nz, ny, nx), phase STREAMED on entry, SWAPPED on return.
    solid : uint8 array (nz, ny, nx).
    consts : array (N_CONSTS,) of the population dtype.
    """
    nz, ny, nx = solid.shape
    cs = _unpack(consts)
    for k in prange(nz):
        for j in range(ny):
            if _row_fluid(solid, k, j):
                for i in range(nx):
                    _node(buf, (k, j, i), True, _local(buf, k, j, i), cs)
            else:
                for i in range(nx):
                    if solid[k, j, i] != 0:
                        continue
                    _node(buf, (k, j, i), True, _local(buf, k, j, i), cs)


@njit(parallel=True, cache=True)
def aa_canonical(buf: np.ndarray, phase: int, solid: np.ndarray, periodic_x: bool,
                 periodic_y: bool, periodic_z: bool, k0: int, out: np.ndarray) -> None:
    """Post-collision populations ``f*`` (the two-array state) of z slabs ``k0 ...``.

    Parameters
    ----------
    buf : array (15, nz, ny, nx) in ``phase``.
    phase : SWAPPED or STREAMED.
    solid : uint8 array (nz, ny, nx).
    periodic_x, periodic_y, periodic_z : per-axis periodicity.
    k0 : first slab.
    out : array (15, nk, ny, nx), receives ``f*`` of slabs ``k0 ... k0 + nk - 1``; wall
        nodes get the rest state ``w_q``.
    """
    nk, ny, nx = out.shape[1:]
    for kk in prange(nk):
        k = k0 + kk
        for j in range(ny):
            for i in range(nx):
                if solid[k, j, i] != 0:
                    for q in range(15):
                        out[q, kk, j, i] = W[q]
                    continue
                for q in range(15):
                    if phase == SWAPPED:
                        out[q, kk, j, i] = buf[OPPOSITE[q], k, j, i]
                        continue
                    ok, ks, js, i_s = _neighbour(solid, q, 1, k, j, i, periodic_x,
                                                 periodic_y, periodic_z)
                    if ok:
                        out[q, kk, j, i] = buf[q, ks, js, i_s]
                    else:
                        out[q, kk, j, i] = buf[OPPOSITE[q], k, j, i]


def aa_load_swapped(f: np.ndarray, buf: np.ndarray, k0: int = 0) -> None:
    """Store post-collision populations ``f`` (15, nk, ny, nx) into ``buf`` (SWAPPED).

    ``buf[opp(q), k0 + kk] = f[q, kk]``, plane by plane (no temporary the size of ``f``).
    """
    nk = f.shape[1]
    for q in range(15):
        buf[OPPOSITE[q], k0:k0 + nk] = f[q]


#: Single-threaded twins for small grids (see :data:`lbm.kernels.SERIAL_BELOW_NODES`).
aa_step_stream_serial = njit(**_OPTS)(_renamed(aa_step_stream.py_func, "aa_step_stream_serial"))
aa_step_local_serial = njit(**_OPTS)(_renamed(aa_step_local.py_func, "aa_step_local_serial"))
