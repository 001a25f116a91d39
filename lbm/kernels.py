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

The scalars travel in one array ``consts`` of the population dtype (see
:func:`kernel_constants` and the ``K_*`` indices) so that a float32 run does all its
arithmetic in float32: a Python float literal inside a kernel would promote it to float64.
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

#: Indices into the ``consts`` array read by the kernels.
K_OMEGA, K_OMC, K_ALPHA_AXIS, K_ALPHA_DIAG, K_BETA, K_SHIFT = 0, 1, 2, 3, 4, 5
K_GX, K_GY, K_GZ, K_W0, K_WA, K_WD = 6, 7, 8, 9, 10, 11
K_ONE, K_C15, K_C3, K_C45, K_C9 = 12, 13, 14, 15, 16
N_CONSTS = 17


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
def _pull_row(t, tid, q, f_src, qo, k, j, ks, js, solid, cx, periodic_x, row_out):
    """``t[tid, q, :] = f*_q(x - c_q)`` along one x row, bounce-back ``f*_qo(x)``.

    ``(ks, js)`` is the source row, ``cx`` the x component of ``c_q``; ``row_out`` is
    True when the source row lies beyond a non-periodic y or z face.  A source row with
    no solid node (and no non-periodic x face to cross) is a plain shifted copy: one load
    per node instead of two plus the mask (measured +5-7 % on a periodic 128^3 box).
    """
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


@njit(inline="always", **_OPTS)
def _moments_row(t, m, tid, one, shift, gx, gy, gz):
    """Density and equilibrium velocity of the pulled row: ``m[tid, 15:19, :]``."""
    nx = t.shape[2]
    for i in range(nx):
        f0 = t[tid, 0, i]
        f1 = t[tid, 1, i]
        f2 = t[tid, 2, i]
        f3 = t[tid, 3, i]
        f4 = t[tid, 4, i]
        f5 = t[tid, 5, i]
        f6 = t[tid, 6, i]
        f7 = t[tid, 7, i]
        f8 = t[tid, 8, i]
        f9 = t[tid, 9, i]
        f10 = t[tid, 10, i]
        f11 = t[tid, 11, i]
        f12 = t[tid, 12, i]
        f13 = t[tid, 13, i]
        f14 = t[tid, 14, i]
        rho = (f0 + f1 + f2 + f3 + f4 + f5 + f6 + f7 + f8 + f9 + f10 + f11 + f12
               + f13 + f14)
        inv = one / rho
        m[tid, 15, i] = rho
        m[tid, 16, i] = (f1 - f2 + f7 - f8 + f9 - f10 + f11 - f12 - f13 + f14) * inv + shift * gx
        m[tid, 17, i] = (f3 - f4 + f7 - f8 + f9 - f10 - f11 + f12 + f13 - f14) * inv + shift * gy
        m[tid, 18, i] = (f5 - f6 + f7 - f8 - f9 + f10 + f11 - f12 + f13 - f14) * inv + shift * gz


@njit(inline="always", **_OPTS)
def _collide_rest(f_dst, t, m, tid, k, j, solid, omega, omc, w0, bw0, gx, gy, gz, one, c15,
                  c3):
    """Rest population: ``f*_0 = (1 - omega) f_0 + omega f^eq_0 + beta w_0 (-3 u . F)``."""
    nx = t.shape[2]
    for i in range(nx):
        rho = m[tid, 15, i]
        ux = m[tid, 16, i]
        uy = m[tid, 17, i]
        uz = m[tid, 18, i]
        base = one - c15 * (ux * ux + uy * uy + uz * uz)
        sf = -c3 * rho * (ux * gx + uy * gy + uz * gz)
        val = omc * t[tid, 0, i] + omega * rho * w0 * base + bw0 * sf
        f_dst[0, k, j, i] = w0 if solid[k, j, i] != 0 else val


@njit(inline="always", **_OPTS)
def _collide_pair(f_dst, t, m, tid, p, n, k, j, solid, sx, sy, sz, omega, omc, w, bw, alpha,
                  gx, gy, gz, one, c15, c3, c45, c9):
    """Populations ``p`` and its opposite ``n`` (c_p = (sx, sy, sz)): BGK + force, Eqs. 1, 9."""
    nx = t.shape[2]
    gc = sx * gx + sy * gy + sz * gz
    for i in range(nx):
        rho = m[tid, 15, i]
        ux = m[tid, 16, i]
        uy = m[tid, 17, i]
        uz = m[tid, 18, i]
        base = one - c15 * (ux * ux + uy * uy + uz * uz)
        sf = -c3 * rho * (ux * gx + uy * gy + uz * gz)
        cu = sx * ux + sy * uy + sz * uz
        cf = rho * gc
        er = omega * rho * w
        sym = er * (base + c45 * cu * cu) + bw * (c9 * cu * cf + sf)
        asym = er * c3 * cu + alpha * cf
        sol = solid[k, j, i] != 0
        vp = omc * t[tid, p, i] + sym + asym
        vn = omc * t[tid, n, i] + sym - asym
        f_dst[p, k, j, i] = w if sol else vp
        f_dst[n, k, j, i] = w if sol else vn


@njit(inline="always", **_OPTS)
def _fused_pair(f_dst, fp, fn, p, n, k, j, i, rho, ux, uy, uz, base, sf, sx, sy, sz, omega,
                omc, w, bw, alpha, gc, c3, c45, c9):
    """Write ``f*_p, f*_n`` of one node: the arithmetic of :func:`_collide_pair`."""
    cu = sx * ux + sy * uy + sz * uz
    cf = rho * gc
    er = omega * rho * w
    sym = er * (base + c45 * cu * cu) + bw * (c9 * cu * cf + sf)
    asym = er * c3 * cu + alpha * cf
    f_dst[p, k, j, i] = omc * fp + sym + asym
    f_dst[n, k, j, i] = omc * fn + sym - asym


@njit(inline="always", **_OPTS)
def _unpack(consts):
    """The scalars of ``consts`` (:func:`kernel_constants`) as one tuple, in the order
    :func:`_node` takes them, so that inlined helpers take a single argument."""
    one = consts[K_ONE]
    zero = one - one
    beta = consts[K_BETA]
    return (consts[K_OMEGA], consts[K_OMC], consts[K_ALPHA_AXIS], consts[K_ALPHA_DIAG],
            consts[K_SHIFT], consts[K_GX], consts[K_GY], consts[K_GZ], consts[K_W0],
            consts[K_WA], consts[K_WD], beta * consts[K_W0], beta * consts[K_WA],
            beta * consts[K_WD], one, zero, zero - one, consts[K_C15], consts[K_C3],
            consts[K_C45], consts[K_C9])


@njit(inline="always", **_OPTS)
def _node(dst, a, b, i, swapped, f0, f1, f2, f3, f4, f5, f6, f7, f8, f9, f10, f11, f12,
          f13, f14, cs):
    """BGK + body force (Eqs. 1-6, 9) of one node's pulled populations ``f0 ... f14``.

    Writes ``f*_q`` to ``dst[s(q), a, b, i]``, ``s(q) = opp(q)`` when ``swapped`` (the
    in-place AA step of :mod:`lbm.aa`) else ``q``.  ``cs`` is the tuple of
    :func:`_unpack`.  The one place the fused kernels spell out the collision; the
    scratch path (:func:`_collide_pair`) does the same arithmetic in the same order.
    """
    (omega, omc, alpha_a, alpha_d, shift, gx, gy, gz, w0, wa, wd, bw0, bwa, bwd, one, zero,
     mone, c15, c3, c45, c9) = cs
    g7 = gx + gy + gz
    g9 = gx + gy - gz
    g11 = gx - gy + gz
    g13 = -gx + gy + gz
    rho = (f0 + f1 + f2 + f3 + f4 + f5 + f6 + f7 + f8 + f9 + f10 + f11 + f12
           + f13 + f14)
    inv = one / rho
    ux = (f1 - f2 + f7 - f8 + f9 - f10 + f11 - f12 - f13 + f14) * inv + shift * gx
    uy = (f3 - f4 + f7 - f8 + f9 - f10 - f11 + f12 + f13 - f14) * inv + shift * gy
    uz = (f5 - f6 + f7 - f8 - f9 + f10 + f11 - f12 + f13 - f14) * inv + shift * gz
    base = one - c15 * (ux * ux + uy * uy + uz * uz)
    sf = -c3 * rho * (ux * gx + uy * gy + uz * gz)
    dst[0, a, b, i] = omc * f0 + omega * rho * w0 * base + bw0 * sf
    s = 1 if swapped else 0  # slot of q is q + s for odd q and q - s for even q
    _fused_pair(dst, f1, f2, 1 + s, 2 - s, a, b, i, rho, ux, uy, uz, base, sf, one, zero,
                zero, omega, omc, wa, bwa, alpha_a, gx, c3, c45, c9)
    _fused_pair(dst, f3, f4, 3 + s, 4 - s, a, b, i, rho, ux, uy, uz, base, sf, zero, one,
                zero, omega, omc, wa, bwa, alpha_a, gy, c3, c45, c9)
    _fused_pair(dst, f5, f6, 5 + s, 6 - s, a, b, i, rho, ux, uy, uz, base, sf, zero, zero,
                one, omega, omc, wa, bwa, alpha_a, gz, c3, c45, c9)
    _fused_pair(dst, f7, f8, 7 + s, 8 - s, a, b, i, rho, ux, uy, uz, base, sf, one, one, one,
                omega, omc, wd, bwd, alpha_d, g7, c3, c45, c9)
    _fused_pair(dst, f9, f10, 9 + s, 10 - s, a, b, i, rho, ux, uy, uz, base, sf, one, one,
                mone, omega, omc, wd, bwd, alpha_d, g9, c3, c45, c9)
    _fused_pair(dst, f11, f12, 11 + s, 12 - s, a, b, i, rho, ux, uy, uz, base, sf, one, mone,
                one, omega, omc, wd, bwd, alpha_d, g11, c3, c45, c9)
    _fused_pair(dst, f13, f14, 13 + s, 14 - s, a, b, i, rho, ux, uy, uz, base, sf, mone, one,
                one, omega, omc, wd, bwd, alpha_d, g13, c3, c45, c9)


@njit(inline="always", **_OPTS)
def _fused_row(f_src, f_dst, k, j, km, kp, jm, jp, omega, omc, w0, wa, wd, bw0, bwa, bwd,
               alpha_a, alpha_d, shift, gx, gy, gz, one, zero, mone, c15, c3, c45, c9):
    """Stream + collide one x row whose 3 x 3 source rows hold no solid node (x periodic).

    One loop over the whole row with the periodic x neighbour chosen by a conditional:
    15 loads and 15 stores per node and nothing else, which LLVM vectorises (checked:
    packed FMA on ymm).  The collision is :func:`_node`.
    """
    nx = f_src.shape[3]
    cs = (omega, omc, alpha_a, alpha_d, shift, gx, gy, gz, w0, wa, wd, bw0, bwa, bwd, one,
          zero, mone, c15, c3, c45, c9)
    for i in range(nx):
        im = i - 1 if i > 0 else nx - 1
        ip = i + 1 if i < nx - 1 else 0
        _node(f_dst, k, j, i, False, f_src[0, k, j, i], f_src[1, k, j, im],
              f_src[2, k, j, ip], f_src[3, k, jm, i], f_src[4, k, jp, i], f_src[5, km, j, i],
              f_src[6, kp, j, i], f_src[7, km, jm, im], f_src[8, kp, jp, ip],
              f_src[9, kp, jm, im], f_src[10, km, jp, ip], f_src[11, km, jp, im],
              f_src[12, kp, jm, ip], f_src[13, km, jm, ip], f_src[14, kp, jp, im], cs)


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


@njit(parallel=True, **_OPTS)
def stream_collide_pull(f_src: np.ndarray, f_dst: np.ndarray, solid: np.ndarray,
                        consts: np.ndarray, periodic_x: bool, periodic_y: bool,
                        periodic_z: bool, scratch: np.ndarray) -> None:
    """One fused time step, two-array pull scheme (see the module docstring).

    Row by row (prange over z): the 15 pulled populations of an x row are gathered into
    a per-thread scratch row, the moments computed, then collision + force written to
    ``f_dst``.  Each of these x loops touches few arrays, so LLVM vectorises them (a
    single loop over all 15 streams needs more run-time alias checks than it allows);
    the scratch rows stay in L1/L2, so main-memory traffic is that of a fused step.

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
    omega = consts[K_OMEGA]
    omc = consts[K_OMC]
    alpha_a = consts[K_ALPHA_AXIS]
    alpha_d = consts[K_ALPHA_DIAG]
    beta = consts[K_BETA]
    shift = consts[K_SHIFT]
    gx = consts[K_GX]
    gy = consts[K_GY]
    gz = consts[K_GZ]
    w0 = consts[K_W0]
    wa = consts[K_WA]
    wd = consts[K_WD]
    one = consts[K_ONE]
    c15 = consts[K_C15]
    c3 = consts[K_C3]
    c45 = consts[K_C45]
    c9 = consts[K_C9]
    zero = one - one
    mone = zero - one
    bw0 = beta * w0
    bwa = beta * wa
    bwd = beta * wd
    npy = not periodic_y
    npz = not periodic_z
    t = scratch  # rows 0-14: pulled populations; 15-18: rho, u (C-contiguous: no gathers)
    mo = scratch
    # Pass 2: every other row, through the per-thread scratch.
    for k in prange(nz):
        tid = numba.get_thread_id()
        km = k - 1 if k > 0 else nz - 1
        kp = k + 1 if k < nz - 1 else 0
        # Bitwise & and | on the face flags, not `and` / `or`: the short-circuit branches
        # kept LLVM from vectorising the fused row loop (measured 26 vs 65 MLUPS, 128^3).
        ozm = (k == 0) & npz
        ozp = (k == nz - 1) & npz
        for j in range(ny):
            jm = j - 1 if j > 0 else ny - 1
            jp = j + 1 if j < ny - 1 else 0
            oym = (j == 0) & npy
            oyp = (j == ny - 1) & npy
            fast = periodic_x & ((oym | oyp | ozm | ozp) == False)
            if fast and _rows_fluid(solid, km, k, kp, jm, j, jp):
                _fused_row(f_src, f_dst, k, j, km, kp, jm, jp, omega, omc, w0, wa, wd, bw0,
                           bwa, bwd, alpha_a, alpha_d, shift, gx, gy, gz, one, zero, mone,
                           c15, c3, c45, c9)
                continue
            _pull_row(t, tid, 0, f_src, 0, k, j, k, j, solid, 0, periodic_x, False)
            _pull_row(t, tid, 1, f_src, 2, k, j, k, j, solid, 1, periodic_x, False)
            _pull_row(t, tid, 2, f_src, 1, k, j, k, j, solid, -1, periodic_x, False)
            _pull_row(t, tid, 3, f_src, 4, k, j, k, jm, solid, 0, periodic_x, oym)
            _pull_row(t, tid, 4, f_src, 3, k, j, k, jp, solid, 0, periodic_x, oyp)
            _pull_row(t, tid, 5, f_src, 6, k, j, km, j, solid, 0, periodic_x, ozm)
            _pull_row(t, tid, 6, f_src, 5, k, j, kp, j, solid, 0, periodic_x, ozp)
            _pull_row(t, tid, 7, f_src, 8, k, j, km, jm, solid, 1, periodic_x, oym | ozm)
            _pull_row(t, tid, 8, f_src, 7, k, j, kp, jp, solid, -1, periodic_x, oyp | ozp)
            _pull_row(t, tid, 9, f_src, 10, k, j, kp, jm, solid, 1, periodic_x, oym | ozp)
            _pull_row(t, tid, 10, f_src, 9, k, j, km, jp, solid, -1, periodic_x, oyp | ozm)
            _pull_row(t, tid, 11, f_src, 12, k, j, km, jp, solid, 1, periodic_x, oyp | ozm)
            _pull_row(t, tid, 12, f_src, 11, k, j, kp, jm, solid, -1, periodic_x, oym | ozp)
            _pull_row(t, tid, 13, f_src, 14, k, j, km, jm, solid, -1, periodic_x, oym | ozm)
            _pull_row(t, tid, 14, f_src, 13, k, j, kp, jp, solid, 1, periodic_x, oyp | ozp)
            _moments_row(t, mo, tid, one, shift, gx, gy, gz)
            _collide_rest(f_dst, t, mo, tid, k, j, solid, omega, omc, w0, bw0, gx, gy, gz, one,
                          c15, c3)
            _collide_pair(f_dst, t, mo, tid, 1, 2, k, j, solid, one, zero, zero, omega,
                          omc, wa, bwa, alpha_a, gx, gy, gz, one, c15, c3, c45, c9)
            _collide_pair(f_dst, t, mo, tid, 3, 4, k, j, solid, zero, one, zero, omega,
                          omc, wa, bwa, alpha_a, gx, gy, gz, one, c15, c3, c45, c9)
            _collide_pair(f_dst, t, mo, tid, 5, 6, k, j, solid, zero, zero, one, omega,
                          omc, wa, bwa, alpha_a, gx, gy, gz, one, c15, c3, c45, c9)
            _collide_pair(f_dst, t, mo, tid, 7, 8, k, j, solid, one, one, one, omega,
                          omc, wd, bwd, alpha_d, gx, gy, gz, one, c15, c3, c45, c9)
            _collide_pair(f_dst, t, mo, tid, 9, 10, k, j, solid, one, one, mone, omega,
                          omc, wd, bwd, alpha_d, gx, gy, gz, one, c15, c3, c45, c9)
            _collide_pair(f_dst, t, mo, tid, 11, 12, k, j, solid, one, mone, one, omega,
                          omc, wd, bwd, alpha_d, gx, gy, gz, one, c15, c3, c45, c9)
            _collide_pair(f_dst, t, mo, tid, 13, 14, k, j, solid, mone, one, one, omega,
                          omc, wd, bwd, alpha_d, gx, gy, gz, one, c15, c3, c45, c9)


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

