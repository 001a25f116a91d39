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

from lbm.kernels import (
    K_GX,
    K_GY,
    K_GZ,
    K_OMEGA,
    K_W0,
    K_WA,
    K_WD,
    _collide_row,
    _column,
    _density_velocity,
    _fused_row,
    _gather,
    _moments_row,
    _pull_rows,
    _row_neighbours,
    _unpack,
)
from lbm.lattice import CX, CY, CZ, OPPOSITE, W

#: Solid collision operators Omega^s: NBB (Eq. 17), SP (Eq. 18), HBB (Eq. 19).
OPERATORS: tuple[str, ...] = ("nbb", "sp", "hbb")

#: Strack & Cook coefficient for D3Q15, A = 1 / (10 c^2) (Eq. 9), multiplied by the local
#: density in the kernel (the convention of :mod:`lbm.forcing`).
STRACK_COOK_A: float = 0.1


@njit(cache=True, parallel=True)
def stream_collide_imb(f_src, f_dst, consts, operator, periodic, covered, cov_mom, scratch):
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
    consts : (N_CONSTS,) float64, :func:`lbm.kernels.kernel_constants` of tau and the
        body-force acceleration G (``"strack_cook"``, Eq. 9); this kernel reads ``1/tau``
        and G.  As in :mod:`lbm.forcing` the coefficient is ``A = rho / 10`` with the
        local density, so a node gains exactly ``rho G`` of momentum per step (the
        paper's ``A = 1/10`` at rho = 1).
    operator : int, index in :data:`OPERATORS`.
    periodic : (px, py, pz) bools, periodic axes.
    covered : ``(cov_index, cov_bsum, cov_us)``: (nz, ny, nx) int32, the covered index or
        -1; (n_cov,) float64, the sum of B_d per covered node (<= 1); (3, n_cov) float64,
        the solid velocity per covered node.
    cov_mom : (3, n_cov) float64, output ``sum_i Omega_i^s c_i`` per covered node.
    scratch : (nz, 3, 15) float64, work space (one row per z-plane; no allocation here).
    """
    nz = f_src.shape[1]
    ny = f_src.shape[2]
    nx = f_src.shape[3]
    om = consts[K_OMEGA]
    gx, gy, gz = consts[K_GX], consts[K_GY], consts[K_GZ]
    px, py, pz = periodic
    cov_index, cov_bsum, cov_us = covered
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
                    mx += v * CX[q]
                    my += v * CY[q]
                    mz += v * CZ[q]
                ux = mx / rho
                uy = my / rho
                uz = mz / rho
                usq = ux * ux + uy * uy + uz * uz
                arho = STRACK_COOK_A * rho
                c = cov_index[k, j, i]
                if c < 0:
                    for q in range(15):
                        cu = CX[q] * ux + CY[q] * uy + CZ[q] * uz
                        fe = W[q] * rho * (1.0 + 3.0 * cu + 4.5 * cu * cu - 1.5 * usq)
                        gc = CX[q] * gx + CY[q] * gy + CZ[q] * gz
                        f_dst[q, k, j, i] = fin[q] - om * (fin[q] - fe) + arho * gc
                else:
                    b = cov_bsum[c]
                    sx = cov_us[0, c]
                    sy = cov_us[1, c]
                    sz = cov_us[2, c]
                    ssq = sx * sx + sy * sy + sz * sz
                    for q in range(15):
                        cu = CX[q] * ux + CY[q] * uy + CZ[q] * uz
                        feq[q] = W[q] * rho * (1.0 + 3.0 * cu + 4.5 * cu * cu - 1.5 * usq)
                        cs = CX[q] * sx + CY[q] * sy + CZ[q] * sz
                        fes[q] = W[q] * rho * (1.0 + 3.0 * cs + 4.5 * cs * cs - 1.5 * ssq)
                    ox = 0.0
                    oy = 0.0
                    oz = 0.0
                    for q in range(15):
                        o = OPPOSITE[q]
                        if operator == 0:
                            omega_s = fin[o] - fin[q] + fes[q] - feq[o]
                        elif operator == 1:
                            omega_s = fes[q] - fin[q] + (1.0 - om) * (fin[q] - fes[q])
                        else:
                            omega_s = fin[o] - fin[q] + fes[q] - fes[o]
                        ox += omega_s * CX[q]
                        oy += omega_s * CY[q]
                        oz += omega_s * CZ[q]
                        gc = CX[q] * gx + CY[q] * gy + CZ[q] * gz
                        f_dst[q, k, j, i] = (fin[q] - om * (1.0 - b) * (fin[q] - feq[q])
                                             + b * omega_s + (1.0 - b) * arho * gc)
                    cov_mom[0, c] = ox
                    cov_mom[1, c] = oy
                    cov_mom[2, c] = oz


_ROPTS = {"cache": True, "fastmath": {"contract"}, "error_model": "numpy"}

#: Scratch rows of :func:`stream_collide_imb_rows` (float64 part): rho, u (3), B, u_s (3),
#: sum Omega c (3).
_M_ROWS = 11


def operator_coefficients(operator: str, tau: float) -> tuple[float, float, float, float,
                                                            float]:
    """The solid operator Omega^s of the ``rows`` kernel as five coefficients.

    ``Omega_p = a1 f_n + a2 f_p + a3 f^eq_p(u_s) + a4 f^eq_n(u_s) + a5 f^eq_n(u)``
    (``n = opp(p)``): NBB (Eq. 17) ``(1, -1, 1, 0, -1)``, SP (Eq. 18) ``(0, -1/tau,
    1/tau, 0, 0)``, HBB (Eq. 19) ``(1, -1, 1, -1, 0)``; one branch-free expression for all
    three, so that the kernel vectorises.

    Parameters
    ----------
    operator : one of :data:`OPERATORS`.
    tau : BGK relaxation time.
    """
    om = 1.0 / tau
    if operator == "nbb":
        return (1.0, -1.0, 1.0, 0.0, -1.0)
    elif operator == "sp":
        return (0.0, -om, om, 0.0, 0.0)
    elif operator == "hbb":
        return (1.0, -1.0, 1.0, -1.0, 0.0)
    else:
        raise ValueError(f"operator must be one of {list(OPERATORS)}, got {operator!r}")


@njit(inline="always", **_ROPTS)
def _float64(fs):
    """The 15 populations ``fs`` in float64 (exact): the Eq. 14 arithmetic is float64
    whatever the population dtype."""
    return (np.float64(fs[0]), np.float64(fs[1]), np.float64(fs[2]), np.float64(fs[3]),
            np.float64(fs[4]), np.float64(fs[5]), np.float64(fs[6]), np.float64(fs[7]),
            np.float64(fs[8]), np.float64(fs[9]), np.float64(fs[10]), np.float64(fs[11]),
            np.float64(fs[12]), np.float64(fs[13]), np.float64(fs[14]))


@njit(inline="always", **_ROPTS)
def _imb_state(rho, ux, uy, uz, b, vx, vy, vz, om):
    """``node = (rho, ux, uy, uz, base_u, vx, vy, vz, base_s, b, omb, fob)`` of a node of
    density ``rho``, velocity ``u``, weight ``B = b`` and solid velocity ``u_s = v``:
    ``base_u = 1 - 3/2 u.u``, ``base_s = 1 - 3/2 u_s.u_s``, ``omb = (1 - B) / tau`` (``om
    = 1/tau``) and ``fob = (1 - B) rho``."""
    base_u = 1.0 - 1.5 * (ux * ux + uy * uy + uz * uz)
    base_s = 1.0 - 1.5 * (vx * vx + vy * vy + vz * vz)
    ob = 1.0 - b
    return rho, ux, uy, uz, base_u, vx, vy, vz, base_s, b, om * ob, ob * rho


@njit(inline="always", **_ROPTS)
def _imb_rest(f0, node, w0, ops):
    """Rest population by Eq. 14 (``Omega_0`` of :func:`operator_coefficients` with
    ``p = n = 0``); ``node`` from :func:`_imb_state`, ``ops = (a1, ..., a5)``."""
    rho, base_u, base_s, b, omb = node[0], node[4], node[8], node[9], node[10]
    a1, a2, a3, a4, a5 = ops
    fe = w0 * rho * base_u
    fs = w0 * rho * base_s
    o0 = (a1 + a2) * f0 + (a3 + a4) * fs + a5 * fe
    return f0 - omb * (f0 - fe) + b * o0


@njit(inline="always", **_ROPTS)
def _imb_values(fp, fn, node, pair, ops):
    """``(f*_p, f*_n, Omega_p - Omega_n)`` by Eq. 14 for population ``p`` and ``n =
    opp(p)`` at one node.

    ``node`` from :func:`_imb_state`; ``pair = (sx, sy, sz, w, gc)``: c_p, w_p and ``gc =
    A' c_p . G`` with ``A' = 1/10`` (Eq. 9, times rho in ``fob``); ``ops = (a1, ...,
    a5)`` (:func:`operator_coefficients`).
    """
    rho, ux, uy, uz, base_u, vx, vy, vz, base_s, b, omb, fob = node
    sx, sy, sz, w, gc = pair
    a1, a2, a3, a4, a5 = ops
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
    return (fp - omb * (fp - fe_p) + b * o_p + force,
            fn - omb * (fn - fe_n) + b * o_n - force, o_p - o_n)


@njit(**_ROPTS)
def _moments_row_imb(t, m, tid):
    """``m[tid, 0:4, :] = rho, u`` (float64) of the pulled row (Eqs. 2-3)."""
    for i in range(t.shape[2]):
        rho, ux, uy, uz = _density_velocity(_float64(_column(t, tid, i)), 1.0)
        m[tid, 0, i] = rho
        m[tid, 1, i] = ux
        m[tid, 2, i] = uy
        m[tid, 3, i] = uz


@njit(**_ROPTS)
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
def _scratch_state(m, tid, i, om):
    """:func:`_imb_state` of node ``i`` of the scratch rows ``m[tid, 0:8]``."""
    return _imb_state(m[tid, 0, i], m[tid, 1, i], m[tid, 2, i], m[tid, 3, i], m[tid, 4, i],
                      m[tid, 5, i], m[tid, 6, i], m[tid, 7, i], om)


@njit(inline="always", **_ROPTS)
def _collide_pair_imb(f_dst, t, m, tid, row, solid, p, pair, cs, ops):
    """Populations ``p`` (odd) and ``p + 1`` of the scratch row by Eq. 14
    (:func:`_imb_values`, ``pair = (sx, sy, sz, w)``, G and 1/tau from ``cs``); adds
    ``(Omega_p - Omega_n) c_p`` to ``m[tid, 8:11]``; solid nodes get ``w``."""
    k, j = row
    sx, sy, sz, w = pair
    om = cs[K_OMEGA]
    gc = 0.1 * (sx * cs[K_GX] + sy * cs[K_GY] + sz * cs[K_GZ])
    for i in range(t.shape[2]):
        vp, vn, d = _imb_values(np.float64(t[tid, p, i]), np.float64(t[tid, p + 1, i]),
                                _scratch_state(m, tid, i, om), (sx, sy, sz, w, gc), ops)
        sol = solid[k, j, i] != 0
        f_dst[p, k, j, i] = w if sol else vp
        f_dst[p + 1, k, j, i] = w if sol else vn
        m[tid, 8, i] += d * sx
        m[tid, 9, i] += d * sy
        m[tid, 10, i] += d * sz


@njit(**_ROPTS)
def _collide_row_imb(f_dst, t, m, tid, row, solid, cs, ops):
    """Eq. 14 for the whole scratch row (rho, u, B, u_s in ``m[tid, 0:8]``); ``sum_i
    Omega_i^s c_i`` into ``m[tid, 8:11]``; solid nodes get ``w_q``."""
    k, j = row
    om, w0, wa, wd = cs[K_OMEGA], cs[K_W0], cs[K_WA], cs[K_WD]
    for i in range(t.shape[2]):
        val = _imb_rest(np.float64(t[tid, 0, i]), _scratch_state(m, tid, i, om), w0, ops)
        f_dst[0, k, j, i] = w0 if solid[k, j, i] != 0 else val
    _collide_pair_imb(f_dst, t, m, tid, row, solid, 1, (1.0, 0.0, 0.0, wa), cs, ops)
    _collide_pair_imb(f_dst, t, m, tid, row, solid, 3, (0.0, 1.0, 0.0, wa), cs, ops)
    _collide_pair_imb(f_dst, t, m, tid, row, solid, 5, (0.0, 0.0, 1.0, wa), cs, ops)
    _collide_pair_imb(f_dst, t, m, tid, row, solid, 7, (1.0, 1.0, 1.0, wd), cs, ops)
    _collide_pair_imb(f_dst, t, m, tid, row, solid, 9, (1.0, 1.0, -1.0, wd), cs, ops)
    _collide_pair_imb(f_dst, t, m, tid, row, solid, 11, (1.0, -1.0, 1.0, wd), cs, ops)
    _collide_pair_imb(f_dst, t, m, tid, row, solid, 13, (-1.0, 1.0, 1.0, wd), cs, ops)


@njit(**_ROPTS)
def _zero_solid_mom(m, tid, k, j, solid):
    """``m[tid, 8:11, i] = 0`` at the row's wall nodes (no momentum exchange there)."""
    nx = m.shape[2]
    for i in range(nx):
        sol = solid[k, j, i] != 0
        m[tid, 8, i] = 0.0 if sol else m[tid, 8, i]
        m[tid, 9, i] = 0.0 if sol else m[tid, 9, i]
        m[tid, 10, i] = 0.0 if sol else m[tid, 10, i]


@njit(**_ROPTS)
def _store_mom_row(m, tid, k, j, node_b, node_mom):
    """``node_mom[:, k, j, i] = m[tid, 8:11, i]`` at the row's covered nodes (B > 0)."""
    nx = m.shape[2]
    for i in range(nx):
        if node_b[k, j, i] > 0.0:
            node_mom[0, k, j, i] = m[tid, 8, i]
            node_mom[1, k, j, i] = m[tid, 9, i]
            node_mom[2, k, j, i] = m[tid, 10, i]


@njit(**_ROPTS)
def _row_segment_sums(m, tid, row, ny, segments, seg_sum):
    """The five sums of each segment of row ``row = (k, j)``
    (:func:`lbm.imb.force.segment_force_torque`) from the row's momentum exchange
    ``m[tid, 8:11]``, written to ``seg_sum`` at the segment's place in particle order;
    ``segments`` as in :func:`stream_collide_imb_rows` (its ``seg_sum`` is not read)."""
    k, j = row
    row_seg_start, seg_i0, seg_len = segments[0], segments[1], segments[2]
    seg_b0, seg_b, seg_slot = segments[3], segments[4], segments[5]
    r = k * ny + j
    for s in range(row_seg_start[r], row_seg_start[r + 1]):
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
def _imb_pair(f_dst, fp, fn, p, at, node, pair, ops):
    """:func:`_imb_values` of ``p`` (odd) and ``p + 1`` written to ``f_dst[:, k, j, i]``
    (``at``); returns ``Omega_p - Omega_n``."""
    k, j, i = at
    vp, vn, d = _imb_values(fp, fn, node, pair, ops)
    f_dst[p, k, j, i] = vp
    f_dst[p + 1, k, j, i] = vn
    return d


@njit(**_ROPTS)
def _imb_row(f_src, f_dst, row, nb, covered, m, tid, cs, ops):
    """Stream + Eq. 14 along a whole x row whose 3 x 3 source rows hold no wall node
    (x periodic).

    One loop: 15 population loads, B and u_s, 15 population stores per node, and
    ``sum_i Omega_i^s c_i`` into the thread's scratch rows ``m[tid, 8:11]`` (read back by
    :func:`_row_segment_sums` and, when recorded, :func:`_store_mom_row`).  As in
    :func:`lbm.kernels._fused_row` the periodic x neighbour is chosen by a conditional
    (:func:`lbm.kernels._gather`, gathers once vectorised): cutting the row into its two
    end nodes and an interior with loop-invariant offsets (contiguous loads shifted by
    one node) measured 25-35 % slower with 512-bit vectors, where every such load splits
    a cache line (64^3 / 128^3 with every row covered, 41.2 / 35.2 against 62.4 / 45.6
    MLUPS, results bit-identical).  Every node takes Eq. 14; ``B = 0`` at the row's
    uncovered nodes reduces it to Eq. 9.  Arithmetic is float64 whatever the population
    dtype.
    """
    k, j = row
    node_b, node_us = covered[0], covered[1]
    om, w0, wa, wd = cs[K_OMEGA], cs[K_W0], cs[K_WA], cs[K_WD]
    gx, gy, gz = cs[K_GX], cs[K_GY], cs[K_GZ]
    ga = 0.1 * gx
    gb = 0.1 * gy
    gcz = 0.1 * gz
    g7 = 0.1 * (gx + gy + gz)
    g9 = 0.1 * (gx + gy - gz)
    g11 = 0.1 * (gx - gy + gz)
    g13 = 0.1 * (-gx + gy + gz)
    for i in range(f_src.shape[3]):
        fs = _float64(_gather(f_src, k, j, i, nb, 0))
        rho, ux, uy, uz = _density_velocity(fs, 1.0)
        node = _imb_state(rho, ux, uy, uz, node_b[k, j, i], node_us[0, k, j, i],
                          node_us[1, k, j, i], node_us[2, k, j, i], om)
        at = (k, j, i)
        f_dst[0, k, j, i] = _imb_rest(fs[0], node, w0, ops)
        d1 = _imb_pair(f_dst, fs[1], fs[2], 1, at, node, (1.0, 0.0, 0.0, wa, ga), ops)
        d3 = _imb_pair(f_dst, fs[3], fs[4], 3, at, node, (0.0, 1.0, 0.0, wa, gb), ops)
        d5 = _imb_pair(f_dst, fs[5], fs[6], 5, at, node, (0.0, 0.0, 1.0, wa, gcz), ops)
        d7 = _imb_pair(f_dst, fs[7], fs[8], 7, at, node, (1.0, 1.0, 1.0, wd, g7), ops)
        d9 = _imb_pair(f_dst, fs[9], fs[10], 9, at, node, (1.0, 1.0, -1.0, wd, g9), ops)
        d11 = _imb_pair(f_dst, fs[11], fs[12], 11, at, node, (1.0, -1.0, 1.0, wd, g11), ops)
        d13 = _imb_pair(f_dst, fs[13], fs[14], 13, at, node, (-1.0, 1.0, 1.0, wd, g13), ops)
        m[tid, 8, i] = d1 + d7 + d9 + d11 - d13
        m[tid, 9, i] = d3 + d7 + d9 - d11 + d13
        m[tid, 10, i] = d5 + d7 - d9 + d11 + d13


@njit(**_ROPTS)
def _imb_plane(k, tid, arrays, cs, ops, periodic, covered, segments, node_mom, record,
               scratch):
    """The rows of plane ``k`` of :func:`stream_collide_imb_rows` on thread ``tid``
    (``arrays = (f_src, f_dst, solid)``, the rest as there).

    An ordinary compiled function that the kernel's prange calls once per plane, and the
    row functions it calls are ordinary compiled calls too (their node functions are
    ``inline="always"`` into them): numba then builds each row function's IR once,
    instead of deep-copying every row and node function into the parfor body, which is
    where the compile time of a fully inlined kernel goes.  LLVM still inlines the calls,
    and the warm step time is the same (docs/performance.md, compile and A/B).
    """
    f_src, f_dst, solid = arrays
    ny = solid.shape[1]
    px = periodic[0]
    node_b, node_us, row_cov = covered
    seg_sum = segments[6]
    t, m = scratch
    for j in range(ny):
        row = (k, j)
        nb = _row_neighbours(solid, k, j, periodic)
        if nb[0]:
            if row_cov[k, j] == 0:
                _fused_row(f_src, f_dst, k, j, nb, cs)
            else:
                _imb_row(f_src, f_dst, row, nb, covered, m, tid, cs, ops)
                if record:
                    _store_mom_row(m, tid, k, j, node_b, node_mom)
                _row_segment_sums(m, tid, row, ny, segments, seg_sum)
            continue
        _pull_rows(t, tid, f_src, solid, row, nb, px)
        if row_cov[k, j] == 0:
            _moments_row(t, m, tid, 0, cs)
            _collide_row(f_dst, t, m, tid, 0, row, solid, cs)
        else:
            _moments_row_imb(t, m, tid)
            _load_solid_row(m, tid, k, j, node_b, node_us)
            _collide_row_imb(f_dst, t, m, tid, row, solid, cs, ops)
            _zero_solid_mom(m, tid, k, j, solid)
            if record:
                _store_mom_row(m, tid, k, j, node_b, node_mom)
            _row_segment_sums(m, tid, row, ny, segments, seg_sum)


@njit(parallel=True, **_ROPTS)
def stream_collide_imb_rows(f_src, f_dst, solid, consts, ops, periodic, covered, segments,
                            node_mom, record, scratch):
    """One pull-stream + collide step, Eq. 14 at covered nodes, Eq. 9 elsewhere, by rows.

    The same step as :func:`stream_collide_imb` with the voxel wall mask of
    :class:`lbm.solver.LBMSolver` and float32 or float64 populations.  Row by row
    (prange over z, the rows' paths decided by :func:`lbm.kernels._row_neighbours`):

    * a row without covered node (``row_cov == 0``) is the plain step of
      :func:`lbm.kernels.stream_collide_pull` (its functions, with the float64 ``consts``);
    * a covered row far from walls takes Eq. 14 at every node in one loop
      (:func:`_imb_row`; ``B = 0`` at its uncovered nodes reduces it to Eq. 9 exactly);
    * a covered row near a wall or a non-periodic face is pulled into a per-thread scratch
      row (bounce-back from ``solid`` nodes and the faces, as in the plain kernel) and
      collided by x loops that each touch few arrays, so that they vectorise.

    Solid nodes get the rest state ``w_q`` (and no momentum exchange).  Right after each
    covered row, while it is in cache, the sums of the footprint segments on it are
    written (:func:`_row_segment_sums`), from which
    :func:`lbm.imb.force.segment_force_torque` gives the forces and torques.  The
    segments' B_d are read in row order (:func:`lbm.imb.tables.segment_weights`: read
    from the particles' slots they cost a cache miss per segment) and the sums written in
    particle order (read back through an index, the force pass took 4.8 instead of 1.4 ms
    at 128^3 with 35 % coverage).  Measured there (6490 spheres of a/dx = 3, 257 k
    segments): the IMB step costs 1.51-1.56 times the plain step (same-process A/B,
    medians of 21 alternating repeats), 1.30-1.35 without the force part.  Inlining the
    fast row once per operator, with its coefficients as constants, measured no faster
    (1.30 / 1.36 against 1.32 / 1.36).  Arithmetic is float64 whatever the population
    dtype.

    Parameters
    ----------
    f_src : (15, nz, ny, nx) float32/float64, post-collision populations of time t.
    f_dst : like ``f_src``, output, must not alias it.
    solid : (nz, ny, nx) uint8, nonzero at solid (bounce-back) nodes.
    consts : (N_CONSTS,) float64, :func:`lbm.kernels.kernel_constants` of tau and the
        body-force acceleration G with the ``"strack_cook"`` forcing (Eq. 9, ``A = rho /
        10``).
    ops : the solid operator's coefficients (:func:`operator_coefficients`).
    periodic : (px, py, pz) bools, periodic axes.
    covered : ``(node_b, node_us, row_cov)``: (nz, ny, nx) float64, the sum of B_d (<= 1),
        0 at uncovered nodes; (3, nz, ny, nx) float64, the solid velocity; (nz, ny) uint8,
        1 where the row holds a covered node (:mod:`lbm.imb.tables`).
    segments : the footprints' row segments ``(row_seg_start, seg_i0, seg_len, seg_b0,
        seg_b, seg_slot, seg_sum)`` (:func:`lbm.imb.tables.build_row_segments`; ``seg_b``
        their B_d in row order, :func:`lbm.imb.tables.segment_weights`); ``seg_sum``
        (>= n_seg, 5) float64 is the output: the sums of each segment, at ``seg_slot``.
    node_mom : (3, nz, ny, nx) float64, output at the covered nodes (B > 0) when
        ``record``; other nodes are left untouched.
    record : bool, store ``sum_i Omega_i^s c_i`` in ``node_mom`` (it is needed only to
        inspect the momentum exchange: the forces come from the segment sums).
    scratch : ``(scratch_f, scratch_m)`` of :func:`make_row_scratch`: (n_threads, 15, nx)
        of the population dtype and (n_threads, 11, nx) float64, ``n_threads >=
        numba.config.NUMBA_NUM_THREADS``.
    """
    nz = solid.shape[0]
    cs = _unpack(consts)
    for k in prange(nz):
        _imb_plane(k, numba.get_thread_id(), (f_src, f_dst, solid), cs, ops, periodic,
                   covered, segments, node_mom, record, scratch)


def make_row_scratch(nx: int, dtype: np.dtype | type) -> tuple[np.ndarray, np.ndarray]:
    """Per-thread scratch of :func:`stream_collide_imb_rows`: ((n_threads, 15, nx) of
    ``dtype``, (n_threads, 11, nx) float64)."""
    n = numba.config.NUMBA_NUM_THREADS
    return np.zeros((n, 15, nx), dtype=dtype), np.zeros((n, _M_ROWS, nx))
