"""The one input-check helper: every public function validates its arguments through these.

Errors are typed, one line each, naming the argument (or file), what was expected and what was given,
e.g. ``vertices: expected shape (B, V, 3), got (10, 2)``:

- :class:`UsageError` (a ``ValueError``): a bad argument or setting given by the caller;
- :class:`DataError` (a ``ValueError``): a file on disk is missing a piece or holds a wrong value;
- ``TypeError``: an argument of the wrong type (a programming error, not bad user input).

The CLI turns exactly ``UsageError``, ``DataError`` and the file-system errors of an unusable path
(``FileNotFoundError``, ``PermissionError``, ...) into one line and exit 2; anything else is a bug
and shows its traceback.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

__all__ = ["check_shape", "check_dtype", "check_choice", "check_file", "UsageError", "DataError"]


class UsageError(ValueError):
    """A bad argument or setting from the caller; the message names the argument, expected and got."""


class DataError(ValueError):
    """A file on disk is missing a piece or holds a wrong value; the message names the file."""


def _shape_str(spec: Sequence[int | str | None]) -> str:
    return "(" + ", ".join("*" if s is None else str(s) for s in spec) + ")"


def check_shape(name: str, x, spec: Sequence[int | str | None], *, ndim_options: Sequence[int] | None = None):
    """Check that ``x`` (tensor or array) matches ``spec``.

    ``spec`` entries are ints (exact size), ``None`` (any size) or strings (a named size that must be
    the same everywhere it appears in ``spec``). Leading dims named ``"..."`` allow any batch prefix.
    Returns a dict of the named sizes.
    """
    if not isinstance(x, (torch.Tensor, np.ndarray)):
        raise TypeError(f"{name}: expected a tensor or array of shape {_shape_str(spec)}, got {type(x).__name__}")
    shape = tuple(x.shape)
    spec = list(spec)
    want_str = _shape_str(spec).replace("'...'", "...")
    if spec and spec[0] == "...":
        spec = spec[1:]
        if len(shape) < len(spec):
            raise UsageError(f"{name}: expected shape {want_str}, got {shape}")
        shape = shape[len(shape) - len(spec):]
    if len(shape) != len(spec):
        raise UsageError(f"{name}: expected shape {want_str}, got {tuple(x.shape)}")
    named: dict[str, int] = {}
    for got, want in zip(shape, spec):
        if want is None:
            continue
        if isinstance(want, str):
            if want in named and named[want] != got:
                raise UsageError(f"{name}: expected shape {want_str} with equal {want}, got {tuple(x.shape)}")
            named[want] = got
        elif got != want:
            raise UsageError(f"{name}: expected shape {want_str}, got {tuple(x.shape)}")
    return named


def check_dtype(name: str, x, dtypes) -> None:
    """Check the dtype of a tensor or array against one dtype or a tuple of them."""
    if not isinstance(dtypes, (tuple, list)):
        dtypes = (dtypes,)
    if x.dtype not in dtypes:
        want = " or ".join(str(d).replace("torch.", "") for d in dtypes)
        raise TypeError(f"{name}: expected dtype {want}, got {str(x.dtype).replace('torch.', '')}")


def check_choice(name: str, value, choices: Sequence) -> None:
    """Check that ``value`` is one of ``choices``; the error lists the valid ones."""
    if value not in choices:
        raise UsageError(f"{name}: expected one of {', '.join(map(str, choices))}; got {value!r}")


def check_file(path: str | Path, what: str = "file") -> Path:
    """Return ``path`` as a Path if it is an existing file, else raise FileNotFoundError naming it."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: {what} not found")
    return p
