"""``emlbdem validate dem``: the DEM engine against analytic and independent references.

Each ``*_cases`` function runs one family of checks and returns a list of case dicts
``{"case", "measured", "reference", "rel_error", "tolerance", "pass"}``, every number
computed by the run.  The tests (``tests/test_liggghts_engine.py``,
``tests/validation/test_dem_contacts.py``) call the same functions, so the command and
the test suite share one code path.

References: Johnson, *Contact Mechanics* (1985), Sec. 11.4: an elastic Hertz impact at
approach speed v lasts
t_c = 2.868 (m*^2 / (R* E*^2 v))^(1/5), with m* = m1 m2/(m1 + m2),
R* = R1 R2/(R1 + R2), 1/E* = sum (1 - nu_i^2)/E_i (wall: m* = m1, R* = R1).
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from coupling.checks import child_json
from coupling.checks.lammps import ImpactMetrics, child_environment, contact_metrics
from coupling.deck_check import DEFAULT_BINARY, format_variables
from coupling.liggghts import BOX_WALLS, Liggghts
from lbm.arguments import choice, real
from liggghts_inputs import DECK_DIR

INPUTS = DECK_DIR
BOX_DECK = INPUTS / "box.in"
WALL_DECK = INPUTS / "impact_wall.in"
PAIR_DECK = INPUTS / "impact_pair.in"
MESH_DECK = INPUTS / "mesh_plates.in"
DUMP_DRIVER = INPUTS / "dump_run.in"

#: Johnson's constant as published: 2.943 (15/16)^(2/5) = 2.868 (Johnson 1985, Sec. 11.4).
JOHNSON_CONSTANT = 2.868
#: The same constant unrounded: t_c = 2 I (15/16)^(2/5) (m*^2/(R* E*^2 v))^(1/5) with
#: I = int_0^1 (1 - x^(5/2))^(-1/2) dx = (2/5) B(2/5, 1/2) = 1.47164; 2.8682657.
HERTZ_CONSTANT_EXACT = 2.0 * 0.4 * math.gamma(0.4) * math.gamma(0.5) / math.gamma(0.9) * (
    15.0 / 16.0) ** 0.4

#: Head-on impact set-up shared by LIGGGHTS and LAMMPS (SI).  dt = 1e-7 s resolves the
#: ~3e-4 s contact with ~3000 steps, so the Verlet error in t_c is ~1e-6 relative.
IMPACT = {
    "youngs_modulus_pa": 5.0e6,
    "poisson_ratio": 0.45,
    "particle_diameter_m": 2.0e-3,
    "density_kg_m3": 2500.0,
    "gap_m": 5.0e-5,
    "timestep_s": 1.0e-7,
    "box_size_m": 0.01,
}
WALL_SPEED_M_S = 1.0
PAIR_SPEED_M_S = 0.5  # each sphere: approach speed 1 m/s
IMPACT_STEPS = 4500  # gap (500 steps) + contact (<= 3100) + free flight after

# Tolerances (why each is that number):
#: Injected impulse: F N dt / m is summed in floating point over 1000 steps of
#: velocity Verlet; the measured error is ~1e-14, 1e-10 leaves room for rounding only.
TOL_IMPULSE = 1e-10
#: Johnson's t_c holds for a purely elastic Hertz impact; run with e = 1 (no damping),
#: the remaining differences are the published constant's rounding (2.868 vs 2.86827,
#: 9.3e-5) and the time step: 1 % is the accuracy the DEM validation requires, far above
#: both.
TOL_CONTACT_TIME = 0.01
#: Against the unrounded constant only the time-step error is left: velocity Verlet
#: with ~3000 steps per contact and interpolated contact instants gives ~1e-7 (O(dt^2)
#: plus the linear interpolation of the overlap at entry and exit); 1e-5 bounds it.
TOL_CONTACT_TIME_EXACT = 1e-5
#: LIGGGHTS' damping is calibrated so that a head-on Hertz impact rebounds with e
#: (Tsuji et al. 1992); the calibration is approximate (e = 0.8001 measured): 1 %.
TOL_RESTITUTION = 0.01
#: Same model, same integrator, same time step in LAMMPS: only floating-point
#: ordering differs (agreement to ~12 digits measured); 1e-6, the agreement the DEM
#: validation requires, is generous.
TOL_LAMMPS = 1e-6
#: A settled sphere's chunk-mean wall force differs from m g by m dv/T (residual
#: oscillation decayed by ~exp(-25)) plus rounding of the sums (~1e-14): 1e-6, the accuracy
#: the DEM validation requires.
TOL_WALL_LOAD = 1e-6
#: Restitution used for the damped impacts.
RESTITUTION = 0.8


def _case(name: str, measured: float, reference: float, tolerance: float,
          rel_error: float | None = None) -> dict[str, Any]:
    """One case dict; rel_error = |measured - reference| / |reference| unless given."""
    if rel_error is None:
        scale = abs(reference) if reference != 0.0 else 1.0
        rel_error = abs(measured - reference) / scale
    return {"case": name, "measured": float(measured), "reference": float(reference),
            "rel_error": float(rel_error), "tolerance": float(tolerance),
            "pass": bool(rel_error <= tolerance)}


def effective_modulus_pa(e1_pa: float, nu1: float, e2_pa: float, nu2: float) -> float:
    """E* with 1/E* = (1 - nu1^2)/E1 + (1 - nu2^2)/E2, Pa (Johnson 1985)."""
    return 1.0 / ((1.0 - nu1 ** 2) / e1_pa + (1.0 - nu2 ** 2) / e2_pa)


def johnson_contact_time_s(m_eff_kg: float, r_eff_m: float, e_eff_pa: float,
                           speed_m_s: float, constant: float = JOHNSON_CONSTANT) -> float:
    """Hertz contact duration t_c = 2.868 (m*^2/(R* E*^2 v))^(1/5), s (Johnson 1985, Sec. 11.4).

    ``constant`` replaces 2.868 (e.g. :data:`HERTZ_CONSTANT_EXACT`).
    """
    for name, value in (("m_eff_kg", m_eff_kg), ("r_eff_m", r_eff_m),
                        ("e_eff_pa", e_eff_pa), ("speed_m_s", speed_m_s)):
        real(name, value, gt=0)
    return constant * (m_eff_kg ** 2 / (r_eff_m * e_eff_pa ** 2 * speed_m_s)) ** 0.2


def _sphere_mass_kg(diameter_m: float, density_kg_m3: float) -> float:
    return math.pi / 6.0 * diameter_m ** 3 * density_kg_m3


# ---------------------------------------------------------------------------- impulse
def impulse_cases(nchunks: int = 50, chunk_steps: int = 20) -> list[dict[str, Any]]:
    """A free sphere under an injected force/torque that changes every chunk.

    Chunk k holds F_k = F0 (1 + 0.5 sin k), T_k = T0 (1 + 0.5 cos k); the exact
    velocity-Verlet result is dv = sum_k F_k n dt / m and d omega = sum_k T_k n dt / I,
    I = 2/5 m r^2.  A second sphere gets zero and must not move at all.
    """
    f0 = np.array([1.0e-6, -2.0e-6, 3.0e-6])
    t0 = np.array([2.0e-11, 1.0e-11, -3.0e-11])
    with Liggghts() as dem:
        dem.file(BOX_DECK, {"timestep_s": 1.0e-6})
        dem.add_sphere(0.003, 0.005, 0.005, 1.0e-3, 2500.0)
        dem.add_sphere(0.007, 0.005, 0.005, 1.0e-3, 2500.0)
        dt = dem.timestep
        m = dem.rmass_by_id()[0]
        r = dem.radius_by_id()[0]
        inertia = 0.4 * m * r * r
        x_still = dem.positions_by_id()[1].copy()
        impulse_f = np.zeros(3)
        impulse_t = np.zeros(3)
        for k in range(nchunks):
            fk = f0 * (1.0 + 0.5 * math.sin(k))
            tk = t0 * (1.0 + 0.5 * math.cos(k))
            dem.set_external(np.array([fk, np.zeros(3)]), np.array([tk, np.zeros(3)]))
            dem.run(chunk_steps)
            impulse_f += fk * chunk_steps * dt
            impulse_t += tk * chunk_steps * dt
        v = dem.velocities_by_id()
        w = dem.omega_by_id()
        moved = float(np.max(np.abs(np.concatenate([
            v[1], w[1], dem.positions_by_id()[1] - x_still]))))
    dv_ref, dw_ref = impulse_f / m, impulse_t / inertia
    err_v = float(np.max(np.abs(v[0] - dv_ref)) / np.max(np.abs(dv_ref)))
    err_w = float(np.max(np.abs(w[0] - dw_ref)) / np.max(np.abs(dw_ref)))
    return [
        _case("force impulse dv = sum F dt / m", float(np.linalg.norm(v[0])),
              float(np.linalg.norm(dv_ref)), TOL_IMPULSE, err_v),
        _case("torque impulse dw = sum T dt / I", float(np.linalg.norm(w[0])),
              float(np.linalg.norm(dw_ref)), TOL_IMPULSE, err_w),
        # exactly zero: any change of the untouched sphere is a bug, not rounding
        _case("untouched sphere stays exactly at rest (max |dv|,|dw|,|dx|)", moved, 0.0, 0.0,
              moved),
    ]


# ---------------------------------------------------------------------------- impacts
def liggghts_impact(kind: str, restitution: float, nsteps: int = IMPACT_STEPS
                    ) -> ImpactMetrics:
    """Record one head-on impact in-process and measure it (:func:`contact_metrics`).

    Parameters
    ----------
    kind : {"wall", "pair"}
        Sphere on the plane wall ``zlo`` (force read from the wall) or two spheres
        (force read from atom 1).
    restitution : float
        Coefficient of restitution of the material, in (0, 1].
    """
    choice("kind", kind, ("wall", "pair"))
    real("restitution", restitution, gt=0, le=1)
    speed = WALL_SPEED_M_S if kind == "wall" else PAIR_SPEED_M_S
    variables = {**IMPACT, "restitution": float(restitution), "speed_m_s": speed}
    radius = 0.5 * IMPACT["particle_diameter_m"]
    n = nsteps + 1
    delta, force, vn = np.empty(n), np.empty(n), np.empty(n)
    with Liggghts() as dem:
        dem.file(WALL_DECK if kind == "wall" else PAIR_DECK, variables)
        if kind == "wall":
            dem.declare_walls(plane=["zlo"])
        dt = dem.timestep
        for k in range(n):
            if k:
                dem.run(1, walls="off")
            x, v = dem.positions_by_id(), dem.velocities_by_id()
            if kind == "wall":
                delta[k] = radius - x[0, 2]
                vn[k] = -v[0, 2]
                force[k] = float(np.linalg.norm(dem.wall_force("zlo")))
            else:
                delta[k] = 2.0 * radius - (x[1, 0] - x[0, 0])
                vn[k] = v[0, 0] - v[1, 0]
                force[k] = abs(float(dem.forces[dem.index_of_id(1)[0], 0]))
    return contact_metrics(np.arange(n) * dt, delta, force, vn)


def _johnson_reference(kind: str, approach_speed_m_s: float,
                       constant: float = JOHNSON_CONSTANT) -> float:
    e = IMPACT["youngs_modulus_pa"]
    nu = IMPACT["poisson_ratio"]
    m = _sphere_mass_kg(IMPACT["particle_diameter_m"], IMPACT["density_kg_m3"])
    r = 0.5 * IMPACT["particle_diameter_m"]
    e_eff = effective_modulus_pa(e, nu, e, nu)  # the wall is material type 2, same values
    if kind == "wall":
        return johnson_contact_time_s(m, r, e_eff, approach_speed_m_s, constant)
    return johnson_contact_time_s(0.5 * m, 0.5 * r, e_eff, approach_speed_m_s, constant)


def contact_cases() -> list[dict[str, Any]]:
    """Contact time (e = 1) against Johnson; restitution (e = 0.8) against the set value."""
    cases = []
    for kind in ("wall", "pair"):
        elastic = liggghts_impact(kind, 1.0)
        ref = _johnson_reference(kind, elastic.approach_speed_m_s)
        cases.append(_case(f"{kind} contact time, e = 1, vs Johnson (s)",
                           elastic.contact_time_s, ref, TOL_CONTACT_TIME))
        exact = _johnson_reference(kind, elastic.approach_speed_m_s, HERTZ_CONSTANT_EXACT)
        cases.append(_case(f"{kind} contact time, e = 1, vs unrounded Hertz constant (s)",
                           elastic.contact_time_s, exact, TOL_CONTACT_TIME_EXACT))
    for kind in ("wall", "pair"):
        damped = liggghts_impact(kind, RESTITUTION)
        cases.append(_case(f"{kind} restitution, e = {RESTITUTION}", damped.restitution,
                           RESTITUTION, TOL_RESTITUTION))
    return cases


def lammps_metrics(timeout_s: float = 300.0) -> dict[str, ImpactMetrics]:
    """Both impacts (e = 0.8) in PyPI LAMMPS, run in a child process."""
    argv = [sys.executable, "-m", "coupling.checks.lammps", "--json",
            "--restitution", str(RESTITUTION),
            "--wall-speed-m-s", str(WALL_SPEED_M_S), "--pair-speed-m-s", str(PAIR_SPEED_M_S),
            "--nsteps", str(IMPACT_STEPS)]
    for name, value in IMPACT.items():
        argv += ["--" + name.replace("_", "-"), format(value, ".17g")]
    proc = subprocess.run(argv, env=child_environment(), capture_output=True, text=True,
                          timeout=timeout_s, check=False,
                          cwd=str(DECK_DIR.parent))
    if proc.returncode != 0:
        raise RuntimeError(f"the LAMMPS child failed (status {proc.returncode}):\n"
                           f"{proc.stderr[-3000:]}")
    data = child_json(proc.stdout, ' '.join(argv))
    return {kind: ImpactMetrics(**data[kind]) for kind in ("wall", "pair")}


def lammps_cases() -> list[dict[str, Any]]:
    """LIGGGHTS ``hertz`` against LAMMPS ``hertz/material`` + ``coeff_restitution``."""
    other = lammps_metrics()
    cases = []
    for kind in ("wall", "pair"):
        ours = liggghts_impact(kind, RESTITUTION)
        theirs = other[kind]
        for field, label in (("restitution", "restitution"),
                             ("peak_force_n", "peak force (N)"),
                             ("contact_time_s", "contact time (s)")):
            cases.append(_case(f"LAMMPS agreement, {kind} {label}", getattr(ours, field),
                               getattr(theirs, field), TOL_LAMMPS))
    return cases


# ---------------------------------------------------------------------------- identity
def _dump_last_frame(path: Path) -> np.ndarray:
    lines = path.read_text().splitlines()
    start = max(i for i, ln in enumerate(lines) if ln.startswith("ITEM: ATOMS")) + 1
    rows = np.array([[float(w) for w in ln.split()] for ln in lines[start:] if ln.strip()])
    return rows[np.argsort(rows[:, 0])]


IDENTITY_VARIABLES = {
    "lattice_spacing_m": 0.0025,
    "particle_diameter_m": 0.002,
    "gravity_m_s2": 9.81,
    "vx_m_s": 0.3,
    "vy_m_s": 0.2,
    "vz_m_s": -0.5,
    "timestep_s": 1.0e-6,
}


def binary_identity_cases(nsteps: int = 20000, nchunks: int = 20) -> list[dict[str, Any]]:
    """``box.in`` (27 spheres, walls, gravity) by the binary and in-process in chunks.

    The binary runs ``dump_run.in`` (one ``run``, final ``%.17g`` dump); the engine
    reads the deck and advances in ``nchunks`` ``pre no`` chunks.  Positions,
    velocities and angular velocities must be equal to the last bit.
    """
    if nsteps % nchunks:
        raise ValueError(f"nsteps ({nsteps}) must be a multiple of nchunks ({nchunks})")
    with tempfile.TemporaryDirectory(prefix="emlbdem-identity-") as tmp:
        dump = Path(tmp) / "final.dump"
        texts = format_variables(IDENTITY_VARIABLES)
        texts.update(format_variables({"emlbdem_deck": str(BOX_DECK), "emlbdem_nsteps": nsteps,
                                       "emlbdem_dump_file": str(dump)}, allow_reserved=True))
        argv = [DEFAULT_BINARY, "-in", str(DUMP_DRIVER)]
        for name, text in texts.items():
            argv += ["-var", name, text]
        argv += ["-screen", str(Path(tmp) / "screen.txt"), "-log", str(Path(tmp) / "log"),
                 "-echo", "none"]
        proc = subprocess.run(argv, cwd=tmp, capture_output=True, text=True, timeout=300,
                              check=False)
        if proc.returncode != 0 or not dump.exists():
            raise RuntimeError(f"the standalone liggghts run failed (status "
                               f"{proc.returncode}); see {tmp}")
        ref = _dump_last_frame(dump)
    with Liggghts() as dem:
        dem.file(BOX_DECK, IDENTITY_VARIABLES)
        for _ in range(nchunks):
            dem.run(nsteps // nchunks)
        ids = dem.sorted_ids.astype(float)
        ours = np.column_stack([ids, dem.positions_by_id(), dem.velocities_by_id(),
                                dem.omega_by_id()])
    if ours.shape != ref.shape:
        return [_case("binary vs library: atom count", ours.shape[0], ref.shape[0], 0.0)]
    scale = np.maximum(np.abs(ref), 1e-300)
    cases = []
    for label, cols in (("positions", slice(1, 4)), ("velocities", slice(4, 7)),
                        ("angular velocities", slice(7, 10))):
        err = float(np.max(np.abs(ours[:, cols] - ref[:, cols]) / scale[:, cols]))
        # bitwise identity expected (same code, same operations): tolerance 0
        cases.append(_case(f"binary vs library {label}, {ref.shape[0]} spheres, "
                           f"{nsteps} steps (max rel diff)", err, 0.0, 0.0, err))
    return cases


# ---------------------------------------------------------------------------- wall load
def resting_load_cases() -> list[dict[str, Any]]:
    """A sphere settled on the floor of ``box.in`` loads wall ``zlo`` with m g.

    The sphere starts touching the floor at rest under g = 9.81 m/s^2 with e = 0.3
    (damping ratio 0.36); after 0.03 s (~20 oscillation periods) the oscillation has
    decayed by ~exp(-60).  The chunk mean of the sampled wall force is then m g up to
    m dv / T and rounding; the other five walls carry nothing.
    """
    g = 9.81
    d, rho = 2.0e-3, 2500.0
    with Liggghts() as dem:
        dem.file(BOX_DECK, {"gravity_m_s2": g, "restitution": 0.3, "timestep_s": 1.0e-6})
        dem.add_sphere(0.005, 0.005, 0.5 * d, d, rho)
        m = float(dem.rmass_by_id()[0])
        dem.run(30000, walls="off")
        dem.declare_walls(plane=BOX_WALLS)
        dem.run(2000, walls="mean")
        floor = dem.wall_force_mean("zlo")
        others = max(float(np.max(np.abs(dem.wall_force_mean(w)))) for w in BOX_WALLS[:-2])
        others = max(others, float(np.max(np.abs(dem.wall_force_mean("zhi")))))
    weight = m * g
    return [
        # force on the floor points down: -z
        _case("resting sphere: floor load -F_z = m g (N)", -floor[2], weight, TOL_WALL_LOAD),
        _case("resting sphere: floor load has no lateral part (N)",
              float(np.max(np.abs(floor[:2]))), 0.0, 0.0, float(np.max(np.abs(floor[:2])))),
        _case("resting sphere: other walls unloaded (N)", others, 0.0, 0.0, others),
    ]


def write_square_stl(path: Path, z_m: float, lo_m: float, hi_m: float, name: str) -> None:
    """Write an ASCII STL square [lo, hi]^2 at height z as two triangles."""
    tri = [((lo_m, lo_m), (hi_m, lo_m), (hi_m, hi_m)), ((lo_m, lo_m), (hi_m, hi_m),
                                                         (lo_m, hi_m))]
    out = [f"solid {name}"]
    for t in tri:
        out += ["  facet normal 0 0 1", "    outer loop"]
        out += [f"      vertex {x:.17g} {y:.17g} {z_m:.17g}" for x, y in t]
        out += ["    endloop", "  endfacet"]
    out.append(f"endsolid {name}")
    path.write_text("\n".join(out) + "\n")


def mesh_wall_cases(workdir: Path | None = None) -> list[dict[str, Any]]:
    """Two flat STL meshes, read separately.

    Sphere 1 is pressed down onto the lower plate by an injected force of 1e-3 N,
    sphere 2 up against the upper plate by 2e-3 N (no gravity, e = 0.3).  After
    settling, the lower mesh carries (0, 0, -1e-3) N and the upper (0, 0, +2e-3) N.
    """
    with tempfile.TemporaryDirectory(prefix="emlbdem-mesh-") as tmp:
        base = Path(workdir) if workdir is not None else Path(tmp)
        lower, upper = base / "lower.stl", base / "upper.stl"
        z_lo, z_hi, d = 0.002, 0.008, 2.0e-3
        write_square_stl(lower, z_lo, 0.0005, 0.0095, "lower")
        write_square_stl(upper, z_hi, 0.0005, 0.0095, "upper")
        push = np.array([[0.0, 0.0, -1.0e-3], [0.0, 0.0, 2.0e-3]])
        with Liggghts() as dem:
            dem.file(MESH_DECK, {"lower_stl": str(lower), "upper_stl": str(upper),
                                 "restitution": 0.3, "timestep_s": 1.0e-6})
            dem.add_sphere(0.003, 0.005, z_lo + 0.5 * d, d, 2500.0)
            dem.add_sphere(0.007, 0.005, z_hi - 0.5 * d, d, 2500.0)
            dem.set_external(push, np.zeros((2, 3)))
            dem.run(30000, walls="off")
            dem.declare_walls(mesh=["lower", "upper"])
            dem.run(2000, walls="mean")
            f_lower = dem.wall_force_mean("lower")
            f_upper = dem.wall_force_mean("upper")
    return [
        _case("mesh walls: lower plate F_z (N)", f_lower[2], push[0, 2], TOL_WALL_LOAD),
        _case("mesh walls: upper plate F_z (N)", f_upper[2], push[1, 2], TOL_WALL_LOAD),
    ]


def all_cases(*, lammps: bool = True) -> list[dict[str, Any]]:
    """Every DEM case in order (``lammps=False`` leaves out the LAMMPS child, and with it
    the oblique impacts of :mod:`coupling.checks.oblique`)."""
    cases = impulse_cases() + contact_cases() + binary_identity_cases()
    if lammps:
        from coupling.checks.oblique import oblique_cases

        cases += lammps_cases() + oblique_cases()
    cases += resting_load_cases() + mesh_wall_cases()
    return cases


# ---------------------------------------------------------------------------- CLI
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``emlbdem validate dem``."""
    parser.add_argument("--json", action="store_true", help="print the cases as JSON")
    parser.add_argument("--no-lammps", action="store_true",
                        help="leave out the comparisons with PyPI LAMMPS (head-on and "
                             "oblique impacts)")


def _table(cases: Sequence[dict[str, Any]]) -> str:
    head = f"{'case':<70s} {'measured':>14s} {'reference':>14s} {'rel_err':>9s} {'tol':>7s}  ok"
    rows = [head, "-" * len(head)]
    for c in cases:
        rows.append(f"{c['case'][:70]:<70s} {c['measured']:>14.7g} {c['reference']:>14.7g} "
                    f"{c['rel_error']:>9.2g} {c['tolerance']:>7.1g}  "
                    f"{'yes' if c['pass'] else 'NO'}")
    return "\n".join(rows)


def main(args: argparse.Namespace) -> int:
    """Run all cases; print JSON or a table; exit status 1 if any case fails."""
    cases = all_cases(lammps=not args.no_lammps)
    if args.json:
        print(json.dumps(cases, indent=1))
    else:
        print(_table(cases))
    return 0 if all(c["pass"] for c in cases) else 1


__all__ = ["ImpactMetrics", "all_cases", "binary_identity_cases", "contact_cases",
           "impulse_cases", "johnson_contact_time_s", "lammps_cases", "liggghts_impact",
           "mesh_wall_cases", "resting_load_cases", "write_square_stl"]
