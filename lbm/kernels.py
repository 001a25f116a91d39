"""Fused D3Q15 kernels: pull streaming + half-way bounce-back + BGK collision + body force.

Leonardi et al. (2016): BGK collision Eq. 1, moments Eqs. 2-3, equilibria Eqs. 4-6,
Strack & Cook body force Eq. 9 (or Guo forcing); half-way bounce-back (Sec. 2.1).

All kernels are module-level ``numba.njit`` functions over arrays and scalars.  They
allocate nothing.  Array layout is that of :mod:`lbm` (``f[q, z, y, x]``, x innermost).

Stored state and the step
-------------------------
The arrays hold **post-collision** populations ``f*`` of time ``t``.  One step
(:func:`stream_collide_pull`) does, for every node ``x`` (fluid or solid):

1. pull: ``f_q(x) = f*_q(x - c_q)``, or ``f*_opp(q)(x)`` (half-way bounce-back) when
   ``x - c_q`` is a solid node or lies beyond a non-periodic domain face; periodic axes
   wrap;
2. moments ``rho = sum f_q``, ``m = sum f_q c_q`` (Eqs. 2-3), force density
   ``F = rho G``, equilibrium velocity ``u = m / rho + shift G``;
3. ``f*_q = f_q - omega (f_q - f^eq_q(rho, u)) + S_q`` (Eq. 1, omega = 1/tau) with the
   body-force source ``S_q = alpha_q (c_q . F) + beta w_q [9 (c_q . u)(c_q . F) - 3 u . F]``;
4. solid nodes are overwritten with the rest state ``w_q`` (rho = 1, u = 0), so their
   content is always defined; no fluid node ever reads them (it bounces back instead).

The forcing scheme only changes the four numbers ``alpha_axis, alpha_diag, beta, shift``
(see :func:`lbm.forcing.forcing_coefficients`), so both schemes run the same code.

Bundles
-------
The scalars travel in one array ``consts`` of the population dtype (see
:func:`kernel_constants` and the ``K_*`` indices) so that a float32 run does all its
arithmetic in float32: a Python float literal inside a kernel would promote it to float64.
Inside a kernel :func:`_unpack` turns it into the tuple ``cs`` that the node and row
functions take (indexed by the same ``K_*``, plus the derived ``K_BW*``, ``K_ZERO`` and
``K_MONE``).  The collision of one node is spelt out once, in :func:`_rest` and
:func:`_pair`: both paths of the step (:func:`_fused_row` for a row far from walls, the
scratch rows for the others) and the in-place step of :mod:`lbm.aa` call them, as do the
plain rows of the IMB step (:mod:`lbm.imb.step`).  :func:`_row_neighbours` is the one
place a row kernel decides which path a row takes.

A parallel kernel takes the arrays it writes out of their bundles before its ``prange``:
numba drops writes through an array unpacked from a tuple inside a parallel loop
(numba/numba#7135 on GitHub).
"""

from __future__ import annotations

import types

import numba
import numpy as np
from numba import njit, prange

from lbm.forcing import forcing_coefficients
from lbm.lattice import W

# numba.get_thread_id() (in the kernels) needs the threading layer started; a serial
# build loaded from the disk cache does not start it, so start it here (public API).
numba.get_num_threads()

#: Indices into the ``consts`` array read by the kernels (and into the tuple ``cs`` of
#: :func:`_unpack`, which appends the derived ``K_BW0`` ... ``K_MONE``).
K_OMEGA, K_OMC, K_ALPHA_AXIS, K_ALPHA_DIAG, K_BETA, K_SHIFT = 0, 1, 2, 3, 4, 5
K_GX, K_GY, K_GZ, K_W0, K_WA, K_WD = 6, 7, 8, 9, 10, 11
K_ONE, K_C15, K_C3, K_C45, K_C9 = 12, 13, 14, 15, 16
N_CONSTS = 17
K_BW0, K_BWA, K_BWD, K_ZERO, K_MONE = 17, 18, 19, 20, 21

#: First row of rho and u in the per-thread scratch of :func:`stream_collide_pull`
#: (:func:`make_scratch`): rows 0-14 hold a row's pulled populations, 15-18 rho and u.
MOMENT_ROW = 15


def kernel_constants(tau: float, g: tuple[float, float, float], forcing: str,
                     dtype: np.dtype | type) -> np.ndarray:
    """Pack the scalars of :func:`stream_collide_pull` into an array of ``dtype``.

    Parameters
    ----------
    tau : BGK relaxation time (lattice units), > 1/2.
    g : body-force acceleration ``(gx, gy, gz)``, lattice units (dx / dt^2).
    forcing : ``"strack_cook"`` or ``"guo"``.
    dtype : float64 or float32, the population dtype.

    Returns
    -------
    array (N_CONSTS,) of ``dtype``, indexed by the ``K_*`` constants.
    """
    alpha_axis, alpha_diag, beta, shift = forcing_coefficients(forcing, tau)
    omega = 1.0 / tau
    c = np.zeros(N_CONSTS, dtype=np.float64)
    c[K_OMEGA], c[K_OMC] = omega, 1.0 - omega
    c[K_ALPHA_AXIS], c[K_ALPHA_DIAG], c[K_BETA], c[K_SHIFT] = alpha_axis, alpha_diag, beta, shift
    c[K_GX], c[K_GY], c[K_GZ] = g
    c[K_W0], c[K_WA], c[K_WD] = W[0], W[1], W[7]
    c[K_ONE], c[K_C15], c[K_C3], c[K_C45], c[K_C9] = 1.0, 1.5, 3.0, 4.5, 9.0
    return c.astype(dtype)


def _renamed(func: types.FunctionType, name: str) -> types.FunctionType:
    """A copy of ``func`` under another name (so numba caches it separately)."""
    code = func.__code__.replace(co_name=name, co_qualname=name)
    out = types.FunctionType(code, func.__globals__, name, func.__defaults__, func.__closure__)
    out.__qualname__ = name
    out.__doc__ = func.__doc__
    return out


_OPTS = {"cache": True, "fastmath": {"contract"}, "error_model": "numpy"}


@njit(inline="always", **_OPTS)
def _unpack(consts):
    """The scalars of ``consts`` (:func:`kernel_constants`) as the tuple ``cs``: indices
    ``K_*`` as in ``consts``, then ``beta w_0``, ``beta w_axis``, ``beta w_diag``, 0 and -1
    (``K_BW0``, ``K_BWA``, ``K_BWD``, ``K_ZERO``, ``K_MONE``), all of the dtype of
    ``consts``."""
    one = consts[K_ONE]
    zero = one - one
    beta = consts[K_BETA]
    return (consts[K_OMEGA], consts[K_OMC], consts[K_ALPHA_AXIS], consts[K_ALPHA_DIAG],
            beta, consts[K_SHIFT], consts[K_GX], consts[K_GY], consts[K_GZ], consts[K_W0],
            consts[K_WA], consts[K_WD], one, consts[K_C15], consts[K_C3], consts[K_C45],
            consts[K_C9], beta * consts[K_W0], beta * consts[K_WA], beta * consts[K_WD],
            zero, zero - one)


@njit(inline="always", **_OPTS)
def _rows_fluid(solid, km, k, kp, jm, j, jp):
    """True when none of the 3 x 3 rows around row (k, j) holds a solid node."""
    nx = solid.shape[2]
    acc = 0
    for i in range(nx):
        acc |= (solid[km, jm, i] | solid[km, j, i] | solid[km, jp, i]
                | solid[k, jm, i] | solid[k, j, i] | solid[k, jp, i]
                | solid[kp, jm, i] | solid[kp, j, i] | solid[kp, jp, i])
    return acc == 0


@njit(inline="always", **_OPTS)
def _row_neighbours(solid, k, j, periodic):
    """How x row ``(k, j)`` streams: ``nb = (fast, km, kp, jm, jp, oym, oyp, ozm, ozp)``.

    ``km ... jp`` are the z and y indices of the neighbouring rows (wrapped), ``oym ...
    ozp`` whether each lies beyond a non-periodic face.  ``fast`` is True when x is
    periodic (``periodic = (px, py, pz)``), no neighbour lies beyond a face and none of
    the 3 x 3 rows around ``(k, j)`` holds a solid node: the row is then a plain periodic
    stencil (:func:`_fused_row`).  (One flat tuple: numba's array analysis of a
    ``prange`` body rejects a nested one here.)
    """
    nz, ny = solid.shape[0], solid.shape[1]
    px, py, pz = periodic
    npy = not py
    npz = not pz
    km = k - 1 if k > 0 else nz - 1
    kp = k + 1 if k < nz - 1 else 0
    jm = j - 1 if j > 0 else ny - 1
    jp = j + 1 if j < ny - 1 else 0
    # Bitwise & and | on the face flags, not `and` / `or`: the short-circuit branches
    # kept LLVM from vectorising the fused row loop (measured 26 vs 65 MLUPS, 128^3).
    ozm = (k == 0) & npz
    ozp = (k == nz - 1) & npz
    oym = (j == 0) & npy
    oyp = (j == ny - 1) & npy
    fast = px & ((oym | oyp | ozm | ozp) == False)
    if fast:
        fast = _rows_fluid(solid, km, k, kp, jm, j, jp)
    return fast, km, kp, jm, jp, oym, oyp, ozm, ozp


@njit(inline="always", **_OPTS)
def _gather(f, k, j, i, nb, s):
    """The 15 populations node ``(k, j, i)`` pulls over a periodic x row: ``f_q(x) =
    f[s(q), x - c_q]`` with ``s(q) = opp(q)`` when ``s == 1`` (the swapped buffer of
    :mod:`lbm.aa`) else ``q``; ``nb`` from :func:`_row_neighbours`.  The x neighbour is
    chosen by a conditional (vectorised as a gather)."""
    km, kp, jm, jp = nb[1], nb[2], nb[3], nb[4]
    nx = f.shape[3]
    im = i - 1 if i > 0 else nx - 1
    ip = i + 1 if i < nx - 1 else 0
    return (f[0, k, j, i], f[1 + s, k, j, im], f[2 - s, k, j, ip], f[3 + s, k, jm, i],
            f[4 - s, k, jp, i], f[5 + s, km, j, i], f[6 - s, kp, j, i],
            f[7 + s, km, jm, im], f[8 - s, kp, jp, ip], f[9 + s, kp, jm, im],
            f[10 - s, km, jp, ip], f[11 + s, km, jp, im], f[12 - s, kp, jm, ip],
            f[13 + s, km, jm, ip], f[14 - s, kp, jp, im])


@njit(inline="always", **_OPTS)
def _column(t, tid, i):
    """The 15 populations ``t[tid, 0:15, i]`` of node ``i`` of a scratch row."""
    return (t[tid, 0, i], t[tid, 1, i], t[tid, 2, i], t[tid, 3, i], t[tid, 4, i],
            t[tid, 5, i], t[tid, 6, i], t[tid, 7, i], t[tid, 8, i], t[tid, 9, i],
            t[tid, 10, i], t[tid, 11, i], t[tid, 12, i], t[tid, 13, i], t[tid, 14, i])


@njit(inline="always", **_OPTS)
def _density_velocity(fs, one):
    """``(rho, mx / rho, my / rho, mz / rho)`` of one node's populations ``fs = (f_0, ...,
    f_14)``: ``rho = sum_q f_q``, ``m = sum_q f_q c_q`` (Eqs. 2-3)."""
    f0, f1, f2, f3, f4, f5, f6, f7, f8, f9, f10, f11, f12, f13, f14 = fs
    rho = (f0 + f1 + f2 + f3 + f4 + f5 + f6 + f7 + f8 + f9 + f10 + f11 + f12
           + f13 + f14)
    inv = one / rho
    return (rho, (f1 - f2 + f7 - f8 + f9 - f10 + f11 - f12 - f13 + f14) * inv,
            (f3 - f4 + f7 - f8 + f9 - f10 - f11 + f12 + f13 - f14) * inv,
            (f5 - f6 + f7 - f8 - f9 + f10 + f11 - f12 + f13 - f14) * inv)


@njit(inline="always", **_OPTS)
def _node_state(rho, ux, uy, uz, cs):
    """``node = (rho, ux, uy, uz, base, sf)`` of a node of density ``rho`` and
    equilibrium velocity ``u``: ``base = 1 - 3/2 u.u``, ``sf = -3 rho u.G``."""
    base = cs[K_ONE] - cs[K_C15] * (ux * ux + uy * uy + uz * uz)
    sf = -cs[K_C3] * rho * (ux * cs[K_GX] + uy * cs[K_GY] + uz * cs[K_GZ])
    return rho, ux, uy, uz, base, sf


@njit(inline="always", **_OPTS)
def _rest(f0, node, cs):
    """Rest population: ``f*_0 = (1 - omega) f_0 + omega f^eq_0 + beta w_0 (-3 u . F)``."""
    rho, base, sf = node[0], node[4], node[5]
    return cs[K_OMC] * f0 + cs[K_OMEGA] * rho * cs[K_W0] * base + cs[K_BW0] * sf


@njit(inline="always", **_OPTS)
def _pair(fp, fn, node, pair, cs):
    """``(f*_p, f*_n)`` of population ``p`` and its opposite ``n`` at one node: BGK and
    the body force (Eqs. 1, 9).

    ``node`` from :func:`_node_state`; ``pair = (sx, sy, sz, w, bw, alpha, gc)``: c_p,
    w_p, beta w_p, alpha_p and ``gc = c_p . G``.
    """
    rho, ux, uy, uz, base, sf = node
    sx, sy, sz, w, bw, alpha, gc = pair
    cu = sx * ux + sy * uy + sz * uz
    cf = rho * gc
    er = cs[K_OMEGA] * rho * w
    sym = er * (base + cs[K_C45] * cu * cu) + bw * (cs[K_C9] * cu * cf + sf)
    asym = er * cs[K_C3] * cu + alpha * cf
    return cs[K_OMC] * fp + sym + asym, cs[K_OMC] * fn + sym - asym


@njit(inline="always", **_OPTS)
def _fused_pair(dst, fp, fn, p, s, at, node, pair, cs):
    """:func:`_pair` of ``p`` (odd) and ``p + 1`` written to ``dst[:, a, b, i]`` (``at``),
    each to the slot of its opposite when ``s == 1``."""
    a, b, i = at
    vp, vn = _pair(fp, fn, node, pair, cs)
    dst[p + s, a, b, i] = vp
    dst[p + 1 - s, a, b, i] = vn


@njit(inline="always", **_OPTS)
def _node(dst, at, swapped, fs, cs):
    """BGK + body force (Eqs. 1-6, 9) of one node's pulled populations ``fs``.

    Writes ``f*_q`` to ``dst[s(q), a, b, i]`` (``at = (a, b, i)``), ``s(q) = opp(q)`` when
    ``swapped`` (the in-place AA step of :mod:`lbm.aa`) else ``q``.  ``cs`` is the tuple of
    :func:`_unpack`.
    """
    a, b, i = at
    one, zero, mone = cs[K_ONE], cs[K_ZERO], cs[K_MONE]
    gx, gy, gz = cs[K_GX], cs[K_GY], cs[K_GZ]
    wa, wd, bwa, bwd = cs[K_WA], cs[K_WD], cs[K_BWA], cs[K_BWD]
    alpha_a, alpha_d, shift = cs[K_ALPHA_AXIS], cs[K_ALPHA_DIAG], cs[K_SHIFT]
    rho, vx, vy, vz = _density_velocity(fs, one)
    node = _node_state(rho, vx + shift * gx, vy + shift * gy, vz + shift * gz, cs)
    dst[0, a, b, i] = _rest(fs[0], node, cs)
    s = 1 if swapped else 0  # slot of q is q + s for odd q and q - s for even q
    _fused_pair(dst, fs[1], fs[2], 1, s, at, node, (one, zero, zero, wa, bwa, alpha_a, gx), cs)
    _fused_pair(dst, fs[3], fs[4], 3, s, at, node, (zero, one, zero, wa, bwa, alpha_a, gy), cs)
    _fused_pair(dst, fs[5], fs[6], 5, s, at, node, (zero, zero, one, wa, bwa, alpha_a, gz), cs)
    _fused_pair(dst, fs[7], fs[8], 7, s, at, node,
                (one, one, one, wd, bwd, alpha_d, gx + gy + gz), cs)
    _fused_pair(dst, fs[9], fs[10], 9, s, at, node,
                (one, one, mone, wd, bwd, alpha_d, gx + gy - gz), cs)
    _fused_pair(dst, fs[11], fs[12], 11, s, at, node,
                (one, mone, one, wd, bwd, alpha_d, gx - gy + gz), cs)
    _fused_pair(dst, fs[13], fs[14], 13, s, at, node,
                (mone, one, one, wd, bwd, alpha_d, -gx + gy + gz), cs)


# The row functions (_fused_row, _pull_rows, _moments_row, _collide_row) are ordinary
# jitted calls and their node functions inline="always" into them: numba builds a row's
# IR once rather than copying it into every kernel that calls it, and LLVM inlines the
# calls (the plain and IMB kernels keep their warm speed, docs/performance.md).
@njit(**_OPTS)
def _fused_row(f_src, f_dst, k, j, nb, cs):
    """Stream + collide one x row whose 3 x 3 source rows hold no solid node (x periodic).

    One loop over the whole row with the periodic x neighbour chosen by a conditional
    (:func:`_gather`): 15 loads and 15 stores per node and nothing else, which LLVM
    vectorises (checked: packed FMA on ymm).  The collision is :func:`_node`.
    """
    for i in range(f_src.shape[3]):
        _node(f_dst, (k, j, i), False, _gather(f_src, k, j, i, nb, 0), cs)


@njit(inline="always", **_OPTS)
def _pull_row(t, tid, q, f_src, qo, row, source, solid, cx, periodic_x, row_out):
    """``t[tid, q, :] = f*_q(x - c_q)`` along the x row ``row = (k, j)``, bounce-back
    ``f*_qo(x)``.

    ``source = (ks, js)`` is the source row, ``cx`` the x component of ``c_q``;
    ``row_out`` is True when the source row lies beyond a non-periodic y or z face.  A
    source row with no solid node (and no non-periodic x face to cross) is a plain
    shifted copy: one load per node instead of two plus the mask (measured +5-7 % on a
    periodic 128^3 box).
    """
    k, j = row
    ks, js = source
    nx = t.shape[2]
    any_solid = 0  # OR over the source row's mask (a vectorised byte reduction)
    for i in range(nx):
        any_solid |= solid[ks, js, i]
    if any_solid == 0 and not row_out and (periodic_x or cx == 0):
        if cx == 0:
            for i in range(nx):
                t[tid, q, i] = f_src[q, ks, js, i]
        elif cx == 1:
            for i in range(nx - 1):
                t[tid, q, i + 1] = f_src[q, ks, js, i]
            t[tid, q, 0] = f_src[q, ks, js, nx - 1]
        else:
            for i in range(nx - 1):
                t[tid, q, i] = f_src[q, ks, js, i + 1]
            t[tid, q, nx - 1] = f_src[q, ks, js, 0]
    elif row_out:
        for i in range(nx):
            t[tid, q, i] = f_src[qo, k, j, i]
    elif cx == 0:
        for i in range(nx):
            a = f_src[q, ks, js, i]
            b = f_src[qo, k, j, i]
            t[tid, q, i] = b if solid[ks, js, i] != 0 else a
    elif cx == 1:
        for i in range(nx - 1):  # destination i + 1 (no negative index: vectorises)
            a = f_src[q, ks, js, i]
            b = f_src[qo, k, j, i + 1]
            t[tid, q, i + 1] = b if solid[ks, js, i] != 0 else a
        if periodic_x and solid[ks, js, nx - 1] == 0:
            t[tid, q, 0] = f_src[q, ks, js, nx - 1]
        else:
            t[tid, q, 0] = f_src[qo, k, j, 0]
    else:
        for i in range(nx - 1):
            a = f_src[q, ks, js, i + 1]
            b = f_src[qo, k, j, i]
            t[tid, q, i] = b if solid[ks, js, i + 1] != 0 else a
        if periodic_x and solid[ks, js, 0] == 0:
            t[tid, q, nx - 1] = f_src[q, ks, js, 0]
        else:
            t[tid, q, nx - 1] = f_src[qo, k, j, nx - 1]


@njit(**_OPTS)
def _pull_rows(t, tid, f_src, solid, row, nb, periodic_x):
    """The 15 pulled rows of x row ``row = (k, j)`` into ``t[tid, 0:15, :]``
    (:func:`_pull_row`; ``nb`` from :func:`_row_neighbours`)."""
    k, j = row
    _, km, kp, jm, jp, oym, oyp, ozm, ozp = nb
    px = periodic_x
    _pull_row(t, tid, 0, f_src, 0, row, (k, j), solid, 0, px, False)
    _pull_row(t, tid, 1, f_src, 2, row, (k, j), solid, 1, px, False)
    _pull_row(t, tid, 2, f_src, 1, row, (k, j), solid, -1, px, False)
    _pull_row(t, tid, 3, f_src, 4, row, (k, jm), solid, 0, px, oym)
    _pull_row(t, tid, 4, f_src, 3, row, (k, jp), solid, 0, px, oyp)
    _pull_row(t, tid, 5, f_src, 6, row, (km, j), solid, 0, px, ozm)
    _pull_row(t, tid, 6, f_src, 5, row, (kp, j), solid, 0, px, ozp)
    _pull_row(t, tid, 7, f_src, 8, row, (km, jm), solid, 1, px, oym | ozm)
    _pull_row(t, tid, 8, f_src, 7, row, (kp, jp), solid, -1, px, oyp | ozp)
    _pull_row(t, tid, 9, f_src, 10, row, (kp, jm), solid, 1, px, oym | ozp)
    _pull_row(t, tid, 10, f_src, 9, row, (km, jp), solid, -1, px, oyp | ozm)
    _pull_row(t, tid, 11, f_src, 12, row, (km, jp), solid, 1, px, oyp | ozm)
    _pull_row(t, tid, 12, f_src, 11, row, (kp, jm), solid, -1, px, oym | ozp)
    _pull_row(t, tid, 13, f_src, 14, row, (km, jm), solid, -1, px, oym | ozm)
    _pull_row(t, tid, 14, f_src, 13, row, (kp, jp), solid, 1, px, oyp | ozp)


@njit(**_OPTS)
def _moments_row(t, m, tid, r, cs):
    """Density and equilibrium velocity of the pulled row ``t[tid, 0:15, :]`` into
    ``m[tid, r:r + 4, :]``."""
    one, shift = cs[K_ONE], cs[K_SHIFT]
    gx, gy, gz = cs[K_GX], cs[K_GY], cs[K_GZ]
    for i in range(t.shape[2]):
        rho, vx, vy, vz = _density_velocity(_column(t, tid, i), one)
        m[tid, r, i] = rho
        m[tid, r + 1, i] = vx + shift * gx
        m[tid, r + 2, i] = vy + shift * gy
        m[tid, r + 3, i] = vz + shift * gz


@njit(inline="always", **_OPTS)
def _scratch_node(m, tid, r, i, cs):
    """``node`` (:func:`_node_state`) of node ``i`` from the moment rows ``m[tid, r:r + 4]``."""
    return _node_state(m[tid, r, i], m[tid, r + 1, i], m[tid, r + 2, i], m[tid, r + 3, i], cs)


@njit(inline="always", **_OPTS)
def _collide_rest(f_dst, t, m, tid, r, row, solid, cs):
    """Rest population of the scratch row (:func:`_rest`); solid nodes get ``w_0``."""
    k, j = row
    w0 = cs[K_W0]
    for i in range(t.shape[2]):
        val = _rest(t[tid, 0, i], _scratch_node(m, tid, r, i, cs), cs)
        f_dst[0, k, j, i] = w0 if solid[k, j, i] != 0 else val


@njit(inline="always", **_OPTS)
def _collide_pair(f_dst, t, m, tid, r, row, solid, p, pair, cs):
    """Populations ``p`` (odd) and ``p + 1`` of the scratch row (:func:`_pair`), ``pair =
    (sx, sy, sz, w, bw, alpha)``; solid nodes get ``w``."""
    k, j = row
    sx, sy, sz, w, bw, alpha = pair
    gc = sx * cs[K_GX] + sy * cs[K_GY] + sz * cs[K_GZ]
    for i in range(t.shape[2]):
        vp, vn = _pair(t[tid, p, i], t[tid, p + 1, i], _scratch_node(m, tid, r, i, cs),
                       (sx, sy, sz, w, bw, alpha, gc), cs)
        sol = solid[k, j, i] != 0
        f_dst[p, k, j, i] = w if sol else vp
        f_dst[p + 1, k, j, i] = w if sol else vn


@njit(**_OPTS)
def _collide_row(f_dst, t, m, tid, r, row, solid, cs):
    """Collide the pulled row ``t[tid, 0:15]`` with its moments ``m[tid, r:r + 4]``
    (:func:`_moments_row`) into ``f_dst[:, k, j, :]`` (``row = (k, j)``).

    Each x loop touches few arrays, so LLVM vectorises it (a single loop over all 15
    streams needs more run-time alias checks than it allows).  Same arithmetic as
    :func:`_node`.
    """
    one, zero, mone = cs[K_ONE], cs[K_ZERO], cs[K_MONE]
    wa, wd, bwa, bwd = cs[K_WA], cs[K_WD], cs[K_BWA], cs[K_BWD]
    aa, ad = cs[K_ALPHA_AXIS], cs[K_ALPHA_DIAG]
    _collide_rest(f_dst, t, m, tid, r, row, solid, cs)
    _collide_pair(f_dst, t, m, tid, r, row, solid, 1, (one, zero, zero, wa, bwa, aa), cs)
    _collide_pair(f_dst, t, m, tid, r, row, solid, 3, (zero, one, zero, wa, bwa, aa), cs)
    _collide_pair(f_dst, t, m, tid, r, row, solid, 5, (zero, zero, one, wa, bwa, aa), cs)
    _collide_pair(f_dst, t, m, tid, r, row, solid, 7, (one, one, one, wd, bwd, ad), cs)
    _collide_pair(f_dst, t, m, tid, r, row, solid, 9, (one, one, mone, wd, bwd, ad), cs)
    _collide_pair(f_dst, t, m, tid, r, row, solid, 11, (one, mone, one, wd, bwd, ad), cs)
    _collide_pair(f_dst, t, m, tid, r, row, solid, 13, (mone, one, one, wd, bwd, ad), cs)


@njit(parallel=True, **_OPTS)
def stream_collide_pull(f_src: np.ndarray, f_dst: np.ndarray, solid: np.ndarray,
                        consts: np.ndarray, periodic_x: bool, periodic_y: bool,
                        periodic_z: bool, scratch: np.ndarray) -> None:
    """One fused time step, two-array pull scheme (see the module docstring).

    Row by row (prange over z): a row far from walls and faces is streamed and collided
    in one loop (:func:`_fused_row`); for the others the 15 pulled populations of the x
    row are gathered into a per-thread scratch row, the moments computed, then collision
    + force written to ``f_dst`` (:func:`_collide_row`).  The scratch rows stay in L1/L2,
    so main-memory traffic is that of a fused step.

    Parameters
    ----------
    f_src : array (15, nz, ny, nx), post-collision populations of time t (read only).
    f_dst : array (15, nz, ny, nx), receives the post-collision populations of t + 1.
        Must not alias ``f_src``.
    solid : uint8 array (nz, ny, nx), nonzero at solid (bounce-back) nodes.
    consts : array (N_CONSTS,) of the population dtype, from :func:`kernel_constants`.
    periodic_x, periodic_y, periodic_z : per-axis periodicity; a non-periodic axis has
        half-way bounce-back walls on both of its domain faces.
    scratch : array (n_threads, 19, nx) of the population dtype, ``n_threads >=
        numba.config.NUMBA_NUM_THREADS`` (:func:`make_scratch`); overwritten.
    """
    nz, ny = solid.shape[0], solid.shape[1]
    cs = _unpack(consts)
    periodic = (periodic_x, periodic_y, periodic_z)
    t = scratch  # rows 0-14: pulled populations; 15-18: rho, u (C-contiguous: no gathers)
    for k in prange(nz):
        tid = numba.get_thread_id()
        for j in range(ny):
            nb = _row_neighbours(solid, k, j, periodic)
            if nb[0]:
                _fused_row(f_src, f_dst, k, j, nb, cs)
                continue
            _pull_rows(t, tid, f_src, solid, (k, j), nb, periodic_x)
            _moments_row(t, t, tid, MOMENT_ROW, cs)
            _collide_row(f_dst, t, t, tid, MOMENT_ROW, (k, j), solid, cs)


def make_scratch(nx: int, dtype: np.dtype | type) -> np.ndarray:
    """Per-thread row scratch for :func:`stream_collide_pull`, shape (n_threads, 19, nx)."""
    return np.zeros((numba.config.NUMBA_NUM_THREADS, 19, nx), dtype=dtype)


@njit(cache=True, parallel=True)
def copy15(src: np.ndarray, dst: np.ndarray) -> None:
    """Bandwidth bound: stream 15 arrays in and 15 out per cell, no arithmetic.

    Same loop nest as :func:`stream_collide_pull` (prange over z, x innermost), so its
    MLUPS is the memory-bandwidth ceiling of a two-array step.

    Parameters
    ----------
    src, dst : arrays (15, nz, ny, nx) of the same dtype; ``dst[:] = src``.
    """
    nz, ny, nx = src.shape[1:]
    for k in prange(nz):
        for j in range(ny):
            for i in range(nx):
                dst[0, k, j, i] = src[0, k, j, i]
                dst[1, k, j, i] = src[1, k, j, i]
                dst[2, k, j, i] = src[2, k, j, i]
                dst[3, k, j, i] = src[3, k, j, i]
                dst[4, k, j, i] = src[4, k, j, i]
                dst[5, k, j, i] = src[5, k, j, i]
                dst[6, k, j, i] = src[6, k, j, i]
                dst[7, k, j, i] = src[7, k, j, i]
                dst[8, k, j, i] = src[8, k, j, i]
                dst[9, k, j, i] = src[9, k, j, i]
                dst[10, k, j, i] = src[10, k, j, i]
                dst[11, k, j, i] = src[11, k, j, i]
                dst[12, k, j, i] = src[12, k, j, i]
                dst[13, k, j, i] = src[13, k, j, i]
                dst[14, k, j, i] = src[14, k, j, i]


#: The same step compiled without threads (``prange`` runs as ``range``): for small grids,
#: where the per-call cost of waking the thread pool exceeds the work.
#: (A renamed copy of the Python function: numba's disk cache is keyed by the qualified
#: name, and the threaded and serial builds must not share cache entries.)
stream_collide_pull_serial = njit(**_OPTS)(
    _renamed(stream_collide_pull.py_func, "stream_collide_pull_serial"))

#: Below this many nodes :class:`lbm.solver.LBMSolver` uses the serial kernel.
SERIAL_BELOW_NODES: int = 32768
