"""``python -m coupling.lammps_check``: a short name for the LAMMPS cross-check.

The implementation is :mod:`coupling.checks.lammps`; this module only forwards to it.
"""

from coupling.checks.lammps import *
from coupling.checks.lammps import main

if __name__ == "__main__":
    raise SystemExit(main())
