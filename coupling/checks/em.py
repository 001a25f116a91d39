"""Point-charge validations of the electromagnetic forces (``emlbdem validate em``).

Three textbook cases (their formulas in :mod:`lbm.analytic`; the seed paper's Sec. 3
validation), DEM-only (no fluid, no contact), the motion integrated by the product's DEM
engine (LIGGGHTS, velocity Verlet) with the forces of :class:`coupling.em.ElectromagneticForces`
re-evaluated from the state at the start of every chunk of ``chunk_steps`` DEM steps:

* ``coulomb_pair``: two equal charges released at rest; separation speed of each against
  energy conservation, ``v(r) = sqrt(k q^2 (1/r0 - 1/r) / m)``;
* ``gyration_frequency`` / ``gyration_radius``: a charge in uniform B, ``omega_c = qB/m``
  and ``r_L = m v / (qB)``;
* ``exb_drift``: a charge released at rest in crossed E and B, mean velocity ``E x B / B^2``.

Force staleness.  The engine applies the force set before a chunk, unchanged, over the whole
chunk, so one DEM step advances ``v += F(x_n, v_n) dt / m`` (first order in the force's
variation).  For the Coulomb pair this shifts the speed by about ``a0 dt / 2`` (a0 the
initial acceleration; 2e-4 relative here); for the velocity-dependent Lorentz force each
step rotates v by ``atan(omega dt)`` and stretches it by ``sqrt(1 + (omega dt)^2)``, i.e. a
frequency error ``(omega dt)^2 / 3`` and a radius growth ``exp(pi omega dt) - 1`` per turn
(2e-3 per turn at 10,000 steps per turn, 1e-3 on average over the first turn).  A chunk of
k steps multiplies these by k, hence ``chunk_steps = 1`` for these cases.

Engine protocol.  A case receives ``engine_factory(positions_m, velocities_m_s, radius_m,
density_kg_m3, dt_s, box_size_m)``, a context manager yielding an object with
``positions_by_id() -> (n, 3)``, ``velocities_by_id() -> (n, 3)`` (rows in atom-id order),
``set_external(force (n, 3), torque (n, 3))`` and ``run(n_steps)``.  The default is the
in-process LIGGGHTS engine :class:`coupling.liggghts.Liggghts`.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import time
from collections.abc import Callable, Iterator
from typing import Any, Protocol

import numpy as np

from coupling.em import COULOMB_CONSTANT_N_M2_C2, ElectromagneticForces, UniformField
from lbm import analytic

#: Particle of the validations: radius [m] and density [kg/m^3] (a quartz-sand grain).
RADIUS_M = 1.0e-4
DENSITY_KG_M3 = 2650.0
#: Side of the closed DEM box [m]; every trajectory stays > 2 mm clear of its walls.
BOX_SIZE_M = 0.01
#: Required accuracy of every case (the EM validation must agree to 0.5 %); the estimated
#: discretisation errors (module docstring: <= 1e-3 for the gyration radius, <= 2e-4
#: elsewhere) are 5-25x smaller, so a pass is not a matter of luck.
TOLERANCE = 5.0e-3


class DemEngine(Protocol):
    """What a validation needs of a DEM engine (see the module docstring)."""

    def positions_by_id(self) -> np.ndarray: ...

    def velocities_by_id(self) -> np.ndarray: ...

    def set_external(self, force: np.ndarray, torque: np.ndarray) -> None: ...

    def run(self, n_steps: int) -> None: ...


EngineFactory = Callable[..., contextlib.AbstractContextManager[DemEngine]]


def particle_mass_kg(radius_m: float = RADIUS_M, density_kg_m3: float = DENSITY_KG_M3) -> float:
    """Mass of a solid sphere [kg]."""
    return 4.0 / 3.0 * math.pi * radius_m**3 * density_kg_m3


@contextlib.contextmanager
def liggghts_engine(positions_m: np.ndarray, velocities_m_s: np.ndarray, radius_m: float,
                    density_kg_m3: float, dt_s: float,
                    box_size_m: float = BOX_SIZE_M) -> Iterator[DemEngine]:
    """The product's DEM engine for a DEM-only scene: closed box, no gravity, no fluid.

    ``liggghts_inputs/box.in`` (six plane walls, nve/sphere, couple/lb/onetoone for the
    external force) with the spheres inserted in order (atom ids 1..n).
    """
    import importlib.resources

    from coupling.liggghts import Liggghts  # the in-process LIGGGHTS engine

    deck = importlib.resources.files("liggghts_inputs") / "box.in"
    with Liggghts() as engine:
        engine.file(str(deck), {"box_size_m": float(box_size_m), "timestep_s": float(dt_s),
                                "gravity_m_s2": 0.0})
        ids = [engine.add_sphere(float(x[0]), float(x[1]), float(x[2]), 2.0 * radius_m,
                                 density_kg_m3) for x in positions_m]
        for atom_id, v in zip(ids, velocities_m_s, strict=True):
            engine.set_velocity(atom_id, tuple(float(c) for c in v))
        yield engine


def _result(case: str, measured: float, reference: float, **extra: Any) -> dict[str, Any]:
    rel = abs(measured - reference) / abs(reference)
    out = {"case": case, "measured": float(measured), "reference": float(reference),
           "rel_error": float(rel), "tolerance": TOLERANCE, "pass": bool(rel <= TOLERANCE)}
    out.update(extra)
    return out


def _drive(engine: DemEngine, forces: ElectromagneticForces, charges: np.ndarray,
           radii: np.ndarray, dt_s: float, n_steps: int, chunk_steps: int,
           stop: Callable[[np.ndarray, np.ndarray], bool] | None = None,
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Advance ``n_steps`` in chunks, forces from the state at each chunk's start.

    Returns the sampled times (k,), positions (k, n, 3) and velocities (k, n, 3), sampled at
    the start and after every chunk; stops early once ``stop(x, v)`` is true.
    """
    n = charges.shape[0]
    force = np.zeros((n, 3))
    torque = np.zeros((n, 3))
    times, xs, vs = [0.0], [engine.positions_by_id().copy()], [engine.velocities_by_id().copy()]
    step = 0
    while step < n_steps:
        k = min(chunk_steps, n_steps - step)
        forces.compute(xs[-1], vs[-1], charges, radii, step * dt_s, out=force)
        engine.set_external(force, torque)
        engine.run(k)
        step += k
        times.append(step * dt_s)
        xs.append(engine.positions_by_id().copy())
        vs.append(engine.velocities_by_id().copy())
        if stop is not None and stop(xs[-1], vs[-1]):
            break
    return np.array(times), np.array(xs), np.array(vs)


def coulomb_pair(engine_factory: EngineFactory = liggghts_engine, *, charge_c: float = 1.0e-10,
                 r0_m: float = 1.0e-3, r_end_m: float = 2.0e-3, dt_s: float = 1.0e-7,
                 chunk_steps: int = 1,
                 coulomb_constant_n_m2_c2: float = COULOMB_CONSTANT_N_M2_C2) -> dict[str, Any]:
    """Two equal charges released at rest (Eq. 23): speed of each at separation ~r_end_m.

    With the defaults (q = 1e-10 C, r0 = 1 mm) the pair reaches 2 mm after ~4,000 steps at
    2 m/s; the measured speed (mean of both, at the first sample past ``r_end_m``) is compared
    with energy conservation at the separation actually reached.
    """
    m = particle_mass_kg()
    c = 0.5 * BOX_SIZE_M
    x0 = np.array([[c - 0.5 * r0_m, c, c], [c + 0.5 * r0_m, c, c]])
    q = np.array([charge_c, charge_c])
    radii = np.full(2, RADIUS_M)
    forces = ElectromagneticForces(coulomb=True, coulomb_constant_n_m2_c2=coulomb_constant_n_m2_c2)
    with engine_factory(x0, np.zeros((2, 3)), RADIUS_M, DENSITY_KG_M3, dt_s,
                        BOX_SIZE_M) as engine:
        _, xs, vs = _drive(engine, forces, q, radii, dt_s, 10**6, chunk_steps,
                           stop=lambda x, v: np.linalg.norm(x[1] - x[0]) >= r_end_m)
    r = float(np.linalg.norm(xs[-1, 1] - xs[-1, 0]))
    speed = float(np.mean(np.linalg.norm(vs[-1], axis=1)))
    ref = analytic.coulomb_separation_speed(charge_c, m, r0_m, r, coulomb_constant_n_m2_c2)
    return _result("coulomb_pair", speed, ref, separation_m=r, steps=len(xs) - 1,
                   momentum_kg_m_s=float(np.linalg.norm(m * vs[-1].sum(axis=0))))


def _fit_circle(xy: np.ndarray) -> tuple[np.ndarray, float]:
    """Algebraic (Kasa) least-squares circle through points (k, 2): centre, radius."""
    a = np.column_stack([2 * xy[:, 0], 2 * xy[:, 1], np.ones(len(xy))])
    rhs = (xy**2).sum(axis=1)
    (cx, cy, c0), *_ = np.linalg.lstsq(a, rhs, rcond=None)
    return np.array([cx, cy]), float(math.sqrt(c0 + cx * cx + cy * cy))


def gyration(engine_factory: EngineFactory = liggghts_engine, *, charge_c: float = 1.0e-9,
             b_t: float = 10.0, speed_m_s: float = 1.0e-3, steps_per_turn: int = 10_000,
             turns: float = 1.0, chunk_steps: int = 1) -> list[dict[str, Any]]:
    """A charge in uniform B along z, launched along x (Eq. 22): frequency and radius.

    Defaults: q/m = 0.09 C/kg, B = 10 T, omega_c = 0.90 rad/s, r_L = 1.1 mm.  The frequency is
    the slope of the unwrapped velocity angle against time; the radius that of a least-squares
    circle through the positions of the whole run.
    """
    m = particle_mass_kg()
    omega = analytic.cyclotron_frequency(charge_c, m, b_t)
    r_l = analytic.larmor_radius(charge_c, m, speed_m_s, b_t)
    dt = 2.0 * math.pi / omega / steps_per_turn
    n_steps = round(turns * steps_per_turn)
    c = 0.5 * BOX_SIZE_M
    # positive q, B along +z: clockwise seen from +z; centre at (c, c): start at (c, c + r_L)
    x0 = np.array([[c, c + r_l, c]])
    v0 = np.array([[speed_m_s, 0.0, 0.0]])
    forces = ElectromagneticForces(magnetic_field=UniformField.static((0.0, 0.0, b_t)))
    with engine_factory(x0, v0, RADIUS_M, DENSITY_KG_M3, dt, BOX_SIZE_M) as engine:
        t, xs, vs = _drive(engine, forces, np.array([charge_c]), np.full(1, RADIUS_M), dt,
                           n_steps, chunk_steps)
    angle = np.unwrap(np.arctan2(vs[:, 0, 1], vs[:, 0, 0]))
    omega_meas = -float(np.polyfit(t, angle, 1)[0])  # clockwise for q > 0
    _, radius = _fit_circle(xs[:, 0, :2])
    extra = {"steps": n_steps, "dt_s": dt, "chunk_steps": chunk_steps,
             "z_drift_m": float(abs(xs[-1, 0, 2] - xs[0, 0, 2]))}
    return [_result("gyration_frequency", omega_meas, omega, unit="rad/s", **extra),
            _result("gyration_radius", radius, r_l, unit="m", **extra)]


def exb_drift(engine_factory: EngineFactory = liggghts_engine, *, charge_c: float = 1.0e-9,
              b_t: float = 10.0, drift_m_s: float = 1.0e-4, steps_per_turn: int = 10_000,
              turns: int = 2, chunk_steps: int = 1) -> dict[str, Any]:
    """A charge released at rest in E along x and B along z: mean velocity over whole turns.

    The reference is ``E x B / B^2 = -E/B y_hat`` (``lbm.analytic.exb_drift_velocity``); the
    measured mean velocity is the displacement over ``turns`` gyration periods divided by the
    time (whole periods, so the cycloid's gyration, radius |v_d|/omega_c, averages out).
    """
    m = particle_mass_kg()
    omega = analytic.cyclotron_frequency(charge_c, m, b_t)
    e_v_m = drift_m_s * b_t
    e_vec = np.array([e_v_m, 0.0, 0.0])
    b_vec = np.array([0.0, 0.0, b_t])
    v_ref = analytic.exb_drift_velocity(e_vec, b_vec)
    dt = 2.0 * math.pi / omega / steps_per_turn
    n_steps = turns * steps_per_turn
    c = 0.5 * BOX_SIZE_M
    x0 = np.array([[c, c + 0.5 * turns * drift_m_s * 2 * math.pi / omega, c]])
    forces = ElectromagneticForces(electric_field=UniformField.static(tuple(e_vec)),
                                   magnetic_field=UniformField.static(tuple(b_vec)))
    with engine_factory(x0, np.zeros((1, 3)), RADIUS_M, DENSITY_KG_M3, dt,
                        BOX_SIZE_M) as engine:
        t, xs, _ = _drive(engine, forces, np.array([charge_c]), np.full(1, RADIUS_M), dt,
                          n_steps, chunk_steps)
    v_mean = (xs[-1, 0] - xs[0, 0]) / t[-1]
    measured = float(v_mean @ v_ref / np.linalg.norm(v_ref))
    off_axis = float(np.linalg.norm(v_mean - measured * v_ref / np.linalg.norm(v_ref)))
    return _result("exb_drift", measured, float(np.linalg.norm(v_ref)), unit="m/s",
                   steps=n_steps, dt_s=dt, off_axis_m_s=off_axis)


def all_cases(engine_factory: EngineFactory = liggghts_engine) -> list[dict[str, Any]]:
    """Every case with its default parameters, in a fixed order."""
    return [coulomb_pair(engine_factory), *gyration(engine_factory), exb_drift(engine_factory)]


# --------------------------------------------------------------------------------------
# Kernel crossover (direct vs cell list), used to set coupling.em.CELL_LIST_THRESHOLD
# --------------------------------------------------------------------------------------
def measure_crossover(counts: tuple[int, ...] = (250, 500, 1000, 2000, 4000, 8000), *,
                      solid_fraction: float = 0.1, cutoff_radii: float = 10.0,
                      repeats: int = 7) -> list[dict[str, float]]:
    """Median time [s] of one force evaluation, direct vs cell list, per particle count.

    Spheres of radius :data:`RADIUS_M` at random in a triply periodic cube sized for the
    given solid fraction, all charged, cutoff ``cutoff_radii`` radii (Coulomb only).
    """
    rows = []
    cutoff = cutoff_radii * RADIUS_M
    for n in counts:
        length = (n * 4.0 / 3.0 * math.pi * RADIUS_M**3 / solid_fraction) ** (1.0 / 3.0)
        rng = np.random.default_rng(n)
        pos = rng.uniform(0.0, length, (n, 3))
        vel = np.zeros((n, 3))
        q = np.full(n, 1e-12)
        rad = np.full(n, RADIUS_M)
        row: dict[str, float] = {"n": n, "box_over_cutoff": length / cutoff}
        for method in ("direct", "cells"):
            forces = ElectromagneticForces(periodic=(True, True, True),
                                           box_length_m=(length,) * 3,
                                           cutoff_m=min(cutoff, 0.5 * length),
                                           pair_method=method)
            out = np.zeros((n, 3))
            forces.compute(pos, vel, q, rad, 0.0, out=out)  # compile / warm up
            times = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                forces.compute(pos, vel, q, rad, 0.0, out=out)
                times.append(time.perf_counter() - t0)
            row[f"{method}_s"] = float(np.median(times))
        rows.append(row)
    return rows


# --------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``emlbdem validate em``."""
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    parser.add_argument("--crossover", action="store_true",
                        help="instead, time the direct and cell-list Coulomb kernels (JSON)")


def main(args: argparse.Namespace) -> int:
    """Run the cases; exit status 0 when all pass, 1 otherwise."""
    if args.crossover:
        print(json.dumps(measure_crossover(), indent=2))
        return 0
    results = all_cases()
    if args.json:
        print(json.dumps(results, indent=2))
    else:
        for r in results:
            print(f"{r['case']:<20s} measured {r['measured']:.6g} reference {r['reference']:.6g}"
                  f" rel_error {r['rel_error']:.2e} (tol {r['tolerance']:.1e})"
                  f" {'PASS' if r['pass'] else 'FAIL'}")
    return 0 if all(r["pass"] for r in results) else 1
