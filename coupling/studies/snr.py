"""Geophone signal-to-noise estimate of particle impacts on fracture walls (paper Sec. 4.2).

Leonardi et al. (2016), Sec. 4.1-4.2, Eqs. 25-28 and Fig. 7, turn the wall pressure and impulse of
a fracture run into a geophone signal at 50-200 m in two "basic principles" ways:

* **Vibration estimate I** (Eq. 25): a unit-length cube of wall rock is strained by the peak wall
  pressure, ``Delta = P / E``; its face moves sinusoidally at the field frequency with amplitude
  ``Delta * L`` (L = 1 m), so the velocity amplitude is ``omega Delta L``, ``omega = 2 pi f``
  ("the product of the radian frequency of the field and the maximum displacement").
* **Vibration estimate II** (Eq. 26): the impulse of one field cycle, ``I`` per unit area,
  accelerates a rigid unit cube of rock from rest: ``V = I A / m = I / (rho L)``.  The paper
  also calls it "the column of wall material between the fracture and the measurement location";
  we follow Eq. 26's own definition ("m is the mass of a unit length of cubic volume"), and
  ``column_length_m`` lets a caller choose the other reading.
* **Attenuation** (Eq. 27, Kim & Lee 2000): ``w2 = w1 (r1/r2)^n exp(-alpha (r2 - r1))`` with
  ``n = 0.5`` (buried line source, body waves) and ``alpha = 0``.  Both estimates give the motion of
  the unit cube, whose far face is 1 m from the fracture, so the reference distance is
  ``r1 = 1 m`` (the paper does not state r1; this is our reading).
* **Geophone and SNR** (Eq. 28): a geophone of sensitivity 30 V/(m/s) turns the velocity into a
  voltage; with the background noise at -28 dB and "the reference level at which the noise and
  signals are compared ... assumed to be 0 dB", ``SNR = 10 log10(signal) + 28`` where "the
  *signal* is the estimated geophone voltage".  So ``signal`` is the voltage in volts (0 dB = 1 V)
  and the SNR is its level minus the noise level.  Note that the paper uses ``10 log10`` (a power
  convention) on a voltage; ``convention="amplitude"`` gives ``20 log10`` for comparison.
  Detection needs at least 6 dB (Song et al. 2010, the paper's [52]).

The paper found that neither estimate reaches 6 dB at any SVF or distance (Sec. 4.2, Fig. 7);
:data:`PAPER_TABLES` holds its Tables 1-3 so our runs can be put beside its numbers.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from coupling.studies.parameters import SHALE
from lbm.arguments import choice, real, real_array

__all__ = [
    "DETECTION_THRESHOLD_DB",
    "GEOPHONE_SENSITIVITY_V_PER_M_S",
    "LINE_SOURCE_EXPONENT",
    "NOISE_LEVEL_DB",
    "PAPER_DISTANCES_M",
    "PAPER_TABLES",
    "PAPER_TABLE_MEASURES",
    "PAPER_TRIAL_CYCLES",
    "REFERENCE_DISTANCE_M",
    "attenuate",
    "impulse_method",
    "paper_snr",
    "plot_snr",
    "pressure_method",
    "snr_db",
    "snr_table",
    "velocity_from_impulse",
    "velocity_from_pressure",
    "wall_trace_measures",
]

#: Geophone sensitivity assumed by the paper, Sec. 4.2 [V / (m/s)].
GEOPHONE_SENSITIVITY_V_PER_M_S = 30.0
#: Background noise of a hydraulic-fracturing site at 50 Hz, Sec. 4.2 after Song et al. [dB re 1 V].
NOISE_LEVEL_DB = -28.0
#: SNR needed by Song et al.'s filter to discern a signal, Sec. 4.2 [dB].
DETECTION_THRESHOLD_DB = 6.0
#: Geophone distances of Fig. 7 [m].
PAPER_DISTANCES_M = (50.0, 100.0, 150.0, 200.0)
#: Geometric damping exponent n of Eq. 27 for a buried line source of body waves.
LINE_SOURCE_EXPONENT = 0.5
#: r1 of Eq. 27: the far face of the 1 m cube of estimates I and II (our reading) [m].
REFERENCE_DISTANCE_M = 1.0
#: Field oscillations per fracture trial ("approximately five", Sec. 4.2): the tables' impulses
#: cover the whole trial, Eq. 26 wants one cycle.
PAPER_TRIAL_CYCLES = 5

_CONVENTIONS = {"paper": 10.0, "amplitude": 20.0}


def _freeze(obj: Any) -> Any:
    if isinstance(obj, dict):
        return MappingProxyType({k: _freeze(v) for k, v in obj.items()})
    return obj


def _row(values: tuple[float, float, float]) -> dict[float, float]:
    return dict(zip((25.0, 50.0, 75.0), values, strict=True))


#: The three wall measures of Tables 1-3, in the tables' order (see :data:`PAPER_TABLES`).
PAPER_TABLE_MEASURES = ("average_pressure_pa", "trimmed_pressure_pa", "impulse_per_area_pa_s")


def _table(*rows: tuple[tuple[float, float, float], tuple[float, float, float]],
           ) -> dict[str, dict[str, dict[float, float]]]:
    """``{measure: {"upper": {f: v}, "lower": {f: v}}}`` from one ``(upper, lower)`` pair of
    values at 25/50/75 Hz per measure of :data:`PAPER_TABLE_MEASURES`, in that order."""
    return {m: {"upper": _row(upper), "lower": _row(lower)}
            for m, (upper, lower) in zip(PAPER_TABLE_MEASURES, rows, strict=True)}


#: Tables 1-3 of the paper (Sec. 4.2), all at |E0| = 1e10 N/C, q = 1e-15 C, f = 25/50/75 Hz.
#:
#: ``PAPER_TABLES[svf][measure][wall][frequency_hz]`` for ``svf`` in (0.10, 0.35);
#: ``measure``: ``"average_pressure_pa"`` (time-averaged wall pressure [Pa]),
#: ``"trimmed_pressure_pa"`` (average over the samples with nonzero contact force [Pa]),
#: ``"impulse_per_area_pa_s"`` (time integral of the wall pressure over the whole trial of about
#: five field cycles [Pa s]); ``wall`` in ("upper", "lower").  Values are already scaled by the
#: authors from the model's wall area to a unit area.  Lower-wall values are negative only
#: because of the wall's orientation (Sec. 4.2).  Entries printed as "0" are kept as 0.0; "0.001"
#: and "0.029" (upper wall, 10 %, 50 Hz) have one significant figure.
#:
#: ``PAPER_TABLES["scaling_35_over_10"][measure][wall][frequency_hz]`` is Table 3 (ratios, [-]);
#: "0" means the 10 % value was 0.  Its impulse rows repeat its average-pressure rows digit for
#: digit; the ratios of the Table 1-2 impulses are 3.91 (upper 25 Hz) and 6.07 / 6.37 / 5.77
#: (lower), so the impulse rows of Table 3 look like a typesetting copy and are kept as printed.
PAPER_TABLES: Mapping[Any, Any] = _freeze({
    # per measure (average pressure, trimmed pressure, impulse): (upper wall, lower wall),
    # each at (25, 50, 75) Hz
    0.10: _table(((0.108, 0.001, 0.0), (-0.677, -0.763, -0.977)),
                 ((0.427, 0.029, 0.0), (-1.477, -1.268, -1.231)),
                 ((0.022, 0.0, 0.0), (-0.136, -0.076, -0.065))),
    0.35: _table(((0.427, 0.080, 0.0), (-4.122, -4.838, -5.614)),
                 ((1.173, 0.268, 0.0), (-5.725, -5.079, -5.685)),
                 ((0.086, 0.008, 0.0), (-0.825, -0.484, -0.375))),
    "scaling_35_over_10": _table(((3.97, 54.1, 0.0), (6.09, 6.34, 5.74)),
                                 ((2.75, 9.63, 0.0), (3.88, 4.00, 4.62)),
                                 ((3.97, 54.1, 0.0), (6.09, 6.34, 5.74))),
    "field_amplitude_n_c": 1.0e10,
    "charge_c": 1.0e-15,
    "frequencies_hz": (25.0, 50.0, 75.0),
})


# --- Eqs. 25-28 -------------------------------------------------------------------------------


def velocity_from_pressure(
    peak_pressure_pa: float, frequency_hz: float, youngs_modulus_pa: float,
    cube_length_m: float = 1.0,
) -> float:
    """Vibration estimate I: ``omega (|P| / E) L`` [m/s] (paper Eq. 25).

    Parameters
    ----------
    peak_pressure_pa : peak wall pressure P [Pa]; its sign (wall orientation) is ignored.
    frequency_hz : field frequency f [Hz]; omega = 2 pi f.
    youngs_modulus_pa : Young's modulus E of the wall rock [Pa].
    cube_length_m : edge L of the strained cube, 1 m in the paper.
    """
    p = abs(real("peak_pressure_pa", peak_pressure_pa))
    omega = 2.0 * math.pi * real("frequency_hz", frequency_hz, gt=0)
    strain = p / real("youngs_modulus_pa", youngs_modulus_pa, gt=0)
    return omega * strain * real("cube_length_m", cube_length_m, gt=0)


def velocity_from_impulse(
    impulse_per_cycle_pa_s: float, density_kg_m3: float, column_length_m: float = 1.0
) -> float:
    """Vibration estimate II: ``V2 = |I| / (rho L)`` for a column at rest (paper Eq. 26) [m/s].

    Parameters
    ----------
    impulse_per_cycle_pa_s : impulse per unit wall area over one field cycle I [Pa s]; sign
        ignored.  The paper's tables give the impulse of the whole trial (about
        :data:`PAPER_TRIAL_CYCLES` cycles).
    density_kg_m3 : wall-rock density rho [kg/m^3].
    column_length_m : length L of the unit-section column accelerated, 1 m (the unit cube of
        Eq. 26); the distance to the geophone is the other reading of Sec. 4.2.
    """
    impulse = abs(real("impulse_per_cycle_pa_s", impulse_per_cycle_pa_s))
    mass_per_area = (real("density_kg_m3", density_kg_m3, gt=0)
                     * real("column_length_m", column_length_m, gt=0))
    return impulse / mass_per_area


def attenuate(
    amplitude: float,
    distance_m: ArrayLike,
    reference_distance_m: float = REFERENCE_DISTANCE_M,
    exponent: float = LINE_SOURCE_EXPONENT,
    alpha_per_m: float = 0.0,
) -> np.ndarray:
    """Vibration amplitude at ``distance_m``: ``w1 (r1/r2)^n exp(-alpha (r2 - r1))`` (Eq. 27).

    Parameters
    ----------
    amplitude : w1 at the reference distance (any unit; the result has the same).
    distance_m : r2 [m], scalar or array of shape (k,).
    reference_distance_m : r1 [m].
    exponent : geometric damping n; 0.5 for a buried line source of body waves.
    alpha_per_m : material damping alpha [1/m]; 0 in the paper.

    Returns
    -------
    numpy.ndarray
        w2, shape of ``distance_m``.
    """
    w1 = real("amplitude", amplitude, ge=0)
    r2 = real_array("distance_m", distance_m, positive=True, nonempty=True)
    r1 = real("reference_distance_m", reference_distance_m, gt=0)
    n = real("exponent", exponent, ge=0)
    alpha = real("alpha_per_m", alpha_per_m, ge=0)
    return w1 * (r1 / r2) ** n * np.exp(-alpha * (r2 - r1))


def snr_db(
    signal_v: ArrayLike, noise_db: float = NOISE_LEVEL_DB, reference_v: float = 1.0,
    convention: str = "paper",
) -> np.ndarray:
    """``SNR = 10 log10(signal / reference) - noise_db`` [dB] (paper Eq. 28).

    With ``noise_db = -28`` and ``reference_v = 1`` this is the paper's
    ``10 log(signal) + 28``.  ``convention="amplitude"`` uses ``20 log10`` instead.

    Parameters
    ----------
    signal_v : geophone voltage(s) [V], > 0; scalar or array.
    noise_db : background noise level [dB re ``reference_v``].
    reference_v : the 0 dB level [V].
    convention : "paper" (10 log10) or "amplitude" (20 log10).
    """
    factor = _CONVENTIONS[choice("convention", convention, sorted(_CONVENTIONS))]
    signal = real_array("signal_v", signal_v, positive=True, nonempty=True)
    ref = real("reference_v", reference_v, gt=0)
    return factor * np.log10(signal / ref) - real("noise_db", noise_db)


def snr_table(
    source_velocity_m_s: float,
    distances_m: Sequence[float] = PAPER_DISTANCES_M,
    *,
    sensitivity_v_per_m_s: float = GEOPHONE_SENSITIVITY_V_PER_M_S,
    noise_db: float = NOISE_LEVEL_DB,
    threshold_db: float = DETECTION_THRESHOLD_DB,
    reference_distance_m: float = REFERENCE_DISTANCE_M,
    exponent: float = LINE_SOURCE_EXPONENT,
    alpha_per_m: float = 0.0,
    convention: str = "paper",
) -> list[dict[str, float | bool]]:
    """Geophone velocity, voltage and SNR at each distance (Eqs. 27-28).

    Parameters
    ----------
    source_velocity_m_s : vibration velocity amplitude at ``reference_distance_m`` [m/s], > 0
        (from :func:`velocity_from_pressure` or :func:`velocity_from_impulse`).
    distances_m : geophone distances [m].
    sensitivity_v_per_m_s, noise_db, threshold_db : geophone and detection parameters.
    reference_distance_m, exponent, alpha_per_m : Eq. 27's r1, n and alpha.
    convention : see :func:`snr_db`.

    Returns
    -------
    list of dict
        One per distance with keys ``distance_m``, ``velocity_m_s``, ``signal_v``, ``snr_db``
        and ``detectable`` (``snr_db >= threshold_db``).
    """
    v1 = real("source_velocity_m_s", source_velocity_m_s, gt=0)
    sens = real("sensitivity_v_per_m_s", sensitivity_v_per_m_s, gt=0)
    thr = real("threshold_db", threshold_db)
    choice("convention", convention, sorted(_CONVENTIONS))
    r2 = real_array("distances_m", distances_m, positive=True, nonempty=True)
    if r2.ndim != 1:
        raise ValueError(f"distances_m must be one-dimensional, got shape {r2.shape}")
    velocity = attenuate(v1, r2, reference_distance_m, exponent, alpha_per_m)
    signal = sens * velocity
    snr = snr_db(signal, noise_db, 1.0, convention)
    return [
        {"distance_m": float(r), "velocity_m_s": float(v), "signal_v": float(s),
         "snr_db": float(x), "detectable": bool(x >= thr)}
        for r, v, s, x in zip(r2, velocity, signal, snr, strict=True)
    ]


def pressure_method(
    peak_pressure_pa: float, frequency_hz: float, youngs_modulus_pa: float, **table_kwargs: Any
) -> list[dict[str, float | bool]]:
    """SNR table of vibration estimate I (Eqs. 25, 27, 28); ``table_kwargs`` go to snr_table."""
    return snr_table(velocity_from_pressure(peak_pressure_pa, frequency_hz, youngs_modulus_pa),
                     **table_kwargs)


def impulse_method(
    impulse_per_cycle_pa_s: float, density_kg_m3: float, **table_kwargs: Any
) -> list[dict[str, float | bool]]:
    """SNR table of vibration estimate II (Eqs. 26, 27, 28); ``table_kwargs`` go to snr_table."""
    return snr_table(velocity_from_impulse(impulse_per_cycle_pa_s, density_kg_m3), **table_kwargs)


# --- from a fracture run ----------------------------------------------------------------------


def wall_trace_measures(
    time_s: ArrayLike, force_n: ArrayLike, wall_area_m2: float, frequency_hz: float
) -> dict[str, float]:
    """The paper's three wall measures (Sec. 4.2) from a wall-normal contact-force trace.

    Parameters
    ----------
    time_s : sample times [s], shape (n,), n >= 2, strictly increasing.
    force_n : total wall-normal particle contact force on the wall at those times [N], shape (n,);
        signed as the run reports it (the paper's lower wall is negative).
    wall_area_m2 : wall area the force acts on [m^2] (the "extrapolation to a unit area").
    frequency_hz : field frequency [Hz], to express the impulse per cycle.

    Returns
    -------
    dict
        ``average_pressure_pa`` (time average of F/A, trapezoidal), ``trimmed_pressure_pa``
        (mean of F/A over the samples with nonzero force; 0.0 if there are none),
        ``peak_pressure_pa`` (F/A of largest magnitude, signed), ``impulse_per_area_pa_s``
        (trapezoidal integral of F/A over the trace), ``cycles`` (duration times frequency) and
        ``impulse_per_cycle_pa_s`` (impulse per area divided by ``cycles``).
    """
    t = real_array("time_s", time_s)
    f = real_array("force_n", force_n)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"time_s must be one-dimensional with >= 2 samples, got shape {t.shape}")
    if f.shape != t.shape:
        raise ValueError(f"force_n must have the shape of time_s {t.shape}, got {f.shape}")
    if np.any(np.diff(t) <= 0.0):
        raise ValueError("time_s must be strictly increasing")
    area = real("wall_area_m2", wall_area_m2, gt=0)
    freq = real("frequency_hz", frequency_hz, gt=0)
    p = f / area
    duration = float(t[-1] - t[0])
    impulse = float(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(t)))
    touching = p[p != 0.0]
    cycles = duration * freq
    return {
        "average_pressure_pa": impulse / duration,
        "trimmed_pressure_pa": float(touching.mean()) if touching.size else 0.0,
        "peak_pressure_pa": float(p[np.argmax(np.abs(p))]),
        "impulse_per_area_pa_s": impulse,
        "cycles": cycles,
        "impulse_per_cycle_pa_s": impulse / cycles,
    }


# --- the paper's numbers ----------------------------------------------------------------------

_METHODS = ("pressure", "impulse")
_PRESSURE_MEASURES = ("average_pressure_pa", "trimmed_pressure_pa")
_WALLS = ("upper", "lower")


def paper_snr(
    svf: float,
    method: str,
    *,
    frequency_hz: float = 50.0,
    wall: str = "lower",
    pressure_measure: str = "trimmed_pressure_pa",
    youngs_modulus_pa: float | None = None,
    density_kg_m3: float | None = None,
    trial_cycles: float = PAPER_TRIAL_CYCLES,
    **table_kwargs: Any,
) -> list[dict[str, float | bool]]:
    """SNR table from :data:`PAPER_TABLES` through estimate I or II.

    Parameters
    ----------
    svf : 0.10 or 0.35.
    method : "pressure" (estimate I) or "impulse" (estimate II).
    frequency_hz : 25, 50 or 75 (Fig. 7 is at 50 Hz).
    wall : "lower" (the paper's more reliable wall) or "upper".
    pressure_measure : "trimmed_pressure_pa" (default: the mean pressure while in contact, the
        closest tabulated value to Eq. 25's "peak pressure") or "average_pressure_pa".
    youngs_modulus_pa, density_kg_m3 : wall rock; default :data:`coupling.studies.parameters.SHALE`.
    trial_cycles : field cycles in a trial, to turn the tabulated impulse into one per cycle.
    table_kwargs : passed to :func:`snr_table`.

    Raises
    ------
    ValueError
        Unknown ``svf``, ``method``, ``wall``, ``pressure_measure`` or ``frequency_hz``, or a
        tabulated value of 0 (no contact: no signal to estimate).
    """
    if svf not in (0.10, 0.35):
        raise ValueError(f"svf must be 0.10 or 0.35 (the paper's packs), got {svf!r}")
    choice("method", method, _METHODS)
    choice("wall", wall, _WALLS)
    choice("pressure_measure", pressure_measure, _PRESSURE_MEASURES)
    if frequency_hz not in PAPER_TABLES["frequencies_hz"]:
        raise ValueError(f"frequency_hz must be one of {PAPER_TABLES['frequencies_hz']}, "
                         f"got {frequency_hz!r}")
    cycles = real("trial_cycles", trial_cycles, gt=0)
    measure = pressure_measure if method == "pressure" else "impulse_per_area_pa_s"
    value = PAPER_TABLES[svf][measure][wall][float(frequency_hz)]
    if value == 0.0:
        raise ValueError(f"PAPER_TABLES[{svf}][{measure!r}][{wall!r}][{frequency_hz}] is 0 "
                         "(no wall contact): no signal")
    if method == "pressure":
        e = SHALE.youngs_modulus_pa if youngs_modulus_pa is None else youngs_modulus_pa
        return pressure_method(value, frequency_hz, e, **table_kwargs)
    rho = SHALE.density_kg_m3 if density_kg_m3 is None else density_kg_m3
    return impulse_method(value / cycles, rho, **table_kwargs)


def plot_snr(
    results: Mapping[str, Sequence[Mapping[str, Any]]],
    path: str | Path,
    *,
    threshold_db: float = DETECTION_THRESHOLD_DB,
    title: str = "Decay of SNR with distance (cf. Leonardi et al. 2016, Fig. 7)",
) -> Path:
    """Draw SNR against distance, one curve per entry of ``results``, with the threshold line.

    Parameters
    ----------
    results : label -> table as returned by :func:`snr_table` (keys ``distance_m``, ``snr_db``).
    path : output image file (format from the suffix, e.g. ``.png``).
    threshold_db : detection threshold drawn as a dashed line (6 dB, Song et al.).
    title : figure title.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    if not isinstance(results, Mapping) or not results:
        raise ValueError("results must be a non-empty mapping of label -> SNR table")
    for label, table in results.items():
        if not table or any("distance_m" not in r or "snr_db" not in r for r in table):
            raise ValueError(f"results[{label!r}] must be a non-empty table with 'distance_m' "
                             "and 'snr_db' in every row")
    thr = real("threshold_db", threshold_db)
    out = Path(path)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    try:
        for label, table in results.items():
            ax.plot([r["distance_m"] for r in table], [r["snr_db"] for r in table], "o-",
                    label=label)
        ax.axhline(thr, color="k", ls="--", lw=1.0, label=f"detection threshold {thr:g} dB")
        ax.axhline(0.0, color="0.6", ls=":", lw=1.0)
        ax.set_xlabel("distance from fracture [m]")
        ax.set_ylabel("SNR [dB]")
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(out)
    finally:
        plt.close(fig)
    return out
