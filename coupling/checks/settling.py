"""A sphere settling under gravity in a closed box (``emlbdem validate settling``).

The experiments of ten Cate, Nieuwstad, Derksen & Van den Akker (2002), *Phys. Fluids*
14:4012: a sphere of d = 15 mm and rho_p = 1120 kg/m^3 released from rest in a closed box
of 100 x 100 x 160 mm filled with silicone oil, its lowest point 120 mm above the bottom
(a gap h/d = 8 at release), in four oils:

====  =========  ========  ============  ========
case  rho_f      mu        u_inf         Re
====  =========  ========  ============  ========
E1    970        0.373     0.038 m/s     1.5
E2    965        0.212     0.060 m/s     4.1
E3    962        0.113     0.091 m/s     11.6
E4    960        0.058     0.128 m/s     31.9
====  =========  ========  ============  ========

(``u_inf`` and Re as their Table I; SI units).  Each case runs through the product:
:class:`coupling.driver.CoupledSimulation` with LIGGGHTS, a ``[gravity]`` scene (the
particle's buoyant weight, the inner-fluid correction ``lattice.inner_fluid =
"measured"``), stopped by ``[run.stop_when]`` once the gap to the bottom wall is below one
diameter (the sphere has then passed its peak speed; lubrication and the contact are no
part of the check).  Measured: the peak settling speed and the time the sphere needs to
reach 90 % of it, from the HDF5 record of every step.

The references
--------------
* the peak speed against ``u_inf`` of Table I (:data:`CASES`), with the target
  :data:`TARGET`: within 5 % for E1-E3 at d/dx = 10 and for all four at d/dx = 16;
* where a digitised trace of the experiment is public, its peak speed and its time to
  90 % of it (:data:`TRACES`): E1 from the velocity data of SedFoam's
  ``tutorialsDyM/Py/DATA/tenCate2002velocityRe1.5.csv`` (read off the paper's velocity
  figure), E4 from Lethe's ``examples/sharp-immersed-boundary/sedimentation-1-particle/ten-cate-E4.dat``
  (0.002 s and 0.02 cm/s read-off uncertainty); the time to 90 % is interpolated
  linearly between their points (E4's points are 0.18 s apart there, so +-0.02 s).

Lattice parameters
------------------
The box is rounded to whole lattice spacings (``dx = d / resolution``; 67 x 67 x 107
nodes, i.e. 100.5 x 100.5 x 160.5 mm, at d/dx = 10).  Per case (:func:`lattice_parameters`)
the time step is chosen so that the expected peak speed ``u_inf`` has the lattice Mach
number :data:`MACH_TARGET` (compressibility error ~ Ma^2), and tau follows from Eq. 8,
``tau = 1/2 + 3 nu dt / dx^2``; where that tau falls outside [:data:`TAU_MIN`,
:data:`TAU_MAX`] it is clamped and dt follows from it instead: below TAU_MIN the BGK
collision and the Noble-Torczynski weights (Eq. 16, ``B -> 0`` as ``tau -> 1/2`` on
partly covered nodes) lose accuracy and stability; above TAU_MAX the half-way bounce-back
walls and the IMB boundary slip with tau.  The Mach number then rises above the target
(E4) or falls below it (E1 at d/dx = 16); ``lattice.mach_limit`` is set to leave room for
it.
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lbm.analytic import rayleigh_time_step
from lbm.arguments import integer, real

__all__ = [
    "CASES",
    "MACH_TARGET",
    "TAU_MAX",
    "TAU_MIN",
    "TRACES",
    "SettlingCase",
    "lattice_parameters",
    "peak_and_rise_time",
    "run_case",
    "settling_scene",
]

#: Sphere diameter [m] and density [kg/m^3], box [m], release gap [m], gravity [m/s^2].
DIAMETER_M = 0.015
PARTICLE_DENSITY_KG_M3 = 1120.0
BOX_M = (0.100, 0.100, 0.160)
RELEASE_GAP_M = 0.120
GRAVITY_M_S2 = 9.81
#: Lattice Mach number of u_inf that sets dt (module docstring).
MACH_TARGET = 0.05
#: Bounds of tau (module docstring).
TAU_MIN = 0.55
TAU_MAX = 1.2
#: The check stops once the gap to the bottom wall is below this many diameters.
STOP_GAP_DIAMETERS = 1.0
#: Target of the peak speed against u_inf: within 5 % (E1-E3 at d/dx = 10, all at 16).
TARGET = 0.05


@dataclass(frozen=True)
class SettlingCase:
    """One fluid of ten Cate et al. (2002), Table I."""

    name: str
    fluid_density_kg_m3: float
    viscosity_pa_s: float
    u_inf_m_s: float
    """Terminal speed of Table I [m/s]."""
    seconds: float
    """Longest simulated time [s]: well past the landing of the experiment (the run
    stops one diameter above the bottom)."""

    @property
    def kinematic_viscosity_m2_s(self) -> float:
        """nu = mu / rho_f [m^2/s]."""
        return self.viscosity_pa_s / self.fluid_density_kg_m3

    @property
    def reynolds(self) -> float:
        """Re = rho_f u_inf d / mu."""
        return self.fluid_density_kg_m3 * self.u_inf_m_s * DIAMETER_M / self.viscosity_pa_s


#: The four fluids (Table I); ``seconds`` is 1.5 x the fall of 105 mm at u_inf, plus 0.5 s.
CASES: dict[str, SettlingCase] = {
    c.name: c for c in (
        SettlingCase("E1", 970.0, 0.373, 0.038, 4.6),
        SettlingCase("E2", 965.0, 0.212, 0.060, 3.2),
        SettlingCase("E3", 962.0, 0.113, 0.091, 2.3),
        SettlingCase("E4", 960.0, 0.058, 0.128, 1.8),
    )
}

#: Peak speed [m/s] and time to 90 % of it [s] of the digitised experimental traces
#: (module docstring): E1 peaks at 0.03828 m/s (t = 1.56 s) and passes 0.03445 m/s
#: between 0.383 s (0.03282) and 0.539 s (0.03507); E4 peaks at 0.12315 m/s (0.87-0.96 s)
#: and passes 0.11084 m/s between 0.286 s (0.09687) and 0.467 s (0.11172).
TRACES: dict[str, dict[str, float]] = {
    "E1": {"peak_m_s": 0.03828, "t90_s": 0.497},
    "E4": {"peak_m_s": 0.12315, "t90_s": 0.456},
}


def lattice_parameters(case: SettlingCase, dx_m: float, mach: float = MACH_TARGET
                       ) -> tuple[float, float]:
    """``(tau, dt_s)`` of a case at lattice spacing ``dx_m`` for the lattice Mach number
    ``mach`` of ``u_inf`` (module docstring)."""
    dx = real("dx_m", dx_m, gt=0)
    ma = real("mach", mach, gt=0, le=0.3)
    nu = case.kinematic_viscosity_m2_s
    cs = 1.0 / math.sqrt(3.0)
    dt = ma * cs * dx / case.u_inf_m_s
    tau = 0.5 + 3.0 * nu * dt / dx ** 2
    if not TAU_MIN <= tau <= TAU_MAX:
        tau = min(max(tau, TAU_MIN), TAU_MAX)
        dt = (tau - 0.5) * dx ** 2 / (3.0 * nu)
    return tau, dt


def settling_scene(case: SettlingCase, resolution: int, *, seconds: float | None = None,
                   mach: float = MACH_TARGET, tau: float | None = None,
                   inner_fluid: str = "measured", operator: str = "nbb") -> dict[str, Any]:
    """The scene of one case at ``resolution = d / dx`` (a dict for
    :func:`coupling.scene.scene_from_dict`); ``seconds`` shortens the run; ``mach`` (or a
    fixed ``tau``, dt then from Eq. 8), ``inner_fluid`` and ``operator``
    (``lattice.solid_operator``) vary the model."""
    res = integer("resolution", resolution, ge=4)
    dx = DIAMETER_M / res
    box = [round(length / dx) * dx for length in BOX_M]
    if tau is None:
        tau, dt = lattice_parameters(case, dx, mach)
    else:
        tau = real("tau", tau, gt=0.5)
        dt = (tau - 0.5) * dx ** 2 / (3.0 * case.kinematic_viscosity_m2_s)
    ma = case.u_inf_m_s * dt / dx * math.sqrt(3.0)
    # a soft contact (the run stops a diameter above the bottom); the substeps keep
    # dt_DEM below 0.1 of the sphere's Rayleigh time (0.45 ms at E = 1e7 Pa)
    material = {"youngs_modulus_pa": 1.0e7, "poisson_ratio": 0.3, "restitution": 0.5,
                "friction": 0.3}
    rayleigh_s = rayleigh_time_step(0.5 * DIAMETER_M, PARTICLE_DENSITY_KG_M3,
                                    material["youngs_modulus_pa"], material["poisson_ratio"])
    substeps = max(1, math.ceil(dt / (0.1 * rayleigh_s)))
    r = 0.5 * DIAMETER_M
    return {
        "description": f"ten Cate et al. (2002) {case.name}: a 15 mm sphere settling "
                       f"from rest in a closed box, d/dx = {res}",
        "domain": {"kind": "box", "size_m": box, "wall_material": "sphere"},
        "fluid": {"density_kg_m3": case.fluid_density_kg_m3,
                  "viscosity_pa_s": case.viscosity_pa_s},
        "lattice": {"dx_m": dx, "tau": tau, "mach_limit": min(1.0, max(0.1, 1.5 * ma)),
                    "inner_fluid": inner_fluid, "solid_operator": operator},
        "particles": [{"position_m": [0.5 * box[0], 0.5 * box[1], RELEASE_GAP_M + r],
                       "diameter_m": DIAMETER_M, "density_kg_m3": PARTICLE_DENSITY_KG_M3,
                       "material": "sphere"}],
        "materials": {"sphere": material},
        "dem": {"substeps": substeps},
        "gravity": {"acceleration_m_s2": [0.0, 0.0, -GRAVITY_M_S2]},
        "run": {"seconds": case.seconds if seconds is None else seconds,
                "stop_when": {"wall": "zlo",
                              "gap_below_m": STOP_GAP_DIAMETERS * DIAMETER_M}},
        "output": {"particles_interval": 1},
    }


def peak_and_rise_time(time_s: np.ndarray, speed_m_s: np.ndarray) -> tuple[float, float]:
    """Peak of a speed series and the first time it reaches 90 % of it (linear
    interpolation between records), ``(peak_m_s, t90_s)``."""
    t = np.asarray(time_s, dtype=float)
    u = np.asarray(speed_m_s, dtype=float)
    k = int(np.argmax(u))
    peak = float(u[k])
    level = 0.9 * peak
    i = int(np.argmax(u >= level))
    if i == 0:
        return peak, float(t[0])
    frac = (level - u[i - 1]) / (u[i] - u[i - 1])
    return peak, float(t[i - 1] + frac * (t[i] - t[i - 1]))


def run_case(case: SettlingCase, resolution: int, out_dir: str | Path, *,
             seconds: float | None = None, progress: bool = False,
             **model: Any) -> dict[str, Any]:
    """Run one case through the coupled driver and measure it (module docstring);
    ``model`` are the keywords of :func:`settling_scene` that vary the model.

    Returns
    -------
    dict
        ``case``, ``resolution``, lattice ``tau``, ``dt_s``, ``nodes``, ``status``, the
        measured ``peak_m_s`` and ``t90_s``, ``u_inf_m_s`` and ``peak_error`` (relative
        to it), the trace's ``trace_peak_m_s`` / ``trace_t90_s`` and the errors against
        them where a trace exists, ``steps`` and ``wall_s``.
    """
    from coupling.driver import CoupledSimulation
    from coupling.output import open_results
    from coupling.scene import scene_from_dict

    scene = scene_from_dict(settling_scene(case, resolution, seconds=seconds, **model),
                            source=f"settling {case.name}")
    out = Path(out_dir)
    t0 = time.perf_counter()
    with CoupledSimulation(scene, out, progress=progress, health_interval=100) as sim:
        summary = sim.run()
    wall = time.perf_counter() - t0
    with open_results(out / "results.h5") as f:
        t = f["particles/time_s"][:]
        vz = f["particles/velocity_m_s"][:, 0, 2]
    peak, t90 = peak_and_rise_time(t, -vz)
    d = scene.derived
    row: dict[str, Any] = {
        "case": case.name, "resolution": resolution, "reynolds": case.reynolds,
        "tau": d.tau, "dt_s": d.lbm_dt_s, "nodes": list(d.nodes),
        "inner_fluid": scene.lattice.inner_fluid, "operator": scene.lattice.solid_operator,
        "mach": case.u_inf_m_s * d.lbm_dt_s / scene.lattice.dx_m * math.sqrt(3.0),
        "status": summary.status, "steps": summary.steps, "simulated_s": summary.simulated_s,
        "peak_m_s": peak, "t90_s": t90, "u_inf_m_s": case.u_inf_m_s,
        "peak_error": peak / case.u_inf_m_s - 1.0, "wall_s": wall,
    }
    trace = TRACES.get(case.name)
    if trace is not None:
        row.update(trace_peak_m_s=trace["peak_m_s"], trace_t90_s=trace["t90_s"],
                   trace_peak_error=peak / trace["peak_m_s"] - 1.0,
                   trace_t90_error=t90 / trace["t90_s"] - 1.0)
    return row


def acceptance(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Each row against the target: |peak_error| <= :data:`TARGET` where the target
    applies (E1-E3 at d/dx >= 10, E4 at d/dx >= 16)."""
    out = []
    for row in rows:
        applies = row["resolution"] >= 16 or (row["resolution"] >= 10 and row["case"] != "E4")
        out.append({"case": row["case"], "resolution": row["resolution"],
                    "target_applies": applies,
                    "within_target": abs(row["peak_error"]) <= TARGET})
    return out


def _cases(text: str) -> list[str]:
    names = [c.strip().upper() for c in text.split(",") if c.strip()]
    bad = [n for n in names if n not in CASES]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"--cases: unknown {bad or text!r} (allowed: "
                                         f"{', '.join(CASES)})")
    return names


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``emlbdem validate settling``."""
    parser.add_argument("--json", action="store_true", help="print the table as JSON")
    parser.add_argument("--resolution", type=int, default=10,
                        help="lattice spacings per diameter d/dx (10: CI, 16: the full table)")
    parser.add_argument("--cases", type=_cases, default=list(CASES),
                        help="comma-separated cases (default E1,E2,E3,E4)")
    parser.add_argument("--seconds", type=float, default=None,
                        help="shorten each run to this simulated time [s]")
    parser.add_argument("--out", type=Path, default=None,
                        help="folder for the runs' outputs (default: a temporary one)")
    parser.add_argument("--mach", type=float, default=MACH_TARGET,
                        help=f"lattice Mach number of u_inf that sets dt (default "
                             f"{MACH_TARGET}; tau clamped to [{TAU_MIN}, {TAU_MAX}])")
    parser.add_argument("--tau", type=float, default=None,
                        help="a fixed tau for every case instead (dt from Eq. 8)")
    parser.add_argument("--inner-fluid", choices=("measured", "none"), default="measured",
                        help="lattice.inner_fluid (default measured)")
    parser.add_argument("--operator", choices=("nbb", "sp", "hbb"), default="nbb",
                        help="lattice.solid_operator (default nbb, Eq. 17)")


def _row_line(name: str, resolution: int, row: dict) -> str:
    """One case of ``validate settling`` as a line of text (with the digitised trace's
    errors where the case has a trace)."""
    extra = ""
    if "trace_t90_s" in row:
        extra = (f"  trace: peak {100 * row['trace_peak_error']:+.1f} %, "
                 f"t90 {row['trace_t90_s']:.3f} s ({100 * row['trace_t90_error']:+.1f} %)")
    return (f"{name} d/dx={resolution} tau={row['tau']:.3f} Ma={row['mach']:.3f}: peak "
            f"{row['peak_m_s']:.4f} m/s vs u_inf {row['u_inf_m_s']:.3f} "
            f"({100 * row['peak_error']:+.1f} %), t90 {row['t90_s']:.3f} s{extra}  "
            f"[{row['steps']} steps, {row['wall_s']:.0f} s]")


def main(args: argparse.Namespace) -> int:
    """Run the cases; print JSON (``--json``) or a text table; 1 if a target is missed."""
    integer("--resolution", args.resolution, ge=4)
    rows = []
    with tempfile.TemporaryDirectory(prefix="emlbdem-settling-") as tmp:
        base = Path(args.out) if args.out is not None else Path(tmp)
        for name in args.cases:
            knob = f"tau{args.tau:g}" if args.tau is not None else f"ma{args.mach:g}"
            tag = f"{name}_d{args.resolution}_{args.inner_fluid}_{args.operator}_{knob}"
            row = run_case(CASES[name], args.resolution, base / tag, seconds=args.seconds,
                           mach=args.mach, tau=args.tau, inner_fluid=args.inner_fluid,
                           operator=args.operator)
            rows.append(row)
            if not args.json:
                print(_row_line(name, args.resolution, row), flush=True)
    summary = acceptance(rows)
    if args.json:
        print(json.dumps({"reference": "ten Cate et al. (2002), Phys. Fluids 14:4012",
                          "cases": {n: asdict(CASES[n]) for n in args.cases},
                          "rows": rows, "acceptance": summary}, indent=1))
    missed = [a for a in summary if a["target_applies"] and not a["within_target"]]
    return 1 if missed else 0
