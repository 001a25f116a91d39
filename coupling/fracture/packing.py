"""Packing the fracture slot: monodisperse spheres to a target solid fraction, by LIGGGHTS.

:func:`pack_fracture` places the spheres by random sequential addition at a reduced diameter,
grows and relaxes them in a child LIGGGHTS process (deck ``liggghts_inputs/fracture_pack.in``)
and measures the solid fraction of the result; :class:`PackedState` holds the packed
particles and stores them as ``.npz`` (:func:`load_packed_state` reads them back and checks
the walls).  The contact material is a :class:`coupling.materials.Material`
(:data:`DEFAULT_PACKING_MATERIAL` unless given; :func:`check_packing_material` says what the
packer accepts).
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from coupling.deck_check import serial_environment
from coupling.fracture.geometry import FractureGeometry, fluid_volume_m3, wall_distances_m
from coupling.materials import Material
from lbm import arguments
from lbm.analytic import rayleigh_time_step
from liggghts_inputs import deck_path

__all__ = [
    "DEFAULT_DENSITY_KG_M3",
    "DEFAULT_DIAMETER_M",
    "DEFAULT_PACKING_MATERIAL",
    "PACK_GROW_STEPS",
    "PACK_RELAX_STEPS",
    "PACK_STAGES",
    "PackedState",
    "check_packing_material",
    "load_packed_state",
    "pack_fracture",
    "packing_count",
]

#: Default sphere diameter of the fracture scene [m] (fine proppant, 100 um).
DEFAULT_DIAMETER_M: float = 1.0e-4
#: Default particle density [kg/m^3] (quartz sand proppant).
DEFAULT_DENSITY_KG_M3: float = 2650.0
#: Default contact material of particles and walls of the packing run: Young's modulus
#: 5e6 Pa (the softest LIGGGHTS 3.8 accepts in SI units; a soft contact has a long Rayleigh
#: time, and the run's DEM step is a tenth of it), Poisson's ratio 0.3, restitution 0.5,
#: friction 0.5.
DEFAULT_PACKING_MATERIAL = Material(youngs_modulus_pa=5.0e6, poisson_ratio=0.3,
                                    restitution=0.5, friction=0.5)

#: Default growth stages, DEM steps per stage and relaxation steps of :func:`pack_fracture`.
PACK_STAGES, PACK_GROW_STEPS, PACK_RELAX_STEPS = 20, 500, 2000
#: Default wall-clock limit of the packing run per particle DEM step [s]: 8x the slowest
#: measured DEM rate (1.2 us per particle step, :data:`coupling.scene.cost.DEM_S_PER_PARTICLE_STEP`).
PACKING_TIMEOUT_S_PER_PARTICLE_STEP = 1.0e-5

_PACK_FORMAT_VERSION = 1
_LIGGGHTS_BINARY = "/usr/bin/liggghts"


def check_packing_material(material: object) -> Material:
    """``material`` if the packer accepts it: a :class:`~coupling.materials.Material` with
    Poisson's ratio in (0, 0.5).

    Raises
    ------
    TypeError
        Not a :class:`~coupling.materials.Material`.
    ValueError
        Poisson's ratio <= 0 (LIGGGHTS refuses negative ones and ends the process; the
        Rayleigh-time fit of the run's DEM step holds for 0 <= nu < 0.5).
    """
    if not isinstance(material, Material):
        raise TypeError(f"material must be a Material, got {type(material).__name__}")
    nu = material.poisson_ratio
    if not 0.0 < nu < 0.5:
        raise ValueError(f"poisson_ratio must be in (0, 0.5), got {nu!r}")
    return material


@dataclass(frozen=True)
class PackedState:
    """A packed particle state in a fracture slot (what :func:`pack_fracture` returns).

    Arrays are ordered by particle id; vectors are (x, y, z), shape (n, 3).
    """

    geometry: FractureGeometry
    #: Particle ids as in the DEM (1..n), shape (n,).
    ids: np.ndarray
    #: Centres [m], x and y wrapped into the periodic cell, shape (n, 3).
    positions_m: np.ndarray
    #: Residual velocities at the end of the relaxation [m/s], shape (n, 3).
    velocities_m_s: np.ndarray
    #: Radii [m], shape (n,).
    radii_m: np.ndarray
    #: Densities [kg/m^3], shape (n,).
    densities_kg_m3: np.ndarray
    #: Requested solid volume fraction.
    target_solid_fraction: float
    #: Measured SVF: (sphere volume - wall caps - pair lenses) / fluid volume.
    solid_fraction: float
    #: n v_p / fluid volume, before the overlap corrections.
    nominal_solid_fraction: float
    #: Largest sphere-wall overlap (radius minus centre-to-wall distance) [m], >= 0.
    max_wall_overlap_m: float
    #: Largest sphere-sphere overlap (sum of radii minus centre distance) [m], >= 0.
    max_pair_overlap_m: float
    #: Seed of the random insertion.
    seed: int
    #: Contact material used for the packing.
    material: Material

    @property
    def n_particles(self) -> int:
        """Number of particles."""
        return len(self.ids)

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the state to an ``.npz`` file (see :func:`load_packed_state`)."""
        out = Path(path)
        if out.suffix != ".npz":
            raise ValueError(f"path must end in .npz, got {str(out)!r}")
        geo = {f"geometry__{k}": v for k, v in self.geometry.parameters().items()}
        mat = {f"material__{k}": v for k, v in asdict(self.material).items() if v is not None}
        np.savez(out, format_version=_PACK_FORMAT_VERSION, ids=self.ids,
                 positions_m=self.positions_m, velocities_m_s=self.velocities_m_s,
                 radii_m=self.radii_m, densities_kg_m3=self.densities_kg_m3,
                 lower_heights_m=self.geometry.lower_heights_m,
                 upper_heights_m=self.geometry.upper_heights_m,
                 target_solid_fraction=self.target_solid_fraction,
                 solid_fraction=self.solid_fraction,
                 nominal_solid_fraction=self.nominal_solid_fraction,
                 max_wall_overlap_m=self.max_wall_overlap_m,
                 max_pair_overlap_m=self.max_pair_overlap_m, seed=self.seed, **geo, **mat)
        return out


def load_packed_state(path: str | os.PathLike[str]) -> PackedState:
    """Read a state written by :meth:`PackedState.save` / :func:`pack_fracture`.

    The geometry is rebuilt from its stored parameters and checked against the stored wall
    heights (raising ``ValueError`` if they differ, e.g. after a change of the generator).
    """
    with np.load(Path(path)) as data:
        version = int(data["format_version"])
        if version != _PACK_FORMAT_VERSION:
            raise ValueError(f"{path}: format_version {version}, this code reads "
                             f"{_PACK_FORMAT_VERSION}")
        geo_kwargs = {k.split("__", 1)[1]: data[k].item() for k in data.files
                      if k.startswith("geometry__")}
        mat_kwargs = {k.split("__", 1)[1]: data[k].item() for k in data.files
                      if k.startswith("material__")}
        geometry = FractureGeometry(**geo_kwargs)
        if not (np.array_equal(geometry.lower_heights_m, data["lower_heights_m"])
                and np.array_equal(geometry.upper_heights_m, data["upper_heights_m"])):
            raise ValueError(f"{path}: the walls rebuilt from the stored parameters differ "
                             "from the stored wall heights")
        return PackedState(
            geometry=geometry, ids=data["ids"], positions_m=data["positions_m"],
            velocities_m_s=data["velocities_m_s"], radii_m=data["radii_m"],
            densities_kg_m3=data["densities_kg_m3"],
            target_solid_fraction=float(data["target_solid_fraction"]),
            solid_fraction=float(data["solid_fraction"]),
            nominal_solid_fraction=float(data["nominal_solid_fraction"]),
            max_wall_overlap_m=float(data["max_wall_overlap_m"]),
            max_pair_overlap_m=float(data["max_pair_overlap_m"]), seed=int(data["seed"]),
            material=Material(**mat_kwargs))


def _min_image_pairs(pos: np.ndarray, lx: float, ly: float,
                     cutoff: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs (i < j) closer than ``cutoff`` with minimum image in x and y: (i, j, distance),
    ordered by i, then j.

    A k-d tree (:class:`scipy.spatial.cKDTree`, periodic in x and y) finds the pairs in
    O(N log N); the distances are then those of the minimum-image difference vectors."""
    pos = np.asarray(pos, dtype=float)
    if len(pos) < 2:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty.copy(), np.zeros(0)
    wrapped = pos.copy()
    wrapped[:, 0] = np.mod(wrapped[:, 0], lx)
    wrapped[:, 1] = np.mod(wrapped[:, 1], ly)
    wrapped[:, :2] = np.where(wrapped[:, :2] >= [lx, ly], 0.0, wrapped[:, :2])
    wrapped[:, 2] -= wrapped[:, 2].min()
    # z is not periodic: a box longer than the spread plus the cut-off has no close images
    box = [lx, ly, float(wrapped[:, 2].max()) + 2.0 * cutoff + 1.0]
    pairs = cKDTree(wrapped, boxsize=box).query_pairs(cutoff, output_type="ndarray")
    i, j = pairs.min(axis=1), pairs.max(axis=1)
    order = np.lexsort((j, i))
    i, j = i[order].astype(np.int64), j[order].astype(np.int64)
    d = pos[i] - pos[j]
    d[:, :2] -= np.array([lx, ly]) * np.round(d[:, :2] / np.array([lx, ly]))
    r = np.linalg.norm(d, axis=-1)
    keep = r < cutoff
    return i[keep], j[keep], r[keep]


def packing_count(geometry: FractureGeometry, target_solid_fraction: float,
                  diameter_m: float) -> int:
    """Spheres :func:`pack_fracture` places: ``N = max(1, round(phi V_fluid / v_p))``."""
    v_p = math.pi * diameter_m ** 3 / 6.0
    return max(1, round(target_solid_fraction * fluid_volume_m3(geometry) / v_p))


class _Grid:
    """The accepted centres of the random insertion binned into cells whose diagonal is
    shorter than the diameter d, periodic in x and y: a cell holds at most one centre of
    spheres that do not overlap, so each cell owns one slot, and every centre closer
    than d to a point lies within ``ceil(d / edge)`` cells of it on each axis."""

    def __init__(self, geometry: FractureGeometry, diameter: float) -> None:
        size = 0.999 * diameter / math.sqrt(3.0)
        zlo = float(geometry.lower_z_m.min())
        zhi = float(geometry.upper_z_m.max())
        self.z0 = zlo
        # whole cells along the periodic lengths, each edge <= size
        self.shape = (math.ceil(geometry.lx_m / size), math.ceil(geometry.ly_m / size),
                      math.ceil((zhi - zlo) / size) + 1)
        self.edge = np.array([geometry.lx_m / self.shape[0], geometry.ly_m / self.shape[1],
                              size])
        self.owner = np.full(self.shape, -1, dtype=np.int64)
        reach = [np.arange(-m, m + 1) for m in np.ceil(diameter / self.edge).astype(int)]
        self.offsets = np.stack(np.meshgrid(*reach, indexing="ij"), axis=-1).reshape(-1, 3)

    def cell(self, points: np.ndarray) -> np.ndarray:
        """Cell indices (n, 3) of points (n, 3), x and y wrapped."""
        c = np.floor((points - [0.0, 0.0, self.z0]) / self.edge).astype(np.int64)
        c[:, 0] %= self.shape[0]
        c[:, 1] %= self.shape[1]
        np.clip(c[:, 2], 0, self.shape[2] - 1, out=c[:, 2])
        return c

    def neighbours(self, points: np.ndarray) -> np.ndarray:
        """Indices of the accepted centres in the cells around each point, (n, cells),
        -1 for empty cells."""
        c = self.cell(points)[:, None, :] + self.offsets[None, :, :]
        c[..., 0] %= self.shape[0]
        c[..., 1] %= self.shape[1]
        inside = (c[..., 2] >= 0) & (c[..., 2] < self.shape[2])
        np.clip(c[..., 2], 0, self.shape[2] - 1, out=c[..., 2])
        found = self.owner[c[..., 0], c[..., 1], c[..., 2]]
        return np.where(inside, found, -1)


def _random_insertion(geometry: FractureGeometry, n: int, diameter: float,
                      rng: np.random.Generator, max_tries: int,
                      progress: bool = False) -> np.ndarray | None:
    """Random sequential addition of n spheres clear of both walls and of each other.

    Candidates come in batches of 256 and are taken in order, each accepted when it is
    clear of every sphere accepted before it: those of earlier batches are looked up in a
    cell grid (:class:`_Grid`, O(1) per candidate), those of its own batch in the
    batch's pairwise distances, so the whole insertion is O(N) (tested against the
    all-pairs comparison in ``tests/test_fracture.py``).  The decisions are those
    of comparing each candidate with every accepted sphere, in the same order."""
    r = 0.5 * diameter
    lx, ly = geometry.lx_m, geometry.ly_m
    box = np.array([lx, ly])
    accepted = np.empty((n, 3))
    grid = _Grid(geometry, diameter)
    count = 0
    tries = 0
    bar = _bar(progress, n, "inserting spheres")
    while count < n and tries < max_tries:
        batch = 256
        tries += batch
        x = rng.uniform(0.0, lx, batch)
        y = rng.uniform(0.0, ly, batch)
        zlo = geometry.lower_wall_z(x, y) + r
        zhi = geometry.upper_wall_z(x, y) - r
        ok = zhi > zlo
        z = zlo + rng.uniform(0.0, 1.0, batch) * np.maximum(zhi - zlo, 0.0)
        cand = np.stack([x, y, z], axis=1)[ok]
        if len(cand) == 0:
            continue
        # clear of the spheres of earlier batches (looked up first: it is the cheaper
        # test, and a candidate must pass both)
        near = grid.neighbours(cand)
        d = accepted[np.maximum(near, 0)] - cand[:, None, :]
        d[..., :2] -= box * np.round(d[..., :2] / box)
        hit = (near >= 0) & (np.einsum("bkj,bkj->bk", d, d) < diameter * diameter)
        cand = cand[~hit.any(axis=1)]
        if len(cand) == 0:
            continue
        dlo, dhi = wall_distances_m(geometry, cand, reach_m=r)
        cand = cand[(dlo >= r) & (dhi >= r)]
        if len(cand) == 0:
            continue
        # and of those of this batch accepted before each
        d = cand[:, None, :] - cand[None, :, :]
        d[..., :2] -= box * np.round(d[..., :2] / box)
        close = np.einsum("abj,abj->ab", d, d) < diameter * diameter
        cells = grid.cell(cand)
        blocked = np.zeros(len(cand), dtype=bool)
        taken = 0
        for k in range(len(cand)):
            if blocked[k]:
                continue
            accepted[count] = cand[k]
            grid.owner[cells[k, 0], cells[k, 1], cells[k, 2]] = count
            count += 1
            taken += 1
            if count == n:
                break
            blocked |= close[k]
        if bar is not None:
            bar.update(taken)
    if bar is not None:
        bar.close()
    return accepted if count == n else None


def _bar(progress: bool, total: int, desc: str) -> Any:
    """A tqdm progress bar on stderr, or None."""
    if not progress:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="", dynamic_ncols=True, leave=False)


def _fmt(value: float) -> str:
    return f"{value:.17g}"


def _write_data_file(path: Path, positions: np.ndarray, diameter: float, density: float,
                     geometry: FractureGeometry) -> None:
    zlo, zhi = geometry.dem_box_z_m
    lines = ["LIGGGHTS data file: fracture packing start (coupling.fracture)", "",
             f"{len(positions)} atoms", "2 atom types", "",
             f"0 {_fmt(geometry.lx_m)} xlo xhi", f"0 {_fmt(geometry.ly_m)} ylo yhi",
             f"{_fmt(zlo)} {_fmt(zhi)} zlo zhi", "", "Atoms", ""]
    for k, p in enumerate(positions, start=1):
        lines.append(f"{k} 1 {_fmt(diameter)} {_fmt(density)} "
                     f"{_fmt(p[0])} {_fmt(p[1])} {_fmt(p[2])}")
    path.write_text("\n".join(lines) + "\n")


def _read_dump(path: Path) -> dict[str, np.ndarray]:
    _, found, body = path.read_text().partition("ITEM: ATOMS")
    if not found:
        raise RuntimeError(f"{path}: no 'ITEM: ATOMS' section")
    header, _, rows = body.partition("\n")
    names = header.split()
    values = np.array(rows.split(), dtype=float).reshape(-1, len(names))
    return {name: values[:, c] for c, name in enumerate(names)}


def _last_step(screen: Path) -> int:
    """The step of the last thermo line LIGGGHTS wrote to its screen file (0: none yet)."""
    try:
        with screen.open("rb") as fh:
            fh.seek(max(0, screen.stat().st_size - 4096))
            tail = fh.read().decode(errors="replace").splitlines()
    except OSError:
        return 0
    for line in reversed(tail):
        words = line.split()
        if len(words) > 1 and words[0].isdigit():
            return int(words[0])
    return 0


def _run_child(cmd: list[str], work: Path, timeout: float, total_steps: int,
               progress: bool) -> subprocess.CompletedProcess[str]:
    """Run the packing deck in a child LIGGGHTS process; with ``progress``, a bar of the
    DEM steps it has done (its thermo lines in ``screen.txt``, flushed by the deck)."""
    bar = _bar(progress, total_steps, "packing (LIGGGHTS)")
    deadline = time.monotonic() + timeout
    with subprocess.Popen(cmd, cwd=work, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                          text=True, env=serial_environment()) as proc:
        while True:
            try:
                out, err = proc.communicate(timeout=0.5)
                break
            except subprocess.TimeoutExpired:
                if time.monotonic() > deadline:
                    proc.kill()
                    proc.communicate()
                    if bar is not None:
                        bar.close()
                    raise RuntimeError(f"LIGGGHTS packing ran past {timeout:g} s; see "
                                       f"{work}") from None
                if bar is not None:
                    bar.update(_last_step(work / "screen.txt") - bar.n)
    if bar is not None:
        bar.close()
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err)


def _liggghts_error(*paths: Path) -> str | None:
    for p in paths:
        if p.is_file():
            for line in p.read_text(errors="replace").splitlines():
                if line.startswith("ERROR"):
                    return line.strip()
    return None


def pack_fracture(geometry: FractureGeometry, target_solid_fraction: float,
                  diameter_m: float = DEFAULT_DIAMETER_M,
                  density_kg_m3: float = DEFAULT_DENSITY_KG_M3,
                  material: Material | None = None, seed: int = 0,
                  out_path: str | os.PathLike[str] | None = None, *,
                  gravity_m_s2: float = 0.0, n_grow: int = PACK_STAGES,
                  grow_steps: int = PACK_GROW_STEPS, relax_steps: int = PACK_RELAX_STEPS,
                  liggghts: str = _LIGGGHTS_BINARY,
                  timeout_s: float | None = None, progress: bool = False) -> PackedState:
    """Fill the fracture slot with monodisperse spheres to a target solid volume fraction.

    ``N = round(phi V_fluid / v_p)`` spheres are placed by random sequential addition at a
    reduced diameter ``d0 = d min(1, (0.12 / phi)^(1/3))`` clear of both walls (exact
    sphere-to-triangle distances); the deck ``fracture_pack.in`` then grows them to ``d`` in
    ``n_grow`` stages and relaxes the Hertz contacts under a viscous drag, in a child LIGGGHTS
    process (a LIGGGHTS ERROR becomes a ``RuntimeError`` naming the log).  The result is
    checked (atom count, centres between the walls, radii, masses) and its SVF measured.

    Parameters
    ----------
    geometry : FractureGeometry
    target_solid_fraction : float
        Particle volume over fluid volume, in (0, 0.55].
    diameter_m : float
        Sphere diameter [m]; smaller than the smallest wall gap and than a third of lx, ly.
    density_kg_m3 : float
        Particle density [kg/m^3].
    material : coupling.materials.Material, optional
        Contact material of particles and walls (default :data:`DEFAULT_PACKING_MATERIAL`;
        see :func:`check_packing_material`).
    seed : int
        Seed of the random insertion (>= 0).
    out_path : path, optional
        ``.npz`` file to write the state to (see :func:`load_packed_state`).
    gravity_m_s2 : float
        Gravity along -z during packing [m/s^2] (0: a suspended pack).  It acts only for
        the packing run's simulated time, ``(n_grow grow_steps + relax_steps) dt`` (7 ms
        for the defaults), which biases the pack towards the lower wall but does not
        settle a bed unless the step counts are raised.
    n_grow, grow_steps, relax_steps : int
        Growth stages, DEM steps per stage and DEM steps of the final relaxation (>= 1).
        The DEM time step is a tenth of the Rayleigh time of the spheres.
    liggghts : str
        The standalone LIGGGHTS binary.
    timeout_s : float, optional
        Wall-clock limit of the child process [s]; default the larger of 600 s and
        :data:`PACKING_TIMEOUT_S_PER_PARTICLE_STEP` per particle DEM step.
    progress : bool
        Show progress bars (tqdm, stderr) of the insertion and of the LIGGGHTS run.

    Returns
    -------
    PackedState
        ``solid_fraction`` is within 0.005 of the target for rounding of N (enforced up
        front) plus the overlap corrections (reported in ``max_*_overlap_m``).
    """
    if not isinstance(geometry, FractureGeometry):
        raise TypeError(f"geometry must be a FractureGeometry, got {type(geometry).__name__}")
    phi = arguments.real("target_solid_fraction", target_solid_fraction)
    if not 0.0 < phi <= 0.55:
        raise ValueError(f"target_solid_fraction must be in (0, 0.55], got {phi!r}")
    d = arguments.real("diameter_m", diameter_m, gt=0)
    rho = arguments.real("density_kg_m3", density_kg_m3, gt=0)
    material = check_packing_material(DEFAULT_PACKING_MATERIAL if material is None else material)
    seed_ = arguments.integer("seed", seed, ge=0)
    grav = arguments.real("gravity_m_s2", gravity_m_s2, ge=0)
    stages, steps_grow, steps_relax = (
        arguments.integer(name, value, ge=1)
        for name, value in (("n_grow", n_grow), ("grow_steps", grow_steps),
                            ("relax_steps", relax_steps)))
    n = packing_count(geometry, phi, d)
    timeout = (max(600.0, PACKING_TIMEOUT_S_PER_PARTICLE_STEP * n
                   * (stages * steps_grow + steps_relax))
               if timeout_s is None else arguments.real("timeout_s", timeout_s, gt=0))
    if d >= geometry.min_gap_m:
        raise ValueError(f"diameter_m must be smaller than the smallest wall gap "
                         f"{geometry.min_gap_m!r} m (aperture_m {geometry.aperture_m!r}), "
                         f"got {d!r}")
    if 3.0 * d > min(geometry.lx_m, geometry.ly_m):
        raise ValueError(f"diameter_m must be <= min(lx_m, ly_m) / 3 = "
                         f"{min(geometry.lx_m, geometry.ly_m) / 3.0!r} for the periodic "
                         f"neighbour lists, got {d!r}")
    out = None if out_path is None else Path(out_path)
    if out is not None and out.suffix != ".npz":
        raise ValueError(f"out_path must end in .npz, got {str(out)!r}")
    if shutil.which(liggghts) is None:
        raise FileNotFoundError(f"liggghts binary {liggghts!r} not found")
    volume = fluid_volume_m3(geometry)
    v_p = math.pi * d**3 / 6.0
    if 0.5 * v_p / volume > 0.005:
        raise ValueError(
            f"the slot is too small for diameter_m = {d!r}: one sphere is "
            f"{v_p / volume:.4f} of the fluid volume, rounding N could miss the target by "
            f"more than 0.005 (allowed: one sphere <= 0.01 of the volume)")

    # --- initial positions by random sequential addition at a reduced diameter -------------
    rng = np.random.default_rng(seed_)
    d0 = d * min(1.0, (0.12 / phi) ** (1.0 / 3.0))
    start = None
    for _ in range(8):
        start = _random_insertion(geometry, n, d0, rng, max_tries=400 * n + 10_000,
                                  progress=progress)
        if start is not None:
            break
        d0 *= 0.9
    if start is None:
        raise RuntimeError(f"random insertion of {n} spheres failed even at diameter {d0!r}")

    # --- DEM parameters ----------------------------------------------------------------------
    r = 0.5 * d
    dt = 0.1 * rayleigh_time_step(r, rho, material.youngs_modulus_pa, material.poisson_ratio)
    mass = rho * v_p
    damping = mass / (100.0 * dt)  # velocity relaxation time 100 steps: quasi-static growth
    variables = {
        "data_file": "start.data", "dump_file": "packed.dump",
        "lower_stl": "lower.stl", "upper_stl": "upper.stl",
        "skin_m": _fmt(0.25 * d), "youngs_pa": _fmt(material.youngs_modulus_pa),
        "poisson": _fmt(material.poisson_ratio), "restitution": _fmt(material.restitution),
        "friction": _fmt(material.friction), "density_kg_m3": _fmt(rho),
        "d_start": _fmt(d0), "d_final": _fmt(d), "n_grow": str(stages),
        "grow_steps": str(steps_grow), "relax_steps": str(steps_relax), "dt_s": _fmt(dt),
        "gravity_m_s2": _fmt(grav), "damping_kg_s": _fmt(damping),
    }

    work = Path(tempfile.mkdtemp(prefix="emlbdem_fracture_pack_"))
    geometry.write_stl(work)
    _write_data_file(work / "start.data", start, d0, rho, geometry)
    cmd = [liggghts, "-in", str(deck_path("fracture_pack.in")), "-echo", "none",
           "-screen", "screen.txt", "-log", "log.liggghts"]
    for key, value in variables.items():
        cmd += ["-var", key, value]
    proc = _run_child(cmd, work, timeout, stages * steps_grow + steps_relax, progress)
    err = _liggghts_error(work / "screen.txt", work / "log.liggghts")
    if proc.returncode != 0 or err is not None:
        raise RuntimeError(f"LIGGGHTS packing failed (exit {proc.returncode}): "
                           f"{err or proc.stderr[-500:]!s}; log {work / 'log.liggghts'}")
    dump = _read_dump(work / "packed.dump")

    # --- check and measure -------------------------------------------------------------------
    order = np.argsort(dump["id"])
    ids = dump["id"][order].astype(np.int64)
    pos = np.stack([dump["x"], dump["y"], dump["z"]], axis=1)[order]
    vel = np.stack([dump["vx"], dump["vy"], dump["vz"]], axis=1)[order]
    radii = dump["radius"][order]
    dens = dump["mass"][order] / (4.0 / 3.0 * math.pi * radii**3)
    if len(ids) != n:
        raise RuntimeError(f"LIGGGHTS returned {len(ids)} particles, expected {n}; see {work}")
    if not np.allclose(radii, r, rtol=1e-12, atol=0.0):
        raise RuntimeError(f"final radii differ from {r!r}; see {work}")
    if not np.allclose(dens, rho, rtol=1e-12, atol=0.0):
        raise RuntimeError(f"final densities differ from {rho!r}; see {work}")
    pos[:, 0] %= geometry.lx_m
    pos[:, 1] %= geometry.ly_m
    zlo = geometry.lower_wall_z(pos[:, 0], pos[:, 1])
    zhi = geometry.upper_wall_z(pos[:, 0], pos[:, 1])
    outside = np.nonzero((pos[:, 2] <= zlo) | (pos[:, 2] >= zhi))[0]
    if len(outside):
        raise RuntimeError(f"{len(outside)} particle centres left the slot (ids "
                           f"{ids[outside[:5]].tolist()}); see {work}")
    dlo, dhi = wall_distances_m(geometry, pos, reach_m=r)
    cap_h = np.concatenate([np.maximum(r - dlo, 0.0), np.maximum(r - dhi, 0.0)])
    caps = np.pi * cap_h**2 * (3.0 * r - cap_h) / 3.0
    _, _, dist = _min_image_pairs(pos, geometry.lx_m, geometry.ly_m, 2.0 * r)
    lens = np.pi * (2.0 * r - dist) ** 2 * (dist + 4.0 * r) / 12.0  # equal-sphere lens
    nominal = n * v_p / volume
    measured = (n * v_p - caps.sum() - lens.sum()) / volume
    state = PackedState(
        geometry=geometry, ids=ids, positions_m=pos, velocities_m_s=vel, radii_m=radii,
        densities_kg_m3=dens, target_solid_fraction=phi, solid_fraction=float(measured),
        nominal_solid_fraction=float(nominal), max_wall_overlap_m=float(cap_h.max(initial=0.0)),
        max_pair_overlap_m=float(np.max(2.0 * r - dist, initial=0.0)), seed=seed_,
        material=material)
    shutil.rmtree(work, ignore_errors=True)
    if out is not None:
        state.save(out)
    return state

