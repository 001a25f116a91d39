"""What each sweep point computes in its subprocess from the run's ``results.h5``.

:func:`oscillation_measures` (the ``single`` and ``cluster`` studies) and
:func:`wall_measures` (the ``fracture`` study) are the ``analysis`` of the points of
:mod:`coupling.studies.reproduce.points`; :func:`coupling.studies.sweep.run_point` calls
them by name as ``function(scene, results_h5)`` after a completed run and keeps their
dict as the record's ``measures``.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from coupling.signals import fit_sinusoid_drift
from coupling.studies.reproduce.scales import FIT_CYCLES
from lbm.arguments import real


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

    The spread of a cluster is the rms distance of the particles from their centroid; its
    change over the run (the mean over the fit window against the scene's start, relative)
    is what Coulomb repulsion between the particles changes (finding (i)).

    Returns
    -------
    dict
        ``displacement_amplitude_m``, ``velocity_amplitude_m_s`` (means over particles),
        ``*_per_particle`` lists, ``fit_residual_rel`` (largest), ``wall_contact`` (bool),
        ``max_wall_force_n``, ``min_wall_gap_m``, ``analytic_displacement_m``,
        ``analytic_velocity_m_s`` (single free sphere, unbounded fluid),
        ``force_amplitude_n`` = |q| |E0|, and with several particles
        ``cluster_spread_start_m``, ``cluster_spread_end_m`` and ``spread_change_rel``
        (None for one particle).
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
    spread0 = spread1 = change = None
    if pos.shape[1] > 1:
        start = np.array([p.position_m for p in scene.particles])
        spread0 = _spread(start[None])[0]
        spread1 = float(np.mean(_spread(pos[sel])))
        change = spread1 / spread0 - 1.0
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
        "cluster_spread_start_m": spread0,
        "cluster_spread_end_m": spread1,
        "spread_change_rel": change,
    }


def _spread(positions: np.ndarray) -> np.ndarray:
    """Rms distance of the particles from their centroid [m], per record; positions
    (n_records, n_particles, 3) [m]."""
    rel = positions - positions.mean(axis=1, keepdims=True)
    return np.sqrt((rel * rel).sum(axis=2).mean(axis=1))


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
