"""Scenes: the user-facing description of one LBM-DEM run, loaded from TOML and validated.

A scene is a TOML file (read with :mod:`tomllib`), or the same nested structure of dicts
and lists built in Python, or the frozen dataclasses of this package built directly.  Every
path runs the same checks **before anything runs**: unknown keys, missing keys, wrong types,
out-of-range values and inconsistent combinations (a particle outside the domain, ``tau``
at or below 1/2, ``run.cycles`` with a static field, a DEM time step that does not divide
the LBM step, ...) are collected and raised together as one :class:`SceneError`, each
problem prefixed by its key path, e.g.::

    particles[2].diameter_m: must be > 0, got -0.001
    lattice.tua: unknown key (did you mean 'tau'?; allowed: dx_m, tau, dt_s, ...)

Sections (TOML tables) and the dataclass each one becomes:

=====================  ==============================================================
``description``        free text (top-level string, optional)
``[domain]``           :class:`BoxDomain` (``kind = "box"``) or :class:`FractureDomain`
                       (``kind = "fracture"``)
``[fluid]``            :class:`Fluid` (``enabled = false``: DEM-only, no lattice)
``[lattice]``          :class:`Lattice` (required with a fluid, forbidden without)
``[[particles]]``      :class:`Particle`, one table per particle, or
``[packing]``          :class:`Packing`
``[materials.NAME]``   :class:`~coupling.materials.Material` (its contact properties)
``[dem]``              :class:`Dem`
``[fields.electric]``  :class:`ElectricField`; ``[fields.magnetic]``: :class:`MagneticField`
``[coulomb]``          :class:`Coulomb`; ``[biot_savart]``: :class:`BiotSavart`
``[body_force]``       :class:`BodyForce`
``[gravity]``          :class:`Gravity` (the particles' buoyant weight; no hydrostatic
                       pressure in the fluid)
``[run]``              :class:`Run`
``[output]``           :class:`Output`
=====================  ==============================================================

All quantities are SI and every key names its unit.  Vectors are ``[x, y, z]``.  The
domain occupies ``[0, Lx) x [0, Ly) x [0, Lz)``; the lattice nodes sit at cell centres
(see :mod:`lbm`), so each extent must be a whole number of lattice spacings.

One *step* is one coupled step: one LBM step of ``dt_s`` containing ``dem.substeps`` DEM
steps; in a DEM-only scene one step is one DEM step.  Output intervals count steps.

Derived numbers (``tau`` or ``dt_s`` from Eq. 8, node counts, the DEM time step, the number
of steps, an estimate of the particle speed and lattice Mach number) are in
:attr:`Scene.derived`.

Modules
-------
:mod:`coupling.scene.sections`
    the schema: one dataclass per section, and :class:`Derived`;
:mod:`coupling.scene.errors`
    :class:`SceneError` and the collector of problems the checks share;
:mod:`coupling.scene.validation`
    :class:`Scene` and the checks of a whole scene;
:mod:`coupling.scene.estimates`
    the particle speed, lattice Mach and neighbour-skin estimates the pre-flight and the
    driver share;
:mod:`coupling.scene.parsing`
    TOML and dicts to a :class:`Scene`, and the bundled scenes;
:mod:`coupling.scene.fracture`
    the fracture run of a scene: its packed particles and the DEM deck's variables.

The names in the ``__all__`` of each of these modules but the last, and
:class:`~coupling.materials.Material`, are importable from :mod:`coupling.scene` too.
"""

from coupling.materials import Material
from coupling.scene import errors, estimates, parsing, sections, validation
from coupling.scene.errors import *
from coupling.scene.estimates import *
from coupling.scene.parsing import *
from coupling.scene.sections import *
from coupling.scene.validation import *

__all__ = ["Material"]
__all__ += errors.__all__
__all__ += estimates.__all__
__all__ += parsing.__all__
__all__ += sections.__all__
__all__ += validation.__all__
