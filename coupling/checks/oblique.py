"""Oblique impacts: the tangential contact law of LIGGGHTS against LAMMPS' Mindlin model.

The head-on cross-check (:func:`coupling.checks.dem.lammps_cases`) has no tangential
force.  Here a sphere hits the plane wall z = 0 at a normal speed ``v_n`` and a tangential
speed ``v_t`` (``liggghts_inputs/oblique_wall.in``), and two spheres hit each other with
a relative tangential velocity (``oblique_pair.in``), with Coulomb friction ``mu = 0.5``
and ``e = 0.8``.  LAMMPS (PyPI ``lammps``, GRANULAR) runs ``hertz/material`` + ``damping
coeff_restitution`` + ``tangential mindlin NULL x_gamma_t mu`` with the same stiffness
``k_t = 8 G* sqrt(R* delta)`` (``G*`` as LIGGGHTS mixes it) and, with ``x_gamma_t = 2
sqrt(G*/E*)``, the same tangential dashpot ``gamma_t = 2 sqrt(5/6) beta sqrt(k_t m*)``
(``beta = ln e / sqrt(ln^2 e + pi^2)``) as LIGGGHTS' ``tangential history``.

The two known model differences
-------------------------------
Read in both codes' sources (LIGGGHTS-PUBLIC ``tangential_model_history.h``,
``surface_model_default.h``; LAMMPS ``gran_sub_mod_tangential.cpp``,
``granular_model.cpp``) and confirmed by :func:`reference_impact`, which implements
each engine's law and reproduces each engine's rebound to ~1e-13:

1. **Lever arm.**  LIGGGHTS takes the contact point at ``R - delta/2`` from the centre,
   both for the tangential relative velocity ``v_t - (c_i w_i + c_j w_j) x n`` and for
   the torque.  LAMMPS uses the full radius ``R`` in the relative velocity, and in the
   torque on a wall contact (``R - delta/2`` for the torques of a pair).  At the
   impacts here ``delta_max / R`` is ~0.1, so the rebound spin differs by a few percent.
2. **Coulomb limit.**  LIGGGHTS caps the spring force alone, ``|k_t xi| <= mu |F_n|``,
   and drops the dashpot while sliding; LAMMPS caps spring + dashpot,
   ``|-k_t xi - gamma_t v_t| <= mu |F_n|`` (``F_n`` with its dashpot in both).  With the
   tangential dashpot off (LIGGGHTS ``tangential_damping off``, LAMMPS ``x_gamma_t = 0``)
   this difference vanishes and only the lever arm is left.

(A third, smaller one for pairs: when the line of centres turns, LIGGGHTS projects the
stored tangential displacement onto the new tangent plane, LAMMPS rotates it and keeps its
length.)  The checks, per impact and with the dashpot on and off:

* each engine against :func:`reference_impact` with its own law: rebound ``v_t``, ``v_n``
  and ``omega`` to 1e-9 (the same arithmetic in another order over 4500 steps).  So the
  engines differ by exactly what their laws do: the differences above account for all
  of it (:func:`engine_differences` gives the measured ones, :func:`law_differences`
  what each difference alone does);
* gross sliding (``v_t / v_n = 5``, beyond the sticking limit ``7/2 mu (1 + e)``), dashpot
  off: Coulomb's law gives ``dv_t = mu (1 + e) v_n`` whatever the lever arm.  With the
  dashpot on LIGGGHTS exceeds it (+2.0 % measured): while the spring is just under its cap
  the dashpot is added on top, so the tangential force exceeds ``mu |F_n|``.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from coupling.checks import child_json
from coupling.checks.lammps import child_environment
from lbm.arguments import choice, real
from liggghts_inputs import DECK_DIR

#: LIGGGHTS decks of the oblique impacts and their LAMMPS counterparts.
DECKS = {"wall": DECK_DIR / "oblique_wall.in", "pair": DECK_DIR / "oblique_pair.in"}
LAMMPS_DECKS = {"wall": DECK_DIR / "lammps_oblique_wall.in",
                "pair": DECK_DIR / "lammps_oblique_pair.in"}

#: Material and set-up (SI), those of the head-on impacts (coupling.checks.dem.IMPACT).
OBLIQUE = {
    "youngs_modulus_pa": 5.0e6,
    "poisson_ratio": 0.45,
    "restitution": 0.8,
    "friction": 0.5,
    "particle_diameter_m": 2.0e-3,
    "density_kg_m3": 2500.0,
    "gap_m": 5.0e-5,
    "timestep_s": 1.0e-7,
    "box_size_m": 0.01,
}
#: Steps of each impact: the gap (<= 500 steps) and the contact (<= 2950) are over by then.
OBLIQUE_STEPS = 4500
#: (kind, normal speed, tangential speed) of each impact [m/s]; for a pair each sphere
#: moves at the given speeds (relative speeds twice these).  Wall impacts: mostly
#: sticking (0.3), stick then slip (1.0), gross sliding (5.0).
IMPACTS: tuple[tuple[str, float, float], ...] = (
    ("wall", 1.0, 0.3), ("wall", 1.0, 1.0), ("wall", 1.0, 5.0), ("pair", 0.5, 0.5))

# Tolerances (why each is that number):
#: An engine against the reference of its own law: the same operations in another order
#: and grouping over 4500 steps; the measured difference is ~1e-13 of the rebound speed
#: and spin, 1e-9 bounds the accumulated rounding.
TOL_MODEL = 1e-9
#: Gross sliding against Coulomb's law dv_t = mu (1 + e) v_n (tangential dashpot off):
#: both engines apply mu |F_n|, also over the last 219 steps where the normal dashpot makes
#: F_n slightly attractive, so the friction impulse is mu int |F_n| dt, 0.90 % above
#: mu (1 + e) m v_n; the ~57 steps in which the spring builds up at first contact take
#: 0.06 % off.  Measured +0.84 % in both; 2 % bounds it (a wrong mu or e is off by > 5 %).
TOL_SLIDING = 0.02


@dataclass(frozen=True)
class TangentialLaw:
    """How an engine applies Hertz-Mindlin with Coulomb friction (module docstring).

    Attributes
    ----------
    velocity_lever : ``"contact_point"`` (``R - delta/2``) or ``"radius"`` (``R``): the
        lever of the spin in the tangential relative velocity.
    wall_torque_lever, pair_torque_lever : the same choice for the torque.
    coulomb : ``"spring"`` (cap the spring force, drop the dashpot while sliding) or
        ``"spring_and_dashpot"`` (cap their sum).
    rotation : ``"project"`` or ``"rotate_rescale"``: how the stored tangential
        displacement follows a turning contact normal.
    """

    velocity_lever: str
    wall_torque_lever: str
    pair_torque_lever: str
    coulomb: str
    rotation: str


#: LIGGGHTS 3.8 ``gran model hertz tangential history``.
LIGGGHTS_LAW = TangentialLaw("contact_point", "contact_point", "contact_point", "spring",
                             "project")
#: LAMMPS ``granular hertz/material ... tangential mindlin``.
LAMMPS_LAW = TangentialLaw("radius", "radius", "contact_point", "spring_and_dashpot",
                           "rotate_rescale")


def _material() -> dict[str, float]:
    """Particle mass, radius and the effective moduli and damping of :data:`OBLIQUE`."""
    e, nu = OBLIQUE["youngs_modulus_pa"], OBLIQUE["poisson_ratio"]
    r = 0.5 * OBLIQUE["particle_diameter_m"]
    mass = math.pi / 6.0 * OBLIQUE["particle_diameter_m"] ** 3 * OBLIQUE["density_kg_m3"]
    log_e = math.log(OBLIQUE["restitution"])
    return {"radius_m": r, "mass_kg": mass, "inertia_kg_m2": 0.4 * mass * r * r,
            "e_star_pa": 1.0 / (2.0 * (1.0 - nu * nu) / e),
            "g_star_pa": 1.0 / (2.0 * 2.0 * (2.0 - nu) * (1.0 + nu) / e),
            "beta": log_e / math.sqrt(log_e * log_e + math.pi * math.pi)}


def lammps_damping_ratio() -> float:
    """``x_gamma_t = 2 sqrt(G*/E*)``: LAMMPS' tangential dashpot over its normal one that
    gives LIGGGHTS' ``gamma_t / gamma_n = sqrt(8 G* / (2 E*))``."""
    mat = _material()
    return 2.0 * math.sqrt(mat["g_star_pa"] / mat["e_star_pa"])


def reference_impact(kind: str, speed_m_s: float, tangential_speed_m_s: float,
                     tangential_damping: bool, law: TangentialLaw,
                     nsteps: int = OBLIQUE_STEPS) -> dict[str, np.ndarray]:
    """One oblique impact integrated with the contact law ``law`` (NumPy reference).

    Velocity Verlet as ``fix nve/sphere`` (half kick, drift, forces, half kick; the force
    sees the half-step velocity), Hertz normal force with the restitution dashpot,
    tangential spring ``k_t = 8 G* sqrt(R* delta)`` on the accumulated tangential
    displacement, dashpot ``gamma_t`` when ``tangential_damping``, Coulomb friction
    ``mu`` (:data:`OBLIQUE`).  The history is zeroed when the contact opens.

    Parameters
    ----------
    kind : ``"wall"`` (sphere on z = 0) or ``"pair"`` (two spheres, centres on x).
    speed_m_s, tangential_speed_m_s : normal and tangential speed of the (first) sphere.
    tangential_damping : include the tangential dashpot.
    law : the engine's choices (:data:`LIGGGHTS_LAW`, :data:`LAMMPS_LAW`).

    Returns
    -------
    dict with ``velocity_m_s`` and ``omega_rad_s``, arrays (n_spheres, 3) at the end.
    """
    choice("kind", kind, ("wall", "pair"))
    real("speed_m_s", speed_m_s, gt=0)
    real("tangential_speed_m_s", tangential_speed_m_s, ge=0)
    mat = _material()
    r, m, inertia = mat["radius_m"], mat["mass_kg"], mat["inertia_kg_m2"]
    mu, dt, gap = OBLIQUE["friction"], OBLIQUE["timestep_s"], OBLIQUE["gap_m"]
    two = 2.0 * math.sqrt(5.0 / 6.0)
    if kind == "wall":
        x = np.array([[0.0, 0.0, r + gap]])
        v = np.array([[tangential_speed_m_s, 0.0, -speed_m_s]])
        r_eff, m_eff = r, m
    else:
        x = np.array([[-r - 0.5 * gap, 0.0, 0.0], [r + 0.5 * gap, 0.0, 0.0]])
        v = np.array([[speed_m_s, tangential_speed_m_s, 0.0],
                      [-speed_m_s, -tangential_speed_m_s, 0.0]])
        r_eff, m_eff = 0.5 * r, 0.5 * m
    w = np.zeros_like(v)
    force = np.zeros_like(v)
    torque = np.zeros_like(v)
    shear = np.zeros(3)
    torque_lever = law.wall_torque_lever if kind == "wall" else law.pair_torque_lever
    for _ in range(nsteps):
        v += 0.5 * dt * force / m
        w += 0.5 * dt * torque / inertia
        x += dt * v
        if kind == "wall":
            normal, delta = np.array([0.0, 0.0, 1.0]), r - x[0, 2]
            v_rel, w_sum = v[0], w[0]
        else:
            sep = x[0] - x[1]
            dist = float(np.linalg.norm(sep))
            normal, delta = sep / dist, 2.0 * r - dist
            v_rel, w_sum = v[0] - v[1], w[0] + w[1]
        force[:] = 0.0
        torque[:] = 0.0
        if delta <= 0.0:
            shear[:] = 0.0
            v += 0.5 * dt * force / m
            continue
        root = math.sqrt(r_eff * delta)
        k_t = 8.0 * mat["g_star_pa"] * root
        gamma_n = -two * mat["beta"] * math.sqrt(2.0 * mat["e_star_pa"] * root * m_eff)
        gamma_t = -two * mat["beta"] * math.sqrt(k_t * m_eff) if tangential_damping else 0.0
        v_n = float(v_rel @ normal)
        f_n = 4.0 / 3.0 * mat["e_star_pa"] * root * delta - gamma_n * v_n
        contact = r - 0.5 * delta
        lever = contact if law.velocity_lever == "contact_point" else r
        v_tr = v_rel - v_n * normal - lever * np.cross(w_sum, normal)
        if law.rotation == "rotate_rescale" and shear.any():
            length = float(np.linalg.norm(shear))
            shear -= (shear @ normal) * normal
            shear *= length / float(np.linalg.norm(shear))
        shear += v_tr * dt
        if law.rotation == "project":
            shear -= (shear @ normal) * normal
        limit = mu * abs(f_n)
        if law.coulomb == "spring":
            f_t = -k_t * shear
            spring = float(np.linalg.norm(f_t))
            if spring > limit:
                f_t *= limit / spring
                shear = -f_t / k_t
            else:
                f_t -= gamma_t * v_tr
        else:
            damp = -gamma_t * v_tr
            f_t = -k_t * shear + damp
            size = float(np.linalg.norm(f_t))
            if size > limit:
                f_t *= limit / size
                shear = -(f_t - damp) / k_t
        arm = contact if torque_lever == "contact_point" else r
        force[0] = f_n * normal + f_t
        torque[0] = -arm * np.cross(normal, f_t)
        if kind == "pair":
            force[1] = -force[0]
            torque[1] = torque[0]
        v += 0.5 * dt * force / m
        w += 0.5 * dt * torque / inertia
    return {"velocity_m_s": v, "omega_rad_s": w}


def _rebound(kind: str, state: dict[str, Any]) -> np.ndarray:
    """(tangential speed, normal speed, spin) of sphere 1 after the impact [m/s, rad/s]."""
    v = np.asarray(state["velocity_m_s"], dtype=float)[0]
    w = np.asarray(state["omega_rad_s"], dtype=float)[0]
    if kind == "wall":
        return np.array([v[0], v[2], w[1]])
    return np.array([v[1], -v[0], w[2]])


def _scaled_difference(a: np.ndarray, b: np.ndarray, speed: float) -> float:
    """Largest difference of the rebounds, speeds over the approach speed and the spin
    over the spin scale ``speed / R`` (so a zero component does not divide)."""
    r = 0.5 * OBLIQUE["particle_diameter_m"]
    scale = np.array([speed, speed, speed / r])
    return float(np.max(np.abs(a - b) / scale))


def liggghts_oblique(kind: str, speed_m_s: float, tangential_speed_m_s: float,
                     tangential_damping: bool) -> dict[str, np.ndarray]:
    """One oblique impact in LIGGGHTS in-process (``oblique_wall.in`` / ``oblique_pair.in``)."""
    from coupling.liggghts import Liggghts

    choice("kind", kind, ("wall", "pair"))
    variables = {**OBLIQUE, "speed_m_s": speed_m_s,
                 "tangential_speed_m_s": tangential_speed_m_s,
                 "tangential_damping": "on" if tangential_damping else "off"}
    with Liggghts() as dem:
        dem.file(DECKS[kind], variables)
        dem.run(OBLIQUE_STEPS, walls="off")
        return {"velocity_m_s": dem.velocities_by_id().copy(),
                "omega_rad_s": dem.omega_by_id().copy()}


def lammps_oblique(impacts: Sequence[tuple[str, float, float, bool]],
                   timeout_s: float = 300.0) -> list[dict[str, Any]]:
    """The impacts ``(kind, speed, tangential speed, dashpot)`` in PyPI LAMMPS, run in a
    child process (:func:`coupling.checks.lammps.main` ``oblique``)."""
    spec = {"material": OBLIQUE, "steps": OBLIQUE_STEPS,
            "damping_ratio": lammps_damping_ratio(),
            "impacts": [list(i) for i in impacts],
            "decks": {k: str(p) for k, p in LAMMPS_DECKS.items()}}
    argv = [sys.executable, "-m", "coupling.checks.lammps", "oblique", json.dumps(spec)]
    proc = subprocess.run(argv, env=child_environment(), capture_output=True, text=True,
                          timeout=timeout_s, check=False, cwd=str(DECK_DIR.parent))
    if proc.returncode != 0:
        raise RuntimeError(f"the LAMMPS child failed (status {proc.returncode}):\n"
                           f"{proc.stderr[-3000:]}")
    return child_json(proc.stdout, ' '.join(argv))


def _case(name: str, measured: float, reference: float, tolerance: float,
          rel_error: float) -> dict[str, Any]:
    return {"case": name, "measured": float(measured), "reference": float(reference),
            "rel_error": float(rel_error), "tolerance": float(tolerance),
            "pass": bool(rel_error <= tolerance)}


def oblique_cases() -> list[dict[str, Any]]:
    """Every oblique case (module docstring).

    A rebound comparison's ``rel_error`` is the largest of its speed differences over the
    approach speed and its spin difference over ``speed / R``; its ``measured`` and
    ``reference`` are the spins [rad/s].  The sliding cases compare ``dv_t`` [m/s].
    """
    return _cases(_runs())[0]


def _runs() -> list[tuple[tuple[str, float, float, bool], np.ndarray, np.ndarray]]:
    """Every impact with the dashpot on and off: (impact, LIGGGHTS rebound, LAMMPS
    rebound)."""
    runs = [(k, vn, vt, d) for k, vn, vt in IMPACTS for d in (True, False)]
    theirs = lammps_oblique(runs)
    return [(run, _rebound(run[0], liggghts_oblique(*run)), _rebound(run[0], lmp))
            for run, lmp in zip(runs, theirs, strict=True)]


def _cases(runs) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The cases and the measured engine differences of :func:`_runs`' impacts."""
    mu, e = OBLIQUE["friction"], OBLIQUE["restitution"]
    cases: list[dict[str, Any]] = []
    differences: list[dict[str, Any]] = []
    for (kind, vn, vt, damp), ours, other in runs:
        label = f"{kind} v_t/v_n = {vt / vn:g}, tangential dashpot {'on' if damp else 'off'}"
        ref_l = _rebound(kind, reference_impact(kind, vn, vt, damp, LIGGGHTS_LAW))
        ref_m = _rebound(kind, reference_impact(kind, vn, vt, damp, LAMMPS_LAW))
        approach = 2.0 * vn if kind == "pair" else vn
        cases.append(_case(f"oblique {label}: LIGGGHTS vs its law (NumPy reference)",
                           ours[2], ref_l[2], TOL_MODEL,
                           _scaled_difference(ours, ref_l, approach)))
        cases.append(_case(f"oblique {label}: LAMMPS vs its law (NumPy reference)",
                           other[2], ref_m[2], TOL_MODEL,
                           _scaled_difference(other, ref_m, approach)))
        differences.append({"impact": label, "liggghts": ours.tolist(),
                            "lammps": other.tolist(),
                            "relative_difference": ((ours - other) / np.abs(other)).tolist()})
        if kind == "wall" and vt / vn > 3.5 * mu * (1.0 + e) and not damp:
            coulomb = mu * (1.0 + e) * vn
            for engine, state in (("LIGGGHTS", ours), ("LAMMPS", other)):
                cases.append(_case(f"oblique {label}: {engine} sliding dv_t = mu (1 + e) v_n "
                                   f"(m/s)", vt - state[0], coulomb, TOL_SLIDING,
                                   abs(vt - state[0] - coulomb) / coulomb))
    return cases, differences


def engine_differences() -> list[dict[str, Any]]:
    """The measured rebounds ``(v_t, v_n, omega)`` of both engines per impact and their
    relative difference (what the two known model differences amount to)."""
    return _cases(_runs())[1]


def law_differences() -> list[dict[str, Any]]:
    """How much each known difference moves the rebound (reference laws only): the
    LIGGGHTS law with LAMMPS' lever arms, and with LAMMPS' Coulomb limit."""
    out = []
    levers = TangentialLaw("radius", "radius", "contact_point", "spring", "project")
    coulomb = TangentialLaw("contact_point", "contact_point", "contact_point",
                            "spring_and_dashpot", "project")
    for kind, vn, vt in IMPACTS:
        base = _rebound(kind, reference_impact(kind, vn, vt, True, LIGGGHTS_LAW))
        row = {"impact": f"{kind} v_t/v_n = {vt / vn:g}", "liggghts": base.tolist()}
        for name, law in (("lever_arm", levers), ("coulomb_limit", coulomb)):
            other = _rebound(kind, reference_impact(kind, vn, vt, True, law))
            row[name] = ((other - base) / np.abs(base)).tolist()
        out.append(row)
    return out
