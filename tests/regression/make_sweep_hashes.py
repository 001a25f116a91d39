"""Regenerate ``sweep_point_hashes.json``: the point hashes of every reproduce sweep point.

    python tests/regression/make_sweep_hashes.py

Only regenerate when a change is *meant* to invalidate cached sweep records (a scene or an
analysis that computes something else); a move of code must leave every hash as it is.
"""

from __future__ import annotations

import datetime
import json
import subprocess
from pathlib import Path

from coupling.studies import reproduce
from coupling.studies.sweep import point_hash

HERE = Path(__file__).resolve().parent


def current_hashes() -> dict[str, str]:
    """``"<scale>/<point key>" -> point_hash`` for the single, cluster and fracture sweeps."""
    out: dict[str, str] = {}
    for scale in ("ci", "paper"):
        spec = reproduce.SCALES[scale]
        points = (reproduce.oscillation_points("single", spec)
                  + reproduce.oscillation_points("cluster", spec)
                  + reproduce.fracture_points(spec))
        for p in points:
            out[f"{scale}/{p.key}"] = point_hash(p)
    return out


def main() -> None:
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True,
                            cwd=HERE).stdout.strip()
    doc = {"what": ("SHA-256 point hashes of the reproduce sweeps "
                    "(coupling.studies.sweep.point_hash) as written into cached sweep records; "
                    "a change here means cached records no longer resume"),
           "generated_by": "python tests/regression/make_sweep_hashes.py",
           "generated_at_commit": commit, "date": datetime.date.today().isoformat(),
           "hashes": current_hashes()}
    (HERE / "sweep_point_hashes.json").write_text(json.dumps(doc, indent=1, sort_keys=True))


if __name__ == "__main__":
    main()
