"""Texture sampling on top of the rasterizer: perspective-correct UVs, bilinear lookups, mipmaps.

One path for the scene, the objects and the body: per-face-corner texture coordinates ``corner_uv (F, 3,
2)`` are interpolated with the fragments' barycentrics. Those barycentrics are the 3D (perspective-correct)
ones of the surface point on the face (see :class:`~trumans_vision.renderers.raster.Fragments`), so the
plain weighted sum is already perspective-correct: no 1/z re-weighting is needed (a test checks this
against a numpy ray caster on a slanted quad, and that the screen-space reading would be wrong).

UV convention (OBJ / trimesh): ``u`` right, ``v`` up; texel (row r, column c) of an (h, w) image has
its centre at ``u = (c + 0.5) / w``, ``v = 1 - (r + 0.5) / h``; coordinates repeat outside [0, 1].
Filtering: bilinear within a level, linear between levels (trilinear); the level of detail is
``log2`` of the larger screen-space footprint of a pixel in texels, from finite differences of the UV
image between neighbouring pixels of the same surface group (forward, else backward; 0 when the
pixel has no such neighbour). Levels are 2x2 area averages, so a minified checkerboard averages to grey
instead of aliasing. Runs on the device of its inputs (CPU or CUDA); textures move there once.

Example::

    tex = MipTexture.from_image(checker_uint8)                            # (h, w, 3) uint8
    albedo = shade_albedo(frags, corner_uv, face_material, face_color, [tex])   # (H, W, 3) float32
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F

from trumans_vision._checks import check_shape

from .raster import Fragments

__all__ = ["MipTexture", "sample_bilinear", "sample_texture", "interpolate_corners", "uv_derivatives",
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


def sample_texture(tex: MipTexture, uv: torch.Tensor, lod: torch.Tensor | None = None) -> torch.Tensor:
    """Trilinear lookup: uv (N, 2), lod (N,) levels (0 = full resolution; None = 0) -> (N, 3) float32 [0, 1]."""
    levels = tex.on(uv.device)
    if lod is None or len(levels) == 1:
        return sample_bilinear(levels[0], uv)
    lod = lod.clamp(0, len(levels) - 1)
    lo = torch.floor(lod).to(torch.int64)
    t = (lod - lo)[:, None]
    out = torch.empty(uv.shape[0], 3, dtype=torch.float32, device=uv.device)
    for i in torch.unique(lo).tolist():
        sel = torch.nonzero(lo == i).squeeze(1)
        a = sample_bilinear(levels[i], uv[sel])
        if i + 1 < len(levels):
            ti = t[sel]
            a = a * (1 - ti) + sample_bilinear(levels[i + 1], uv[sel]) * ti
        out[sel] = a
    return out


def interpolate_corners(corner_attr: torch.Tensor, frags: Fragments) -> torch.Tensor:
    """Per-face-corner attributes (F, 3, C) -> per pixel (H, W, C) with the fragments' (perspective-correct)
    barycentrics; 0 where no surface."""
    check_shape("corner_attr", corner_attr, [None, 3, None])
    fid = frags.face_id
    vals = corner_attr.to(fid.device)[fid.clamp(min=0)]                # (H, W, 3, C)
    out = (frags.bary[..., None].to(vals.dtype) * vals).sum(-2)
    return torch.where((fid >= 0)[..., None], out, torch.zeros((), dtype=out.dtype, device=out.device))


def uv_derivatives(uv: torch.Tensor, group: torch.Tensor) -> torch.Tensor:
    """Screen-space UV derivatives (H, W, 4) = (du/dx, dv/dx, du/dy, dv/dy) per pixel, from neighbours of
    the same ``group`` (H, W) int (-1 = none): forward difference, else backward, else 0."""
    check_shape("uv", uv, [None, None, 2])
    out = torch.zeros(uv.shape[:2] + (4,), dtype=torch.float32, device=uv.device)
    for axis, col in ((1, 0), (0, 2)):
        n = uv.shape[axis]
        if n < 2:
            continue
        d = uv.narrow(axis, 1, n - 1) - uv.narrow(axis, 0, n - 1)                    # (.., n - 1, .., 2)
        ok = (group.narrow(axis, 1, n - 1) == group.narrow(axis, 0, n - 1)) & (group.narrow(axis, 0, n - 1) >= 0)
        d = torch.where(ok[..., None], d, 0.0)
        fwd = torch.cat([d, torch.zeros_like(d.narrow(axis, 0, 1))], axis)           # pixel i: uv[i + 1] - uv[i]
        fok = torch.cat([ok, torch.zeros_like(ok.narrow(axis, 0, 1))], axis)
        bwd = torch.cat([torch.zeros_like(d.narrow(axis, 0, 1)), d], axis)           # pixel i: uv[i] - uv[i - 1]
        out[..., col:col + 2] = torch.where(fok[..., None], fwd, bwd)
    return out


def _lod(deriv: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Level of detail (N,) from derivatives (N, 4) for a texture of level-0 size (h, w)."""
    h, w = size
    rx = torch.hypot(deriv[:, 0] * w, deriv[:, 1] * h)
    ry = torch.hypot(deriv[:, 2] * w, deriv[:, 3] * h)
    return torch.log2(torch.maximum(rx, ry).clamp(min=1e-12)).clamp(min=0.0)


def shade_albedo(frags: Fragments, corner_uv: torch.Tensor, face_material: torch.Tensor,
                 face_color: torch.Tensor, textures: list[MipTexture | None], *,
                 face_group: torch.Tensor | None = None, mipmaps: bool = True) -> torch.Tensor:
    """Surface colour per pixel: textured where the face has a textured material and UVs, else its colour.

    Args:
        frags: unbatched fragments (H, W) of the soup the face arrays describe.
        corner_uv: (F, 3, 2) float32 texture coordinates per face corner (NaN = none).
        face_material: (F,) int index into ``textures`` (-1 = untextured).
        face_color: (F, 3) float32 in [0, 1]; multiplies the texture (glTF base colour factor) and is the
            colour of untextured faces.
        textures: one :class:`MipTexture` (or None) per material.
        face_group: (F,) int surfaces whose UVs are continuous (e.g. instance id); finite differences
            for the level of detail are taken only inside a group (default: the material).
        mipmaps: False samples level 0 only (plain bilinear; aliases when minified).

    Returns:
        (H, W, 3) float32 in [0, 1]; 0 where no surface.
    """
    fid = frags.face_id
    if fid.dim() != 2:
        raise ValueError(f"frags: expected unbatched fragments (H, W), got face_id of shape {tuple(fid.shape)}")
    dev = fid.device
    check_shape("corner_uv", corner_uv, ["F", 3, 2])
    check_shape("face_material", face_material, [corner_uv.shape[0]])
    check_shape("face_color", face_color, [corner_uv.shape[0], 3])
    hit = fid >= 0
    f = fid.clamp(min=0)
    fc = face_color.to(dev, torch.float32)
    albedo = torch.where(hit[..., None], fc[f], 0.0)
    cuv = corner_uv.to(dev, torch.float32)
    fm = torch.where(torch.isnan(cuv).any(2).any(1), -1, face_material.to(dev, torch.int64))
    pm = torch.where(hit, fm[f], -1)                                     # (H, W) material per pixel
    if not bool((pm >= 0).any()):
        return albedo
    uv = interpolate_corners(torch.nan_to_num(cuv), frags)
    deriv = None
    if mipmaps:
        grp = fm if face_group is None else face_group.to(dev, torch.int64) * (fm.max() + 2) + fm + 1
        deriv = uv_derivatives(uv, torch.where(hit, grp[f], -1))
    flat_pm = pm.reshape(-1)
    pix = torch.nonzero(flat_pm >= 0).squeeze(1)
    mats = flat_pm[pix]
    order = torch.argsort(mats, stable=True)
    pix, mats = pix[order], mats[order]
    counts = torch.bincount(mats, minlength=len(textures)).tolist()
    out = albedo.reshape(-1, 3)
    uvf = uv.reshape(-1, 2)
    start = 0
    for m, c in enumerate(counts):
        if c == 0 or textures[m] is None:
            start += c
            continue
        p = pix[start:start + c]
        start += c
        lod = _lod(deriv.reshape(-1, 4)[p], textures[m].size) if deriv is not None else None
        out[p] = out[p] * sample_texture(textures[m], uvf[p], lod)
    return out.reshape(albedo.shape)
