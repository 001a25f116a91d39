"""``emlbdem validate imb``: Stokes drag of simple cubic sphere arrays vs Zick & Homsy (1982).

One sphere of radius ``a`` sits in a periodic cube of side ``L`` (so phi = 4 pi a^3 /
(3 L^3)); a uniform body force ``G`` drives the fluid (weight ``1 - sum B`` at covered
nodes, Eq. 14) until steady.  The cube side is an integer number of nodes, so ``L`` is
rounded from ``a_target (4 pi / (3 phi))^(1/3)`` and ``a`` recomputed from it to keep phi
exact; the reported ``a_over_dx`` is that radius.

Normalisation (whose force, divided by what)
--------------------------------------------
Zick & Homsy drive the flow by a mean pressure gradient ``beta = -dp/dx``; the
pressure is ``p = -beta x + p'`` with ``p'`` periodic.  Their F is the whole force of the
fluid on a sphere and the momentum balance of the fluid in one cell gives
``F = beta L^3`` (``beta V_f`` on the fluid plus the ``beta V_s`` that the linear part of
p exerts on the sphere surface), so K is a statement about beta and U alone (the
permeability of the array).  Here the driving is a body force G on the fluid and the
pressure is periodic: away from the sphere the lattice momentum equation is
``0 = -grad p' + mu lap u + G``, that of Zick & Homsy with ``beta = G``, so
``F_ZH = G L^3``.  At steady state the IMB force (Eq. 20) balances the body force Eq. 14
puts on the fluid, ``F_IMB = G sum_n (1 - B_n)``, so ``F_ZH = F_IMB L^3 / sum (1 - B)``
(equal to ``G L^3`` to ``balance_tol``).  Not ``F_IMB / (1 - phi)``: that assumes the
lattice forces exactly the geometric fluid volume, but with the Noble-Torczynski weighting
``B_n < eps_n`` at partly covered nodes (measured ``sum B / V_s - 1`` = -47 % at a/dx = 2,
-12 % at 8, tau 0.6) and the extra body force ``G sum (eps - B)`` on the partly covered
shell goes straight into F_IMB; dividing by 1 - phi counts it as drag (+8.9 points of K
at a/dx = 2, +4.9 at 6, phi = 0.216).  That excess is a property of the NT particle force
(its 'buoyancy' under a body force), not of the drag at given beta.  For B = eps both
agree to the sub-cell error (< 0.4 %).

``U`` is the superficial velocity, the volume flux per unit cross-section of the whole
cell (not divided by 1 - phi).  On the lattice it is the total momentum over the total
mass: the mass crossing the plane between x columns i and i+1 in one step is
``sum_{c_x > 0} f*_q(i) - sum_{c_x < 0} f*_q(i+1)`` (post-collision populations), and
the mean of that over the planes is exactly ``sum f* c_x`` (a telescoping sum; measured,
the planes carry the same flux to 3e-6 of it, continuity).  The half-force shift
``- G / 2`` of the solver's velocity does not apply to this total: at steady state the
net force on the fluid (body force minus the IMB force) is zero, so pre- and
post-collision momenta agree; subtracting only ``G sum (1 - B) / 2`` would ignore the
solid term and shifts K by 0.8 % at a/dx = 8 (phi = 0.216).  A (1 - eps)-weighted node
mean is not the flux (it moved K by +0.3 % at a/dx = 8).  ``K = F_ZH / (6 pi mu a U)``.

Steady state
------------
The slowest mode is the mean flow itself: ``M dU/dt = G sum (1 - B) - F``, relaxing with
``T = rho L^3 / (6 pi mu a K) = L^3 / (6 pi nu a K)`` steps (~ a^2 / nu: 7900 steps at
phi = 0.027, a/dx = 8, tau = 0.6), far longer than the viscous time L^2/nu of the
local flow.  K = F/U drifts with that time and can pass a stationary point on its way,
so "K unchanged over 100 steps" alone stopped such a run (phi = 0.027, a/dx = 6, NT) at
25000 steps and -0.20 % error with the fluid still accelerating (force balance -0.53 %).
The run therefore starts from the target superficial velocity (the steady Stokes state is
unique, so the start only shortens the transient) and is steady only when K is
stationary *and* the momentum balance ``F_IMB = G sum (1 - B)`` holds to ``balance_tol``:
for an exponential approach the remaining relative change of U equals that imbalance.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import time
from collections.abc import Sequence

import numpy as np

from lbm.analytic import zick_homsy_drag_factor
from lbm.arguments import choice
from lbm.equilibrium import equilibrium
from lbm.imb import OPERATORS, WEIGHTINGS, IMBCoupling
from lbm.lattice import C

#: The phi values of the validation table (Zick & Homsy 1982, Table 2).
PHIS: tuple[float, ...] = (0.027, 0.064, 0.125, 0.216)
#: Target sphere radii in lattice spacings.
RADII: tuple[float, ...] = (2.0, 3.0, 4.0, 6.0, 8.0)

#: Relaxation time used with each weighting unless one is given.  The drag of both
#: weightings depends strongly on tau at a given a/dx (NBB): the error is the sum of a
#: negative low-resolution part (~ -c2 / a^2, the partly covered shell lets fluid through)
#: and a first-order effective-radius part (~ +c1 / a) whose sign and size depend on tau.
#: Where c1 > 0 the signed error crosses zero and |error| rises again before it falls:
#: at tau = 1.0 (B = eps) from -5.8 % at a/dx = 4 over +0.03 % at 6 to +2.4 % at 8
#: (phi = 0.216), at tau = 0.6 (NT) from -0.13 % at 6 to +0.47 % at 8 (phi = 0.125).  Each
#: weighting is therefore run at a tau at which all four Zick & Homsy phi converge from
#: below, monotonically, over a/dx = 2, 3, 4, 6, 8, with a margin to the crossing
#: (measured, a/dx = 2 -> 8):
#:
#: * B = eps, tau 1.15: -25 -> -0.59 % (phi 0.027), -34 -> -0.91 % (0.064),
#:   -44 -> -1.6 % (0.125), -53 -> -2.5 % (0.216).  At tau 1.1 phi = 0.027 reaches
#:   +0.05 % at a/dx = 8 (the crossing); at 1.3 phi = 0.216 is still -6.9 % there.
#: * Noble-Torczynski, tau 0.7: -15 -> -0.48 %, -24 -> -0.73 %, -37 -> -0.94 %,
#:   -42 -> -1.7 %.  At tau 0.65 phi = 0.027 and 0.125 end at -0.10 % and -0.24 % (near
#:   the crossing), and phi = 0.027 took 4x longer to reach steady state.
#:
#: The price is a larger error at coarse resolution: at a/dx = 4 it is -7.5 to -15 %
#: (eps) and -3.6 to -10 % (NT), against -6 % and -5 % at tau 1.0 / 0.6 for phi = 0.216.
#: Beyond a/dx = 8 the signed error is not measured here; a small positive first-order
#: part could still make it cross zero at larger a.
DEFAULT_TAU: dict[str, float] = {"epsilon": 1.15, "noble_torczynski": 0.7}


def drag_array_case(phi: float, a_over_dx: float, weighting: str = "noble_torczynski", *,
                    tau: float | None = None, operator: str = "nbb",
                    offset: Sequence[float] = (0.0, 0.0, 0.0), subcells: int = 8,
                    reynolds_velocity: float = 1e-4, tol: float = 1e-5,
                    balance_tol: float = 1e-4, check_every: int = 100,
                    max_steps: int = 400_000, precision: str = "float64") -> dict:
    """Steady drag factor K of a simple cubic array (one sphere per periodic cell).

    Parameters
    ----------
    phi : solid volume fraction, one of the Zick & Homsy table points.
    a_over_dx : target sphere radius (lattice spacings).
    weighting, operator : see :class:`lbm.imb.IMBCoupling`.
    tau : BGK relaxation time; default :data:`DEFAULT_TAU` of the weighting.
    offset : shift of the sphere centre from the cell centre (lattice units, x, y, z).
    subcells : sub-points per cell edge of the solid-fraction estimate.
    reynolds_velocity : target superficial velocity (lattice units) used to choose G;
        1e-4 keeps Re = 2 a U / nu below 0.02 (Stokes flow).
    tol : K is stationary when it changes by less than ``tol`` (relative) over
        ``check_every`` steps on two consecutive checks.
    balance_tol : and steady only when also ``|F_IMB / (G sum (1 - B)) - 1| < balance_tol``
        (the mean-flow mode, see the module docstring: the remaining relative change of
        U is about this imbalance, so 1e-4 leaves < 0.01 % in K).
    max_steps : give up (``converged`` False) after this many steps.
    precision : population dtype, ``"float64"`` or ``"float32"`` (the IMB stores the
        populations in it and computes in float64; the momentum sums here are float64).

    Returns
    -------
    dict with phi, a_over_dx (actual), a_target, L, weighting, operator, subcells, tau,
    precision, K, K_ref, rel_error, steps, converged, force_balance
    (F_IMB / (G sum (1 - B)) - 1), seconds.
    """
    k_ref = zick_homsy_drag_factor(phi)
    dtype = np.dtype(choice("precision", precision, ("float64", "float32")))
    if weighting not in DEFAULT_TAU:
        raise ValueError(f"weighting must be one of {list(WEIGHTINGS)}; got {weighting!r}")
    tau = DEFAULT_TAU[weighting] if tau is None else float(tau)
    if not a_over_dx > 0:
        raise ValueError(f"a_over_dx must be > 0; got {a_over_dx!r}")
    n = max(round(a_over_dx * (4.0 * math.pi / (3.0 * phi)) ** (1.0 / 3.0)), 3)
    a = n * (3.0 * phi / (4.0 * math.pi)) ** (1.0 / 3.0)
    shape = (n, n, n)
    cp = IMBCoupling(shape, tau, weighting=weighting, operator=operator, subcells=subcells,
                     dtype=dtype)
    centre = np.full(3, 0.5 * n) + np.asarray(offset, dtype=float)
    cp.set_particles(centre[None, :], [a])
    mu = (tau - 0.5) / 3.0
    g = reynolds_velocity * 6.0 * math.pi * mu * a * k_ref / n**3
    accel = (g, 0.0, 0.0)
    fluid_weight = float((1.0 - cp.weight_field()).sum())
    # start at the target superficial velocity (uniform in the fluid, weight 1 - B): only
    # the transient of the mean-flow mode gets shorter, the steady state is unique
    u0 = np.zeros((3, *shape))
    u0[0] = reynolds_velocity * n**3 / fluid_weight * (1.0 - cp.weight_field())
    f = equilibrium(np.ones(shape), u0).astype(dtype)
    f2 = np.empty_like(f)
    cx = C[:, 0].astype(float)
    t0 = time.perf_counter()
    k_prev = math.nan
    calm = 0
    steps = 0
    k_val = math.nan
    converged = False
    while steps < max_steps:
        for _ in range(check_every):
            cp.step(f, f2, accel)
            f, f2 = f2, f
        steps += check_every
        u_sup = float(np.tensordot(cx, f.astype(np.float64), axes=(0, 0)).sum()
                      / f.sum(dtype=np.float64))
        # F_ZH = beta L^3 with beta = G, from the measured force (module docstring)
        f_zh = cp.force[0, 0] * n**3 / fluid_weight
        k_val = f_zh / (6.0 * math.pi * mu * a * u_sup)
        if not math.isfinite(k_val):
            raise FloatingPointError(f"drag case phi={phi} a={a}: K not finite at step {steps}")
        balance = cp.force[0, 0] / (g * fluid_weight) - 1.0
        stationary = abs(k_val - k_prev) < tol * abs(k_val)
        calm = calm + 1 if stationary and abs(balance) < balance_tol else 0
        k_prev = k_val
        if calm >= 2:
            converged = True
            break
    return {
        "phi": phi, "a_over_dx": a, "a_target": a_over_dx, "L": n, "weighting": weighting,
        "operator": operator, "subcells": subcells, "tau": tau, "precision": dtype.name, "K": float(k_val),
        "K_ref": k_ref,
        "rel_error": float((k_val - k_ref) / k_ref), "steps": steps, "converged": converged,
        "force_balance": float(cp.force[0, 0] / (g * fluid_weight) - 1.0),
        "seconds": time.perf_counter() - t0,
    }


def shipped_settings() -> list[dict]:
    """The IMB settings the bundled scenes run, one entry per distinct setting.

    For every bundled scene with a lattice and particles (explicit or packed): tau, a/dx
    (the smallest radius over dx), weighting, operator and sub-cells per edge.  Scenes that
    share all of them form one entry (``scenes`` lists their names).
    """
    from coupling.scene import bundled_scene, bundled_scene_names

    entries: dict[tuple, dict] = {}
    for name in bundled_scene_names():
        s = bundled_scene(name)
        if s.lattice is None or not s.fluid.enabled:
            continue
        if s.particles:
            diameter = min(p.diameter_m for p in s.particles)
        elif s.packing is not None and s.packing.diameter_m is not None:
            diameter = s.packing.diameter_m
        else:
            continue
        lat = s.lattice
        weighting = {"eps": "epsilon"}.get(lat.imb_weighting, lat.imb_weighting)
        key = (round(s.derived.tau, 12), round(0.5 * diameter / lat.dx_m, 12), weighting,
               lat.solid_operator, lat.subcell_resolution)
        entry = entries.setdefault(key, {
            "scenes": [], "tau": key[0], "a_over_dx": key[1], "weighting": weighting,
            "operator": lat.solid_operator, "subcells": lat.subcell_resolution})
        entry["scenes"].append(name)
    return sorted(entries.values(), key=lambda e: (e["tau"], e["a_over_dx"]))


def shipped_rows(phis: Sequence[float], radii: Sequence[float], *, tol: float = 1e-5,
                 settings: Sequence[dict] | None = None) -> list[dict]:
    """Zick & Homsy at the settings of the bundled scenes (:func:`shipped_settings`).

    For each setting: the table at the scenes' tau over ``radii`` and the scenes' a/dx,
    and, beside it, the error at that a/dx with the weighting's :data:`DEFAULT_TAU` (the
    tau at which the table converges monotonically), both with the scenes' operator and
    sub-cells.

    Returns
    -------
    list of dicts: the setting's fields plus ``rows`` (drag_array_case results at the
    scenes' tau), ``default_tau_rows`` (at the default tau, a/dx of the scenes) and
    ``error_at_shipped`` / ``default_tau_error_at_shipped``: phi -> rel_error at the
    scenes' a/dx.
    """
    out = []
    for st in shipped_settings() if settings is None else settings:
        a_ship = st["a_over_dx"]
        targets = sorted({*map(float, radii), a_ship})
        kw = {"operator": st["operator"], "subcells": st["subcells"], "tol": tol}
        rows = [drag_array_case(phi, a, st["weighting"], tau=st["tau"], **kw)
                for phi in phis for a in targets]
        base = [drag_array_case(phi, a_ship, st["weighting"], **kw) for phi in phis]
        out.append({**st, "rows": rows, "default_tau": DEFAULT_TAU[st["weighting"]],
                    "default_tau_rows": base,
                    "error_at_shipped": {str(r["phi"]): r["rel_error"] for r in rows
                                         if r["a_target"] == a_ship},
                    "default_tau_error_at_shipped": {str(r["phi"]): r["rel_error"]
                                                     for r in base}})
    return out


def _floats(text: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers; got {text!r}") from exc


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``emlbdem validate imb``."""
    parser.add_argument("--json", action="store_true", help="print the table as JSON")
    parser.add_argument("--phi", type=_floats, default=list(PHIS),
                        help=f"comma-separated solid fractions (default {PHIS})")
    parser.add_argument("--radii", type=_floats, default=list(RADII),
                        help=f"comma-separated a/dx targets (default {RADII})")
    parser.add_argument("--weighting", choices=[*WEIGHTINGS, "both"], default="both")
    parser.add_argument("--operator", choices=OPERATORS, default="nbb")
    parser.add_argument("--tau", type=float, default=None,
                        help=f"BGK relaxation time (default per weighting: {DEFAULT_TAU})")
    parser.add_argument("--subcells", type=int, default=8)
    parser.add_argument("--tol", type=float, default=1e-5,
                        help="relative change of K per 100 steps that counts as steady")
    parser.add_argument("--no-shipped", action="store_true",
                        help="leave out the table at the tau and a/dx of the bundled scenes")


def main(args: argparse.Namespace) -> int:
    """Run the table; print JSON rows (``--json``) or a text table."""
    weightings = list(WEIGHTINGS) if args.weighting == "both" else [args.weighting]
    for phi in args.phi:
        zick_homsy_drag_factor(phi)  # raises ValueError naming the table points
    rows = []
    for phi in args.phi:
        for a in args.radii:
            for w in weightings:
                row = drag_array_case(phi, a, w, tau=args.tau, operator=args.operator,
                                      subcells=args.subcells, tol=args.tol)
                rows.append(row)
                if not args.json:
                    print(f"phi={phi:<6} a/dx={row['a_over_dx']:6.3f} L={row['L']:3d} {w:17s}"
                          f" K={row['K']:8.4f} ref={row['K_ref']:6.3f}"
                          f" err={100 * row['rel_error']:+7.2f}% steps={row['steps']}",
                          flush=True)
    summary = acceptance(rows)
    shipped = [] if args.no_shipped else shipped_rows(args.phi, args.radii, tol=args.tol)
    if not args.json:
        for st in shipped:
            print(f"shipped tau = {st['tau']:g}, a/dx = {st['a_over_dx']:g} "
                  f"({', '.join(st['scenes'])}; {st['weighting']}, {st['operator']}, "
                  f"{st['subcells']} sub-cells):")
            for r in st["rows"]:
                print(f"  phi={r['phi']:<6} a/dx={r['a_over_dx']:6.3f} "
                      f"err={100 * r['rel_error']:+7.2f}%")
            for phi, err in st["error_at_shipped"].items():
                print(f"  phi={phi:<6} at a/dx = {st['a_over_dx']:g}: {100 * err:+.2f}% at "
                      f"tau {st['tau']:g}, {100 * st['default_tau_error_at_shipped'][phi]:+.2f}"
                      f"% at the default tau {st['default_tau']:g}")
    if args.json:
        print(json.dumps({"reference": "Zick & Homsy (1982), J. Fluid Mech. 115:13, Table 2",
                          "rows": rows, "acceptance": summary, "shipped": shipped},
                         indent=1))
    else:
        for item in summary:
            print(f"phi={item['phi']:<6} {item['weighting']:17s} |err| at a/dx="
                  f"{item['largest_a_target']}: {100 * item['error_at_largest']:.2f}%"
                  f" (<= 3 %: {item['within_3_percent']}), falls with a/dx:"
                  f" {item['falls_with_resolution']}")
    return 0


def acceptance(rows: Sequence[dict]) -> list[dict]:
    """The acceptance criteria per (phi, weighting): ``|rel_error| <= 3 %`` at the largest
    a/dx and ``|rel_error|`` strictly falling as a/dx grows (reported, not enforced)."""
    out = []
    keys = sorted({(r["phi"], r["weighting"]) for r in rows})
    for phi, w in keys:
        sel = sorted((r for r in rows if r["phi"] == phi and r["weighting"] == w),
                     key=lambda r: r["a_target"])
        errs = [abs(r["rel_error"]) for r in sel]
        out.append({"phi": phi, "weighting": w,
                    "a_targets": [r["a_target"] for r in sel], "abs_errors": errs,
                    "largest_a_target": sel[-1]["a_target"], "error_at_largest": errs[-1],
                    "within_3_percent": bool(errs[-1] <= 0.03),
                    "falls_with_resolution": bool(all(e1 > e2 for e1, e2
                                                      in itertools.pairwise(errs))),
                    "all_converged": all(r["converged"] for r in sel)})
    return out
