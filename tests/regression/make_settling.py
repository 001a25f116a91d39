"""Regenerate ``settling.json``: our own numbers of the settling check
(:mod:`coupling.checks.settling`) that ``tests/validation/test_settling.py`` compares with.

    python tests/regression/make_settling.py [TABLE.json ...]

It runs the short CI case (E1 at d/dx = 10 to 1.7 s, as the slow test does) and records its
peak speed and time to 90 %; each ``TABLE.json`` is the output of
``emlbdem validate settling --resolution R --cases ... --json`` and its rows are recorded
under ``table`` (the full runs that docs/validation.md reports).  Regenerate only when a
change is *meant* to change the settling result (the model, the scene or the measure).
"""

from __future__ import annotations

import datetime
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from coupling.checks.settling import CASES, run_case

HERE = Path(__file__).resolve().parent
#: The short CI case of tests/validation/test_settling.py.
SHORT_CASE, SHORT_RESOLUTION, SHORT_SECONDS = "E1", 10, 1.7
#: The keys of a row that are our numbers (wall_s is not: it is the machine's).
ROW_KEYS = ("case", "resolution", "reynolds", "tau", "dt_s", "nodes", "mach", "status",
            "steps", "simulated_s", "peak_m_s", "t90_s", "u_inf_m_s", "peak_error",
            "trace_peak_m_s", "trace_t90_s", "trace_peak_error", "trace_t90_error")


def _row(row: dict) -> dict:
    return {k: row[k] for k in ROW_KEYS if k in row}


def main(tables: list[str]) -> None:
    old = {}
    target = HERE / "settling.json"
    if target.exists():
        old = json.loads(target.read_text())
    with tempfile.TemporaryDirectory(prefix="emlbdem-settling-") as tmp:
        short = run_case(CASES[SHORT_CASE], SHORT_RESOLUTION, tmp, seconds=SHORT_SECONDS)
    table = {f"{r['case']}_d{r['resolution']}": r for r in old.get("table", [])}
    for name in tables:
        for r in json.loads(Path(name).read_text())["rows"]:
            table[f"{r['case']}_d{r['resolution']}"] = _row(r)
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                            check=True, cwd=HERE).stdout.strip()
    doc = {"what": ("peak settling speed [m/s] and time to 90 % of it [s] of the ten Cate "
                    "et al. (2002) cases through the coupled driver "
                    "(coupling.checks.settling.run_case)"),
           "generated_by": "python tests/regression/make_settling.py [TABLE.json ...]",
           "table_generated_by": ("emlbdem validate settling --resolution R --cases C "
                                  "--json > TABLE.json"),
           "generated_at_commit": commit, "date": datetime.date.today().isoformat(),
           "short_ci_run": _row(short),
           "table": sorted(table.values(), key=lambda r: (r["resolution"], r["case"]))}
    target.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    main(sys.argv[1:])
