"""Head-on Hertz impacts in an independent engine: PyPI ``lammps`` (GRANULAR package).

Run as a script in a **child process** (``python -m coupling.checks.lammps --json``):
LAMMPS from PyPI and ``libliggghts`` cannot share one process (either load order
crashes), and the PyPI ``lammps`` needs ``libmpi.so.12`` of the PyPI ``mpich`` package
on ``LD_LIBRARY_PATH`` (:func:`child_environment` finds it).  The script prints one
JSON object with the metrics of a sphere-wall and a sphere-sphere impact; the models
are ``pair_style granular`` / ``fix wall/gran granular`` with ``hertz/material ...
damping coeff_restitution``, the LAMMPS counterpart of LIGGGHTS' ``hertz`` model.

The trajectory analysis (:func:`contact_metrics`) is pure NumPy and is shared with the
LIGGGHTS side (:mod:`coupling.checks.dem`), so both engines are measured by one
code path.  This module never imports the LIGGGHTS wrapper.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import math
import os
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from liggghts_inputs import DECK_DIR

#: LAMMPS decks (their variables mirror liggghts_inputs/impact_*.in).
LAMMPS_WALL_DECK = DECK_DIR / "lammps_impact_wall.in"
LAMMPS_PAIR_DECK = DECK_DIR / "lammps_impact_pair.in"


@dataclass(frozen=True)
class ImpactMetrics:
    """What a head-on impact measured.

    Attributes
    ----------
    contact_time_s : float
        Time between the overlap turning positive and back to zero, each instant found
        by linear interpolation between steps, s.
    restitution : float
        Normal separation speed after the impact over the approach speed before it.
    peak_force_n : float
        Largest contact force magnitude sampled at the end of a step, N.
    max_overlap_m : float
        Largest sampled overlap, m.
    approach_speed_m_s : float
        Normal approach speed before contact, m/s.
    """

    contact_time_s: float
    restitution: float
    peak_force_n: float
    max_overlap_m: float
    approach_speed_m_s: float


def contact_metrics(time_s: np.ndarray, overlap_m: np.ndarray, force_n: np.ndarray,
                    normal_speed_m_s: np.ndarray) -> ImpactMetrics:
    """Contact duration, restitution and peak force of one recorded impact.

    Parameters
    ----------
    time_s : ndarray, shape (n,)
        Sample times (end of each step), s; sample 0 is before contact.
    overlap_m : ndarray, shape (n,)
        Overlap delta (> 0 in contact), m.
    force_n : ndarray, shape (n,)
        Contact force magnitude, N.
    normal_speed_m_s : ndarray, shape (n,)
        Relative normal velocity, positive while approaching, m/s.

    Raises
    ------
    ValueError
        Shapes differ, the record starts in contact, or the contact does not end.
    """
    arrays = [np.asarray(a, dtype=float) for a in (time_s, overlap_m, force_n,
                                                    normal_speed_m_s)]
    t, d, f, vn = arrays
    if len({a.shape for a in arrays}) != 1 or t.ndim != 1 or t.size < 3:
        raise ValueError("time, overlap, force and speed must be 1-D of one length >= 3")
    if d[0] > 0.0:
        raise ValueError("the record starts in contact; start with a gap")
    inside = np.flatnonzero(d > 0.0)
    if inside.size == 0:
        raise ValueError("no contact in the record; run longer or reduce the gap")
    i0 = int(inside[0])
    after = np.flatnonzero(d[i0:] <= 0.0)
    if after.size == 0:
        raise ValueError("the contact does not end within the record; run longer")
    i1 = i0 + int(after[0])
    if i1 >= t.size - 1:
        raise ValueError("no sample after separation; run longer")

    def crossing(j: int) -> float:  # zero of delta between samples j-1 and j
        return float(t[j - 1] + (t[j] - t[j - 1]) * (-d[j - 1]) / (d[j] - d[j - 1]))

    return ImpactMetrics(
        contact_time_s=crossing(i1) - crossing(i0),
        restitution=float(-vn[-1] / vn[0]),
        peak_force_n=float(np.max(f)),
        max_overlap_m=float(np.max(d)),
        approach_speed_m_s=float(vn[0]),
    )


def mpich_library_dir() -> Path:
    """Folder holding ``libmpi.so.12`` of the PyPI ``mpich`` package.

    Raises
    ------
    RuntimeError
        ``mpich`` not installed, or its files do not list the library.
    """
    try:
        dist = importlib.metadata.distribution("mpich")
    except importlib.metadata.PackageNotFoundError:
        raise RuntimeError("the PyPI package `mpich` is not installed; install the test "
                           "extras: pip install -e '.[test]'") from None
    for f in dist.files or ():
        if Path(str(f)).name == "libmpi.so.12":
            return Path(dist.locate_file(f)).resolve().parent
    raise RuntimeError("the installed `mpich` package lists no libmpi.so.12")


def child_environment() -> dict[str, str]:
    """Environment for the LAMMPS child: ``LD_LIBRARY_PATH`` gets the mpich folder."""
    env = dict(os.environ)
    libdir = str(mpich_library_dir())
    old = env.get("LD_LIBRARY_PATH", "")
    env["LD_LIBRARY_PATH"] = libdir + (os.pathsep + old if old else "")
    return env


def _run_lammps(deck: Path, variables: dict[str, float], nsteps: int, pair: bool
                ) -> ImpactMetrics:
    from lammps import lammps  # only in the child process

    args = ["-screen", "none", "-log", "none", "-nocite"]
    for name, value in variables.items():
        args += ["-var", name, format(float(value), ".17g")]
    lmp = lammps(cmdargs=args)
    try:
        lmp.file(str(deck))
        lmp.command("run 0")
        dt = float(variables["timestep_s"])
        radius = 0.5 * float(variables["particle_diameter_m"])
        n = nsteps + 1
        t = np.arange(n) * dt
        delta, force, vn = np.empty(n), np.empty(n), np.empty(n)

        def sample(k: int) -> None:
            x = lmp.numpy.extract_atom("x")
            v = lmp.numpy.extract_atom("v")
            f = lmp.numpy.extract_atom("f")
            tag = lmp.numpy.extract_atom("id")
            o = np.argsort(tag[: lmp.get_natoms()])
            x, v, f = x[o], v[o], f[o]
            if pair:
                delta[k] = 2.0 * radius - (x[1, 0] - x[0, 0])
                vn[k] = v[0, 0] - v[1, 0]
                force[k] = abs(f[0, 0])
            else:
                delta[k] = radius - x[0, 2]
                vn[k] = -v[0, 2]
                force[k] = abs(f[0, 2])

        sample(0)
        for k in range(1, n):
            lmp.command("run 1 pre no post no")
            sample(k)
    finally:
        lmp.close()
    return contact_metrics(t, delta, force, vn)


def _run_lammps_oblique(spec: dict) -> list[dict[str, list]]:
    """The oblique impacts of ``spec`` (:func:`coupling.checks.oblique.lammps_oblique`):
    final velocities and angular velocities of every sphere, in id order."""
    from lammps import lammps  # only in the child process

    out = []
    for kind, speed, tangential, damping in spec["impacts"]:
        variables = {**spec["material"], "speed_m_s": speed,
                     "tangential_speed_m_s": tangential,
                     "tangential_damping_ratio": spec["damping_ratio"] if damping else 0.0}
        args = ["-screen", "none", "-log", "none", "-nocite"]
        for name, value in variables.items():
            args += ["-var", name, format(float(value), ".17g")]
        lmp = lammps(cmdargs=args)
        try:
            lmp.file(spec["decks"][kind])
            lmp.command(f"run {int(spec['steps'])}")
            n = lmp.get_natoms()
            order = np.argsort(lmp.numpy.extract_atom("id")[:n])
            out.append({"velocity_m_s": lmp.numpy.extract_atom("v")[:n][order].tolist(),
                        "omega_rad_s": lmp.numpy.extract_atom("omega")[:n][order].tolist()})
        finally:
            lmp.close()
    return out


def main(argv: list[str] | None = None) -> int:
    """Run both LAMMPS impacts; print ``{"wall": {...}, "pair": {...}}`` as JSON.

    Every numeric option is required so that the caller states the exact case.  With
    ``oblique SPEC`` (SPEC a JSON object, :func:`coupling.checks.oblique.lammps_oblique`)
    it runs the oblique impacts instead and prints their final states as a JSON list.
    """
    args = sys.argv[1:] if argv is None else list(argv)
    if args[:1] == ["oblique"]:
        if len(args) != 2:
            raise SystemExit("usage: python -m coupling.checks.lammps oblique SPEC_JSON")
        json.dump(_run_lammps_oblique(json.loads(args[1])), sys.stdout)
        sys.stdout.write("\n")
        return 0
    p = argparse.ArgumentParser(prog="python -m coupling.checks.lammps",
                                description="Head-on Hertz impacts in PyPI LAMMPS (JSON)")
    for name in ("youngs_modulus_pa", "poisson_ratio", "restitution", "particle_diameter_m",
                 "density_kg_m3", "gap_m", "wall_speed_m_s", "pair_speed_m_s", "timestep_s",
                 "box_size_m"):
        p.add_argument("--" + name.replace("_", "-"), type=float, required=True)
    p.add_argument("--nsteps", type=int, required=True)
    p.add_argument("--json", action="store_true", help="print JSON (the only format)")
    a = p.parse_args(args)
    for k, v in vars(a).items():
        if isinstance(v, float) and not math.isfinite(v):
            p.error(f"--{k} must be finite, got {v}")
    if a.nsteps <= 0:
        p.error(f"--nsteps must be > 0, got {a.nsteps}")
    common = {k: getattr(a, k) for k in ("youngs_modulus_pa", "poisson_ratio", "restitution",
                                          "particle_diameter_m", "density_kg_m3", "gap_m",
                                          "timestep_s", "box_size_m")}
    wall = _run_lammps(LAMMPS_WALL_DECK, {**common, "speed_m_s": a.wall_speed_m_s},
                       a.nsteps, pair=False)
    pair = _run_lammps(LAMMPS_PAIR_DECK, {**common, "speed_m_s": a.pair_speed_m_s},
                       a.nsteps, pair=True)
    json.dump({"wall": asdict(wall), "pair": asdict(pair)}, sys.stdout)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
