"""Vector width of the numba kernels: 512-bit (AVX-512) registers where they pay.

LLVM tunes Intel AVX-512 processors with ``prefer-256-bit``: it vectorises with 256-bit
``ymm`` registers even though 512-bit ``zmm`` ones exist, because on Skylake-SP and
Cascade Lake wide instructions lower the clock.  From Ice Lake server on (and on AMD Zen
4/5) that penalty is small, and the compute-bound kernels of this package gain from the
full width.  Measured on a 2-core Emerald Rapids VM (same run, 2 threads): the IMB
Eq. 14 span kernel 39 -> 52 MLUPS; the plain float32 LBM step at 128^3 93-104 -> 112-128
MLUPS.

:func:`configure` removes the ``prefer-256-bit`` tuning on the processors of
:data:`WIDE_CPUS` by setting ``numba.config.CPU_FEATURES`` to the host features plus
``-prefer-256-bit``.  numba reads that setting when it builds its code generator, at the
first ``@njit`` decoration of the process, so :mod:`lbm` calls it on import, before it
defines any kernel.  It changes nothing when

* the environment variable ``EMLBDEM_SIMD_WIDTH`` is ``256`` (``512`` forces the wide
  setting on any AVX-512 processor; ``auto``, the default, uses :data:`WIDE_CPUS`);
* the user set ``NUMBA_CPU_NAME`` or ``NUMBA_CPU_FEATURES`` (their choice wins);
* numba's code generator already exists (another module compiled first): then
  :func:`vector_width` reports what it actually uses.

The setting is process-wide: other numba code of the same process is compiled with it
too.  numba's disk cache keys compiled code by the features string, so cached kernels
of either width never mix.
"""

from __future__ import annotations

import os

import llvmlite.binding as ll
import numba

#: ``EMLBDEM_SIMD_WIDTH`` values.
SIMD_WIDTHS: tuple[str, ...] = ("auto", "256", "512")

#: LLVM processor names on which ``auto`` selects 512-bit vectors (AVX-512 without a
#: large frequency penalty for 512-bit instructions).
WIDE_CPUS: frozenset[str] = frozenset({
    "icelake-server", "icelake-client", "tigerlake", "rocketlake", "sapphirerapids",
    "emeraldrapids", "graniterapids", "graniterapids-d", "znver4", "znver5",
})

_NO_PREFER_256 = "-prefer-256-bit"


def requested_width(environ: dict | None = None) -> str:
    """``EMLBDEM_SIMD_WIDTH`` (``auto`` when unset), validated against
    :data:`SIMD_WIDTHS`."""
    env = os.environ if environ is None else environ
    value = env.get("EMLBDEM_SIMD_WIDTH", "auto").strip().lower()
    if value not in SIMD_WIDTHS:
        raise ValueError(f"EMLBDEM_SIMD_WIDTH must be one of {list(SIMD_WIDTHS)}; "
                         f"got {env.get('EMLBDEM_SIMD_WIDTH')!r}")
    return value


def wide_features(cpu_name: str, features: str, request: str) -> str | None:
    """The numba ``CPU_FEATURES`` string for 512-bit vectors, or None to keep LLVM's
    default.

    Parameters
    ----------
    cpu_name : str, LLVM processor name (``llvmlite.binding.get_host_cpu_name()``).
    features : str, comma-separated ``+feat``/``-feat`` list of the host.
    request : str, one of :data:`SIMD_WIDTHS`.
    """
    if request == "256" or "+avx512f" not in features.split(","):
        return None
    if request == "auto" and cpu_name not in WIDE_CPUS:
        return None
    return features + "," + _NO_PREFER_256


def _codegen_built() -> bool:
    from numba.core.registry import cpu_target
    # a functools.cached_property: present in the instance dict once built
    return "_toplevel_target_context" in vars(cpu_target)


def configure() -> None:
    """Select 512-bit vectors for the numba kernels where :func:`wide_features` says so
    (see the module docstring for when it does nothing)."""
    request = requested_width()
    if numba.config.CPU_NAME is not None or numba.config.CPU_FEATURES is not None:
        return
    if _codegen_built():
        return
    features = wide_features(ll.get_host_cpu_name(), ll.get_host_cpu_features().flatten(),
                             request)
    if features is not None:
        numba.config.CPU_FEATURES = features


def vector_width() -> int:
    """Widest vector register, in bits, that numba's code generator uses (512, 256 or
    128)."""
    from numba.core.registry import cpu_target
    feats = cpu_target.target_context.codegen()._tm_features.split(",")
    if "+avx512f" in feats and _NO_PREFER_256 in feats:
        return 512
    if "+avx" in feats or "+avx2" in feats:
        return 256
    return 128
