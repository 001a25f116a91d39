import subprocess
import sys

from coupling import __version__
from coupling.cli import COMMANDS, main


def test_version_prints_package_version():
    out = subprocess.run([sys.executable, "-m", "coupling.cli", "--version"],
                         capture_output=True, text=True, check=True)
    assert out.stdout.strip() == f"emlbdem {__version__}"


def test_unknown_command_is_a_clear_error(capsys):
    try:
        main(["frobnicate"])
    except SystemExit as exc:
        assert exc.code == 2
    err = capsys.readouterr().err
    assert "unknown command 'frobnicate'" in err
    assert "validate" in err


def test_every_listed_command_names_a_module():
    import importlib

    for words, (module, text) in COMMANDS.items():
        assert module.startswith("coupling.") and text, words
        mod = importlib.import_module(module)
        assert callable(mod.add_arguments) and callable(mod.main), words


def test_a_bench_option_that_cannot_work_is_one_line_before_any_work(capsys):
    # 1000 spheres of a/dx = 3 need a cube side > 60 on their cubic lattice: refused by
    # name, exit 2, before the 48^3 arrays or any kernel
    assert main(["bench", "imb", "--size", "48", "--counts", "1000", "--coverage", "0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("emlbdem bench imb: error: 1000 particles of radius 3.0 do not fit")
    assert "Traceback" not in err and "--counts" in err
