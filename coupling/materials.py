"""Materials: the one type for the elastic and contact properties of a solid.

:class:`Material` is what a scene's ``[materials.NAME]`` table becomes
(:mod:`coupling.scene`), what the physical defaults of the seed paper's set-up are
(:mod:`coupling.studies.parameters`: ``QUARTZ``, ``SHALE``) and what the fracture packing
runs with (:func:`coupling.fracture.pack_fracture`).  Its four contact properties are the
per-type values of LIGGGHTS' ``hertz`` model (Young's modulus, Poisson's ratio, restitution,
friction); a label and a mass density are optional, for the callers that know one (in a
scene the density belongs to the particles, not to the material).

A material is checked when it is built (:mod:`lbm.arguments`: ``TypeError`` for a wrong
type, ``ValueError`` out of range, the message naming ``Material.<field>``), for the
physically admissible ranges only; what a particular consumer needs on top -- LIGGGHTS'
smallest Young's modulus and Poisson's ratio >= 0 in a scene, Poisson's ratio > 0 for the
packer -- is checked by that consumer.  Frozen; derive variants with ``.replace(...)``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Self

from lbm import arguments

__all__ = ["CONTACT_FIELDS", "Material", "Replaceable", "contact_pair", "label",
           "real_in_interval"]

#: The four contact properties of a material (the LIGGGHTS ``hertz`` per-type values), in
#: the order of :class:`Material`'s constructor.
CONTACT_FIELDS = ("youngs_modulus_pa", "poisson_ratio", "restitution", "friction")


def label(name: str, value: object) -> str:
    """``value`` if it is a non-empty string (a label); ``TypeError`` naming ``name`` if not."""
    if not isinstance(value, str) or not value:
        raise TypeError(f"{name} must be a non-empty str, got {value!r}")
    return value


def real_in_interval(name: str, value: object, lo: float, hi: float, *, lo_open: bool,
                     hi_open: bool) -> float:
    """``value`` as a finite float in the interval from ``lo`` to ``hi``.

    Type and finiteness are checked by :func:`lbm.arguments.real`; the range message names
    the interval in the usual notation, e.g. ``poisson_ratio must lie in (-1.0, 0.5), got
    0.5`` (``(``/``)`` open, ``[``/``]`` closed ends).
    """
    out = arguments.real(name, value)
    ok_lo = out > lo if lo_open else out >= lo
    ok_hi = out < hi if hi_open else out <= hi
    if not (ok_lo and ok_hi):
        interval = f"{'(' if lo_open else '['}{lo}, {hi}{')' if hi_open else ']'}"
        raise ValueError(f"{name} must lie in {interval}, got {value!r}")
    return out


class Replaceable:
    """``replace(**changes)`` for frozen dataclasses, naming the allowed fields on a typo."""

    def replace(self, **changes: Any) -> Self:
        """Return a copy with ``changes`` applied and validated again.

        Raises
        ------
        ValueError
            A key is not a field of this class (the message lists allowed and unknown keys).
        """
        allowed = [f.name for f in dataclasses.fields(self)]  # type: ignore[arg-type]
        unknown = sorted(set(changes) - set(allowed))
        if unknown:
            raise ValueError(f"{type(self).__name__}.replace: unknown field(s) {unknown}; "
                             f"allowed: {allowed}")
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]


@dataclass(frozen=True)
class Material(Replaceable):
    """Elastic and contact properties of a solid (the LIGGGHTS ``hertz`` model's values).

    The constructor takes the four contact properties by position or keyword, ``name`` and
    ``density_kg_m3`` by keyword only.

    Attributes
    ----------
    name : label used in output, a non-empty string; None: unnamed (a scene names its
        materials by their ``[materials.NAME]`` key instead).
    density_kg_m3 : mass density [kg/m^3], > 0; None: not part of this material (a scene
        gives each particle its density).
    youngs_modulus_pa : Young's modulus E [Pa], > 0.
    poisson_ratio : Poisson's ratio nu, in (-1, 0.5).
    restitution : normal coefficient of restitution of a contact with this material, in (0, 1].
    friction : Coulomb sliding friction coefficient, >= 0.
    """

    name: str | None = field(default=None, kw_only=True)
    density_kg_m3: float | None = field(default=None, kw_only=True)
    youngs_modulus_pa: float
    poisson_ratio: float
    restitution: float
    friction: float

    def __post_init__(self) -> None:
        o = type(self).__name__
        if self.name is not None:
            label(f"{o}.name", self.name)
        values: dict[str, float] = {}
        if self.density_kg_m3 is not None:
            values["density_kg_m3"] = arguments.real(f"{o}.density_kg_m3", self.density_kg_m3,
                                                     gt=0)
        values |= {
            "youngs_modulus_pa": arguments.real(f"{o}.youngs_modulus_pa",
                                                self.youngs_modulus_pa, gt=0),
            "poisson_ratio": real_in_interval(f"{o}.poisson_ratio", self.poisson_ratio,
                                              -1.0, 0.5, lo_open=True, hi_open=True),
            "restitution": real_in_interval(f"{o}.restitution", self.restitution, 0.0, 1.0,
                                            lo_open=True, hi_open=False),
            "friction": real_in_interval(f"{o}.friction", self.friction, 0.0, math.inf,
                                         lo_open=False, hi_open=True),
        }
        for key, value in values.items():
            object.__setattr__(self, key, value)

    @property
    def shear_modulus_pa(self) -> float:
        """Shear modulus ``G = E / (2 (1 + nu))`` [Pa]."""
        return self.youngs_modulus_pa / (2.0 * (1.0 + self.poisson_ratio))

    @property
    def contact_modulus_pa(self) -> float:
        """Plane-strain modulus ``E / (1 - nu^2)`` [Pa] (Johnson 1985, Sec. 4.2)."""
        return self.youngs_modulus_pa / (1.0 - self.poisson_ratio**2)

    def contact_properties(self) -> dict[str, float]:
        """The four contact properties (:data:`CONTACT_FIELDS`) by name."""
        return {key: getattr(self, key) for key in CONTACT_FIELDS}

    def softened(self, youngs_modulus_pa: float) -> Material:
        """The same material with a reduced Young's modulus for DEM.

        The label gains `` (softened)``.  Softening is customary in DEM because the Hertz
        contact time, and with it the DEM time step (seed paper Eq. 13), scales as
        ``E^(-2/5)`` (see :class:`coupling.studies.parameters.PaperDefaults`).

        Raises
        ------
        ValueError
            The value is not positive or exceeds the real modulus.
        """
        e = arguments.real(f"{type(self).__name__}.softened youngs_modulus_pa",
                           youngs_modulus_pa, gt=0)
        if e > self.youngs_modulus_pa:
            raise ValueError(
                f"softened youngs_modulus_pa must be <= the real {self.youngs_modulus_pa:g} Pa, "
                f"got {youngs_modulus_pa!r}")
        name = None if self.name is None else f"{self.name} (softened)"
        return self.replace(name=name, youngs_modulus_pa=e)


def contact_pair(first: Material, second: Material) -> tuple[float, float]:
    """Restitution and friction ``(e, mu)`` of a contact between two materials.

    LIGGGHTS takes them per pair of atom types (``coefficientRestitution`` and
    ``coefficientFriction peratomtypepair``); the pair value is the smaller of the two
    materials' values, for both: the friction rule of Yade's
    ``Ip2_FrictMat_FrictMat_FrictPhys`` (contact friction angle = the smaller of the two
    materials' angles; Smilauer et al., *Yade documentation*, 2nd ed., 2015, Sec.
    "Contact physics"), and for restitution its ``MatchMaker(algo="min")``: a contact is
    no more elastic than its more dissipative body.  Young's modulus and Poisson's ratio
    are per material (LIGGGHTS combines them into ``Y*`` itself).
    """
    for name, m in (("first", first), ("second", second)):
        if not isinstance(m, Material):
            raise TypeError(f"{name} must be a Material, got {type(m).__name__}")
    return (min(first.restitution, second.restitution), min(first.friction, second.friction))
