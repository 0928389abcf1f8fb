"""The CLI skeleton: help, version, info, one-line errors with a non-zero exit."""

import subprocess
import sys

import pytest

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


def _failing(monkeypatch, fn):
    import trumans_vision.cli.info as info

    monkeypatch.setattr(info, "run", fn)


def test_bugs_show_a_traceback_not_a_one_line_error(monkeypatch, capsys):
    """TypeError / KeyError (and a ValueError from inside numpy) are our bugs, not bad input: they
    propagate (Python prints the traceback) instead of being reported as one-line input errors."""
    import numpy as np

    def type_error(args):
        return len(5)

    def key_error(args):
        return {}["frames"]

    def numpy_value_error(args):
        return np.stack([])

    for fn, exc in ((type_error, TypeError), (key_error, KeyError), (numpy_value_error, ValueError)):
        _failing(monkeypatch, fn)
        try:
            main(["info"])
        except exc:
            pass
        else:
            raise AssertionError(f"{exc.__name__} was turned into a one-line error: {capsys.readouterr().err}")


def test_our_input_errors_stay_one_line(monkeypatch, capsys, tmp_path):
    import numpy as np

    from trumans_vision._checks import DataError
    from trumans_vision.sample import make_sample

    def data_error(args):
        raise DataError(f"{tmp_path}/x.npz: key 'pose': expected (N, 72)\nsecond line")

    def our_value_error(args):  # a check in the library raising ValueError
        return make_sample(image=np.zeros((3, 4, 4), np.uint8), K=np.eye(4), world_to_cam=np.eye(4), body=None,
                           dataset="d", sequence="s", frame=0)

    def missing(args):
        return open(tmp_path / "nope.json")

    for fn, want in ((data_error, "x.npz: key 'pose'"), (our_value_error, "sample['K']: expected shape (3, 3)"),
                     (missing, "nope.json")):
        _failing(monkeypatch, fn)
        assert main(["info"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and want in err and err.startswith("trumans-vision info: error: "), err


def test_error_class_decides_not_the_source_line(monkeypatch, capsys, tmp_path):
    """The CLI maps exactly UsageError / DataError / unusable-path errors to one line: a one-line
    ``if ...: raise`` of ours is still one line, a plain ValueError raised by a ``raise`` statement is
    a bug (traceback), and neither needs the source file (the old rule read the raising line)."""
    from trumans_vision._checks import UsageError

    def one_line_if_raise(args):
        if True: raise UsageError("every: expected >= 1, got 0")  # noqa: E701

    def plain_value_error(args):
        raise ValueError("not a checked error")

    _failing(monkeypatch, one_line_if_raise)
    assert main(["info"]) == 2
    assert capsys.readouterr().err == "trumans-vision info: error: every: expected >= 1, got 0\n"
    _failing(monkeypatch, plain_value_error)
    with pytest.raises(ValueError, match="not a checked error"):
        main(["info"])
    import linecache  # noqa: F401  (the rule reads no source: clearing the cache changes nothing)

    linecache.clearcache()
    _failing(monkeypatch, one_line_if_raise)
    assert main(["info"]) == 2


def test_library_checks_raise_typed_errors():
    import numpy as np

    from trumans_vision._checks import DataError, UsageError, check_choice, check_shape

    assert issubclass(UsageError, ValueError) and issubclass(DataError, ValueError)
    with pytest.raises(UsageError):
        check_shape("x", np.zeros((2, 2)), (3, 3))
    with pytest.raises(UsageError):
        check_choice("view", "side", ("follow", "ego"))
