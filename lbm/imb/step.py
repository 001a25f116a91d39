"""The IMB step kernels: pull streaming and the collision of Eq. 14.

Leonardi et al. (2016), Sec. 2.3: at a node covered with ``B = sum_d B_d`` (Eqs. 15-16)
and solid velocity ``u_s``,
``f_i - (1 - B)(f_i - f_i^eq)/tau + B Omega_i^s + (1 - B) A rho G.c_i`` (Eq. 14), with
the solid operator Omega^s NBB (Eq. 17), SP (Eq. 18) or HBB (Eq. 19); elsewhere BGK with
the Strack & Cook force (Eq. 9).  Each covered node also yields the momentum exchange
``sum_i Omega_i^s c_i`` from which :mod:`lbm.imb.force` takes Eqs. 20-21.

:func:`stream_collide_imb_rows` (the default) works by x rows like the solver's kernel
:func:`lbm.kernels.stream_collide_pull`, with its voxel wall mask and float32 or float64
populations: rows without a covered node take that kernel's plain path, covered rows
Eq. 14 in vectorisable loops, and the momentum exchange of each covered row is summed over
its footprint segments while the row is in cache.  :func:`stream_collide_imb` is the
scalar per-node kernel (float64, domain faces only) with the per-covered-node layout;
both are tested against :func:`lbm.imb.reference.stream_collide_imb_reference`.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import njit, prange

from lbm.kernels import _fused_row, _pull_row, _rows_fluid
from lbm.lattice import OPPOSITE, C, W

#: Solid collision operators Omega^s: NBB (Eq. 17), SP (Eq. 18), HBB (Eq. 19).
OPERATORS: tuple[str, ...] = ("nbb", "sp", "hbb")


#: Strack & Cook coefficient for D3Q15, A = 1 / (10 c^2) (Eq. 9), multiplied by the local
#: density in the kernel (the convention of :mod:`lbm.forcing`).
STRACK_COOK_A: float = 0.1


_CX = C[:, 0].copy()


_CY = C[:, 1].copy()


_CZ = C[:, 2].copy()


_OPP = OPPOSITE.copy()


_W = W.copy()


@njit(cache=True, parallel=True)
def stream_collide_imb(f_src, f_dst, tau, gx, gy, gz, px, py, pz, cov_index, cov_bsum,
                       cov_us, operator, cov_mom, scratch):
    """One fused pull-stream + collide step; Eq. 14 at covered nodes, Eq. 9 elsewhere.

    At a node the pulled populations ``f_i = f_src[i, x - c_i]`` (time t, pre-collision)
    give ``rho``, ``u = sum f c / rho``; uncovered nodes do BGK + Strack & Cook
    ``f_i - (f_i - f_i^eq)/tau + A rho G.c_i`` (Eq. 9); a covered node with ``B = sum B_d``
    and solid velocity ``u_s`` does Eq. 14,
    ``f_i - (1 - B)(f_i - f_i^eq)/tau + B Omega_i^s + (1 - B) A rho G.c_i``, with Omega^s
    NBB (Eq. 17), SP (Eq. 18) or HBB (Eq. 19), and stores ``sum_i Omega_i^s c_i``.
    Non-periodic axes are resting half-way bounce-back walls on the domain faces.

    Parameters
    ----------
    f_src : (15, nz, ny, nx) float64, post-collision populations of the last step.
    f_dst : (15, nz, ny, nx) float64, output (must not alias ``f_src``).
    tau : float, BGK relaxation time (> 1/2).
    gx, gy, gz : float, body-force acceleration G of Eq. 9.  As in :mod:`lbm.forcing`
        the coefficient is ``A = rho / 10`` with the local density, so a node gains
        exactly ``rho G`` of momentum per step (the paper's ``A = 1/10`` at rho = 1).
    px, py, pz : bool, periodic axes.
    cov_index : (nz, ny, nx) int32, covered index or -1.
    cov_bsum : (n_cov,) float64, sum of B_d per covered node (<= 1).
    cov_us : (3, n_cov) float64, solid velocity per covered node.
    operator : int, index in :data:`OPERATORS`.
    cov_mom : (3, n_cov) float64, output ``sum_i Omega_i^s c_i`` per covered node.
    scratch : (nz, 3, 15) float64, work space (one row per z-plane; no allocation here).
    """
    nz = f_src.shape[1]
    ny = f_src.shape[2]
    nx = f_src.shape[3]
    om = 1.0 / tau
    npx = not px
    npy = not py
    npz = not pz
    for k in prange(nz):
        fin = scratch[k, 0]
        feq = scratch[k, 1]
        fes = scratch[k, 2]
        km = k - 1 if k > 0 else nz - 1
        kp = k + 1 if k < nz - 1 else 0
        ozm = (k == 0) and npz
        ozp = (k == nz - 1) and npz
        for j in range(ny):
            jm = j - 1 if j > 0 else ny - 1
            jp = j + 1 if j < ny - 1 else 0
            oym = (j == 0) and npy
            oyp = (j == ny - 1) and npy
            for i in range(nx):
                im = i - 1 if i > 0 else nx - 1
                ip = i + 1 if i < nx - 1 else 0
                oxm = (i == 0) and npx
                oxp = (i == nx - 1) and npx
                # pull f_q(x) = f*_q(x - c_q), or f*_opp(q)(x) across a wall face
                fin[0] = f_src[0, k, j, i]
                fin[1] = f_src[2, k, j, i] if oxm else f_src[1, k, j, im]
                fin[2] = f_src[1, k, j, i] if oxp else f_src[2, k, j, ip]
                fin[3] = f_src[4, k, j, i] if oym else f_src[3, k, jm, i]
                fin[4] = f_src[3, k, j, i] if oyp else f_src[4, k, jp, i]
                fin[5] = f_src[6, k, j, i] if ozm else f_src[5, km, j, i]
                fin[6] = f_src[5, k, j, i] if ozp else f_src[6, kp, j, i]
                fin[7] = f_src[8, k, j, i] if oxm | oym | ozm else f_src[7, km, jm, im]
                fin[8] = f_src[7, k, j, i] if oxp | oyp | ozp else f_src[8, kp, jp, ip]
                fin[9] = f_src[10, k, j, i] if oxm | oym | ozp else f_src[9, kp, jm, im]
                fin[10] = f_src[9, k, j, i] if oxp | oyp | ozm else f_src[10, km, jp, ip]
                fin[11] = f_src[12, k, j, i] if oxm | oyp | ozm else f_src[11, km, jp, im]
                fin[12] = f_src[11, k, j, i] if oxp | oym | ozp else f_src[12, kp, jm, ip]
                fin[13] = f_src[14, k, j, i] if oxp | oym | ozm else f_src[13, km, jm, ip]
                fin[14] = f_src[13, k, j, i] if oxm | oyp | ozp else f_src[14, kp, jp, im]
                rho = 0.0
                mx = 0.0
                my = 0.0
                mz = 0.0
                for q in range(15):
                    v = fin[q]
                    rho += v
                    mx += v * _CX[q]
                    my += v * _CY[q]
                    mz += v * _CZ[q]
                ux = mx / rho
                uy = my / rho
                uz = mz / rho
                usq = ux * ux + uy * uy + uz * uz
                arho = STRACK_COOK_A * rho
                c = cov_index[k, j, i]
                if c < 0:
                    for q in range(15):
                        cu = _CX[q] * ux + _CY[q] * uy + _CZ[q] * uz
                        fe = _W[q] * rho * (1.0 + 3.0 * cu + 4.5 * cu * cu - 1.5 * usq)
                        gc = _CX[q] * gx + _CY[q] * gy + _CZ[q] * gz
                        f_dst[q, k, j, i] = fin[q] - om * (fin[q] - fe) + arho * gc
                else:
                    b = cov_bsum[c]
                    sx = cov_us[0, c]
                    sy = cov_us[1, c]
                    sz = cov_us[2, c]
                    ssq = sx * sx + sy * sy + sz * sz
                    for q in range(15):
                        cu = _CX[q] * ux + _CY[q] * uy + _CZ[q] * uz
                        feq[q] = _W[q] * rho * (1.0 + 3.0 * cu + 4.5 * cu * cu - 1.5 * usq)
                        cs = _CX[q] * sx + _CY[q] * sy + _CZ[q] * sz
                        fes[q] = _W[q] * rho * (1.0 + 3.0 * cs + 4.5 * cs * cs - 1.5 * ssq)
                    ox = 0.0
                    oy = 0.0
                    oz = 0.0
                    for q in range(15):
                        o = _OPP[q]
                        if operator == 0:
                            omega_s = fin[o] - fin[q] + fes[q] - feq[o]
                        elif operator == 1:
                            omega_s = fes[q] - fin[q] + (1.0 - om) * (fin[q] - fes[q])
                        else:
                            omega_s = fin[o] - fin[q] + fes[q] - fes[o]
                        ox += omega_s * _CX[q]
                        oy += omega_s * _CY[q]
                        oz += omega_s * _CZ[q]
                        gc = _CX[q] * gx + _CY[q] * gy + _CZ[q] * gz
                        f_dst[q, k, j, i] = (fin[q] - om * (1.0 - b) * (fin[q] - feq[q])
                                             + b * omega_s + (1.0 - b) * arho * gc)
                    cov_mom[0, c] = ox
                    cov_mom[1, c] = oy
                    cov_mom[2, c] = oz


_ROPTS = {"cache": True, "fastmath": {"contract"}, "error_model": "numpy"}


#: Scratch rows of :func:`stream_collide_imb_rows` (float64 part): rho, u (3), B, u_s (3),
#: sum Omega c (3).
_M_ROWS = 11


@njit(inline="always", **_ROPTS)
def _moments_row_imb(t, m, tid):
    """``m[tid, 0:4, :] = rho, u`` (float64) of the pulled row (Eqs. 2-3)."""
    nx = t.shape[2]
    for i in range(nx):
        f0 = np.float64(t[tid, 0, i])
        f1 = np.float64(t[tid, 1, i])
        f2 = np.float64(t[tid, 2, i])
        f3 = np.float64(t[tid, 3, i])
        f4 = np.float64(t[tid, 4, i])
        f5 = np.float64(t[tid, 5, i])
        f6 = np.float64(t[tid, 6, i])
        f7 = np.float64(t[tid, 7, i])
        f8 = np.float64(t[tid, 8, i])
        f9 = np.float64(t[tid, 9, i])
        f10 = np.float64(t[tid, 10, i])
        f11 = np.float64(t[tid, 11, i])
        f12 = np.float64(t[tid, 12, i])
        f13 = np.float64(t[tid, 13, i])
        f14 = np.float64(t[tid, 14, i])
        rho = (f0 + f1 + f2 + f3 + f4 + f5 + f6 + f7 + f8 + f9 + f10 + f11 + f12
               + f13 + f14)
        inv = 1.0 / rho
        m[tid, 0, i] = rho
        m[tid, 1, i] = (f1 - f2 + f7 - f8 + f9 - f10 + f11 - f12 - f13 + f14) * inv
        m[tid, 2, i] = (f3 - f4 + f7 - f8 + f9 - f10 - f11 + f12 + f13 - f14) * inv
        m[tid, 3, i] = (f5 - f6 + f7 - f8 - f9 + f10 + f11 - f12 + f13 - f14) * inv


@njit(inline="always", **_ROPTS)
def _load_solid_row(m, tid, k, j, node_b, node_us):
    """``m[tid, 4:8, :] = B, u_s`` of row (k, j); ``m[tid, 8:11, :] = 0``."""
    nx = m.shape[2]
    for i in range(nx):
        m[tid, 4, i] = node_b[k, j, i]
        m[tid, 5, i] = node_us[0, k, j, i]
        m[tid, 6, i] = node_us[1, k, j, i]
        m[tid, 7, i] = node_us[2, k, j, i]
        m[tid, 8, i] = 0.0
        m[tid, 9, i] = 0.0
        m[tid, 10, i] = 0.0


@njit(inline="always", **_ROPTS)
def _collide_pair_plain(f_dst, t, m, tid, p, n, k, j, solid, sx, sy, sz, om, w, gx, gy, gz):
    """Populations ``p`` and ``n = opp(p)``, c_p = (sx, sy, sz): BGK + Strack & Cook (Eq. 9)."""
    nx = t.shape[2]
    gc = 0.1 * (sx * gx + sy * gy + sz * gz)
    omc = 1.0 - om
    for i in range(nx):
        rho = m[tid, 0, i]
        ux = m[tid, 1, i]
        uy = m[tid, 2, i]
        uz = m[tid, 3, i]
        cu = sx * ux + sy * uy + sz * uz
        er = om * rho * w
        sym = er * (1.0 - 1.5 * (ux * ux + uy * uy + uz * uz) + 4.5 * cu * cu)
        asym = er * 3.0 * cu + rho * gc
        sol = solid[k, j, i] != 0
        vp = omc * t[tid, p, i] + sym + asym
        vn = omc * t[tid, n, i] + sym - asym
        f_dst[p, k, j, i] = w if sol else vp
        f_dst[n, k, j, i] = w if sol else vn


@njit(inline="always", **_ROPTS)
def _collide_pair_imb(f_dst, t, m, tid, p, n, k, j, solid, sx, sy, sz, om, w, gx, gy, gz,
                      a1, a2, a3, a4, a5):
    """Populations ``p`` and ``n = opp(p)`` by Eq. 14; adds ``(Omega_p - Omega_n) c_p``
    to ``m[tid, 8:11]``.

    The solid operator is ``Omega_p = a1 f_n + a2 f_p + a3 f^eq_p(u_s) + a4 f^eq_n(u_s)
    + a5 f^eq_n(u)``: NBB (Eq. 17) ``(1, -1, 1, 0, -1)``, SP (Eq. 18) ``(0, -1/tau,
    1/tau, 0, 0)``, HBB (Eq. 19) ``(1, -1, 1, -1, 0)`` (branch-free, so it vectorises).
    """
    nx = t.shape[2]
    gc = 0.1 * (sx * gx + sy * gy + sz * gz)
    for i in range(nx):
        rho = m[tid, 0, i]
        ux = m[tid, 1, i]
        uy = m[tid, 2, i]
        uz = m[tid, 3, i]
        b = m[tid, 4, i]
        vx = m[tid, 5, i]
        vy = m[tid, 6, i]
        vz = m[tid, 7, i]
        wr = w * rho
        cu = sx * ux + sy * uy + sz * uz
        sym = wr * (1.0 - 1.5 * (ux * ux + uy * uy + uz * uz) + 4.5 * cu * cu)
        asym = wr * 3.0 * cu
        cs = sx * vx + sy * vy + sz * vz
        ssym = wr * (1.0 - 1.5 * (vx * vx + vy * vy + vz * vz) + 4.5 * cs * cs)
        sasym = wr * 3.0 * cs
        fp = np.float64(t[tid, p, i])
        fn = np.float64(t[tid, n, i])
        fe_p = sym + asym
        fe_n = sym - asym
        fs_p = ssym + sasym
        fs_n = ssym - sasym
        o_p = a1 * fn + a2 * fp + a3 * fs_p + a4 * fs_n + a5 * fe_n
        o_n = a1 * fp + a2 * fn + a3 * fs_n + a4 * fs_p + a5 * fe_p
        ob = 1.0 - b
        force = ob * rho * gc
        vp = fp - om * ob * (fp - fe_p) + b * o_p + force
        vn = fn - om * ob * (fn - fe_n) + b * o_n - force
        sol = solid[k, j, i] != 0
        f_dst[p, k, j, i] = w if sol else vp
        f_dst[n, k, j, i] = w if sol else vn
        d = o_p - o_n
        m[tid, 8, i] += d * sx
        m[tid, 9, i] += d * sy
        m[tid, 10, i] += d * sz


@njit(inline="always", **_ROPTS)
def _collide_rest(f_dst, t, m, tid, k, j, solid, om, w0, a1, a2, a3, a4, a5, imb):
    """Rest population: Eq. 9 (``imb`` False) or Eq. 14 (``Omega_0`` as in
    :func:`_collide_pair_imb` with ``p = n = 0``)."""
    nx = t.shape[2]
    for i in range(nx):
        rho = m[tid, 0, i]
        ux = m[tid, 1, i]
        uy = m[tid, 2, i]
        uz = m[tid, 3, i]
        f0 = np.float64(t[tid, 0, i])
        fe = w0 * rho * (1.0 - 1.5 * (ux * ux + uy * uy + uz * uz))
        if imb:
            b = m[tid, 4, i]
            vx = m[tid, 5, i]
            vy = m[tid, 6, i]
            vz = m[tid, 7, i]
            fs = w0 * rho * (1.0 - 1.5 * (vx * vx + vy * vy + vz * vz))
            o0 = (a1 + a2) * f0 + (a3 + a4) * fs + a5 * fe
            val = f0 - om * (1.0 - b) * (f0 - fe) + b * o0
        else:
            val = f0 - om * (f0 - fe)
        f_dst[0, k, j, i] = w0 if solid[k, j, i] != 0 else val


@njit(inline="always", **_ROPTS)
def _zero_solid_mom(m, tid, k, j, solid):
    """``m[tid, 8:11, i] = 0`` at the row's wall nodes (no momentum exchange there)."""
    nx = m.shape[2]
    for i in range(nx):
        sol = solid[k, j, i] != 0
        m[tid, 8, i] = 0.0 if sol else m[tid, 8, i]
        m[tid, 9, i] = 0.0 if sol else m[tid, 9, i]
        m[tid, 10, i] = 0.0 if sol else m[tid, 10, i]


@njit(inline="always", **_ROPTS)
def _store_mom_row(m, tid, k, j, node_b, node_mom):
    """``node_mom[:, k, j, i] = m[tid, 8:11, i]`` at the row's covered nodes (B > 0)."""
    nx = m.shape[2]
    for i in range(nx):
        if node_b[k, j, i] > 0.0:
            node_mom[0, k, j, i] = m[tid, 8, i]
            node_mom[1, k, j, i] = m[tid, 9, i]
            node_mom[2, k, j, i] = m[tid, 10, i]


@njit(inline="always", **_ROPTS)
def _row_segment_sums(m, tid, k, j, ny, row_seg_start, seg_i0, seg_len, seg_b0, seg_b,
                      seg_slot, seg_sum):
    """The five sums of each segment of row (k, j) (:func:`segment_force_torque`) from
    the row's momentum exchange ``m[tid, 8:11]``, written at the segment's place in
    particle order."""
    row = k * ny + j
    for s in range(row_seg_start[row], row_seg_start[row + 1]):
        i0 = seg_i0[s]
        b0 = seg_b0[s]
        sx = 0.0
        sy = 0.0
        sz = 0.0
        qy = 0.0
        qz = 0.0
        for t in range(seg_len[s]):
            b = seg_b[b0 + t]
            ey = b * m[tid, 9, i0 + t]
            ez = b * m[tid, 10, i0 + t]
            sx += b * m[tid, 8, i0 + t]
            sy += ey
            sz += ez
            qy += t * ey
            qz += t * ez
        w = seg_slot[s]
        seg_sum[w, 0] = sx
        seg_sum[w, 1] = sy
        seg_sum[w, 2] = sz
        seg_sum[w, 3] = qy
        seg_sum[w, 4] = qz


@njit(inline="always", **_ROPTS)
def _imb_pair(f_dst, fp, fn, p, n, k, j, i, rho, ux, uy, uz, base_u, vx, vy, vz, base_s,
              b, omb, fob, sx, sy, sz, w, gc, a1, a2, a3, a4, a5):
    """Write ``f*_p, f*_n`` of one node by Eq. 14 (the arithmetic of
    :func:`_collide_pair_imb`); returns ``Omega_p - Omega_n``.

    ``base_u = 1 - 3/2 u.u``, ``base_s = 1 - 3/2 u_s.u_s``, ``omb = (1 - B) / tau``,
    ``fob = (1 - B) rho``, ``gc = A' c_p . G`` with ``A' = 1/10``.
    """
    wr = w * rho
    cu = sx * ux + sy * uy + sz * uz
    sym = wr * (base_u + 4.5 * cu * cu)
    asym = wr * 3.0 * cu
    cs = sx * vx + sy * vy + sz * vz
    ssym = wr * (base_s + 4.5 * cs * cs)
    sasym = wr * 3.0 * cs
    fe_p = sym + asym
    fe_n = sym - asym
    fs_p = ssym + sasym
    fs_n = ssym - sasym
    o_p = a1 * fn + a2 * fp + a3 * fs_p + a4 * fs_n + a5 * fe_n
    o_n = a1 * fp + a2 * fn + a3 * fs_n + a4 * fs_p + a5 * fe_p
    force = fob * gc
    f_dst[p, k, j, i] = fp - omb * (fp - fe_p) + b * o_p + force
    f_dst[n, k, j, i] = fn - omb * (fn - fe_n) + b * o_n - force
    return o_p - o_n


@njit(inline="always", **_ROPTS)
def _imb_row(f_src, f_dst, k, j, km, kp, jm, jp, node_b, node_us, m, tid, om, w0, wa, wd,
             gx, gy, gz, a1, a2, a3, a4, a5):
    """Stream + Eq. 14 along a whole x row whose 3 x 3 source rows hold no wall node
    (x periodic).

    One loop: 15 population loads, B and u_s, 15 population stores per node, and
    ``sum_i Omega_i^s c_i`` into the thread's scratch rows ``m[tid, 8:11]`` (read back by
    :func:`_row_segment_sums` and, when recorded, :func:`_store_mom_row`).  As in
    :func:`lbm.kernels._fused_row` the periodic x neighbour is chosen by a conditional
    (gathers once vectorised).  Cutting the row into its two end nodes and an interior
    with loop-invariant offsets (contiguous loads shifted by one node) was 25-35 % slower
    with 512-bit vectors, where every such load splits a cache line: 64^3 / 128^3 with
    every row covered, 41.2 / 35.2 against 62.4 / 45.6 MLUPS, results bit-identical.
    Every node takes Eq. 14; ``B = 0`` at the row's uncovered nodes reduces it to Eq. 9.
    Arithmetic is float64 whatever the population dtype.
    """
    nx = f_src.shape[3]
    ga = 0.1 * gx
    gb = 0.1 * gy
    gcz = 0.1 * gz
    g7 = 0.1 * (gx + gy + gz)
    g9 = 0.1 * (gx + gy - gz)
    g11 = 0.1 * (gx - gy + gz)
    g13 = 0.1 * (-gx + gy + gz)
    a12 = a1 + a2
    a34 = a3 + a4
    for i in range(nx):
        im = i - 1 if i > 0 else nx - 1
        ip = i + 1 if i < nx - 1 else 0
        f0 = np.float64(f_src[0, k, j, i])
        f1 = np.float64(f_src[1, k, j, im])
        f2 = np.float64(f_src[2, k, j, ip])
        f3 = np.float64(f_src[3, k, jm, i])
        f4 = np.float64(f_src[4, k, jp, i])
        f5 = np.float64(f_src[5, km, j, i])
        f6 = np.float64(f_src[6, kp, j, i])
        f7 = np.float64(f_src[7, km, jm, im])
        f8 = np.float64(f_src[8, kp, jp, ip])
        f9 = np.float64(f_src[9, kp, jm, im])
        f10 = np.float64(f_src[10, km, jp, ip])
        f11 = np.float64(f_src[11, km, jp, im])
        f12 = np.float64(f_src[12, kp, jm, ip])
        f13 = np.float64(f_src[13, km, jm, ip])
        f14 = np.float64(f_src[14, kp, jp, im])
        rho = (f0 + f1 + f2 + f3 + f4 + f5 + f6 + f7 + f8 + f9 + f10 + f11 + f12
               + f13 + f14)
        inv = 1.0 / rho
        ux = (f1 - f2 + f7 - f8 + f9 - f10 + f11 - f12 - f13 + f14) * inv
        uy = (f3 - f4 + f7 - f8 + f9 - f10 - f11 + f12 + f13 - f14) * inv
        uz = (f5 - f6 + f7 - f8 - f9 + f10 + f11 - f12 + f13 - f14) * inv
        b = node_b[k, j, i]
        vx = node_us[0, k, j, i]
        vy = node_us[1, k, j, i]
        vz = node_us[2, k, j, i]
        base_u = 1.0 - 1.5 * (ux * ux + uy * uy + uz * uz)
        base_s = 1.0 - 1.5 * (vx * vx + vy * vy + vz * vz)
        ob = 1.0 - b
        omb = om * ob
        fob = ob * rho
        fe0 = w0 * rho * base_u
        fs0 = w0 * rho * base_s
        o0 = a12 * f0 + a34 * fs0 + a5 * fe0
        f_dst[0, k, j, i] = f0 - omb * (f0 - fe0) + b * o0
        d1 = _imb_pair(f_dst, f1, f2, 1, 2, k, j, i, rho, ux, uy, uz, base_u, vx, vy, vz,
                       base_s, b, omb, fob, 1.0, 0.0, 0.0, wa, ga, a1, a2, a3, a4, a5)
        d3 = _imb_pair(f_dst, f3, f4, 3, 4, k, j, i, rho, ux, uy, uz, base_u, vx, vy, vz,
                       base_s, b, omb, fob, 0.0, 1.0, 0.0, wa, gb, a1, a2, a3, a4, a5)
        d5 = _imb_pair(f_dst, f5, f6, 5, 6, k, j, i, rho, ux, uy, uz, base_u, vx, vy, vz,
                       base_s, b, omb, fob, 0.0, 0.0, 1.0, wa, gcz, a1, a2, a3, a4, a5)
        d7 = _imb_pair(f_dst, f7, f8, 7, 8, k, j, i, rho, ux, uy, uz, base_u, vx, vy, vz,
                       base_s, b, omb, fob, 1.0, 1.0, 1.0, wd, g7, a1, a2, a3, a4, a5)
        d9 = _imb_pair(f_dst, f9, f10, 9, 10, k, j, i, rho, ux, uy, uz, base_u, vx, vy, vz,
                       base_s, b, omb, fob, 1.0, 1.0, -1.0, wd, g9, a1, a2, a3, a4, a5)
        d11 = _imb_pair(f_dst, f11, f12, 11, 12, k, j, i, rho, ux, uy, uz, base_u, vx, vy,
                        vz, base_s, b, omb, fob, 1.0, -1.0, 1.0, wd, g11, a1, a2, a3, a4, a5)
        d13 = _imb_pair(f_dst, f13, f14, 13, 14, k, j, i, rho, ux, uy, uz, base_u, vx, vy,
                        vz, base_s, b, omb, fob, -1.0, 1.0, 1.0, wd, g13, a1, a2, a3, a4, a5)
        m[tid, 8, i] = d1 + d7 + d9 + d11 - d13
        m[tid, 9, i] = d3 + d7 + d9 - d11 + d13
        m[tid, 10, i] = d5 + d7 - d9 + d11 + d13


@njit(parallel=True, **_ROPTS)
def stream_collide_imb_rows(f_src, f_dst, solid, tau, gx, gy, gz, px, py, pz, node_b,
                            node_us, row_cov, operator, node_mom, record, row_seg_start,
                            seg_i0, seg_len, seg_b0, seg_b, seg_slot, seg_sum, scratch_f,
                            scratch_m):
    """One pull-stream + collide step, Eq. 14 at covered nodes, Eq. 9 elsewhere, by rows.

    The same step as :func:`stream_collide_imb` (its reference) with the voxel wall mask
    of :class:`lbm.solver.LBMSolver` and float32 or float64 populations.  Row by row
    (prange over z) the 15 pulled populations of an x row go into a per-thread scratch
    row (bounce-back from ``solid`` nodes and non-periodic faces, as in
    :func:`lbm.kernels.stream_collide_pull`), then every x loop touches few arrays so
    that it vectorises.  A row without covered node (``row_cov == 0``) takes the plain
    BGK + Strack & Cook path; a covered row takes Eq. 14 at every node (``B = 0`` at its
    uncovered nodes reduces it to Eq. 9 exactly) and leaves ``sum_i Omega_i^s c_i`` of
    the row in the thread's scratch.  Solid nodes get the rest state ``w_q`` (and no
    momentum exchange).  Right after each covered row, while it is in cache, the sums of
    the footprint segments on it are written (:func:`_row_segment_sums`), from which
    :func:`segment_force_torque` gives the forces and torques.  This replaced storing
    ``node_mom`` every step and gathering it back over each particle's entries
    (:func:`particle_force_torque`): at 128^3 with 35 % coverage (6490 spheres of
    a/dx = 3, 257 k segments) the IMB step went from 1.66 / 1.69 / 1.76 to 1.52 / 1.51 /
    1.56 times the plain step (three same-process A/B runs, medians of 21 alternating
    repeats; the step without the force part 1.30-1.35).  Two details carry it: the
    segments' B_d are copied in row order (:func:`segment_weights`; read from the
    particles' slots they cost a cache miss per segment) and the sums are written in
    particle order (read back through an index, :func:`segment_force_torque` took 4.8
    instead of 1.4 ms).  Inlining the fast row once per operator, with its coefficients
    as constants, measured no faster (1.30 / 1.36 against 1.32 / 1.36) and is not done.
    Arithmetic is float64 whatever the population dtype.

    Parameters
    ----------
    f_src : (15, nz, ny, nx) float32/float64, post-collision populations of time t.
    f_dst : like ``f_src``, output, must not alias it.
    solid : (nz, ny, nx) uint8, nonzero at solid (bounce-back) nodes.
    tau : float, BGK relaxation time.
    gx, gy, gz : float, body-force acceleration G (Eq. 9, ``A = rho / 10``).
    px, py, pz : bool, periodic axes.
    node_b : (nz, ny, nx) float64, sum of B_d (<= 1), 0 at uncovered nodes.
    node_us : (3, nz, ny, nx) float64, solid velocity.
    row_cov : (nz, ny) uint8, 1 where the row holds a covered node.
    operator : int, index in :data:`OPERATORS`.
    node_mom : (3, nz, ny, nx) float64, output at the covered nodes (B > 0) when
        ``record``; other nodes are left untouched.
    record : bool, store ``sum_i Omega_i^s c_i`` in ``node_mom`` (it is needed only to
        inspect the momentum exchange: the forces come from the segment sums).
    row_seg_start, seg_i0, seg_len, seg_b0, seg_slot : the footprints' row segments
        (:func:`build_row_segments`).
    seg_b : float64, their B_d in row order (:func:`segment_weights`).
    seg_sum : (>= n_seg, 5) float64, output: the sums of each segment, at ``seg_slot``
        (:func:`segment_force_torque`).
    scratch_f : (n_threads, 15, nx) of the population dtype; scratch_m : (n_threads,
        11, nx) float64; ``n_threads >= numba.config.NUMBA_NUM_THREADS``.
    """
    nz, ny, _ = solid.shape
    om = 1.0 / tau
    if operator == 0:
        a1, a2, a3, a4, a5 = 1.0, -1.0, 1.0, 0.0, -1.0
    elif operator == 1:
        a1, a2, a3, a4, a5 = 0.0, -om, om, 0.0, 0.0
    else:
        a1, a2, a3, a4, a5 = 1.0, -1.0, 1.0, -1.0, 0.0
    w0 = _W[0]
    wa = _W[1]
    wd = _W[7]
    npy = not py
    npz = not pz
    t = scratch_f
    m = scratch_m
    for k in prange(nz):
        tid = numba.get_thread_id()
        km = k - 1 if k > 0 else nz - 1
        kp = k + 1 if k < nz - 1 else 0
        # bitwise & / | on the face flags (short-circuit and/or kept LLVM from
        # vectorising the fused row loops, see lbm.kernels.stream_collide_pull)
        ozm = (k == 0) & npz
        ozp = (k == nz - 1) & npz
        for j in range(ny):
            jm = j - 1 if j > 0 else ny - 1
            jp = j + 1 if j < ny - 1 else 0
            oym = (j == 0) & npy
            oyp = (j == ny - 1) & npy
            face = oym | oyp | ozm | ozp
            if px & (face == False) and _rows_fluid(solid, km, k, kp, jm, j, jp):
                if row_cov[k, j] == 0:
                    _fused_row(f_src, f_dst, k, j, km, kp, jm, jp, om, 1.0 - om, w0, wa, wd,
                               0.0, 0.0, 0.0, 0.1, 0.1, 0.0, gx, gy, gz, 1.0, 0.0, -1.0,
                               1.5, 3.0, 4.5, 9.0)
                else:
                    _imb_row(f_src, f_dst, k, j, km, kp, jm, jp, node_b, node_us, m,
                             tid, om, w0, wa, wd, gx, gy, gz, a1, a2, a3, a4, a5)
                    if record:
                        _store_mom_row(m, tid, k, j, node_b, node_mom)
                    _row_segment_sums(m, tid, k, j, ny, row_seg_start, seg_i0, seg_len,
                                      seg_b0, seg_b, seg_slot, seg_sum)
                continue
            _pull_row(t, tid, 0, f_src, 0, k, j, k, j, solid, 0, px, False)
            _pull_row(t, tid, 1, f_src, 2, k, j, k, j, solid, 1, px, False)
            _pull_row(t, tid, 2, f_src, 1, k, j, k, j, solid, -1, px, False)
            _pull_row(t, tid, 3, f_src, 4, k, j, k, jm, solid, 0, px, oym)
            _pull_row(t, tid, 4, f_src, 3, k, j, k, jp, solid, 0, px, oyp)
            _pull_row(t, tid, 5, f_src, 6, k, j, km, j, solid, 0, px, ozm)
            _pull_row(t, tid, 6, f_src, 5, k, j, kp, j, solid, 0, px, ozp)
            _pull_row(t, tid, 7, f_src, 8, k, j, km, jm, solid, 1, px, oym | ozm)
            _pull_row(t, tid, 8, f_src, 7, k, j, kp, jp, solid, -1, px, oyp | ozp)
            _pull_row(t, tid, 9, f_src, 10, k, j, kp, jm, solid, 1, px, oym | ozp)
            _pull_row(t, tid, 10, f_src, 9, k, j, km, jp, solid, -1, px, oyp | ozm)
            _pull_row(t, tid, 11, f_src, 12, k, j, km, jp, solid, 1, px, oyp | ozm)
            _pull_row(t, tid, 12, f_src, 11, k, j, kp, jm, solid, -1, px, oym | ozp)
            _pull_row(t, tid, 13, f_src, 14, k, j, km, jm, solid, -1, px, oym | ozm)
            _pull_row(t, tid, 14, f_src, 13, k, j, kp, jp, solid, 1, px, oyp | ozp)
            _moments_row_imb(t, m, tid)
            if row_cov[k, j] == 0:
                _collide_rest(f_dst, t, m, tid, k, j, solid, om, w0, a1, a2, a3, a4, a5,
                              False)
                _collide_pair_plain(f_dst, t, m, tid, 1, 2, k, j, solid, 1.0, 0.0, 0.0,
                                    om, wa, gx, gy, gz)
                _collide_pair_plain(f_dst, t, m, tid, 3, 4, k, j, solid, 0.0, 1.0, 0.0,
                                    om, wa, gx, gy, gz)
                _collide_pair_plain(f_dst, t, m, tid, 5, 6, k, j, solid, 0.0, 0.0, 1.0,
                                    om, wa, gx, gy, gz)
                _collide_pair_plain(f_dst, t, m, tid, 7, 8, k, j, solid, 1.0, 1.0, 1.0,
                                    om, wd, gx, gy, gz)
                _collide_pair_plain(f_dst, t, m, tid, 9, 10, k, j, solid, 1.0, 1.0, -1.0,
                                    om, wd, gx, gy, gz)
                _collide_pair_plain(f_dst, t, m, tid, 11, 12, k, j, solid, 1.0, -1.0, 1.0,
                                    om, wd, gx, gy, gz)
                _collide_pair_plain(f_dst, t, m, tid, 13, 14, k, j, solid, -1.0, 1.0, 1.0,
                                    om, wd, gx, gy, gz)
            else:
                _load_solid_row(m, tid, k, j, node_b, node_us)
                _collide_rest(f_dst, t, m, tid, k, j, solid, om, w0, a1, a2, a3, a4, a5,
                              True)
                _collide_pair_imb(f_dst, t, m, tid, 1, 2, k, j, solid, 1.0, 0.0, 0.0,
                                  om, wa, gx, gy, gz, a1, a2, a3, a4, a5)
                _collide_pair_imb(f_dst, t, m, tid, 3, 4, k, j, solid, 0.0, 1.0, 0.0,
                                  om, wa, gx, gy, gz, a1, a2, a3, a4, a5)
                _collide_pair_imb(f_dst, t, m, tid, 5, 6, k, j, solid, 0.0, 0.0, 1.0,
                                  om, wa, gx, gy, gz, a1, a2, a3, a4, a5)
                _collide_pair_imb(f_dst, t, m, tid, 7, 8, k, j, solid, 1.0, 1.0, 1.0,
                                  om, wd, gx, gy, gz, a1, a2, a3, a4, a5)
                _collide_pair_imb(f_dst, t, m, tid, 9, 10, k, j, solid, 1.0, 1.0, -1.0,
                                  om, wd, gx, gy, gz, a1, a2, a3, a4, a5)
                _collide_pair_imb(f_dst, t, m, tid, 11, 12, k, j, solid, 1.0, -1.0, 1.0,
                                  om, wd, gx, gy, gz, a1, a2, a3, a4, a5)
                _collide_pair_imb(f_dst, t, m, tid, 13, 14, k, j, solid, -1.0, 1.0, 1.0,
                                  om, wd, gx, gy, gz, a1, a2, a3, a4, a5)
                _zero_solid_mom(m, tid, k, j, solid)
                if record:
                    _store_mom_row(m, tid, k, j, node_b, node_mom)
                _row_segment_sums(m, tid, k, j, ny, row_seg_start, seg_i0, seg_len, seg_b0,
                                  seg_b, seg_slot, seg_sum)


def make_row_scratch(nx: int, dtype: np.dtype | type) -> tuple[np.ndarray, np.ndarray]:
    """Per-thread scratch of :func:`stream_collide_imb_rows`: ((n_threads, 15, nx) of
    ``dtype``, (n_threads, 11, nx) float64)."""
    n = numba.config.NUMBA_NUM_THREADS
    return np.zeros((n, 15, nx), dtype=dtype), np.zeros((n, _M_ROWS, nx))
