"""The one input-check helper: every public function validates its arguments through these.

Errors are ``ValueError`` / ``TypeError`` with one line naming the argument, what was expected and what
was given, e.g. ``vertices: expected shape (B, V, 3), got (10, 2)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

__all__ = ["check_shape", "check_dtype", "check_choice", "check_file", "DataError"]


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
            raise ValueError(f"{name}: expected shape {want_str}, got {shape}")
        shape = shape[len(shape) - len(spec):]
    if len(shape) != len(spec):
        raise ValueError(f"{name}: expected shape {want_str}, got {tuple(x.shape)}")
    named: dict[str, int] = {}
    for got, want in zip(shape, spec):
        if want is None:
            continue
        if isinstance(want, str):
            if want in named and named[want] != got:
                raise ValueError(f"{name}: expected shape {want_str} with equal {want}, got {tuple(x.shape)}")
            named[want] = got
        elif got != want:
            raise ValueError(f"{name}: expected shape {want_str}, got {tuple(x.shape)}")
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
        raise ValueError(f"{name}: expected one of {', '.join(map(str, choices))}; got {value!r}")


def check_file(path: str | Path, what: str = "file") -> Path:
    """Return ``path`` as a Path if it is an existing file, else raise FileNotFoundError naming it."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: {what} not found")
    return p
