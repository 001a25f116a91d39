"""Electromagnetic forces on charged spheres (Leonardi et al. 2016, Sec. 2.4, Eqs. 22-24).

Three effects act on particle ``i`` with charge ``q_i`` [C], velocity ``u_i`` [m/s]:

* the Lorentz force of applied uniform fields, ``F = q (E + u x B)`` (Eq. 22);
* the Coulomb field of every other charged particle ``j`` (Eq. 23),
  ``E_j(r) = k q_j r_vec / max(r, a_j)^3`` with ``r_vec`` pointing from ``j`` to ``i`` and
  ``a_j`` the radius of ``j``: outside ``j`` this is ``k q_j r_hat / r^2``; inside, Gauss' law
  for a uniformly charged sphere gives a field linear in ``r``, so overlapping spheres feel
  a finite force and coincident centres feel none;
* the Biot-Savart field of every other moving charge (Eq. 24),
  ``B_j(r) = mu0/(4 pi) q_j (u_j - u_i) x r_vec / max(r, a_j)^3`` with the same interior
  (the paper: "the same behaviour will be assumed for magnetic interaction"), ``u_j - u_i``
  being the paper's relative velocity of the source with respect to the particle acted on;
  its force is ``q_i u_i x B`` (off unless asked: the paper found it negligible).

The induced fields add to the applied ones, so the total is ``q_i (E + u_i x B)`` with
per-particle ``E`` and ``B``.  With periodic axes the pair sums use the minimum image
within a cutoff (at most half the shortest periodic length).  Two pair kernels compute the
same sums: an O(N^2) loop and a cell list (used from :data:`CELL_LIST_THRESHOLD` particles
on, where it was measured to pay; see :func:`coupling.checks.em.measure_crossover`).
The force of ``j`` on ``i`` uses ``j``'s radius, so Newton's third law holds exactly for
non-overlapping pairs and for overlapping pairs of equal radii.

Kernels are module-level numba functions over arrays and scalars; each has a NumPy
reference (``*_reference``) used by the tests.  The pair kernels take their inputs in
bundles (:func:`pair_fields_direct` lists them): ``particles = (positions, velocities,
charges, radii)``, ``domain = (periodic, box_m)``, ``constants = (cutoff_m, coulomb_k,
mu0_over_4pi)`` and, for the cell list, ``cells = (ncell, cell_head, cell_next,
cell_ijk)``.  :class:`ElectromagneticForces` owns the
configuration, the buffers and the input checks.  SI units throughout; particle vectors
are ``(x, y, z)`` ordered, shape ``(n, 3)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np

from lbm.arguments import boolean, choice, integer, real

#: Coulomb constant 1/(4 pi eps0) [N m^2 / C^2], CODATA 2018 (the paper rounds to 9.0e9).
COULOMB_CONSTANT_N_M2_C2 = 8.9875517923e9
#: Vacuum permeability [T m / A] as quoted by the paper (4 pi 1e-7; CODATA 2018 differs
#: by 5.5e-10 relative).
MU0_T_M_A = 4.0e-7 * math.pi
#: Particle count from which the cell-list pair kernel is used when a finite cutoff is set.
#: Measured (``emlbdem validate em --crossover``: triply periodic, solid fraction 0.1,
#: cutoff 10 radii, 2 cores, medians) with the vectorised direct kernel: direct / cells =
#: 0.20 at 250, 0.13 at 1000, 0.34 at 2000, 0.61-0.69 at 4000, 0.95-1.04 at 8000, 1.56 at
#: 12000, 2.3 at 16000.
CELL_LIST_THRESHOLD = 8000
#: Below this particle count the O(N^2) pair sum runs on one thread (thread start-up,
#: ~10-1000 us on a loaded 2-core machine, exceeds the whole sum).
SERIAL_BELOW = 64

TERM_NAMES = ("lorentz_e", "lorentz_b", "coulomb", "biot_savart")
PAIR_METHODS = ("auto", "direct", "cells")


# --------------------------------------------------------------------------------------
# Uniform applied fields
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class UniformField:
    """A spatially uniform field ``amplitude * sin(2 pi frequency_hz t + phase_rad)``, or
    the constant ``amplitude`` when ``frequency_hz = 0``.

    Used for both the electric field E [N/C = V/m] and the magnetic field B [T] of Eq. 22,
    with the defaults of the scene's ``[fields.*]`` sections: ``frequency_hz = 0`` (a
    static field, :meth:`static`) and ``phase_rad = 0``.

    Parameters
    ----------
    amplitude : three finite floats, the (x, y, z) amplitude [V/m or T].
    frequency_hz : oscillation frequency [Hz], finite and >= 0; 0: the constant field
        ``amplitude`` (the phase then plays no part).
    phase_rad : phase [rad] at t = 0, finite.
    """

    amplitude: tuple[float, float, float]
    frequency_hz: float = 0.0
    phase_rad: float = 0.0

    def __post_init__(self) -> None:
        amp = self.amplitude
        if isinstance(amp, (str, bytes)) or not hasattr(amp, "__len__"):
            raise TypeError(f"UniformField.amplitude must be a sequence of 3 floats, "
                            f"got {type(amp).__name__}")
        if len(amp) != 3:
            raise ValueError(f"UniformField.amplitude must have 3 components (x, y, z), "
                             f"got {len(amp)}")
        values = []
        for c in amp:
            if isinstance(c, bool) or not isinstance(c, (int, float, np.integer, np.floating)):
                raise TypeError(f"UniformField.amplitude components must be real numbers, "
                                f"got {amp!r}")
            values.append(float(c))
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"UniformField.amplitude must be finite, got {amp!r}")
        object.__setattr__(self, "amplitude", tuple(values))
        object.__setattr__(self, "frequency_hz",
                           real("UniformField.frequency_hz", self.frequency_hz, ge=0))
        object.__setattr__(self, "phase_rad", real("UniformField.phase_rad", self.phase_rad))

    @classmethod
    def static(cls, amplitude: Sequence[float]) -> UniformField:
        """A constant field equal to ``amplitude`` at all times."""
        return cls(tuple(amplitude), 0.0, 0.0)  # type: ignore[arg-type]

    @property
    def is_zero(self) -> bool:
        """True when the field vanishes at all times (zero amplitude)."""
        return all(c == 0.0 for c in self.amplitude)

    def value(self, t_s: float) -> np.ndarray:
        """Field vector at time ``t_s`` [s], shape (3,)."""
        if self.frequency_hz == 0.0:
            return np.asarray(self.amplitude)
        return np.asarray(self.amplitude) * math.sin(
            2.0 * math.pi * self.frequency_hz * float(t_s) + self.phase_rad)


# --------------------------------------------------------------------------------------
# Kernels
# --------------------------------------------------------------------------------------
@numba.njit(cache=True)
def lorentz_force(charges, velocities, e_field, b_field, use_e, use_b, out):  # pragma: no cover
    """Lorentz force ``out[i] = q_i (E_i + u_i x B_i)`` (Eq. 22), overwriting ``out``.

    Parameters
    ----------
    charges : (n,) [C].
    velocities : (n, 3) [m/s].
    e_field : (n, 3) electric field at each particle [V/m]; ignored unless ``use_e``.
    b_field : (n, 3) magnetic field at each particle [T]; ignored unless ``use_b``.
    use_e, use_b : bool, which part to include.
    out : (n, 3) force [N], written.

    One thread: a few flops per particle, memory-bound; starting threads costs more.
    """
    n = charges.shape[0]
    for i in range(n):
        q = charges[i]
        fx = 0.0
        fy = 0.0
        fz = 0.0
        if use_e:
            fx += q * e_field[i, 0]
            fy += q * e_field[i, 1]
            fz += q * e_field[i, 2]
        if use_b:
            ux = velocities[i, 0]
            uy = velocities[i, 1]
            uz = velocities[i, 2]
            bx = b_field[i, 0]
            by = b_field[i, 1]
            bz = b_field[i, 2]
            fx += q * (uy * bz - uz * by)
            fy += q * (uz * bx - ux * bz)
            fz += q * (ux * by - uy * bx)
        out[i, 0] = fx
        out[i, 1] = fy
        out[i, 2] = fz


@numba.njit(cache=True, inline="always")
def _minimum_image(d, length, periodic):  # pragma: no cover
    if periodic:
        return d - length * math.floor(d / length + 0.5)
    return d


@numba.njit(cache=True, inline="always")
def _pair_fields(i, j, positions, velocities, charges, radii, periodic, box_m, scales,
                 do_coulomb, do_biot):  # pragma: no cover
    """Fields (Ex, Ey, Ez, Bx, By, Bz) of source j at target i (zeros when not counted).

    ``scales = (cutoff2, coulomb_k, mu0_over_4pi)``: the squared cutoff [m^2] and the
    constants of :func:`pair_fields_direct`.  The arrays come one by one:
    :func:`pair_fields_cells` unpacks its bundles once, as unpacking one per pair (or per
    row) costs reference counting (measured 1.5-1.7x, and 1.02-1.03x, the cell-list sum).
    """
    cutoff2, coulomb_k, mu0_over_4pi = scales
    dx = _minimum_image(positions[i, 0] - positions[j, 0], box_m[0], periodic[0])
    dy = _minimum_image(positions[i, 1] - positions[j, 1], box_m[1], periodic[1])
    dz = _minimum_image(positions[i, 2] - positions[j, 2], box_m[2], periodic[2])
    r2 = dx * dx + dy * dy + dz * dz
    if r2 == 0.0 or r2 > cutoff2:
        # coincident centres: the Gauss interior field vanishes at r = 0
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    r = math.sqrt(r2)
    s = max(r, radii[j])
    inv = charges[j] / (s * s * s)
    ex = 0.0
    ey = 0.0
    ez = 0.0
    bx = 0.0
    by = 0.0
    bz = 0.0
    if do_coulomb:
        c = coulomb_k * inv
        ex = c * dx
        ey = c * dy
        ez = c * dz
    if do_biot:
        c = mu0_over_4pi * inv
        wx = velocities[j, 0] - velocities[i, 0]
        wy = velocities[j, 1] - velocities[i, 1]
        wz = velocities[j, 2] - velocities[i, 2]
        bx = c * (wy * dz - wz * dy)
        by = c * (wz * dx - wx * dz)
        bz = c * (wx * dy - wy * dx)
    return ex, ey, ez, bx, by, bz


#: Options of the O(N^2) kernels: ``reassoc`` lets LLVM vectorise the six field sums over
#: the sources (4 pairs per instruction on ymm); the sums then differ from the serial order
#: by round-off only (the tests compare at 1e-12 of the largest component).
_DIRECT_OPTS = {"cache": True, "fastmath": {"reassoc", "contract"}, "error_model": "numpy"}


@numba.njit(inline="always", **_DIRECT_OPTS)
def _wrap_image(d, length, inv_length, periodic):  # pragma: no cover
    """Minimum image ``d - L floor(d / L + 1/2)`` with ``1 / L`` precomputed."""
    if periodic:
        return d - length * math.floor(d * inv_length + 0.5)
    return d


@numba.njit(inline="always", **_DIRECT_OPTS)
def _direct_row(i, src, domain, inv_box, cutoff2, coulomb_k, mu0_over_4pi, do_coulomb,
                do_biot):  # pragma: no cover
    """Fields (Ex, Ey, Ez, Bx, By, Bz) at particle i summed over all particles.

    ``src`` is the (8, n) structure-of-arrays copy of the sources (x, y, z, ux, uy, uz, q,
    a) from :func:`_sources`.  The body has no branch: ``j = i`` (and any coincident
    centre) has ``d = 0`` and adds nothing, an uncharged source has ``q = 0``, and a source
    beyond the cutoff gets weight 0, so the loop vectorises.
    """
    periodic, box_m = domain
    n = src.shape[1]
    xi = src[0, i]
    yi = src[1, i]
    zi = src[2, i]
    uxi = src[3, i]
    uyi = src[4, i]
    uzi = src[5, i]
    lx, ly, lz = box_m[0], box_m[1], box_m[2]
    ix, iy, iz = inv_box[0], inv_box[1], inv_box[2]
    perx, pery, perz = periodic[0], periodic[1], periodic[2]
    ax = 0.0
    ay = 0.0
    az = 0.0
    bx = 0.0
    by = 0.0
    bz = 0.0
    for j in range(n):
        dx = _wrap_image(xi - src[0, j], lx, ix, perx)
        dy = _wrap_image(yi - src[1, j], ly, iy, pery)
        dz = _wrap_image(zi - src[2, j], lz, iz, perz)
        r2 = dx * dx + dy * dy + dz * dz
        s = max(math.sqrt(r2), src[7, j])
        w = src[6, j] / (s * s * s)
        w = w if r2 <= cutoff2 else 0.0
        if do_coulomb:
            ax += w * dx
            ay += w * dy
            az += w * dz
        if do_biot:
            wx = src[3, j] - uxi
            wy = src[4, j] - uyi
            wz = src[5, j] - uzi
            bx += w * (wy * dz - wz * dy)
            by += w * (wz * dx - wx * dz)
            bz += w * (wx * dy - wy * dx)
    return (coulomb_k * ax, coulomb_k * ay, coulomb_k * az, mu0_over_4pi * bx,
            mu0_over_4pi * by, mu0_over_4pi * bz)


@numba.njit(**_DIRECT_OPTS)
def _sources(positions, velocities, charges, radii):  # pragma: no cover
    """(8, n) structure-of-arrays copy (x, y, z, ux, uy, uz, q, a): contiguous source loads."""
    n = positions.shape[0]
    src = np.empty((8, n))
    for j in range(n):
        for a in range(3):
            src[a, j] = positions[j, a]
            src[3 + a, j] = velocities[j, a]
        src[6, j] = charges[j]
        src[7, j] = radii[j]
    return src


@numba.njit(cache=True, inline="always")
def _store_row(i, f, do_coulomb, do_biot, e_out, b_out):  # pragma: no cover
    if do_coulomb:
        e_out[i, 0] += f[0]
        e_out[i, 1] += f[1]
        e_out[i, 2] += f[2]
    if do_biot:
        b_out[i, 0] += f[3]
        b_out[i, 1] += f[4]
        b_out[i, 2] += f[5]


@numba.njit(parallel=True, **_DIRECT_OPTS)
def pair_fields_direct(particles, domain, constants, do_coulomb, do_biot, e_out,
                       b_out):  # pragma: no cover
    """Induced Coulomb (Eq. 23) and Biot-Savart (Eq. 24) fields, O(N^2) pair loop.

    Adds to ``e_out``/``b_out`` the field at each particle from every other particle within
    ``cutoff_m`` (minimum image along periodic axes), with the Gauss interior of the source.
    Threads over the target particles; :func:`pair_fields_direct_serial` is the same sum
    without threads (used for few particles, where starting threads costs more).  The
    inner loop over the sources is branch-free and vectorised (measured with 301 spheres:
    5x faster than a branching scalar loop).

    Parameters
    ----------
    particles : tuple ``(positions, velocities, charges, radii)``
        ``positions`` (n, 3) [m], ``velocities`` (n, 3) [m/s], ``charges`` (n,) [C],
        ``radii`` (n,) [m] (> 0).
    domain : tuple ``(periodic, box_m)``
        ``periodic`` (3,) bool, the periodic axes; ``box_m`` (3,) box lengths [m] (used on
        periodic axes only).
    constants : tuple ``(cutoff_m, coulomb_k, mu0_over_4pi)``
        Pair cutoff [m] (``inf`` for none; <= half the periodic lengths), k [N m^2/C^2]
        and mu0/(4 pi) [T m/A].
    do_coulomb, do_biot : bool
        Which field to compute.
    e_out, b_out : (n, 3) [V/m], [T]
        Accumulated into (untouched when not computed).
    """
    positions, velocities, charges, radii = particles
    cutoff_m, coulomb_k, mu0_over_4pi = constants
    cutoff2 = cutoff_m * cutoff_m
    inv_box = 1.0 / domain[1]
    src = _sources(positions, velocities, charges, radii)
    for i in numba.prange(positions.shape[0]):
        f = _direct_row(i, src, domain, inv_box, cutoff2, coulomb_k, mu0_over_4pi,
                        do_coulomb, do_biot)
        _store_row(i, f, do_coulomb, do_biot, e_out, b_out)


@numba.njit(**_DIRECT_OPTS)
def pair_fields_direct_serial(particles, domain, constants, do_coulomb, do_biot, e_out,
                              b_out):  # pragma: no cover
    """:func:`pair_fields_direct` on one thread (same arguments)."""
    positions, velocities, charges, radii = particles
    cutoff_m, coulomb_k, mu0_over_4pi = constants
    cutoff2 = cutoff_m * cutoff_m
    inv_box = 1.0 / domain[1]
    src = _sources(positions, velocities, charges, radii)
    for i in range(positions.shape[0]):
        f = _direct_row(i, src, domain, inv_box, cutoff2, coulomb_k, mu0_over_4pi,
                        do_coulomb, do_biot)
        _store_row(i, f, do_coulomb, do_biot, e_out, b_out)


@numba.njit(cache=True)
def build_cell_list(positions, lo_m, width_m, ncell, periodic, cell_head, cell_next,
                    cell_ijk):  # pragma: no cover
    """Bin particles into cells (linked lists), for :func:`pair_fields_cells`.

    Parameters
    ----------
    positions : (n, 3) [m].
    lo_m, width_m : (3,) lower corner and cell width per axis [m].
    ncell : (3,) int64, cells per axis.
    periodic : (3,) bool; periodic axes wrap the cell index, others clamp it.
    cell_head : (>= prod(ncell),) int64, written: first particle of each cell or -1.
    cell_next : (n,) int64, written: next particle in the same cell or -1.
    cell_ijk : (n, 3) int64, written: cell index of each particle.
    """
    ntot = ncell[0] * ncell[1] * ncell[2]
    for c in range(ntot):
        cell_head[c] = -1
    for i in range(positions.shape[0]):
        for d in range(3):
            c = math.floor((positions[i, d] - lo_m[d]) / width_m[d])
            if periodic[d]:
                c = c % ncell[d]
            elif c < 0:
                c = 0
            elif c >= ncell[d]:
                c = ncell[d] - 1
            cell_ijk[i, d] = c
        flat = (cell_ijk[i, 2] * ncell[1] + cell_ijk[i, 1]) * ncell[0] + cell_ijk[i, 0]
        cell_next[i] = cell_head[flat]
        cell_head[flat] = i


@numba.njit(cache=True, inline="always")
def _neighbour_range(c, n, periodic):  # pragma: no cover
    if n < 3:
        return 0, n - 1
    if periodic:
        return c - 1, c + 1
    return max(c - 1, 0), min(c + 1, n - 1)


@numba.njit(cache=True, inline="always")
def _cells_row(i, positions, velocities, charges, radii, periodic, box_m, scales, do_coulomb,
               do_biot, cells):  # pragma: no cover
    """Fields at particle i summed over the particles of the neighbouring cells.

    Arguments as in :func:`_pair_fields`; ``cells`` as in :func:`pair_fields_cells`.
    """
    ncell, cell_head, cell_next, cell_ijk = cells
    nx = ncell[0]
    ny = ncell[1]
    nz = ncell[2]
    ax = ay = az = 0.0
    bx = by = bz = 0.0
    xlo, xhi = _neighbour_range(cell_ijk[i, 0], nx, periodic[0])
    ylo, yhi = _neighbour_range(cell_ijk[i, 1], ny, periodic[1])
    zlo, zhi = _neighbour_range(cell_ijk[i, 2], nz, periodic[2])
    for cz in range(zlo, zhi + 1):
        kz = cz % nz
        for cy in range(ylo, yhi + 1):
            ky = cy % ny
            for cx in range(xlo, xhi + 1):
                kx = cx % nx
                j = cell_head[(kz * ny + ky) * nx + kx]
                while j >= 0:
                    if j != i and charges[j] != 0.0:
                        f = _pair_fields(i, j, positions, velocities, charges, radii,
                                         periodic, box_m, scales, do_coulomb, do_biot)
                        ax += f[0]
                        ay += f[1]
                        az += f[2]
                        bx += f[3]
                        by += f[4]
                        bz += f[5]
                    j = cell_next[j]
    return ax, ay, az, bx, by, bz


@numba.njit(cache=True, parallel=True)
def pair_fields_cells(particles, domain, constants, do_coulomb, do_biot, cells, e_out,
                      b_out):  # pragma: no cover
    """Same sums as :func:`pair_fields_direct` over a cell list (cells >= cutoff wide).

    ``cells = (ncell, cell_head, cell_next, cell_ijk)`` comes from :func:`build_cell_list`
    with cell widths >= the cutoff (finite); the 27 (or fewer, deduplicated) neighbouring
    cells of each particle's cell are searched.  Other parameters as in
    :func:`pair_fields_direct`.
    """
    positions, velocities, charges, radii = particles
    periodic, box_m = domain
    cutoff_m, coulomb_k, mu0_over_4pi = constants
    scales = (cutoff_m * cutoff_m, coulomb_k, mu0_over_4pi)
    for i in numba.prange(positions.shape[0]):
        f = _cells_row(i, positions, velocities, charges, radii, periodic, box_m, scales,
                       do_coulomb, do_biot, cells)
        _store_row(i, f, do_coulomb, do_biot, e_out, b_out)


# --------------------------------------------------------------------------------------
# NumPy references (plain, vectorised; used by the tests)
# --------------------------------------------------------------------------------------
def lorentz_force_reference(charges: np.ndarray, velocities: np.ndarray, e_field: np.ndarray,
                            b_field: np.ndarray) -> np.ndarray:
    """NumPy Eq. 22: ``q (E + u x B)``, shapes as :func:`lorentz_force`; returns (n, 3)."""
    return charges[:, None] * (e_field + np.cross(velocities, b_field))


def pair_fields_reference(positions: np.ndarray, velocities: np.ndarray, charges: np.ndarray,
                          radii: np.ndarray, periodic: Sequence[bool], box_m: Sequence[float],
                          cutoff_m: float, coulomb_k: float = COULOMB_CONSTANT_N_M2_C2,
                          mu0_over_4pi: float = MU0_T_M_A / (4 * math.pi),
                          ) -> tuple[np.ndarray, np.ndarray]:
    """NumPy Eqs. 23-24 with Gauss interior and minimum image: returns (E, B), each (n, 3).

    ``d[i, j] = x_i - x_j`` (minimum image), pairs with ``0 < |d| <= cutoff_m`` counted,
    ``E_i = sum_j k q_j d / max(|d|, a_j)^3``,
    ``B_i = sum_j mu0/(4 pi) q_j (u_j - u_i) x d / max(|d|, a_j)^3``.
    """
    d = positions[:, None, :] - positions[None, :, :]
    for ax in range(3):
        if periodic[ax]:
            d[..., ax] -= box_m[ax] * np.floor(d[..., ax] / box_m[ax] + 0.5)
    r = np.sqrt(np.sum(d * d, axis=-1))
    keep = (r > 0.0) & (r <= cutoff_m)
    s = np.maximum(r, radii[None, :])
    w = np.where(keep, charges[None, :] / np.where(keep, s, 1.0) ** 3, 0.0)
    e = coulomb_k * np.einsum("ij,ijk->ik", w, d)
    rel = velocities[None, :, :] - velocities[:, None, :]
    b = mu0_over_4pi * np.einsum("ij,ijk->ik", w, np.cross(rel, d))
    return e, b


# --------------------------------------------------------------------------------------
# Orchestration
# --------------------------------------------------------------------------------------
class ElectromagneticForces:
    """Electromagnetic forces on charged spheres: applied fields, Coulomb, Biot-Savart.

    Holds the configuration and work buffers; :meth:`compute` returns the total force
    ``q_i (E_i + u_i x B_i)`` (Eqs. 22-24), :meth:`compute_terms` the same split by term.
    Terms whose inputs vanish (no field, no charges, switched off) are not computed.

    Parameters
    ----------
    electric_field : applied uniform E [V/m], or None for none.
    magnetic_field : applied uniform B [T], or None for none.
    coulomb : include particle-particle Coulomb forces (Eq. 23).
    biot_savart : include Biot-Savart forces between moving charges (Eq. 24).
    coulomb_constant_n_m2_c2 : k [N m^2/C^2], > 0 (the paper used 9.0e9).
    mu0_t_m_a : vacuum permeability [T m/A], > 0.
    periodic : three bools, periodic (x, y, z) axes for the pair sums (minimum image).
    box_length_m : three box lengths [m]; required (> 0) on periodic axes.
    cutoff_m : pair cutoff [m], > 0; ``inf`` (default) for none; must be finite and at most
        half the shortest periodic length when any axis is periodic.
    pair_method : ``"auto"`` (cell list from ``cell_list_threshold`` particles when the
        cutoff is finite), ``"direct"`` (O(N^2)) or ``"cells"`` (needs a finite cutoff).
    cell_list_threshold : particle count for ``"auto"``, >= 1.
    """

    def __init__(self, *, electric_field: UniformField | None = None,
                 magnetic_field: UniformField | None = None, coulomb: bool = True,
                 biot_savart: bool = False,
                 coulomb_constant_n_m2_c2: float = COULOMB_CONSTANT_N_M2_C2,
                 mu0_t_m_a: float = MU0_T_M_A,
                 periodic: Sequence[bool] = (False, False, False),
                 box_length_m: Sequence[float] | None = None,
                 cutoff_m: float = math.inf, pair_method: str = "auto",
                 cell_list_threshold: int = CELL_LIST_THRESHOLD) -> None:
        for name, field in (("electric_field", electric_field),
                            ("magnetic_field", magnetic_field)):
            if field is not None and not isinstance(field, UniformField):
                raise TypeError(f"{name} must be a UniformField or None, "
                                f"got {type(field).__name__}")
        self.coulomb = boolean("coulomb", coulomb)
        self.biot_savart = boolean("biot_savart", biot_savart)
        k = real("coulomb_constant_n_m2_c2", coulomb_constant_n_m2_c2, gt=0)
        mu0 = real("mu0_t_m_a", mu0_t_m_a, gt=0)
        if isinstance(periodic, (str, bytes)) or len(periodic) != 3:
            raise ValueError(f"periodic must be three bools (x, y, z), got {periodic!r}")
        per = tuple(boolean(f"periodic[{a}]", p) for a, p in enumerate(periodic))
        if box_length_m is None:
            if any(per):
                raise ValueError("box_length_m is required when an axis is periodic, "
                                 f"got periodic={per} and box_length_m=None")
            box = (math.inf, math.inf, math.inf)
        else:
            if isinstance(box_length_m, (str, bytes)) or len(box_length_m) != 3:
                raise ValueError(f"box_length_m must be three lengths [m], got {box_length_m!r}")
            box = tuple(real(f"box_length_m[{a}]", b, allow_inf=True)
                        for a, b in enumerate(box_length_m))
            for a in range(3):
                if per[a] and not (math.isfinite(box[a]) and box[a] > 0.0):
                    raise ValueError(f"box_length_m[{a}] must be finite and > 0 on a periodic "
                                     f"axis, got {box[a]}")
        cutoff = real("cutoff_m", cutoff_m, gt=0, allow_inf=True)
        if any(per):
            half = min(box[a] for a in range(3) if per[a]) / 2.0
            if not cutoff <= half:
                raise ValueError(f"cutoff_m must be at most half the shortest periodic box "
                                 f"length ({half} m) for the minimum image, got {cutoff}")
        choice("pair_method", pair_method, PAIR_METHODS)
        if pair_method == "cells" and not math.isfinite(cutoff):
            raise ValueError("pair_method='cells' needs a finite cutoff_m, got inf")
        threshold = integer("cell_list_threshold", cell_list_threshold, ge=1)

        self.electric_field = electric_field
        self.magnetic_field = magnetic_field
        self.coulomb_constant_n_m2_c2 = k
        self.mu0_t_m_a = mu0
        self.periodic = per
        self.box_length_m = box
        self.cutoff_m = cutoff
        self.pair_method = pair_method
        self.cell_list_threshold = threshold
        self._periodic = np.array(per, dtype=np.bool_)
        self._box = np.array([b if math.isfinite(b) else 1.0 for b in box])
        self._n = -1
        self._cells: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._lo = np.zeros(3)
        self._width = np.ones(3)
        self._ncell = np.ones(3, dtype=np.int64)

    # ---- configuration queries -------------------------------------------------------
    def active_terms(self, charges_c: np.ndarray | None = None) -> list[str]:
        """Names of the terms that are computed, in :data:`TERM_NAMES` order.

        Without ``charges_c`` the answer follows the configuration alone; with it, terms
        that vanish for these charges (all zero; pair terms with fewer than two charged
        particles) are left out as well.
        """
        if charges_c is None:
            charged = 2
        else:
            charged = int(np.count_nonzero(np.asarray(charges_c)))
        terms = []
        if charged >= 1 and self.electric_field is not None and not self.electric_field.is_zero:
            terms.append("lorentz_e")
        if charged >= 1 and self.magnetic_field is not None and not self.magnetic_field.is_zero:
            terms.append("lorentz_b")
        if charged >= 2 and self.coulomb:
            terms.append("coulomb")
        if charged >= 2 and self.biot_savart:
            terms.append("biot_savart")
        return terms

    def uses_cell_list(self, n: int) -> bool:
        """Whether the pair sums for ``n`` particles run on the cell list."""
        if self.pair_method == "cells":
            return True
        if self.pair_method == "direct":
            return False
        return math.isfinite(self.cutoff_m) and n >= self.cell_list_threshold

    # ---- evaluation ------------------------------------------------------------------
    def _check_state(self, positions_m, velocities_m_s, charges_c, radii_m, t_s):
        arrays = []
        for name, arr, ndim in (("positions_m", positions_m, 2),
                                ("velocities_m_s", velocities_m_s, 2),
                                ("charges_c", charges_c, 1), ("radii_m", radii_m, 1)):
            a = np.asarray(arr)
            if a.dtype.kind not in "fiu":
                raise TypeError(f"{name} must be a real array, got dtype {a.dtype}")
            a = np.ascontiguousarray(a, dtype=np.float64)
            if a.ndim != ndim:
                raise ValueError(f"{name} must have {ndim} dimensions, got shape {a.shape}")
            arrays.append(a)
        pos, vel, q, rad = arrays
        n = q.shape[0]
        for name, a, shape in (("positions_m", pos, (n, 3)), ("velocities_m_s", vel, (n, 3)),
                               ("radii_m", rad, (n,))):
            if a.shape != shape:
                raise ValueError(f"{name} must have shape {shape} for {n} charges, "
                                 f"got {a.shape}")
        for name, a in (("positions_m", pos), ("velocities_m_s", vel), ("charges_c", q),
                        ("radii_m", rad)):
            if not np.isfinite(a).all():
                raise ValueError(f"{name} must be finite, got non-finite values")
        if n and not (rad > 0.0).all():
            raise ValueError(f"radii_m must be > 0, got minimum {rad.min()}")
        return pos, vel, q, rad, real("t_s", t_s)

    def _buffers(self, n: int) -> None:
        if n != self._n:
            self._e = np.zeros((n, 3))
            self._b = np.zeros((n, 3))
            self._n = n

    def _pair_fields(self, pos, vel, q, rad, do_coulomb, do_biot, e, b):
        particles = (pos, vel, q, rad)
        domain = (self._periodic, self._box)
        constants = (self.cutoff_m, self.coulomb_constant_n_m2_c2,
                     self.mu0_t_m_a / (4.0 * math.pi))
        n = pos.shape[0]
        if not self.uses_cell_list(n):
            kernel = pair_fields_direct if n >= SERIAL_BELOW else pair_fields_direct_serial
            kernel(particles, domain, constants, do_coulomb, do_biot, e, b)
            return
        lo, width, ncell = self._lo, self._width, self._ncell
        lo[:] = 0.0
        for a in range(3):
            if self.periodic[a]:
                length = self.box_length_m[a]
            else:
                lo[a] = pos[:, a].min()
                length = pos[:, a].max() - lo[a]
            ncell[a] = max(1, int(length / self.cutoff_m))
        cap = 2 * n + 64  # keep the cell array O(n) for sparse scenes
        while int(np.prod(ncell)) > cap:
            ncell[:] = np.maximum(1, ncell // 2)
        for a in range(3):
            length = self.box_length_m[a] if self.periodic[a] else pos[:, a].max() - lo[a]
            width[a] = length / ncell[a] if length > 0.0 else 1.0
        ntot = int(np.prod(ncell))
        if self._cells is None or self._cells[0].shape[0] < ntot or self._cells[1].shape[0] != n:
            self._cells = (np.empty(max(ntot, 1), dtype=np.int64), np.empty(n, dtype=np.int64),
                           np.empty((n, 3), dtype=np.int64))
        head, nxt, ijk = self._cells
        build_cell_list(pos, lo, width, ncell, self._periodic, head, nxt, ijk)
        pair_fields_cells(particles, domain, constants, do_coulomb, do_biot,
                          (ncell, head, nxt, ijk), e, b)

    def compute(self, positions_m: np.ndarray, velocities_m_s: np.ndarray,
                charges_c: np.ndarray, radii_m: np.ndarray, t_s: float,
                out: np.ndarray | None = None) -> np.ndarray:
        """Total electromagnetic force on each particle at time ``t_s``.

        Parameters
        ----------
        positions_m : (n, 3) centres [m].
        velocities_m_s : (n, 3) velocities [m/s].
        charges_c : (n,) charges [C].
        radii_m : (n,) radii [m], > 0.
        t_s : time [s] at which the applied fields are evaluated.
        out : optional (n, 3) float64 C-contiguous array to write into (no allocation).

        Returns
        -------
        (n, 3) force [N]: ``q_i (E_i + u_i x B_i)``, E and B applied plus induced.
        """
        pos, vel, q, rad, t = self._check_state(positions_m, velocities_m_s, charges_c,
                                                radii_m, t_s)
        n = q.shape[0]
        if out is None:
            out = np.zeros((n, 3))
        elif not (isinstance(out, np.ndarray) and out.shape == (n, 3)
                  and out.dtype == np.float64 and out.flags.c_contiguous):
            raise ValueError(f"out must be a C-contiguous float64 array of shape {(n, 3)}")
        terms = self.active_terms(q)
        if not terms:
            out[:] = 0.0
            return out
        self._buffers(n)
        e, b = self._e, self._b
        use_e = "lorentz_e" in terms or "coulomb" in terms
        use_b = "lorentz_b" in terms or "biot_savart" in terms
        e[:] = self.electric_field.value(t) if "lorentz_e" in terms else 0.0
        b[:] = self.magnetic_field.value(t) if "lorentz_b" in terms else 0.0
        if "coulomb" in terms or "biot_savart" in terms:
            self._pair_fields(pos, vel, q, rad, "coulomb" in terms, "biot_savart" in terms,
                              e, b)
        lorentz_force(q, vel, e, b, use_e, use_b, out)
        return out

    def compute_terms(self, positions_m: np.ndarray, velocities_m_s: np.ndarray,
                      charges_c: np.ndarray, radii_m: np.ndarray,
                      t_s: float) -> dict[str, np.ndarray]:
        """The force split by active term: ``{name: (n, 3) force [N]}`` (diagnostics).

        Same parameters as :meth:`compute`; the values sum to its result.
        """
        pos, vel, q, rad, t = self._check_state(positions_m, velocities_m_s, charges_c,
                                                radii_m, t_s)
        n = q.shape[0]
        result = {}
        for term in self.active_terms(q):
            e = np.zeros((n, 3))
            b = np.zeros((n, 3))
            if term == "lorentz_e":
                e[:] = self.electric_field.value(t)
            elif term == "lorentz_b":
                b[:] = self.magnetic_field.value(t)
            elif term == "coulomb":
                self._pair_fields(pos, vel, q, rad, True, False, e, b)
            elif term == "biot_savart":
                self._pair_fields(pos, vel, q, rad, False, True, e, b)
            else:  # pragma: no cover - TERM_NAMES is closed
                raise ValueError(f"unknown term {term!r}")
            f = np.zeros((n, 3))
            lorentz_force(q, vel, e, b, term in ("lorentz_e", "coulomb"),
                          term in ("lorentz_b", "biot_savart"), f)
            result[term] = f
        return result
