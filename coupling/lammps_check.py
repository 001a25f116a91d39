"""``python -m coupling.lammps_check``: the LAMMPS cross-check, kept at this short name.

The implementation is :mod:`coupling.checks.lammps`; this module only forwards to it.
"""

from coupling.checks.lammps import *
from coupling.checks.lammps import main

if __name__ == "__main__":
    raise SystemExit(main())
