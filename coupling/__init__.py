"""Coupling of the LBM fluid with LIGGGHTS DEM and electromagnetic forces.

Only :mod:`coupling.liggghts` imports ``ctypes``.
"""

import lbm  # noqa: F401  (selects the SIMD width before any coupling kernel, see lbm.simd)

__version__ = "0.1.0"
