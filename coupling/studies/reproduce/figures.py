"""The figures of the report: Fig. 3/4 (amplitudes against the field), Fig. 5 (the
packings) and Fig. 6 (wall forces), drawn with matplotlib's Agg backend."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from coupling.studies.reproduce.findings import state_label
from coupling.studies.reproduce.scales import (
    FRACTURE_FIELD_N_C,
    FREQUENCY_SERIES_CHARGE_C,
    PAPER_CHARGES_C,
)

_MARKERS = {"ok": ("o", True), "wall-contact": ("s", False), "unstable": ("^", False),
            "refused": ("x", True), "failed": ("*", True)}


def plot_fig3(records: Sequence[Mapping[str, Any]], path: Path, title: str,
               radius_m: float, rho_p: float, rho_f: float, mu: float) -> Path:
    """Fig. 3 / Fig. 4: displacement and velocity amplitudes against E0.

    Panels (a)-(b) per charge of :data:`~coupling.studies.reproduce.scales.PAPER_CHARGES_C`
    at 50 Hz, (c)-(d) per frequency at
    :data:`~coupling.studies.reproduce.scales.FREQUENCY_SERIES_CHARGE_C`, each beside the
    analytic response of a sphere of ``radius_m`` [m], density ``rho_p`` in a fluid of
    ``rho_f`` [kg/m^3] and viscosity ``mu`` [Pa s]
    (:func:`lbm.analytic.oscillating_sphere_response`).  A point without data is drawn at
    the analytic value, its marker the record's state.  Returns ``path``.
    """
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
                    st = state_label(r)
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


def plot_fig6(records: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """Fig. 6: the wall-normal force on both walls over each ``ok`` fracture run, the field
    E_z dotted on a second axis.  Returns ``path``."""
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


def plot_fig5(states: Mapping[float, Any], path: Path) -> Path:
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
