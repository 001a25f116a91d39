"""One lattice and one LIGGGHTS instance over 2 MPI ranks (coupling.checks.mpi, mpirun).

The MPI programs run in a child ``mpirun.openmpi -n 2`` job; these tests read the JSON
that rank 0 prints.  They are skipped where the ``mpi`` extra is not installed (no
mpi4py) or Open MPI's launcher is missing; the argument checks at the end run anywhere.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from coupling.checks import child_json
from coupling.parallel import lattice_planes, z_planes

ROOT = Path(__file__).resolve().parent.parent
MPIRUN = Path("/usr/bin/mpirun.openmpi")
HAVE_MPI4PY = importlib.util.find_spec("mpi4py") is not None
try:
    importlib.metadata.distribution("mpich")
    HAVE_MPICH_WHEEL = True
except importlib.metadata.PackageNotFoundError:
    HAVE_MPICH_WHEEL = False

needs_mpi = pytest.mark.skipif(
    not (HAVE_MPI4PY and MPIRUN.is_file()),
    reason="needs mpi4py (the `mpi` extra: pip install '.[mpi]', docs/mpi-design.md) and "
           f"Open MPI's launcher {MPIRUN} (apt-get install openmpi-bin)")


def _mpirun(check: str, tmp_path: Path, ranks: int = 2) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"]
                                     if env.get("PYTHONPATH") else "")
    env["NUMBA_NUM_THREADS"] = "1"  # one core per rank on a small machine
    if os.geteuid() == 0:  # Open MPI refuses root unless told
        env["OMPI_ALLOW_RUN_AS_ROOT"] = "1"
        env["OMPI_ALLOW_RUN_AS_ROOT_CONFIRM"] = "1"
    argv = [str(MPIRUN), "-n", str(ranks), sys.executable, "-m", "coupling.checks.mpi",
            check, "--json", "--log-dir", str(tmp_path)]
    proc = subprocess.run(argv, env=env, cwd=str(ROOT), capture_output=True, text=True,
                          timeout=900, check=False)
    assert proc.returncode == 0, f"{' '.join(argv)} failed:\n{proc.stderr[-4000:]}"
    return child_json(proc.stdout, ' '.join(argv))


@pytest.mark.slow  # mpirun: two processes compiling their kernels
@needs_mpi
def test_two_rank_lattice_equals_the_single_process_solver_bitwise(tmp_path):
    # Own nodes run the single-process code path on the same inputs (lbm.parallel), so
    # the gathered populations must be bitwise those of LBMSolver.
    out = _mpirun("lattice", tmp_path)
    assert out["ranks"] == 2 and out["steps"] == 50
    assert out["max_abs_diff"] == 0.0, out
    _, ny, nx = out["shape_zyx"]
    ranks = out["per_rank"]
    assert [r["bounds"] for r in ranks] == [[0, 10], [10, 20]]
    for r in ranks:  # periodic z: both faces, 5 populations of ny x nx float64 each
        assert r["halo_bytes_sent_per_step"] == 2 * 5 * ny * nx * 8


@pytest.mark.slow  # mpirun: two processes compiling their kernels
@needs_mpi
def test_two_rank_liggghts_follows_the_one_rank_trajectory(tmp_path):
    out = _mpirun("liggghts", tmp_path)
    assert out["ranks"] == 2 and out["grid"] == [1, 1, 2]
    # the sub-domains are the planes of the uniform split, bit for bit
    assert out["planes_match_formula"] and out["planes_m"] == [0.0, 0.01, 0.02]
    assert out["owned_atoms_inside_sub_domain"]
    assert out["initial_positions_equal"]  # same atom ids for the same spheres
    # the run exercised the decomposition: atoms crossed the plane, ghosts existed
    assert out["atoms_changed_rank"] > 0 and out["min_ghost_atoms"] > 0
    assert out["max_travel_m"] > 1e-3
    assert out["grid_one"] == [1, 1, 1]
    assert out["max_omega_rad_s"] > 1.0  # rad/s; zero without frictional contacts
    # 2 ranks sum each atom's contact forces in another order than 1 rank: round-off
    # only, 1e-12 relative in position (the measured difference is in the JSON).
    assert max(out["max_position_rel_diff"]) <= 1e-12, out["max_position_rel_diff"]


@pytest.mark.slow  # mpirun: two processes compiling the coupled kernels
@needs_mpi
def test_two_rank_coupled_run_equals_one_process(tmp_path):
    # coupling.checks.mpi_coupled: two charged spheres straddling the slab plane, six
    # coupled steps on 2 ranks (MpiCoupledSimulation) and in one process.
    out = _mpirun("coupled", tmp_path)
    assert out["ranks"] == 2 and out["steps"] == 6
    assert out["status"] == "completed" and out["status_one"] == "completed"
    assert out["slab_bounds"] == [[0, 12], [12, 24]]  # LIGGGHTS' plane z = 0.6 mm
    # own nodes see the same footprints in the same particle order (lbm.parallel_imb):
    # the populations are bitwise those of one process
    assert out["populations_equal"], out
    # the particles moved, and moved alike: a straddling footprint's force is summed by
    # slab, so it differs from one process by round-off only (1e-16 relative per step;
    # 1e-10 is the bound the 2-rank run is required to meet)
    assert out["max_travel_m"] > 1e-8
    assert out["max_position_rel_diff"] <= 1e-10, out
    for halo in out["halo_bytes_sent_per_step"]:  # one face each, 5 x 24 x 32 float64
        assert halo == 5 * 24 * 32 * 8


def _python(code: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-c", code], env=env, cwd=str(ROOT),
                          capture_output=True, text=True, timeout=120, check=False)


@pytest.mark.skipif(not (HAVE_MPI4PY and HAVE_MPICH_WHEEL),
                    reason="needs mpi4py and PyPI's mpich beside it (the test extra's)")
def test_import_mpi_binds_mpi4py_to_liggghts_open_mpi_and_says_when_too_late():
    # With MPICH in the interpreter's folders, a plain import binds mpi4py to MPICH;
    # import_mpi (LIGGGHTS loaded first) gives Open MPI, and refuses after a plain import.
    ok = _python("from coupling.parallel import import_mpi\n"
                 "print(import_mpi().Get_library_version().splitlines()[0])")
    assert ok.returncode == 0, ok.stderr[-2000:]
    assert ok.stdout.startswith("Open MPI")
    late = _python("from mpi4py import MPI\nfrom coupling.parallel import import_mpi\n"
                   "import_mpi()")
    assert late.returncode != 0
    assert "LIGGGHTS links Open MPI but mpi4py uses 'MPICH" in late.stderr


def test_z_planes_are_liggghts_uniform_split():
    assert z_planes(0.0, 0.02, 2).tolist() == [0.0, 0.01, 0.02]
    p = z_planes(-0.001, 0.02, 3)
    assert p[0] == -0.001 and p[-1] == 0.02
    assert p[1] == -0.001 + 0.021 * (1 * 1.0 / 3)
    with pytest.raises(ValueError, match="zhi_m must be >"):
        z_planes(0.02, 0.0, 2)
    with pytest.raises(ValueError, match="n must be >= 1"):
        z_planes(0.0, 1.0, 0)


def test_lattice_planes_measure_from_the_lattice_low_face():
    got = lattice_planes([0.0, 0.01, 0.02], origin_z_m=0.0, dx_m=0.001)
    assert np.allclose(got, [0.0, 10.0, 20.0], rtol=0, atol=1e-12)  # (z - 0) / dx rounding
    assert lattice_planes([0.002], origin_z_m=0.001, dx_m=0.5e-3).tolist() == [2.0]
    with pytest.raises(ValueError, match="dx_m must be > 0"):
        lattice_planes([0.0], origin_z_m=0.0, dx_m=0.0)


@pytest.mark.skipif(HAVE_MPI4PY, reason="mpi4py is installed: the missing-extra message "
                                        "cannot be seen here")
def test_without_mpi4py_the_mpi_classes_name_the_extra():
    from coupling.liggghts import Liggghts
    from lbm.parallel import MpiLattice

    with pytest.raises(ImportError, match="`mpi` extra"):
        MpiLattice(None, (4, 4, 4), 0.8)
    with pytest.raises(ImportError, match="`mpi` extra"):
        Liggghts(comm=object())


def test_without_mpirun_a_run_stays_one_process_and_imports_no_mpi(monkeypatch):
    for name in ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "OMPI_COMM_WORLD_RANK", "PMI_RANK"):
        monkeypatch.delenv(name, raising=False)
    check = ("import sys\nfrom coupling.driver import CoupledSimulation\n"
             "from coupling.mpi_run import is_root, launched_ranks, simulation_class\n"
             "print(launched_ranks(), is_root(), simulation_class().__name__, "
             "'mpi4py' in sys.modules)")
    alone = _python(check)
    assert alone.returncode == 0, alone.stderr[-2000:]
    assert alone.stdout.split() == ["1", "True", "CoupledSimulation", "False"]
    monkeypatch.setenv("OMPI_COMM_WORLD_SIZE", "2")
    monkeypatch.setenv("OMPI_COMM_WORLD_RANK", "1")
    ranks = _python(check)  # the class is chosen; MPI is imported only when it is built
    assert ranks.returncode == 0, ranks.stderr[-2000:]
    assert ranks.stdout.split() == ["2", "False", "MpiCoupledSimulation", "False"]


def test_a_serial_child_of_a_rank_gets_no_job_variables():
    # the packing and deck-check children (the standalone liggghts binary) run MPI_Init:
    # started with mpirun's variables they fail to join the parent's job ("MPI_Init on a
    # NULL communicator"), so a packing scene could not run over MPI
    from coupling.deck_check import serial_environment

    rank = {"OMPI_COMM_WORLD_SIZE": "2", "OMPI_COMM_WORLD_RANK": "0", "OMPI_MCA_ess": "pmi",
            "OMPI_FIRST_RANKS": "0", "PMIX_RANK": "0", "PMIX_SERVER_URI2": "x",
            "OMPI_ALLOW_RUN_AS_ROOT": "1", "PATH": "/usr/bin"}
    assert serial_environment(rank) == {"OMPI_ALLOW_RUN_AS_ROOT": "1", "PATH": "/usr/bin"}
    alone = {"OMPI_MCA_btl": "self", "PATH": "/usr/bin"}  # a user's setting, no mpirun
    assert serial_environment(alone) == alone
