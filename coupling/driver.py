"""The coupled LBM-IMB-DEM-EM simulation (Leonardi et al. 2016, Secs. 2.1-2.4).

One coupled step of length ``dt_LBM = N dt_DEM`` (Derived.dem_substeps = N):

1. read the particle state (positions, velocities, angular velocities) from LIGGGHTS;
2. map it onto the lattice (IMB footprints, :class:`lbm.imb.IMBCoupling`) and advance the
   fluid one step with the IMB kernel (Eq. 14), which yields the hydrodynamic force and
   torque on every particle (Eqs. 20-21); with ``lattice.inner_fluid = "measured"``
   (default) the step's change of the momentum of the fluid inside each particle,
   ``(P_n - P_{n-1}) / dt`` with ``P = sum B c f`` over its covered nodes (and its
   angular counterpart for the torque), is added (:class:`coupling.forces.InnerFluid`);
3. evaluate the electromagnetic forces (Eqs. 22-24) every ``k`` DEM steps
   (Derived.em_interval, default N);
4. inject hydrodynamic + electromagnetic force (+ the buoyant weight under
   ``[gravity]``, :mod:`coupling.forces`) and torque into LIGGGHTS as per-atom external
   forces (``fix couple/lb/onetoone``, exact impulse) and run the DEM substeps.
   A DEM-only scene runs the steps up to its next record, checkpoint or EM update as one
   LIGGGHTS ``run N`` (:mod:`coupling.dem_only`);
5. record, and end the run early if a ``[run.stop_when]`` condition or the
   ``stop_when`` callable says so (:mod:`coupling.stopping`).

Only the parts a scene needs are built: no lattice without a fluid, no IMB without
particles, no EM object without a charge and a field (or Coulomb/Biot-Savart between
charges), no magnetic term when B = 0.  :attr:`RunSummary.active_parts` lists them and
:attr:`RunSummary.timings_s` the time each took (:mod:`coupling.run_summary`).

Stability: the scene validation (:mod:`coupling.scene`) already refuses unstable input
(tau, lattice Mach from the oscillating-sphere estimate, DEM step vs Rayleigh time);
during the run the fluid (NaN, negative density, Mach) and the particles (NaN, lattice
Mach of their speed, leaving the domain) are checked every ``health_interval`` steps; a
failure stops the run with its step number, writes the last good state to
``last_good_state.npz`` and marks the HDF5 file ``stopped``.

Lifecycle: checkpoints, resume, SIGINT/SIGTERM and LIGGGHTS' ``exit()`` are described in
:mod:`coupling.checkpointing` and :mod:`coupling.lifecycle`; the run's status values in
:mod:`coupling.run_summary`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Self

import numpy as np

from coupling import checkpointing
from coupling.forces import periodic_weight_balance_m_s2
from coupling.particles import (
    ParticleSet,
    insert_spheres,
    particle_properties,
    scene_particles,
    set_initial_motion,
)
from coupling.run_summary import (  # RunInterrupted: importable from here too
    RunInterrupted,  # noqa: F401
    RunSummary,
    SimulationError,
    summarize,
)
from coupling.scene import (
    BoxDomain,
    FractureDomain,
    Scene,
    SceneCost,
    SceneError,
    estimate_cost,
    lattice_mach,
    mach_problem,
    memory_problem,
    neighbor_skin_m,
    particle_speed_estimate,
    startup_mach,
    startup_speed_estimate,
)
from lbm.arguments import integer

__all__ = ["PARTS", "CoupledSimulation", "ParticleSet", "RunSummary", "SimulationError",
           "scene_particles"]

#: Part names used in the run summary and the coupled benchmark.
PARTS = ("lbm", "imb_map", "imb_force", "em", "dem", "output", "health")

_WEIGHTING_NAMES = {"eps": "epsilon", "noble_torczynski": "noble_torczynski"}
#: Particle count from which their insertion into LIGGGHTS shows a progress bar (2e4
#: took about 3 s on the loaded 2-core machine).
_BAR_PARTICLES = 20_000


class CoupledSimulation:
    """Build the parts a scene needs and run it.

    Parameters
    ----------
    scene : a validated :class:`coupling.scene.Scene`.
    out_dir : folder for ``results.h5``, checkpoints and VTK files (created).
    scene_toml : the scene's TOML text, stored in the HDF5 file.
    base_dir : folder that relative paths in the scene are taken from.
    progress : show a progress bar (tqdm) on stderr.
    health_interval : coupled steps between health checks (>= 1).
    overwrite : replace an existing ``results.h5``.
    stop_when : a callable ``stop_when(sim) -> str | None`` called after every coupled
        step (with ``sim.step`` done and recorded); a non-empty string ends the run with
        the status ``"condition met: <string> at step N"``, as ``[run.stop_when]`` does
        (:meth:`stop_reason`).
    """

    def __init__(self, scene: Scene, out_dir: str | Path, *, scene_toml: str | None = None,
                 base_dir: str | Path | None = None, progress: bool = True,
                 health_interval: int = 50, overwrite: bool = True,
                 stop_when: Callable[[CoupledSimulation], str | None] | None = None) -> None:
        if not isinstance(scene, Scene):
            raise TypeError(f"scene must be a coupling.scene.Scene, got {type(scene).__name__}")
        health_interval = integer("health_interval", health_interval, ge=1)
        if stop_when is not None and not callable(stop_when):
            raise TypeError(f"stop_when must be a callable (sim) -> str | None, got "
                            f"{type(stop_when).__name__}")
        self.stop_when = stop_when
        self.scene = scene
        self.out_dir = Path(out_dir)
        self.scene_toml = scene_toml
        self.base_dir = Path(base_dir) if base_dir is not None else None
        self.progress = bool(progress)
        self.health_interval = health_interval
        self.overwrite = bool(overwrite)
        self._check_supported()  # before packing: refuse unsupported scenes before any work
        self.cost = self._check_memory()
        self.particles = scene_particles(scene, self.base_dir, self.out_dir,
                                         progress=self.progress)
        #: Fluid acceleration [m/s^2] balancing the particles' weight on periodic axes.
        self._weight_balance = periodic_weight_balance_m_s2(scene, self.particles)
        self._speed_estimate_m_s = self._loaded_speed_estimate()
        self._check_loaded_mach()
        d = scene.derived
        self.n_steps = d.n_steps
        self.step_dt_s = d.step_dt_s
        self.substeps = d.dem_substeps
        self.em_interval = d.em_interval
        self.timings = dict.fromkeys(PARTS, 0.0)
        self.active_parts: list[str] = []
        self.step = 0
        self.dem: Any = None
        self.fluid: Any = None
        self.imb: Any = None
        self.em: Any = None
        self.units: Any = None
        self._g_lattice = np.zeros(3)
        self._em_force = np.zeros((self.particles.n, 3))
        self._em_force_time = -math.inf
        self._hydro_force = np.zeros((self.particles.n, 3))
        self._hydro_torque = np.zeros((self.particles.n, 3))
        self._walls: Any = None  # DEM-only: coupling.dem_only.WallRecorder
        #: Buoyant weight (rho_p - rho_f) V g [N] of each particle with a fluid (the
        #: DEM-only weight m g is LIGGGHTS' ``fix gravity``).
        self._gravity_force = np.zeros((self.particles.n, 3))
        #: The inner-fluid correction (``lattice.inner_fluid = "measured"``,
        #: :class:`coupling.forces.InnerFluid`).
        self._inner: Any = None
        self._last_good: dict[str, Any] | None = None
        #: The buffer the first fluid step after a good health check writes into instead
        #: of the one holding the good state (:meth:`_remember_good`).
        self._spare_f: np.ndarray | None = None
        #: Deck variables that make LIGGGHTS read a restart file (:meth:`restore`).
        self._restart_variables: dict[str, Any] = {}
        self._resumed_from: int | None = None
        self._checkpoint_step: int | None = None
        self._checkpoints: list[dict[str, float]] = []

    # ------------------------------------------------------------------ checks
    def _check_supported(self) -> None:
        """Refuse scenes this driver cannot run yet, before any part is built."""
        s = self.scene
        problems = []
        if isinstance(s.domain, BoxDomain):
            pass  # box.in takes any cuboid
        elif isinstance(s.domain, FractureDomain):
            if len(s.particles) and len({pt.material for pt in s.particles}) > 1:
                problems.append("particles[*].material: fracture_run.in takes one particle "
                                "material")
        else:
            problems.append(f"domain: unknown domain type {type(s.domain).__name__}")
        if problems:
            raise ValueError("scene not supported: " + "; ".join(problems))

    def _check_memory(self) -> SceneCost:
        """The scene's cost (:func:`coupling.scene.estimate_cost`), refused before anything
        is packed or allocated when its memory does not fit in what is available."""
        cost = estimate_cost(self.scene, base_dir=self.base_dir)
        problem = memory_problem(cost)
        if problem is not None:
            raise ValueError(f"scene too large for this machine: {problem}")
        return cost

    def _check_loaded_mach(self) -> None:
        """The scene's Mach pre-flight (``lattice.mach_limit``) for the particles actually
        loaded, before anything is built: a packing read from ``packing.state_path`` has
        no diameter in the scene file, so the scene could not estimate its speed."""
        s = self.scene
        dt = s.derived.lbm_dt_s
        if not (s.fluid.enabled and s.lattice is not None and dt is not None
                and self.particles.n):
            return
        p = self.particles
        speeds = np.sqrt((p.velocities_m_s ** 2).sum(axis=1))
        peak = startup_speed_estimate(self.scene, zip(
            p.diameters_m.tolist(), p.densities_kg_m3.tolist(), p.charges_c.tolist(),
            speeds.tolist(), strict=True))
        mach, factor = startup_mach(s, peak, float(p.diameters_m.min()), dt, s.lattice.dx_m)
        problem = mach_problem(peak, mach, s.lattice.mach_limit, factor)
        if problem is not None:
            raise SceneError([("lattice.mach_limit", problem + " (particles as loaded)")])

    # ------------------------------------------------------------------ build
    def build(self) -> None:
        """Create the DEM engine, lattice, IMB and EM objects the scene needs."""
        s = self.scene
        if self.particles.n:
            self._build_dem()
            self.active_parts.append("dem")
        if s.fluid.enabled:
            self._build_fluid()
            self.active_parts.append("lbm")
            if any(s.body_force.acceleration_m_s2) or self._weight_balance.any():
                self.active_parts.append("body_force")
            if self.particles.n:
                self._build_imb()
                self.active_parts.append("imb")
        if self.particles.n:
            self._build_em()
            self._build_gravity()
            self.active_parts.append("walls")
        # allocate (and fault in) the last-good-state buffer now, not in the first timed
        # step of run(): its page faults varied by ~40 ms between runs of fracture_35
        self._remember_good()

    def _build_dem(self) -> None:
        from coupling.liggghts import BOX_WALLS
        from coupling.materials import contact_pair
        from liggghts_inputs import deck_path

        s = self.scene
        p = self.particles
        mat = s.materials[p.material]
        wall = s.materials[s.domain.wall_material]
        dem = self._open_dem()
        skin = self._neighbor_skin_m()
        variables = {
            "youngs_modulus_pa": mat.youngs_modulus_pa, "poisson_ratio": mat.poisson_ratio,
            "restitution": mat.restitution, "friction": mat.friction,
            "wall_youngs_modulus_pa": wall.youngs_modulus_pa,
            "wall_poisson_ratio": wall.poisson_ratio,
            "timestep_s": s.derived.dem_dt_s, "skin_m": skin, "gravity_m_s2": 0.0,
            **self._restart_variables,
        }
        variables["wall_restitution"], variables["wall_friction"] = contact_pair(mat, wall)
        if isinstance(s.domain, FractureDomain):
            self._build_fracture_dem(dem, skin)
            self.dem = dem
            return
        if isinstance(s.domain, BoxDomain):
            lx, ly, lz = s.domain.size_m
            variables.update(box_x_m=lx, box_y_m=ly, box_z_m=lz)
            # box.in always defines its lattice-fill region `inner`; keep it non-empty
            variables["inner_margin_m"] = 0.25 * min(lx, ly, lz)
            periodic = s.domain.periodic
            for axis, per in zip("xyz", periodic, strict=True):
                variables[f"walls_{axis}"] = 0 if per else 1
            dem.file(deck_path("box.in"), variables)
            walls = [w for w in BOX_WALLS if w in s.domain.wall_names]
            chunk = self._dem_chunks()[0] if s.fluid.enabled else None
            dem.declare_walls(plane=walls, chunk_steps=chunk)
        else:  # pragma: no cover - guarded by _check_supported
            raise TypeError(f"domain: no DEM deck for {type(s.domain).__name__}")
        self.dem = dem
        if not self._restart_variables:  # else the atoms came from the restart file
            insert_spheres(dem, p, periodic, progress=self.progress)
            set_initial_motion(dem, p)

    def _open_dem(self) -> Any:
        """The LIGGGHTS instance, its log in the run folder (one process; over MPI ranks
        :class:`coupling.mpi_run.MpiCoupledSimulation` opens it over the communicator)."""
        from coupling.liggghts import Liggghts

        self.out_dir.mkdir(parents=True, exist_ok=True)
        return Liggghts(log_path=self.out_dir / "liggghts.log")

    def _loaded_speed_estimate(self) -> float:
        """:func:`coupling.scene.particle_speed_estimate` [m/s] of the particles actually
        loaded (a packing read from a state file is known only here)."""
        p = self.particles
        speeds = np.sqrt((p.velocities_m_s ** 2).sum(axis=1))
        if p.omegas_rad_s is not None:  # the fastest surface point, |v| + |omega| r
            speeds = speeds + 0.5 * p.diameters_m * np.sqrt((p.omegas_rad_s ** 2).sum(axis=1))
        return particle_speed_estimate(self.scene, zip(
            p.diameters_m.tolist(), p.densities_kg_m3.tolist(), p.charges_c.tolist(),
            speeds.tolist(), strict=True))

    def _neighbor_skin_m(self) -> float:
        """LIGGGHTS neighbour skin [m] (:func:`coupling.scene.neighbor_skin_m`) from the
        speed estimate of the loaded particles."""
        return neighbor_skin_m(float(self.particles.diameters_m.min()),
                               self._speed_estimate_m_s, self.scene.derived.dem_dt_s)

    def _build_fracture_dem(self, dem: Any, skin_m: float) -> None:
        """DEM of a fracture scene: ``fracture_run.in`` with the walls' STL meshes written
        into the run folder, mesh walls ``lower``/``upper``, the particles inserted."""
        from coupling.scene.fracture import fracture_run_variables
        from liggghts_inputs import deck_path

        geometry = self.scene.domain.geometry
        lower, upper = geometry.write_stl(self.out_dir)
        dem.file(deck_path("fracture_run.in"),
                 {**fracture_run_variables(self.scene, lower, upper, skin_m),
                  **self._restart_variables})
        dem.declare_walls(mesh=("lower", "upper"))
        if self._restart_variables:  # the atoms came from the restart file
            return
        p = self.particles
        insert_spheres(dem, p, self.scene.domain.periodic, progress=self.progress)
        set_initial_motion(dem, p)

    def _lattice_origin(self) -> np.ndarray:
        """SI position [m] of the lattice frame's corner: node (k, j, i) sits at
        ``origin + ((i, j, k) + 1/2) dx`` (0 for a box; below the lower wall in a slot)."""
        s = self.scene
        if isinstance(s.domain, FractureDomain) and s.lattice is not None:
            from coupling.fracture import lattice_frame

            _, origin = lattice_frame(s.domain.geometry, s.lattice.dx_m, solid_layers=1)
            return np.asarray(origin, dtype=float)
        return np.zeros(3)

    def _outside(self, pos: np.ndarray) -> str | None:
        """Why a particle left the domain (first one found), or None."""
        s = self.scene
        r = 0.5 * self.particles.diameters_m
        if isinstance(s.domain, FractureDomain):
            g = s.domain.geometry
            below = pos[:, 2] < g.lower_wall_z(pos[:, 0], pos[:, 1])
            above = pos[:, 2] > g.upper_wall_z(pos[:, 0], pos[:, 1])
            bad = np.flatnonzero(below | above)
            if bad.size:
                i = int(bad[0])
                side = "lower" if below[i] else "upper"
                return f"particles: id {i + 1} crossed the {side} wall at {pos[i].tolist()} m"
            return None
        ext = np.asarray(s.domain.extent_m)
        per = np.asarray(s.domain.periodic)
        outside = (~per) & ((pos < -r[:, None]) | (pos > ext + r[:, None]))
        if outside.any():
            i = int(np.flatnonzero(outside.any(axis=1))[0])
            return f"particles: id {i + 1} left the domain at {pos[i].tolist()} m"
        return None

    def _build_fluid(self) -> None:
        from lbm.units import LatticeUnits

        s = self.scene
        d = s.derived
        lat = s.lattice
        units = LatticeUnits(lat.dx_m, d.lbm_dt_s, s.fluid.density_kg_m3)
        nx, ny, nz = d.nodes
        accel = np.asarray(s.body_force.acceleration_m_s2) + self._weight_balance
        g = np.asarray(units.to_lattice(accel, "acceleration"), dtype=float)
        self._origin_m = self._lattice_origin()
        solid = self._fracture_mask() if isinstance(s.domain, FractureDomain) else None
        self.fluid = self._make_fluid((nz, ny, nx), g, solid)
        self.units = units
        self._g_lattice = g

    def _make_fluid(self, shape: tuple[int, int, int], g: np.ndarray,
                    solid: np.ndarray | None) -> Any:
        """The lattice of :meth:`_build_fluid`: an :class:`lbm.solver.LBMSolver` of
        ``shape`` (nz, ny, nx), body force ``g`` (lattice units) and wall mask ``solid``."""
        from lbm.solver import LBMSolver

        s = self.scene
        lat = s.lattice
        return LBMSolver(shape, s.derived.tau, periodic=s.domain.periodic, solid=solid,
                         body_force=tuple(g), dtype=np.dtype(lat.precision),
                         mach_limit=lat.mach_limit)

    def _fracture_mask(self) -> np.ndarray:
        """Voxel mask of the rock, bool (nz, ny, nx), True = solid (:func:`solid_mask`: node
        centres below the lower or above the upper wall, one solid layer at least each side,
        lattice origin :meth:`_lattice_origin`)."""
        from coupling.fracture import solid_mask

        s = self.scene
        mask = solid_mask(s.domain.geometry, s.lattice.dx_m, solid_layers=1)
        nx, ny, nz = s.derived.nodes
        if mask.shape != (nz, ny, nx):  # pragma: no cover - same lattice_frame as the scene
            raise RuntimeError(f"fracture mask shape {mask.shape} differs from the scene's "
                               f"nodes (nz, ny, nx) = {(nz, ny, nx)}")
        return mask

    def _build_imb(self) -> None:
        from lbm.imb import IMBCoupling

        s = self.scene
        lat = s.lattice
        dx = lat.dx_m
        self.imb = IMBCoupling(self.fluid.shape, self.fluid.tau, periodic=s.domain.periodic,
                               weighting=_WEIGHTING_NAMES[lat.imb_weighting],
                               operator=lat.solid_operator, solid_fraction="subcell",
                               subcells=lat.subcell_resolution, solid=self.fluid.solid,
                               dtype=self.fluid.dtype, remap_tolerance=lat.remap_tolerance)
        pos, vel, om = self._dem_state()
        self.imb.set_particles((pos - self._origin_m) / dx,
                               0.5 * self.particles.diameters_m / dx,
                               vel * self.units.dt_s / dx, om * self.units.dt_s,
                               ids=np.arange(1, self.particles.n + 1))
        if lat.inner_fluid == "measured":
            from coupling.forces import InnerFluid

            self._inner = InnerFluid(self.imb, self.fluid.f)

    def _build_em(self) -> None:
        from coupling.em import ElectromagneticForces, UniformField

        s = self.scene
        q = self.particles.charges_c
        if not np.any(q):
            return
        e = b = None
        if s.electric is not None and any(s.electric.amplitude_n_c):
            e = UniformField(s.electric.amplitude_n_c, s.electric.frequency_hz,
                             s.electric.phase_rad)
        if s.magnetic is not None and any(s.magnetic.amplitude_t):
            b = UniformField(s.magnetic.amplitude_t, s.magnetic.frequency_hz,
                             s.magnetic.phase_rad)
        cutoff = s.coulomb.cutoff_m if s.coulomb.cutoff_m is not None else math.inf
        em = ElectromagneticForces(
            electric_field=e, magnetic_field=b, coulomb=s.coulomb.enabled,
            biot_savart=s.biot_savart.enabled,
            coulomb_constant_n_m2_c2=s.coulomb.k_n_m2_c2, periodic=s.domain.periodic,
            box_length_m=s.domain.extent_m, cutoff_m=cutoff)
        terms = em.active_terms(q)
        if terms:
            self.em = em
            self.active_parts.extend(terms)

    def _build_gravity(self) -> None:
        """``[gravity]`` (:mod:`coupling.forces`): with a fluid the buoyant weight of each
        particle joins its external force; without one LIGGGHTS applies ``m g``."""
        s = self.scene
        if s.gravity is None:
            return
        if s.fluid.enabled:
            from coupling.forces import buoyant_weight_n

            self._gravity_force = buoyant_weight_n(s, self.particles)
        else:
            self.dem.set_gravity(s.gravity.acceleration_m_s2)
        self.active_parts.append("gravity")

    # ------------------------------------------------------------------ state access
    def _dem_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        dem = self.dem
        return dem.positions_by_id(), dem.velocities_by_id(), dem.omega_by_id()

    # ------------------------------------------------------------------ the step
    def _timed(self, part: str, fn: Callable[..., Any], *args: Any) -> Any:
        t0 = time.perf_counter()
        out = fn(*args)
        self.timings[part] += time.perf_counter() - t0
        return out

    def _em_forces(self, t_s: float) -> np.ndarray:
        if self.em is None:
            return self._em_force
        pos, vel, _ = self._dem_state()
        t0 = time.perf_counter()
        self.em.compute(pos, vel, self.particles.charges_c, 0.5 * self.particles.diameters_m,
                        t_s, out=self._em_force)
        self.timings["em"] += time.perf_counter() - t0
        self._em_force_time = t_s
        return self._em_force

    def _fluid_step(self) -> None:
        """Steps 1-2: map particles, advance the fluid with IMB, hydrodynamic forces."""
        fl = self.fluid
        if self.imb is None:
            t0 = time.perf_counter()
            fl.step(1)
            self._keep_good_buffer()
            self.timings["lbm"] += time.perf_counter() - t0
            return
        dx = self.units.dx_m
        dt = self.units.dt_s
        t0 = time.perf_counter()
        pos, vel, om = self._dem_state()
        self.imb.update_particles((pos - self._origin_m) / dx, vel * (dt / dx), om * dt)
        t1 = time.perf_counter()
        self.imb.step(fl.f, fl.f_next, self._g_lattice)
        fl.swap()
        self._keep_good_buffer()
        t2 = time.perf_counter()
        _, self._hydro_force, self._hydro_torque = self.imb.forces_si(
            dx, dt, self.units.rho_kg_m3)
        if self._inner is not None:
            force, torque = self._inner.correction(fl.f, dx, dt, self.units.rho_kg_m3)
            self._hydro_force += force
            self._hydro_torque += torque
        t3 = time.perf_counter()
        self.timings["imb_map"] += t1 - t0
        self.timings["lbm"] += t2 - t1
        self.timings["imb_force"] += t3 - t2

    def _dem_chunks(self) -> list[int]:
        """DEM step counts of the chunks of one coupled step (EM re-evaluated per chunk)."""
        n, k = self.substeps, self.em_interval
        if not self.scene.fluid.enabled:
            return [1]
        if k >= n:
            return [n]
        return [k] * (n // k)

    def _pass_steps(self) -> int:
        """Steps of the next loop pass: 1, DEM-only :func:`coupling.dem_only.pass_steps`."""
        if self.scene.fluid.enabled:
            return 1
        from coupling.dem_only import pass_steps

        em = self.em_interval if self.em is not None else None
        return pass_steps(self.step, self.n_steps, self.scene.output, em)

    def _dem_step(self, t_start: float, steps: int = 1) -> dict[str, np.ndarray]:
        """Steps 3-4: EM forces, injection, DEM substeps; returns the walls' mean forces."""
        if not self.scene.fluid.enabled:
            return self._dem_only_steps(steps)
        dem = self.dem
        dt_dem = self.scene.derived.dem_dt_s
        chunks = self._dem_chunks()
        walls = dem.walls
        wall_sum = {w: np.zeros(3) for w in walls}
        t = t_start
        every = max(1, self.em_interval // self.substeps)
        for nsub in chunks:
            refresh = self.em_interval <= self.substeps or self.step % every == 0
            force = self._em_forces(t) if refresh else self._em_force
            t0 = time.perf_counter()
            dem.set_external(self._hydro_force + force + self._gravity_force,
                             self._hydro_torque)
            dem.run(nsub, walls="mean")
            self.timings["dem"] += time.perf_counter() - t0
            for w in walls:
                wall_sum[w] += nsub * dem.wall_force_mean(w)
            t += nsub * dt_dem
        total = sum(chunks)
        return {w: v / total for w, v in wall_sum.items()}

    def _dem_only_steps(self, steps: int) -> dict[str, np.ndarray]:
        """``steps`` DEM steps as one run (:mod:`coupling.dem_only`); the walls to record."""
        if self.em is not None and (self.step % self.em_interval == 0
                                    or self._em_force_time == -math.inf):
            force = self._em_forces(self.step * self.step_dt_s)
            self._timed("dem", self.dem.set_external, force, self._hydro_torque)
        if self._walls is None:
            from coupling.dem_only import WallRecorder

            self._walls = WallRecorder(self.dem)
        record = (self.step + steps) % self.scene.output.particles_interval == 0
        return self._timed("dem", self._walls.run, steps, record)

    # ------------------------------------------------------------------ health
    def _health(self) -> str | None:
        """Return a reason if the state went bad, else None."""
        if self.fluid is not None:
            from lbm.solver import LBMHealthError

            try:
                self.fluid.check_health(self.step)
            except LBMHealthError as exc:
                return f"fluid: {exc}"
        if self.dem is not None and self.particles.n:
            pos, vel, _ = self._dem_state()
            if not (np.isfinite(pos).all() and np.isfinite(vel).all()):
                return "particles: non-finite position or velocity"
            outside = self._outside(pos)
            if outside is not None:
                return outside
            if self.fluid is not None:
                speed = float(np.sqrt((vel * vel).sum(axis=1)).max())
                mach = lattice_mach(speed, self.units.dt_s, self.units.dx_m)
                limit = self.scene.lattice.mach_limit
                if mach > limit:
                    return (f"particles: speed {speed:.4g} m/s is lattice Mach {mach:.3g} > "
                            f"mach_limit {limit:g}; use a smaller dt or a weaker forcing")
        return None

    def stop_reason(self) -> str | None:
        """Why the run should end now: a ``[run.stop_when]`` condition
        (:func:`coupling.stopping.stop_reason`), then the ``stop_when`` callable; or
        None."""
        if self.scene.run.stop_when is not None and self.dem is not None and self.particles.n:
            from coupling.stopping import stop_reason

            pos, vel, _ = self._dem_state()
            reason = stop_reason(self.scene, self.step * self.step_dt_s, pos, vel,
                                 0.5 * self.particles.diameters_m)
            if reason is not None:
                return reason
        if self.stop_when is not None:
            reason = self.stop_when(self)
            if reason:
                return str(reason)
        return None

    def _keep_good_buffer(self) -> None:
        """After the first fluid step since a good health check: the buffer the next step
        would write into holds the good state, so give the fluid the spare one instead."""
        if self._spare_f is not None:
            self.fluid.f_next = self._spare_f
            self._spare_f = None

    def _remember_good(self) -> None:
        """Keep the current state as the last good one (written as the checkpoint if the
        run stops).

        The fluid populations are not copied: the good state stays in the buffer that
        holds it, and the next fluid step's swap is followed by handing the fluid a spare
        buffer to write into (:meth:`_keep_good_buffer`), the previous good one.  Three
        population buffers rotate, as many as the copy needed; the 35 MB copy of the
        fracture scene cost 3-4 ms per health check.
        """
        state: dict[str, Any] = {"step": self.step}
        if self.fluid is not None:
            from lbm.solver import aligned_empty

            cur = self.fluid.f
            old = (self._last_good or {}).get("f")
            if old is not cur:  # else no step since the last call: the spare is pending
                reusable = (old is not None and old.shape == cur.shape
                            and old.dtype == cur.dtype)
                self._spare_f = old if reusable else aligned_empty(cur.shape, cur.dtype)
            state["f"] = cur
        if self.dem is not None and self.particles.n:
            pos, vel, om = self._dem_state()
            state.update(positions_m=pos, velocities_m_s=vel, omega_rad_s=om)
        if self._inner is not None:
            state.update(self._inner.state())
        self._last_good = state

    def restore(self, checkpoint: str | Path) -> int:
        """Resume from a run folder (or its ``checkpoint.npz``) before :meth:`build`
        (:func:`coupling.checkpointing.resume`); returns the checkpoint's step."""
        checkpointing.resume(self, checkpoint)
        self._resumed_from = self._checkpoint_step = self.step
        return self.step

    # ------------------------------------------------------------------ outputs
    def _open_outputs(self) -> Any:
        from coupling.output import H5Writer

        s = self.scene
        self.out_dir.mkdir(parents=True, exist_ok=True)
        path = self.out_dir / "results.h5"
        if self._resumed_from is not None:
            return H5Writer.resume(path, self.step, scene=s, scene_toml=self.scene_toml,
                                   expect_last=checkpointing.expected_records(self))
        shape = self.fluid.shape if (self.fluid is not None and s.output.fields_interval) \
            else None
        walls = list(self.dem.walls) if self.dem is not None else []
        return H5Writer(path, scene=s, scene_toml=self.scene_toml, n_particles=self.particles.n,
                        wall_names=walls, field_shape=shape, overwrite=self.overwrite,
                        spin=True, particle_properties=particle_properties(self.particles))

    def _record(self, h5: Any, vtk: Any, walls: dict[str, np.ndarray]) -> None:
        s = self.scene
        t = self.step * self.step_dt_s
        t0 = time.perf_counter()
        if walls:
            h5.append_walls(self.step, t, walls)
        if self.particles.n and self.step % s.output.particles_interval == 0:
            pos, vel, om = self._dem_state()
            ids = np.arange(1, self.particles.n + 1)
            h5.append_particles(self.step, t, ids, pos, vel, self._hydro_force,
                                self._em_force, omega_rad_s=om,
                                hydro_torque_n_m=self._hydro_torque)
            if vtk is not None:
                vtk.write_particles(self.step, t, pos, 0.5 * self.particles.diameters_m, ids,
                                    vel, self._hydro_force + self._em_force,
                                    point_data={"omega_rad_s": om,
                                                "charge_c": self.particles.charges_c,
                                                "density_kg_m3": self.particles.densities_kg_m3})
        fi = s.output.fields_interval
        if self.fluid is not None and fi and self.step % fi == 0:
            rho_si, u_si = self.fluid_fields_si()
            h5.append_fields(self.step, t, rho_si, u_si)
            if vtk is not None:
                vtk.write_fluid(self.step, t, rho_si, u_si)
        self.timings["output"] += time.perf_counter() - t0

    def fluid_fields_si(self) -> tuple[np.ndarray, np.ndarray]:
        """Fluid density [kg/m^3] (nz, ny, nx) and velocity [m/s] (3, nz, ny, nx)."""
        u = self.units
        rho = self.fluid.density() * u.rho_kg_m3
        vel = self.fluid.velocity() * (u.dx_m / u.dt_s)
        return rho, vel

    # ------------------------------------------------------------------ run
    def run(self, *, resume_from: str | Path | None = None) -> RunSummary:
        """Build (if needed), step to the scene's duration, write outputs; return the summary.

        ``resume_from``: a run folder or its ``checkpoint.npz`` to continue (:meth:`restore`).
        SIGINT and SIGTERM stop the run at the end of the coupled step under way
        (:class:`coupling.lifecycle.DeferredStop`); checkpoints follow
        :class:`coupling.checkpointing.CheckpointSchedule`; a LIGGGHTS ``ERROR`` that ends
        the process still marks the HDF5 file and ``summary.json`` ``failed``
        (:func:`coupling.lifecycle.on_process_exit`).

        Raises
        ------
        SimulationError
            The state went bad; the HDF5 file is marked stopped, the last good state
            written to ``last_good_state.npz``.
        RunInterrupted
            SIGINT or SIGTERM, with a checkpoint of the step reached; the HDF5 file and
            ``summary.json`` say ``interrupted: <signal> at step N``.
        coupling.checkpointing.ResumeError
            ``resume_from`` cannot be resumed (see :meth:`restore`).
        """
        from coupling.run_loop import run_simulation

        return run_simulation(self, resume_from)

    def _coupled_step(self, h5: Any, vtk: Any) -> int:
        """One loop pass: fluid, DEM, health check (on crossing a multiple of
        ``health_interval``), records; returns the coupled steps it advanced (1 with a
        fluid, the DEM-only pass length otherwise, :meth:`_pass_steps`)."""
        t_now = self.step * self.step_dt_s
        steps = self._pass_steps()
        if self.fluid is not None:
            self._fluid_step()
        walls: dict[str, np.ndarray] = {}
        if self.dem is not None:
            walls = self._dem_step(t_now, steps)
            if self.dem.natoms != self.particles.n:
                self.step += steps
                raise self._stop(
                    f"particles: LIGGGHTS lost {self.particles.n - self.dem.natoms} of "
                    f"{self.particles.n} atoms (a particle left the box through a "
                    "wall within one DEM step); weaken the forcing or use a smaller "
                    "DEM time step", h5)
        self.step += steps
        hi = self.health_interval
        if self.step // hi != (self.step - steps) // hi or self.step == self.n_steps:
            t0 = time.perf_counter()
            reason = self._health()
            if reason is None:
                self._remember_good()
            self.timings["health"] += time.perf_counter() - t0
            if reason is not None:
                raise self._stop(reason, h5)
        self._record(h5, vtk, walls)
        return steps

    def _stop(self, reason: str, h5: Any) -> SimulationError:
        """Mark the run stopped for ``reason`` and write its last good state
        (:func:`coupling.checkpointing.stop_error`); returns the error to raise."""
        return checkpointing.stop_error(self, reason, h5)

    def _summary(self, status: str, wall: float, h5: Any) -> RunSummary:
        """The run's :class:`RunSummary`, written to ``summary.json`` (and the thread
        count and threading layer to the HDF5 attributes while it is open)."""
        return summarize(self, status, wall, h5)

    def close(self) -> None:
        """Close the LIGGGHTS instance (idempotent)."""
        if self.dem is not None:
            self.dem.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

