"""Analysis of sampled signals shared by the studies and the checks.

:func:`fit_sinusoid_drift` measures the steady amplitude and phase of a response at a known
drive frequency: the oscillating-sphere validation (:mod:`coupling.checks.oscillating`) fits
it in lattice units, the reproduction of the paper's Sec. 3 (:mod:`coupling.studies.reproduce`)
in SI units.  The module depends on NumPy only.
"""

from __future__ import annotations

import math

import numpy as np

from lbm.arguments import real

__all__ = ["fit_sinusoid_drift"]


def fit_sinusoid_drift(t: np.ndarray, x: np.ndarray,
                       omega: float) -> tuple[float, float, float, float]:
    """Least-squares fit ``x = A sin(omega t) + B cos(omega t) + c0 + c1 t``.

    The linear drift ``c0 + c1 t`` absorbs a slowly decaying start-up transient (the Basset
    memory of a sphere started from rest), so the sinusoid is the steady response.

    Parameters
    ----------
    t, x : arrays (n,), sample times (any unit) and samples, n >= 5.
    omega : angular frequency (rad per unit of ``t``), > 0.

    Returns
    -------
    (amplitude ``hypot(A, B)``, lag ``psi`` with ``x ~ |X| sin(omega t - psi)`` in
    (-pi, pi], drift ``c1``, rms residual / amplitude).
    """
    t = np.asarray(t, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    if t.ndim != 1 or t.shape != x.shape or t.size < 5:
        raise ValueError(f"t and x must be 1-D arrays of equal length >= 5; got {t.shape}, "
                         f"{x.shape}")
    real("omega", omega, gt=0.0)
    tc = t - t.mean()
    basis = np.stack([np.sin(omega * t), np.cos(omega * t), np.ones_like(t), tc], axis=1)
    coef, *_ = np.linalg.lstsq(basis, x, rcond=None)
    a, b, _c0, c1 = coef
    amp = float(math.hypot(a, b))
    # A sin + B cos = amp sin(omega t + atan2(B, A)) -> psi = -atan2(B, A)
    psi = float(-math.atan2(b, a))
    resid = x - basis @ coef
    rms = float(np.sqrt(np.mean(resid * resid)))
    return amp, psi, float(c1), rms / amp if amp > 0 else math.inf
