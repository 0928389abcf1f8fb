"""Pure-PyTorch triangle rasterizer: depth, face id and perspective-correct barycentrics, CPU or CUDA.

Conventions: vertices in the OpenCV camera frame (x right, y down, z forward, metres); ``K`` maps a camera
point to continuous pixel coordinates ``u = fx * x / z + cx`` where pixel ``(u, v)`` (integer index) covers
``[u, u + 1)`` and its centre is ``u + 0.5``. A pixel is covered by a triangle when its centre is inside
(top-left fill rule on the edges, evaluated exactly in integer arithmetic on vertices snapped to 1/256
pixel, so a pixel on an edge shared by two triangles belongs to exactly one). The nearest surface wins;
equal depths go to the smaller face id. Triangles crossing the near plane are clipped, not dropped.

Example::

    frags = rasterize(verts_cam, faces, K, image_size=(484, 648))
    normals_img = interpolate(vertex_normals, faces, frags)     # (484, 648, 3)
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from trumans_vision._checks import check_dtype, check_shape

from ._clip import _dist, clip_planes, clip_triangles

__all__ = ["Fragments", "rasterize", "interpolate"]

SUBPIXEL_BITS = 8          # vertex snapping: 1/256 pixel
GUARD_PIXELS = 4096.0      # guard band beyond the image kept after clipping (bounds integer magnitudes)
TILE = 16                  # large triangles are rasterized in TILE x TILE pixel tiles
CHUNK = 1 << 18            # candidate (triangle, pixel) pairs evaluated at once: bounds memory
_LOW32 = (1 << 32) - 1


@dataclass
class Fragments:
    """Per-pixel rasterization result.

    depth:   (..., H, W) float32, metres along the camera z axis; 0 where no surface.
    face_id: (..., H, W) int64, index into ``faces``; -1 where no surface.
    bary:    (..., H, W, 3) float32 perspective-correct barycentrics of the ORIGINAL face's three vertices
             (also for clipped faces); 0 where no surface.
    """

    depth: torch.Tensor
    face_id: torch.Tensor
    bary: torch.Tensor

    @property
    def mask(self) -> torch.Tensor:
        """(..., H, W) bool, True where a surface was hit."""
        return self.face_id >= 0


# ----------------------------------------------------------------------------------------------- setup
def _cross(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return torch.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                        a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                        a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], -1)


def _face_setup(v: torch.Tensor, faces: torch.Tensor, Kinv: torch.Tensor):
    """Per-face plane data in pixel-index coordinates (pixel (u, v) centre at u + 0.5, v + 0.5).

    Returns ``lin (F, 3, 3)``: rows (den, w1, w2) as (c_u, c_v, c_0) linear forms of the pixel index, with
    ``b1 = w1 / den``, ``b2 = w2 / den`` the perspective-correct barycentrics of the ray through the pixel
    centre, ``zplane (F, 3)``: the linear form of 1 / depth, and ``An (F,)`` = A . n (n = (B-A) x (C-A)),
    positive for back faces. Written relative to vertex A so distant small faces stay precise in float32.
    """
    a, b, c = v[faces[:, 0]], v[faces[:, 1]], v[faces[:, 2]]
    e1, e2 = b - a, c - a
    n = _cross(e1, e2)
    An = (a * n).sum(-1)
    rows = torch.stack([n, _cross(e2, a), _cross(a, e1)], 1)      # (F, 3, 3): den, w1, w2 as 3-vectors
    lin = rows @ Kinv                                              # coefficients of (u + .5, v + .5, 1)
    lin = torch.cat([lin[..., :2], (lin[..., 2] + 0.5 * (lin[..., 0] + lin[..., 1]))[..., None]], -1)
    zplane = lin[:, 0] / An[:, None]
    return lin, zplane, An


def _project(p: torch.Tensor, K: torch.Tensor) -> torch.Tensor:
    z = p[..., 2]
    u = (p[..., 0] * K[0, 0] + p[..., 1] * K[0, 1]) / z + K[0, 2]
    w = (p[..., 1] * K[1, 1]) / z + K[1, 2]
    return torch.stack([u, w], -1)


def _snap(uv: torch.Tensor) -> torch.Tensor:
    return torch.round(uv * float(1 << SUBPIXEL_BITS)).to(torch.int64)


def _raster_setup(XY: torch.Tensor, fid: torch.Tensor, height: int, width: int):
    """Integer edge functions and pixel bounding boxes of screen triangles ``XY (N, 3, 2)`` (snapped ints).

    Edge k of a counter-clockwise (positive area in x-right/y-down pixel axes) triangle is
    ``E = A * px + B * py + C`` in subpixel units, >= 0 inside; C already holds the -1 bias of edges that
    are not top-left, so the coverage test is ``E >= 0`` everywhere.
    """
    X, Y = XY[..., 0], XY[..., 1]
    area = (X[:, 1] - X[:, 0]) * (Y[:, 2] - Y[:, 0]) - (Y[:, 1] - Y[:, 0]) * (X[:, 2] - X[:, 0])
    flip = area < 0
    X = torch.where(flip[:, None], X[:, [0, 2, 1]], X)
    Y = torch.where(flip[:, None], Y[:, [0, 2, 1]], Y)
    h = 1 << (SUBPIXEL_BITS - 1)
    lo_x = -((h - X.amin(1)) >> SUBPIXEL_BITS)
    hi_x = (X.amax(1) - h) >> SUBPIXEL_BITS
    lo_y = -((h - Y.amin(1)) >> SUBPIXEL_BITS)
    hi_y = (Y.amax(1) - h) >> SUBPIXEL_BITS
    lo_x, lo_y = lo_x.clamp(min=0), lo_y.clamp(min=0)
    hi_x, hi_y = hi_x.clamp(max=width - 1), hi_y.clamp(max=height - 1)
    ok = (area != 0) & (lo_x <= hi_x) & (lo_y <= hi_y)
    X, Y, fid = X[ok], Y[ok], fid[ok]
    lo_x, hi_x, lo_y, hi_y = lo_x[ok], hi_x[ok], lo_y[ok], hi_y[ok]
    i, j = [0, 1, 2], [1, 2, 0]
    Xi, Yi, Xj, Yj = X[:, i], Y[:, i], X[:, j], Y[:, j]
    dx, dy = Xj - Xi, Yj - Yi
    top_left = ((dy == 0) & (dx > 0)) | (dy < 0)
    A = Yi - Yj
    B = dx
    C = Xi * Yj - Yi * Xj - (~top_left).to(torch.int64)
    return dict(A=A, B=B, C=C, fid=fid, lo_x=lo_x, hi_x=hi_x, lo_y=lo_y, hi_y=hi_y)


# ------------------------------------------------------------------------------------------ evaluation
def _eval_windows(zbuf, ox, oy, sy, sx, A, B, C, zpl, fkey, wp):
    """Depth-test ``sy x sx`` pixel windows at integer origins ``(ox, oy) (T,)`` into flat ``zbuf``."""
    dev = ox.device
    s, h = SUBPIXEL_BITS, 1 << (SUBPIXEL_BITS - 1)
    step = max(1, CHUNK // (sy * sx))
    ar_x = torch.arange(sx, device=dev)
    ar_y = torch.arange(sy, device=dev)
    for c0 in range(0, ox.shape[0], step):
        sl = slice(c0, c0 + step)
        cols = ox[sl, None] + ar_x                      # (T, sx) pixel indices
        rows = oy[sl, None] + ar_y                      # (T, sy)
        px = (cols << s) + h
        py = (rows << s) + h
        a, b, c = A[sl], B[sl], C[sl]
        m = None
        for k in range(3):
            e = (b[:, k, None] * py + c[:, k, None])[:, :, None] + (a[:, k, None] * px)[:, None, :]
            m = e if m is None else m | e
        zp = zpl[sl]
        invz = (zp[:, 1, None] * rows + zp[:, 2, None])[:, :, None] + (zp[:, 0, None] * cols)[:, None, :]
        key = (invz.view(torch.int32).to(torch.int64) << 32) | fkey[sl, None, None]
        key = torch.where(m >= 0, key, -1)
        idx = (rows * wp)[:, :, None] + cols[:, None, :]
        zbuf.scatter_reduce_(0, idx.reshape(-1), key.reshape(-1), "amax")


def _next_pow2(x: torch.Tensor) -> torch.Tensor:
    p = torch.ones_like(x)
    for _ in range(5):
        p = torch.where(p < x, p * 2, p)
    return p


def _rasterize_setup_tris(tri_setup, zplane, zbuf, wp):
    st = tri_setup
    fid = st["fid"]
    if fid.numel() == 0:
        return
    zpl = zplane[fid]
    fkey = _LOW32 - fid
    wx = st["hi_x"] - st["lo_x"] + 1
    wy = st["hi_y"] - st["lo_y"] + 1
    small = (wx <= TILE) & (wy <= TILE)
    # small triangles: one window of (next power of two) size at the bounding box corner
    bx, by = _next_pow2(wx), _next_pow2(wy)
    code = torch.where(small, by * 64 + bx, 0)
    for cval in torch.unique(code[small]).tolist():
        sel = torch.nonzero(code == cval).squeeze(1)
        sy, sx = cval // 64, cval % 64
        _eval_windows(zbuf, st["lo_x"][sel], st["lo_y"][sel], sy, sx, st["A"][sel], st["B"][sel], st["C"][sel],
                      zpl[sel], fkey[sel], wp)
    # large triangles: TILE x TILE tiles of the bounding box that are not entirely outside an edge
    big = torch.nonzero(~small).squeeze(1)
    if big.numel() == 0:
        return
    t0x, t1x = st["lo_x"][big] // TILE, st["hi_x"][big] // TILE
    t0y, t1y = st["lo_y"][big] // TILE, st["hi_y"][big] // TILE
    ntx = t1x - t0x + 1
    cnt = ntx * (t1y - t0y + 1)
    tri = torch.repeat_interleave(torch.arange(big.numel(), device=big.device), cnt)
    start = torch.cumsum(cnt, 0) - cnt
    k = torch.arange(tri.numel(), device=big.device) - start[tri]
    ox = (t0x[tri] + k % ntx[tri]) * TILE
    oy = (t0y[tri] + k // ntx[tri]) * TILE
    g = big[tri]
    A, B, C = st["A"][g], st["B"][g], st["C"][g]
    s, h = SUBPIXEL_BITS, 1 << (SUBPIXEL_BITS - 1)
    px0, px1 = ((ox << s) + h)[:, None], (((ox + TILE - 1) << s) + h)[:, None]
    py0, py1 = ((oy << s) + h)[:, None], (((oy + TILE - 1) << s) + h)[:, None]
    emax = C + torch.maximum(A * px0, A * px1) + torch.maximum(B * py0, B * py1)
    keep = torch.nonzero((emax >= 0).all(1)).squeeze(1)
    g = g[keep]
    _eval_windows(zbuf, ox[keep], oy[keep], TILE, TILE, A[keep], B[keep], C[keep], zpl[g], fkey[g], wp)


# -------------------------------------------------------------------------------------------- one view
def _rasterize_one(v, faces, K, height, width, near, cull_backfaces):
    dev = v.device
    Kd = K.to(torch.float64)
    Kinv = torch.linalg.inv(Kd).to(torch.float32)
    K = K.to(torch.float32)
    lin, zplane, An = _face_setup(v, faces, Kinv)
    good = torch.isfinite(zplane).all(1) & (An != 0)
    if cull_backfaces:
        good &= An < 0
    planes = clip_planes(K, height, width, near, GUARD_PIXELS)
    vin = torch.stack([_dist(v, planes[p]) >= 0 for p in range(planes.shape[0])], 1).all(1)
    fin = vin[faces].all(1)
    fast = torch.nonzero(good & fin).squeeze(1)
    slow = torch.nonzero(good & ~fin).squeeze(1)
    uv = _project(v, K)
    XYv = _snap(torch.where(vin[:, None], uv, 0.0))
    XY = XYv[faces[fast]]
    fid = fast
    if slow.numel():
        ctri, cfid = clip_triangles(v[faces[slow]], slow, planes)
        XY = torch.cat([XY, _snap(_project(ctri, K))])
        fid = torch.cat([fid, cfid])
    hp = (height + TILE - 1) // TILE * TILE + TILE
    wp = (width + TILE - 1) // TILE * TILE + TILE
    zbuf = torch.full((hp * wp,), -1, dtype=torch.int64, device=dev)
    st = _raster_setup(XY, fid, height, width)
    _rasterize_setup_tris(st, zplane, zbuf, wp)

    z = zbuf.view(hp, wp)[:height, :width]
    hit = z >= 0
    face_id = torch.where(hit, _LOW32 - (z & _LOW32), -1)
    invz = (z >> 32).to(torch.int32).view(torch.float32)
    depth = torch.where(hit, 1.0 / invz, 0.0)
    fc = face_id.clamp(min=0)
    L = lin[fc]                                                     # (H, W, 3, 3)
    uu = torch.arange(width, device=dev, dtype=torch.float32)[None, :, None]
    vv = torch.arange(height, device=dev, dtype=torch.float32)[:, None, None]
    vals = L[..., 0] * uu + L[..., 1] * vv + L[..., 2]               # (H, W, 3): den, w1, w2
    b12 = vals[..., 1:] / vals[..., :1]
    bary = torch.cat([1.0 - b12.sum(-1, keepdim=True), b12], -1)
    bary = torch.where(hit[..., None], bary, 0.0)
    return depth, face_id, bary


# ----------------------------------------------------------------------------------------------- public
def rasterize(vertices_cam: torch.Tensor, faces: torch.Tensor, K: torch.Tensor, image_size=(484, 648), *,
              near: float = 0.01, cull_backfaces: bool = False) -> Fragments:
    """Rasterize a triangle mesh seen by a pinhole camera.

    Args:
        vertices_cam: (V, 3) or (B, V, 3) float32, metres, camera frame (OpenCV: x right, y down, z forward).
        faces: (F, 3) int64 vertex indices (shared by the batch). Counter-clockwise as seen from the
            front (outward normal ``(v1 - v0) x (v2 - v0)``) for back-face culling.
        K: (3, 3) or (B, 3, 3) intrinsics, pixel centres at integer + 0.5; last row (0, 0, 1).
        image_size: (H, W) in pixels.
        near: near-plane distance in metres; geometry with z < near is clipped away.
        cull_backfaces: drop faces whose front side looks away from the camera.

    Returns:
        :class:`Fragments` with depth (..., H, W), face_id (..., H, W), bary (..., H, W, 3); ``...`` is
        empty for unbatched input and (B,) otherwise. Runs on the device of ``vertices_cam``.
    """
    check_shape("vertices_cam", vertices_cam, ["...", "V", 3])
    check_dtype("vertices_cam", vertices_cam, (torch.float32, torch.float64))
    check_shape("faces", faces, [None, 3])
    check_dtype("faces", faces, (torch.int64, torch.int32))
    check_shape("K", K, ["...", 3, 3])
    if vertices_cam.dim() not in (2, 3):
        raise ValueError(f"vertices_cam: expected shape (V, 3) or (B, V, 3), got {tuple(vertices_cam.shape)}")
    if K.dim() not in (2, 3):
        raise ValueError(f"K: expected shape (3, 3) or (B, 3, 3), got {tuple(K.shape)}")
    if len(image_size) != 2 or int(image_size[0]) <= 0 or int(image_size[1]) <= 0:
        raise ValueError(f"image_size: expected (H, W) with positive sizes, got {tuple(image_size)}")
    if not near > 0:
        raise ValueError(f"near: expected a positive distance in metres, got {near}")
    height, width = int(image_size[0]), int(image_size[1])
    batched = vertices_cam.dim() == 3
    verts = vertices_cam if batched else vertices_cam[None]
    nb = verts.shape[0]
    Ks = K if K.dim() == 3 else K[None].expand(nb, 3, 3)
    if Ks.shape[0] != nb:
        raise ValueError(f"K: expected batch size {nb} to match vertices_cam, got {Ks.shape[0]}")
    if not torch.allclose(Ks[:, 2].double().cpu(), torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)):
        raise ValueError("K: expected last row (0, 0, 1)")
    faces = faces.to(device=verts.device, dtype=torch.int64)
    if faces.numel() and (int(faces.min()) < 0 or int(faces.max()) >= verts.shape[1]):
        raise ValueError(f"faces: expected indices in [0, {verts.shape[1]}), got [{int(faces.min())}, "
                         f"{int(faces.max())}]")
    outs = [_rasterize_one(verts[i].to(torch.float32), faces, Ks[i].to(verts.device), height, width, near,
                           cull_backfaces) for i in range(nb)]
    depth, face_id, bary = (torch.stack(x) for x in zip(*outs))
    if not batched:
        depth, face_id, bary = depth[0], face_id[0], bary[0]
    return Fragments(depth=depth, face_id=face_id, bary=bary)


def interpolate(attributes: torch.Tensor, faces: torch.Tensor, fragments: Fragments) -> torch.Tensor:
    """Interpolate per-vertex attributes with the fragments' barycentrics.

    Args:
        attributes: (V, C) or (B, V, C) float per-vertex values (normals, colours, uv, ...).
        faces: (F, 3) int64, the faces given to :func:`rasterize`.
        fragments: result of :func:`rasterize`.

    Returns:
        (..., H, W, C) float, 0 where no surface.
    """
    check_shape("attributes", attributes, ["...", "V", None])
    check_shape("faces", faces, [None, 3])
    fid = fragments.face_id
    batched = fid.dim() == 3
    if attributes.dim() == 2:
        attributes = attributes[None].expand(fid.shape[0], -1, -1) if batched else attributes
    if batched != (attributes.dim() == 3):
        raise ValueError(f"attributes: expected shape (B, V, C) for batched fragments, got {tuple(attributes.shape)}")
    faces = faces.to(device=fid.device, dtype=torch.int64)
    hit = fid >= 0
    vid = faces[fid.clamp(min=0)]                                      # (..., H, W, 3)
    if batched:
        nb = fid.shape[0]
        vals = torch.stack([attributes[i][vid[i]] for i in range(nb)])  # (B, H, W, 3, C)
    else:
        vals = attributes[vid]
    out = (fragments.bary.to(vals.dtype)[..., None] * vals).sum(-2)
    return torch.where(hit[..., None], out, torch.zeros((), dtype=out.dtype, device=out.device))
