"""Correctness of the line-counting sub-cell footprint (lbm/imb/footprint.py, ``subcell``
method).

:func:`lbm.imb.sphere_footprint` counts the sub-points inside a sphere by x lines of
sub-points across the whole sphere instead of testing each one; these tests hold it to
*bit-exact* equality with :func:`lbm.imb.sphere_footprint_reference`, which tests every
sub-point.  Exact (not ``allclose``): both evaluate the same rounded inside test
``(sx^2 + sy^2) + sz^2 < r^2`` on the same rounded offsets and divide the same integer
count by ``n^3``, so any difference is a wrong count.
"""

from __future__ import annotations

import numpy as np
import pytest

from lbm import imb


def _footprint(center, radius, shape, periodic, n_sub, pad=0):
    nz, ny, nx = shape
    cap = imb.footprint_capacity(radius)
    node = np.full(cap + pad, -7, dtype=np.int64)
    eps = np.full(cap + pad, -7.0)
    n = imb.sphere_footprint(tuple(center), radius, (nx, ny, nz, *periodic), 0, n_sub, node,
                             eps)
    return n, node, eps


def _dense(n, node, eps, shape):
    got = np.zeros(int(np.prod(shape)))
    got[node[:n]] = eps[:n]
    return got.reshape(shape)


def _cases(seed, count):
    """Random spheres, a third with centres on a quarter-cell grid and a fifth with
    half-integer radii, so that sub-points fall exactly on the sphere (the rounding
    ties where an estimate of the run ends from sqrt alone would go wrong)."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        n = int(rng.integers(6, 13))
        shape = (n, n + 1, n + 2)
        center = rng.uniform(-0.5, n + 0.5, 3)
        if len(out) % 3 == 0:
            center = np.round(center * 4.0) / 4.0
        radius = float(rng.uniform(0.2, 4.0))
        if len(out) % 5 == 0:
            radius = max(0.5, np.round(radius * 2.0) / 2.0)
        periodic = tuple(bool(v) for v in rng.integers(0, 2, 3))
        if any(periodic) and imb.footprint_width(radius) > n:
            continue
        out.append((center, radius, shape, periodic, int(rng.integers(1, 12))))
    return out


@pytest.mark.parametrize("seed", [3, 4])
def test_line_counting_equals_sampling_every_subpoint(seed):
    for center, radius, shape, periodic, n_sub in _cases(seed, 150):
        n, node, eps = _footprint(center, radius, shape, periodic, n_sub)
        assert np.unique(node[:n]).size == n  # no node twice
        assert (eps[:n] > 0).all() and (eps[:n] <= 1).all()
        ref = imb.sphere_footprint_reference(center, radius, shape, periodic, 0, n_sub)
        got = _dense(n, node, eps, shape)
        assert np.array_equal(got, ref), (center, radius, periodic, n_sub)


def test_entries_in_node_order_and_work_space_within_capacity():
    # the difference array of a cell row lives in node_out; nothing past the capacity
    # may be touched (numba does not bounds-check) and the entries come in (k, j, i) order
    for center, radius, shape, periodic, n_sub in _cases(9, 60):
        nz, ny, nx = shape
        n, node, eps = _footprint(center, radius, shape, periodic, n_sub, pad=16)
        cap = imb.footprint_capacity(radius)
        assert (node[cap:] == -7).all() and (eps[cap:] == -7.0).all()
        k, rest = np.divmod(node[:n], nx * ny)
        j, i = np.divmod(rest, nx)
        if not any(periodic):  # without wrapping the (k, j, i) order is the flat order
            assert (np.diff(node[:n]) > 0).all()
        assert (k >= 0).all() and (k < nz).all() and (j < ny).all() and (i < nx).all()


def test_exact_ties_on_the_sphere():
    # centre on a node, integer radius, n_sub = 1 and 2: sub-points at distance exactly r
    # are outside (strict <), as the reference says
    shape = (10, 10, 10)
    for radius in (1.0, 2.0, 3.0, 2.5):
        for n_sub in (1, 2, 4):
            center = (5.0, 5.0, 5.0) if n_sub > 1 else (4.5, 4.5, 4.5)
            n, node, eps = _footprint(center, radius, shape, (True,) * 3, n_sub)
            ref = imb.sphere_footprint_reference(center, radius, shape, (True,) * 3, 0,
                                                 n_sub)
            assert np.array_equal(_dense(n, node, eps, shape), ref)
    # n_sub = 1, centre on node (4, 4, 4), r = 1: the six neighbours lie exactly on the
    # sphere, so only the centre node counts
    n, node, eps = _footprint((4.5, 4.5, 4.5), 1.0, shape, (True,) * 3, 1)
    assert n == 1 and node[0] == (4 * 10 + 4) * 10 + 4 and eps[0] == 1.0


def test_sphere_beyond_a_wall_face_maps_nothing():
    shape = (8, 8, 8)
    for center in ((-3.5, 4.0, 4.0), (4.0, 11.2, 4.0), (4.0, 4.0, -2.01)):
        n, _, _ = _footprint(center, 2.0, shape, (False,) * 3, 6)
        assert n == 0


def test_tiny_sphere_inside_one_cell():
    # r = 0.2 around a node centre, n_sub = 10: the sub-points with |s| < 0.2 of that cell
    n, node, eps = _footprint((3.5, 2.5, 1.5), 0.2, (5, 5, 5), (True,) * 3, 10)
    s = (np.arange(10) + 0.5) / 10 - 0.5
    sx, sy, sz = np.meshgrid(s, s, s, indexing="ij")
    inside = int(((sx * sx + sy * sy) + sz * sz < 0.04).sum())
    assert n == 1 and node[0] == (1 * 5 + 2) * 5 + 3 and eps[0] == inside / 1000


def test_update_footprints_parallel_equals_one_by_one():
    rng = np.random.default_rng(2)
    shape = (20, 18, 16)
    nz, ny, nx = shape
    n = 40
    pos = rng.uniform(0.0, 16.0, (n, 3))
    radii = rng.uniform(0.5, 3.5, n)
    caps = np.array([imb.footprint_capacity(r) for r in radii])
    offsets = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(caps, out=offsets[1:])
    counts = np.zeros(n, dtype=np.int64)
    entry_node = np.zeros(offsets[-1], dtype=np.int64)
    entry_eps = np.zeros(offsets[-1])
    which = rng.permutation(n)[:30].astype(np.int64)
    imb.update_footprints(pos, radii, which, (offsets, counts, entry_node, entry_eps),
                          (nx, ny, nz, True, False, True), 0, 7)
    for p in range(n):
        if p not in which:
            assert counts[p] == 0
            continue
        m, node, eps = _footprint(pos[p], radii[p], shape, (True, False, True), 7)
        s = offsets[p]
        assert counts[p] == m
        assert np.array_equal(entry_node[s:s + m], node[:m])
        assert np.array_equal(entry_eps[s:s + m], eps[:m])
