"""The rasterizer's per-view work as a few ``torch.compile`` kernels (private to ``raster``; opt-in).

Same results as the eager path of :mod:`.raster`, bit for bit (depth, face id and barycentrics; tests
check ``torch.equal`` on the job's views and on random scenes): every kernel evaluates the same float32
operations in the same order, and where the eager code uses a fused multiply-add (CPU ``add_(alpha=)`` and
``addcmul``) the kernels compute it exactly rounded in float64 (:func:`_fma`: exact product, round-to-odd
sum, then float32). The edge tests are the same exact integer
arithmetic on vertices snapped to 1/256 pixel, so coverage and depth keys are identical by construction.

What differs is the shape of the work, so that inductor can fuse it (a few loops instead of ~1800 eager
ops per view; see docs/DESIGN.md "Compiled fast path"):

* the z-buffer is one padded image per view, ``(nty * 16, ntx * 16)`` int64 keys in row-major order (the
  eager path stores the same pixels as 16 x 16 tiles); the padding pixels beyond the image are written
  exactly as the eager path writes them, because the resolve step reads them (a tile whose 256 keys hold
  one face uses that face's per-tile forms, others per-pixel forms: eager's two formulas);
* small triangles: one flat list of candidate pixels over all their windows (eager's window sizes: power-
  of-two rows x columns, classes that save few candidates merged into squares, decided per image), one
  kernel computing every candidate's key and pixel index, then one ``scatter_reduce(amax)``;
* large triangles: their (triangle, tile) pairs with the same conservative occlusion test; visible pairs
  as whole 16 x 16 tiles with the edge tests, one ``scatter_reduce``;
* the resolve step writes depth, face id and barycentrics straight into the (H, W) images;
* a batch of views (same faces, one camera each) runs through the same few kernels at once.

The kernels are compiled with ``dynamic=True`` on first use (:mod:`.compiling`) and never see empty inputs,
so per-frame triangle counts do not recompile.
"""

from __future__ import annotations

import torch

from ._bins import HALF, LOW32, RECT_MIN_SAVING, SUB, TILE, edges, screen_boxes, tile_tests
from ._clip import clip_planes, clip_triangles
from .compiling import kernel
from .raster import GUARD_PIXELS, _cross3, _project

__all__ = ["rasterize_batch"]


def _fma(a: torch.Tensor, b: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
    """``a * b + c`` rounded once, as the eager CPU kernels' fused multiply-add (float32 in and out).

    The product is exact in float64; the float64 sum is made round-to-odd (TwoSum gives its rounding error
    ``e``; a nonzero error with an even last bit moves the sum one step towards ``e``), and rounding that
    to float32 is then the correctly rounded ``a * b + c`` (53 >= 2 * 24 + 2 bits). A plain float64 sum
    would round twice: wrong when the product lies on a float32 midpoint and ``c`` is tiny, which products
    with small integers (pixel coordinates) often do.
    """
    p = a.double() * b.double()
    cd = c.double()
    s = p + cd
    bb = s - p
    e = (p - (s - bb)) + (cd - bb)                                          # s + e == p + c exactly
    bits = s.view(torch.int64)
    odd = torch.where((e != 0) & ((bits & 1) == 0), bits + torch.where((e > 0) == (s > 0), 1, -1), bits)
    return odd.view(torch.float64).float()


# ----------------------------------------------------------------------------------------------- kernels
def _classify(X: torch.Tensor, Y: torch.Tensor, height: int, width: int):
    """Screen triangles X, Y (3, N) int64 (snapped) -> counter-clockwise X, Y, pixel box (4, N) = (lo_x, hi_x,
    lo_y, hi_y) clamped to the image, ``small`` (unclamped box < TILE) and ``ok`` (non-degenerate, box not
    empty). The same operations as ``raster._draw`` (:func:`._bins.screen_boxes`)."""
    X, Y, lo_x, hi_x, lo_y, hi_y, small, ok = screen_boxes(X, Y, height, width)
    return X, Y, torch.stack([lo_x, hi_x, lo_y, hi_y]), small, ok


def _front(v: torch.Tensor, faces_t: torch.Tensor, K: torch.Tensor, Kinv: torch.Tensor, near: float, height: int,
           width: int, cull: torch.Tensor):
    """Per image and face: ``raster._face_setup`` (table (B, F + 1, 8), zplane), the projection and
    snapping of the vertices, and :func:`_classify` of the faces whose vertices all lie in front of the near
    plane and inside the guard band; ``cull`` (0-d bool tensor) drops back faces. v (B, V, 3), K / Kinv
    (B, 3, 3). Per-face outputs run over the B * F faces of all images (image-major): zplane (3, B * F),
    X, Y (3, B * F), flags small / large (drawable) and ``slow`` (to clip)."""
    nb, nf = v.shape[0], faces_t.shape[1]
    vt = v.transpose(1, 2)                                                  # (B, 3, V)
    a, b, c = vt[:, :, faces_t[0]], vt[:, :, faces_t[1]], vt[:, :, faces_t[2]]   # (B, 3, F)
    a, b, c = a.transpose(0, 1), b.transpose(0, 1), c.transpose(0, 1)       # (3, B, F)
    e1, e2 = b - a, c - a
    n = _cross3(e1, e2)
    An = (a * n).sum(0)                                                     # (B, F)
    q = torch.stack([n, _cross3(e2, a), _cross3(a, e1)])   # (3 forms, 3, B, F)
    k = Kinv[:, :, :, None]                                                 # (B, 3, 3, 1)
    cu = q[:, 0] * k[:, 0, 0]
    cv = _fma(q[:, 1], k[:, 1, 1], q[:, 0] * k[:, 0, 1])
    c0 = _fma(q[:, 1], k[:, 1, 2], q[:, 0] * k[:, 0, 2])
    c0 = ((c0 + q[:, 2]) + cu * 0.5) + cv * 0.5
    lin = torch.stack([cu, cv, c0], 1) / An                                 # (3 forms, 3 coefs, B, F)
    rows = lin[1:].reshape(6, nb, nf).permute(1, 2, 0)                      # (B, F, 6)
    one = torch.ones(nb, nf, 1, dtype=v.dtype, device=v.device)
    table = torch.cat([torch.zeros(nb, 1, 8, dtype=v.dtype, device=v.device),
                       torch.cat([rows, one, torch.zeros_like(one)], 2)], 1)  # (B, F + 1, 8)
    zplane = lin[0]                                                         # (3, B, F)
    good = torch.isfinite(zplane[0]) & torch.isfinite(zplane[1]) & torch.isfinite(zplane[2]) & (An != 0)
    good = good & ((An < 0) | ~cull)
    z = v[..., 2]
    kk = K[:, :, :, None]
    u = (v[..., 0] * kk[:, 0, 0] + v[..., 1] * kk[:, 0, 1]) / z + kk[:, 0, 2]
    w = (v[..., 1] * kk[:, 1, 1]) / z + kk[:, 1, 2]
    vin = (z >= near) & (u >= -GUARD_PIXELS) & (w >= -GUARD_PIXELS) & (u <= width + GUARD_PIXELS) \
        & (w <= height + GUARD_PIXELS)
    su = torch.round(torch.where(vin, u, 0.0) * float(1 << SUB)).to(torch.int64)     # (B, V)
    sv = torch.round(torch.where(vin, w, 0.0) * float(1 << SUB)).to(torch.int64)
    fin = vin[:, faces_t[0]] & vin[:, faces_t[1]] & vin[:, faces_t[2]]
    X = su[:, faces_t].transpose(0, 1).reshape(3, nb * nf)
    Y = sv[:, faces_t].transpose(0, 1).reshape(3, nb * nf)
    X, Y, box, small, ok = _classify(X, Y, height, width)
    ok = ok & (good & fin).reshape(-1)
    return table, zplane.reshape(3, nb * nf), X, Y, box, small & ok, ~small & ok, (good & ~fin).reshape(-1)


def _small_windows(box: torch.Tensor, img: torch.Tensor, nb: int):
    """Eager's window of each small triangle (``_bins.small_classes``, decided per image): rows and columns
    powers of two of the box, a class that would save fewer than RECT_MIN_SAVING candidates over square
    windows made square. Returns candidate counts (T,) and log2 of the columns (T,)."""
    wx, wy = box[1] - box[0] + 1, box[3] - box[2] + 1
    lut = torch.tensor([1] + [1 << (i - 1).bit_length() for i in range(1, 33)], dtype=torch.int64, device=box.device)
    py, px = lut[wy], lut[wx]
    code = py * 32 + px + img * 1024
    count = torch.zeros(nb * 1024, dtype=torch.int64, device=box.device).scatter_add_(0, code, torch.ones_like(code))
    codes = torch.arange(nb * 1024, device=box.device) % 1024
    cy, cx = codes // 32, codes % 32
    saved = count * (torch.maximum(cy, cx) ** 2 - cy * cx)
    sq = torch.maximum(py, px)
    square = saved[code] < RECT_MIN_SAVING
    py, px = torch.where(square, sq, py), torch.where(square, sq, px)
    lc = (px == 2).long() + (px == 4).long() * 2 + (px == 8).long() * 3 + (px == 16).long() * 4
    return py * px, lc


def _small_keys(tri, start, lc, X, Y, box, img, gid, zplane, nf: int, pw: int, plane: int):
    """Key and flat z-buffer index of every candidate pixel of the small triangles' windows (flat list:
    candidate j belongs to triangle ``tri[j]``, window pixel ``j - start[tri]`` in rows of 2**lc; ``gid``: the
    triangles' faces as indices into the B * F faces of all images)."""
    j = torch.arange(tri.shape[0], device=tri.device)
    loc = j - start[tri]
    lt = lc[tri]
    r = loc >> lt
    c = loc & ((1 << lt) - 1)
    ox, oy = box[0][tri], box[2][tri]
    px = ((ox + c) << SUB) + HALF
    py = ((oy + r) << SUB) + HALF
    A, B, C = edges(X, Y)                                                  # exact int64: the same E values
    a, b_, c_ = A[:, tri], B[:, tri], C[:, tri]
    e = a * px + b_ * py + c_                                               # (3, n)
    inside = (e[0] >= 0) & (e[1] >= 0) & (e[2] >= 0)
    b, g = img[tri], gid[tri]
    za, zb, zc = zplane[0][g], zplane[1][g], zplane[2][g]
    z0 = zc + za * ox + zb * oy
    zf = (z0 + zb * r) + za * c
    key = (zf.view(torch.int32).to(torch.int64) << 32) | (LOW32 - (g - b * nf + 1))
    return torch.where(inside, key, -1), b * plane + (oy + r) * pw + (ox + c)


def _large_pairs(tri, X, Y, box, img, gid, zplane, nf: int, ntx: int, nt: int):
    """Per (triangle, tile) pair of the large triangles (pair p: triangle ``tri[p]``, its k-th box tile):
    edge forms at the tile's first pixel centre, 1/z there and its steps, the tile id (image * nt + tile),
    ``live`` (some edge-inside point), ``full`` (all inside), the tile's 1/z range; as ``_bins.raster_large``."""
    A, B, C = edges(X, Y)
    t0x, t0y = box[0] >> 4, box[2] >> 4
    ntx_t = (box[1] >> 4) - t0x + 1
    cnt = ntx_t * ((box[3] >> 4) - t0y + 1)
    start = torch.cumsum(cnt, 0) - cnt
    k = torch.arange(tri.shape[0], device=tri.device) - start[tri]
    ntp = ntx_t[tri]
    tx = t0x[tri] + k % ntp
    ty = t0y[tri] + k // ntp
    ox, oy = tx * TILE, ty * TILE
    a, b, c = A[:, tri], B[:, tri], C[:, tri]
    im, g = img[tri], gid[tri]
    za, zb, zc = zplane[0][g], zplane[1][g], zplane[2][g]
    ec, live, full, z0, zmin, zmax = tile_tests(a, b, c, za, zb, zc, ox, oy)
    tid = im * nt + ty * ntx + tx
    return a, b, ec, z0, za, zb, LOW32 - (g - im * nf + 1), tid, live, full, zmin, zmax


def _tile_keys(sel, a, b, ec, z0, za, zb, fk, tid, ntx: int, nt: int, pw: int, plane: int):
    """Keys and flat z-buffer indices of the 16 x 16 pixels of pairs ``sel`` (n,) -> (n * 256,); pixels
    outside the triangle get key -1 (the same exact edge test as everywhere; a fully covered tile passes
    it at every pixel)."""
    r = torch.arange(TILE, device=sel.device).repeat_interleave(TILE)[None, :]        # (1, 256)
    c = torch.arange(TILE, device=sel.device).repeat(TILE)[None, :]
    zf = (z0[sel][:, None] + zb[sel][:, None] * r) + za[sel][:, None] * c
    key = (zf.view(torch.int32).to(torch.int64) << 32) | fk[sel][:, None]
    inside = None
    for k in range(3):
        e = ec[k][sel][:, None] + a[k][sel][:, None] * (c << SUB) + b[k][sel][:, None] * (r << SUB)
        inside = (e >= 0) if inside is None else inside & (e >= 0)
    key = torch.where(inside, key, -1)
    t = tid[sel][:, None]
    im, tl = t // nt, t % nt
    idx = im * plane + ((tl // ntx) * TILE + r) * pw + (tl % ntx) * TILE + c
    return key.reshape(-1), idx.reshape(-1)


def _resolve(zimg: torch.Tensor, table: torch.Tensor, height: int, width: int):
    """``raster._resolve`` + untile, bit for bit, for one image: padded image-layout keys (nty * 16, ntx * 16)
    and its face table (F + 1, 8) -> depth (H, W), face id (H, W), barycentrics (H, W, 3)."""
    ph, pw = zimg.shape
    ib = (~zimg) & LOW32                                                    # table row: 0 = background
    ib4 = ib.view(ph // TILE, TILE, pw // TILE, TILE)
    first = ib4[:, 0, :, 0]                                                 # (nty, ntx)
    uniform = (ib4 == first[:, None, :, None]).all(3).all(1)                # one face holds the whole tile
    dev = zimg.device
    y = torch.arange(height, device=dev)[:, None]
    x = torch.arange(width, device=dev)[None, :]
    key = zimg[:height, :width]
    row = ib[:height, :width]
    d = 1.0 / (key >> 32).to(torch.int32).view(torch.float32).clamp(min=1e-30)
    uni = uniform[y >> 4, x >> 4]
    rown = torch.where(uni, first[y >> 4, x >> 4], row)
    g = [table[rown, j] for j in range(7)]
    uf, vf = x.to(torch.float32), y.to(torch.float32)
    tu, tv = ((x >> 4) * TILE).to(torch.float32), ((y >> 4) * TILE).to(torch.float32)
    lu, lv = (x & 15).to(torch.float32), (y & 15).to(torch.float32)
    bs = []
    zero = torch.zeros((), dtype=torch.float32, device=dev)
    for j in (1, 2):
        cu, cv, c0 = g[3 * j - 3], g[3 * j - 2], g[3 * j - 1]
        # eager, one face per tile: fma(cv, lv, fma(cu, lu, (c0 + cu tu) + cv tv)) (addcmul twice);
        # per pixel: fma(cv, v, cu u) + c0 (mul, addcmul, add). One pair of FMAs serves both:
        # fma(cu, u, 0) == cu * u rounded once.
        inner = _fma(cu, torch.where(uni, lu, uf), torch.where(uni, (c0 + cu * tu) + cv * tv, zero))
        w = _fma(cv, torch.where(uni, lv, vf), inner)
        bs.append(torch.where(uni, w, w + c0) * d)
    b0 = (g[6] - bs[0]) - bs[1]
    return d * g[6], row - 1, torch.stack([b0, bs[0], bs[1]], -1)


_K_FRONT, _K_CLASSIFY, _K_SMALL_WIN, _K_SMALL, _K_PAIRS, _K_TILES, _K_RESOLVE = (
    kernel(f) for f in (_front, _classify, _small_windows, _small_keys, _large_pairs, _tile_keys, _resolve))


# ------------------------------------------------------------------------------------------------ driver
class _Buffers:
    """The padded key images of one (batch, height, width, device), reused across calls."""

    _cache: dict = {}

    @classmethod
    def get(cls, nb: int, height: int, width: int, device: torch.device) -> torch.Tensor:
        key = (nb, height, width, str(device))
        buf = cls._cache.get(key)
        if buf is None:
            if len(cls._cache) >= 4:
                cls._cache.pop(next(iter(cls._cache)))
            nty, ntx = (height + TILE - 1) // TILE + 1, (width + TILE - 1) // TILE + 1
            buf = cls._cache[key] = torch.empty(nb, nty * TILE, ntx * TILE, dtype=torch.int64, device=device)
        return buf


def rasterize_batch(verts: torch.Tensor, faces: torch.Tensor, faces_t: torch.Tensor, Ks: torch.Tensor, height: int,
                    width: int, near: float, cull_backfaces: bool):
    """Rasterize B views of one mesh: verts (B, V, 3) float32 camera frame, faces (F, 3) / faces_t (3, F)
    int64 (F >= 1), Ks (B, 3, 3) float32 or float64 on the device of ``verts`` (arguments checked by
    ``raster.rasterize``). Returns depth (B, H, W), face id (B, H, W), barycentrics (B, H, W, 3), equal to
    ``raster.rasterize`` view by view."""
    dev = verts.device
    nb, nf = verts.shape[0], faces.shape[0]
    Kinv = torch.stack([torch.linalg.inv(K.to(torch.float64)).to(torch.float32) for K in Ks])   # as eager
    Ks = Ks.to(torch.float32)
    cull = torch.tensor(bool(cull_backfaces), device=dev)
    table, zplane, X, Y, box, small, large, slow = _K_FRONT(verts, faces_t, Ks, Kinv, float(near), height, width, cull)
    zimg = _Buffers.get(nb, height, width, dev)
    zimg.fill_(LOW32)                                                       # background: 1/z = 0, row 0
    nty, ntx = zimg.shape[1] // TILE, zimg.shape[2] // TILE
    pw, plane, nt = zimg.shape[2], zimg.shape[1] * zimg.shape[2], nty * ntx
    zflat = zimg.view(-1)
    groups = []                                                   # (X, Y, box, image, face in B * F) per kind
    for mask in (small, large):
        sel = torch.nonzero(mask).squeeze(1)
        groups.append([X[:, sel], Y[:, sel], box[:, sel], sel // nf, sel])
    sl = torch.nonzero(slow).squeeze(1)
    if sl.numel():
        for b in range(nb):
            mine = sl[(sl >= b * nf) & (sl < (b + 1) * nf)] - b * nf
            if not mine.numel():
                continue
            ctri, cfid = clip_triangles(verts[b][faces.index_select(0, mine)], mine,
                                        clip_planes(Ks[b], height, width, near, GUARD_PIXELS))
            if not cfid.numel():
                continue
            cuv = torch.round(_project(ctri, Ks[b]) * float(1 << SUB)).to(torch.int64)   # (M, 3, 2)
            cX, cY, cbox, csmall, cok = _K_CLASSIFY(cuv[..., 0].T.contiguous(), cuv[..., 1].T.contiguous(),
                                                    height, width)
            for g, m in zip(groups, (cok & csmall, cok & ~csmall)):
                s = torch.nonzero(m).squeeze(1)
                new = (cX[:, s], cY[:, s], cbox[:, s], torch.full_like(s, b), cfid[s] + b * nf)
                g[:] = [torch.cat([old, x], -1) for old, x in zip(g, new)]
    (sX, sY, sbox, simg, sgid), (lX, lY, lbox, limg, lgid) = groups
    if lgid.numel():
        cnt = ((lbox[1] >> 4) - (lbox[0] >> 4) + 1) * ((lbox[3] >> 4) - (lbox[2] >> 4) + 1)
        tri = torch.repeat_interleave(torch.arange(lgid.numel(), device=dev), cnt)
        a, b, ec, z0, za, zb, fk, tid, live, full, zmin, zmax = _K_PAIRS(tri, lX, lY, lbox, limg, lgid, zplane, nf,
                                                                        ntx, nt)
        occ = torch.zeros(nb * nt, dtype=zmin.dtype, device=dev)
        occ.scatter_reduce_(0, tid[full], zmin[full], "amax")
        sel = torch.nonzero(live & (zmax >= occ[tid] * (1.0 - 1e-6))).squeeze(1)
        if sel.numel():
            key, idx = _K_TILES(sel, a, b, ec, z0, za, zb, fk, tid, ntx, nt, pw, plane)
            zflat.scatter_reduce_(0, idx, key, "amax")
    if sgid.numel():
        cnt, lc = _K_SMALL_WIN(sbox, simg, nb)
        start = torch.cumsum(cnt, 0) - cnt
        tri = torch.repeat_interleave(torch.arange(sgid.numel(), device=dev), cnt)
        key, idx = _K_SMALL(tri, start, lc, sX, sY, sbox, simg, sgid, zplane, nf, pw, plane)
        zflat.scatter_reduce_(0, idx, key, "amax")
    out = [_K_RESOLVE(zimg[b], table[b], height, width) for b in range(nb)]
    return tuple(torch.stack(x) if nb > 1 else x[0][None] for x in zip(*out))
