"""Clip camera-space triangles against planes through (or near) the camera (near plane, guard band).

Private helper of :mod:`trumans_vision.renderers.raster`. A triangle crossing a plane is cut into one or
two triangles that keep the orientation and the id of the original face. The intersection point of an
edge is always computed from its inside vertex towards its outside vertex, so two triangles that share
an edge get bit-identical new vertices (no cracks along clipped edges).
"""

from __future__ import annotations

import torch

__all__ = ["clip_planes", "clip_triangles"]


def clip_planes(K: torch.Tensor, height: int, width: int, near: float, guard: float) -> torch.Tensor:
    """Planes ``(5, 4)`` as ``(nx, ny, nz, offset)``; a point p is inside when ``n . p + offset >= 0``.

    Row 0 is the near plane ``z >= near``; rows 1-4 keep projected points within ``guard`` pixels of the
    image (``-guard <= u <= width + guard`` and the same for v), which bounds the integer edge functions.
    """
    k0, k1 = K[0], K[1]
    ez = torch.tensor([0.0, 0.0, 1.0], dtype=K.dtype, device=K.device)
    normals = torch.stack([ez, k0 + guard * ez, (width + guard) * ez - k0, k1 + guard * ez,
                           (height + guard) * ez - k1])
    offsets = torch.zeros(5, 1, dtype=K.dtype, device=K.device)
    offsets[0, 0] = -near
    return torch.cat([normals, offsets], dim=1)


def _dist(tri: torch.Tensor, plane: torch.Tensor) -> torch.Tensor:
    # elementwise (not a matmul) so the same vertex gives bit-identical distances in every triangle
    return tri[..., 0] * plane[0] + tri[..., 1] * plane[1] + tri[..., 2] * plane[2] + plane[3]


def _lerp(p: torch.Tensor, q: torch.Tensor, dp: torch.Tensor, dq: torch.Tensor) -> torch.Tensor:
    t = (dp / (dp - dq)).unsqueeze(-1)
    return p + t * (q - p)


def clip_triangles(tri: torch.Tensor, fid: torch.Tensor, planes: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Clip triangles ``tri (N, 3, 3)`` (camera frame) with ids ``fid (N,)`` against every plane in turn.

    Returns the surviving triangles ``(M, 3, 3)`` and their original face ids ``(M,)``. Pieces entirely
    outside any plane are dropped; the near plane's new vertices get ``z = near`` exactly.
    """
    for p in range(planes.shape[0]):
        plane = planes[p]
        if tri.shape[0] == 0:
            break
        d = _dist(tri, plane)
        inside = d >= 0
        if bool(inside.all()):                      # plane not crossed: nothing to do
            continue
        nin = inside.sum(1)
        keep = nin == 3
        pieces, ids = [tri[keep]], [fid[keep]]
        ar = torch.arange(3, device=tri.device)
        for n_in in (1, 2):
            sel = nin == n_in
            if not bool(sel.any()):
                continue
            t, f, dd, ins = tri[sel], fid[sel], d[sel], inside[sel]
            # rotate so that the lone vertex (inside for n_in=1, outside for n_in=2) comes first
            lone = torch.argmax(ins.to(torch.int8), 1) if n_in == 1 else torch.argmin(ins.to(torch.int8), 1)
            order = (lone[:, None] + ar[None, :]) % 3
            t = torch.gather(t, 1, order[:, :, None].expand(-1, -1, 3))
            dd = torch.gather(dd, 1, order)
            v0, v1, v2 = t[:, 0], t[:, 1], t[:, 2]
            if n_in == 1:  # v0 inside, v1 and v2 outside
                i1 = _lerp(v0, v1, dd[:, 0], dd[:, 1])
                i2 = _lerp(v0, v2, dd[:, 0], dd[:, 2])
                new = torch.stack([v0, i1, i2], 1)
                if p == 0:
                    new[:, 1:, 2] = -plane[3]
                pieces.append(new)
                ids.append(f)
            else:  # v0 outside, v1 and v2 inside: quad i1, v1, v2, i2
                i1 = _lerp(v1, v0, dd[:, 1], dd[:, 0])
                i2 = _lerp(v2, v0, dd[:, 2], dd[:, 0])
                if p == 0:
                    i1[:, 2] = -plane[3]
                    i2[:, 2] = -plane[3]
                pieces.append(torch.stack([i1, v1, v2], 1))
                pieces.append(torch.stack([i1, v2, i2], 1))
                ids += [f, f]
        tri, fid = torch.cat(pieces), torch.cat(ids)
    return tri, fid
