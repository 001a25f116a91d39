"""The electromagnetic sections of a scene: the applied fields (Eq. 22) and the pair sums
(Eqs. 23-24), re-exported by :mod:`coupling.scene.sections`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

from coupling.scene.errors import _floatify, _Problems

__all__ = ["COULOMB_K_N_M2_C2", "BiotSavart", "Coulomb", "ElectricField", "MagneticField"]

#: Coulomb constant k = 1 / (4 pi eps0) [N m^2 C^-2], CODATA 2018 (the paper rounds to 9.0e9).
COULOMB_K_N_M2_C2 = 8.9875517923e9

Vector = tuple[float, float, float]


@dataclass(frozen=True)
class _UniformField:
    """A uniform applied field ``amplitude sin(2 pi f t + phase)``, or the constant
    ``amplitude`` for ``f = 0`` (Eq. 22; :class:`coupling.em.UniformField`).

    A subclass adds the amplitude vector, the field :attr:`AMPLITUDE` names; it comes
    first (see :func:`section_fields`), frequency and phase are keyword-only.  A field
    that is zero at all times (a zero amplitude) is refused: remove the section instead.
    """

    AMPLITUDE: ClassVar[str]
    frequency_hz: float = field(default=0.0, kw_only=True)
    """Frequency f [Hz], >= 0; 0: the static field ``amplitude``."""
    phase_rad: float = field(default=0.0, kw_only=True)
    """Phase [rad] at t = 0; must be 0 for a static field (where it plays no part)."""

    def __post_init__(self) -> None:
        p = _Problems()
        name = self.AMPLITUDE
        if p.vector(name, getattr(self, name)):
            _floatify(self, (), (name,))
            if not any(getattr(self, name)):
                p.add(name, "the field is zero at all times; remove the section for no "
                      f"field, got {list(getattr(self, name))!r}")
        freq_ok = p.number("frequency_hz", self.frequency_hz, ge=0.0)
        if (p.number("phase_rad", self.phase_rad) and freq_ok
                and self.frequency_hz == 0.0 and self.phase_rad != 0.0):
            p.add("phase_rad", "must be 0 with frequency_hz = 0 (a static field is the "
                  f"constant amplitude; the phase plays no part), got {self.phase_rad!r}")
        p.raise_if_any()
        _floatify(self, ("frequency_hz", "phase_rad"))


@dataclass(frozen=True)
class ElectricField(_UniformField):
    """Uniform applied electric field E(t) = amplitude sin(2 pi f t + phase), or E =
    amplitude for f = 0 (Eq. 22)."""

    AMPLITUDE: ClassVar[str] = "amplitude_n_c"
    amplitude_n_c: Vector
    """Amplitude vector [N C^-1] (= V m^-1)."""


@dataclass(frozen=True)
class MagneticField(_UniformField):
    """Uniform applied magnetic field B(t) = amplitude sin(2 pi f t + phase), or B =
    amplitude for f = 0 (Eq. 22)."""

    AMPLITUDE: ClassVar[str] = "amplitude_t"
    amplitude_t: Vector
    """Amplitude vector [T]."""


@dataclass(frozen=True)
class Coulomb:
    """Pairwise Coulomb forces between charged particles (Eq. 23)."""

    enabled: bool = True
    """Whether to apply them."""
    k_n_m2_c2: float = COULOMB_K_N_M2_C2
    """Coulomb constant k [N m^2 C^-2] (CODATA default; the paper used 9.0e9)."""
    cutoff_m: float | None = None
    """Largest centre distance of an interacting pair [m]; absent: all pairs."""

    def __post_init__(self) -> None:
        p = _Problems()
        p.boolean("enabled", self.enabled)
        p.number("k_n_m2_c2", self.k_n_m2_c2, gt=0.0)
        p.number("cutoff_m", self.cutoff_m, gt=0.0, optional=True)
        p.raise_if_any()
        _floatify(self, ("k_n_m2_c2", "cutoff_m"))


@dataclass(frozen=True)
class BiotSavart:
    """Magnetic fields of moving charges acting on the others (Eq. 24); off by default
    as in the paper (assumption iii)."""

    enabled: bool = False
    """Whether to apply them."""

    def __post_init__(self) -> None:
        p = _Problems()
        p.boolean("enabled", self.enabled)
        p.raise_if_any()
