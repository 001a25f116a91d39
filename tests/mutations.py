"""Run the validation tests with their checked quantity made wrong, to see them fail.

A pytest plugin: ``--mutate NAME`` replaces one function of a check by a wrapper that
returns a wrong value (or runs the physics with a wrong parameter) for the whole run::

    NUMBA_NUM_THREADS=1 PYTHONPATH=$PWD python -m pytest -p tests.mutations \\
        --mutate drag*1.1 tests/validation/test_imb_drag.py

Python subprocesses started by the run (``coupling.studies.sweep``'s points, the LAMMPS
child) get the same mutation: the plugin puts a ``sitecustomize`` that applies it first on
their ``PYTHONPATH``.  Every test that checks the mutated quantity must then fail; ``docs/validation.md``
("Mutations") records which mutation made which test fail.  ``--mutate list`` prints the
mutations.  Without ``--mutate`` the plugin changes nothing.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

Patch = tuple[Any, str, Any]


def _drag(factor: float, per_offset: float = 0.0) -> list[Patch]:
    """K of every Zick & Homsy case times ``factor`` and ``1 + per_offset * sum(offset)``
    (the sphere's offset in its cell, in nodes); rel_error from the wrong K."""
    from coupling.checks import imb

    real = imb.drag_array_case

    def mutated(*args, **kwargs):
        row = dict(real(*args, **kwargs))
        row["K"] *= factor * (1.0 + per_offset * sum(kwargs.get("offset", (0.0,))))
        row["rel_error"] = (row["K"] - row["K_ref"]) / row["K_ref"]
        return row

    return [(imb, "drag_array_case", mutated)]


def _oscillation(amplitude: float = 1.0, lag: float = 1.0) -> list[Patch]:
    """The fitted displacement amplitude times ``amplitude`` and the velocity lag
    (phase - pi/2) times ``lag``, in both the driver path and the side path."""
    from coupling.checks import oscillating

    real = oscillating.fit_sinusoid_drift

    def mutated(t, x, omega):
        amp, psi, drift, resid = real(t, x, omega)
        return amp * amplitude, 0.5 * math.pi + lag * (psi - 0.5 * math.pi), drift, resid

    return [(oscillating, "fit_sinusoid_drift", mutated)]


def _restitution() -> list[Patch]:
    """Head-on impacts in LIGGGHTS with the wrong restitution: e = 1 run at 0.8, any
    other e at 0.9 e (the LAMMPS run and the references keep the right value)."""
    from coupling.checks import dem

    real = dem.liggghts_impact

    def mutated(kind, restitution, *args, **kwargs):
        wrong = 0.8 if restitution == 1.0 else 0.9 * restitution
        return real(kind, wrong, *args, **kwargs)

    return [(dem, "liggghts_impact", mutated)]


def _dem_measured(factor: float) -> list[Patch]:
    """Every DEM case's measured value times ``factor`` (a given rel_error gets
    ``|factor - 1|`` added: those cases compare two runs, not a value)."""
    from coupling.checks import dem

    real = dem._case

    def mutated(name, measured, reference, tolerance, rel_error=None):
        if rel_error is not None:
            return real(name, measured * factor, reference, tolerance,
                        rel_error + abs(factor - 1.0))
        return real(name, measured * factor, reference, tolerance)

    return [(dem, "_case", mutated)]


def _friction(mu: float) -> list[Patch]:
    """The LIGGGHTS oblique impacts run with friction ``mu`` (the NumPy references and
    LAMMPS keep coupling.checks.oblique.OBLIQUE's 0.5)."""
    from coupling.checks import oblique

    real = oblique.liggghts_oblique

    def mutated(*args, **kwargs):
        right = oblique.OBLIQUE["friction"]
        oblique.OBLIQUE["friction"] = mu
        try:
            return real(*args, **kwargs)
        finally:
            oblique.OBLIQUE["friction"] = right

    return [(oblique, "liggghts_oblique", mutated)]


def _one_law() -> list[Patch]:
    """The NumPy reference of the oblique impacts ignores the law it is given and always
    integrates LIGGGHTS' (lever arm R - delta/2, Coulomb cap on the spring)."""
    from coupling.checks import oblique

    real = oblique.reference_impact

    def mutated(kind, speed_m_s, tangential_speed_m_s, tangential_damping, law, *args,
                **kwargs):
        return real(kind, speed_m_s, tangential_speed_m_s, tangential_damping,
                    oblique.LIGGGHTS_LAW, *args, **kwargs)

    return [(oblique, "reference_impact", mutated)]


def _no_contacts() -> list[Patch]:
    """The 27-sphere box of the binary-identity check starts at rest without gravity, so
    no sphere touches another or a wall."""
    from coupling.checks import dem

    still = {**dem.IDENTITY_VARIABLES, "vx_m_s": 0.0, "vy_m_s": 0.0, "vz_m_s": 0.0,
             "gravity_m_s2": 0.0}
    return [(dem, "IDENTITY_VARIABLES", still)]


def _em_force(factor: float) -> list[Patch]:
    """The total EM force (Coulomb + Lorentz, Eqs. 22-24) times ``factor``."""
    from coupling.em import ElectromagneticForces

    real = ElectromagneticForces.compute

    def mutated(self, *args, **kwargs):
        force = real(self, *args, **kwargs)
        force *= factor
        return force

    return [(ElectromagneticForces, "compute", mutated)]


def _coulomb(factor: float) -> list[Patch]:
    """Every ElectromagneticForces computes with ``factor`` times its Coulomb constant
    (Eq. 23), set after its argument checks; the fields (Eqs. 22, 24) unchanged."""
    from coupling.em import ElectromagneticForces

    real = ElectromagneticForces.__init__

    def mutated(self, **kwargs):
        real(self, **kwargs)
        self.coulomb_constant_n_m2_c2 *= factor

    return [(ElectromagneticForces, "__init__", mutated)]


def _em_measured(factor: float) -> list[Patch]:
    """Every EM case's measured value times ``factor``."""
    from coupling.checks import em

    real = em._result

    def mutated(case, measured, reference, **extra):
        return real(case, measured * factor, reference, **extra)

    return [(em, "_result", mutated)]


def _viscosity(factor: float) -> list[Patch]:
    """LBMSolver relaxes at the tau of ``factor`` times the viscosity it is given
    ((tau - 1/2) times factor, Eq. 8); the references keep the right viscosity."""
    from lbm import solver

    class Mutated(solver.LBMSolver):
        def __init__(self, shape, tau, *args, **kwargs):
            super().__init__(shape, 0.5 + factor * (tau - 0.5), *args, **kwargs)

    return [(solver, "LBMSolver", Mutated)]


#: name -> (what is wrong, the patches it makes)
MUTATIONS: dict[str, tuple[str, Callable[[], list[Patch]]]] = {
    "drag*1.1": ("Zick & Homsy K x 1.1", lambda: _drag(1.1)),
    "drag*0.9": ("Zick & Homsy K x 0.9", lambda: _drag(0.9)),
    "drag+offset": ("Zick & Homsy K x (1 + 0.02 sum(offset in cell))", lambda: _drag(1.0, per_offset=0.02)),
    "amplitude*1.1": ("oscillating sphere |X| x 1.1", lambda: _oscillation(amplitude=1.1)),
    "lag*1.1": ("oscillating sphere velocity lag x 1.1", lambda: _oscillation(lag=1.1)),
    "e=0.8": ("LIGGGHTS head-on impacts: e = 1 run at 0.8, e = 0.8 at 0.72", _restitution),
    "dem*1.01": ("every DEM case's measured value x 1.01", lambda: _dem_measured(1.01)),
    "mu=0.55": ("LIGGGHTS oblique impacts at friction 0.55 instead of 0.5",
                lambda: _friction(0.55)),
    "one-law": ("the oblique NumPy reference always integrates LIGGGHTS' law", _one_law),
    "no-contacts": ("the identity box starts at rest without gravity", _no_contacts),
    "em*1.1": ("EM force x 1.1", lambda: _em_force(1.1)),
    "coulomb=0": ("Coulomb constant 0 (no particle-particle force)", lambda: _coulomb(0.0)),
    "em*1.01": ("every EM case's measured value x 1.01", lambda: _em_measured(1.01)),
    "viscosity*1.1": ("LBM viscosity x 1.1", lambda: _viscosity(1.1)),
}


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--mutate", default=None, metavar="NAME",
                     help="make one checked quantity wrong (tests.mutations.MUTATIONS); "
                          "'list' prints them")


def pytest_configure(config: pytest.Config) -> None:
    name = config.getoption("--mutate")
    if name is None:
        return
    if name == "list":
        for key, (what, _) in MUTATIONS.items():
            print(f"{key:15s} {what}")
        pytest.exit("mutations listed", returncode=0)
    if name not in MUTATIONS:
        raise pytest.UsageError(f"--mutate must be one of {', '.join(MUTATIONS)} or 'list'; "
                                f"got {name!r}")
    config._mutation_undo = apply(name)
    # subprocesses: a sitecustomize that applies the same mutation when Python starts
    site = tempfile.TemporaryDirectory(prefix="mutation-")
    root = Path(__file__).resolve().parent.parent
    (Path(site.name) / "sitecustomize.py").write_text(
        "import sys\n"
        f"sys.path.insert(0, {str(root)!r})\n"
        "try:\n"
        "    from tests.mutations import apply\n"
        f"    apply({name!r})\n"
        "except ImportError:  # a Python without the project (or pytest): nothing to mutate\n"
        "    pass\n")
    config._mutation_site = site
    config._mutation_env = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = os.pathsep.join(
        p for p in (site.name, config._mutation_env) if p)


def apply(name: str) -> list[tuple[Any, str, Any]]:
    """Make mutation ``name``; returns what undoes it (owner, attribute, right value)."""
    undo = []
    for owner, attr, value in MUTATIONS[name][1]():
        undo.append((owner, attr, getattr(owner, attr)))
        setattr(owner, attr, value)
    return undo


def pytest_report_header(config: pytest.Config) -> str | None:
    name = config.getoption("--mutate")
    return None if name is None else f"mutation {name}: {MUTATIONS[name][0]}"


def pytest_unconfigure(config: pytest.Config) -> None:
    for owner, attr, value in reversed(getattr(config, "_mutation_undo", [])):
        setattr(owner, attr, value)
    site = getattr(config, "_mutation_site", None)
    if site is not None:
        if config._mutation_env is None:
            os.environ.pop("PYTHONPATH", None)
        else:
            os.environ["PYTHONPATH"] = config._mutation_env
        site.cleanup()
