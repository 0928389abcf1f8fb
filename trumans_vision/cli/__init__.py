"""The ``trumans-vision`` command line: a thin layer of typed commands over library calls.

Each command lives in ``trumans_vision/cli/<name>.py`` and defines ``add_arguments(parser)`` and
``run(args) -> int``; the module docstring's first line is its help. Bad input prints one line and
exits 2 (``--debug`` shows the traceback). Bad input is exactly: a
:class:`~trumans_vision._checks.UsageError` (a bad argument or setting), a
:class:`~trumans_vision._checks.DataError` (a file holds a wrong value), or a ``FileNotFoundError`` or
one of its file-system siblings (``FileExistsError``, ``NotADirectoryError``, ``IsADirectoryError``,
``PermissionError``: the path the user gave is unusable). Every check in the package raises one of
those. Anything else (a plain ``ValueError`` from numpy or torch, ``TypeError``, ``KeyError``, ...) is
a bug: it is not caught, so Python shows the traceback (exit 1). Warnings print as one line each
(``Category: message``, no source line; :mod:`trumans_vision.warning_format`).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import importlib.util
import sys

from .. import __version__

COMMANDS = ("demo", "synth", "render", "migrate", "pack", "export-coco", "check", "train", "eval", "calibrate",
            "models", "info")

_PATH_ERRORS = (FileNotFoundError, FileExistsError, NotADirectoryError, IsADirectoryError, PermissionError)


def _is_bad_input(e: BaseException) -> bool:
    """True for the error classes that mean bad input (see the module docstring); False for bugs."""
    from .._checks import DataError, UsageError

    return isinstance(e, (UsageError, DataError, *_PATH_ERRORS))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="trumans-vision",
        description="TRUMANS frames and labels without Blender: synthesise, render, load, check, train.",
    )
    parser.add_argument("--version", action="version", version=f"trumans-vision {__version__}")
    parser.add_argument("--debug", action="store_true", help="show the full traceback on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        modname = f"{__name__}.{name.replace('-', '_')}"
        if importlib.util.find_spec(modname) is None:
            continue
        mod = importlib.import_module(modname)
        help_line = (mod.__doc__ or name).strip().splitlines()[0]
        p = sub.add_parser(name, help=help_line, description=(mod.__doc__ or "").strip(),
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``trumans-vision`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "_run", None) is None:
        parser.print_help()
        return 0 if args.command is None else 2
    from ..warning_format import one_line_warnings

    try:  # warnings as one line each (trumans_vision.warning_format); --debug keeps Python's format
        with one_line_warnings() if not args.debug else contextlib.nullcontext():
            return int(args._run(args) or 0)
    except KeyboardInterrupt:
        print("trumans-vision: interrupted", file=sys.stderr)
        return 130
    except Exception as e:
        if args.debug or not _is_bad_input(e):
            raise
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        print(f"trumans-vision {args.command}: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
