"""What the reproduction runs: the paper's set-up values, the two ``--scale`` sizes
(:class:`ScaleSpec`, :data:`SCALES`) and the particle/fluid overrides (:class:`Physical`).

The sizes are described in the :mod:`coupling.studies.reproduce` docstring.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from lbm.arguments import real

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


#: The two scales (described in the :mod:`coupling.studies.reproduce` docstring).
SCALES: Mapping[str, ScaleSpec] = {
    "ci": ScaleSpec("ci", fields_n_c=(1e6, 1e9, 1e12), frequencies_hz=(25.0, 50.0, 100.0),
                    dx_m=1.0e-4, dt_s=2.0e-4, dem_substeps=60, dem_youngs_modulus_pa=1.0e7,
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


#: No overrides: every particle and fluid value is the bundled scene's.
BUNDLED_PHYSICAL = Physical()
