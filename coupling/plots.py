"""Figures of a run (matplotlib, Agg backend: no display needed)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from coupling.scene import Scene


def _field_direction(scene: Scene) -> np.ndarray:
    if scene.electric is not None and any(scene.electric.amplitude_n_c):
        e = np.asarray(scene.electric.amplitude_n_c, dtype=float)
        return e / np.linalg.norm(e)
    return np.array([1.0, 0.0, 0.0])


def analytic_amplitudes(scene: Scene) -> tuple[float, float] | None:
    """Steady-state displacement and velocity amplitudes of the first particle under
    ``q E0 sin(wt)`` in the scene's fluid (Landau & Lifshitz,
    :func:`lbm.analytic.oscillating_sphere_response`), or None when the scene has no
    fluid, charge or oscillating field."""
    from lbm.analytic import oscillating_sphere_response

    if not (scene.fluid.enabled and scene.particles and scene.electric is not None
            and scene.electric.frequency_hz > 0):
        return None
    p = scene.particles[0]
    f0 = abs(p.charge_c) * float(np.linalg.norm(scene.electric.amplitude_n_c))
    if f0 == 0.0:
        return None
    r = oscillating_sphere_response(f0, 2.0 * math.pi * scene.electric.frequency_hz,
                                    0.5 * p.diameter_m, p.density_kg_m3,
                                    scene.fluid.density_kg_m3, scene.fluid.viscosity_pa_s)
    return float(r.displacement_amplitude_m), float(r.velocity_amplitude_m_s)


def plot_particle_response(h5_path: Path, scene: Scene, png_path: Path) -> Path:
    """Displacement and velocity along the field against time, with the analytic
    steady-state amplitude drawn as +-|X| and +-|U| lines.

    Parameters
    ----------
    h5_path : results file written by :class:`coupling.driver.CoupledSimulation`.
    scene : the scene of that run.
    png_path : output PNG.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from coupling.output import open_results

    with open_results(h5_path) as f:
        t = f["particles/time_s"][:]
        pos = f["particles/position_m"][:]
        vel = f["particles/velocity_m_s"][:]
    direction = _field_direction(scene)
    x0 = np.array([p.position_m for p in scene.particles]) if scene.particles else pos[0]
    disp = ((pos - x0[None]) @ direction)
    v = vel @ direction
    amp = analytic_amplitudes(scene)
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 6.0), sharex=True)
    period = None
    if scene.electric is not None and scene.electric.frequency_hz > 0 and t.size > 2:
        period = 1.0 / scene.electric.frequency_hz
    for k in range(disp.shape[1]):
        axes[0].plot(t * 1e3, disp[:, k] * 1e6, lw=1.2, label=f"particle {k + 1}")
        if period is not None:
            # oscillation about the running one-period mean (removes the start-up drift)
            w = max(1, round(period / float(np.median(np.diff(t)))))
            if w < t.size:
                mean = np.convolve(disp[:, k], np.ones(w) / w, mode="valid")
                tc = t[w // 2: w // 2 + mean.size]
                axes[0].plot(tc * 1e3, (disp[w // 2: w // 2 + mean.size, k] - mean) * 1e6,
                             lw=1.0, ls=":", label=f"particle {k + 1} about its cycle mean")
        axes[1].plot(t * 1e3, v[:, k] * 1e3, lw=1.2)
    if amp is not None:
        for sign in (1, -1):
            axes[0].axhline(sign * amp[0] * 1e6, color="k", ls="--", lw=0.8,
                            label="analytic |X| (Landau & Lifshitz)" if sign > 0 else None)
            axes[1].axhline(sign * amp[1] * 1e3, color="k", ls="--", lw=0.8,
                            label="analytic |U|" if sign > 0 else None)
    axes[0].set_ylabel("displacement along E [um]")
    axes[1].set_ylabel("velocity along E [mm/s]")
    axes[1].set_xlabel("time [ms]")
    axes[0].legend(loc="upper right", fontsize=8)
    if amp is not None:
        axes[1].legend(loc="upper right", fontsize=8)
    axes[0].set_title(scene.description[:90] or "particle response", fontsize=9)
    fig.tight_layout()
    png_path = Path(png_path)
    png_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png_path, dpi=120)
    plt.close(fig)
    return png_path
