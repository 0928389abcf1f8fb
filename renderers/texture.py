"""Texture sampling on top of the rasterizer: perspective-correct UVs, bilinear lookups, mipmaps.

One path for the scene, the objects and the body: per-face-corner texture coordinates ``corner_uv (F, 3,
2)`` are interpolated with the fragments' barycentrics. Those barycentrics are the 3D (perspective-correct)
ones of the surface point on the face (see :class:`~trumans_vision.renderers.raster.Fragments`), so the
plain weighted sum is already perspective-correct: no 1/z re-weighting is needed (a test checks this
against a numpy ray caster on a slanted quad, and that the screen-space reading would be wrong).

UV convention (OBJ / trimesh): ``u`` right, ``v`` up; texel (row r, column c) of an (h, w) image has
its centre at ``u = (c + 0.5) / w``, ``v = 1 - (r + 0.5) / h``; coordinates repeat outside [0, 1].
Filtering: bilinear on the nearest mip level (optionally trilinear: blended between levels); the
level of detail is
``log2`` of the larger screen-space footprint of a pixel in texels, from the EXACT derivatives of the
face's projective UV map at the pixel (:func:`uv_derivatives`; no finite differences, so no blur at
seams or silhouettes). Levels are 2x2 area averages, so a minified checkerboard averages to grey instead
of aliasing. Only textured pixels are sampled; all textures of a view are packed into one
:class:`TextureSet` and looked up in one vectorised pass. Runs on the device of its inputs (CPU or
CUDA); textures move there once.

Example::

    tex = MipTexture.from_image(checker_uint8)                            # (h, w, 3) uint8
    albedo = shade_albedo(frags, corner_uv, face_material, face_color, [tex],
                          vertices_cam=v_cam, faces=faces, K=K)                 # (H, W, 3) float32
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F

from trumans_vision._checks import UsageError, check_shape

from .raster import Fragments, interpolate

__all__ = ["MipTexture", "TextureSet", "sample_bilinear", "sample_texture", "uv_derivatives", "uv_derivative_table",
           "shade_albedo"]


@dataclass
class MipTexture:
    """A texture and its mip pyramid: ``levels[i]`` (h_i, w_i, 3) uint8, level 0 the image, each next
    level the 2x2 area average of the previous one (odd sizes rounded down, at least 1)."""

    levels: list[torch.Tensor]
    _on: dict = field(default_factory=dict, repr=False)

    @classmethod
    def from_image(cls, image: np.ndarray | torch.Tensor, *, max_size: int = 2048) -> MipTexture:
        """Build from an RGB image (h, w, 3) uint8 (top row = ``v = 1``); images larger than ``max_size``
        on a side are first area-downscaled (by powers of two) to save memory."""
        img = torch.as_tensor(np.array(image)) if isinstance(image, np.ndarray) else image
        check_shape("image", img, [None, None, 3])
        if img.dtype != torch.uint8:
            raise TypeError(f"image: expected dtype uint8, got {str(img.dtype).replace('torch.', '')}")
        x = img.permute(2, 0, 1)[None].float()                           # (1, 3, h, w)
        while max(x.shape[-2:]) > max_size:
            x = _half(x)
        levels = [x[0].permute(1, 2, 0).round().to(torch.uint8).contiguous()]
        while max(x.shape[-2:]) > 1:
            x = _half(x)
            levels.append(x[0].permute(1, 2, 0).round().clamp(0, 255).to(torch.uint8).contiguous())
        return cls(levels)

    def on(self, device: torch.device) -> list[torch.Tensor]:
        """The levels on ``device`` (copied once, then cached)."""
        key = str(device)
        if key not in self._on:
            self._on[key] = [lv.to(device) for lv in self.levels]
        return self._on[key]

    @property
    def size(self) -> tuple[int, int]:
        """(h, w) of level 0."""
        return int(self.levels[0].shape[0]), int(self.levels[0].shape[1])


def _half(x: torch.Tensor) -> torch.Tensor:
    h, w = x.shape[-2:]
    return F.interpolate(x, size=(max(1, h // 2), max(1, w // 2)), mode="area")


def sample_bilinear(level: torch.Tensor, uv: torch.Tensor) -> torch.Tensor:
    """Bilinear lookup with repeat addressing: level (h, w, C) uint8 or float, uv (N, 2) -> (N, C) float32
    (uint8 levels are scaled to [0, 1])."""
    h, w = int(level.shape[0]), int(level.shape[1])
    x = uv[:, 0].to(torch.float32) * w - 0.5
    y = (1.0 - uv[:, 1].to(torch.float32)) * h - 0.5
    x0, y0 = torch.floor(x), torch.floor(y)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    ix0, iy0 = x0.to(torch.int64), y0.to(torch.int64)
    ix1, iy1 = torch.remainder(ix0 + 1, w), torch.remainder(iy0 + 1, h)
    ix0, iy0 = torch.remainder(ix0, w), torch.remainder(iy0, h)
    flat = level.reshape(h * w, -1)
    scale = 1.0 / 255.0 if level.dtype == torch.uint8 else 1.0

    def g(iy, ix):
        return flat.index_select(0, iy * w + ix).to(torch.float32)

    top = g(iy0, ix0) * (1 - fx) + g(iy0, ix1) * fx
    bot = g(iy1, ix0) * (1 - fx) + g(iy1, ix1) * fx
    return (top * (1 - fy) + bot * fy) * scale


@dataclass
class TextureSet:
    """Mip pyramids of several textures packed for one vectorised lookup: ``texels`` (N,) int32 RGBA bytes
    (every level of every texture, row-major), ``table`` (E, 3) int64 (offset, h, w) per (texture, level),
    ``base`` (M,) int64 first table row of texture m (-1 = no texture), ``nlev`` (M,) int64 levels."""

    texels: torch.Tensor
    table: torch.Tensor
    base: torch.Tensor
    nlev: torch.Tensor
    _on: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        if self.texels.numel() >= 1 << 24:
            raise UsageError(f"textures: {self.texels.numel()} texels in one set; at most 2**24 (use max_size)")
        self.table_off, self.table_h, self.table_w = (self.table[:, i].to(torch.float32) for i in range(3))

    @classmethod
    def pack(cls, textures: list[MipTexture | None]) -> TextureSet:
        chunks, rows, base, nlev, off = [], [], [], [], 0
        for t in textures:
            if t is None:
                base.append(-1)
                nlev.append(1)
                continue
            base.append(len(rows))
            nlev.append(len(t.levels))
            for lv in t.levels:
                h, w = int(lv.shape[0]), int(lv.shape[1])
                rows.append((off, h, w))
                chunks.append(torch.cat([lv.reshape(h * w, 3), torch.zeros(h * w, 1, dtype=torch.uint8)], 1))
                off += h * w
        texels = torch.cat(chunks) if chunks else torch.zeros(1, 4, dtype=torch.uint8)
        texels = texels.view(torch.int32).reshape(-1)                   # one RGBA word per texel: one gather
        table = torch.tensor(rows if rows else [(0, 1, 1)], dtype=torch.int64)
        return cls(texels, table, torch.tensor(base, dtype=torch.int64), torch.tensor(nlev, dtype=torch.int64))

    def on(self, device: torch.device) -> TextureSet:
        """This set on ``device`` (copied once, then cached)."""
        if torch.device(device) == self.texels.device:
            return self
        key = str(device)
        if key not in self._on:
            self._on[key] = TextureSet(self.texels.to(device), self.table.to(device), self.base.to(device),
                                       self.nlev.to(device))
        return self._on[key]

    def _taps(self, entry: torch.Tensor, uv: torch.Tensor, weight: torch.Tensor | None):
        """Texel indices (N, 4) int32 and bilinear weights (N, 4) (times ``weight`` (N,)) of one level."""
        off = self.table_off.index_select(0, entry)
        h, w = self.table_h.index_select(0, entry), self.table_w.index_select(0, entry)
        u = uv[:, 0] - torch.floor(uv[:, 0])                            # repeat: wrap into [0, 1) first
        v = torch.ceil(uv[:, 1]) - uv[:, 1]                             # 1 - v wrapped into [0, 1)
        x, y = u * w - 0.5, v * h - 0.5                                 # in [-0.5, size - 0.5)
        x0, y0 = torch.floor(x), torch.floor(y)
        fx, fy = x - x0, y - y0
        x0 = torch.where(x0 < 0, x0 + w, x0)                            # texel columns / rows, as floats
        y0 = torch.where(y0 < 0, y0 + h, y0)
        x1, y1 = x0 + 1, y0 + 1
        x1 = torch.where(x1 >= w, x1 - w, x1)
        y1 = torch.where(y1 >= h, y1 - h, y1)
        r0, r1 = y0 * w + off, y1 * w + off                             # exact: texel counts < 2**24
        idx = torch.stack([r0 + x0, r0 + x1, r1 + x0, r1 + x1], 1).to(torch.int32)
        gy = 1.0 - fy
        if weight is not None:
            gy, fy = gy * weight, fy * weight
        gx = 1.0 - fx
        return idx, torch.stack([gx * gy, fx * gy, gx * fy, fx * fy], 1)

    def _gather(self, idx: torch.Tensor, wts: torch.Tensor) -> torch.Tensor:
        px = self.texels.index_select(0, idx.reshape(-1)).view(torch.uint8).view(idx.shape[0], idx.shape[1], 4)
        return (px.to(torch.float32) * wts[:, :, None]).sum(1)[:, :3]

    def sample(self, material: torch.Tensor, uv: torch.Tensor, lod: torch.Tensor | None = None, *,
               trilinear: bool = False) -> torch.Tensor:
        """Look up texture ``material (N,)`` (each with a texture) at ``uv (N, 2)`` -> (N, 3) float32 in
        [0, 1]. ``lod (N,)``: level of detail (None = level 0 only); bilinear on the nearest level
        (``round(lod)``, OpenGL's LINEAR_MIPMAP_NEAREST) or, with ``trilinear``, blended between the two
        nearest levels (LINEAR_MIPMAP_LINEAR, about 2.5x the cost)."""
        b = self.base.index_select(0, material)
        uv = uv.to(torch.float32)
        if lod is None:
            return self._gather(*self._taps(b, uv, None)) * (1.0 / 255.0)
        top = self.nlev.index_select(0, material) - 1
        if not trilinear:
            lv = torch.minimum(torch.round(lod).to(torch.int64), top)
            return self._gather(*self._taps(b + lv, uv, None)) * (1.0 / 255.0)
        lo = torch.minimum(torch.floor(lod).to(torch.int64), top)
        t = torch.where(lo < top, lod - lo, 0.0).clamp(0, 1)
        out = self._gather(*self._taps(b + lo, uv, 1.0 - t))
        out += self._gather(*self._taps(b + torch.minimum(lo + 1, top), uv, t))
        return out * (1.0 / 255.0)

    def level0_size(self, material: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(h, w) of level 0 of each ``material (N,)``."""
        e = self.base.index_select(0, material).clamp(min=0)
        return self.table_h.index_select(0, e), self.table_w.index_select(0, e)


def sample_texture(tex: MipTexture, uv: torch.Tensor, lod: torch.Tensor | None = None, *,
                   trilinear: bool = False) -> torch.Tensor:
    """Lookup of one texture: uv (N, 2), lod (N,) levels (0 = full resolution; None = 0) -> (N, 3) float32
    [0, 1] (see :meth:`TextureSet.sample`)."""
    if "set" not in tex._on:
        tex._on["set"] = TextureSet.pack([tex])
    ts = tex._on["set"].on(uv.device)
    return ts.sample(torch.zeros(uv.shape[0], dtype=torch.int64, device=uv.device), uv, lod, trilinear=trilinear)


def uv_derivative_table(vertices_cam: torch.Tensor, faces: torch.Tensor, corner_uv: torch.Tensor,
                        K: torch.Tensor) -> torch.Tensor:
    """Per-face forms (F, 6) of the exact screen-space UV derivatives of a perspective view.

    On face (A, B, C) (camera frame) seen along the ray ``d = K^-1 (x, y, 1)``, ``uv - uv_A = M d / (n . d)``
    with ``n = (B - A) x (C - A)`` and ``M d = (uv_B - uv_A) (d . ((C - A) x A)) + (uv_C - uv_A) (d . (A x
    (B - A)))``; so, with ``n . d = (A . n) / depth`` and ``k_x``, ``k_y`` the first two columns of ``K^-1``,
    ``d uv / dx = (G_x - (uv - uv_A) h_x) * depth`` where ``G_x = M k_x / (A . n)`` and ``h_x = n . k_x /
    (A . n)`` (likewise for y). Columns: G_x (2), G_y (2), h_x, h_y, uv_A (2) (NaN UVs read as 0). Rows of
    degenerate faces are 0 but for uv_A.
    """
    kinv = torch.linalg.inv(K.to(torch.float64)).to(torch.float32)
    dev = corner_uv.device
    v = vertices_cam.to(dev, torch.float32)
    ft = faces.to(dev, torch.int64)
    a, b, c = v.index_select(0, ft[:, 0]), v.index_select(0, ft[:, 1]), v.index_select(0, ft[:, 2])
    e1, e2 = b - a, c - a
    n = torch.linalg.cross(e1, e2)
    q = torch.stack([torch.linalg.cross(e2, a), torch.linalg.cross(a, e1), n], 1)      # (F, 3 forms, 3)
    qk = q @ kinv[:, :2].to(dev)                                                          # (F, 3, 2): x, y
    inv_an = 1.0 / (a * n).sum(1)
    inv_an = torch.where(torch.isfinite(inv_an), inv_an, 0.0)[:, None]
    cu = torch.nan_to_num(corner_uv.to(torch.float32))
    du1, du2 = cu[:, 1] - cu[:, 0], cu[:, 2] - cu[:, 0]
    gx = (du1 * qk[:, 0, 0:1] + du2 * qk[:, 1, 0:1]) * inv_an
    gy = (du1 * qk[:, 0, 1:2] + du2 * qk[:, 1, 1:2]) * inv_an
    return torch.cat([gx, gy, qk[:, 2] * inv_an, cu[:, 0]], 1)


def uv_derivatives(rows: torch.Tensor, uv: torch.Tensor, depth: torch.Tensor) -> torch.Tensor:
    """Per-pixel UV derivatives (N, 4) = (du/dx, dv/dx, du/dy, dv/dy) from each pixel's row (N, 8) of
    :func:`uv_derivative_table` (``interpolate(table, None, frags, per="face")``), its ``uv`` (N, 2) and
    ``depth`` (N,) m."""
    rel = uv - rows[:, 6:8]
    z = depth[:, None]
    return torch.cat([(rows[:, 0:2] - rel * rows[:, 4:5]) * z, (rows[:, 2:4] - rel * rows[:, 5:6]) * z], 1)


def _lod(deriv: torch.Tensor, h: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """Level of detail (N,) from derivatives (N, 4) for textures of level-0 sizes h, w (N,)."""
    s = torch.stack([w, h, w, h], 1).to(torch.float32)
    d2 = (deriv * s).square()
    r2 = torch.maximum(d2[:, 0] + d2[:, 1], d2[:, 2] + d2[:, 3])
    return torch.nan_to_num(0.5 * torch.log2(r2.clamp(min=1e-24)), nan=0.0).clamp(min=0.0)


def shade_albedo(frags: Fragments, corner_uv: torch.Tensor, face_material: torch.Tensor,
                 face_color: torch.Tensor, textures: list[MipTexture | None] | TextureSet, *,
                 vertices_cam: torch.Tensor | None = None, faces: torch.Tensor | None = None,
                 K: torch.Tensor | None = None, trilinear: bool = False) -> torch.Tensor:
    """Surface colour per pixel: textured where the face has a textured material and UVs, else its colour.

    Args:
        frags: unbatched fragments (H, W) of the soup the face arrays describe.
        corner_uv: (F, 3, 2) float32 texture coordinates per face corner (NaN = none).
        face_material: (F,) int index into ``textures`` (-1 = untextured).
        face_color: (F, 3) float32 in [0, 1]; multiplies the texture (glTF base colour factor) and is the
            colour of untextured faces.
        textures: one :class:`MipTexture` (or None) per material, or a :class:`TextureSet` packing them
            (pack once and reuse it in a render loop).
        vertices_cam, faces, K: the rasterized mesh (V, 3) camera frame, (F, 3) and intrinsics (3, 3);
            given, the level of detail comes from :func:`uv_derivatives` (trilinear mipmapping); omitted,
            level 0 only is sampled (plain bilinear: fine when magnified, aliases when minified).
        trilinear: blend the two nearest mip levels (smoother level transitions, ~2.5x the lookup cost)
            instead of bilinear on the nearest one.

    Returns:
        (H, W, 3) float32 in [0, 1]; 0 where no surface.
    """
    fid = frags.face_id
    if fid.dim() != 2:
        raise UsageError(f"frags: expected unbatched fragments (H, W), got face_id of shape {tuple(fid.shape)}")
    mip = vertices_cam is not None
    if mip != (faces is not None) or mip != (K is not None):
        raise UsageError("vertices_cam, faces, K: give all three (mipmapping) or none (level 0 only)")
    dev = fid.device
    check_shape("corner_uv", corner_uv, ["F", 3, 2])
    check_shape("face_material", face_material, [corner_uv.shape[0]])
    check_shape("face_color", face_color, [corner_uv.shape[0], 3])
    ts = textures if isinstance(textures, TextureSet) else TextureSet.pack(list(textures))
    ts = ts.on(dev)
    albedo = interpolate(face_color.to(dev, torch.float32), None, frags, per="face")   # (H, W, 3), 0 = none
    cuv = corner_uv.to(dev, torch.float32)
    fm = face_material.to(dev, torch.int64)
    if ts.base.numel() == 0 or not fm.numel() or int(fm.max()) < 0:
        return albedo
    if int(fm.max()) >= ts.base.numel():
        raise UsageError(f"face_material: index {int(fm.max())} but only {ts.base.numel()} textures")
    textured = (fm >= 0) & ~torch.isnan(cuv).any(2).any(1)
    textured &= ts.base.index_select(0, fm.clamp(min=0)) >= 0
    fm = torch.where(textured, fm, -1)
    pm = interpolate(fm[:, None] + 1, None, frags, per="face").reshape(-1) - 1   # material per pixel, -1 = none
    pix = torch.nonzero(pm >= 0).squeeze(1)
    if pix.numel() == 0:
        return albedo
    mats = pm.index_select(0, pix)
    cu = torch.nan_to_num(cuv)
    uv = interpolate(cu, None, frags, per="corner", pixels=pix)            # (N, 2)
    lod = None
    if mip:
        rows = interpolate(uv_derivative_table(vertices_cam, faces, cu, K), None, frags, per="face", pixels=pix)
        depth = frags.depth.reshape(-1).index_select(0, pix)
        lod = _lod(uv_derivatives(rows, uv, depth), *ts.level0_size(mats))
    out = albedo.reshape(-1, 3)
    out.index_copy_(0, pix, out.index_select(0, pix) * ts.sample(mats, uv, lod, trilinear=trilinear))
    return out.reshape(albedo.shape)
