"""Warnings of this package print as one line (category: message), other libraries' keep Python's format
unless the CLI owns the process."""

import warnings

import pytest

import trumans_vision  # noqa: F401  (installs the format)
from trumans_vision.body import MannequinWarning
from trumans_vision.warning_format import TrumansVisionWarning, install, install_for_cli, one_line_warnings


def _shown(category, message="two\nlines") -> str:
    """What Python prints for a warning raised here (showwarning prints formatwarning's text)."""
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        warnings.warn(message, category, stacklevel=1)
    w = rec[0]
    return warnings.formatwarning(w.message, w.category, w.filename, w.lineno, None)


@pytest.fixture
def restore_format():
    saved = warnings.formatwarning
    yield
    warnings.formatwarning = saved


def test_our_warnings_are_one_line_others_keep_their_source_line(restore_format):
    install()
    assert issubclass(MannequinWarning, TrumansVisionWarning)
    assert _shown(MannequinWarning, "results are on mannequins") == "MannequinWarning: results are on mannequins\n"
    assert _shown(TrumansVisionWarning) == "TrumansVisionWarning: two lines\n"
    other = _shown(UserWarning, "from torch")
    assert "test_warning_format.py" in other and "UserWarning: from torch" in other and "warnings.warn(" in other


def test_the_cli_formats_every_warning_on_one_line(restore_format):
    before = warnings.formatwarning
    with one_line_warnings():
        install_for_cli()  # idempotent
        assert _shown(UserWarning, "This DataLoader will create 8 worker processes") == \
            "UserWarning: This DataLoader will create 8 worker processes\n"
        assert _shown(MannequinWarning, "m") == "MannequinWarning: m\n"
    assert warnings.formatwarning is before  # an in-process CLI call leaves the format as it was


def test_an_in_process_cli_command_restores_the_format(restore_format, capsys):
    from trumans_vision.cli import main

    install()
    before = warnings.formatwarning
    assert main(["info", "/nonexistent_release_folder"]) == 2
    assert warnings.formatwarning is before
