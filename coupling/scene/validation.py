"""The validated scene: :class:`Scene` and the checks of a whole scene.

Building a :class:`Scene` (directly, or through :mod:`coupling.scene.parsing`) runs, after
each section's own checks (:mod:`coupling.scene.sections`): the section types of a directly
built scene; the cross-section checks (fluid, lattice and node counts, materials, particles
inside the box or between the fracture walls, no overlaps, the packing's limits, DEM
stepping against the Rayleigh time, run length, lattice Mach number of the estimated
particle speed).  Every problem is collected into one :class:`SceneError`; the derived
numbers go to :attr:`Scene.derived`.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType, SimpleNamespace
from typing import Any

import numpy as np

from coupling.fracture import fluid_volume_m3, lattice_frame
from coupling.materials import Material
from coupling.scene.errors import SceneError, _Problems, _set, _show
from coupling.scene.estimates import (
    lattice_mach,
    mach_problem,
    particle_speed_estimate,
    startup_mach,
    startup_speed_estimate,
)
from coupling.scene.liggghts_limits import (
    LIGGGHTS_MAX_BINS,
    LIGGGHTS_MAX_NEIGHBOURS,
    dem_box_m,
    mesh_neighbour_bound,
    neighbour_bins,
    particle_neighbour_problem,
    skin_bounds_m,
)
from coupling.scene.placement import (
    inside_box_problems,
    inside_slot_problems,
    overlap_problems,
)
from coupling.scene.sections import (
    BiotSavart,
    BodyForce,
    BoxDomain,
    Coulomb,
    Dem,
    Derived,
    ElectricField,
    Fluid,
    FractureDomain,
    Gravity,
    Lattice,
    MagneticField,
    Output,
    Packing,
    Particle,
    Run,
    material_problems,
    section_fields,
)
from lbm.analytic import rayleigh_time_step

__all__ = ["Scene"]

#: Relative tolerance for "is a whole number" checks (extents / dx, dt_LBM / dt_DEM).
_WHOLE_RTOL = 1e-6


@dataclass(frozen=True)
class Scene:
    """One validated scene.  Construct it directly, or with :func:`scene_from_dict` /
    :func:`load_scene` / :func:`bundled_scene`; invalid input raises :class:`SceneError`.
    """

    domain: BoxDomain | FractureDomain
    """The domain ``[domain]``."""
    fluid: Fluid
    """The fluid ``[fluid]``."""
    run: Run
    """The duration ``[run]``."""
    lattice: Lattice | None = None
    """The lattice ``[lattice]``; required with a fluid, None without."""
    materials: Mapping[str, Material] = field(default_factory=dict)
    """Materials by name ``[materials.NAME]`` (read-only mapping of
    :class:`coupling.materials.Material`; only their contact properties are part of the
    scene, see :data:`~coupling.scene.sections.MATERIAL_KEYS`)."""
    particles: tuple[Particle, ...] = ()
    """Explicit particles ``[[particles]]``, in id order (id = index)."""
    packing: Packing | None = None
    """Generated or loaded particles ``[packing]`` (instead of ``particles``)."""
    dem: Dem | None = None
    """DEM stepping ``[dem]``; required when there are particles."""
    electric: ElectricField | None = None
    """Applied electric field ``[fields.electric]``; None: none."""
    magnetic: MagneticField | None = None
    """Applied magnetic field ``[fields.magnetic]``; None: none."""
    coulomb: Coulomb = field(default_factory=Coulomb)
    """Particle-particle Coulomb forces ``[coulomb]``."""
    biot_savart: BiotSavart = field(default_factory=BiotSavart)
    """Particle-particle Biot-Savart forces ``[biot_savart]``."""
    body_force: BodyForce = field(default_factory=BodyForce)
    """Fluid body force ``[body_force]``."""
    gravity: Gravity | None = None
    """Gravity on the particles ``[gravity]``; None: none."""
    output: Output = field(default_factory=Output)
    """Output settings ``[output]``."""
    description: str = ""
    """Free text."""
    derived: Derived = field(init=False, repr=False, compare=False)
    """Derived numbers (see :class:`Derived`)."""

    def __post_init__(self) -> None:
        _set(self, "particles", tuple(self.particles))
        _set(self, "materials", MappingProxyType(dict(self.materials)))
        p = _Problems()
        _check_types(self, p)
        p.raise_if_any()
        derived = _check_scene(self, p)
        p.raise_if_any()
        if derived is None:  # pragma: no cover - _check_scene reports why
            raise SceneError([("", "scene could not be resolved")])
        _set(self, "derived", derived)

    def __hash__(self) -> int:
        return hash(json.dumps(self.to_dict(), sort_keys=True))

    @property
    def has_particles(self) -> bool:
        """Whether the scene has particles (explicit or packed)."""
        return bool(self.particles) or self.packing is not None

    def to_dict(self) -> dict[str, Any]:
        """The scene as nested dicts/lists of plain values (TOML/JSON-ready).

        ``scene_from_dict(scene.to_dict()) == scene``; defaults are written out and
        absent optional values (None) left out, as are absent sections added later
        (``[gravity]``) and keys added later while at their default
        (:data:`~coupling.scene.sections.OMIT_DEFAULT`), so that existing scenes keep
        their dict (and their sweep point hashes).
        """
        out: dict[str, Any] = {}
        if self.description:
            out["description"] = self.description
        out["domain"] = {"kind": self.domain.KIND, **_plain(self.domain)}
        out["fluid"] = _plain(self.fluid)
        if self.lattice is not None:
            out["lattice"] = _plain(self.lattice)
        if self.particles:
            out["particles"] = [_plain(pt) for pt in self.particles]
        if self.packing is not None:
            out["packing"] = _plain(self.packing)
        if self.materials:
            out["materials"] = {name: m.contact_properties()
                                for name, m in self.materials.items()}
        if self.dem is not None:
            out["dem"] = _plain(self.dem)
        fields_: dict[str, Any] = {}
        if self.electric is not None:
            fields_["electric"] = _plain(self.electric)
        if self.magnetic is not None:
            fields_["magnetic"] = _plain(self.magnetic)
        if fields_:
            out["fields"] = fields_
        out["coulomb"] = _plain(self.coulomb)
        out["biot_savart"] = _plain(self.biot_savart)
        out["body_force"] = _plain(self.body_force)
        if self.gravity is not None:
            out["gravity"] = _plain(self.gravity)
        out["run"] = _plain(self.run)
        out["output"] = _plain(self.output)
        return out


def _plain(obj: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for f in section_fields(obj):
        value = getattr(obj, f.name)
        if value is None or (f.metadata.get("omit_default") and value == f.default):
            continue
        if dataclasses.is_dataclass(value):
            out[f.name] = _plain(value)
            continue
        out[f.name] = list(value) if isinstance(value, tuple) else value
    return out


_SECTION_TYPES: dict[str, tuple[type, ...]] = {
    "domain": (BoxDomain, FractureDomain), "fluid": (Fluid,), "run": (Run,),
    "coulomb": (Coulomb,), "biot_savart": (BiotSavart,), "body_force": (BodyForce,),
    "output": (Output,),
}
_OPTIONAL_TYPES: dict[str, type] = {
    "lattice": Lattice, "packing": Packing, "dem": Dem, "electric": ElectricField,
    "magnetic": MagneticField, "gravity": Gravity,
}
_SECTION_PATHS = {"electric": "fields.electric", "magnetic": "fields.magnetic"}


def _check_types(scene: Scene, p: _Problems) -> None:
    """Each field of a directly built Scene has the section type it must have."""
    for name, types in _SECTION_TYPES.items():
        value = getattr(scene, name)
        if not isinstance(value, types):
            allowed = " or ".join(t.__name__ for t in types)
            p.add(name, f"must be a {allowed}, got {_show(value)}")
    for name, type_ in _OPTIONAL_TYPES.items():
        value = getattr(scene, name)
        if value is not None and not isinstance(value, type_):
            p.add(_SECTION_PATHS.get(name, name),
                  f"must be a {type_.__name__} or None, got {_show(value)}")
    for i, pt in enumerate(scene.particles):
        if not isinstance(pt, Particle):
            p.add(f"particles[{i}]", f"must be a Particle, got {_show(pt)}")
    for key, m in scene.materials.items():
        if not isinstance(key, str) or not key:
            p.add("materials", f"names must be non-empty strings, got {key!r}")
        if not isinstance(m, Material):
            p.add(f"materials.{key}", f"must be a Material, got {_show(m)}")
        else:
            p.items.extend((f"materials.{key}.{k}", msg)
                           for k, msg in material_problems(m.contact_properties()))
    if not isinstance(scene.description, str):
        p.add("description", f"must be a string, got {_show(scene.description)}")


class _Broken:
    """Stands for a section that failed its own checks (its problems are already reported):
    the cross-section checks that need it are skipped, all the others run."""

    def __repr__(self) -> str:
        return "<section with problems>"


#: The placeholder of a section that could not be built (see :func:`check_partial`).
BROKEN: Any = _Broken()


def _usable(part: Any) -> bool:
    return part is not None and part is not BROKEN


def check_partial(parts: Mapping[str, Any], p: _Problems) -> None:
    """The cross-section checks of a scene some of whose sections could not be built.

    ``parts`` maps :class:`Scene` field names to the built sections, to :data:`BROKEN`
    for a section that has problems of its own (a missing required section counts as
    one), or leaves them out (then the field's default applies); ``particles`` is a
    sequence and ``materials`` a mapping whose entries may be :data:`BROKEN` too.  Every
    check whose sections are all usable runs, so that one :class:`SceneError` lists every
    problem a scene has, not only those found before the first broken section.
    """
    values: dict[str, Any] = {}
    for f in dataclasses.fields(Scene):
        if not f.init:
            continue
        if f.name in parts:
            values[f.name] = parts[f.name]
        elif f.default is not dataclasses.MISSING:
            values[f.name] = f.default
        elif f.default_factory is not dataclasses.MISSING:
            values[f.name] = f.default_factory()
        else:
            values[f.name] = BROKEN  # a required section: reported missing
    values["particles"] = tuple(values["particles"])
    view = SimpleNamespace(**values)
    view.has_particles = bool(view.particles) or view.packing is not None
    _check_scene(view, p)  # type: ignore[arg-type]


def _check_scene(s: Scene, p: _Problems) -> Derived | None:
    """Cross-section checks; returns the derived numbers, or None if a problem (or a
    section with problems, :data:`BROKEN`) blocks them."""
    tau, lbm_dt, nodes = _check_fluid_lattice(s, p)
    _check_particles(s, p)
    _check_periodic(p, s, nodes)
    dem_substeps, dem_dt, em_interval = _check_dem(s, p, lbm_dt)
    duration, step_dt, n_steps = _check_run(s, p, lbm_dt, dem_dt)

    # particle speeds (steady and start-up) and the lattice Mach pre-flight
    speed = peak = mach = peak_mach = None
    if _usable(s.fluid) and all(part is not BROKEN for part in
                                (s.electric, s.magnetic, s.gravity)):
        bodies = _bodies(s)
        speed = particle_speed_estimate(s, bodies)
        peak = startup_speed_estimate(s, bodies)
    if speed is not None and _usable(s.lattice) and lbm_dt is not None:
        mach = lattice_mach(speed, lbm_dt, s.lattice.dx_m)
        dmin = min((b[0] for b in bodies), default=None)
        peak_mach, factor = startup_mach(s, peak, dmin, lbm_dt, s.lattice.dx_m)
        problem = mach_problem(peak, peak_mach, s.lattice.mach_limit, factor)
        if problem is not None:
            p.add("lattice.mach_limit", problem)

    if p.items or duration is None or step_dt is None or speed is None or peak is None:
        return None
    return Derived(
        kinematic_viscosity_m2_s=s.fluid.kinematic_viscosity_m2_s, tau=tau, lbm_dt_s=lbm_dt,
        nodes=nodes, dem_substeps=dem_substeps, dem_dt_s=dem_dt, step_dt_s=step_dt,
        em_interval=em_interval, duration_s=duration, n_steps=n_steps,
        particle_speed_estimate_m_s=speed, mach_estimate=mach,
        startup_speed_estimate_m_s=peak, startup_mach_estimate=peak_mach)


def _check_fluid_lattice(s: Scene, p: _Problems
                         ) -> tuple[float | None, float | None, tuple[int, int, int] | None]:
    """Fluid, lattice and body force: ``(tau, lbm_dt_s, nodes)`` (None where unknown)."""
    fluid, lat, dom = s.fluid, s.lattice, s.domain
    tau = lbm_dt = None
    nodes: tuple[int, int, int] | None = None
    if not _usable(fluid):
        return tau, lbm_dt, nodes
    if fluid.enabled:
        if lat is None:
            p.add("lattice", "missing (required when fluid.enabled = true)")
        elif lat is not BROKEN:
            nu = fluid.kinematic_viscosity_m2_s
            assert nu is not None
            if lat.tau is not None:
                tau = lat.tau
                lbm_dt = (tau - 0.5) * lat.dx_m ** 2 / (3.0 * nu)
            else:
                assert lat.dt_s is not None
                lbm_dt = lat.dt_s
                tau = 0.5 + 3.0 * nu * lbm_dt / lat.dx_m ** 2
            counts: list[int] = []
            if isinstance(dom, FractureDomain):
                counts = _fracture_nodes(p, dom, lat.dx_m)
            elif _usable(dom):
                for axis, length in zip("xyz", dom.extent_m, strict=True):
                    ratio = length / lat.dx_m
                    n = round(ratio)
                    if abs(ratio - n) > _WHOLE_RTOL * max(ratio, 1.0) or n < 3:
                        p.add("lattice.dx_m", f"the {axis} extent {length:g} m of "
                              f"domain.size_m must be a whole number (>= 3) of lattice "
                              f"spacings dx = {lat.dx_m:g} m; it is {ratio:.6g}")
                    counts.append(n)
            nodes = (counts[0], counts[1], counts[2]) if len(counts) == 3 else None
    else:
        if lat is not None:
            p.add("lattice", "not allowed when fluid.enabled = false (a DEM-only scene has "
                  "no lattice); remove the section")
        if _usable(s.body_force) and any(s.body_force.acceleration_m_s2):
            p.add("body_force.acceleration_m_s2", "drives the fluid, but fluid.enabled = "
                  "false; remove it")
        if _usable(s.output) and s.output.fields_interval:
            p.add("output.fields_interval", "must be 0 when fluid.enabled = false (there "
                  f"are no fluid fields), got {s.output.fields_interval}")
    return tau, lbm_dt, nodes


def _check_particles(s: Scene, p: _Problems) -> None:
    """Materials, particles inside the domain and clear of each other, the packing."""
    dom = s.domain

    def check_material(path: str, name: str | None) -> None:
        if name is not None and name not in s.materials:
            known = ", ".join(sorted(s.materials)) or "none defined"
            p.add(path, f"unknown material {name!r} (defined in [materials]: {known})")

    if s.particles and s.packing is not None:
        p.add("packing", "give either [[particles]] or [packing], not both")
    if s.has_particles:
        if _usable(dom):
            if dom.wall_material is None:
                p.add("domain.wall_material", "missing (required when there are particles)")
            check_material("domain.wall_material", dom.wall_material)
        if s.dem is None:
            p.add("dem", "missing (required when there are particles)")
    index = [i for i, pt in enumerate(s.particles) if pt is not BROKEN]
    for i in index:
        check_material(f"particles[{i}].material", s.particles[i].material)
    if index:
        pos = np.array([s.particles[i].position_m for i in index], dtype=float)
        radii = 0.5 * np.array([s.particles[i].diameter_m for i in index], dtype=float)
        if isinstance(dom, FractureDomain):
            p.items.extend(inside_slot_problems(index, pos, radii, dom.geometry))
        elif _usable(dom):
            p.items.extend(inside_box_problems(index, pos, radii, dom.extent_m, dom.periodic))
        if _usable(dom):
            p.items.extend(overlap_problems(index, pos, radii, dom.extent_m, dom.periodic))
    if index and _usable(dom):
        _check_liggghts(s, p, pos, 2.0 * radii)
    elif _usable(s.packing) and s.packing.diameter_m is not None and _usable(dom):
        d = np.array([s.packing.diameter_m])
        _check_liggghts(s, p, None, d)
    if _usable(s.gravity) and s.gravity is not None and not s.has_particles:
        p.add("gravity", "acts on particles only and the scene has none (the fluid's "
              "weight is balanced by the hydrostatic pressure, which is not simulated); "
              "to drive the fluid use [body_force]")
    if _usable(s.packing):
        check_material("packing.material", s.packing.material)
        if isinstance(dom, FractureDomain):
            if s.packing.diameter_m is not None:
                _check_packing_fits(p, s.packing.diameter_m, dom)
        elif _usable(dom):
            p.add("packing", f'needs [domain] kind = "fracture" (the packer fills a fracture '
                  f'slot), got kind = "{dom.KIND}"; give [[particles]] instead')


def _check_liggghts(s: Scene, p: _Problems, positions: np.ndarray | None,
                    diameters: np.ndarray) -> None:
    """The neighbour-list limits of LIGGGHTS (:mod:`coupling.scene.liggghts_limits`) for
    the particles' sizes in the scene's DEM box, at the smallest skin the driver may
    choose (the most bins) and the largest (the most wall triangles)."""
    dom = s.domain
    dmax, dmin = float(diameters.max()), float(diameters.min())
    skin_lo, skin_hi = skin_bounds_m(dmin)
    box = dem_box_m(dom)
    bins = neighbour_bins(box, dmax, skin_lo)
    if bins > LIGGGHTS_MAX_BINS:
        key = "domain.length_x_m" if isinstance(dom, FractureDomain) else "domain.size_m"
        p.add(key, f"the DEM box {' x '.join(f'{b:.4g}' for b in box)} m cut into "
              f"LIGGGHTS' neighbour bins of half the cut-off d_max + skin = "
              f"{dmax + skin_lo:.4g} m gives {bins:.3g} bins, more than its limit "
              f"{LIGGGHTS_MAX_BINS} (it would end the run: \"Too many neighbor bins\"); use "
              "a smaller domain or larger particles")
    if isinstance(dom, FractureDomain):
        g = dom.geometry
        spacing = (g.lx_m / g.nx_surface, g.ly_m / g.ny_surface)
        tris = mesh_neighbour_bound(0.5 * dmax, skin_hi, spacing)
        if tris > LIGGGHTS_MAX_NEIGHBOURS:
            p.add("domain.surface_nx", f"a particle of diameter {dmax:.4g} m can be within "
                  f"r + skin of up to {tris} wall triangles (vertex spacing "
                  f"{spacing[0]:.3g} x {spacing[1]:.3g} m), more than LIGGGHTS' limit "
                  f"{LIGGGHTS_MAX_NEIGHBOURS} (neigh_modify one: \"mesh neighbor list "
                  "overflow\"); use fewer wall vertices (surface_nx, surface_ny)")
    if positions is not None:
        problem = particle_neighbour_problem(positions, diameters, skin_hi, dom.extent_m,
                                             dom.periodic)
        if problem is not None:
            p.add("particles", problem)


def _check_dem(s: Scene, p: _Problems, lbm_dt: float | None
               ) -> tuple[int, float | None, int]:
    """DEM stepping: ``(substeps N, dem_dt_s, em_interval k)``."""
    fluid, dem = s.fluid, s.dem
    dem_substeps = 1
    dem_dt: float | None = None
    if not _usable(fluid) or dem is BROKEN:
        return dem_substeps, dem_dt, dem_substeps
    if dem is not None:
        if fluid.enabled:
            if dem.substeps is None and dem.dt_s is None:
                p.add("dem.substeps", "give one of substeps and dt_s (with a fluid)")
            elif lbm_dt is not None:
                if dem.substeps is not None:
                    dem_substeps = dem.substeps
                else:
                    assert dem.dt_s is not None
                    ratio = lbm_dt / dem.dt_s
                    dem_substeps = max(1, round(ratio))
                    if abs(ratio - round(ratio)) > _WHOLE_RTOL * max(ratio, 1.0) or ratio < 1:
                        p.add("dem.dt_s", f"the LBM step {lbm_dt:.6g} s must be a whole number "
                              f"(>= 1) of DEM steps; dt_LBM / dt_DEM = {ratio:.6g}")
                dem_dt = lbm_dt / dem_substeps
        else:
            if dem.substeps is not None:
                p.add("dem.substeps", "not allowed when fluid.enabled = false (no LBM step "
                      "to divide); give dem.dt_s")
            if dem.dt_s is None:
                p.add("dem.dt_s", "missing (required when fluid.enabled = false)")
            dem_dt = dem.dt_s
    elif not fluid.enabled:
        p.add("dem", "missing (a DEM-only scene needs dem.dt_s)")
    em_interval = dem_substeps
    if dem is not None and dem.em_interval is not None:
        em_interval = dem.em_interval
        if fluid.enabled and dem_substeps % em_interval and em_interval % dem_substeps:
            p.add("dem.em_interval", f"must divide dem substeps N = {dem_substeps} or be a "
                  f"multiple of it (so EM updates fall on coupled steps), got {em_interval}")
    if dem is not None and dem_dt is not None:
        _check_rayleigh(p, s, dem_dt, dem.rayleigh_fraction_limit)
    return dem_substeps, dem_dt, em_interval


def _check_run(s: Scene, p: _Problems, lbm_dt: float | None, dem_dt: float | None
               ) -> tuple[float | None, float | None, int]:
    """Run length: ``(duration_s, step_dt_s, n_steps)``."""
    run, fluid = s.run, s.fluid
    duration: float | None = None
    if not _usable(run):
        return None, None, 0
    if run.cycles is not None:
        if s.electric is not BROKEN:
            freq = s.electric.frequency_hz if s.electric is not None else 0.0
            if freq <= 0.0:
                got = "no electric field" if s.electric is None else freq
                p.add("run.cycles", "counts periods of fields.electric, which needs "
                      f"frequency_hz > 0 (got {got}); give run.seconds instead")
            else:
                duration = run.cycles / freq
    else:
        duration = run.seconds
    step_dt = None
    if _usable(fluid):
        step_dt = lbm_dt if fluid.enabled else dem_dt
    n_steps = 0
    if duration is not None and step_dt is not None:
        n_steps = max(1, math.ceil(duration / step_dt - 1e-9))
        if n_steps > run.max_steps:
            p.add("run.max_steps", f"the run needs {n_steps:.3g} coupled steps of "
                  f"{step_dt:.3g} s for {duration:.3g} s, more than max_steps = "
                  f"{run.max_steps}; use a larger time step (tau further from 1/2, a "
                  "coarser dx_m) or a shorter run, or raise run.max_steps")
    stop = run.stop_when
    if stop is not None:
        dom = s.domain
        if stop.wall is not None and _usable(dom) and stop.wall not in dom.wall_names:
            p.add("run.stop_when.wall", f"unknown wall {stop.wall!r} (the domain's walls: "
                  f"{', '.join(dom.wall_names) or 'none'})")
        if not s.has_particles:
            p.add("run.stop_when", "its conditions are on particles and the scene has none")
        if duration is not None and stop.after_s >= duration:
            p.add("run.stop_when.after_s", f"must be < the run's duration {duration:g} s, "
                  f"got {stop.after_s:g}")
    return duration, step_dt, n_steps


def _check_periodic(p: _Problems, s: Scene, nodes: tuple[int, int, int] | None) -> None:
    """Periodic axes: the pair EM forces take the minimum image, which needs a cutoff of
    at most half the shortest periodic length (:class:`coupling.em.ElectromagneticForces`),
    and an IMB footprint, ``ceil(d / dx) + 1`` nodes wide, must not meet its own image
    (:class:`lbm.imb.IMBCoupling`)."""
    if not _usable(s.domain) or not any(s.domain.periodic):
        return
    periodic = s.domain.periodic
    lengths = [length for length, per in zip(s.domain.extent_m, periodic, strict=True)
               if per]
    particles = [pt for pt in s.particles if pt is not BROKEN]
    packing = s.packing if _usable(s.packing) else None
    charges = [pt.charge_c for pt in particles]
    if packing is not None:
        charges.append(packing.charge_c)
    pairs = (_usable(s.coulomb) and _usable(s.biot_savart)
             and (s.coulomb.enabled or s.biot_savart.enabled)
             and (sum(q != 0.0 for q in charges) >= 2
                  or (packing is not None and packing.charge_c != 0.0)))
    half = 0.5 * min(lengths)
    cutoff = s.coulomb.cutoff_m if _usable(s.coulomb) else None
    if pairs and (cutoff is None or cutoff > half):
        p.add("coulomb.cutoff_m", f"must be given and <= {half:g} m (half the shortest "
              "periodic length, for the minimum image of the pair forces), got "
              f"{'none' if cutoff is None else format(cutoff, 'g')}")
    if nodes is None or not _usable(s.lattice):
        return
    dx = s.lattice.dx_m
    for i, pt in enumerate(s.particles):
        if pt is BROKEN:
            continue
        width = math.ceil(pt.diameter_m / dx - 1e-9) + 1
        for axis, n, per in zip("xyz", nodes, periodic, strict=True):
            if per and width > n:
                p.add(f"particles[{i}].diameter_m", f"its lattice footprint ({width} nodes) "
                      f"is wider than the periodic {axis} axis ({n} nodes) and would meet "
                      "its own image; use a larger domain or a smaller particle")
                break


def _fracture_nodes(p: _Problems, dom: FractureDomain, dx: float) -> list[int]:
    """Lattice node counts ``[nx, ny, nz]`` of a fracture slot (:func:`lattice_frame`, one
    solid layer below and above the walls), or [] after reporting why not."""
    ok = True
    for axis, length in (("x", dom.length_x_m), ("y", dom.length_y_m)):
        ratio = length / dx
        n = round(ratio)
        if abs(ratio - n) > _WHOLE_RTOL * max(ratio, 1.0) or n < 3:
            p.add("lattice.dx_m", f"the periodic {axis} length {length:g} m of "
                  f"domain.length_{axis}_m must be a whole number (>= 3) of lattice "
                  f"spacings dx = {dx:g} m; it is {ratio:.6g}")
            ok = False
    if not ok:
        return []
    (nz, ny, nx), _ = lattice_frame(dom.geometry, dx, solid_layers=1)
    return [nx, ny, nz]


def _check_packing_fits(p: _Problems, diameter: float, dom: FractureDomain) -> None:
    """The limits of :func:`coupling.fracture.pack_fracture`, reported up front."""
    g = dom.geometry
    if diameter >= g.min_gap_m:
        p.add("packing.diameter_m", f"must be smaller than the smallest wall gap "
              f"{g.min_gap_m:g} m of the domain, got {diameter:g}")
    lmin = min(dom.length_x_m, dom.length_y_m)
    if 3.0 * diameter > lmin:
        p.add("packing.diameter_m", f"must be <= min(length_x_m, length_y_m) / 3 = "
              f"{lmin / 3.0:g} (periodic neighbour lists), got {diameter:g}")
    share = math.pi * diameter ** 3 / 6.0 / fluid_volume_m3(g)
    if share > 0.01:
        p.add("packing.diameter_m", f"one sphere is {share:.4f} of the slot volume; at most "
              f"0.01 is allowed so rounding the sphere count keeps the solid fraction "
              f"within 0.005 of the target, got diameter {diameter:g}")


def _check_rayleigh(p: _Problems, s: Scene, dem_dt: float, fraction: float) -> None:
    """DEM step vs the Rayleigh time (:func:`lbm.analytic.rayleigh_time_step`) of the
    smallest, softest particle (cf. Eq. 13)."""
    candidates = {(pt.material, 0.5 * pt.diameter_m, pt.density_kg_m3)
                  for pt in s.particles if pt is not BROKEN}
    if _usable(s.packing) and s.packing.diameter_m is not None:
        candidates.add((s.packing.material, 0.5 * s.packing.diameter_m,
                        s.packing.density_kg_m3))
    times = [rayleigh_time_step(r, rho, s.materials[m].youngs_modulus_pa,
                                s.materials[m].poisson_ratio)
             for m, r, rho in candidates if _usable(s.materials.get(m))]
    if not times:
        return
    t_r = min(times)
    if dem_dt > fraction * t_r:
        key = "dem.dt_s" if s.dem is not None and s.dem.dt_s is not None else "dem.substeps"
        p.add(key, f"the DEM time step {dem_dt:.4g} s is {dem_dt / t_r:.3g} of the smallest "
              f"particle Rayleigh time {t_r:.4g} s, above rayleigh_fraction_limit = "
              f"{fraction:g}; use more substeps (or a smaller dt_s)")


def _bodies(s: Scene) -> set[tuple[float, float, float, float]]:
    """The distinct ``(diameter, density, charge, initial surface speed)`` of the particles the
    scene file itself describes (``[[particles]]`` and a ``[packing]`` with
    ``diameter_m``; a packing read from ``state_path`` is not known before the driver
    loads it), for :func:`particle_speed_estimate` and :func:`startup_speed_estimate`."""
    bodies = {(pt.diameter_m, pt.density_kg_m3, pt.charge_c, pt.surface_speed_m_s)
              for pt in s.particles if pt is not BROKEN}
    if _usable(s.packing) and s.packing.diameter_m is not None:
        bodies.add((s.packing.diameter_m, s.packing.density_kg_m3, s.packing.charge_c, 0.0))
    return bodies
