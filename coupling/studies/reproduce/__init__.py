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
             :func:`coupling.studies.snr.wall_trace_measures`.  When the coupled fracture
             scene cannot run (no bundled scene, or the driver refuses it) the report says
             NOT RUN and why.
``snr``      Sec. 4.2, Fig. 7: geophone SNR (Eqs. 25-28, :mod:`coupling.studies.snr`) from our
             fracture wall data, or -- labelled as such -- from the paper's Tables 1-2.

Sweep points run through :func:`coupling.studies.sweep.run_sweep` (dask LocalCluster of worker
processes, or ``--scheduler``), each in its own subprocess; finished points are kept in
``OUT/<study>/points`` so an interrupted study resumes.

Scales (:data:`SCALES`): ``paper`` uses the bundled scenes as they are (48^3 nodes, dx = 50 um,
a/dx = 5, E0 in 1e6..1e12 N/C by decades, f in 25/50/75/100 Hz); ``ci`` coarsens the lattice to
24^3 (dx = 100 um, a/dx = 2.5, dt = 2.0e-4 s, tau = 0.56: the start-up Mach estimate of
q E0 = 1e-6 N stays under 0.1), takes E0 in {1e6, 1e9, 1e12} N/C and
f in {25, 50, 100} Hz, and softens the DEM contact modulus to 1e7 Pa (60 instead of 600 DEM
substeps per LBM step at the Rayleigh limit; the free particles of these studies touch nothing
except in the points flagged ``wall-contact``).

Fracture runs at ``paper`` scale are the bundled ``fracture_10`` / ``fracture_35`` scenes at full
length (five cycles, dx = 12.5 um -> 80 x 80 x 46 nodes, dt = 2.5e-7 s, tau = 0.98, DEM
modulus 1e9 Pa, 4 substeps: 800,000 / 400,000 / 266,667 LBM steps per 25 / 50 / 75 Hz run).  At
``ci`` scale they are shrunk, and only in these ways: one field cycle instead of five;
dx = 50 um (20 x 20 x 13 nodes, 2 nodes per particle diameter instead of 8); dt = 1e-5 s
(tau = 1.70, lattice Mach estimate 0.035); DEM modulus 1e7 Pa (Rayleigh time 4.3 us;
15 substeps -> dt_DEM = 0.15 t_R).  Walls, packing (86 / 301 spheres of the bundled
scenes, packed once and shared by the points via ``packing.state_path``), fluid (the bundled
gel, mu = 0.1 Pa s, which the bundled scenes need for the Mach pre-flight to pass), charge,
field amplitude and body force are the bundled scenes'.

The particle and fluid values the paper leaves unstated come from the bundled scenes, which
use :mod:`coupling.studies.parameters` (quartz 2650 kg/m^3, slickwater/water 1000 kg/m^3 and
1 mPa s); :class:`Physical` overrides them.

Modules, in the order a run goes through them:

* :mod:`~coupling.studies.reproduce.scales`: the paper's set-up values, :class:`ScaleSpec`,
  :data:`SCALES` and :class:`Physical`;
* :mod:`~coupling.studies.reproduce.points`: the sweep points (:func:`oscillation_points`,
  :func:`fracture_points`);
* :mod:`~coupling.studies.reproduce.measures`: what each point's subprocess computes from its
  ``results.h5`` (:func:`oscillation_measures`, :func:`wall_measures`, :func:`fit_oscillation`);
* :mod:`~coupling.studies.reproduce.findings`: the paper's findings (i)-(iv) checked on the
  records (:func:`finding_checks`);
* :mod:`~coupling.studies.reproduce.figures`: Figs. 3-6;
* :mod:`~coupling.studies.reproduce.sections`: each study's sweep, figures, CSVs and section of
  the report;
* :mod:`~coupling.studies.reproduce.report`: :func:`run_studies`, ``report.md`` and the command
  line (``add_arguments``, ``main``).
"""

from coupling.studies.reproduce.findings import finding_checks
from coupling.studies.reproduce.measures import (
    fit_oscillation,
    oscillation_measures,
    wall_measures,
)
from coupling.studies.reproduce.points import (
    fracture_availability,
    fracture_points,
    oscillation_points,
)
from coupling.studies.reproduce.report import run_studies
from coupling.studies.reproduce.scales import (
    PAPER_FORCE_10PCT_N,
    SCALES,
    STUDIES,
    Physical,
    ScaleSpec,
)

__all__ = [
    "PAPER_FORCE_10PCT_N",
    "SCALES",
    "STUDIES",
    "Physical",
    "ScaleSpec",
    "finding_checks",
    "fit_oscillation",
    "fracture_availability",
    "fracture_points",
    "oscillation_measures",
    "oscillation_points",
    "run_studies",
    "wall_measures",
]
