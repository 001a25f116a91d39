"""``emlbdem reproduce {single,cluster,fracture,snr,all}``: the studies of Leonardi et al. (2016).

Each study writes PNG figures, CSV data and a section of ``OUT/report.md`` that puts our
numbers beside the paper's:

``single``   Sec. 3.1, Fig. 3: one particle at the centre of the closed cubic box of the
             bundled ``default`` scene; ``q x E0`` at 50 Hz and ``E0 x f`` at q = 1e-15 C;
             steady displacement and velocity amplitudes along the field from the last two of
             five cycles (:func:`fit_oscillation`), beside the oscillating-sphere reference
             (:func:`lbm.analytic.oscillating_sphere_response`), and the checks of the paper's
             findings (i)-(iv) (:func:`finding_checks`).
``cluster``  Sec. 3.2, Fig. 4: the same for the five particles of the ``five_particles`` scene,
             amplitudes averaged over the particles.
``fracture`` Sec. 4, Figs. 5-6, Tables 1-3: the bundled fracture scenes at 10 % and 35 % solid
             fraction, E0 = 1e10 N/C, q = 1e-15 C, f = 25/50/75 Hz; wall measures by
             :func:`coupling.studies.snr.wall_trace_measures`.  When the coupled fracture scene cannot
             run (no bundled scene, or the driver refuses it) the report says NOT RUN and why.
``snr``      Sec. 4.2, Fig. 7: geophone SNR (Eqs. 25-28, :mod:`coupling.studies.snr`) from our fracture
             wall data, or -- labelled as such -- from the paper's Tables 1-2.

Sweep points run through :func:`coupling.studies.sweep.run_sweep` (dask LocalCluster of worker
processes, or ``--scheduler``), each in its own subprocess; finished points are kept in
``OUT/<study>/points`` so an interrupted study resumes.

Scales (:data:`SCALES`): ``paper`` uses the bundled scenes as they are (48^3 nodes, dx = 50 um,
a/dx = 5, E0 in 1e6..1e12 N/C by decades, f in 25/50/75/100 Hz); ``ci`` coarsens the lattice to
24^3 (dx = 100 um, a/dx = 2.5, dt = 2.5e-4 s, tau = 0.575), takes E0 in {1e6, 1e9, 1e12} N/C and
f in {25, 50, 100} Hz, and softens the DEM contact modulus to 1e7 Pa (60 instead of 600 DEM
substeps per LBM step at the Rayleigh limit; the free particles of these studies touch nothing
except in the points flagged ``wall-contact``).

Fracture runs at ``paper`` scale are the bundled ``fracture_10`` / ``fracture_35`` scenes at full
length (five cycles, dx = 12.5 um -> 80 x 80 x 46 nodes, dt = 2.5e-7 s, tau = 0.98, DEM
modulus 1e9 Pa, 4 substeps: 800,000 / 400,000 / 266,667 LBM steps per 25 / 50 / 75 Hz run).  At
``ci`` scale they are shrunk, and only in these ways: one field cycle instead of five;
dx = 50 um (20 x 20 x 13 nodes, 2 nodes per particle diameter instead of 8); dt = 1e-5 s (tau = 1.70, lattice Mach estimate 0.035); DEM modulus 1e7 Pa (Rayleigh time
4.3 us; 15 substeps -> dt_DEM = 0.15 t_R).  Walls, packing (86 / 301 spheres of the bundled
scenes, packed once and shared by the points via ``packing.state_path``), fluid (the bundled
gel, mu = 0.1 Pa s, which the bundled scenes need for the Mach pre-flight to pass), charge,
field amplitude and body force are the bundled scenes'.

The particle and fluid values the paper leaves unstated come from the bundled scenes, which
use :mod:`coupling.studies.parameters` (quartz 2650 kg/m^3, slickwater/water 1000 kg/m^3 and 1 mPa s);
:class:`Physical` overrides them.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import csv
import dataclasses
import itertools
import json
import math
import os
import platform
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from coupling.signals import fit_sinusoid_drift
from lbm.arguments import choice, real

__all__ = [
    "PAPER_FORCE_10PCT_N",
    "SCALES",
    "STUDIES",
    "Physical",
    "ScaleSpec",
    "finding_checks",
    "fit_oscillation",
    "fracture_points",
    "oscillation_measures",
    "oscillation_points",
    "run_studies",
    "wall_measures",
]

#: The studies, in the order ``all`` runs them.
STUDIES = ("single", "cluster", "fracture", "snr")
#: Force the paper needed to move a particle by about 10 % of its radius (Sec. 3.1) [N].
PAPER_FORCE_10PCT_N = 1.0e-6
#: Charges of the paper's Fig. 3 (a)-(b) [C].
PAPER_CHARGES_C = (1.0e-12, 1.0e-15, 1.0e-18)
#: Charge of the frequency series of Fig. 3 (c)-(d) [C].
FREQUENCY_SERIES_CHARGE_C = 1.0e-15
#: Field cycles per run, "five cycles" (Sec. 3.1).
CYCLES = 5.0
#: Cycles at the end of a run used for the steady amplitudes.
FIT_CYCLES = 2.0
#: Fracture runs: field amplitude [N/C], charge [C], frequencies [Hz] (Tables 1-2).
FRACTURE_FIELD_N_C = 1.0e10
FRACTURE_CHARGE_C = 1.0e-15
FRACTURE_FREQUENCIES_HZ = (25.0, 50.0, 75.0)
FRACTURE_SCENES = {0.10: "fracture_10", 0.35: "fracture_35"}


@dataclass(frozen=True)
class ScaleSpec:
    """Sizes of one ``--scale``.

    Attributes
    ----------
    name : ``"ci"`` or ``"paper"``.
    fields_n_c : E0 values of the sweeps [N/C].
    frequencies_hz : f values of the frequency series [Hz] (50 Hz is the q x E0 sweep's).
    dx_m, dt_s : lattice spacing [m] and LBM step [s]; None: the bundled scene's.
    dem_substeps : DEM steps per LBM step; None: the bundled scene's.
    dem_youngs_modulus_pa : DEM contact modulus of the particles and walls [Pa]; None: the
        bundled scene's (1e9 Pa, :class:`coupling.studies.parameters.PaperDefaults`).
    fracture_cycles : field cycles of each fracture run.
    """

    name: str
    fields_n_c: tuple[float, ...]
    frequencies_hz: tuple[float, ...]
    dx_m: float | None = None
    dt_s: float | None = None
    dem_substeps: int | None = None
    dem_youngs_modulus_pa: float | None = None
    fracture_cycles: float = 5.0
    """Field cycles of each fracture run (the paper's five at ``paper`` scale)."""
    fracture_dx_m: float | None = None
    """Lattice spacing of the fracture runs [m]; None: the bundled scenes' 12.5 um."""
    fracture_dt_s: float | None = None
    """LBM step of the fracture runs [s]; None: the bundled scenes' 2.5e-7 s."""
    fracture_dem_substeps: int | None = None
    """DEM steps per LBM step of the fracture runs; None: the bundled scenes' 4."""
    fracture_frequencies_hz: tuple[float, ...] = (25.0, 50.0, 75.0)
    """Field frequencies of the fracture runs [Hz] (Tables 1-2: 25, 50, 75)."""


#: The two scales (see the module docstring).
SCALES: Mapping[str, ScaleSpec] = {
    "ci": ScaleSpec("ci", fields_n_c=(1e6, 1e9, 1e12), frequencies_hz=(25.0, 50.0, 100.0),
                    dx_m=1.0e-4, dt_s=2.5e-4, dem_substeps=60, dem_youngs_modulus_pa=1.0e7,
                    fracture_cycles=1.0, fracture_dx_m=5.0e-5, fracture_dt_s=1.0e-5,
                    fracture_dem_substeps=15),
    "paper": ScaleSpec("paper", fields_n_c=(1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12),
                       frequencies_hz=(25.0, 50.0, 75.0, 100.0)),
}


@dataclass(frozen=True)
class Physical:
    """Overrides of the particle and fluid values (None: the bundled scene's, which are
    those of :mod:`coupling.studies.parameters`)."""

    particle_diameter_m: float | None = None
    particle_density_kg_m3: float | None = None
    fluid_density_kg_m3: float | None = None
    viscosity_pa_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("particle_diameter_m", "particle_density_kg_m3", "fluid_density_kg_m3",
                     "viscosity_pa_s"):
            v = getattr(self, name)
            if v is not None:
                real(f"Physical.{name}", v, gt=0)


# --------------------------------------------------------------------------- analysis


def fit_oscillation(time_s: np.ndarray, signal: np.ndarray, frequency_hz: float,
                    ) -> tuple[float, float]:
    """Least-squares fit ``s(t) = A sin(wt) + B cos(wt) + c + d t`` at the drive frequency.

    Parameters
    ----------
    time_s : sample times [s], shape (n,), n >= 5.
    signal : samples, shape (n,) (displacement [m] or velocity [m/s]).
    frequency_hz : drive frequency f [Hz], w = 2 pi f.

    Returns
    -------
    amplitude, residual_rel
        ``hypot(A, B)`` (units of ``signal``) and the rms residual over that amplitude.
    """
    t = np.asarray(time_s, dtype=float)
    s = np.asarray(signal, dtype=float)
    if t.ndim != 1 or t.shape != s.shape or t.size < 5:
        raise ValueError(f"time_s and signal must be 1-D of one length >= 5, got {t.shape} "
                         f"and {s.shape}")
    real("frequency_hz", frequency_hz, gt=0)
    amp, _psi, _drift, resid_rel = fit_sinusoid_drift(t, s, 2.0 * math.pi * frequency_hz)
    return amp, resid_rel


def _analytic(scene: Any) -> tuple[float, float]:
    from lbm.analytic import oscillating_sphere_response

    pt = scene.particles[0]
    f0 = abs(pt.charge_c) * math.hypot(*scene.electric.amplitude_n_c)
    r = oscillating_sphere_response(f0, 2.0 * math.pi * scene.electric.frequency_hz,
                                    0.5 * pt.diameter_m, pt.density_kg_m3,
                                    scene.fluid.density_kg_m3, scene.fluid.viscosity_pa_s)
    return r.displacement_amplitude_m, r.velocity_amplitude_m_s


def oscillation_measures(scene: Any, results_h5: str | os.PathLike[str]) -> dict[str, Any]:
    """Steady displacement/velocity amplitudes along the field of every particle of a run.

    The position and velocity projected on the field direction are fitted over the last
    :data:`FIT_CYCLES` cycles (:func:`fit_oscillation`, sinusoid at the drive frequency plus a
    linear drift, which absorbs the slowly decaying start-up drift).  Wall contact: any
    nonzero wall force in the run, or a particle surface reaching a wall.

    Returns
    -------
    dict
        ``displacement_amplitude_m``, ``velocity_amplitude_m_s`` (means over particles),
        ``*_per_particle`` lists, ``fit_residual_rel`` (largest), ``wall_contact`` (bool),
        ``max_wall_force_n``, ``min_wall_gap_m``, ``analytic_displacement_m``,
        ``analytic_velocity_m_s`` (single free sphere, unbounded fluid) and
        ``force_amplitude_n`` = |q| |E0|.
    """
    from coupling.output import open_results

    freq = scene.electric.frequency_hz
    e = np.asarray(scene.electric.amplitude_n_c, dtype=float)
    e_hat = e / np.linalg.norm(e)
    with open_results(results_h5) as h5:
        t = h5["particles/time_s"][:]
        pos = h5["particles/position_m"][:]
        vel = h5["particles/velocity_m_s"][:]
        wall_max = 0.0
        for name in h5["walls"]:
            if name in ("step", "time_s"):
                continue
            wall_max = max(wall_max, float(np.abs(h5["walls"][name][:]).max(initial=0.0)))
    duration = scene.derived.duration_s
    sel = t >= duration - FIT_CYCLES / freq - 1e-12
    xs = pos[sel] @ e_hat
    vs = vel[sel] @ e_hat
    disp, velo, resid = [], [], 0.0
    for i in range(pos.shape[1]):
        a, r1 = fit_oscillation(t[sel], xs[:, i], freq)
        b, r2 = fit_oscillation(t[sel], vs[:, i], freq)
        disp.append(a)
        velo.append(b)
        resid = max(resid, r1, r2)
    radii = np.array([0.5 * p.diameter_m for p in scene.particles])
    ext = np.asarray(scene.domain.extent_m)
    gaps = np.minimum(pos - radii[None, :, None], ext - radii[None, :, None] - pos)
    min_gap = float(gaps.min())
    x_an, u_an = _analytic(scene)
    pt = scene.particles[0]
    return {
        "displacement_amplitude_m": float(np.mean(disp)),
        "velocity_amplitude_m_s": float(np.mean(velo)),
        "displacement_per_particle_m": disp,
        "velocity_per_particle_m_s": velo,
        "fit_residual_rel": resid,
        "wall_contact": bool(wall_max > 0.0 or min_gap <= 0.0),
        "max_wall_force_n": wall_max,
        "min_wall_gap_m": min_gap,
        "analytic_displacement_m": x_an,
        "analytic_velocity_m_s": u_an,
        "force_amplitude_n": abs(pt.charge_c) * float(np.linalg.norm(e)),
    }


def wall_measures(scene: Any, results_h5: str | os.PathLike[str]) -> dict[str, Any]:
    """Tables 1-2 measures of both fracture walls plus a decimated trace for Fig. 6.

    The wall-normal (z) force on the ``upper`` and ``lower`` walls goes through
    :func:`coupling.studies.snr.wall_trace_measures` with the slot's plan area ``Lx Ly``; keys
    ``<wall>_<measure>`` for its measures, ``<wall>_contact_fraction`` (share of the samples
    with nonzero force), ``trace_time_s`` and ``trace_<wall>_n`` (at most ~2000 samples).
    """
    from coupling.output import open_results
    from coupling.studies.snr import wall_trace_measures

    freq = scene.electric.frequency_hz
    area = scene.domain.length_x_m * scene.domain.length_y_m
    out: dict[str, Any] = {}
    with open_results(results_h5) as h5:
        t = h5["walls/time_s"][:]
        stride = max(1, t.size // 2000)
        out["trace_time_s"] = t[::stride].tolist()
        for wall in ("upper", "lower"):
            fz = h5["walls"][wall][:, 2]
            for k, v in wall_trace_measures(t, fz, area, freq).items():
                out[f"{wall}_{k}"] = v
            out[f"{wall}_contact_fraction"] = float(np.count_nonzero(fz)) / fz.size
            out[f"trace_{wall}_n"] = fz[::stride].tolist()
    return out


# --------------------------------------------------------------------------- points


def _override_steps(d: dict[str, Any], dx_m: float | None, dt_s: float | None,
                    dem_substeps: int | None) -> None:
    """Set a scene dict's lattice spacing, LBM step and DEM substeps (None: keep the scene's).

    A given ``dt_s`` replaces ``lattice.tau``; given substeps replace ``dem.dt_s`` and set
    the EM interval to one evaluation per LBM step.
    """
    if dx_m is not None:
        d["lattice"]["dx_m"] = dx_m
    if dt_s is not None:
        d["lattice"].pop("tau", None)
        d["lattice"]["dt_s"] = dt_s
    if dem_substeps is not None:
        d["dem"].pop("dt_s", None)
        d["dem"]["substeps"] = dem_substeps
        d["dem"]["em_interval"] = dem_substeps


def _base_scene(name: str, scale: ScaleSpec, phys: Physical) -> dict[str, Any]:
    from coupling.scene import bundled_scene

    d = copy.deepcopy(bundled_scene(name).to_dict())
    _override_steps(d, scale.dx_m, scale.dt_s, scale.dem_substeps)
    if scale.dem_youngs_modulus_pa is not None:
        for m in d["materials"].values():
            m["youngs_modulus_pa"] = scale.dem_youngs_modulus_pa
    if phys.fluid_density_kg_m3 is not None:
        d["fluid"]["density_kg_m3"] = phys.fluid_density_kg_m3
    if phys.viscosity_pa_s is not None:
        d["fluid"]["viscosity_pa_s"] = phys.viscosity_pa_s
    for p in d.get("particles", []):
        if phys.particle_diameter_m is not None:
            p["diameter_m"] = phys.particle_diameter_m
        if phys.particle_density_kg_m3 is not None:
            p["density_kg_m3"] = phys.particle_density_kg_m3
    d["output"].update(fields_interval=0, vtk=False, checkpoint_interval=0)
    return d


def _tag(x: float) -> str:
    return f"{x:.0e}".replace("e-0", "e-").replace("e+0", "e+")


def oscillation_points(study: str, scale: ScaleSpec, phys: Physical = Physical(),
                       ) -> list[Any]:
    """Sweep points of the ``single`` or ``cluster`` study.

    ``q x E0`` at 50 Hz for q in :data:`PAPER_CHARGES_C`, and ``E0 x f`` at
    :data:`FREQUENCY_SERIES_CHARGE_C`; each (q, E0, f) once.
    """
    from coupling.studies.sweep import SweepPoint

    if study not in ("single", "cluster"):
        raise ValueError(f"study must be 'single' or 'cluster', got {study!r}")
    base = _base_scene("default" if study == "single" else "five_particles", scale, phys)
    combos: list[tuple[float, float, float]] = []
    for q in PAPER_CHARGES_C:
        combos += [(q, e0, 50.0) for e0 in scale.fields_n_c]
    for f in scale.frequencies_hz:
        combos += [(FREQUENCY_SERIES_CHARGE_C, e0, f) for e0 in scale.fields_n_c]
    seen: set[tuple[float, float, float]] = set()
    points = []
    for q, e0, f in combos:
        if (q, e0, f) in seen:
            continue
        seen.add((q, e0, f))
        d = copy.deepcopy(base)
        for p in d["particles"]:
            p["charge_c"] = q
        d["fields"]["electric"].update(amplitude_n_c=[e0, 0.0, 0.0], frequency_hz=f,
                                       phase_rad=0.0)
        d["run"] = {"cycles": CYCLES}
        dt = d["lattice"]["dt_s"]
        steps_per_cycle = 1.0 / (f * dt)
        d["output"]["particles_interval"] = max(1, int(steps_per_cycle // 40))
        key = f"{study}_q{_tag(q)}_E{_tag(e0)}_f{f:g}"
        points.append(SweepPoint(key=key, scene=d,
                                 analysis="coupling.studies.reproduce:oscillation_measures",
                                 params={"charge_c": q, "field_n_c": e0, "frequency_hz": f,
                                         "force_n": q * e0}))
    return points


def fracture_availability() -> tuple[bool, str]:
    """Whether both bundled fracture scenes exist; the reason when not."""
    from coupling.scene import bundled_scene_names

    names = bundled_scene_names()
    missing = [n for n in FRACTURE_SCENES.values() if n not in names]
    if missing:
        return False, (f"the bundled fracture scenes {missing} do not exist yet "
                       f"(bundled: {', '.join(names)})")
    return True, ""


def fracture_points(scale: ScaleSpec,
                    packed_states: Mapping[float, str | os.PathLike[str]] | None = None,
                    ) -> list[Any]:
    """Sweep points of the fracture study (both fractions x the scale's frequencies).

    Each point is a bundled fracture scene with E0 = :data:`FRACTURE_FIELD_N_C` along z (across
    the slot), q = :data:`FRACTURE_CHARGE_C`, ``scale.fracture_cycles`` field cycles, and the
    scale's fracture lattice and DEM modulus (:class:`ScaleSpec`).

    Parameters
    ----------
    scale : the sizes.
    packed_states : solid fraction -> ``packed_state.npz`` of that fraction's packing; the
        points load it (``packing.state_path``) instead of each packing the slot again.  None:
        each point packs (the driver caches the packing in the point's folder).
    """
    from coupling.scene import bundled_scene
    from coupling.studies.sweep import SweepPoint

    points = []
    for svf, name in FRACTURE_SCENES.items():
        base = copy.deepcopy(bundled_scene(name).to_dict())
        if scale.dem_youngs_modulus_pa is not None:
            for m in base["materials"].values():
                m["youngs_modulus_pa"] = min(m["youngs_modulus_pa"],
                                             scale.dem_youngs_modulus_pa)
        _override_steps(base, scale.fracture_dx_m, scale.fracture_dt_s,
                        scale.fracture_dem_substeps)
        base["packing"]["charge_c"] = FRACTURE_CHARGE_C
        if packed_states is not None:
            base["packing"] = {k: v for k, v in base["packing"].items()
                               if k not in ("solid_fraction", "diameter_m")}
            base["packing"]["state_path"] = str(Path(packed_states[svf]).resolve())
        dt = float(base["lattice"]["dt_s"])
        for f in scale.fracture_frequencies_hz:
            d = copy.deepcopy(base)
            d.setdefault("fields", {})["electric"] = {
                "amplitude_n_c": [0.0, 0.0, FRACTURE_FIELD_N_C], "frequency_hz": f,
                "phase_rad": 0.0}
            d["run"] = {"cycles": scale.fracture_cycles}
            # particle records: ~200 per run (the wall forces are written every step anyway)
            steps = scale.fracture_cycles / (f * dt)
            d["output"].update(fields_interval=0, vtk=False, checkpoint_interval=0,
                               particles_interval=max(1, int(steps // 200)))
            points.append(SweepPoint(key=f"fracture_svf{round(100 * svf)}_f{f:g}", scene=d,
                                     analysis="coupling.studies.reproduce:wall_measures",
                                     params={"svf": svf, "frequency_hz": f}))
    return points


# --------------------------------------------------------------------------- findings


def _ok(rec: Mapping[str, Any]) -> bool:
    return rec["status"] == "ok" and not rec["measures"].get("wall_contact", False)


def _label(rec: Mapping[str, Any]) -> str:
    if rec["status"] == "ok":
        return "wall-contact" if rec["measures"].get("wall_contact") else "ok"
    return rec["status"]


def finding_checks(records: Sequence[Mapping[str, Any]], radius_m: float,
                   ) -> list[dict[str, Any]]:
    """The paper's findings (i)-(iv) (Sec. 3.1-3.2) checked on sweep records.

    Only ``ok`` points without wall contact count.  Each check is a dict with ``finding``,
    ``criterion``, ``value`` (text), ``passed`` (True/False, or None when the data do not
    allow the check -- too few usable points -- which the report prints as n/a).
    """
    good = [r for r in records if _ok(r)]
    at50 = [r for r in good if r["params"]["frequency_hz"] == 50.0]
    out: list[dict[str, Any]] = []

    # (i) equal q E0 gives the same response.  The model sees q and E0 only through the
    # force q E(t) (Eq. 22), so equal products give the same run up to the rounding of the
    # product (1e-16 relative); 1e-6 allows that rounding to be amplified over the run.
    groups: dict[float, list[float]] = {}
    for r in at50:
        groups.setdefault(float(f"{r['params']['force_n']:.12e}"), []).append(
            r["measures"]["displacement_amplitude_m"])
    spreads = {f: (max(v) - min(v)) / max(v) for f, v in groups.items() if len(v) >= 2}
    tol_i = 1e-6
    if spreads:
        worst = max(spreads.values())
        out.append({"finding": "(i) equal q*E0 gives the same response",
                    "criterion": f"relative spread of |X| within each equal-q*E0 group <= "
                                 f"{tol_i:g}",
                    "value": "; ".join(f"q*E0 = {f:.0e} N: spread {s:.2e} "
                                       f"({len(groups[f])} runs)" for f, s in spreads.items()),
                    "passed": bool(worst <= tol_i)})
    else:
        out.append({"finding": "(i) equal q*E0 gives the same response", "criterion":
                    "needs two usable runs of equal q*E0", "value": "no such pair",
                    "passed": None})

    # (ii) force to move the particle by 10 % of its radius.  The paper's particle size and
    # fluid are unstated, so only the order of magnitude is comparable: pass if within a
    # factor 10^0.5 of 1e-6 N (log10 distance <= 0.5).
    target = 0.1 * radius_m
    pairs = sorted((r["params"]["force_n"], r["measures"]["displacement_amplitude_m"])
                   for r in at50)
    forces = np.array([p[0] for p in pairs])
    disps = np.array([p[1] for p in pairs])
    if forces.size >= 2 and np.unique(forces).size >= 2:
        slope, icpt = np.polyfit(np.log10(forces), np.log10(disps), 1)
        f10 = 10.0 ** ((math.log10(target) - icpt) / slope)
        out.append({"finding": "(ii) force for |X| = 10 % of the radius",
                    "criterion": "within a factor sqrt(10) of the paper's 1e-6 N "
                                 "(|log10(F/1e-6 N)| <= 0.5)",
                    "value": f"{f10:.3g} N (log-log fit of |X|(q*E0) at 50 Hz, "
                             f"{forces.size} runs; target |X| = {target:.3g} m)",
                    "passed": bool(abs(math.log10(f10 / PAPER_FORCE_10PCT_N)) <= 0.5),
                    "force_n": f10})
    else:
        out.append({"finding": "(ii) force for |X| = 10 % of the radius", "criterion":
                    "needs two usable forces at 50 Hz", "value": "too few runs",
                    "passed": None})

    # (iii) amplitude grows as frequency falls: at each E0 of the frequency series, |X|
    # strictly decreasing in f.  No tolerance: the analytic response changes by > 30 %
    # between the series' neighbouring frequencies, far above the fit noise.
    series: dict[float, list[tuple[float, float]]] = {}
    for r in good:
        if r["params"]["charge_c"] == FREQUENCY_SERIES_CHARGE_C:
            series.setdefault(r["params"]["field_n_c"], []).append(
                (r["params"]["frequency_hz"], r["measures"]["displacement_amplitude_m"]))
    checks = {e0: sorted(v) for e0, v in series.items() if len(v) >= 2}
    if checks:
        mono = {e0: all(a[1] > b[1] for a, b in itertools.pairwise(v))
                for e0, v in checks.items()}
        out.append({"finding": "(iii) amplitude grows as frequency falls",
                    "criterion": "|X| strictly decreasing in f at every E0 with >= 2 "
                                 "frequencies",
                    "value": "; ".join(f"E0 = {e0:.0e}: " + ", ".join(
                        f"{f:g} Hz {x:.3g} m" for f, x in v) for e0, v in checks.items()),
                    "passed": bool(all(mono.values()))})
    else:
        out.append({"finding": "(iii) amplitude grows as frequency falls", "criterion":
                    "needs >= 2 usable frequencies at one E0", "value": "too few runs",
                    "passed": None})

    # (iv) log-log slope ~ 1 away from walls and the drag threshold.  In the linear
    # (unsteady Stokes) regime |X| is proportional to F; the lattice's nonlinear terms
    # change the response by O(Ma^2) < 1 % at Mach < 0.1, so a slope within 0.05 of 1
    # is linear response, a larger deviation is not.
    if forces.size >= 2 and np.unique(forces).size >= 2:
        slope = float(np.polyfit(np.log10(forces), np.log10(disps), 1)[0])
        out.append({"finding": "(iv) log-log slope ~ 1", "criterion":
                    "|slope of log|X| vs log(q*E0) at 50 Hz - 1| <= 0.05",
                    "value": f"slope {slope:.4f} over F = {forces.min():.0e}..."
                             f"{forces.max():.0e} N ({forces.size} runs)",
                    "passed": bool(abs(slope - 1.0) <= 0.05), "slope": slope})
    else:
        out.append({"finding": "(iv) log-log slope ~ 1", "criterion":
                    "needs two usable forces at 50 Hz", "value": "too few runs",
                    "passed": None})
    return out


# --------------------------------------------------------------------------- plots


_MARKERS = {"ok": ("o", True), "wall-contact": ("s", False), "unstable": ("^", False),
            "refused": ("x", True), "failed": ("*", True)}


def _plot_fig3(records: Sequence[Mapping[str, Any]], path: Path, title: str,
               radius_m: float, rho_p: float, rho_f: float, mu: float) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lbm.analytic import oscillating_sphere_response

    fig, axes = plt.subplots(2, 2, figsize=(10.0, 8.0))
    panels = [
        (axes[0, 0], "displacement", "q", "(a) displacement, 50 Hz"),
        (axes[0, 1], "velocity", "q", "(b) velocity, 50 Hz"),
        (axes[1, 0], "displacement", "f", f"(c) displacement, q = {FREQUENCY_SERIES_CHARGE_C:g} C"),
        (axes[1, 1], "velocity", "f", f"(d) velocity, q = {FREQUENCY_SERIES_CHARGE_C:g} C"),
    ]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    try:
        for ax, what, by, ptitle in panels:
            if by == "q":
                groups = {q: [r for r in records if r["params"]["charge_c"] == q
                              and r["params"]["frequency_hz"] == 50.0] for q in PAPER_CHARGES_C}
            else:
                fs = sorted({r["params"]["frequency_hz"] for r in records
                             if r["params"]["charge_c"] == FREQUENCY_SERIES_CHARGE_C})
                groups = {f: [r for r in records if r["params"]["frequency_hz"] == f
                              and r["params"]["charge_c"] == FREQUENCY_SERIES_CHARGE_C]
                          for f in fs}
            shown: set[str] = set()
            for ci, (g, recs) in enumerate(groups.items()):
                if not recs:
                    continue
                color = colors[ci % len(colors)]
                q = g if by == "q" else FREQUENCY_SERIES_CHARGE_C
                f = 50.0 if by == "q" else g
                e_grid = np.logspace(math.log10(min(r["params"]["field_n_c"] for r in recs)),
                                     math.log10(max(r["params"]["field_n_c"] for r in recs)), 40)
                an = [oscillating_sphere_response(q * e, 2 * math.pi * f, radius_m, rho_p, rho_f,
                                                  mu) for e in e_grid]
                yan = [a.displacement_amplitude_m if what == "displacement"
                       else a.velocity_amplitude_m_s for a in an]
                lab = f"q = {q:g} C" if by == "q" else f"f = {f:g} Hz"
                ax.plot(e_grid, yan, "-", color=color, lw=1, alpha=0.6,
                        label=f"analytic, {lab}")
                for r in sorted(recs, key=lambda r: r["params"]["field_n_c"]):
                    st = _label(r)
                    e0 = r["params"]["field_n_c"]
                    if r["status"] == "ok":
                        y = (r["measures"]["displacement_amplitude_m"] if what == "displacement"
                             else r["measures"]["velocity_amplitude_m_s"])
                    else:  # no data: placed at the analytic value, marked by its state
                        a = oscillating_sphere_response(q * e0, 2 * math.pi * f, radius_m,
                                                        rho_p, rho_f, mu)
                        y = (a.displacement_amplitude_m if what == "displacement"
                             else a.velocity_amplitude_m_s)
                    marker, filled = _MARKERS[st]
                    kw = {"color": color} if filled else {"markerfacecolor": "none",
                                                          "markeredgecolor": color}
                    ax.plot([e0], [y], marker, ms=7, **kw)
                    shown.add(st)
            for st in shown:
                marker, filled = _MARKERS[st]
                kw = {"color": "k"} if filled else {"markerfacecolor": "none",
                                                    "markeredgecolor": "k"}
                note = "" if st in ("ok", "wall-contact") else " (at analytic value)"
                ax.plot([], [], marker, ls="none", label=f"{st}{note}", **kw)
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel("E0 [N/C]")
            ax.set_ylabel("displacement amplitude [m]" if what == "displacement"
                          else "velocity amplitude [m/s]")
            ax.set_title(ptitle, fontsize=9)
            ax.legend(fontsize=6)
        fig.suptitle(title, fontsize=10)
        fig.tight_layout()
        fig.savefig(path, dpi=110)
    finally:
        plt.close(fig)
    return path


def _plot_fig6(records: Sequence[Mapping[str, Any]], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in records if r["status"] == "ok"]
    fig, axes = plt.subplots(len(ok), 1, figsize=(8.0, 2.2 * len(ok)), squeeze=False)
    try:
        for ax, r in zip(axes[:, 0], ok, strict=True):
            m = r["measures"]
            t = np.asarray(m["trace_time_s"])
            ax.plot(t, m["trace_upper_n"], lw=0.8, label="upper wall F_z")
            ax.plot(t, m["trace_lower_n"], lw=0.8, label="lower wall F_z")
            ax2 = ax.twinx()
            f = r["params"]["frequency_hz"]
            ax2.plot(t, FRACTURE_FIELD_N_C * np.sin(2 * math.pi * f * t), "k:", lw=0.6)
            ax2.set_ylabel("E_z [N/C]", fontsize=7)
            ax.set_title(f"SVF {100 * r['params']['svf']:.0f} %, {f:g} Hz", fontsize=8)
            ax.set_ylabel("force [N]", fontsize=7)
            ax.legend(fontsize=6)
        axes[-1, 0].set_xlabel("time [s]")
        fig.tight_layout()
        fig.savefig(path, dpi=110)
    finally:
        plt.close(fig)
    return path


def _plot_fig5(states: Mapping[float, Any], path: Path) -> Path:
    """Fig. 5-like rendering: a 3D scatter of each packing (colour: height z)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(5.0 * len(states), 4.5))
    try:
        for i, (svf, st) in enumerate(states.items()):
            pos = np.asarray(st.positions_m)
            ax = fig.add_subplot(1, len(states), i + 1, projection="3d")
            ax.scatter(pos[:, 0], pos[:, 1], pos[:, 2], s=6, c=pos[:, 2], cmap="viridis")
            ax.set_xlabel("x [m]", fontsize=7)
            ax.set_ylabel("y [m]", fontsize=7)
            ax.set_zlabel("z [m]", fontsize=7)
            ax.set_title(f"SVF {100 * svf:.0f} %: {pos.shape[0]} particles", fontsize=8)
        fig.suptitle("Packed slots (cf. Leonardi et al. 2016, Fig. 5)", fontsize=9)
        fig.savefig(path, dpi=110)
    finally:
        plt.close(fig)
    return path


def _pack_fracture(ctx: _Context) -> tuple[dict[float, Path] | None, str]:
    """Pack (or reuse) both bundled fracture packings once and draw Fig. 5.

    Returns
    -------
    (dict or None, str)
        Solid fraction -> ``packed_state.npz`` (None when the packing failed) and the report
        line about Fig. 5.
    """
    from coupling.fracture_scene import packed_state_for_scene
    from coupling.scene import bundled_scene

    states, paths = {}, {}
    try:
        for svf, name in FRACTURE_SCENES.items():
            states[svf], path = packed_state_for_scene(
                bundled_scene(name), cache_dir=ctx.out / "fracture" / f"packing_{name}")
            assert path is not None  # a cache_dir was given
            paths[svf] = path
    except (RuntimeError, ValueError, OSError) as exc:
        return None, f"Figure 5: not drawn, the packing failed: {exc}"
    _plot_fig5(states, ctx.out / "fig5_packing.png")
    counts = ", ".join(f"{100 * k:.0f} %: {v.n_particles} particles (solid fraction "
                       f"{v.solid_fraction:.3f})" for k, v in states.items())
    return paths, (f"Figure 5: `fig5_packing.png` (packings of the bundled scenes, {counts}; "
                   "`fracture/packing_*/packed_state.npz`, loaded by every run of that "
                   "fraction).")


# --------------------------------------------------------------------------- studies


@dataclass
class _Context:
    out: Path
    scale: ScaleSpec
    phys: Physical
    scheduler: str | None
    workers: int
    serial: bool
    progress: bool
    sections: dict[str, list[str]]
    wall_s: dict[str, float]
    fracture_records: list[dict[str, Any]] | None = None
    fracture_reason: str = ""
    cpu_s: dict[str, float] = dataclasses.field(default_factory=dict)
    cpu_missing: dict[str, int] = dataclasses.field(default_factory=dict)
    reused: dict[str, int] = dataclasses.field(default_factory=dict)


def _fmt(x: Any, spec: str = ".3g") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return format(x, spec)


def _sweep(ctx: _Context, study: str, points: Sequence[Any]) -> list[dict[str, Any]]:
    from coupling.studies.sweep import load_point_record, run_sweep, write_sweep_csv

    folder = ctx.out / study
    ctx.reused[study] = sum(load_point_record(folder, p, accept_failed=False) is not None
                            for p in points)
    records = run_sweep(points, folder, scheduler=ctx.scheduler, workers=ctx.workers,
                        serial=ctx.serial, progress=ctx.progress, desc=study)
    write_sweep_csv(records, ctx.out / f"{study}.csv")
    cpu = [r.get("cpu_s") for r in records]
    ctx.cpu_s[study] = float(sum(c for c in cpu if c is not None and math.isfinite(c)))
    ctx.cpu_missing[study] = sum(1 for c in cpu if c is None or not math.isfinite(c))
    return records


def _cost_line(ctx: _Context, study: str, records: Sequence[Mapping[str, Any]]) -> str:
    counts = {s: sum(1 for r in records if r["status"] == s) for s in
              ("ok", "refused", "unstable", "failed")}
    return (f"Cost: {len(records)} points ({', '.join(f'{v} {k}' for k, v in counts.items())}); "
            f"{ctx.reused.get(study, 0)} reused from an earlier invocation; CPU time of the "
            f"point processes {ctx.cpu_s.get(study, math.nan):.1f} s in all (over the runs "
            f"that made the records"
            + (f"; not recorded for {ctx.cpu_missing[study]}" if ctx.cpu_missing.get(study)
               else "")
            + "), sum of their wall times "
            f"{float(np.nansum([r.get('wall_s', math.nan) for r in records])):.1f} s.")


def _oscillation_study(ctx: _Context, study: str) -> None:
    from coupling.scene import scene_from_dict

    points = oscillation_points(study, ctx.scale, ctx.phys)
    records = _sweep(ctx, study, points)
    # the weakest forcing passes the pre-flight whenever any point does: describes the setup
    scene0 = scene_from_dict(min(points, key=lambda p: p.params["force_n"]).scene)
    p0 = scene0.particles[0]
    radius = 0.5 * p0.diameter_m
    fig = "fig3" if study == "single" else "fig4"
    name = "Sec. 3.1, Fig. 3" if study == "single" else "Sec. 3.2, Fig. 4"
    _plot_fig3(records, ctx.out / f"{fig}_{study}.png",
               f"{study}: {len(scene0.particles)} particle(s), scale {ctx.scale.name} "
               f"(cf. Leonardi et al. 2016, {name})", radius, p0.density_kg_m3,
               scene0.fluid.density_kg_m3, scene0.fluid.viscosity_pa_s)
    checks = finding_checks(records, radius)
    with (ctx.out / f"{study}_findings.json").open("w") as fh:
        json.dump(checks, fh, indent=1)
    d = scene0.derived
    lines = [f"## {study} ({name})", "",
             (f"{len(scene0.particles)} particle(s), d = {p0.diameter_m:g} m, rho_p = "
             f"{p0.density_kg_m3:g} kg/m^3; fluid rho_f = {scene0.fluid.density_kg_m3:g} "
             f"kg/m^3, mu = {scene0.fluid.viscosity_pa_s:g} Pa s; box "
             f"{scene0.domain.extent_m[0]:g} m, lattice {d.nodes} (dx = "
             f"{scene0.lattice.dx_m:g} m, a/dx = {radius / scene0.lattice.dx_m:g}), "
             f"dt = {d.lbm_dt_s:g} s, tau = {d.tau:.4g}, {d.dem_substeps} DEM substeps, "
             f"DEM modulus {scene0.materials[p0.material].youngs_modulus_pa:g} Pa; "
             f"{CYCLES:g} cycles, amplitudes fitted over the last {FIT_CYCLES:g}."), "",
             f"Figure: `{fig}_{study}.png`; data: `{study}.csv`, `{study}/points/*.json`.", "",
             _cost_line(ctx, study, records), "",
             ("X, U: steady amplitudes along the field (mean over the particles); analytic: "
             "one free sphere in unbounded fluid (Landau & Lifshitz Sec. 24, "
             "lbm.analytic.oscillating_sphere_response), without the box walls or "
             "neighbours."), "",
             ("| q [C] | E0 [N/C] | f [Hz] | state | X [m] | X analytic [m] | X/analytic "
             "| U [m/s] | U analytic [m/s] | fit resid. |"),
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in records:
        pr, m = r["params"], r["measures"]
        row = [f"{pr['charge_c']:.0e}", f"{pr['field_n_c']:.0e}", f"{pr['frequency_hz']:g}",
               _label(r)]
        if r["status"] == "ok":
            row += [_fmt(m["displacement_amplitude_m"]), _fmt(m["analytic_displacement_m"]),
                    _fmt(m["displacement_amplitude_m"] / m["analytic_displacement_m"]),
                    _fmt(m["velocity_amplitude_m_s"]), _fmt(m["analytic_velocity_m_s"]),
                    _fmt(m["fit_residual_rel"], ".2g")]
        else:
            row += ["-"] * 6
        lines.append("| " + " | ".join(row) + " |")
    bad = [r for r in records if r["status"] != "ok"]
    if bad:
        lines += ["", "Points without data (first line of the reason):", ""]
        for r in bad:
            msg = " ".join(str(r["message"]).split())
            lines.append(f"- `{r['key']}` **{r['status']}**: {msg[:260]}")
    lines += ["", f"### Findings (i)-(iv), {study}", "",
              "| finding | criterion | ours | result |", "|---|---|---|---|"]
    for c in checks:
        res = {True: "PASS", False: "FAIL", None: "n/a"}[c["passed"]]
        cells = [str(x).replace("|", "\\|") for x in (c["finding"], c["criterion"],
                                                        c["value"])]
        lines.append("| " + " | ".join(cells) + f" | {res} |")
    lines.append("")
    note = _coulomb_note(scene0)
    if note:
        lines += [note, ""]
    ctx.sections[study] = lines


def _coulomb_note(scene: Any) -> str:
    """With several charges the Coulomb force (Eq. 23) scales as q^2, not q E0: how large it
    is against the field force, for each charge of the sweep (finding (i) context)."""
    if len(scene.particles) < 2 or not scene.coulomb.enabled:
        return ""
    pos = np.array([p.position_m for p in scene.particles])
    dist = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)
    r_min = float(dist[dist > 0].min())
    parts = []
    for q in PAPER_CHARGES_C:
        f_c = scene.coulomb.k_n_m2_c2 * q * q / r_min ** 2
        parts.append(f"q = {q:g} C: k q^2 / r^2 = {f_c:.2g} N")
    return ("Coulomb forces between the particles (Eq. 23) scale as q^2, so in a cluster "
            "equal q*E0 is not the same physics: at the nearest-neighbour distance "
            f"{r_min:.3g} m, " + "; ".join(parts) + f" (against q*E0 = "
            f"{PAPER_FORCE_10PCT_N:g} N: {scene.coulomb.k_n_m2_c2 * 1e-24 / r_min ** 2 / 1e-6:.2g}"
            " of it at q = 1e-12 C).  Finding (i) therefore holds only to that order here.")


_MEASURES = ("average_pressure_pa", "trimmed_pressure_pa", "impulse_per_area_pa_s")


def _fracture_setup_line(ctx: _Context, points: Sequence[Any]) -> str:
    from coupling.scene import scene_from_dict

    s = scene_from_dict(points[0].scene)
    d, lat = s.derived, s.lattice
    mat = next(iter(s.materials.values()))
    first_svf = points[0].params["svf"]
    steps = ", ".join(f"{p.params['frequency_hz']:g} Hz: "
                      f"{scene_from_dict(p.scene).derived.n_steps} steps"
                      for p in points if p.params["svf"] == first_svf)
    return (f"Setup (scale {ctx.scale.name}): slot {s.domain.length_x_m * 1e3:g} x "
            f"{s.domain.length_y_m * 1e3:g} mm, aperture {s.domain.aperture_m * 1e3:g} mm, "
            f"periodic x, y; lattice {d.nodes} nodes, dx = {lat.dx_m:g} m, dt = "
            f"{d.lbm_dt_s:g} s, tau = {d.tau:.3g}; DEM modulus {mat.youngs_modulus_pa:g} Pa, "
            f"{d.dem_substeps} substeps; E0 = {FRACTURE_FIELD_N_C:g} N/C along z, q = "
            f"{FRACTURE_CHARGE_C:g} C, {ctx.scale.fracture_cycles:g} field cycle(s) per run "
            f"(the paper: five; {steps}); fluid rho_f = {s.fluid.density_kg_m3:g} kg/m^3, "
            f"mu = {s.fluid.viscosity_pa_s:g} Pa s -- a gel, not water: the bundled scenes "
            "need it for the lattice Mach pre-flight to pass (see fracture_35.toml); body "
            f"force {list(s.body_force.acceleration_m_s2)} m/s^2.  Pressures are the "
            f"wall-normal force over the plan area {s.domain.length_x_m * s.domain.length_y_m:g}"
            " m^2 (the paper's 'extrapolation to a unit area'), trimmed = mean over the "
            "samples with nonzero contact force, impulse = time integral of the pressure over "
            "the run.")


def _fracture_study(ctx: _Context) -> None:
    from coupling.studies.snr import PAPER_TABLES

    lines = ["## fracture (Sec. 4, Figs. 5-6, Tables 1-3)", ""]
    ok, reason = fracture_availability()
    records: list[dict[str, Any]] = []
    fig5 = ""
    if ok:
        paths, fig5 = _pack_fracture(ctx)
        if paths is None:
            ok, reason = False, fig5
    if ok:
        points = fracture_points(ctx.scale, paths)
        lines += [_fracture_setup_line(ctx, points), ""]
        records = _sweep(ctx, "fracture", points)
        lines += [_cost_line(ctx, "fracture", records), ""]
        good = [r for r in records if r["status"] == "ok"]
        if not good:
            first = " ".join(str(records[0]["message"]).split())[:400] if records else ""
            reason = f"every fracture point ended {sorted({r['status'] for r in records})}: " \
                     f"{first}"
            ok = False
        lines += ["### Runs", "",
                  ("| SVF | f [Hz] | state | upper: avg / trimmed P [Pa], impulse [Pa s], "
                   "contact | lower: avg / trimmed P [Pa], impulse [Pa s], contact |"),
                  "|---|---|---|---|---|"]
        for r in records:
            pr = r["params"]
            row = [f"{100 * pr['svf']:.0f} %", f"{pr['frequency_hz']:g}", r["status"]]
            for wall in ("upper", "lower"):
                if r["status"] != "ok":
                    row.append("-")
                    continue
                m = r["measures"]
                row.append(f"{m[f'{wall}_average_pressure_pa']:.4g} / "
                           f"{m[f'{wall}_trimmed_pressure_pa']:.4g}, "
                           f"{m[f'{wall}_impulse_per_area_pa_s']:.4g}, "
                           f"{100 * m.get(f'{wall}_contact_fraction', math.nan):.0f} %")
            lines.append("| " + " | ".join(row) + " |")
        lines.append("")
        for r in records:
            if r["status"] != "ok":
                msg = " ".join(str(r["message"]).split())
                lines.append(f"- `{r['key']}` **{r['status']}**: {msg[:260]}")
        lines.append("")
    if not ok:
        ctx.fracture_reason = reason
        lines += [f"**NOT RUN**: {reason}.", "",
                  ("No fracture numbers are reported; the paper's Tables 1-3 are listed for "
                  "reference only."), ""]
    ctx.fracture_records = [r for r in records if r["status"] == "ok"] if ok else None
    ours: dict[tuple[float, str, str, float], float] = {}
    for r in ctx.fracture_records or []:
        for wall in ("upper", "lower"):
            for m in _MEASURES:
                ours[(r["params"]["svf"], m, wall, r["params"]["frequency_hz"])] = \
                    r["measures"][f"{wall}_{m}"]
    rows_csv = []
    for ti, svf in ((1, 0.10), (2, 0.35)):
        lines += [f"### Table {ti}: SVF {100 * svf:.0f} %", "",
                  "| measure | wall | f [Hz] | paper | ours |", "|---|---|---|---|---|"]
        for m in _MEASURES:
            for wall in ("upper", "lower"):
                for f in FRACTURE_FREQUENCIES_HZ:
                    pv = PAPER_TABLES[svf][m][wall][f]
                    ov = ours.get((svf, m, wall, f))
                    lines.append(f"| {m} | {wall} | {f:g} | {pv:g} | "
                                 f"{_fmt(ov, '.4g') if ov is not None else 'NOT RUN'} |")
                    rows_csv.append([f"table{ti}", svf, m, wall, f, pv,
                                     "" if ov is None else repr(ov)])
        lines.append("")
    lines += ["### Table 3: ratios SVF 35 % / 10 %", "",
              ("'paper' is Table 3 as printed; 'paper, Tables 1-2' the ratio of the printed "
               "Table 1-2 values (they differ in the impulse rows, see coupling.studies.snr."
               "PAPER_TABLES); 'ours' the ratio of our two runs ('-': our 10 % value is 0)."), "",
              "| measure | wall | f [Hz] | paper | paper, Tables 1-2 | ours |",
              "|---|---|---|---|---|---|"]
    for m in _MEASURES:
        for wall in ("upper", "lower"):
            for f in FRACTURE_FREQUENCIES_HZ:
                pv = PAPER_TABLES["scaling_35_over_10"][m][wall][f]
                p35, p10 = PAPER_TABLES[0.35][m][wall][f], PAPER_TABLES[0.10][m][wall][f]
                pr = None if p10 == 0.0 else p35 / p10
                a, b = ours.get((0.35, m, wall, f)), ours.get((0.10, m, wall, f))
                ov = None if a is None or b is None or b == 0.0 else a / b
                txt = "NOT RUN" if a is None or b is None else _fmt(ov, ".3g")
                lines.append(f"| {m} | {wall} | {f:g} | {pv:g} | {_fmt(pr, '.3g')} | {txt} |")
                rows_csv.append(["table3", "35/10", m, wall, f, pv,
                                 "" if ov is None else repr(ov)])
    lines.append("")
    with (ctx.out / "fracture_tables.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["table", "svf", "measure", "wall", "frequency_hz", "paper", "ours"])
        w.writerows(rows_csv)
    if ctx.fracture_records:
        _plot_fig6(ctx.fracture_records, ctx.out / "fig6_wall_forces.png")
        lines += [("Figure 6: `fig6_wall_forces.png` (wall-normal force on both walls, "
                   "field E_z dotted)."), ""]
    if fig5:
        lines += [fig5, ""]
    lines.append("Data: `fracture_tables.csv`" + (", `fracture.csv`, `fracture/points/*.json`."
                                                 if records else "."))
    lines.append("")
    ctx.sections["fracture"] = lines


def _detect_text(rows: Sequence[Sequence[Any]]) -> str:
    """'some/none is detectable (best X dB at D m)' for SNR rows [label, d, v, V, dB, det]."""
    best = max(rows, key=lambda r: r[4])
    word = "some estimate is detectable" if any(r[5] for r in rows) else "none is detectable"
    return f"{word} (best {best[4]:.1f} dB, {best[0]} at {best[1]:g} m)"


def _snr_study(ctx: _Context) -> None:
    from coupling.studies.parameters import SHALE
    from coupling.studies.snr import (
        DETECTION_THRESHOLD_DB,
        impulse_method,
        paper_snr,
        plot_snr,
        pressure_method,
    )

    lines = ["## snr (Sec. 4.2, Fig. 7)", ""]
    results: dict[str, list[dict[str, Any]]] = {}
    if ctx.fracture_records is None and "fracture" not in ctx.sections:
        ok, why = fracture_availability()
        ctx.fracture_reason = why if not ok else ("the fracture study was not run in this "
                                                  "invocation (run 'reproduce fracture')")
    ours_n = 0
    if ctx.fracture_records:
        lines.append("Sources: **our fracture wall data** (50 Hz run; the lower wall as in the "
                     "paper, the upper where our lower wall had no contact; shale E = "
                     f"{SHALE.youngs_modulus_pa:g} Pa, rho = {SHALE.density_kg_m3:g} kg/m^3; "
                     "estimate I from the trimmed pressure, II from the impulse per field "
                     "cycle), with the same estimates from **the paper's Tables 1-2** beside.")
        for r in ctx.fracture_records:
            if r["params"]["frequency_hz"] != 50.0:
                continue
            m, svf = r["measures"], r["params"]["svf"]
            wall = "lower" if m["lower_trimmed_pressure_pa"] != 0.0 else "upper"
            p = abs(m[f"{wall}_trimmed_pressure_pa"])
            imp = abs(m[f"{wall}_impulse_per_cycle_pa_s"])
            if p > 0:
                results[f"I (pressure), SVF {100 * svf:.0f} %, ours ({wall})"] = \
                    pressure_method(p, 50.0, SHALE.youngs_modulus_pa)
                ours_n += 1
            if imp > 0:
                results[f"II (impulse), SVF {100 * svf:.0f} %, ours ({wall})"] = \
                    impulse_method(imp, SHALE.density_kg_m3)
                ours_n += 1
        if not ours_n:
            lines.append("Our 50 Hz runs had no wall contact on either wall: no signal of ours "
                         "to estimate.")
    else:
        lines.append("Source: **the paper's Tables 1-2** only (lower wall, 50 Hz), because our "
                     f"fracture study did not run: {ctx.fracture_reason}.")
    for svf in (0.10, 0.35):
        results[f"I (pressure), SVF {100 * svf:.0f} %, paper tables"] = paper_snr(
            svf, "pressure")
        results[f"II (impulse), SVF {100 * svf:.0f} %, paper tables"] = paper_snr(
            svf, "impulse")
    lines += ["", ("| estimate | distance [m] | velocity [m/s] | signal [V] | SNR [dB] | "
              f"detectable (>= {DETECTION_THRESHOLD_DB:g} dB) |"), "|---|---|---|---|---|---|"]
    rows = []
    for label, table in results.items():
        for row in table:
            lines.append(f"| {label} | {row['distance_m']:g} | {row['velocity_m_s']:.3g} | "
                         f"{row['signal_v']:.3g} | {row['snr_db']:.2f} | "
                         f"{'yes' if row['detectable'] else 'no'} |")
            rows.append([label, row["distance_m"], row["velocity_m_s"], row["signal_v"],
                         row["snr_db"], row["detectable"]])
    ours_rows = [r for r in rows if ", ours" in r[0]]
    paper_rows = [r for r in rows if r[0].endswith("paper tables")]
    lines += ["", (f"Paper (Sec. 4.2): no estimate reaches {DETECTION_THRESHOLD_DB:g} dB at any "
              "fraction or distance.  The paper's tables through our Eqs. 25-28: "
              f"{_detect_text(paper_rows)}.")]
    if ours_rows:
        det = any(r[5] for r in ours_rows)
        lines.append(f"Our wall data: {_detect_text(ours_rows)}; "
                     f"{'differs from' if det else 'agrees with'} the paper's conclusion.")
    lines.append("")
    if results:
        plot_snr(results, ctx.out / "fig7_snr.png")
        lines.append("Figure: `fig7_snr.png`; data: `snr.csv`.")
    with (ctx.out / "snr.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["estimate", "distance_m", "velocity_m_s", "signal_v", "snr_db",
                    "detectable"])
        w.writerows(rows)
    lines.append("")
    ctx.sections["snr"] = lines


def _machine() -> str:
    cpu = ""
    with contextlib.suppress(OSError), open("/proc/cpuinfo") as fh:
        for line in fh:
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    return (f"{platform.node()} ({platform.system()} {platform.machine()}, "
            f"{os.cpu_count()} logical CPUs{', ' + cpu if cpu else ''}; Python "
            f"{platform.python_version()})")


def _write_report(ctx: _Context, studies: Sequence[str], total_s: float) -> Path:
    where = "serial" if ctx.serial else (
        ctx.scheduler or f"LocalCluster, {ctx.workers} worker processes")
    lines = ["# emlbdem reproduce: Leonardi, McCullough, Jones & Williams (2016)", "",
             f"- studies: {', '.join(studies)}; scale: **{ctx.scale.name}**",
             f"- wall time of this invocation: {total_s:.1f} s in all ("
             f"{sum(ctx.reused.values())} sweep points reused from earlier ones); " + ", ".join(
                 f"{k} {v:.1f} s" for k, v in ctx.wall_s.items()),
             f"- machine: {_machine()}",
             (f"- CPU time of all point processes: {sum(ctx.cpu_s.values()):.1f} s "
             "(on a shared machine the wall time above includes waiting for the CPUs)"),
             f"- sweep: {where}",
             f"- written: {time.strftime('%Y-%m-%d %H:%M:%S %Z')}", "",
             ("Particle/fluid values the paper leaves unstated come from the bundled scenes "
             "(coupling/parameters.py: quartz proppant, water-like slickwater); states: ok, "
             "wall-contact (ran, touched a wall: excluded from the findings), refused "
             "(pre-flight check), unstable (stopped by the run's guard), failed."), ""]
    for s in STUDIES:
        if s in ctx.sections:
            lines += ctx.sections[s]
    path = ctx.out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def run_studies(studies: Sequence[str], out_dir: str | os.PathLike[str], *,
                scale: str = "ci", physical: Physical = Physical(),
                scheduler: str | None = None, workers: int = 2, serial: bool = False,
                progress: bool = True, scale_spec: ScaleSpec | None = None) -> Path:
    """Run the given studies and write the figures, CSVs and ``report.md`` in ``out_dir``.

    Parameters
    ----------
    studies : names from :data:`STUDIES` (``snr`` after ``fracture`` uses its data).
    out_dir : output folder (created; finished sweep points in it are reused).
    scale : ``"ci"`` or ``"paper"`` (:data:`SCALES`).
    physical : particle/fluid overrides.
    scheduler, workers, serial, progress : see :func:`coupling.studies.sweep.run_sweep`.
    scale_spec : a custom :class:`ScaleSpec` instead of ``scale`` (tests use a tiny one).

    Returns
    -------
    pathlib.Path
        The report.
    """
    bad = [s for s in studies if s not in STUDIES]
    if bad or not studies:
        raise ValueError(f"studies must be a non-empty list of {STUDIES}, got {list(studies)}")
    if scale_spec is None:
        spec = SCALES[choice("scale", scale, tuple(SCALES))]
    elif isinstance(scale_spec, ScaleSpec):
        spec = scale_spec
    else:
        raise TypeError(f"scale_spec must be a ScaleSpec, got {type(scale_spec).__name__}")
    if not isinstance(physical, Physical):
        raise TypeError(f"physical must be a Physical, got {type(physical).__name__}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ctx = _Context(out, spec, physical, scheduler, workers, serial, progress, {}, {})
    t_all = time.perf_counter()
    for s in STUDIES:
        if s not in studies:
            continue
        t0 = time.perf_counter()
        if s in ("single", "cluster"):
            _oscillation_study(ctx, s)
        elif s == "fracture":
            _fracture_study(ctx)
        else:
            _snr_study(ctx)
        ctx.wall_s[s] = time.perf_counter() - t0
        _write_report(ctx, studies, time.perf_counter() - t_all)  # partial report as we go
    return _write_report(ctx, studies, time.perf_counter() - t_all)


# --------------------------------------------------------------------------- CLI


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("study", choices=(*STUDIES, "all"), help="which study ('all': every one)")
    parser.add_argument("--scale", choices=tuple(SCALES), default="ci",
                        help="ci: shrunk (minutes); paper: full sizes (default: ci)")
    parser.add_argument("--out", required=True, help="output folder (figures, CSVs, report.md)")
    parser.add_argument("--scheduler", default=None,
                        help="address of a running dask scheduler, e.g. tcp://host:8786 "
                             "(default: a LocalCluster of --workers processes)")
    parser.add_argument("--workers", type=int, default=2,
                        help="worker processes of the LocalCluster (default 2)")
    parser.add_argument("--serial", action="store_true",
                        help="no dask: run the points one after the other")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument("--particle-diameter-m", type=float, default=None)
    parser.add_argument("--particle-density-kg-m3", type=float, default=None)
    parser.add_argument("--fluid-density-kg-m3", type=float, default=None)
    parser.add_argument("--viscosity-pa-s", type=float, default=None)


def main(args: argparse.Namespace) -> int:
    studies = list(STUDIES) if args.study == "all" else [args.study]
    try:
        phys = Physical(args.particle_diameter_m, args.particle_density_kg_m3,
                        args.fluid_density_kg_m3, args.viscosity_pa_s)
        report = run_studies(studies, args.out, scale=args.scale, physical=phys,
                             scheduler=args.scheduler, workers=args.workers,
                             serial=args.serial, progress=not args.no_progress)
    except (TypeError, ValueError) as exc:
        print(f"emlbdem reproduce: {exc}", file=sys.stderr)
        return 2
    print(f"report: {report}")
    return 0

