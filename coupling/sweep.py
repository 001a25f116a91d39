"""``python -m coupling.sweep``: a short name for the sweep's per-point subprocess.

The implementation is :mod:`coupling.studies.sweep`; this module only forwards to it.
"""

import sys

from coupling.studies.sweep import *
from coupling.studies.sweep import _child_main

if __name__ == "__main__":
    raise SystemExit(_child_main(sys.argv[1:]))
