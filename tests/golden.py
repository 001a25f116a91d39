"""Numbers from the code's own output that tests compare with (regression values).

They live in ``tests/regression/`` with the command that regenerates them, the commit
and the date; what each one is and how it is computed is in that script:

* ``golden_values.json`` (``python tests/regression/make_golden_values.py``): closed-form
  or quick deterministic numbers, :func:`golden`;
* ``validation_errors.json`` (``python tests/regression/make_validation_errors.py``): the
  signed errors against the literature that the validation runs measure at coarse
  resolution, :func:`measured_error`.

A test asks for one by name::

    from golden import golden
    assert d.mach_estimate == pytest.approx(golden("scene.fracture_10.mach_estimate"),
                                            rel=1e-12)
"""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Any

REGRESSION = Path(__file__).resolve().parent / "regression"
GOLDEN_FILE = REGRESSION / "golden_values.json"
ERRORS_FILE = REGRESSION / "validation_errors.json"


@functools.cache
def _values(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text())["values"]


def _stored(path: Path, generator: str, name: str) -> Any:
    values = _values(path)
    if name not in values:
        raise KeyError(f"{name!r} is not in {path}; add it to tests/regression/{generator} "
                       f"and regenerate")
    return values[name]["value"]


def golden(name: str) -> Any:
    """The stored value ``name`` (a KeyError names the file when it has no such entry)."""
    return _stored(GOLDEN_FILE, "make_golden_values.py", name)


def measured_error(name: str) -> Any:
    """The stored signed error ``name`` of a validation run (validation_errors.json)."""
    return _stored(ERRORS_FILE, "make_validation_errors.py", name)
