"""Warnings of this package print as one line: ``MannequinWarning: no licensed SMPL-X/SMPL files ...``.

Python's default format adds the file, line number and the *source line* of the call site
(``bm = BodyModel("smplx", gender="male")``), which tells a user nothing. :func:`install` (run when
``trumans_vision`` is imported) wraps ``warnings.formatwarning`` so that categories derived from
:class:`TrumansVisionWarning` print ``<Category>: <message>`` on one line; every other category keeps
the format it had. A command of the command line (``trumans-vision ...``) also formats the warnings
of other libraries on one line while it runs (:func:`one_line_warnings`; ``--debug`` keeps Python's).
Filtering (``warnings.filterwarnings``, ``-W``) is unchanged.
"""

from __future__ import annotations

import contextlib
import warnings

__all__ = ["TrumansVisionWarning", "format_warning", "install", "install_for_cli", "one_line_warnings"]


class TrumansVisionWarning(UserWarning):
    """Base class of this package's warnings (printed as one line, see the module docstring)."""


def format_warning(message, category, filename, lineno, line=None) -> str:
    """``"<Category>: <message>\\n"``, the message's lines joined: one line, no source line."""
    text = " ".join(str(message).split("\n"))
    return f"{category.__name__}: {text}\n"


def _wrap(previous, everything: bool):
    def formatwarning(message, category, filename, lineno, line=None):
        if everything or (isinstance(category, type) and issubclass(category, TrumansVisionWarning)):
            return format_warning(message, category, filename, lineno, line)
        return previous(message, category, filename, lineno, line)

    formatwarning._trumans_vision = "cli" if everything else "package"
    formatwarning._previous = previous
    return formatwarning


def install() -> None:
    """One-line format for :class:`TrumansVisionWarning` categories (idempotent)."""
    if getattr(warnings.formatwarning, "_trumans_vision", None) is None:
        warnings.formatwarning = _wrap(warnings.formatwarning, everything=False)


def install_for_cli() -> None:
    """One-line format for every warning category (the CLI's process; idempotent)."""
    current = warnings.formatwarning
    tag = getattr(current, "_trumans_vision", None)
    if tag == "cli":
        return
    previous = current._previous if tag == "package" else current
    warnings.formatwarning = _wrap(previous, everything=True)


@contextlib.contextmanager
def one_line_warnings():
    """Every category on one line inside the block (what a ``trumans-vision`` command runs in); the
    format before it is restored after, so an in-process call leaves no trace."""
    saved = warnings.formatwarning
    install_for_cli()
    try:
        yield
    finally:
        warnings.formatwarning = saved
