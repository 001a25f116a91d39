"""Periodic rough surfaces and their triangulation: the walls of the fracture slot.

A wall is a periodic Gaussian random height field (:func:`rough_surface`) sampled on a
regular ``(ny, nx)`` vertex grid and linear on the triangles of :func:`surface_triangles`
(the triangulation the whole :mod:`coupling.fracture` package uses, see its docstring);
this module writes and reads those triangles as ASCII STL, interpolates the heights on
them and gives exact point-to-surface distances.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from lbm import arguments

__all__ = ["read_stl", "rough_surface", "surface_triangles", "write_surface_stl"]


# ---------------------------------------------------------------------------------------------
# Rough surfaces
# ---------------------------------------------------------------------------------------------

def _gaussian_filter_2d(nx: int, ny: int, lx_m: float, ly_m: float,
                        correlation_m: float) -> np.ndarray:
    """Amplitude filter ``exp(-k^2 l^2 / 8)`` on the ``rfft2`` wavenumber grid, shape (ny, nx//2+1).

    A Gaussian autocorrelation ``C(r) = sigma^2 exp(-r^2 / l^2)`` has the power spectrum
    ``S(k) ~ exp(-k^2 l^2 / 4)``; filtering white noise by ``sqrt(S)`` gives that spectrum.
    """
    kx = 2.0 * np.pi * np.fft.rfftfreq(nx, d=lx_m / nx)
    ky = 2.0 * np.pi * np.fft.fftfreq(ny, d=ly_m / ny)
    k2 = ky[:, None] ** 2 + kx[None, :] ** 2
    filt = np.exp(-k2 * correlation_m**2 / 8.0)
    filt[0, 0] = 0.0  # zero mean
    return filt


def _unit_rough_field(rng: np.random.Generator, nx: int, ny: int, lx_m: float, ly_m: float,
                      correlation_m: float) -> np.ndarray:
    """Zero-mean, unit-RMS periodic Gaussian random field, shape (ny, nx)."""
    noise = rng.standard_normal((ny, nx))
    filt = _gaussian_filter_2d(nx, ny, lx_m, ly_m, correlation_m)
    field_ = np.fft.irfft2(np.fft.rfft2(noise) * filt, s=(ny, nx))
    field_ -= field_.mean()
    rms = float(np.sqrt(np.mean(field_**2)))
    if not rms > 1e-12:
        raise ValueError(
            f"correlation_m = {correlation_m!r} is so long against the periodic lengths "
            f"({lx_m!r}, {ly_m!r}) that the filtered surface vanishes; use a shorter one")
    return field_ / rms


def _check_surface_args(nx: object, ny: object, lx_m: object, ly_m: object,
                        amplitude_m: object, correlation_m: object,
                        seed: object) -> tuple[int, int, float, float, float, float, int]:
    nx_ = arguments.integer("nx", nx, ge=4)
    ny_ = arguments.integer("ny", ny, ge=4)
    lx = arguments.real("lx_m", lx_m, gt=0)
    ly = arguments.real("ly_m", ly_m, gt=0)
    amp = arguments.real("amplitude_m", amplitude_m, ge=0)
    corr = arguments.real("correlation_m", correlation_m, gt=0)
    seed_ = arguments.integer("seed", seed, ge=0)
    spacing = max(lx / nx_, ly / ny_)
    if corr < spacing:
        raise ValueError(
            f"correlation_m must be >= the vertex spacing max(lx/nx, ly/ny) = {spacing!r} so "
            f"the grid resolves the roughness, got {corr!r}")
    if corr > min(lx, ly):
        raise ValueError(
            f"correlation_m must be <= min(lx_m, ly_m) = {min(lx, ly)!r} (a longer one "
            f"leaves only the lowest periodic modes), got {corr!r}")
    return nx_, ny_, lx, ly, amp, corr, seed_


def rough_surface(nx: int, ny: int, lx_m: float, ly_m: float, amplitude_m: float,
                  correlation_m: float, seed: int) -> np.ndarray:
    """Periodic Gaussian random surface heights.

    White noise filtered in Fourier space by ``exp(-k^2 l^2 / 8)`` (a Gaussian power
    spectrum, i.e. an autocorrelation ``exp(-r^2 / l^2)`` on an unbounded surface), with its
    mean removed and scaled so that its RMS equals ``amplitude_m`` to round-off.  Being built
    from the discrete Fourier modes of the box it is exactly periodic in x and y.

    Parameters
    ----------
    nx, ny : int
        Vertices along x and y (>= 4); vertex ``(j, i)`` sits at ``(i lx/nx, j ly/ny)``.
    lx_m, ly_m : float
        Periodic lengths [m].
    amplitude_m : float
        RMS height [m] (>= 0; 0 gives a flat surface).
    correlation_m : float
        Correlation length ``l`` [m], between the vertex spacing and ``min(lx_m, ly_m)``.
    seed : int
        Seed of :func:`numpy.random.default_rng` (>= 0).

    Returns
    -------
    numpy.ndarray
        Heights [m], shape ``(ny, nx)``, indexed ``[j, i]`` (y, x), zero mean.
    """
    nx_, ny_, lx, ly, amp, corr, seed_ = _check_surface_args(
        nx, ny, lx_m, ly_m, amplitude_m, correlation_m, seed)
    unit = _unit_rough_field(np.random.default_rng(seed_), nx_, ny_, lx, ly, corr)
    return amp * unit


# ---------------------------------------------------------------------------------------------
# Triangulated height fields
# ---------------------------------------------------------------------------------------------

def surface_triangles(z_m: np.ndarray, lx_m: float, ly_m: float, *,
                      normal_up: bool = True) -> np.ndarray:
    """Triangles of a periodic height field spanning exactly ``[0, lx] x [0, ly]``.

    Parameters
    ----------
    z_m : numpy.ndarray
        Vertex heights [m], shape ``(ny, nx)``, vertex ``(j, i)`` at ``(i lx/nx, j ly/ny)``.
    lx_m, ly_m : float
        Periodic lengths [m].
    normal_up : bool
        Vertex order giving right-handed normals along +z (a lower wall, facing the fluid
        above it) or, when False, along -z (an upper wall).

    Returns
    -------
    numpy.ndarray
        Shape ``(2 nx ny, 3, 3)``: triangle, vertex, (x, y, z).  Cell ``(j, i)`` holds
        triangles ``2 (j nx + i)`` = (00, 10, 11) and ``2 (j nx + i) + 1`` = (00, 11, 01).
    """
    z = np.asarray(z_m, dtype=float)
    if z.ndim != 2:
        raise ValueError(f"z_m must be a 2-D (ny, nx) array, got shape {z.shape}")
    ny, nx = z.shape
    xs = np.arange(nx + 1) * (lx_m / nx)
    ys = np.arange(ny + 1) * (ly_m / ny)
    xs[-1] = lx_m  # exactly the box edge
    ys[-1] = ly_m
    zz = np.empty((ny + 1, nx + 1))
    zz[:ny, :nx] = z
    zz[:ny, nx] = z[:, 0]
    zz[ny, :] = zz[0, :]
    gx, gy = np.meshgrid(xs, ys)
    pts = np.stack([gx, gy, zz], axis=-1)  # (ny+1, nx+1, 3)
    p00 = pts[:-1, :-1]
    p10 = pts[:-1, 1:]
    p11 = pts[1:, 1:]
    p01 = pts[1:, :-1]
    if normal_up:
        t1 = np.stack([p00, p10, p11], axis=2)
        t2 = np.stack([p00, p11, p01], axis=2)
    else:
        t1 = np.stack([p00, p11, p10], axis=2)
        t2 = np.stack([p00, p01, p11], axis=2)
    tri = np.stack([t1, t2], axis=2)  # (ny, nx, 2, 3, 3)
    return tri.reshape(-1, 3, 3)


def write_surface_stl(path: str | os.PathLike[str], z_m: np.ndarray, lx_m: float,
                      ly_m: float, *, normal_up: bool, name: str = "wall") -> Path:
    """Write a periodic height field as an ASCII STL (see :func:`surface_triangles`).

    Coordinates are written with 17 significant digits, so reading back gives the same
    doubles.  Returns the path written.
    """
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"name must be an identifier-like string, got {name!r}")
    tri = surface_triangles(z_m, lx_m, ly_m, normal_up=normal_up)
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    lines = [f"solid {name}"]
    for t, n in zip(tri, normals, strict=True):
        lines.append(f"  facet normal {n[0]:.17g} {n[1]:.17g} {n[2]:.17g}")
        lines.append("    outer loop")
        for v in t:
            lines.append(f"      vertex {v[0]:.17g} {v[1]:.17g} {v[2]:.17g}")
        lines.append("    endloop")
        lines.append("  endfacet")
    lines.append(f"endsolid {name}")
    out = Path(path)
    out.write_text("\n".join(lines) + "\n")
    return out


def read_stl(path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray]:
    """Read an ASCII STL; returns ``(triangles (n, 3, 3), normals (n, 3))`` [m]."""
    verts: list[list[float]] = []
    normals: list[list[float]] = []
    for line in Path(path).read_text().splitlines():
        words = line.split()
        if not words:
            continue
        if words[0] == "facet":
            normals.append([float(w) for w in words[2:5]])
        elif words[0] == "vertex":
            verts.append([float(w) for w in words[1:4]])
    if len(verts) != 3 * len(normals):
        raise ValueError(f"{path}: {len(verts)} vertices for {len(normals)} facets")
    return np.array(verts).reshape(-1, 3, 3), np.array(normals).reshape(-1, 3)


def _interpolate(z_m: np.ndarray, lx_m: float, ly_m: float, x: np.ndarray,
                 y: np.ndarray) -> np.ndarray:
    """Height of the triangulated periodic surface at (x, y), piecewise linear on the STL's
    triangles (diagonal from vertex (i, j) to (i+1, j+1))."""
    ny, nx = z_m.shape
    cx = lx_m / nx
    cy = ly_m / ny
    u = np.asarray(x, dtype=float) / cx
    v = np.asarray(y, dtype=float) / cy
    fi = np.floor(u)
    fj = np.floor(v)
    s = u - fi
    t = v - fj
    i0 = fi.astype(np.int64) % nx
    j0 = fj.astype(np.int64) % ny
    i1 = (i0 + 1) % nx
    j1 = (j0 + 1) % ny
    h00 = z_m[j0, i0]
    h10 = z_m[j0, i1]
    h11 = z_m[j1, i1]
    h01 = z_m[j1, i0]
    lower = h00 + s * (h10 - h00) + t * (h11 - h10)  # triangle (00, 10, 11): s >= t
    upper = h00 + s * (h11 - h01) + t * (h01 - h00)  # triangle (00, 11, 01): s < t
    return np.where(s >= t, lower, upper)


def _point_triangle_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray,
                             c: np.ndarray) -> np.ndarray:
    """Euclidean distance from points to triangles, broadcasting over leading axes (..., 3)."""
    def seg(p_: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        d = q1 - q0
        tt = np.einsum("...k,...k->...", p_ - q0, d) / np.einsum("...k,...k->...", d, d)
        tt = np.clip(tt, 0.0, 1.0)
        return np.linalg.norm(p_ - (q0 + tt[..., None] * d), axis=-1)

    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    h = np.einsum("...k,...k->...", p - a, n)
    q = p - h[..., None] * n
    s1 = np.einsum("...k,...k->...", np.cross(b - a, q - a), n)
    s2 = np.einsum("...k,...k->...", np.cross(c - b, q - b), n)
    s3 = np.einsum("...k,...k->...", np.cross(a - c, q - c), n)
    inside = (s1 >= 0) & (s2 >= 0) & (s3 >= 0)
    plane = np.where(inside, np.abs(h), np.inf)
    return np.minimum(plane, np.minimum(seg(p, a, b), np.minimum(seg(p, b, c), seg(p, c, a))))


def _distance_to_surface(z_m: np.ndarray, lx_m: float, ly_m: float, points: np.ndarray,
                         reach_m: float, chunk: int = 512) -> np.ndarray:
    """Exact distance from points (n, 3) to the periodic triangulated surface where it is
    below ``reach_m``; where the result is >= ``reach_m`` it is only a bound (>= reach)."""
    ny, nx = z_m.shape
    cx = lx_m / nx
    cy = ly_m / ny
    mx = math.ceil(reach_m / cx) + 1
    my = math.ceil(reach_m / cy) + 1
    di, dj = np.meshgrid(np.arange(-mx, mx + 1), np.arange(-my, my + 1))
    di = di.ravel()
    dj = dj.ravel()
    out = np.empty(len(points))
    for start in range(0, len(points), chunk):
        p = points[start:start + chunk]
        ic = np.floor(p[:, 0] / cx).astype(np.int64)[:, None] + di[None, :]  # unwrapped
        jc = np.floor(p[:, 1] / cy).astype(np.int64)[:, None] + dj[None, :]

        def vertex(ii: np.ndarray, jj: np.ndarray) -> np.ndarray:
            return np.stack([ii * cx, jj * cy, z_m[jj % ny, ii % nx]], axis=-1)

        v00 = vertex(ic, jc)
        v10 = vertex(ic + 1, jc)
        v11 = vertex(ic + 1, jc + 1)
        v01 = vertex(ic, jc + 1)
        pp = p[:, None, :]
        d1 = _point_triangle_distance(pp, v00, v10, v11)
        d2 = _point_triangle_distance(pp, v00, v11, v01)
        out[start:start + chunk] = np.minimum(d1, d2).min(axis=1)
    return out
