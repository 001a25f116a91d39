"""The IMB coupling of particles to the lattice: :class:`IMBCoupling` (Eqs. 14-21).

The class owns the footprints (:mod:`lbm.imb.footprint`), the covered-node and segment
tables (:mod:`lbm.imb.tables`) and the per-node solid state (:mod:`lbm.imb.velocity`),
validates its input, and runs the step (:mod:`lbm.imb.step`) and the forces
(:mod:`lbm.imb.force`).  Lattice units throughout; :meth:`IMBCoupling.forces_si` converts.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from lbm.arguments import choice, integer, real, real_array, vector3
from lbm.boundaries import check_solid_mask
from lbm.imb import footprint, force, step, tables, velocity
from lbm.kernels import kernel_constants
from lbm.solver import DTYPES as SOLVER_DTYPES
from lbm.solver import check_dtype
from lbm.units import check_tau

#: Step kernels: ``"rows"`` (:func:`lbm.imb.step.stream_collide_imb_rows`, vectorised by
#: x rows, voxel wall mask, float32 or float64) and ``"fused"``
#: (:func:`lbm.imb.step.stream_collide_imb`, the scalar per-node kernel: float64, no wall
#: mask).
KERNELS: tuple[str, ...] = ("rows", "fused")

#: Suggested ``remap_tolerance`` for freely moving particles (lattice units, a fraction of
#: dx).  Measured on an a/dx = 3 sphere moving at 0.011 dx per step through a 20^3
#: periodic box (tau 0.8, subcells 8), against re-mapping every step: the mean drag changes
#: by 1.3e-5 of itself and the step-to-step force by 0.09 % rms (0.3 % at most) at 0.05 dx,
#: while the footprints are rebuilt 5x less often; 0.1 dx gave 4e-5 / 0.14 % rms / 0.4 %,
#: 0.2 dx 1.5e-4 / 0.24 % / 0.7 %.  It is not the default: a lag of 0.05 dx is a third of
#: the motion of the oscillating-sphere validation (|X| = 0.05 a at a/dx = 3), so the
#: default stays 0 (exact) and callers whose particles travel opt in.
SUGGESTED_REMAP_TOLERANCE: float = 0.05

#: When a re-map is due (some centre moved more than ``remap_tolerance``), every particle
#: that moved more than this fraction of the tolerance is re-mapped in the same pass: a
#: pass rebuilds the covered-node tables over all entries
#: (:func:`lbm.imb.tables.build_covered`, :func:`lbm.imb.tables.node_weights`), 5.0 ms for
#: one particle on the fracture_35 lattice (301 spheres, 119 k entries) against 0.07 ms for
#: the footprint itself.  Measured there with centres moving 0.0012-0.002 dx per step at
#: tolerance 0.05 dx (IMB update + step, mean of 250 steps, two runs): fraction 1 (each
#: particle alone as it crosses) 7.9 / 8.2 ms per step with 0.41 passes per step; 0.5: 6.3
#: / 6.7 ms, 0.05 passes; 0.25: 6.6 / 6.7 ms.  No footprint lags by more than the
#: tolerance either way; with tolerance 0 it changes nothing.
REMAP_BATCH_FRACTION: float = 0.5

#: Population dtypes the IMB step accepts (those of :class:`lbm.solver.LBMSolver`).
DTYPES: tuple[np.dtype, ...] = SOLVER_DTYPES


def _code(name: str, value: object, allowed: Sequence[str]) -> int:
    """Index of the option ``value`` in ``allowed`` (checked by :func:`lbm.arguments.choice`)."""
    return list(allowed).index(choice(name, value, allowed))


def _as_vectors(name: str, value: object, n: int | None) -> np.ndarray:
    """``value`` as a C-contiguous finite float64 array of shape ``(n, 3)`` (any ``n`` when
    ``n`` is None), checked by :func:`lbm.arguments.real_array`."""
    arr = real_array(name, value, shape=None if n is None else (n, 3))
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n, 3), got {arr.shape}")
    return np.ascontiguousarray(arr)


class IMBCoupling:
    """Particles mapped onto the lattice by the modified IMB (Eqs. 14-21), lattice units.

    The class owns the footprints, the covered-node list and the per-node solid state;
    the caller owns the populations and calls :meth:`step` instead of its plain
    stream-collide kernel.  Forces from :meth:`step` act over that step (momentum per
    step); convert with :meth:`forces_si` or :func:`lbm.imb.force.force_to_si`.

    Parameters
    ----------
    shape : (nz, ny, nx), grid size in nodes.
    tau : BGK relaxation time, > 1/2 (Eqs. 8, 16, 18).
    periodic : (x, y, z) periodic flags; other axes are half-way bounce-back walls.
    weighting : ``"epsilon"`` (Eq. 15) or ``"noble_torczynski"`` (Eq. 16).
    operator : ``"nbb"`` (Eq. 17), ``"sp"`` (Eq. 18) or ``"hbb"`` (Eq. 19).
    solid_fraction : ``"subcell"`` (``subcells^3`` sub-points per cell) or ``"distance"``
        (linear estimate from the centre distance).
    subcells : sub-points per cell edge for ``"subcell"`` (>= 1).
    remap_tolerance : a particle whose centre moved less than this (lattice units,
        minimum image) since it was last mapped keeps its footprint (its velocity and
        the lever arms of its rotation are still updated every step); once one moved
        more, all that moved more than :data:`REMAP_BATCH_FRACTION` of it are re-mapped
        together; default 0 (re-map every moved particle every step);
        :data:`SUGGESTED_REMAP_TOLERANCE` = 0.05 dx for travelling particles (its
        measured force error is stated there).
    solid : (nz, ny, nx) bool/uint8 voxel wall mask or None: nonzero nodes are
        bounce-back walls exactly as in :class:`lbm.solver.LBMSolver` (pass the
        solver's ``solid``); needs ``kernel="rows"`` when it holds a wall node.
    dtype : population dtype, float64 or float32 (forces are accumulated in float64).
    kernel : ``"rows"`` (default, fast) or ``"fused"`` (the float64 scalar kernel).
    record_momentum : keep ``sum_i Omega_i^s c_i`` of every step at the covered nodes for
        :meth:`momentum_exchange` (the ``rows`` kernel otherwise sums the forces without
        storing it; the ``fused`` kernel always keeps it).
    """

    def __init__(self, shape: Sequence[int], tau: float, *,
                 periodic: Sequence[bool] = (True, True, True),
                 weighting: str = "noble_torczynski", operator: str = "nbb",
                 solid_fraction: str = "subcell", subcells: int = 8,
                 remap_tolerance: float = 0.0,
                 solid: np.ndarray | None = None,
                 dtype: np.dtype | type = np.float64, kernel: str = "rows",
                 record_momentum: bool = False) -> None:
        shape = tuple(shape)
        if len(shape) != 3 or not all(isinstance(n, (int, np.integer)) and n >= 1
                                      for n in shape):
            raise ValueError(f"shape must be three positive ints (nz, ny, nx); got {shape!r}")
        tau = check_tau(tau)
        periodic = tuple(bool(p) for p in periodic)
        if len(periodic) != 3:
            raise ValueError(f"periodic must be three bools (x, y, z); got {periodic!r}")
        self.weighting_code = _code("weighting", weighting, tables.WEIGHTINGS)
        self.operator_code = _code("operator", operator, step.OPERATORS)
        self.method_code = _code("solid_fraction", solid_fraction, footprint.SOLID_FRACTION_METHODS)
        subcells = integer("subcells", subcells, ge=1)
        remap_tolerance = real("remap_tolerance", remap_tolerance, ge=0)
        self.kernel_code = _code("kernel", kernel, KERNELS)
        if not isinstance(record_momentum, (bool, np.bool_)):
            raise TypeError(f"record_momentum must be True or False; got {record_momentum!r}")
        self.record_momentum = bool(record_momentum)
        dt = check_dtype(dtype)
        mask = check_solid_mask(solid, shape)
        if kernel == "fused" and (dt != np.float64 or mask.any()):
            raise ValueError("kernel 'fused' takes float64 populations and no wall node in "
                             f"solid; got dtype {dt} and {int(mask.sum())} wall nodes "
                             "(use kernel='rows')")
        self.shape = tuple(int(n) for n in shape)
        self.tau = float(tau)
        self.periodic = periodic
        self.weighting = weighting
        self.operator = operator
        self.solid_fraction = solid_fraction
        self.subcells = int(subcells)
        self.remap_tolerance = float(remap_tolerance)
        self.kernel = kernel
        self.dtype = dt
        self.solid = mask
        nz, ny, nx = self.shape
        self.cov_index = np.full(self.shape, -1, dtype=np.int32)
        self._scratch = np.zeros((nz, 3, 15))
        self._scratch_f, self._scratch_m = step.make_row_scratch(nx, dt)
        self._operator_coefficients = step.operator_coefficients(operator, self.tau)
        self._consts_accel: tuple[float, float, float] | None = None
        self._consts = np.zeros(0)
        #: Dense per-node solid state on the grid (lattice units): sum of B (0 where
        #: uncovered), solid velocity, and ``sum_i Omega_i^s c_i`` of the last step.
        self.node_b = np.zeros(self.shape)
        self.node_us = np.zeros((3,) + self.shape)
        # the rows kernel writes it only when recording (50 MB at 128^3 otherwise unused)
        self.node_mom = np.zeros((3,) + (self.shape if self.record_momentum else (1, 1, 1)))
        self.row_cov = np.zeros((nz, ny), dtype=np.uint8)
        #: The footprints' x-row segments by row (:func:`lbm.imb.tables.build_row_segments`).
        self.row_seg_start = np.zeros(nz * ny + 1, dtype=np.int64)
        #: Cumulative seconds spent in footprint updates and in the per-node solid state.
        self.solid_fraction_time_s = 0.0
        self.solid_state_time_s = 0.0
        self.set_particles(np.zeros((0, 3)), np.zeros(0))

    @classmethod
    def from_solver(cls, solver: object, **kwargs: object) -> IMBCoupling:
        """Coupling for an :class:`lbm.solver.LBMSolver`: its shape, tau, periodic axes,
        wall mask and dtype; ``kwargs`` are the other keywords (weighting, ...).

        The solver must use the Strack & Cook forcing (Eq. 9), the one Eq. 14 carries.
        """
        for attr in ("shape", "tau", "periodic", "solid", "dtype"):
            if not hasattr(solver, attr):
                raise TypeError(f"solver must be an LBMSolver (has no {attr!r}); got "
                                f"{type(solver).__name__}")
        forcing = getattr(solver, "forcing", "strack_cook")
        if forcing != "strack_cook":
            raise ValueError("solver.forcing must be 'strack_cook' (Eq. 9, the forcing of "
                             f"Eq. 14) for the IMB step; got {forcing!r}")
        return cls(solver.shape, solver.tau, periodic=solver.periodic, solid=solver.solid,
                   dtype=solver.dtype, **kwargs)

    # -- particles ---------------------------------------------------------------------
    def set_particles(self, positions, radii, velocities=None, omegas=None,
                      ids=None) -> None:
        """Replace all particles (lattice units); allocates the entry slots.

        Parameters
        ----------
        positions : (n, 3) centres; wrapped into the domain on periodic axes.
        radii : (n,) radii, > 0; on a periodic axis ``ceil(2 r) + 1`` must not exceed its
            size (a footprint never meets its own periodic image).
        velocities, omegas : (n, 3), default zero.
        ids : (n,) unique ints naming the particles, default ``0 .. n-1``.
        """
        positions = _as_vectors("positions", positions, None)
        n = positions.shape[0]
        radii = np.ascontiguousarray(real_array("radii", radii, shape=(n,), positive=True))
        sizes = self.shape[::-1]
        for d, axis in enumerate("xyz"):
            if self.periodic[d] and n and footprint.footprint_width(radii.max()) > sizes[d]:
                raise ValueError(f"radii must satisfy ceil(2 r) + 1 <= n{axis} = {sizes[d]} "
                                 f"on the periodic {axis} axis; got r = {radii.max()}")
        velocities = np.zeros((n, 3)) if velocities is None else _as_vectors(
            "velocities", velocities, n)
        omegas = np.zeros((n, 3)) if omegas is None else _as_vectors("omegas", omegas, n)
        ids = np.arange(n) if ids is None else np.asarray(ids)
        if ids.shape != (n,) or not np.issubdtype(ids.dtype, np.integer):
            raise ValueError(f"ids must be {n} ints; got shape {ids.shape}, dtype {ids.dtype}")
        if np.unique(ids).size != n:
            raise ValueError("ids must be unique")
        self.ids = ids.astype(np.int64)
        self._id_row = {int(i): r for r, i in enumerate(self.ids)}
        self.radii = radii
        self.positions = self._wrap(positions)
        self.velocities = velocities.copy()
        self.omegas = omegas.copy()
        caps = np.array([footprint.footprint_capacity(r) for r in radii], dtype=np.int64)
        # slots laid out in the order the per-particle kernels visit the particles
        # (spatial_order), so that they stream the entry arrays instead of jumping from
        # slot to slot: force/torque 9.0 against 10.2 ms in particle order at 128^3 with
        # 35 % coverage (same process, medians of 11; the velocity refresh 23.0 against
        # 23.9 ms)
        slot_order = tables.spatial_order(self.positions)
        self._slot_order = slot_order
        self.offsets = np.zeros(n + 1, dtype=np.int64)
        ends = np.cumsum(caps[slot_order])
        self.offsets[slot_order] = ends - caps[slot_order]
        total = int(ends[-1]) if n else 0
        self.offsets[n] = total
        self.counts = np.zeros(n, dtype=np.int64)
        self.entry_node = np.zeros(total, dtype=np.int64)
        self.entry_eps = np.zeros(total)
        self.entry_b = np.zeros(total)
        self.entry_cov = np.zeros(total, dtype=np.int64)
        self.entry_owner = np.repeat(slot_order, caps[slot_order])
        self.entry_ijk = np.zeros((3, total), dtype=np.int32)
        self.cov_entry = np.zeros(total, dtype=np.int64)
        ncap = min(total, self.cov_index.size)
        self.cov_start = np.zeros(ncap + 1, dtype=np.int64)
        self.cov_cursor = np.zeros(ncap, dtype=np.int64)
        self.cov_node = np.zeros(ncap, dtype=np.int64)
        self.cov_bsum = np.zeros(ncap)
        self.cov_shared = np.zeros(ncap, dtype=np.int64)
        #: The shared nodes' entries, contiguous (:meth:`_build_shared_table`).
        self.sh_start = np.zeros(1, dtype=np.int64)
        self.sh_owner = np.zeros(0, dtype=np.int64)
        self.sh_b = np.zeros(0)
        self.sh_ijk = np.zeros((3, 0), dtype=np.int32)
        self.sh_node = np.zeros(0, dtype=np.int64)
        #: ``cov_us`` kept for the ``fused`` kernel (filled by :meth:`_update_state`).
        self._cov_us = np.zeros((3, ncap))
        self.n_shared = 0
        self.cov_mom = np.zeros((3, ncap))
        self.cov_index.fill(-1)
        self.node_b.fill(0.0)
        self.node_us.fill(0.0)
        self.row_cov.fill(0)
        self.n_cov = 0
        self.force = np.zeros((n, 3))
        self.torque = np.zeros((n, 3))
        # a sphere meets each of the side^2 rows of its box in one run, two where the
        # run wraps round a periodic x face; build_row_segments reports it if more
        side = np.array([footprint.footprint_width(r) for r in radii], dtype=np.int64)
        self._alloc_segments(int(2 * (side * side).sum()))
        self.n_seg = 0
        self.seg_b = np.zeros(total)
        self.part_seg_start = np.zeros(n + 1, dtype=np.int64)
        self._mapped = self.positions.copy()
        #: Order the per-particle kernels visit the particles in
        #: (:func:`lbm.imb.tables.spatial_order`).
        self._order = np.arange(n, dtype=np.int64)
        self._remap(np.arange(n, dtype=np.int64))

    def update_particles(self, positions, velocities, omegas) -> int:
        """New centres and velocities (lattice units, same order as :meth:`set_particles`).

        Once some centre has moved more than ``remap_tolerance`` since it was last mapped,
        re-maps every particle that moved more than :data:`REMAP_BATCH_FRACTION` of it
        (the others keep their footprints); returns how many were re-mapped.
        """
        n = self.ids.size
        positions = self._wrap(_as_vectors("positions", positions, n))
        self.velocities = _as_vectors("velocities", velocities, n)
        self.omegas = _as_vectors("omegas", omegas, n)
        self.positions = positions
        delta = positions - self._mapped
        for d, size in enumerate(self.shape[::-1]):
            if self.periodic[d]:
                delta[:, d] -= size * np.floor(delta[:, d] / size + 0.5)
        dist = np.sqrt((delta * delta).sum(axis=1))
        if n and dist.max() > self.remap_tolerance:
            moved = np.flatnonzero(dist > REMAP_BATCH_FRACTION * self.remap_tolerance)
            self._remap(moved.astype(np.int64))
            return int(moved.size)
        self._update_state(velocities_only=True)
        return 0

    def _wrap(self, positions: np.ndarray) -> np.ndarray:
        out = positions.copy()
        for d, size in enumerate(self.shape[::-1]):
            if self.periodic[d]:
                out[:, d] = np.mod(out[:, d], size)
        return out

    def _alloc_segments(self, capacity: int) -> None:
        self.seg_i0 = np.zeros(capacity, dtype=np.int32)
        self.seg_len = np.zeros(capacity, dtype=np.int32)
        self.seg_owner = np.zeros(capacity, dtype=np.int64)
        self.seg_e0 = np.zeros(capacity, dtype=np.int64)
        self.seg_b0 = np.zeros(capacity, dtype=np.int64)
        self.seg_slot = np.zeros(capacity, dtype=np.int64)
        self.part_ijk = np.zeros((3, capacity), dtype=np.int32)
        self.seg_sum = np.zeros((capacity, 5))

    def _build_segments(self) -> None:
        ny = self.shape[1]
        while True:
            by_row = (self.row_seg_start, self.seg_i0, self.seg_len, self.seg_owner,
                      self.seg_e0, self.seg_b0, self.seg_slot)
            n = tables.build_row_segments(self._slot_order, (self.offsets, self.counts),
                                          self.entry_ijk, ny, by_row,
                                          (self.part_seg_start, self.part_ijk))
            if n <= self.seg_len.size:
                self.n_seg = int(n)
                return
            self._alloc_segments(int(n))

    @property
    def _grid(self) -> tuple[int, int, int, bool, bool, bool]:
        """``(nx, ny, nz, px, py, pz)``, the grid bundle of the kernels."""
        nz, ny, nx = self.shape
        return (nx, ny, nz) + self.periodic

    def _cut_footprints(self, which: np.ndarray) -> None:
        """Trim the fresh footprints of the particles ``which`` before the tables are
        built from them: nothing here (every node is held); a slab of a lattice split over
        ranks keeps only its own planes (:class:`lbm.parallel_imb.SlabIMB`)."""

    def _remap(self, which: np.ndarray) -> None:
        _, ny, nx = self.shape
        t0 = time.perf_counter()
        if which.size:
            slots = (self.offsets, self.counts, self.entry_node, self.entry_eps)
            footprint.update_footprints(self.positions, self.radii, which, slots, self._grid,
                                        self.method_code, self.subcells)
            self._cut_footprints(which)
            footprint.entry_coordinates(which, self.offsets, self.counts, self.entry_node, nx,
                                        ny, self.entry_ijk)
            self._mapped[which] = self.positions[which]
            self._order = tables.spatial_order(self._mapped)
        table = (self.cov_index.reshape(-1), self.cov_node, self.cov_start, self.cov_entry,
                 self.cov_cursor, self.cov_shared)
        fields = (self.node_b.reshape(-1), self.row_cov.reshape(-1), self.node_us.reshape(3, -1))
        self.n_cov, self.n_shared = tables.build_covered(
            (self.offsets, self.counts, self.entry_node), self.entry_cov, table, self.n_cov,
            fields, nx)
        self._build_segments()
        self.solid_fraction_time_s += time.perf_counter() - t0
        self._update_state()

    def _build_shared_table(self) -> None:
        """The shared nodes' entries in contiguous arrays
        (:func:`lbm.imb.tables.build_shared_table`),
        regrown when a re-map shares more nodes or entries than they hold."""
        n = self.n_shared
        shared = self.cov_shared[:n]
        m = int((self.cov_start[shared + 1] - self.cov_start[shared]).sum()) if n else 0
        if self.sh_start.size < n + 1:
            self.sh_start = np.zeros(n + 1 + n // 2, dtype=np.int64)
            self.sh_ijk = np.zeros((3, n + n // 2), dtype=np.int32)
            self.sh_node = np.zeros(n + n // 2, dtype=np.int64)
        if self.sh_owner.size < m:
            self.sh_owner = np.zeros(m + m // 2, dtype=np.int64)
            self.sh_b = np.zeros(m + m // 2)
        entries = (self.entry_owner, self.entry_b, self.entry_ijk, self.entry_node)
        tables.build_shared_table(self.cov_shared, n, self.cov_start, self.cov_entry, entries,
                                  self._shared)

    @property
    def _shared(self) -> tuple[np.ndarray, ...]:
        """The shared nodes' entries ``(sh_start, sh_owner, sh_b, sh_ijk, sh_node)``."""
        return self.sh_start, self.sh_owner, self.sh_b, self.sh_ijk, self.sh_node

    def _update_state(self, velocities_only: bool = False) -> None:
        """Node B (:func:`lbm.imb.tables.node_weights`, unless ``velocities_only``: no
        footprint changed since the last call) and the solid velocity
        (:func:`lbm.imb.velocity.node_solid_velocity`)."""
        t0 = time.perf_counter()
        if not velocities_only:
            tables.node_weights(self._order, (self.offsets, self.counts, self.entry_node),
                                self.entry_cov, self.entry_eps,
                                (self.cov_start, self.cov_entry, self.cov_shared), self.tau,
                                self.weighting_code, self.n_shared,
                                (self.cov_bsum, self.entry_b, self.node_b.reshape(-1)))
            if self.kernel_code == 0:  # the rows kernel reads them
                tables.segment_weights(self.n_seg, self.seg_e0, self.seg_len, self.seg_b0,
                                       self.entry_b, self.seg_b)
            self._build_shared_table()
        segments = (self.row_seg_start, self.seg_i0, self.seg_len, self.seg_owner)
        velocity.node_solid_velocity(segments, (self.positions, self.velocities, self.omegas),
                                     self.periodic, self.n_shared, self._shared, self.node_us)
        if self.kernel_code == 1:  # the fused kernel reads u_s by covered index
            flat = self.node_us.reshape(3, -1)
            nodes = self.cov_node[:self.n_cov]
            for d in range(3):
                np.take(flat[d], nodes, out=self._cov_us[d, :self.n_cov])
        self.solid_state_time_s += time.perf_counter() - t0

    @property
    def cov_us(self) -> np.ndarray:
        """(3, n_cov) solid velocity at the covered nodes, in covered order (a copy of
        ``node_us`` there)."""
        return self.node_us.reshape(3, -1)[:, self.cov_node[:self.n_cov]]

    # -- stepping ----------------------------------------------------------------------
    def check_populations(self, f: np.ndarray, name: str = "f") -> None:
        """Raise unless ``f`` is C-contiguous, of :attr:`dtype` and shape (15, nz, ny, nx)."""
        if not isinstance(f, np.ndarray):
            raise TypeError(f"{name} must be a numpy array; got {type(f).__name__}")
        if (f.shape != (15,) + self.shape or f.dtype != self.dtype
                or not f.flags.c_contiguous):
            raise ValueError(f"{name} must be C-contiguous {self.dtype} of shape "
                             f"{(15,) + self.shape}; got {f.dtype} {f.shape}")

    def step(self, f_src: np.ndarray, f_dst: np.ndarray,
             accel: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        """Fused pull-stream + collide (Eq. 14) from ``f_src`` into ``f_dst``, then forces.

        Parameters
        ----------
        f_src, f_dst : (15, nz, ny, nx) of :attr:`dtype`, distinct buffers (swap them
            after).
        accel : body-force acceleration G of Eq. 9 (lattice units; momentum ``rho G``
            per node per step), applied with weight ``1 - sum B`` at covered nodes.
        """
        self.check_populations(f_src, "f_src")
        self.check_populations(f_dst, "f_dst")
        if f_src is f_dst or np.shares_memory(f_src, f_dst):
            raise ValueError("f_src and f_dst must be distinct buffers (pull scheme)")
        consts = self._constants(vector3("accel", accel))
        out = (self.force, self.torque)
        if self.kernel_code == 0:
            covered = (self.node_b, self.node_us, self.row_cov)
            segments = (self.row_seg_start, self.seg_i0, self.seg_len, self.seg_b0, self.seg_b,
                        self.seg_slot, self.seg_sum)
            step.stream_collide_imb_rows(f_src, f_dst, self.solid, consts,
                                         self._operator_coefficients, self.periodic, covered,
                                         segments, self.node_mom, self.record_momentum,
                                         (self._scratch_f, self._scratch_m))
            self.force[:] = 0.0
            self.torque[:] = 0.0
            force.segment_force_torque(self._slot_order, (self.part_seg_start, self.part_ijk),
                                       self.seg_sum, self.positions, self._grid, out)
        else:
            step.stream_collide_imb(f_src, f_dst, consts, self.operator_code, self.periodic,
                                    (self.cov_index, self.cov_bsum, self._cov_us),
                                    self.cov_mom, self._scratch)
            entries = (self.offsets, self.counts, self.entry_ijk, self.entry_cov, self.entry_b)
            force.particle_force_torque(self._order, entries, self.cov_mom, self.positions,
                                        self._grid, out)

    def _constants(self, accel: np.ndarray) -> np.ndarray:
        """The step's float64 :func:`lbm.kernels.kernel_constants` (tau, ``accel``, the
        Strack & Cook forcing of Eq. 9), rebuilt only when ``accel`` changes."""
        key = (float(accel[0]), float(accel[1]), float(accel[2]))
        if key != self._consts_accel:
            self._consts = kernel_constants(self.tau, key, "strack_cook", np.float64)
            self._consts_accel = key
        return self._consts

    def momentum_exchange(self) -> np.ndarray:
        """``sum_i Omega_i^s c_i`` (3, n_cov) of the last step at the covered nodes
        ``cov_node[:n_cov]`` (lattice units; allocates).  The ``rows`` kernel keeps it
        only when constructed with ``record_momentum=True``."""
        if self.kernel_code == 0:
            if not self.record_momentum:
                raise RuntimeError("momentum_exchange needs IMBCoupling(..., "
                                   "record_momentum=True) with the 'rows' kernel")
            return self.node_mom.reshape(3, -1)[:, self.cov_node[:self.n_cov]]
        return self.cov_mom[:, :self.n_cov].copy()

    # -- results -----------------------------------------------------------------------
    def interior_momentum(self, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(P (n, 3), L (n, 3)): momentum and angular momentum about the centre of the
        fluid each particle covers in ``f`` (``sum B c f`` over its entries, lattice
        units; :mod:`lbm.imb.interior`; allocates)."""
        from lbm.imb.interior import _C, interior_momentum

        self.check_populations(f)
        n = self.ids.size
        momentum = np.zeros((n, 3))
        angular = np.zeros((n, 3))
        nz, ny, nx = self.shape
        px, py, pz = self.periodic
        interior_momentum(f.reshape(f.shape[0], -1), _C,
                          (self.offsets, self.counts, self.entry_node, self.entry_b,
                           self.entry_ijk), self.positions, (nx, ny, nz, px, py, pz),
                          momentum, angular)
        return momentum, angular

    def force_of(self, particle_id: int) -> tuple[np.ndarray, np.ndarray]:
        """(force (3,), torque (3,)) of the last step on the particle ``particle_id``."""
        if int(particle_id) not in self._id_row:
            raise ValueError(f"particle_id {particle_id!r} is not one of the particles")
        r = self._id_row[int(particle_id)]
        return self.force[r].copy(), self.torque[r].copy()

    def forces_si(self, dx_m: float, dt_s: float,
                  density_kg_m3: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ids (n,), force (n, 3) N, torque (n, 3) N m) of the last step, in SI."""
        for name, v in (("dx_m", dx_m), ("dt_s", dt_s), ("density_kg_m3", density_kg_m3)):
            real(name, v, gt=0)
        return (self.ids.copy(), force.force_to_si(self.force, dx_m, dt_s, density_kg_m3),
                force.torque_to_si(self.torque, dx_m, dt_s, density_kg_m3))

    def solid_fraction_field(self) -> np.ndarray:
        """Dense (nz, ny, nx) sum of eps_d over particles (diagnostic, allocates)."""
        field = np.zeros(self.cov_index.size)
        for p in range(self.ids.size):
            s = self.offsets[p]
            e = s + self.counts[p]
            np.add.at(field, self.entry_node[s:e], self.entry_eps[s:e])
        return field.reshape(self.shape)

    def weight_field(self) -> np.ndarray:
        """Dense (nz, ny, nx) sum of B_d (clipped to 1) as used by Eq. 14 (allocates)."""
        field = np.zeros(self.cov_index.size)
        field[self.cov_node[:self.n_cov]] = self.cov_bsum[:self.n_cov]
        return field.reshape(self.shape)
