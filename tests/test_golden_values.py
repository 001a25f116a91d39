"""The regression file holds what its generator computes now, and nothing else.

``tests/regression/golden_values.json`` keeps numbers from the code's own output that
other tests compare with (``tests/golden.py``).  Each is a closed-form or deterministic
computation, so the stored value and the generator's agree to round-off (rel 1e-12); a
difference means the code computes something else and the file must be regenerated on
purpose (``python tests/regression/make_golden_values.py``) or the change undone.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent / "regression"


def _generator(name: str = "make_golden_values"):
    spec = importlib.util.spec_from_file_location(name, HERE / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_golden_values_are_those_the_code_computes():
    doc = json.loads((HERE / "golden_values.json").read_text())
    assert doc["generated_by"] == "python tests/regression/make_golden_values.py"
    stored = doc["values"]
    now = _generator().current_values()
    assert sorted(stored) == sorted(now)
    for name, entry in now.items():
        assert stored[name]["what"] == entry["what"], name
        assert stored[name]["value"] == pytest.approx(entry["value"], rel=1e-12), name


def test_validation_errors_file_holds_what_its_generator_lists():
    # The values are long runs (tests/regression/make_validation_errors.py, ~10 minutes);
    # the validation tier compares each run with them.  Here: the file has every entry the
    # generator computes, with its description, and one error per radius of a series.
    gen = _generator("make_validation_errors")
    doc = json.loads((HERE / "validation_errors.json").read_text())
    assert doc["generated_by"] == gen.GENERATED_BY
    stored = doc["values"]
    assert sorted(stored) == sorted(gen.ERRORS)
    for name, (_group, what, _fn) in gen.ERRORS.items():
        assert stored[name]["what"] == what, name
    for tau, phi in gen.SHIPPED_SERIES:
        assert len(stored[gen.shipped_key(tau, phi)]["value"]) == len(gen.SHIPPED_RADII)
    assert all(len(stored[f"imb.fast.{w}"]["value"]) == len(gen.FAST_RADII)
               for w in ("epsilon", "noble_torczynski"))
