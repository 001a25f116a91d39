"""Run outputs: an HDF5 results file, atomic checkpoints and ParaView (VTK XML) files.

* :mod:`coupling.output.hdf5`: :class:`H5Writer` streams a run's particle, wall and field
  records into one HDF5 file (its layout is in that module), :func:`open_results` opens
  one for reading, also while it is written or after its writer was killed.
* :mod:`coupling.output.checkpoint`: :func:`write_checkpoint` writes a state as an
  ``.npz`` file atomically (a checkpoint on disk is always complete),
  :func:`read_checkpoint` reads it back.
* :mod:`coupling.output.vtk`: :func:`write_vti` (fluid), :func:`write_vtp` (particles),
  :class:`PvdCollection` and :class:`VtkSeries` (time series) for ParaView.
"""

from coupling.output.checkpoint import Checkpoint, read_checkpoint, write_checkpoint
from coupling.output.hdf5 import FORMAT_VERSION, H5Writer, open_results, software_versions
from coupling.output.vtk import PvdCollection, VtkSeries, write_vti, write_vtp

__all__ = [
    "FORMAT_VERSION",
    "Checkpoint",
    "H5Writer",
    "PvdCollection",
    "VtkSeries",
    "open_results",
    "read_checkpoint",
    "software_versions",
    "write_checkpoint",
    "write_vti",
    "write_vtp",
]
