"""D3Q15 lattice Boltzmann fluid solver (Leonardi et al. 2016, Eqs. 1-9, 14-21).

Array layout (stated once, used everywhere)
-------------------------------------------
* Populations ``f[q, z, y, x]``: structure of arrays, ``x`` innermost (C order),
  shape ``(15, nz, ny, nx)``.  ``q`` indexes :data:`lbm.lattice.C`.
* Scalar fields ``rho[z, y, x]``; vector fields ``u[d, z, y, x]`` with ``d = 0, 1, 2``
  the x, y, z components.
* Node ``(k, j, i)`` (``[z, y, x]``) sits at the SI position
  ``origin + ((i + 1/2) dx, (j + 1/2) dx, (k + 1/2) dx)``: a domain ``[0, n dx)`` has
  its cell-centred nodes half a spacing from each edge, so half-way bounce-back walls
  lie exactly on the domain faces.
* Particle and SI vectors are ``(x, y, z)`` ordered, shape ``(n, 3)``.

Inside ``lbm`` all quantities are in lattice units (dx = dt = 1) unless a name
carries an SI unit suffix; :mod:`lbm.units` is the one place that converts.
"""

import os as _os
import sys as _sys
import tempfile as _tempfile
from pathlib import Path as _Path

#: Where the compiled kernels go when the package's own ``__pycache__`` cannot be written
#: (site-packages owned by root, a read-only container image), below ``$XDG_CACHE_HOME``
#: (default ``~/.cache``).
USER_CACHE_SUBDIR = ("emlbdem", "numba")


def _writable(folder: _Path) -> bool:
    """Whether a file can be created in ``folder`` (created if missing): a real write,
    since ``os.access`` says yes to root even on a read-only bind mount of some kinds."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with _tempfile.TemporaryFile(dir=folder):
            pass
    except OSError:
        return False
    return True


def numba_cache_fallback(environ=None, package_dir=None, writable=_writable):
    """The folder numba should cache compiled kernels in, or None for numba's default.

    None when ``NUMBA_CACHE_DIR`` is set (the user's choice wins) or when numba's default,
    ``__pycache__`` next to the package's sources, is writable.  Otherwise
    ``$XDG_CACHE_HOME/emlbdem/numba`` (``~/.cache/emlbdem/numba`` without it).

    Parameters
    ----------
    environ : mapping of the environment variables (default ``os.environ``).
    package_dir : the package's folder (default this package's).
    writable : ``writable(folder) -> bool``, whether files can be created there.
    """
    environ = _os.environ if environ is None else environ
    if environ.get("NUMBA_CACHE_DIR"):
        return None
    package_dir = _Path(__file__).parent if package_dir is None else _Path(package_dir)
    if writable(package_dir / "__pycache__"):
        return None
    base = environ.get("XDG_CACHE_HOME") or _os.path.join(_os.path.expanduser("~"), ".cache")
    return _Path(base).joinpath(*USER_CACHE_SUBDIR)


def _configure_cache() -> None:
    """Point numba at :func:`numba_cache_fallback` when there is one, before any kernel
    is compiled; says where on stderr when it creates that folder (the first time)."""
    folder = numba_cache_fallback()
    if folder is None:
        return
    new = not folder.exists()
    _os.environ["NUMBA_CACHE_DIR"] = str(folder)
    if "numba" in _sys.modules:  # numba read its environment on import: set it there too
        _sys.modules["numba"].config.CACHE_DIR = str(folder)
    if new:
        print(f"emlbdem: {_Path(__file__).parent / '__pycache__'} is not writable; "
              f"compiled kernels are cached in {folder}", file=_sys.stderr)


# before numba is imported by the modules below, so that its cache setting takes
_configure_cache()

from lbm import simd as _simd
from lbm import threadlayer as _threadlayer

# before any kernel module defines an @njit function (see lbm.simd)
_simd.configure()
# before any parallel kernel runs (see lbm.threadlayer)
_threadlayer.configure()
