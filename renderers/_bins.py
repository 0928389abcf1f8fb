"""Coverage and depth test of screen triangles into a tiled z-buffer (private to ``raster``).

The z-buffer holds one int64 key per pixel, ``bits(1 / z) << 32 | (2**32 - 1 - row)`` with ``row =
face + 1`` (0 = background): positive float32 values order like their bit patterns, so the largest key
is the nearest surface and, at equal depth, the smaller face id. It is stored in TILE x TILE tiles
(``(tiles, TILE * TILE)`` rows) so a whole tile can be read, maxed and written back as one row.

All edge tests are exact integer arithmetic on vertices snapped to 1/256 pixel (top-left fill rule):
- small triangles (bounding box < TILE pixels): one power-of-two (rows x cols) window per triangle, int32 edge
  functions relative to the window corner, laid out (window rows, window cols, triangles) so every
  broadcast runs along the long triangle axis, then one ``scatter_reduce(amax)``;
- large triangles: their bounding-box tiles; a tile hidden behind the farthest point of a triangle that
  fills it is skipped (conservative occlusion test); fully covered tiles need no edge test and go in
  layers holding at most one triangle per tile, each layer a dense gather / maximum / copy of tile rows
  (the first layer a plain copy); partly covered tiles are split into 8 x 8 quarters: quarters outside
  an edge are dropped, edges non-negative over a quarter become constant, and the rest go through the
  scatter with int32 edge functions where the crossing edges fit (int64 otherwise).
Large temporaries live in a reusable :class:`Scratch` (fresh pages are expensive on this class of VM).
"""

from __future__ import annotations

import torch

SUB = 8                     # subpixel bits
HALF = 1 << (SUB - 1)
TILE = 16
TT = TILE * TILE
CHUNK = 1 << 19             # candidate pixels per evaluation step (bounds memory)
LOW32 = (1 << 32) - 1
RECT_MIN_SAVING = 1 << 16   # a non-square window class must save this many candidates to be worth a launch


class Scratch:
    """Chunk-sized work buffers, reused across calls (one per device)."""

    def __init__(self, device):
        self.e32 = torch.empty(3 * CHUNK, dtype=torch.int32, device=device)
        self.m32 = torch.empty(CHUNK, dtype=torch.int32, device=device)
        self.e64 = torch.empty(3 * CHUNK, dtype=torch.int64, device=device)
        self.m64 = torch.empty(CHUNK, dtype=torch.int64, device=device)
        self.zf = torch.empty(CHUNK, dtype=torch.float32, device=device)
        self.key = torch.empty(CHUNK, dtype=torch.int64, device=device)
        self.idx = torch.empty(CHUNK, dtype=torch.int64, device=device)
        self.cur = torch.empty(CHUNK, dtype=torch.int64, device=device)


def _buf(b: torch.Tensor, *shape: int) -> torch.Tensor:
    n = 1
    for s in shape:
        n *= s
    return b[:n].view(*shape)


def tiled_index(rows: torch.Tensor, cols: torch.Tensor, ntx: int):
    """Row and column parts of the tiled flat index of pixel (row, col); index = rpart + cpart."""
    rpart = (rows >> 4) * (ntx * TT) + (rows & 15) * TILE
    cpart = (cols >> 4) * TT + (cols & 15)
    return rpart, cpart


def _keys_into(key: torch.Tensor, invz: torch.Tensor, fkey: torch.Tensor) -> torch.Tensor:
    key.copy_(invz.view(torch.int32))
    key <<= 32
    key |= fkey
    return key


def take(i: torch.Tensor, *xs: torch.Tensor):
    """``x[..., i]`` for each 1-D or 2-D x via index_select (much cheaper than advanced indexing on CPU); 2-D
    integer arrays gather through their flat view (index_select along dim 1 is slow for integers)."""
    out = []
    for x in xs:
        if x.dim() == 2 and not x.is_floating_point() and x.is_contiguous():
            flat = i[None, :] + torch.arange(0, x.numel(), x.shape[1], device=i.device)[:, None]
            out.append(x.view(-1).index_select(0, flat.view(-1)).view(x.shape[0], -1))
        else:
            out.append(x.index_select(x.dim() - 1, i))
    return out


_POW2 = {}


def _next_pow2(x: torch.Tensor) -> torch.Tensor:
    """Smallest power of two >= x for 1 <= x <= 32 (a table lookup)."""
    lut = _POW2.get(x.device)
    if lut is None:
        lut = _POW2[x.device] = torch.tensor([1] + [1 << (k - 1).bit_length() for k in range(1, 33)],
                                             dtype=x.dtype, device=x.device)
    return lut.index_select(0, x)


def edges(X: torch.Tensor, Y: torch.Tensor):
    """Edge functions E = A px + B py + C of ccw triangles given as (3, T) coordinates; the -1 bias of
    edges that are not top-left is folded into C so that inside is ``E >= 0``."""
    xi, yi, xj, yj = X, Y, X.roll(-1, 0), Y.roll(-1, 0)
    dx, dy = xj - xi, yj - yi
    top_left = ((dy == 0) & (dx > 0)) | (dy < 0)
    return yi - yj, dx, xi * yj - yi * xj - (~top_left).to(X.dtype)


def screen_boxes(X: torch.Tensor, Y: torch.Tensor, height: int, width: int):
    """Screen triangles X, Y (3, N) int64 (snapped subpixel) -> counter-clockwise X, Y, their pixel boxes
    lo_x, hi_x, lo_y, hi_y clamped to the image, ``small`` (unclamped box < TILE: int32-safe windows) and
    ``ok`` (non-degenerate, box not empty). Shared by the eager and the compiled rasterizer."""
    area = (X[1] - X[0]) * (Y[2] - Y[0]) - (Y[1] - Y[0]) * (X[2] - X[0])
    flip = area < 0
    X = torch.where(flip, X[[0, 2, 1]], X)
    Y = torch.where(flip, Y[[0, 2, 1]], Y)
    lo_x = -((HALF - torch.minimum(torch.minimum(X[0], X[1]), X[2])) >> SUB)
    hi_x = (torch.maximum(torch.maximum(X[0], X[1]), X[2]) - HALF) >> SUB
    lo_y = -((HALF - torch.minimum(torch.minimum(Y[0], Y[1]), Y[2])) >> SUB)
    hi_y = (torch.maximum(torch.maximum(Y[0], Y[1]), Y[2]) - HALF) >> SUB
    small = ((hi_x - lo_x) < TILE) & ((hi_y - lo_y) < TILE)
    lo_x, lo_y = lo_x.clamp(min=0), lo_y.clamp(min=0)
    hi_x, hi_y = hi_x.clamp(max=width - 1), hi_y.clamp(max=height - 1)
    ok = (area != 0) & (lo_x <= hi_x) & (lo_y <= hi_y)
    return X, Y, lo_x, hi_x, lo_y, hi_y, small, ok


def tile_tests(a, b, c, za, zb, zc, ox, oy):
    """Per (triangle, tile) pair: edge forms ``a, b, c`` (3, P) int64 and the 1/z plane ``za, zb, zc`` (P,) of
    the pair's triangle, the tile's first pixel ``ox, oy`` (P,) -> (``ec`` (3, P) edge values at that pixel
    centre, ``live`` (some pixel centre inside), ``full`` (all inside), ``z0`` 1/z at that pixel, ``zmin``,
    ``zmax`` 1/z over the tile). Shared by the eager and the compiled rasterizer."""
    ec = c + a * ((ox << SUB) + HALF) + b * ((oy << SUB) + HALF)
    da, db = a * ((TILE - 1) << SUB), b * ((TILE - 1) << SUB)
    emax = ec + da.clamp(min=0) + db.clamp(min=0)
    emin = ec + da.clamp(max=0) + db.clamp(max=0)
    live = (emax[0] >= 0) & (emax[1] >= 0) & (emax[2] >= 0)
    full = (emin[0] >= 0) & (emin[1] >= 0) & (emin[2] >= 0)
    z0 = zc + za * ox + zb * oy                                             # 1/z at the tile's first pixel
    zr1 = z0 + zb * (TILE - 1)
    zc1 = za * (TILE - 1)
    zmax = torch.maximum(torch.maximum(z0, z0 + zc1), torch.maximum(zr1, zr1 + zc1))
    zmin = torch.minimum(torch.minimum(z0, z0 + zc1), torch.minimum(zr1, zr1 + zc1))
    return ec, live, full, z0, zmin, zmax


def _scatter_windows(zflat, sc, A, B, C, z0, za, zb, fk, ox, oy, size, ntx, int64_edges, size_x=None, zoff=None):
    """Depth-test size x size_x windows at (ox, oy) (t,) into the flat tiled z-buffer with scatter(amax).

    A, B, C (3, t): edge functions relative to the window corner pixel centre offset (E at window pixel
    (r, c) = C + A * c * 256 + B * r * 256 with the corner's value in C); z0, za, zb (t,): 1/z at the corner
    and its steps per column / row; fk (t,) low key bits. ``zoff``: optional (rows, cols) (t,) offsets of the
    windows from the pixel where z0 holds (1/z at window pixel (r, c) is then (z0 + zb (r + rows)) + za (c +
    cols), the same float operations as for the whole window at the z0 pixel).
    """
    dev = A.device
    t = A.shape[1]
    sy, sx = size, size if size_x is None else size_x
    dt = torch.int64 if int64_edges else torch.int32
    ebuf, mbuf, sh = (sc.e64, sc.m64, 63) if int64_edges else (sc.e32, sc.m32, 31)
    step_r = torch.arange(sy, device=dev, dtype=dt) << SUB
    step_c = torch.arange(sx, device=dev, dtype=dt) << SUB
    erow = (B[:, None, :] * step_r[None, :, None] + C[:, None, :])[:, :, None, :]   # (3, sy, 1, t)
    ecol = (A[:, None, :] * step_c[None, :, None])[:, None, :, :]                   # (3, 1, sx, t)
    e = torch.add(erow, ecol, out=_buf(ebuf, 3, sy, sx, t))
    m = torch.bitwise_or(e[0], e[1], out=_buf(mbuf, sy, sx, t))
    m |= e[2]
    m >>= sh                                                                        # -1 outside, 0 inside
    ar_r, ar_c = torch.arange(sy, device=dev), torch.arange(sx, device=dev)
    if zoff is None:
        zrow = (z0[None, :] + zb[None, :] * ar_r[:, None])[:, None, :]
        zcol = (za[None, :] * ar_c[:, None])[None, :, :]
    else:
        zrow = (z0[None, :] + zb[None, :] * (ar_r[:, None] + zoff[0][None, :]))[:, None, :]
        zcol = (za[None, :] * (ar_c[:, None] + zoff[1][None, :]))[None, :, :]
    zf = torch.add(zrow, zcol, out=_buf(sc.zf, sy, sx, t))
    key = _keys_into(_buf(sc.key, sy, sx, t), zf, fk)
    key |= m
    rpart, cpart = tiled_index(oy[None, :] + ar_r[:, None], ox[None, :] + ar_c[:, None], ntx)
    idx = torch.add(rpart[:, None, :], cpart[None, :, :], out=_buf(sc.idx, sy, sx, t))
    zflat.scatter_reduce_(0, idx.view(-1), key.view(-1), "amax")


def small_classes(wx, wy):
    """Window classes of small triangles with boxes of (wx, wy) (T,) pixels: ``order`` (T,) sorting them by
    class, and the classes' codes (rows * 32 + cols) and counts in that order (lists)."""
    # window classes (rows, cols) in powers of two; classes that would save few candidates over square
    # windows are merged into those, so the number of classes (and of small kernel launches) stays low
    py, px = _next_pow2(wy), _next_pow2(wx)
    code = py * 32 + px
    codes = torch.arange(32 * 32, device=wx.device)
    cy, cx = codes // 32, codes % 32
    saved = torch.bincount(code, minlength=32 * 32) * (torch.maximum(cy, cx) ** 2 - cy * cx)
    sq = torch.maximum(py, px)
    code = torch.where((saved < RECT_MIN_SAVING).index_select(0, code), sq * 32 + sq, code)
    order = torch.argsort(code)
    sizes, counts = torch.unique_consecutive(code.index_select(0, order), return_counts=True)
    return order, sizes.tolist(), counts.tolist()


def raster_small(zflat, sc, X, Y, ox, oy, zpl, fk, sizes, counts, ntx):
    """Small triangles sorted by window class (:func:`small_classes`). X, Y (3, T) int64 snapped ccw
    vertices; windows at (ox, oy) (T,); zpl (3, T) = (a, b, c) of 1/z = a u + b v + c; fk (T,) low key bits."""
    # vertices relative to the window corner in subpixel units: small, exact in int32
    xl = (X - (ox << SUB)).to(torch.int32)
    yl = (Y - (oy << SUB)).to(torch.int32)
    A, B, C = edges(xl, yl)
    C += A * HALF + B * HALF                                # E at the first pixel centre of the window
    z0 = zpl[2] + zpl[0] * ox + zpl[1] * oy
    st = 0
    for code_, cnt in zip(sizes, counts):
        sy, sx = code_ // 32, code_ % 32
        step = max(1, CHUNK // (sy * sx))
        for c0 in range(st, st + cnt, step):
            s = slice(c0, min(c0 + step, st + cnt))
            _scatter_windows(zflat, sc, A[:, s], B[:, s], C[:, s], z0[s], zpl[0, s], zpl[1, s], fk[s], ox[s], oy[s],
                             sy, ntx, False, sx)
        st += cnt


def raster_large(ztiles, sc, X, Y, lo_x, hi_x, lo_y, hi_y, zpl, fkey, ntx, fresh=True):
    """Large triangles (same arguments as :func:`raster_small`, boxes given by lo/hi pixel bounds);
    ``fresh``: the buffer holds only background (nothing drawn yet)."""
    dev = X.device
    A, B, C = edges(X, Y)                                                  # (3, T) int64
    t0x, t0y = lo_x >> 4, lo_y >> 4
    ntx_t = (hi_x >> 4) - t0x + 1
    cnt = ntx_t * ((hi_y >> 4) - t0y + 1)
    tri = torch.repeat_interleave(torch.arange(X.shape[1], device=dev), cnt)
    k = torch.arange(tri.numel(), device=dev) - (torch.cumsum(cnt, 0) - cnt).index_select(0, tri)
    ntx_p = ntx_t.index_select(0, tri)
    tx = t0x.index_select(0, tri) + k % ntx_p
    ty = t0y.index_select(0, tri) + k // ntx_p
    ox, oy = tx * TILE, ty * TILE
    a, b, c = take(tri, A, B, C)                                            # (3, P)
    zp = zpl.index_select(1, tri)
    # E at the tile's first pixel centre, coverage over the tile's pixel centres, the 1/z range
    ec, live, full, z0, zmin, zmax = tile_tests(a, b, c, zp[0], zp[1], zp[2], ox, oy)
    # occlusion: a pair whose nearest point is behind the farthest point of a tile-filling pair is hidden
    tid = ty * ntx + tx
    occ = torch.zeros(ztiles.shape[0], dtype=zmin.dtype, device=dev)
    occ.scatter_reduce_(0, tid[full], zmin[full], "amax")
    vis = live & (zmax >= occ[tid] * (1.0 - 1e-6))
    fk = fkey.index_select(0, tri)
    # partial tiles and the rare deep layers of full tiles: scatter; int64 edge functions
    part = torch.nonzero(vis & ~full).squeeze(1)
    # full tiles: layers with one triangle per tile, dense row maximum (no edge test)
    fs = torch.nonzero(vis & full).squeeze(1)
    if fs.numel():
        tid_f = tid.index_select(0, fs)
        order = torch.argsort(tid_f, stable=True)
        tid_s = tid_f.index_select(0, order)
        first = torch.ones_like(tid_s, dtype=torch.bool)
        first[1:] = tid_s[1:] != tid_s[:-1]
        pos = torch.arange(tid_s.numel(), device=dev)
        rank = pos - torch.cummax(torch.where(first, pos, 0), 0).values
        lorder = torch.argsort(rank, stable=True)
        pairs = fs[order.index_select(0, lorder)]
        _, counts = torch.unique_consecutive(rank.index_select(0, lorder), return_counts=True)
        ar = torch.arange(TILE, device=dev)
        step = CHUNK // TT
        st = 0
        for layer, n_layer in enumerate(counts.tolist()):
            if n_layer < 64:                                    # thin layers: cheaper through the scatter path
                part = torch.cat([part, pairs[st:]])
                break
            for c0 in range(st, st + n_layer, step):
                sel = pairs[c0:min(c0 + step, st + n_layer)]
                t = sel.numel()
                zrow = (z0[sel, None] + zp[1, sel, None] * ar)[:, :, None]
                zcol = (zp[0, sel, None] * ar)[:, None, :]
                zf = torch.add(zrow, zcol, out=_buf(sc.zf, t, TILE, TILE))
                key = _keys_into(_buf(sc.key, t, TILE, TILE), zf, fk.index_select(0, sel)[:, None, None]).view(t, TT)
                tids = tid.index_select(0, sel)
                if layer == 0 and fresh:                        # buffer holds only background there
                    ztiles.index_copy_(0, tids, key)
                    continue
                cur = torch.index_select(ztiles, 0, tids, out=_buf(sc.cur, t, TT))
                torch.maximum(cur, key, out=cur)
                ztiles.index_copy_(0, tids, cur)
            st += n_layer
    if part.numel():
        _scatter_quads(ztiles.view(-1), sc, part, a, b, ec, z0, zp, fk, ox, oy, ntx)


QUAD = TILE // 2
INT32_SPAN = (1 << 31) // (2 * QUAD << SUB)   # |a| + |b| below this: an edge crossing a quad fits in int32


def _scatter_quads(zflat, sc, part, a, b, ec, z0, zp, fk, ox, oy, ntx):
    """Partly covered tiles ``part`` (indices into the tile pairs) as QUAD x QUAD quarters: quarters outside
    an edge are dropped, edges that are non-negative over a quarter become the constant 0, and the quarters
    whose crossing edges fit go through the int32 window path (the rest through int64)."""
    dev = a.device
    pa, pb, pe = take(part, a, b, ec)                                       # (3, p) int64
    pz0, pza, pzb, pfk, pox, poy = take(part, z0, zp[0], zp[1], fk, ox, oy)
    q = torch.arange(4, device=dev)
    qr, qc = (q >> 1) * QUAD, (q & 1) * QUAD                                # quarter offsets in the tile
    eq = pe[:, :, None] + pa[:, :, None] * (qc << SUB) + pb[:, :, None] * (qr << SUB)   # (3, p, 4)
    da, db = pa * ((QUAD - 1) << SUB), pb * ((QUAD - 1) << SUB)
    emax = eq + (da.clamp(min=0) + db.clamp(min=0))[:, :, None]
    inner = eq + (da.clamp(max=0) + db.clamp(max=0))[:, :, None] >= 0       # edge inside over the quarter
    live = (emax[0] >= 0) & (emax[1] >= 0) & (emax[2] >= 0)                 # (p, 4)
    fits = ((pa.abs() + pb.abs()) < INT32_SPAN)[:, :, None] | inner
    fits = fits[0] & fits[1] & fits[2]
    zero = torch.zeros((), dtype=pa.dtype, device=dev)
    A = torch.where(inner, zero, pa[:, :, None]).view(3, -1)
    B = torch.where(inner, zero, pb[:, :, None]).view(3, -1)
    C = torch.where(inner, zero, eq).view(3, -1)
    item = torch.arange(part.numel(), device=dev)[:, None].expand(-1, 4).reshape(-1)
    qrs, qcs = qr.repeat(part.numel()), qc.repeat(part.numel())
    step = CHUNK // (QUAD * QUAD)
    for sel, wide in ((torch.nonzero((live & fits).view(-1)).squeeze(1), False),
                      (torch.nonzero((live & ~fits).view(-1)).squeeze(1), True)):
        if sel.numel() == 0:
            continue
        As, Bs, Cs = take(sel, A, B, C)
        if not wide:
            As, Bs, Cs = As.to(torch.int32), Bs.to(torch.int32), Cs.to(torch.int32)
        it, rs, cs = take(sel, item, qrs, qcs)
        z0s, zas, zbs, fks, oxs, oys = take(it, pz0, pza, pzb, pfk, pox, poy)
        for c0 in range(0, sel.numel(), step):
            s_ = slice(c0, c0 + step)
            _scatter_windows(zflat, sc, As[:, s_], Bs[:, s_], Cs[:, s_], z0s[s_], zas[s_], zbs[s_], fks[s_],
                             oxs[s_] + cs[s_], oys[s_] + rs[s_], QUAD, ntx, wide, zoff=(rs[s_], cs[s_]))
