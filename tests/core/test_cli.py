"""The CLI skeleton: help, version, info, one-line errors with a non-zero exit."""

import subprocess
import sys

from trumans_vision import __version__
from trumans_vision.cli import main


def _run(*args):
    return subprocess.run([sys.executable, "-m", "trumans_vision", *args], capture_output=True, text=True,
                          timeout=120)


def test_help_and_version():
    r = _run("--help")
    assert r.returncode == 0 and "trumans-vision" in r.stdout and "info" in r.stdout
    r = _run("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"trumans-vision {__version__}"


def test_info_without_root(capsys):
    assert main(["info"]) == 0
    assert "torch" in capsys.readouterr().out


def test_bad_input_is_one_line_and_nonzero(tmp_path):
    r = _run("info", str(tmp_path / "no-such-release"))
    assert r.returncode != 0
    lines = [ln for ln in r.stderr.strip().splitlines() if ln]
    assert len(lines) == 1 and "no-such-release" in lines[0] and "Traceback" not in r.stderr


def test_unknown_command_exits_nonzero():
    assert _run("frobnicate").returncode != 0
