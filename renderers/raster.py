"""Pure-PyTorch triangle rasterizer: depth, face id and perspective-correct barycentrics, CPU or CUDA.

Conventions: vertices in the OpenCV camera frame (x right, y down, z forward, metres); ``K`` maps a camera
point to continuous pixel coordinates ``u = fx * x / z + cx`` where pixel ``(u, v)`` (integer index) covers
``[u, u + 1)`` and its centre is ``u + 0.5``. A pixel is covered by a triangle when its centre is inside
(top-left fill rule on the edges, evaluated exactly in integer arithmetic on vertices snapped to 1/256
pixel, so a pixel on an edge shared by two triangles belongs to exactly one). The nearest surface wins;
equal depths go to the smaller face id. Triangles crossing the near plane are clipped, not dropped.
Depth and barycentrics are recovered only for each pixel's winning face, from the ORIGINAL face (also when
it was clipped), in float32 relative to its first vertex. Work is chunked (about 0.5 M candidate pixels at
a time) and buffers are reused across calls of the same image size and device.

Example::

    frags = rasterize(verts_cam, faces, K, image_size=(484, 648))
    normals_img = interpolate(vertex_normals, faces, frags)     # (484, 648, 3)
"""

from __future__ import annotations

import sys
import weakref
from dataclasses import dataclass

import torch

from trumans_vision._checks import UsageError, check_choice, check_dtype, check_shape

from ._bins import LOW32, SUB, TILE, TT, Scratch, raster_large, raster_small, screen_boxes, small_classes, take
from ._clip import clip_planes, clip_triangles

__all__ = ["Fragments", "rasterize", "interpolate", "pixel_face_rows", "gather_channels"]

GUARD_PIXELS = float(1 << 20)  # guard band beyond the image kept after clipping: int64 edge terms < 2**59
RESOLVE_CHUNK = 1 << 17       # pixels resolved at once in tiles shared by several faces
_LITTLE_ENDIAN = sys.byteorder == "little"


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

    def face_rows(self, num_faces: int) -> torch.Tensor:
        """(..., H, W) int64: ``face_id`` with background pixels mapped to ``num_faces`` (the row index into a
        per-face table with one extra background row). Cached until ``face_id`` changes (in-place writes
        included), so the shading passes of one view compute it once."""
        key = (int(num_faces), self.face_id.data_ptr(), self.face_id._version)
        hit = self.__dict__.get("_rows")
        if hit is None or hit[0] != key:
            hit = (key, torch.where(self.face_id >= 0, self.face_id, int(num_faces)))
            self.__dict__["_rows"] = hit
        return hit[1]


# ----------------------------------------------------------------------------------------------- setup
def _face_setup(v: torch.Tensor, faces_t: torch.Tensor, Kinv: torch.Tensor):
    """Per-face plane data in pixel-index coordinates (pixel (u, v) centre at u + 0.5, v + 0.5).

    With d the ray through a pixel centre and n = (B - A) x (C - A): 1 / depth = d . n / (A . n) and the
    perspective-correct barycentrics are b1 = d . ((C - A) x A) * depth / (A . n), b2 = d . (A x (B - A))
    * depth / (A . n) (all linear in the pixel index (u, v) up to the depth factor; written relative to
    vertex A so distant small faces stay precise in float32).
    Returns ``table (F + 1, 8)``: row 0 is the background (zeros), row f + 1 holds face f's forms (c_u,
    c_v, c_0) of b1 / depth (columns 0-2) and b2 / depth (3-5), and 1 (6); ``zplane (3, F)``: the form of
    1 / depth; ``An (F,)`` = A . n, positive for back faces.
    """
    vt = v.T.contiguous()
    a, b, c = (vt.index_select(1, faces_t[k]) for k in range(3))            # (3, F)
    e1, e2 = b - a, c - a
    n = _cross3(e1, e2)
    An = (a * n).sum(0)
    k00, k01, k02, k11, k12 = (float(Kinv[0, 0]), float(Kinv[0, 1]), float(Kinv[0, 2]), float(Kinv[1, 1]),
                               float(Kinv[1, 2]))
    q = torch.stack([n, _cross3(e2, a), _cross3(a, e1)])                  # (3 forms, 3, F)
    cu = q[:, 0] * k00
    cv = q[:, 0] * k01
    cv.add_(q[:, 1], alpha=k11)
    c0 = q[:, 0] * k02
    c0.add_(q[:, 1], alpha=k12).add_(q[:, 2]).add_(cu, alpha=0.5).add_(cv, alpha=0.5)
    lin = torch.stack([cu, cv, c0], 1) / An                               # (3 forms, 3 coefs, F)
    table = torch.zeros(faces_t.shape[1] + 1, 8, dtype=torch.float32, device=v.device)
    table[1:, 0:6] = lin[1:].reshape(6, -1).T
    table[1:, 6] = 1.0
    zplane = lin[0]
    return table, zplane, An


def _cross3(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Cross product of (3, N) arrays."""
    return torch.stack([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _project(p: torch.Tensor, K: torch.Tensor) -> torch.Tensor:
    z = p[..., 2]
    u = (p[..., 0] * K[0, 0] + p[..., 1] * K[0, 1]) / z + K[0, 2]
    w = (p[..., 1] * K[1, 1]) / z + K[1, 2]
    return torch.stack([u, w], -1)


def _snap(uv: torch.Tensor) -> torch.Tensor:
    return torch.round(uv * float(1 << SUB)).to(torch.int64)


class _Workspace:
    """Buffers reused across calls of the same image size and device (allocation dominated large frames)."""

    _cache: dict = {}

    def __init__(self, height: int, width: int, device: torch.device):
        self.nty, self.ntx = (height + TILE - 1) // TILE + 1, (width + TILE - 1) // TILE + 1
        n = self.nty * self.ntx * TT
        self.zbuf = torch.empty(n, dtype=torch.int64, device=device)
        self.depth = torch.empty(n, dtype=torch.float32, device=device)
        self.face = torch.empty(n, dtype=torch.int64, device=device)
        self.bary = torch.empty(n, 3, dtype=torch.float32, device=device)
        self.scratch = Scratch(device)
        self.g = torch.empty(RESOLVE_CHUNK, 8, dtype=torch.float32, device=device)
        self.cb = torch.empty(RESOLVE_CHUNK, 3, dtype=torch.float32, device=device)
        self.wt = torch.empty(n, dtype=torch.float32, device=device)
        self.same = torch.empty(n, dtype=torch.bool, device=device)
        tiles = torch.arange(self.nty * self.ntx, device=device)
        self.tile_u = ((tiles % self.ntx) * TILE).float()
        self.tile_v = ((tiles // self.ntx) * TILE).float()
        local = torch.arange(TT, device=device)
        self.local_u, self.local_v = (local % TILE).float()[None], (local // TILE).float()[None]
        self.ibf = torch.empty(n, dtype=torch.int64, device=device)
        self.kbf = torch.empty(n, dtype=torch.int64, device=device)
        self.r = torch.empty(RESOLVE_CHUNK, dtype=torch.float32, device=device)

    @classmethod
    def get(cls, height: int, width: int, device: torch.device) -> _Workspace:
        key = (height, width, str(device))
        ws = cls._cache.get(key)
        if ws is None:
            if len(cls._cache) >= 4:
                cls._cache.pop(next(iter(cls._cache)))
            ws = cls._cache[key] = cls(height, width, device)
        return ws

    def untile(self, x: torch.Tensor, height: int, width: int, out: torch.Tensor | None = None) -> torch.Tensor:
        """Copy a tiled buffer ``x (tiles * TT, *tail)`` into an image ``(height, width, *tail)``."""
        tail = tuple(x.shape[1:])
        if out is None:
            out = torch.empty((height, width) + tail, dtype=x.dtype, device=x.device)
        t = x.view(self.nty, self.ntx, TILE, TILE, *tail)
        rest = tuple(range(4, 4 + len(tail)))
        hy, wx = height // TILE, width // TILE
        h16, w16, rh, rw = hy * TILE, wx * TILE, height - hy * TILE, width - wx * TILE
        if hy and wx:
            out[:h16, :w16].unflatten(1, (wx, TILE)).unflatten(0, (hy, TILE)).copy_(
                t[:hy, :wx].permute(0, 2, 1, 3, *rest))
        if hy and rw:
            out[:h16, w16:].unflatten(0, (hy, TILE)).copy_(t[:hy, wx, :, :rw])
        if rh and wx:
            out[h16:, :w16].unflatten(1, (wx, TILE)).copy_(t[hy, :wx, :rh].permute(1, 0, 2, *(r - 1 for r in rest)))
        if rh and rw:
            out[h16:, w16:].copy_(t[hy, wx, :rh, :rw])
        return out


def _resolve(ws: _Workspace, table: torch.Tensor) -> None:
    """Depth, face id and barycentrics of the winning face of every pixel, in the tiled layout.

    Depth comes from the key (1 / z bits); barycentrics b1 = w1'(u, v) * depth, b2 = w2'(u, v) * depth with
    the face's linear forms w' = w / (A . n) gathered from ``table`` (row 0 = background: all zero). Tiles
    won by a single face use its forms gathered once per tile; the others gather per pixel.
    """
    nt = ws.zbuf.numel() // TT
    ib = torch.bitwise_not(ws.zbuf, out=ws.ibf)
    ib &= LOW32                                                     # table row: 0 = background
    torch.sub(ib, 1, out=ws.face)
    depth = ws.depth
    if _LITTLE_ENDIAN:                                              # high half of the key = float32 1 / z
        torch.clamp(ws.zbuf.view(torch.float32)[1::2], min=1e-30, out=depth)
    else:
        torch.bitwise_right_shift(ws.zbuf, 32, out=ws.kbf)
        depth.view(torch.int32).copy_(ws.kbf)
        depth.clamp_(min=1e-30)
    depth.reciprocal_()
    ibt = ib.view(nt, TT)
    mn = ibt[:, 0].contiguous()
    same = torch.eq(ibt, mn[:, None], out=ws.same.view(nt, TT))
    tiles_p = torch.nonzero(~same.all(1)).squeeze(1)
    d = depth.view(nt, TT)
    dpart = d.index_select(0, tiles_p)                              # (mixed tiles, TT), before the scaling
    # every tile with the forms of its first face (exact where a single face won the tile) ...
    g = table.index_select(0, mn)                                   # (tiles, 8)
    bary = ws.bary.view(nt, TT, 3)
    w = ws.wt.view(nt, TT)
    for j in (1, 2):
        # w = cu u + cv v + c0 with u = tile_u + local_u, v = tile_v + local_v
        cu, cv = g[:, 3 * j - 3], g[:, 3 * j - 2]
        c = g[:, 3 * j - 1] + cu * ws.tile_u + cv * ws.tile_v
        torch.addcmul(c[:, None], cu[:, None], ws.local_u, out=w)
        w.addcmul_(cv[:, None], ws.local_v)
        torch.mul(w, d, out=bary[:, :, j])
    torch.sub(g[:, 6, None], bary[:, :, 1], out=bary[:, :, 0])
    bary[:, :, 0] -= bary[:, :, 2]
    d *= g[:, 6, None]
    # ... then the tiles shared by several faces, per pixel (whole tile rows gathered and written back)
    step = RESOLVE_CHUNK // TT
    for c0 in range(0, tiles_p.numel(), step):
        tp = tiles_p[c0:c0 + step]
        k = tp.numel() * TT
        g = torch.index_select(table, 0, ibt.index_select(0, tp).view(-1), out=ws.g[:k])     # (k, 8)
        u = (ws.tile_u.index_select(0, tp)[:, None] + ws.local_u).view(-1)                 # exact integers
        v = (ws.tile_v.index_select(0, tp)[:, None] + ws.local_v).view(-1)
        dp = dpart[c0:c0 + step].view(-1)
        cb = ws.cb[:k]
        for j in (1, 2):
            w = torch.mul(g[:, 3 * j - 3], u, out=ws.r[:k])
            w.addcmul_(g[:, 3 * j - 2], v)
            w += g[:, 3 * j - 1]
            torch.mul(w, dp, out=cb[:, j])
        torch.sub(g[:, 6], cb[:, 1], out=cb[:, 0])
        cb[:, 0] -= cb[:, 2]
        bary.view(nt, TT * 3).index_copy_(0, tp, cb.view(-1, TT * 3))
        d.index_copy_(0, tp, (dp * g[:, 6]).view(-1, TT))


def _draw(ws, X, Y, fid, zplane, height, width):
    """Depth-test screen triangles X, Y (3, N) (snapped subpixel ints) of faces ``fid`` into ``ws.zbuf``."""
    if fid.numel() == 0:
        return
    X, Y, lo_x, hi_x, lo_y, hi_y, small, ok = screen_boxes(X, Y, height, width)
    # large triangles first: their first layer of full tiles is written without reading the buffer
    lg = torch.nonzero(ok & ~small).squeeze(1)
    if lg.numel():
        fl = fid.index_select(0, lg)
        raster_large(ws.zbuf.view(-1, TT), ws.scratch, *take(lg, X, Y, lo_x, hi_x, lo_y, hi_y),
                     zplane.index_select(1, fl), LOW32 - (fl + 1), ws.ntx)
    sm = torch.nonzero(ok & small).squeeze(1)
    if sm.numel():
        # small triangles sorted by window class, gathered once
        order, sizes, counts = small_classes(*take(sm, hi_x - lo_x + 1, hi_y - lo_y + 1))
        sm = sm.index_select(0, order)
        fs = fid.index_select(0, sm)
        raster_small(ws.zbuf, ws.scratch, *take(sm, X, Y, lo_x, lo_y), zplane.index_select(1, fs), LOW32 - (fs + 1),
                     sizes, counts, ws.ntx)


# -------------------------------------------------------------------------------------------- one view
def _rasterize_one(v, faces, faces_t, K, height, width, near, cull_backfaces, out):
    dev = v.device
    Kinv = torch.linalg.inv(K.to(torch.float64)).to(torch.float32)
    K = K.to(torch.float32)
    table, zplane, An = _face_setup(v, faces_t, Kinv)
    good = torch.isfinite(zplane[0]) & torch.isfinite(zplane[1]) & torch.isfinite(zplane[2]) & (An != 0)
    if cull_backfaces:
        good &= An < 0
    planes = clip_planes(K, height, width, near, GUARD_PIXELS)
    # vertices in front of the near plane (the same test as the clipper's) and inside the guard band
    uvf = _project(v, K)
    vin = v[:, 2] >= near
    vin &= (uvf >= -GUARD_PIXELS).all(1) & (uvf[:, 0] <= width + GUARD_PIXELS) & (uvf[:, 1] <= height + GUARD_PIXELS)
    vf = vin.index_select(0, faces_t.view(-1)).view(3, -1)
    fin = vf[0] & vf[1] & vf[2]
    fast = torch.nonzero(good & fin).squeeze(1)
    slow = torch.nonzero(good & ~fin).squeeze(1)
    uv = _snap(torch.where(vin[:, None], uvf, 0.0)).T.contiguous()   # (2, V)
    (ft,) = take(fast, faces_t)
    X = uv[0].index_select(0, ft.reshape(-1)).view(3, -1)           # (3, N)
    Y = uv[1].index_select(0, ft.reshape(-1)).view(3, -1)
    fid = fast
    if slow.numel():
        ctri, cfid = clip_triangles(v[faces.index_select(0, slow)], slow, planes)
        cuv = _snap(_project(ctri, K))                               # (M, 3, 2)
        X = torch.cat([X, cuv[..., 0].T], 1)
        Y = torch.cat([Y, cuv[..., 1].T], 1)
        fid = torch.cat([fid, cfid])
    ws = _Workspace.get(height, width, dev)
    ws.zbuf.fill_(LOW32)                                             # background: 1/z = 0, table row 0
    _draw(ws, X, Y, fid, zplane, height, width)
    _resolve(ws, table)
    ws.untile(ws.depth, height, width, out[0])
    ws.untile(ws.face, height, width, out[1])
    ws.untile(ws.bary, height, width, out[2])


# ----------------------------------------------------------------------------------------------- public
_FACES: dict = {}


def _prepared_faces(faces: torch.Tensor, device: torch.device):
    """``faces`` as int64 on ``device``, its transpose (3, F) and its index range, cached per faces tensor
    (identity and in-place version checked) so a render loop over one mesh prepares them once."""
    key = (id(faces), faces._version, str(device))
    hit = _FACES.get(key)
    if hit is not None and hit[0]() is faces:
        return hit[1:]
    f = faces.to(device=device, dtype=torch.int64)
    fmin, fmax = (int(f.min()), int(f.max())) if f.numel() else (0, -1)
    entry = (f, f.T.contiguous(), fmin, fmax)
    if len(_FACES) >= 4:
        _FACES.pop(next(iter(_FACES)))
    _FACES[key] = (weakref.ref(faces), *entry)
    return entry


def rasterize(vertices_cam: torch.Tensor, faces: torch.Tensor, K: torch.Tensor, image_size=(484, 648), *,
              near: float = 0.01, cull_backfaces: bool = False, out: Fragments | None = None,
              compiled: bool = False) -> Fragments:
    """Rasterize a triangle mesh seen by a pinhole camera.

    Args:
        vertices_cam: (V, 3) or (B, V, 3) float32, metres, camera frame (OpenCV: x right, y down, z forward).
        faces: (F, 3) int64 vertex indices (shared by the batch). Counter-clockwise as seen from the
            front (outward normal ``(v1 - v0) x (v2 - v0)``) for back-face culling.
        K: (3, 3) or (B, 3, 3) intrinsics, pixel centres at integer + 0.5; last row (0, 0, 1).
        image_size: (H, W) in pixels.
        near: near-plane distance in metres; geometry with z < near is clipped away.
        cull_backfaces: drop faces whose front side looks away from the camera.
        out: optional preallocated :class:`Fragments` of the right shapes and dtypes to write into (saves
            the allocation of the outputs in a render loop).
        compiled: run the per-view work as ``torch.compile`` kernels (:mod:`._raster_compiled`: the same
            results bit for bit, a batch in one pass; compiled on first use and cached on disk, see
            :mod:`.compiling`); without a working compiler the eager path runs (one logged warning).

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
        raise UsageError(f"vertices_cam: expected shape (V, 3) or (B, V, 3), got {tuple(vertices_cam.shape)}")
    if K.dim() not in (2, 3):
        raise UsageError(f"K: expected shape (3, 3) or (B, 3, 3), got {tuple(K.shape)}")
    if len(image_size) != 2 or int(image_size[0]) <= 0 or int(image_size[1]) <= 0:
        raise UsageError(f"image_size: expected (H, W) with positive sizes, got {tuple(image_size)}")
    if not near > 0:
        raise UsageError(f"near: expected a positive distance in metres, got {near}")
    height, width = int(image_size[0]), int(image_size[1])
    batched = vertices_cam.dim() == 3
    verts = vertices_cam if batched else vertices_cam[None]
    nb = verts.shape[0]
    Ks = K if K.dim() == 3 else K[None].expand(nb, 3, 3)
    if Ks.shape[0] != nb:
        raise UsageError(f"K: expected batch size {nb} to match vertices_cam, got {Ks.shape[0]}")
    last = Ks[:, 2].double().cpu().tolist()                            # allclose(., (0, 0, 1)), one transfer
    if not all(abs(x - y) <= 1e-8 + 1e-5 * y for row in last for x, y in zip(row, (0.0, 0.0, 1.0))):
        raise UsageError("K: expected last row (0, 0, 1)")
    faces, faces_t, fmin, fmax = _prepared_faces(faces, verts.device)
    if faces.numel() and (fmin < 0 or fmax >= verts.shape[1]):
        raise UsageError(f"faces: expected indices in [0, {verts.shape[1]}), got [{fmin}, {fmax}]")
    lead = (nb,) if batched else ()
    done = None
    if compiled and faces.numel():
        done = _rasterize_compiled(verts, faces, faces_t, Ks, height, width, near, cull_backfaces)
        if done is not None and out is None:
            return Fragments(*(x if batched else x[0] for x in done))
    if out is None:
        out = Fragments(depth=torch.empty(lead + (height, width), dtype=torch.float32, device=verts.device),
                        face_id=torch.empty(lead + (height, width), dtype=torch.int64, device=verts.device),
                        bary=torch.empty(lead + (height, width, 3), dtype=torch.float32, device=verts.device))
    else:
        for name, want, dt in (("depth", lead + (height, width), torch.float32),
                               ("face_id", lead + (height, width), torch.int64),
                               ("bary", lead + (height, width, 3), torch.float32)):
            got = getattr(out, name)
            if tuple(got.shape) != want or got.dtype != dt or got.device != verts.device:
                raise UsageError(f"out.{name}: expected {tuple(want)} {str(dt)[6:]} on {verts.device}, got "
                                 f"{tuple(got.shape)} {str(got.dtype)[6:]} on {got.device}")
    if done is not None:
        for name, x in zip(("depth", "face_id", "bary"), done):
            getattr(out, name).copy_(x if batched else x[0])
        return out
    for i in range(nb):
        views = (out.depth, out.face_id, out.bary) if not batched else (out.depth[i], out.face_id[i], out.bary[i])
        _rasterize_one(verts[i].to(torch.float32), faces, faces_t, Ks[i].to(verts.device), height, width, near,
                       cull_backfaces, views)
    return out


def _rasterize_compiled(verts, faces, faces_t, Ks, height, width, near, cull_backfaces):
    """The compiled path of :func:`rasterize`: (depth, face_id, bary) with a batch dimension, or None when no
    compiler works here (then the eager path runs)."""
    from . import compiling

    if not compiling.available(verts.device):
        return None
    from ._raster_compiled import rasterize_batch

    try:
        return rasterize_batch(verts.to(torch.float32), faces, faces_t, Ks.to(verts.device), height, width, near,
                               cull_backfaces)
    except compiling.CompileUnavailable:
        return None


PER = ("vertex", "corner", "face")
_BASE_DIMS = {"vertex": 2, "corner": 3, "face": 2}   # dims of unbatched attributes: (V, C), (F, 3, C), (F, C)
_NAMES = {"vertex": "V, C", "corner": "F, 3, C", "face": "F, C"}


def interpolate(attributes: torch.Tensor, faces: torch.Tensor | None, fragments: Fragments, *, per: str = "vertex",
                pixels: torch.Tensor | None = None) -> torch.Tensor:
    """Per-pixel values of per-vertex, per-face-corner or per-face attributes: the one face-to-pixel gather.

    Args:
        attributes: what each face carries, by ``per``. ``"vertex"``: (V, C) or (B, V, C) per-vertex values
            (normals, colours, positions, ...); ``"corner"``: (F, 3, C) or (B, F, 3, C) per face corner
            (texture coordinates, ...); both interpolated with the fragments' perspective-correct
            barycentrics. ``"face"``: (F, C) or (B, F, C) per-face values (colours, instance ids, face
            normals, per-face forms), copied exactly to each pixel of the face (any dtype, no arithmetic).
            Unbatched attributes serve every image of batched fragments.
        faces: (F, 3) int64, the faces given to :func:`rasterize`, for ``per="vertex"``; None otherwise.
        fragments: result of :func:`rasterize`.
        per: ``"vertex"`` (default), ``"corner"`` or ``"face"``.
        pixels: optional (N,) int64 indices into ``fragments.face_id.reshape(-1)``: gather only those.

    Returns:
        (..., H, W, C) (or (N, C) with ``pixels``) in the dtype of ``attributes``; 0 where no surface.

    One gather per pixel: the values are laid out once per face, ``(F + 1, 3C)`` (``(F + 1, C)`` per
    face) with a zero background row, and each pixel takes its face's row (:meth:`Fragments.face_rows`);
    the weighted sum ``b0 a0 + b1 a1 + b2 a2`` is evaluated in that order (bit-identical to
    ``(bary[..., None] * attributes[faces[face_id]]).sum(-2)``).
    """
    check_choice("per", per, PER)
    fid = fragments.face_id
    batched = fid.dim() == 3
    base = _BASE_DIMS[per]
    if per == "vertex":
        check_shape("faces", faces, [None, 3])
    elif faces is not None:
        raise UsageError(f"faces: expected None for per-{per} attributes (they are indexed by face already)")
    if not isinstance(attributes, torch.Tensor) or attributes.dim() not in ((base, base + 1) if batched else (base,)) \
            or (per == "corner" and attributes.shape[-2] != 3) \
            or (attributes.dim() == base + 1 and attributes.shape[0] != fid.shape[0]):
        want = f"({_NAMES[per]}) or ({fid.shape[0]}, {_NAMES[per]})" if batched else f"({_NAMES[per]})"
        got = tuple(attributes.shape) if isinstance(attributes, torch.Tensor) else type(attributes).__name__
        raise UsageError(f"attributes: expected shape {want} for per-{per} values of "
                         f"{'batched' if batched else 'unbatched'} fragments, got {got}")
    attributes = attributes.to(fid.device)
    c = attributes.shape[-1]
    if per == "vertex":
        faces = faces.to(device=fid.device, dtype=torch.int64)
        nf = faces.shape[0]
        table = attributes.index_select(-2, faces.view(-1)).reshape(attributes.shape[:-2] + (nf, 3 * c))
    elif per == "corner":
        nf = attributes.shape[-3]
        table = attributes.reshape(attributes.shape[:-3] + (nf, 3 * c))
    else:
        nf, table = attributes.shape[-2], attributes
    if batched and table.dim() == 2:
        table = table[None].expand(fid.shape[0], -1, -1)
    k = table.shape[-1]
    table = torch.cat([table, table.new_zeros(table.shape[:-2] + (1, k))], -2)     # row F: background
    idx = fragments.face_rows(nf)
    if batched:
        idx = idx + (torch.arange(fid.shape[0], device=fid.device) * (nf + 1)).view(-1, 1, 1)
    idx, shape = idx.reshape(-1), tuple(fid.shape)
    if pixels is not None:
        idx, shape = idx.index_select(0, pixels), tuple(pixels.shape)
    g = table.reshape(-1, k).index_select(0, idx)                          # (P, K)
    if per == "face":
        return g.view(shape + (c,))
    b = fragments.bary.reshape(-1, 3)
    if pixels is not None:
        b = b.index_select(0, pixels)
    b = b.to(g.dtype)
    out = g[:, 0:c] * b[:, 0:1]
    out += g[:, c:2 * c] * b[:, 1:2]
    out += g[:, 2 * c:] * b[:, 2:3]
    return out.view(shape + (c,))


def pixel_face_rows(face_id: torch.Tensor, num_faces: int) -> torch.Tensor:
    """(P,) int64: ``face_id`` flattened, background pixels mapped to ``num_faces`` (the row of a per-face
    table with one background row appended): the uncached, traceable form of :meth:`Fragments.face_rows`,
    for code compiled with ``torch.compile`` (eager code uses :func:`interpolate`)."""
    f = face_id.reshape(-1)
    return torch.where(f >= 0, f, num_faces)


def gather_channels(values: torch.Tensor, rows: torch.Tensor, bary: torch.Tensor | None = None) -> list[torch.Tensor]:
    """The gather of :func:`interpolate` channel by channel, for compiled kernels (one (P,) tensor per channel:
    the layout inductor vectorises; a (P, C) result vectorised over the small C axis ran 3.4x slower).

    ``values``: per-face (F, C) values (``bary`` None: copied, any dtype) or per-face-corner (F, 3, C) values
    interpolated with ``bary`` (P, 3) as ``b0 a0 + b1 a1 + b2 a2`` in that order (the same float operations
    as :func:`interpolate`); ``rows`` (P,) from :func:`pixel_face_rows` (background row F: 0). Returns C
    tensors (P,).
    """
    table = torch.cat([values, values.new_zeros((1,) + tuple(values.shape[1:]))])
    if bary is None:
        return [table[rows, c] for c in range(values.shape[-1])]
    b0, b1, b2 = bary[:, 0], bary[:, 1], bary[:, 2]
    return [table[rows, 0, c] * b0 + table[rows, 1, c] * b1 + table[rows, 2, c] * b2 for c in range(values.shape[-1])]
