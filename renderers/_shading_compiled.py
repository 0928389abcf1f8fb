"""The job's per-view shading as ``torch.compile`` kernels (private; opt-in through ``compiled=True`` of
:func:`.shading.view_images` and :func:`.appearance.shade_appearance`).

Each kernel runs once over the pixels of a view and computes what the eager functions compute, in the same
formulas (one pass instead of a chain of (H, W, 3) intermediates):

* :func:`flat_view`: smooth pixel normals (:func:`.shading.pixel_normals`), the head-light Lambert RGB of
  the face colours (:func:`.shading.shade_lambert`), the instance image (:func:`.shading.segmentation_image`)
  and the camera-facing normal map (:func:`.shading.facing_normals`);
* :func:`textured_view`: the albedo of :func:`.texture.shade_albedo` (face colour times the nearest-mip
  bilinear texture sample at the exact UV derivatives' level of detail) lit by the head light or by the
  segment's room lights, as :func:`.appearance.shade_appearance`.

Per-pixel values are computed channel by channel (1-D over the pixels), which inductor vectorises (an
(N, 3) layout vectorised over the size-3 axis ran 3.4x slower). Results equal the eager path within
float32 rounding: the eager normalisation (``torch.linalg.vector_norm``) and the kernels' square root of
the sum of squares differ in the last bit for some pixels, so an RGB value can differ by one step (1/255)
where the rounding falls on .5; segmentation is identical. Tests (tests/renderers/test_compiled.py) hold
both to the stated tolerances.
"""

from __future__ import annotations

import torch

from .compiling import kernel
from .raster import gather_channels, pixel_face_rows

__all__ = ["flat_view", "textured_view"]


def _unit(x, y, z):
    """``torch.nn.functional.normalize`` (eps 1e-20) of a 3-vector given by its channels."""
    r = torch.sqrt(x * x + y * y + z * z).clamp(min=1e-20)
    return x / r, y / r, z / r


def _pixel_normals(rows, bary, v_cam, faces):
    """Smooth unit normals per pixel (3 channels (P,)): area-weighted vertex normals (as
    ``shading.vertex_normals``) interpolated with the barycentrics and renormalised (background: 0)."""
    a, b, c = v_cam[faces[:, 0]], v_cam[faces[:, 1]], v_cam[faces[:, 2]]
    n = torch.linalg.cross(b - a, c - a)
    vn = torch.zeros_like(v_cam)
    for k in range(3):
        vn = vn.index_add(0, faces[:, k], n)
    vn = torch.stack(_unit(vn[:, 0], vn[:, 1], vn[:, 2]), 1)
    return _unit(*gather_channels(vn[faces], rows, bary))


def _facing(n, rows, bary, v_cam, faces):
    """Normals turned towards the camera: flipped where ``n . p > 0``, p the pixel's surface point."""
    p = gather_channels(v_cam[faces], rows, bary)
    flip = (n[0] * p[0] + n[1] * p[1]) + n[2] * p[2] > 0
    return tuple(torch.where(flip, -x, x) for x in n)


def _rgb(color, inten, hit):
    """``shading.lit_rgb``: round(colour * intensity * 255) as uint8, black background; (P, 3)."""
    return torch.stack([torch.where(hit, (c * inten * 255.0).round().clamp(0, 255), 0.0).to(torch.uint8)
                        for c in color], 1)


def _flat_view(rows, bary, v_cam, faces, face_colors, face_instance):
    """One view's flat-shaded RGB (H, W, 3) uint8, instance ids (H, W) int32 and facing normals (H, W, 3)
    float32 (all three always: one compiled graph for every job; the normals cost ~1 ms more at 648x484).
    ``rows`` (H * W,): ``raster.pixel_face_rows`` of the fragments, ``bary`` (H, W, 3) theirs."""
    h, w = bary.shape[0], bary.shape[1]
    nf = faces.shape[0]
    hit = rows < nf
    b = bary.reshape(-1, 3)
    (seg,) = gather_channels(face_instance[:, None], rows)
    n = _pixel_normals(rows, b, v_cam, faces)
    inten = 0.3 + 0.7 * (n[2] * -1.0).abs()                              # shading.lambert_intensity, head light
    rgb = _rgb(gather_channels(face_colors, rows), inten, hit).view(h, w, 3)
    return rgb, seg.view(h, w), torch.stack(_facing(n, rows, b, v_cam, faces), 1).view(h, w, 3)


def _textured_view(rows, bary, depth, v_cam, faces, corner_uv, material, color, deriv, texels, t_off, t_h, t_w,
                   t_base, t_nlev, directions, intensities, ambient: float, room):
    """One view's textured RGB (H, W, 3) uint8 (see the module docstring); ``deriv`` (F, 8)
    ``texture.uv_derivative_table``; the ``t_*`` arrays of the segment's ``TextureSet``; room lights
    ``directions`` (L, 3) camera frame, ``intensities`` (L,), ``ambient``, used where ``room`` (0-d bool
    tensor, so one graph serves both lightings), else the head light; ``rows``, ``bary`` as :func:`_flat_view`."""
    h, w = bary.shape[0], bary.shape[1]
    nf = faces.shape[0]
    hit = rows < nf
    b = bary.reshape(-1, 3)
    # texture.shade_albedo: which faces are textured, their UVs, level of detail, nearest-mip bilinear sample
    has = (material >= 0) & ~torch.isnan(corner_uv).reshape(-1, 6).any(1)
    has = has & (t_base[material.clamp(min=0)] >= 0)
    mat = torch.where(has, material, -1)
    (m,) = gather_channels(mat[:, None] + 1, rows)                       # material + 1 per pixel, 0 = none
    tex = m > 0
    m = (m - 1).clamp(min=0)
    u, v = gather_channels(torch.nan_to_num(corner_uv), rows, b)
    d = gather_channels(deriv, rows)
    z = depth.reshape(-1)
    ru, rv = u - d[6], v - d[7]
    dux, dvx = (d[0] - ru * d[4]) * z, (d[1] - rv * d[4]) * z
    duy, dvy = (d[2] - ru * d[5]) * z, (d[3] - rv * d[5]) * z
    e0 = t_base[m].clamp(min=0)
    w0, h0 = t_w[e0], t_h[e0]
    r2 = torch.maximum((dux * w0).square() + (dvx * h0).square(), (duy * w0).square() + (dvy * h0).square())
    lod = torch.nan_to_num(0.5 * torch.log2(r2.clamp(min=1e-24)), nan=0.0).clamp(min=0.0)
    e = torch.where(tex, t_base[m] + torch.minimum(torch.round(lod).to(torch.int64), t_nlev[m] - 1), 0)
    off, th, tw = t_off[e], t_h[e], t_w[e]
    x = (u - torch.floor(u)) * tw - 0.5
    y = (torch.ceil(v) - v) * th - 0.5
    x0, y0 = torch.floor(x), torch.floor(y)
    fx, fy = x - x0, y - y0
    x0 = torch.where(x0 < 0, x0 + tw, x0)
    y0 = torch.where(y0 < 0, y0 + th, y0)
    x1, y1 = x0 + 1, y0 + 1
    x1 = torch.where(x1 >= tw, x1 - tw, x1)
    y1 = torch.where(y1 >= th, y1 - th, y1)
    r0, r1 = y0 * tw + off, y1 * tw + off
    gx, gy = 1.0 - fx, 1.0 - fy
    taps = ((r0 + x0, gx * gy), (r0 + x1, fx * gy), (r1 + x0, gx * fy), (r1 + x1, fx * fy))
    words = [texels[torch.where(tex, i.to(torch.int64), 0)] for i, _ in taps]
    albedo = []
    for ch, col in enumerate(gather_channels(color, rows)):
        acc = None
        for (_, wt), word in zip(taps, words):
            term = ((word >> (8 * ch)) & 255).to(torch.float32) * wt
            acc = term if acc is None else acc + term
        albedo.append(col * torch.where(tex, acc * (1.0 / 255.0), 1.0))
    # lighting (appearance.shade_appearance)
    n = _pixel_normals(rows, b, v_cam, faces)
    nf_ = _facing(n, rows, b, v_cam, faces)
    lit = ambient
    for k in range(directions.shape[0]):
        lit = lit + ((nf_[0] * directions[k, 0] + nf_[1] * directions[k, 1]) + nf_[2] * directions[k, 2]
                     ).clamp(min=0) * intensities[k]
    inten = torch.where(room, lit, 0.3 + 0.7 * (n[2] * -1.0).abs())
    return _rgb(albedo, inten, hit).view(h, w, 3)


_K_FLAT = kernel(_flat_view)
_K_TEXTURED = kernel(_textured_view)


def flat_view(frags, vertices_cam, faces, face_colors, face_instance):
    """Compiled :func:`_flat_view` of unbatched fragments: (rgb (H, W, 3) uint8, seg (H, W) int32, facing
    normals (H, W, 3) float32). Raises :class:`.compiling.CompileUnavailable` without a compiler."""
    dev = frags.face_id.device
    rows = pixel_face_rows(frags.face_id, faces.shape[0])
    return _K_FLAT(rows, frags.bary, vertices_cam.to(dev, torch.float32), faces.to(dev, torch.int64),
                   face_colors.to(dev, torch.float32), face_instance.to(dev, torch.int32))


def textured_view(frags, vertices_cam, faces, corner_uv, material, color, deriv, textures, lights=None):
    """Compiled :func:`_textured_view` of unbatched fragments -> RGB (H, W, 3) uint8; ``textures`` a
    ``TextureSet`` on the device, ``lights`` None (head light) or (directions (L, 3) camera frame,
    intensities (L,), ambient)."""
    dev = frags.face_id.device
    room = torch.tensor(lights is not None, device=dev)
    dirs, inten, amb = lights if lights is not None else (torch.zeros(1, 3, device=dev), torch.zeros(1, device=dev),
                                                          0.0)
    ts = textures
    rows = pixel_face_rows(frags.face_id, faces.shape[0])
    return _K_TEXTURED(rows, frags.bary, frags.depth, vertices_cam.to(dev, torch.float32),
                       faces.to(dev, torch.int64), corner_uv, material.to(torch.int64), color, deriv, ts.texels,
                       ts.table_off, ts.table_h, ts.table_w, ts.base, ts.nlev, dirs.to(dev, torch.float32),
                       inten.to(dev, torch.float32), float(amb), room)
