"""Coverage and depth test of screen triangles into a tiled z-buffer (private to ``raster``).

The z-buffer holds one int64 key per pixel, ``bits(1 / z) << 32 | (2**32 - 1 - row)`` with ``row =
face + 1`` (0 = background): positive float32 values order like their bit patterns, so the largest key
is the nearest surface and, at equal depth, the smaller face id. It is stored in TILE x TILE tiles
(``(tiles, TILE * TILE)`` rows) so a whole tile can be read, maxed and written back as one row.

All edge tests are exact integer arithmetic on vertices snapped to 1/256 pixel (top-left fill rule):
- small triangles (bounding box < TILE pixels): one power-of-two window per triangle, int32 edge
  functions relative to the window corner, laid out (window rows, window cols, triangles) so every
  broadcast runs along the long triangle axis, then one ``scatter_reduce(amax)``;
- large triangles: their bounding-box tiles, without an edge test where the tile is fully inside,
  with int64 edge functions where it is partly inside; processed in layers holding at most one triangle
  per tile, each layer a dense gather / maximum / copy of tile rows (no scatter).
Large temporaries live in a reusable :class:`Scratch` (fresh pages are expensive on this class of VM).
"""

from __future__ import annotations

import torch

SUB = 8                     # subpixel bits
HALF = 1 << (SUB - 1)
TILE = 16
TT = TILE * TILE
CHUNK = 1 << 17             # candidate pixels per evaluation step (bounds memory, stays in cache)
LOW32 = (1 << 32) - 1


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


def _next_pow2(x: torch.Tensor) -> torch.Tensor:
    p = torch.ones_like(x)
    for _ in range(4):
        p = torch.where(p < x, p * 2, p)
    return p


def _edges(X: torch.Tensor, Y: torch.Tensor):
    """Edge functions E = A px + B py + C of ccw triangles given as (3, T) coordinates; the -1 bias of
    edges that are not top-left is folded into C so that inside is ``E >= 0``."""
    i, j = [0, 1, 2], [1, 2, 0]
    xi, yi, xj, yj = X[i], Y[i], X[j], Y[j]
    dx, dy = xj - xi, yj - yi
    top_left = ((dy == 0) & (dx > 0)) | (dy < 0)
    return yi - yj, dx, xi * yj - yi * xj - (~top_left).to(X.dtype)


def raster_small(zflat, sc, X, Y, lo_x, lo_y, wx, wy, zpl, fkey, ntx):
    """Small triangles. X, Y (3, T) int64 snapped ccw vertices; windows at (lo_x, lo_y) (T,) covering
    (wx, wy) pixels; zpl (3, T) = (a, b, c) of 1/z = a u + b v + c; fkey (T,) low key bits."""
    dev = X.device
    code = _next_pow2(wy) * 32 + _next_pow2(wx)
    order = torch.argsort(code)
    uniq, counts = torch.unique_consecutive(code[order], return_counts=True)
    st = 0
    for cval, cnt in zip(uniq.tolist(), counts.tolist()):
        sy, sx = cval // 32, cval % 32
        step = max(1, CHUNK // (sy * sx))
        pc = torch.arange(sx, device=dev, dtype=torch.int32)
        pr = torch.arange(sy, device=dev, dtype=torch.int32)
        for c0 in range(st, st + cnt, step):
            sel = order[c0:min(c0 + step, st + cnt)]
            t = sel.numel()
            ox, oy = lo_x[sel], lo_y[sel]
            # vertices relative to the window corner in subpixel units: small, exact in int32
            xl = (X[:, sel] - (ox << SUB)).to(torch.int32)
            yl = (Y[:, sel] - (oy << SUB)).to(torch.int32)
            A, B, C = _edges(xl, yl)                                        # (3, t) int32
            erow = (B[:, None, :] * (pr * (1 << SUB) + HALF)[None, :, None] + C[:, None, :])[:, :, None, :]
            ecol = (A[:, None, :] * (pc * (1 << SUB) + HALF)[None, :, None])[:, None, :, :]
            e = torch.add(erow, ecol, out=_buf(sc.e32, 3, sy, sx, t))
            m = torch.bitwise_or(e[0], e[1], out=_buf(sc.m32, sy, sx, t))
            m |= e[2]
            m >>= 31                                                        # -1 outside, 0 inside
            zp = zpl[:, sel]
            z0 = zp[2] + zp[0] * ox + zp[1] * oy
            zrow = (z0[None, :] + zp[1][None, :] * pr[:, None])[:, None, :]
            zcol = (zp[0][None, :] * pc[:, None])[None, :, :]
            zf = torch.add(zrow, zcol, out=_buf(sc.zf, sy, sx, t))
            key = _keys_into(_buf(sc.key, sy, sx, t), zf, fkey[sel])
            key |= m
            rpart, cpart = tiled_index(oy[None, :] + pr[:, None], ox[None, :] + pc[:, None], ntx)
            idx = torch.add(rpart[:, None, :], cpart[None, :, :], out=_buf(sc.idx, sy, sx, t))
            zflat.scatter_reduce_(0, idx.view(-1), key.view(-1), "amax")
        st += cnt


def raster_large(ztiles, sc, X, Y, lo_x, hi_x, lo_y, hi_y, zpl, fkey, ntx):
    """Large triangles (same arguments as :func:`raster_small`, boxes given by lo/hi pixel bounds)."""
    dev = X.device
    A, B, C = _edges(X, Y)                                                  # (3, T) int64
    t0x, t0y = lo_x >> 4, lo_y >> 4
    ntx_t = (hi_x >> 4) - t0x + 1
    cnt = ntx_t * ((hi_y >> 4) - t0y + 1)
    tri = torch.repeat_interleave(torch.arange(X.shape[1], device=dev), cnt)
    k = torch.arange(tri.numel(), device=dev) - (torch.cumsum(cnt, 0) - cnt)[tri]
    tx = t0x[tri] + k % ntx_t[tri]
    ty = t0y[tri] + k // ntx_t[tri]
    ox, oy = tx * TILE, ty * TILE
    a, b, c = A[:, tri], B[:, tri], C[:, tri]                               # (3, P)
    px0, px1 = (ox << SUB) + HALF, ((ox + TILE - 1) << SUB) + HALF
    py0, py1 = (oy << SUB) + HALF, ((oy + TILE - 1) << SUB) + HALF
    ax0, ax1, by0, by1 = a * px0, a * px1, b * py0, b * py1
    emax = c + torch.maximum(ax0, ax1) + torch.maximum(by0, by1)
    emin = c + torch.minimum(ax0, ax1) + torch.minimum(by0, by1)
    live = (emax[0] >= 0) & (emax[1] >= 0) & (emax[2] >= 0)
    full = (emin[0] >= 0) & (emin[1] >= 0) & (emin[2] >= 0)
    keep = torch.nonzero(live).squeeze(1)
    if keep.numel() == 0:
        return
    tri, ox, oy, full = tri[keep], ox[keep], oy[keep], full[keep]
    a, b, c = a[:, keep], b[:, keep], c[:, keep]
    tid = (oy >> 4) * ntx + (ox >> 4)
    zp = zpl[:, tri]
    z0 = zp[2] + zp[0] * ox + zp[1] * oy                                    # 1/z at the tile's first pixel
    # occlusion: a pair whose nearest point is behind the farthest point of a tile-filling pair is hidden
    zr1 = z0 + zp[1] * (TILE - 1)
    zc1 = zp[0] * (TILE - 1)
    corners = torch.stack([z0, z0 + zc1, zr1, zr1 + zc1])
    zmin, zmax = corners.amin(0), corners.amax(0)
    occ = torch.zeros(ztiles.shape[0], dtype=zmin.dtype, device=dev)
    occ.scatter_reduce_(0, tid[full], zmin[full], "amax")
    vis = torch.nonzero(zmax >= occ[tid] * (1.0 - 1e-6)).squeeze(1)
    if vis.numel() < tid.numel():
        tri, ox, oy, full, tid, z0 = tri[vis], ox[vis], oy[vis], full[vis], tid[vis], z0[vis]
        a, b, c, zp = a[:, vis], b[:, vis], c[:, vis], zp[:, vis]
    # layers: rank of each pair among the pairs of its tile
    order = torch.argsort(tid, stable=True)
    tid_s = tid[order]
    first = torch.ones_like(tid_s, dtype=torch.bool)
    first[1:] = tid_s[1:] != tid_s[:-1]
    pos = torch.arange(tid_s.numel(), device=dev)
    rank = pos - torch.cummax(torch.where(first, pos, 0), 0).values
    lorder = torch.argsort(rank, stable=True)
    pairs = order[lorder]
    _, counts = torch.unique_consecutive(rank[lorder], return_counts=True)
    ar = torch.arange(TILE, device=dev)
    step = CHUNK // TT
    st = 0
    for n_layer in counts.tolist():
        for c0 in range(st, st + n_layer, step):
            sel = pairs[c0:min(c0 + step, st + n_layer)]
            t = sel.numel()
            zrow = (z0[sel, None] + zp[1, sel, None] * ar)[:, :, None]
            zcol = (zp[0, sel, None] * ar)[:, None, :]
            zf = torch.add(zrow, zcol, out=_buf(sc.zf, t, TILE, TILE))
            key = _keys_into(_buf(sc.key, t, TILE, TILE), zf, fkey[tri[sel]][:, None, None])
            part = torch.nonzero(~full[sel]).squeeze(1)
            if part.numel():
                ps = sel[part]
                n = ps.numel()
                # int64 edge functions relative to the tile corner: E = E(corner) + A dpx + B dpy
                ecorner = (a[:, ps] * ((ox[ps] << SUB) + HALF) + b[:, ps] * ((oy[ps] << SUB) + HALF)
                           + c[:, ps])                                      # (3, n)
                erow = (ecorner[:, :, None] + b[:, ps, None] * (ar << SUB))[:, :, :, None]
                ecol = (a[:, ps, None] * (ar << SUB))[:, :, None, :]
                e = torch.add(erow, ecol, out=_buf(sc.e64, 3, n, TILE, TILE))
                m = torch.bitwise_or(e[0], e[1], out=_buf(sc.m64, n, TILE, TILE))
                m |= e[2]
                m >>= 63
                key[part] |= m
            tids = tid[sel]
            key2 = key.view(t, TT)
            cur = torch.index_select(ztiles, 0, tids, out=_buf(sc.cur, t, TT))
            torch.maximum(cur, key2, out=cur)
            ztiles.index_copy_(0, tids, cur)
        st += n_layer
