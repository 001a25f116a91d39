"""Vector-width selection of the numba kernels (lbm.simd)."""

import os
import subprocess
import sys

import llvmlite.binding as ll
import pytest

from lbm import simd

HOST_FEATURES = "+sse2,+avx,+avx2,+fma,+avx512f,+avx512dq"
NO_512 = "+sse2,+avx,+avx2,+fma,-avx512f"


def test_wide_features_on_listed_avx512_cpu():
    assert simd.wide_features("sapphirerapids", HOST_FEATURES, "auto") == (
        HOST_FEATURES + ",-prefer-256-bit")


def test_auto_keeps_llvm_default_on_cpus_with_a_512_bit_clock_penalty():
    # Skylake-SP / Cascade Lake lower the clock for zmm code: auto leaves them at 256
    assert simd.wide_features("skylake-avx512", HOST_FEATURES, "auto") is None
    assert simd.wide_features("cascadelake", HOST_FEATURES, "auto") is None
    # ... unless the user forces it
    assert simd.wide_features("cascadelake", HOST_FEATURES, "512").endswith(
        ",-prefer-256-bit")


def test_no_avx512_or_256_request_changes_nothing():
    assert simd.wide_features("znver3", NO_512, "512") is None
    assert simd.wide_features("sapphirerapids", HOST_FEATURES, "256") is None


def test_requested_width_validates_the_environment_variable():
    assert simd.requested_width({}) == "auto"
    assert simd.requested_width({"EMLBDEM_SIMD_WIDTH": " 256 "}) == "256"
    with pytest.raises(ValueError, match="EMLBDEM_SIMD_WIDTH must be one of"):
        simd.requested_width({"EMLBDEM_SIMD_WIDTH": "1024"})


def _width_in_child(env_value: str | None) -> int:
    code = "import lbm.simd as s, lbm; print(s.vector_width())"
    env = dict(os.environ)
    env.pop("EMLBDEM_SIMD_WIDTH", None)
    if env_value is not None:
        env["EMLBDEM_SIMD_WIDTH"] = env_value
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, check=True)
    return int(out.stdout.strip().splitlines()[-1])


def test_import_selects_the_width_the_host_supports():
    features = ll.get_host_cpu_features().flatten()
    expected = 512 if simd.wide_features(ll.get_host_cpu_name(), features,
                                         "auto") else None
    width = _width_in_child(None)
    if expected is not None:
        assert width == expected
    else:
        assert width in (128, 256)
    assert _width_in_child("256") in (128, 256)
