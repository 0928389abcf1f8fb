"""The few array operations whose spelling differs between numpy and torch, behind one interface, so that
the contact arithmetic (:mod:`trumans_vision.contact.kernels`) is written once for both.

``ops(x)`` returns the operations for ``x``'s library (numpy for an ``ndarray``, torch otherwise; torch is
imported only then). Both give the same results on the same float64 / int64 inputs: elementwise
``sqrt``, ``atan2``, ``where``, ``minimum``, ``maximum``, ``clip`` (either bound may be None),
``clip_max``; ``take`` (row gather with a 1-D or 2-D index), ``nonzero`` (1-D int64 indices), ``cat``,
``amin``, ``floor_int``, ``searchsorted``; the scatters
``scatter_min_`` (in place) and ``scatter_sum`` (a new (n,) array); ``repeat_rows``, ``unique_first``
(sorted unique values and the first index of each), ``copy`` (float64), ``full`` and ``arange`` (on
``like``'s device).

Example::

    >>> import numpy as np
    >>> ops(np.zeros(1)).unique_first(np.array([5, 3, 5, 1]))
    (array([1, 3, 5]), array([3, 1, 0]))
"""

from __future__ import annotations

import numpy as np

__all__ = ["ops"]


class _NumpyOps:
    """The library-dependent spellings, numpy side (arrays (N,) / (N, k), int64 indices)."""

    sqrt, atan2, where, minimum, maximum, searchsorted = (
        staticmethod(f) for f in (np.sqrt, np.arctan2, np.where, np.minimum, np.maximum, np.searchsorted))

    @staticmethod
    def clip(x, lo, hi):
        return np.minimum(np.maximum(x, lo), hi) if hi is not None else np.maximum(x, lo)

    @staticmethod
    def clip_max(x, hi):
        return np.minimum(x, hi)

    @staticmethod
    def full(n, value, like):
        return np.full(n, value, dtype=np.float64)

    @staticmethod
    def arange(n, like):
        return np.arange(n)

    @staticmethod
    def nonzero(mask):
        return np.nonzero(mask)[0]

    @staticmethod
    def cat(parts):
        return np.concatenate(parts)

    @staticmethod
    def take(a, idx):
        return a[idx]

    @staticmethod
    def amin(x, axis):
        return x.min(axis)

    @staticmethod
    def floor_int(x):
        return np.floor(x).astype(np.int64)

    @staticmethod
    def scatter_min_(out, idx, val):
        np.minimum.at(out, idx, val)

    @staticmethod
    def scatter_sum(idx, val, n):
        return np.bincount(idx, val, minlength=n)

    @staticmethod
    def repeat_rows(pi, shape):
        return np.broadcast_to(pi[:, None], shape)

    @staticmethod
    def unique_first(keys):
        return np.unique(keys, return_index=True)

    @staticmethod
    def copy(x):
        return np.array(x, dtype=np.float64)


class _TorchOps:
    """The same operations for torch tensors (on the points' device)."""

    def __init__(self):
        import torch

        self.torch = torch
        self.sqrt, self.atan2, self.where = torch.sqrt, torch.atan2, torch.where
        self.minimum, self.maximum = torch.minimum, torch.maximum
        self.searchsorted, self.cat, self.clip = torch.searchsorted, torch.cat, torch.clamp

    def clip_max(self, x, hi):
        return self.torch.clamp(x, max=hi)

    def full(self, n, value, like):
        return self.torch.full((n,), float(value), dtype=self.torch.float64, device=like.device)

    def arange(self, n, like):
        return self.torch.arange(n, device=like.device)

    @staticmethod
    def nonzero(mask):
        return mask.nonzero().view(-1)

    @staticmethod
    def take(a, idx):
        if idx.dim() == 1:
            return a.index_select(0, idx)
        return a.index_select(0, idx.reshape(-1)).view(idx.shape + a.shape[1:])

    @staticmethod
    def amin(x, axis):
        return x.amin(axis)

    def floor_int(self, x):
        return self.torch.floor(x).to(self.torch.int64)

    @staticmethod
    def scatter_min_(out, idx, val):
        out.scatter_reduce_(0, idx, val, "amin")

    def scatter_sum(self, idx, val, n):
        return self.torch.zeros(n, dtype=val.dtype, device=val.device).index_add_(0, idx, val)

    @staticmethod
    def repeat_rows(pi, shape):
        return pi[:, None].expand(shape)

    def unique_first(self, keys):
        uniq, inv = self.torch.unique(keys, sorted=True, return_inverse=True)
        first = self.torch.full((uniq.numel(),), keys.numel(), dtype=self.torch.int64, device=keys.device)
        return uniq, first.scatter_reduce_(0, inv, self.torch.arange(keys.numel(), device=keys.device), "amin")

    def copy(self, x):
        return x.to(self.torch.float64, copy=True)


_NUMPY = _NumpyOps()
_TORCH = None


def ops(x):
    """The operations for ``x``'s library: numpy for an ``ndarray``, torch (imported then) otherwise."""
    global _TORCH
    if isinstance(x, np.ndarray):
        return _NUMPY
    if _TORCH is None:
        _TORCH = _TorchOps()
    return _TORCH
