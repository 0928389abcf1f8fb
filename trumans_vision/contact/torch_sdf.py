"""Signed distances in torch, on any device (the GPU path of the job's contact).

The same definition, the same trees and the same arithmetic as :mod:`trumans_vision.contact.sdf`: a
:class:`~trumans_vision.contact.sdf.MeshPiece`'s :class:`~trumans_vision.contact.tree.PieceTree` is moved
to a device once (:func:`device_piece`) and queried by :mod:`trumans_vision.contact.kernels` on tensors.
The one difference: without the host KD-tree, the distance walk's upper bound comes from one surface
point of every visited node, so the walk visits more nodes; the exact minimum is the same triangle
distance, so values agree with the numpy path to rounding (on the CPU to one float64 ulp: torch's CPU
``sqrt`` is not correctly rounded for about 1% of inputs; float32 results identical in practice).

Tolerance against :func:`~trumans_vision.contact.sdf.signed_distances`: equal to 1e-6 m wherever the sign
agrees; the sign can only differ where the winding number is 0.5 to rounding, i.e. on the surface (|d| <
1e-6 m). On CUDA the scatter sums use atomic adds, so winding numbers may differ in the last bits run to
run.

Example::

    >>> import torch
    >>> from trumans_vision.contact.sdf import MeshPiece, box_mesh
    >>> cube = MeshPiece.build(*box_mesh([0, 0, 0], [1, 1, 1]))
    >>> p = torch.tensor([[0.5, 0.5, 0.99], [0.5, 0.5, 1.05]], dtype=torch.float64)
    >>> signed_distances_torch(p, [device_piece(cube, "cpu")]).numpy().round(4)
    array([-0.01,  0.05], dtype=float32)
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence

import torch

from .._checks import check_shape
from . import kernels
from .sdf import DEFAULT_CLAMP, MeshPiece, check_poses
from .tree import PieceTree

__all__ = ["device_piece", "signed_distances_torch"]

_DEVICE_PIECES: dict = {}


def device_piece(piece: MeshPiece, device) -> PieceTree:
    """``piece``'s tree on ``device`` (cached per piece object and device, so a job moves each mesh once)."""
    key = (id(piece), str(torch.device(device)))
    hit = _DEVICE_PIECES.get(key)
    if hit is not None and hit[0]() is piece:
        return hit[1]
    tree = piece.tree.to(device)
    if len(_DEVICE_PIECES) >= 256:
        _DEVICE_PIECES.pop(next(iter(_DEVICE_PIECES)))
    _DEVICE_PIECES[key] = (weakref.ref(piece), tree)
    return tree


def signed_distances_torch(points: torch.Tensor, pieces: Sequence[PieceTree], poses: Sequence | None = None, *,
                           clamp: float = DEFAULT_CLAMP, beta: float = 2.0) -> torch.Tensor:
    """Clamped signed distances (N,) float32 metres of ``points`` (N, 3) (world frame, any float dtype, on
    the pieces' device) to ``pieces`` (from :func:`device_piece`); ``poses``: one (4, 4) piece-to-world
    rigid transform (tensor or array; None = identity) per piece. Negative = inside some piece (winding
    number > 0.5)."""
    check_shape("points", points, (None, 3))
    p = points.to(torch.float64)
    poses = [None if T is None else torch.as_tensor(T, device=p.device) for T in check_poses(poses, len(pieces))]
    return kernels.signed(p, pieces, poses, clamp, beta).to(torch.float32)
