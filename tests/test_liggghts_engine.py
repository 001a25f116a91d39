"""The in-process LIGGGHTS engine (coupling/liggghts/) and the deck check.

Physics checks of contacts live in tests/validation/test_dem_contacts.py; here: the
exact external impulse, per-atom views and id order, wall readout mechanics, and bad
input turned into Python exceptions with the process alive afterwards.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from coupling.checks import dem as dv
from coupling.deck_check import LiggghtsDeckError, check_deck, format_variables
from coupling.liggghts import (
    BOX_WALLS,
    LIBRARY_ENV,
    Liggghts,
    LiggghtsNotFoundError,
)

BOX = dv.BOX_DECK


@pytest.fixture
def box():
    with Liggghts() as dem:
        dem.file(BOX, {"timestep_s": 1.0e-6})
        yield dem


def test_impulse_cases_exact():
    # dv = sum F dt / m and d omega = sum T dt / I over 50 chunks of 20 steps with a
    # force that changes every chunk: exact up to rounding (measured ~1e-14), so
    # 1e-10 (dv.TOL_IMPULSE) catches any lost half step (which would be ~1e-2).
    cases = dv.impulse_cases(nchunks=50, chunk_steps=20)
    assert cases[0]["rel_error"] < 1e-10 and cases[1]["rel_error"] < 1e-10, cases
    # the untouched second sphere: exactly zero velocity, spin and displacement
    assert cases[2]["measured"] == 0.0


def test_constant_force_over_chunks_matches_single_run(box):
    # The same constant force applied once and re-applied before every chunk must
    # give the same bits: set_external adds only F_new - F_old = 0.
    box.add_sphere(0.005, 0.005, 0.005, 1e-3, 2500.0)
    force, torque = np.array([[1e-6, 0.0, 0.0]]), np.array([[0.0, 1e-11, 0.0]])
    box.set_external(force, torque)
    box.run(200)
    v_once = box.velocities_by_id().copy()
    with Liggghts() as other:
        other.file(BOX, {"timestep_s": 1.0e-6})
        other.add_sphere(0.005, 0.005, 0.005, 1e-3, 2500.0)
        for _ in range(10):
            other.set_external(force, torque)
            other.run(20)
        assert np.array_equal(other.velocities_by_id(), v_once)
    m = box.rmass_by_id()[0]
    # exact impulse F N dt / m (relative 1e-12: a few roundings of 200 additions)
    assert v_once[0, 0] == pytest.approx(1e-6 * 200 * 1e-6 / m, rel=1e-12)


def test_views_by_id_and_external_readback(box):
    a = box.add_sphere(0.007, 0.005, 0.005, 1e-3, 2500.0)
    b = box.add_sphere(0.003, 0.005, 0.005, 2e-3, 1000.0)
    assert (a, b) == (1, 2)
    assert box.natoms == 2 and box.positions.shape == (2, 3) and box.radius.shape == (2,)
    np.testing.assert_array_equal(box.sorted_ids, [1, 2])
    np.testing.assert_array_equal(box.positions_by_id()[:, 0], [0.007, 0.003])
    np.testing.assert_allclose(box.rmass_by_id(), [np.pi / 6 * 1e-9 * 2500,
                                                   np.pi / 6 * 8e-9 * 1000], rtol=1e-15)
    box.set_velocity(2, (0.1, 0.0, 0.0))
    assert box.velocities_by_id()[1, 0] == 0.1
    f = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]) * 1e-9
    box.set_external(f, -f)
    got_f, got_t = box.external_by_id()
    np.testing.assert_array_equal(got_f, f)
    np.testing.assert_array_equal(got_t, -f)
    box.run(5)
    assert box.ntimestep == 5 and box.time == pytest.approx(5e-6, rel=1e-15)
    box.timestep = 2e-6
    assert box.timestep == 2e-6


def test_views_follow_insertion_into_a_large_system():
    # 25^3 = 15625 lattice spheres, then one insertion: the views are re-validated
    # (pointer and nlocal) and rebuilt with the new row count; if the insertion
    # reallocated the arrays (nmax exceeded) the new views point at the new buffers.
    with Liggghts() as dem:
        dem.file(BOX, {"lattice_spacing_m": 0.00032, "particle_diameter_m": 0.0002})
        assert dem.natoms == 15625 and dem.positions.shape == (15625, 3)
        new = dem.add_sphere(0.0005, 0.0005, 0.0005, 0.0002, 2500.0)
        assert new == 15626 and dem.positions.shape == (15626, 3)
        np.testing.assert_array_equal(dem.positions_by_id()[-1], [0.0005, 0.0005, 0.0005])
        assert dem.radius_by_id()[-1] == 0.0001
        dem.run(2)
        np.testing.assert_array_equal(dem.positions_by_id()[-1], [0.0005, 0.0005, 0.0005])


def test_wall_trace_is_impulse_consistent():
    # A sphere bounces off the floor of box.in: sum(trace) dt equals minus the sphere's
    # momentum change exactly for velocity Verlet when the force is zero at both ends
    # (v_N - v_0 = dt/m sum_k F_k).  Rounding of ~1e4 additions: relative 1e-11.
    with Liggghts() as dem:
        dem.file(BOX, {"timestep_s": 1.0e-7})
        dem.add_sphere(0.005, 0.005, 0.0015, 2e-3, 2500.0)
        dem.set_velocity(1, (0.0, 0.0, -1.0))
        dem.declare_walls(plane=BOX_WALLS)
        m = dem.rmass_by_id()[0]
        dem.run(9000, walls="trace")
        trace = dem.wall_force_trace("zlo")
        assert trace.shape == (9000, 3)
        np.testing.assert_allclose(dem.wall_force_mean("zlo"), trace.mean(axis=0), rtol=1e-15)
        assert trace[0, 2] == 0.0 and trace[-1, 2] == 0.0  # before and after contact
        assert trace[:, 2].min() < 0.0  # the sphere pushes the floor down (-z)
        dp = m * (dem.velocities_by_id()[0, 2] - (-1.0))
        assert trace[:, 2].sum() * 1e-7 == pytest.approx(-dp, rel=1e-11)
        assert not np.any(dem.wall_force_trace("zhi"))
        np.testing.assert_array_equal(dem.wall_force("zlo"), trace[-1])


def _step_by_step_means(dem, chunks, names):
    """The reference sampling: ``run 1`` at a time, the instantaneous wall force after each."""
    out = []
    for n in chunks:
        trace = np.empty((n, len(names), 3))
        for k in range(n):
            dem.run(1, walls="off")
            trace[k] = [dem.wall_force(w) for w in names]
        out.append(trace.mean(axis=0))
    return out


def _impact(dem):
    dem.file(BOX, {"timestep_s": 1.0e-7})
    dem.add_sphere(0.005, 0.005, 0.0015, 2e-3, 2500.0)
    dem.set_velocity(1, (0.3, 0.0, -1.0))  # oblique: friction loads x as well
    dem.declare_walls(plane=BOX_WALLS)


# Rounding of the two means: LIGGGHTS sums a chunk of n single-signed values in order
# (relative error <= n u = 1e3 * 1.1e-16 ~ 1e-13 for n <= 1000), numpy sums pairwise;
# 1e-12 leaves a margin of ten and is still ~1e10 below any lost or extra step.
RTOL_MEAN = 1e-12


@pytest.mark.parametrize("offset", [0, 200])
def test_chunk_means_equal_step_by_step_means_plane_walls(offset):
    # An oblique bounce off the floor (contact ~2000 steps at dt 1e-7 s), sampled in
    # chunks whose length changes (fix ave/time re-created) and, with offset 200, that
    # start off a multiple of their length (period gcd(t0, n) < n, several readouts).
    chunks = [1000, 1000, 500, 500, 1000, 300, 1000]
    with Liggghts() as chunked, Liggghts() as stepwise:
        _impact(chunked)
        _impact(stepwise)
        for dem in (chunked, stepwise):
            if offset:
                dem.run(offset, walls="off")
        means = []
        for n in chunks:
            chunked.run(n, walls="mean")
            means.append(np.array([chunked.wall_force_mean(w) for w in BOX_WALLS]))
        ref = _step_by_step_means(stepwise, chunks, BOX_WALLS)
        # the sampling fixes do not perturb the dynamics: same bits
        np.testing.assert_array_equal(chunked.positions_by_id(), stepwise.positions_by_id())
        np.testing.assert_array_equal(chunked.velocities_by_id(), stepwise.velocities_by_id())
    floor = np.array([m[4] for m in means])
    assert floor[:, 2].min() < 0.0 and np.any(floor[:, 0] != 0.0)  # loaded in z and x
    for got, want in zip(means, ref, strict=True):
        np.testing.assert_allclose(got, want, rtol=RTOL_MEAN, atol=0.0)


def test_chunk_means_equal_step_by_step_means_mesh_walls(tmp_path):
    # Two STL plates; sphere 1 falls onto the lower one, sphere 2 is pushed against the
    # upper one by an injected force and comes to rest there (impact, then resting).
    dv.write_square_stl(tmp_path / "lower.stl", 0.002, 0.0005, 0.0095, "lower")
    dv.write_square_stl(tmp_path / "upper.stl", 0.008, 0.0005, 0.0095, "upper")
    # Lengths that the first period (250, from chunk_steps) divides: no re-creation, so
    # no setup after step 0 (a setup during a contact re-evaluates the contact forces
    # and is not bitwise neutral; it is not what this test compares).
    push = np.array([[0.0, 0.0, -1.0e-3], [0.0, 0.0, 2.0e-3]])
    chunks = [250, 250, 500, 1000, 750]

    def build(dem):
        dem.file(dv.MESH_DECK, {"lower_stl": tmp_path / "lower.stl",
                                "upper_stl": tmp_path / "upper.stl",
                                "restitution": 0.3, "timestep_s": 1.0e-6})
        dem.add_sphere(0.003, 0.005, 0.0032, 2e-3, 2500.0)
        dem.add_sphere(0.007, 0.005, 0.0069, 2e-3, 2500.0)
        dem.set_velocity(1, (0.0, 0.0, -0.2))
        dem.declare_walls(mesh=["lower", "upper"], chunk_steps=250)
        dem.set_external(push, np.zeros((2, 3)))

    with Liggghts() as chunked, Liggghts() as stepwise:
        build(chunked)
        build(stepwise)
        means = []
        for n in chunks:
            chunked.run(n, walls="mean")
            means.append(np.array([chunked.wall_force_mean(w) for w in ("lower", "upper")]))
        ref = _step_by_step_means(stepwise, chunks, ("lower", "upper"))
        np.testing.assert_array_equal(chunked.velocities_by_id(), stepwise.velocities_by_id())
    lower_z = [m[0, 2] for m in means]
    assert lower_z[0] == 0.0 and min(lower_z) < 0.0  # free fall, then the impact
    assert means[-1][1, 2] > 0.0  # the upper plate carries the pushed sphere
    for got, want in zip(means, ref, strict=True):
        np.testing.assert_allclose(got, want, rtol=RTOL_MEAN, atol=0.0)


def test_exact_impulse_with_wall_sampling(box):
    # A free sphere under a force that changes every chunk, while walls are sampled and
    # the ave/time fix is re-created (chunk length changes, each one a setup): the
    # impulse is still exactly sum F n dt (relative 1e-12: rounding of a few additions).
    box.add_sphere(0.005, 0.005, 0.005, 1e-3, 2500.0)
    box.declare_walls(plane=BOX_WALLS)
    m = box.rmass_by_id()[0]
    impulse = np.zeros(3)
    rng = np.random.default_rng(7)
    for k, n in enumerate([20, 20, 30, 10, 20, 50, 7, 20]):
        force = rng.normal(size=(1, 3)) * 1e-7
        box.set_external(force, np.zeros((1, 3)))
        box.run(n, walls="trace" if k == 5 else "mean")
        impulse += force[0] * n * 1e-6
        assert not np.any(box.wall_force_mean("zlo"))  # no contact
    np.testing.assert_allclose(box.velocities_by_id()[0], impulse / m, rtol=1e-12)


def test_trace_and_mean_modes_switch(box):
    # trace -> mean -> off -> trace: each mode reports only its own run.
    box.add_sphere(0.005, 0.005, 0.0006, 1e-3, 2500.0)
    box.set_gravity((0.0, 0.0, -9.81))
    box.declare_walls(plane=["zlo"])
    box.run(50, walls="trace")
    first = box.wall_force_trace("zlo")
    assert first.shape == (50, 3)
    box.run(40, walls="mean")
    with pytest.raises(RuntimeError, match="no wall trace"):
        box.wall_force_trace("zlo")
    box.run(10, walls="off")
    with pytest.raises(RuntimeError, match="no wall samples"):
        box.wall_force_mean("zlo")
    box.run(30, walls="trace")
    second = box.wall_force_trace("zlo")
    assert second.shape == (30, 3)
    np.testing.assert_allclose(box.wall_force_mean("zlo"), second.mean(axis=0), rtol=1e-15)
    np.testing.assert_array_equal(box.wall_force("zlo"), second[-1])


def test_cuboid_box():
    # box_x_m, box_y_m, box_z_m override the cube edge box_size_m per axis; the walls
    # xhi, yhi, zhi sit at those lengths.
    with Liggghts() as dem:
        dem.file(BOX, {"box_x_m": 0.02, "box_y_m": 0.01, "box_z_m": 0.005,
                       "timestep_s": 1.0e-7})
        np.testing.assert_array_equal(dem.box, [[0.0, 0.02], [0.0, 0.01], [0.0, 0.005]])
        dem.add_sphere(0.0188, 0.005, 0.0025, 2e-3, 2500.0)  # outside a 0.01 m cube
        dem.set_velocity(1, (1.0, 0.0, 0.0))
        dem.declare_walls(plane=BOX_WALLS)
        dem.run(6000, walls="mean")  # 0.2 mm gap at 1 m/s: contact from step ~2000
        assert dem.wall_force_mean("xhi")[0] > 0.0  # pushed towards +x
        assert not np.any(dem.wall_force_mean("xlo"))
        assert dem.velocities_by_id()[0, 0] < 0.0  # bounced back
    with Liggghts() as dem:
        dem.file(BOX, {"box_size_m": 0.004, "box_z_m": 0.006})
        np.testing.assert_array_equal(dem.box, [[0.0, 0.004], [0.0, 0.004], [0.0, 0.006]])
    check_deck(BOX, {"box_x_m": 0.02, "box_y_m": 0.01, "box_z_m": 0.005,
                     "lattice_spacing_m": 0.003})


# ---------------------------------------------------------------- bad input
def test_missing_library_message(monkeypatch):
    monkeypatch.setenv(LIBRARY_ENV, "/nonexistent/libliggghts.so.3")
    with pytest.raises(LiggghtsNotFoundError) as err:
        Liggghts()
    assert "apt-get install liggghts libliggghts-dev" in str(err.value)
    assert LIBRARY_ENV in str(err.value)
    assert isinstance(err.value, RuntimeError)


def test_wrong_wall_name_lists_known_walls(box):
    box.declare_walls(plane=["zlo", "zhi"])
    with pytest.raises(KeyError, match=r"'zlo', 'zhi'"):
        box.wall_force("floor")
    with pytest.raises(ValueError, match="no per-atom force_floor"):
        box.declare_walls(plane=["floor"])
    with pytest.raises(ValueError, match="mesh wall 'zlo'"):
        box.declare_walls(mesh=["zlo"])
    with pytest.raises(RuntimeError, match="no wall samples"):
        box.wall_force_mean("zlo")
    with pytest.raises(ValueError, match="chunk_steps must be in"):
        box.declare_walls(plane=["zlo"], chunk_steps=0)
    with pytest.raises(TypeError, match="chunk_steps must be an int"):
        box.declare_walls(plane=["zlo"], chunk_steps=2.0)
    box.add_sphere(0.005, 0.005, 0.005, 1e-3, 2500.0)
    box.run(3)  # alive


def test_bad_particle_and_run_arguments(box):
    with pytest.raises(ValueError, match="diameter_m"):
        box.add_sphere(0.005, 0.005, 0.005, -1e-3, 2500.0)
    with pytest.raises(ValueError, match="density_kg_m3"):
        box.add_sphere(0.005, 0.005, 0.005, 1e-3, 0.0)
    with pytest.raises(ValueError, match="not inside the box"):
        box.add_sphere(0.0002, 0.005, 0.005, 1e-3, 2500.0)
    with pytest.raises(ValueError, match="type must be"):
        box.add_sphere(0.005, 0.005, 0.005, 1e-3, 2500.0, type=3)
    with pytest.raises(TypeError):
        box.add_sphere("a", 0.005, 0.005, 1e-3, 2500.0)
    box.add_sphere(0.005, 0.005, 0.005, 1e-3, 2500.0)
    with pytest.raises(ValueError, match=r"nsteps must be in 1\.\.2147483647"):
        box.run(0)
    with pytest.raises(ValueError, match="nsteps must be in"):
        box.run(2**31)
    with pytest.raises(TypeError, match="nsteps must be an int"):
        box.run(2.5)
    with pytest.raises(ValueError, match="walls must be one of"):
        box.run(1, walls="all")
    with pytest.raises(ValueError, match="timestep"):
        box.timestep = -1e-6
    with pytest.raises(ValueError, match="use Liggghts.run"):
        box.command("run 10")
    with pytest.raises(ValueError, match="one non-empty line"):
        box.command("units si\nrun 1")
    with pytest.raises(ValueError, match=r"shape \(natoms, 3\) = \(1, 3\)"):
        box.set_external(np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(KeyError, match="no atom with id"):
        box.set_velocity(7, (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="velocity_m_s"):
        box.set_velocity(1, (0.0, np.nan, 0.0))
    box.run(2)
    assert box.ntimestep == 2


def test_bad_variables_and_decks(box, tmp_path):
    with pytest.raises(ValueError, match="one word"):
        box.file(BOX, {"friction": "0.5 0.6"})
    with pytest.raises(ValueError, match="finite"):
        box.file(BOX, {"friction": float("inf")})
    with pytest.raises(TypeError, match="booleans"):
        format_variables({"x": True})
    with pytest.raises(ValueError, match="reserved"):
        format_variables({"emlbdem_deck": "a"})
    with pytest.raises(FileNotFoundError):
        box.file(tmp_path / "missing.in")
    assert format_variables({"a": 0.1, "b": 3})["a"] == "0.10000000000000001"


def test_close_is_idempotent():
    dem = Liggghts()
    log = dem.log_path
    assert log.exists()
    dem.close()
    dem.close()
    assert dem.closed and not log.exists()
    with pytest.raises(RuntimeError, match="closed"):
        dem.natoms  # noqa: B018


def test_check_deck_turns_error_into_exception(tmp_path):
    check_deck(BOX, {"gravity_m_s2": 9.81, "lattice_spacing_m": 0.003})  # a good deck
    bad = tmp_path / "bad.in"
    bad.write_text(Path(BOX).read_text() + "fix broken all wall/gran model nosuchmodel\n")
    with pytest.raises(LiggghtsDeckError) as err:
        check_deck(bad, {"timestep_s": 1e-6})
    message = str(err.value)
    assert message.startswith("ERROR") and str(err.value.log_path) in message
    assert err.value.log_path.exists()
    # a mesh outside the box is only found at setup: check_deck runs `run 0`
    dv.write_square_stl(tmp_path / "lower.stl", 0.002, 0.0005, 0.0095, "lower")
    dv.write_square_stl(tmp_path / "upper.stl", 0.02, 0.0005, 0.0095, "upper")
    with pytest.raises(LiggghtsDeckError, match="ERROR"):
        check_deck(dv.MESH_DECK, {"lower_stl": tmp_path / "lower.stl",
                                  "upper_stl": tmp_path / "upper.stl"})
    with pytest.raises(ValueError, match="run_steps"):
        check_deck(BOX, run_steps=-1)
    # this process is alive and LIGGGHTS still works in it
    with Liggghts() as dem:
        dem.file(BOX)
        dem.add_sphere(0.005, 0.005, 0.005, 1e-3, 2500.0)
        dem.run(10)
        assert dem.ntimestep == 10


def test_cli_table_and_options():
    import argparse

    parser = argparse.ArgumentParser()
    dv.add_arguments(parser)
    args = parser.parse_args(["--json", "--no-lammps"])
    assert args.json and args.no_lammps
    with pytest.raises(SystemExit):
        parser.parse_args(["--bogus"])
    table = dv._table([dv._case("x", 1.0, 1.0, 0.1), dv._case("y", 2.0, 1.0, 0.1)])
    assert "yes" in table.splitlines()[2] and table.splitlines()[3].endswith("NO")


def test_neighbor_skin_changes_no_contact(tmp_path):
    # coupling.scene.neighbor_skin_m picks the skin for speed only: with `neigh_modify
    # delay 0` LIGGGHTS rebuilds as soon as a particle has moved skin / 2, so the skin
    # must not change a trajectory.  27 spheres with random velocities between two STL
    # plates collide with each other and the plates for 4000 steps (moving ~2 mm, up to
    # 100 rebuilds at the smallest skin); the states must agree bitwise.
    dv.write_square_stl(tmp_path / "lower.stl", 0.002, 0.0005, 0.0095, "lower")
    dv.write_square_stl(tmp_path / "upper.stl", 0.008, 0.0005, 0.0095, "upper")
    v0 = np.random.default_rng(3).uniform(-0.5, 0.5, (27, 3))
    states = []
    for skin in (5e-4, 1e-4, 2e-5):  # d / 2.8, d / 14, d / 70 for d = 1.4 mm
        with Liggghts() as dem:
            dem.file(dv.MESH_DECK, {"lower_stl": tmp_path / "lower.stl",
                                    "upper_stl": tmp_path / "upper.stl",
                                    "restitution": 0.5, "timestep_s": 1.0e-6,
                                    "skin_m": skin})
            g = (0.003, 0.005, 0.007)
            for k, (x, y, z) in enumerate((x, y, z) for x in g for y in g
                                          for z in (0.0035, 0.005, 0.0065)):
                dem.add_sphere(x, y, z, 1.4e-3, 2500.0)
                dem.set_velocity(k + 1, v0[k])
            dem.declare_walls(mesh=["lower", "upper"], chunk_steps=100)
            wall_hits = 0
            for _ in range(40):
                dem.run(100, walls="mean")
                wall_hits += any(np.any(dem.wall_force_mean(w)) for w in dem.walls)
            states.append((dem.positions_by_id(), dem.velocities_by_id(), dem.omega_by_id()))
    assert wall_hits > 0  # the plates were hit
    assert np.abs(states[0][1] - v0).max() > 0.1  # and the spheres collided
    for other in states[1:]:
        for a, b in zip(states[0], other, strict=True):
            np.testing.assert_array_equal(a, b)
