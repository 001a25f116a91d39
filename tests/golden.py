"""Numbers from the code's own output that tests compare with (regression values).

They live in ``tests/regression/golden_values.json`` with the command that regenerates
them (``python tests/regression/make_golden_values.py``), the commit and the date; what
each one is and how it is computed is in that script.  A test asks for one by name::

    from golden import golden
    assert d.mach_estimate == pytest.approx(golden("scene.fracture_10.mach_estimate"),
                                            rel=1e-12)
"""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Any

GOLDEN_FILE = Path(__file__).resolve().parent / "regression" / "golden_values.json"


@functools.cache
def _values() -> dict[str, Any]:
    return json.loads(GOLDEN_FILE.read_text())["values"]


def golden(name: str) -> Any:
    """The stored value ``name`` (a KeyError names the file when it has no such entry)."""
    values = _values()
    if name not in values:
        raise KeyError(f"{name!r} is not in {GOLDEN_FILE}; add it to "
                       f"tests/regression/make_golden_values.py and regenerate")
    return values[name]["value"]
