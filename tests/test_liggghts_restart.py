"""LIGGGHTS restart files continue a run bit for bit (coupling/liggghts/restart.py), and a
LIGGGHTS ERROR that ends the process is shown on stderr (the engine's exit handler)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np

from coupling.checks import dem as dv
from coupling.liggghts import BOX_WALLS, Liggghts
from coupling.liggghts.restart import restart_variables

REPO = Path(__file__).resolve().parents[1]
CHUNK = 50
N_CHUNKS = 40
#: 75 spheres of d = 0.6 mm on a 5 x 5 x 3 grid 0.1 mm apart, falling at 2000 m/s^2 in a
#: 4 mm box: by chunk 20 (2 ms) the bottom layer lies on the floor and the layers touch.
GRID = [(0.0005 + 0.0007 * i + 1e-5 * k, 0.0005 + 0.0007 * j, 0.0004 + 0.0007 * k)
        for i in range(5) for j in range(5) for k in range(3)]
VARIABLES = {"box_size_m": 0.004, "youngs_modulus_pa": 5e6, "timestep_s": 2e-6,
             "gravity_m_s2": 2000.0, "skin_m": 1e-4}


def _forces(n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(1)
    return [(rng.normal(size=(n, 3)) * 1e-6, rng.normal(size=(n, 3)) * 1e-12)
            for _ in range(N_CHUNKS)]


def _open(log: Path, restart: Path | None = None) -> Liggghts:
    dem = Liggghts(log_path=log)
    variables = dict(VARIABLES)
    if restart is not None:
        variables.update(restart_variables(restart)[0])
    dem.file(dv.BOX_DECK, variables)
    dem.declare_walls(plane=BOX_WALLS, chunk_steps=CHUNK)
    if restart is None:
        for x, y, z in GRID:
            dem.add_sphere(x, y, z, 6e-4, 2500.0)
    return dem


def _chunk(dem: Liggghts, force: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, ...]:
    dem.set_external(*force)
    dem.run(CHUNK, walls="mean")
    walls = np.array([dem.wall_force_mean(w) for w in dem.walls])
    return dem.positions_by_id(), dem.velocities_by_id(), dem.omega_by_id(), walls


def _equal(a: list, b: list) -> bool:
    return all(np.array_equal(x, y) for ra, rb in zip(a, b, strict=True)
               for x, y in zip(ra, rb, strict=True))


def test_restart_continues_bit_for_bit_with_contacts(tmp_path):
    """Write a restart at chunk 20 while particles touch each other and the floor, go on;
    a new instance read from the file, given the force state write_restart returned,
    makes the same 20 chunks bit for bit (positions, velocities, spins, wall forces).
    The control, a new instance with the same positions, velocities and spins but no
    restart file (no contact history, no force state), does not: the check can fail."""
    forces = _forces(len(GRID))
    path = tmp_path / "state.restart"
    with _open(tmp_path / "b.log") as b:
        for c in range(20):
            _chunk(b, forces[c])
        state = b.write_restart(path)
        pos = b.positions_by_id()
        gaps = np.linalg.norm(pos[:, None] - pos[None], axis=2) + np.eye(len(GRID))
        assert (gaps < 6e-4).sum() // 2 >= 10  # pairs in contact at the restart
        assert (pos[:, 2] < 3e-4).sum() >= 10  # spheres pressed into the floor
        x0, v0, w0 = pos, b.velocities_by_id(), b.omega_by_id()
        after_b = [_chunk(b, forces[c]) for c in range(20, N_CHUNKS)]
    assert set(state) == {"f", "torque", "dragforce", "hdtorque", "wall_mean_period",
                          "wall_trace"}
    assert int(state["wall_mean_period"]) == CHUNK and int(state["wall_trace"]) == 0
    with _open(tmp_path / "c.log", restart=path) as c:
        assert c.ntimestep == 20 * CHUNK and c.natoms == len(GRID)
        c.resume_forces(state)
        after_c = [_chunk(c, forces[k]) for k in range(20, N_CHUNKS)]
    assert _equal(after_b, after_c)
    with Liggghts(log_path=tmp_path / "d.log") as d:
        d.file(dv.BOX_DECK, VARIABLES)
        for i, (x, y, z) in enumerate(x0):  # add_sphere refuses spheres in the floor
            d.command(f"create_atoms 1 single {x:.17g} {y:.17g} {z:.17g} units box")
            d.command(f"set atom {i + 1} diameter 6e-4 density 2500.0")
        d.command(f"reset_timestep {20 * CHUNK}")  # before the wall averaging fix exists
        d.declare_walls(plane=BOX_WALLS, chunk_steps=CHUNK)
        idx = d.index_of_id(np.arange(1, len(GRID) + 1))
        d.velocities[idx] = v0
        d.omega[idx] = w0
        after_d = [_chunk(d, forces[k]) for k in range(20, N_CHUNKS)]
    assert not _equal(after_b, after_d)


def test_liggghts_error_line_reaches_stderr(tmp_path):
    """A LIGGGHTS ERROR ends the process through exit(1); its line, which LIGGGHTS wrote
    only to the log, is printed on stderr by the engine's exit handler."""
    log = tmp_path / "dead.log"
    script = textwrap.dedent(f"""
        from coupling.liggghts import Liggghts
        dem = Liggghts(log_path={str(log)!r})
        dem.command("fix broken all no_such_fix_style")
        print("still alive")
    """)
    env = dict(os.environ, PYTHONPATH=str(REPO))
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         env=env, timeout=300, check=False)
    assert res.returncode == 1
    assert "still alive" not in res.stdout
    lines = [ln for ln in res.stderr.splitlines() if "LIGGGHTS ended the process" in ln]
    assert len(lines) == 1, res.stderr[-2000:]
    text = log.read_bytes().decode(errors="replace")  # junk bytes may follow the ERROR
    logged = [ln.strip() for ln in text.splitlines() if ln.startswith("ERROR")]
    assert len(logged) == 1 and logged[0] in lines[0] and str(log) in lines[0]
    assert "Fix command before simulation box is defined" in logged[0]
