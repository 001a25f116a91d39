"""The hydraulic-fracture slot: rough periodic walls, STL meshes, LBM voxel mask, DEM packing.

Leonardi et al. (2016), Sec. 4 and Fig. 5: "a rectangular prism with irregular walls for the
upper and lower surfaces and periodic boundary conditions for the remaining sides", filled
with particle packs of 10 % and 35 % solid volume fraction (SVF).

Geometry
--------
Each wall is a periodic Gaussian random height field sampled on a regular ``(ny, nx)`` vertex
grid, vertex ``(j, i)`` at ``(x, y) = (i lx / nx, j ly / ny)``; it is the *same* piecewise
linear surface everywhere in this package:

* every grid cell ``[i, i+1] x [j, j+1]`` is split along its diagonal from vertex ``(i, j)``
  to vertex ``(i+1, j+1)`` into the triangles ``(00, 10, 11)`` and ``(00, 11, 01)``;
* the STL files hold exactly these triangles, spanning exactly ``[0, lx] x [0, ly]`` (the
  vertex column ``i = nx`` repeats column 0, so the walls are periodic in x and y);
* :meth:`FractureGeometry.lower_wall_z` / :meth:`~FractureGeometry.upper_wall_z`, the voxel
  mask :func:`solid_mask` and the wall distances of the packing interpolate linearly on
  the same triangles.

The lower wall is ``z = h_lo(x, y)``, the upper wall ``z = aperture + h_hi(x, y)``; both
height fields have zero mean, so the mean aperture is ``aperture_m`` and the fluid volume
between the walls is exactly ``aperture_m * lx_m * ly_m`` (:func:`fluid_volume_m3`).

Defaults for the fracture scene
-------------------------------
:func:`default_fracture_geometry` is a 1 mm x 1 mm slot of mean aperture 0.5 mm with walls
of RMS roughness 25 um and correlation length 0.2 mm (25 x 25 vertex grid, 40 um spacing:
5 vertices per correlation length; the DEM cost of the mesh walls grows with the triangle
count), independent walls, seed 2016.  With :data:`DEFAULT_DIAMETER_M` = 100 um spheres (5 diameters
across the aperture, 10 along each side) a 10 % pack holds 95 spheres and a 35 % pack 334.
A lattice spacing ``dx_m = 1e-5`` gives 10 nodes per diameter and a 100 x 100 x 64 grid
(``solid_layers=1``).

Packing
-------
:func:`pack_fracture` computes the number of spheres ``N = round(phi V_fluid / v_p)``, places
them by random sequential addition at a reduced diameter clear of both walls, then runs the
deck ``liggghts_inputs/fracture_pack.in`` in a child ``/usr/bin/liggghts`` process that
grows the diameters to their final value in stages and relaxes the Hertz contacts (see the
deck's header).  The achieved SVF is measured from the final particle set: total sphere
volume minus the caps cut off by the walls (from the exact sphere-centre-to-triangle
distances) minus the lenses of overlapping sphere pairs, divided by the fluid volume.

Modules
-------
:mod:`coupling.fracture.surfaces`
    rough surfaces, their triangles, STL files, heights and distances on them;
:mod:`coupling.fracture.geometry`
    :class:`FractureGeometry`, the slot's volume and wall distances, the lattice frame and
    rock mask;
:mod:`coupling.fracture.packing`
    :func:`pack_fracture`, :class:`PackedState` and its ``.npz`` files.

Everything public is importable from :mod:`coupling.fracture` itself.  The scene side of a
fracture run (a scene's domain to this geometry, its packing, the DEM deck's variables) is
:mod:`coupling.scene.fracture`.
"""

from coupling.fracture import geometry, packing, surfaces
from coupling.fracture.geometry import *
from coupling.fracture.packing import *
from coupling.fracture.surfaces import *

__all__ = list(geometry.__all__)
__all__ += packing.__all__
__all__ += surfaces.__all__
