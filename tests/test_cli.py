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
