"""Geophone SNR path (paper Sec. 4.2, Eqs. 25-28): exact arithmetic, the paper's tables and its
qualitative finding, wall-trace measures and the plot."""

from __future__ import annotations

import math

import numpy as np
import pytest
from golden import golden

from coupling.studies import snr
from coupling.studies.parameters import SHALE

# Plain float arithmetic of a handful of operations: 1e-14 relative is rounding only.
EXACT = 1e-14


def test_eq25_and_eq26_velocities():
    assert snr.velocity_from_pressure(-5.079, 50.0, 30e9) == pytest.approx(
        2 * math.pi * 50.0 * 5.079 / 30e9, rel=EXACT)
    assert snr.velocity_from_pressure(5.079, 50.0, 30e9, cube_length_m=2.0) == pytest.approx(
        2 * 2 * math.pi * 50.0 * 5.079 / 30e9, rel=EXACT)
    assert snr.velocity_from_impulse(-0.0968, 2550.0) == pytest.approx(0.0968 / 2550.0, rel=EXACT)
    assert snr.velocity_from_impulse(0.0968, 2550.0, column_length_m=50.0) == pytest.approx(
        0.0968 / (2550.0 * 50.0), rel=EXACT)
    with pytest.raises(ValueError, match="youngs_modulus_pa"):
        snr.velocity_from_pressure(1.0, 50.0, 0.0)
    with pytest.raises(TypeError, match="density_kg_m3"):
        snr.velocity_from_impulse(1.0, None)


def test_eq27_attenuation_exact():
    r = np.array([1.0, 4.0, 50.0, 200.0])
    assert snr.attenuate(2.0, r) == pytest.approx(2.0 * r**-0.5, rel=EXACT)
    assert snr.attenuate(2.0, 1.0)[()] == 2.0  # w2 = w1 at r2 = r1
    w = snr.attenuate(1.0, 100.0, reference_distance_m=50.0, exponent=1.0, alpha_per_m=0.01)
    assert w == pytest.approx(0.5 * math.exp(-0.5), rel=EXACT)
    with pytest.raises(ValueError, match="distance_m"):
        snr.attenuate(1.0, [50.0, -1.0])
    with pytest.raises(ValueError, match="alpha_per_m"):
        snr.attenuate(1.0, 50.0, alpha_per_m=-1.0)


def test_eq28_snr_exact():
    assert snr.snr_db(1.0)[()] == 28.0  # 10 log10(1) + 28
    assert snr.snr_db(10**-2.8) == pytest.approx(0.0, abs=1e-12)
    assert snr.snr_db(10**-2.2)[()] == pytest.approx(snr.DETECTION_THRESHOLD_DB, abs=1e-12)
    assert snr.snr_db(0.1, convention="amplitude")[()] == pytest.approx(-20.0 + 28.0, abs=1e-12)
    assert snr.snr_db(2.0, noise_db=-10.0, reference_v=2.0)[()] == 10.0
    with pytest.raises(ValueError, match="convention must be one of"):
        snr.snr_db(1.0, convention="power")
    with pytest.raises(ValueError, match="signal_v"):
        snr.snr_db(0.0)


def test_snr_table_chain_and_distance_decay():
    v1 = 3.8e-5
    table = snr.snr_table(v1)
    assert [row["distance_m"] for row in table] == list(snr.PAPER_DISTANCES_M)
    for row in table:
        v = v1 * (1.0 / row["distance_m"]) ** 0.5
        assert row["velocity_m_s"] == pytest.approx(v, rel=EXACT)
        assert row["signal_v"] == pytest.approx(30.0 * v, rel=EXACT)
        assert row["snr_db"] == pytest.approx(10 * math.log10(30.0 * v) + 28.0, rel=EXACT)
        assert row["detectable"] is (row["snr_db"] >= 6.0)
    # Eq. 27 with n = 1/2 inside Eq. 28: SNR(r2) - SNR(r1) = 5 log10(r1 / r2), -3.0103 dB for 4x.
    assert table[-1]["snr_db"] - table[0]["snr_db"] == pytest.approx(5 * math.log10(0.25),
                                                                     abs=1e-12)
    loud = snr.snr_table(1.0, [50.0])[0]
    assert loud["detectable"] and loud["snr_db"] == pytest.approx(
        10 * math.log10(30 / math.sqrt(50)) + 28, abs=1e-12)
    with pytest.raises(ValueError, match="distances_m must be one-dimensional"):
        snr.snr_table(1.0, [[50.0]])
    with pytest.raises(ValueError, match="convention"):
        snr.snr_table(1.0, convention="db")


def test_paper_tables_extraction_consistent_with_table3():
    t10, t35, ratio = snr.PAPER_TABLES[0.10], snr.PAPER_TABLES[0.35], \
        snr.PAPER_TABLES["scaling_35_over_10"]
    # Table 3 = Table 2 / Table 1 for the lower wall (the paper's reliable wall) and the upper wall
    # at 25 Hz.  Table 1-2 entries have 3 decimals (+-0.0005), Table 3 three figures (+-0.5 in
    # the last): the ratio must fall in the interval those roundings allow.
    cases = [("average_pressure_pa", "lower", f) for f in (25.0, 50.0, 75.0)]
    cases += [("trimmed_pressure_pa", "lower", f) for f in (25.0, 50.0, 75.0)]
    cases += [("average_pressure_pa", "upper", 25.0), ("trimmed_pressure_pa", "upper", 25.0)]
    for measure, wall, f in cases:
        a, b = abs(t10[measure][wall][f]), abs(t35[measure][wall][f])
        lo, hi = (b - 5e-4) / (a + 5e-4), (b + 5e-4) / (a - 5e-4)
        printed = ratio[measure][wall][f]
        step = 10 ** (math.floor(math.log10(printed)) - 2) / 2  # half a unit of the 3rd figure
        assert lo - step <= printed <= hi + step, (measure, wall, f)
    with pytest.raises(TypeError):
        snr.PAPER_TABLES[0.10]["average_pressure_pa"]["lower"][50.0] = 1.0  # read-only


def _all_paper_tables_at(frequency_hz: float, **kwargs) -> dict[str, list[dict]]:
    out = {}
    for svf in (0.10, 0.35):
        for wall in ("upper", "lower"):
            for method, measure in (("pressure", "average_pressure_pa"),
                                    ("pressure", "trimmed_pressure_pa"), ("impulse", None)):
                key = measure or "impulse_per_area_pa_s"
                if snr.PAPER_TABLES[svf][key][wall][frequency_hz] == 0.0:
                    continue  # no contact at all: no signal to estimate
                extra = {"pressure_measure": measure} if measure else {}
                out[f"{svf} {wall} {method} {measure}"] = snr.paper_snr(
                    svf, method, frequency_hz=frequency_hz, wall=wall, **extra, **kwargs)
    return out


def test_paper_values_reproduce_the_papers_finding_at_50_hz():
    """Sec. 4.2: neither estimate meets 6 dB at any SVF or distance; the signal is dominated by
    the background noise (SNR < 0 dB) at 50-200 m."""
    results = _all_paper_tables_at(50.0)
    # 2 SVF x 2 walls x 3 measures, less the 10 % upper-wall impulse printed as 0 at 50 Hz.
    assert len(results) == 11
    for label, table in results.items():
        assert [r["distance_m"] for r in table] == [50.0, 100.0, 150.0, 200.0]
        assert not any(r["detectable"] for r in table), label
        assert max(r["snr_db"] for r in table) < 0.0, label
    # The denser pack gives the larger signal (Table 3 ratios > 1), so its curve lies above.
    for method in ("pressure", "impulse"):
        assert snr.paper_snr(0.35, method)[0]["snr_db"] > snr.paper_snr(0.10, method)[0]["snr_db"]
    # Our numbers for the record (lower wall, trimmed pressure, 5 cycles, shale E 30 GPa,
    # rho 2550): estimate I about -38 dB, estimate II about -10 dB at 50 m for 35 % SVF, as
    # stored in tests/regression/golden_values.json (a few float operations: rel 1e-12)
    for method in ("pressure", "impulse"):
        assert snr.paper_snr(0.35, method)[0]["snr_db"] == pytest.approx(
            golden(f"snr.paper_snr.svf35.{method}.50m_db"), rel=1e-12)


@pytest.mark.parametrize("frequency_hz", [25.0, 50.0, 75.0])
def test_finding_is_robust_to_the_unstated_choices(frequency_hz):
    # Softest shale of Sone & Zoback (10 GPa), the whole-trial impulse taken as one cycle, the
    # 20 log10 convention would only lower it further (signals < 1 V): still no detection.
    results = _all_paper_tables_at(frequency_hz, youngs_modulus_pa=10e9, trial_cycles=1)
    assert results
    for label, table in results.items():
        assert max(r["snr_db"] for r in table) < snr.DETECTION_THRESHOLD_DB, label
        assert all(r["signal_v"] < 1.0 for r in table)


def test_paper_snr_rejects_bad_choices():
    with pytest.raises(ValueError, match="svf must be"):
        snr.paper_snr(0.2, "pressure")
    with pytest.raises(ValueError, match="method must be"):
        snr.paper_snr(0.10, "energy")
    with pytest.raises(ValueError, match="wall must be"):
        snr.paper_snr(0.10, "pressure", wall="side")
    with pytest.raises(ValueError, match="pressure_measure"):
        snr.paper_snr(0.10, "pressure", pressure_measure="peak")
    with pytest.raises(ValueError, match="frequency_hz"):
        snr.paper_snr(0.10, "pressure", frequency_hz=60.0)
    with pytest.raises(ValueError, match="no wall contact"):
        snr.paper_snr(0.10, "impulse", wall="upper")
    assert snr.paper_snr(0.10, "pressure", youngs_modulus_pa=SHALE.youngs_modulus_pa) == \
        snr.paper_snr(0.10, "pressure")


def test_wall_trace_measures_on_half_sine_impacts():
    f, f0, area, cycles = 50.0, 2.0e-3, 4.0e-6, 5
    n = 2000 * cycles
    t = np.linspace(0.0, cycles / f, n + 1)
    s = np.sin(2 * np.pi * f * t)
    # Lower wall: negative.  Out of contact a DEM trace is exactly 0; sin(k pi) is ~1e-16 here.
    force = np.where(s > 1e-9, -f0 * s, 0.0)
    m = snr.wall_trace_measures(t, force, area, f)
    p0 = f0 / area
    # Trapezoidal rule with 2000 samples per cycle: relative error ~ (2 pi / 2000)^2 / 12 ~ 1e-6.
    assert m["impulse_per_area_pa_s"] == pytest.approx(-cycles * p0 / (np.pi * f), rel=1e-5)
    assert m["average_pressure_pa"] == pytest.approx(-p0 / np.pi, rel=1e-5)
    assert m["cycles"] == pytest.approx(cycles, rel=EXACT)
    assert m["impulse_per_cycle_pa_s"] == pytest.approx(-p0 / (np.pi * f), rel=1e-5)
    # The trimmed value averages samples: the N - 1 = 999 interior samples of each contact sum to
    # cot(pi / 2N), so their mean exceeds the time mean 2/pi by 1/N = 1e-3 relative.
    n_contact = 1000
    assert m["trimmed_pressure_pa"] == pytest.approx(
        -p0 / math.tan(math.pi / (2 * n_contact)) / (n_contact - 1), rel=1e-9)
    assert m["trimmed_pressure_pa"] == pytest.approx(-2 * p0 / np.pi, rel=1.5e-3)
    assert m["peak_pressure_pa"] == pytest.approx(-p0, rel=1e-6)  # sample at the crest
    # The run's measures feed the SNR path directly.
    table = snr.impulse_method(m["impulse_per_cycle_pa_s"], SHALE.density_kg_m3)
    assert table[0]["velocity_m_s"] == pytest.approx(
        p0 / (np.pi * f) / SHALE.density_kg_m3 / math.sqrt(50.0), rel=1e-5)
    assert snr.wall_trace_measures(t, np.zeros_like(t), area, f)["trimmed_pressure_pa"] == 0.0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (([0.0], [1.0], 1.0, 50.0), "time_s must be one-dimensional"),
        (([0.0, 1.0], [1.0], 1.0, 50.0), "force_n must have the shape"),
        (([0.0, 0.0], [1.0, 1.0], 1.0, 50.0), "strictly increasing"),
        (([0.0, 1.0], [1.0, np.nan], 1.0, 50.0), "finite"),
        (([0.0, 1.0], [1.0, 1.0], 0.0, 50.0), "wall_area_m2"),
    ],
)
def test_wall_trace_measures_rejects_bad_input(args, message):
    with pytest.raises(ValueError, match=message):
        snr.wall_trace_measures(*args)


def test_plot_snr_writes_figure(tmp_path):
    results = {"35 % SVF, estimate I": snr.paper_snr(0.35, "pressure"),
               "35 % SVF, estimate II": snr.paper_snr(0.35, "impulse")}
    out = snr.plot_snr(results, tmp_path / "fig7.png")
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    with pytest.raises(ValueError, match="non-empty mapping"):
        snr.plot_snr({}, tmp_path / "x.png")
    with pytest.raises(ValueError, match="snr_db"):
        snr.plot_snr({"a": [{"distance_m": 1.0}]}, tmp_path / "x.png")
