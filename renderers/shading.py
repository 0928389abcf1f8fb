"""Shading helpers on top of :func:`~trumans_vision.renderers.rasterize`: normals, Lambert RGB,
segmentation, normal and depth images, contact colours.

Images follow the project conventions: RGB uint8 (3, H, W) (or (B, 3, H, W) for batched fragments),
segmentation int32 (H, W) with 0 = background, normals in the camera frame (OpenCV axes).

Example::

    frags = rasterize(v_cam, faces, K, (484, 648))
    rgb = shade_lambert(frags, v_cam, faces, vertex_colors=contact_colors(labels))   # (3, 484, 648) uint8
"""

from __future__ import annotations

import torch

from trumans_vision._checks import UsageError, check_shape

from .raster import Fragments, interpolate

__all__ = ["AMBIENT", "HEADLIGHT", "face_normals", "vertex_normals", "pixel_normals", "facing_normals",
           "lambert_intensity", "directional_intensity", "lit_rgb", "shade_lambert", "segmentation_image",
           "normal_map", "normal_image", "depth_image", "contact_colors", "instance_palette"]

AMBIENT = 0.3                   # ambient fraction of the Lambert shading (head light and flat RGB)
HEADLIGHT = (0.0, 0.0, -1.0)    # direction TOWARDS the head light, camera frame: from the camera


def face_normals(vertices: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """Unit normals ``(v1 - v0) x (v2 - v0)`` of faces; vertices (..., V, 3) -> (..., F, 3) float32."""
    check_shape("vertices", vertices, ["...", None, 3])
    check_shape("faces", faces, [None, 3])
    faces = faces.to(device=vertices.device, dtype=torch.int64)
    a, b, c = vertices[..., faces[:, 0], :], vertices[..., faces[:, 1], :], vertices[..., faces[:, 2], :]
    n = torch.linalg.cross(b - a, c - a)
    return torch.nn.functional.normalize(n, dim=-1, eps=1e-20)


def vertex_normals(vertices: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """Area-weighted unit vertex normals; vertices (..., V, 3) -> (..., V, 3) float32."""
    check_shape("vertices", vertices, ["...", None, 3])
    check_shape("faces", faces, [None, 3])
    faces = faces.to(device=vertices.device, dtype=torch.int64)
    a, b, c = vertices[..., faces[:, 0], :], vertices[..., faces[:, 1], :], vertices[..., faces[:, 2], :]
    n = torch.linalg.cross(b - a, c - a)                                  # length = 2 * area
    out = torch.zeros_like(vertices)
    for k in range(3):
        out.index_add_(-2, faces[:, k], n)
    return torch.nn.functional.normalize(out, dim=-1, eps=1e-20)


def pixel_normals(frags: Fragments, vertices_cam: torch.Tensor, faces: torch.Tensor, *,
                  smooth: bool = True) -> torch.Tensor:
    """Unit camera-frame normals per pixel (..., H, W, 3) float32, 0 on background, NOT yet turned towards
    the camera: smooth (area-weighted vertex normals, computed once per vertex, interpolated and
    renormalised) or flat (the face normal). Compute once per view and pass as ``normals=`` to
    :func:`shade_lambert` and :func:`normal_map`."""
    if smooth:
        return torch.nn.functional.normalize(interpolate(vertex_normals(vertices_cam, faces), faces, frags),
                                             dim=-1, eps=1e-20)
    return interpolate(face_normals(vertices_cam, faces), None, frags, per="face")


def _normals(frags, vertices_cam, faces, smooth, normals):
    if normals is None:
        return pixel_normals(frags, vertices_cam, faces, smooth=smooth)
    check_shape("normals", normals, list(frags.face_id.shape) + [3])
    return normals


def facing_normals(frags: Fragments, vertices_cam: torch.Tensor, faces: torch.Tensor, *,
                   smooth: bool = True, normals: torch.Tensor | None = None) -> torch.Tensor:
    """Camera-frame unit normals per pixel (..., H, W, 3) float32, 0 on background, oriented towards the
    camera: flipped where ``n . p > 0`` with ``p`` the pixel's surface point in the camera frame (the view
    ray from the camera centre, the origin), so a face seen from its back, or a grazing wall near the edge
    of a wide view, gets the normal of its visible side. ``normals``: :func:`pixel_normals` of the same
    fragments (either orientation), to skip recomputing them."""
    n = _normals(frags, vertices_cam, faces, smooth, normals)
    p = interpolate(vertices_cam, faces, frags)                          # (..., H, W, 3) surface points
    flip = (n * p).sum(-1) > 0
    return torch.where(flip[..., None], -n, n)


def normal_map(frags: Fragments, vertices_cam: torch.Tensor, faces: torch.Tensor, *,
               smooth: bool = True, normals: torch.Tensor | None = None) -> torch.Tensor:
    """:func:`facing_normals` as an image (..., 3, H, W) float32 (camera frame, 0 on background)."""
    return facing_normals(frags, vertices_cam, faces, smooth=smooth, normals=normals).movedim(-1, -3).contiguous()


def normal_image(frags: Fragments, vertices_cam: torch.Tensor, faces: torch.Tensor, *,
                 smooth: bool = True) -> torch.Tensor:
    """Normal map encoded as RGB uint8 (..., 3, H, W): ``(n + 1) / 2 * 255``; background 0."""
    n = normal_map(frags, vertices_cam, faces, smooth=smooth)
    img = ((n + 1.0) * 127.5).round().clamp(0, 255).to(torch.uint8)
    return torch.where(frags.mask[..., None, :, :], img, 0)


def instance_palette(n: int, *, seed: int = 0) -> torch.Tensor:
    """Deterministic distinct colours (n, 3) float32 in [0, 1] (golden-ratio hues); row 0 is grey."""
    i = torch.arange(n, dtype=torch.float64)
    hue = (seed * 0.1 + i * 0.618033988749895) % 1.0
    k = torch.tensor([5.0, 3.0, 1.0], dtype=torch.float64)
    s, v = 0.65, 0.95
    kk = (k[None] + hue[:, None] * 6.0) % 6.0
    rgb = v - v * s * torch.clamp(torch.minimum(kk, 4.0 - kk), 0.0, 1.0)
    rgb[0] = 0.7
    return rgb.to(torch.float32)


def lambert_intensity(normals: torch.Tensor, light_dir=HEADLIGHT, ambient: float = AMBIENT) -> torch.Tensor:
    """Two-sided Lambert + ambient light ``ambient + (1 - ambient) |n . l|`` (..., H, W) float32 of pixel
    normals (..., H, W, 3) (either orientation); ``light_dir``: direction TOWARDS the light, camera frame
    (normalised here); the default is a head light."""
    if not 0.0 <= ambient <= 1.0:
        raise UsageError(f"ambient: expected a value in [0, 1], got {ambient}")
    n = normals
    light = torch.nn.functional.normalize(torch.as_tensor(light_dir, dtype=n.dtype, device=n.device), dim=0)
    axis = torch.nonzero(light).view(-1).tolist()
    if len(axis) == 1:  # an axis light (the default head light): the other terms are exact zeros
        lam = (n[..., axis[0]] * light[axis[0]]).abs()
    else:
        lam = (n * light).sum(-1).abs()
    return ambient + (1.0 - ambient) * lam


def directional_intensity(normals: torch.Tensor, directions: torch.Tensor, intensities: torch.Tensor,
                          ambient: float) -> torch.Tensor:
    """One-sided Lambert + ambient light ``ambient + sum_l w_l max(0, n . d_l)`` (..., H, W) float32 of
    camera-facing pixel normals (..., H, W, 3) (:func:`facing_normals`); ``directions`` (L, 3) unit vectors
    TOWARDS the lights in the camera frame, ``intensities`` (L,) the weights ``w_l``."""
    check_shape("directions", directions, ["L", 3])
    check_shape("intensities", intensities, ["L"])
    return ambient + ((normals @ directions.T).clamp(min=0) * intensities).sum(-1)


def lit_rgb(color: torch.Tensor, intensity: torch.Tensor, mask: torch.Tensor, background=(0, 0, 0)) -> torch.Tensor:
    """RGB uint8 (..., 3, H, W) ``round(color * intensity * 255)`` of per-pixel colours (..., H, W, 3) in
    [0, 1] and light (..., H, W); ``background`` (RGB uint8) where ``mask`` (..., H, W) is False."""
    rgb = (color * intensity[..., None] * 255.0).round().clamp(0, 255).to(torch.uint8)
    bg = torch.as_tensor(background, dtype=torch.uint8, device=rgb.device)
    rgb = torch.where(mask[..., None], rgb, bg)
    return rgb.movedim(-1, -3).contiguous()


def shade_lambert(frags: Fragments, vertices_cam: torch.Tensor, faces: torch.Tensor, *,
                  vertex_colors: torch.Tensor | None = None, face_colors: torch.Tensor | None = None,
                  light_dir=HEADLIGHT, ambient: float = AMBIENT, smooth: bool = True,
                  background=(0, 0, 0), normals: torch.Tensor | None = None) -> torch.Tensor:
    """Lambert + ambient shading: ``colour * (ambient + (1 - ambient) * |n . l|)`` -> (..., 3, H, W) uint8
    (:func:`lambert_intensity`, :func:`lit_rgb`).

    Args:
        frags: fragments of ``vertices_cam`` / ``faces``.
        vertices_cam: (V, 3) or (B, V, 3) float32 camera frame (OpenCV).
        vertex_colors: (V, 3) float in [0, 1] per-vertex colours, or
        face_colors: (F, 3) float in [0, 1] per-face colours (e.g. ``palette[face_instance]``);
            light grey when neither is given.
        light_dir: direction TOWARDS the light in the camera frame; the default is a head light.
        ambient: ambient fraction in [0, 1]. Lighting is two-sided.
        background: RGB uint8 of empty pixels.
        normals: :func:`pixel_normals` of the same fragments (``smooth`` is then ignored), to share them
            with :func:`normal_map`.
    """
    if vertex_colors is not None and face_colors is not None:
        raise UsageError("vertex_colors, face_colors: give at most one")
    n = _normals(frags, vertices_cam, faces, smooth, normals)
    inten = lambert_intensity(n, light_dir, ambient)                      # (..., H, W)
    if vertex_colors is not None:
        check_shape("vertex_colors", vertex_colors, ["...", vertices_cam.shape[-2], 3])
        col = interpolate(vertex_colors.to(n.device, torch.float32), faces, frags)
    elif face_colors is not None:
        check_shape("face_colors", face_colors, [faces.shape[0], 3])
        col = interpolate(face_colors.to(n.device, torch.float32), None, frags, per="face")
    else:
        col = torch.full(n.shape, 0.75, dtype=n.dtype, device=n.device)
    return lit_rgb(col, inten, frags.mask, background)


def segmentation_image(face_instance: torch.Tensor, frags: Fragments) -> torch.Tensor:
    """Instance-id image (..., H, W) int32 from per-face ids ``face_instance (F,)`` (ids >= 1 for surfaces
    you want to label); 0 where no surface."""
    check_shape("face_instance", face_instance, [None])
    ids = face_instance.to(device=frags.face_id.device, dtype=torch.int32)
    if frags.face_id.numel() and int(frags.face_id.max()) >= ids.shape[0]:
        raise UsageError(f"face_instance: expected one id per face (at least {int(frags.face_id.max()) + 1}), "
                         f"got {ids.shape[0]}")
    return interpolate(ids[:, None], None, frags, per="face")[..., 0]  # background row: 0


def depth_image(depth: torch.Tensor, *, near: float | None = None, far: float | None = None) -> torch.Tensor:
    """Depth (..., H, W) metres -> grey uint8 (..., 3, H, W) for viewing: near = white, far = dark grey,
    background black. ``near``/``far`` default to the range of the valid depths."""
    valid = depth > 0
    if not bool(valid.any()):
        return torch.zeros(depth.shape[:-2] + (3,) + depth.shape[-2:], dtype=torch.uint8, device=depth.device)
    lo = float(depth[valid].min()) if near is None else near
    hi = float(depth[valid].max()) if far is None else far
    t = ((depth - lo) / max(hi - lo, 1e-9)).clamp(0, 1)
    g = (255.0 - 200.0 * t).round().to(torch.uint8)
    g = torch.where(valid, g, 0)
    return g.unsqueeze(-3).expand(depth.shape[:-2] + (3,) + depth.shape[-2:]).contiguous()


def contact_colors(labels: torch.Tensor, *, base=(0.78, 0.78, 0.78), contact=(0.9, 0.1, 0.1)) -> torch.Tensor:
    """Per-vertex colours (V, 3) float32 in [0, 1] from contact labels or probabilities ``labels (V,)``:
    a linear blend from ``base`` (0) to ``contact`` (1)."""
    check_shape("labels", labels, ["...", None])
    t = labels.to(torch.float32).clamp(0, 1)[..., None]
    b = torch.tensor(base, dtype=torch.float32, device=t.device)
    c = torch.tensor(contact, dtype=torch.float32, device=t.device)
    return b + t * (c - b)
