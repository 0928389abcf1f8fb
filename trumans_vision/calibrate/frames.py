"""The frames a calibration looks at: which ones (spread over segments and scenes), their geometric edges
(one wide rasterization each) and their video edges.

Only original segments are used: an augmented copy (``<seg>_augment<k>``) replays its base's video with
another chair shape, so its geometry does not match the video it points to. Frames listed in
``bad_frames.npy`` are skipped. Each frame is rasterized once with a wide camera ``K_render`` that covers
every candidate intrinsics of the search (:func:`render_camera`); the edge points are kept in normalised
image coordinates, so any candidate ``K`` maps them without rendering again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from trumans_vision._checks import DataError, UsageError

from .edges import GeometryEdges, VideoEdges, geometry_edges, video_edges

__all__ = ["FrameEdges", "SearchBox", "pick_segments", "frame_indices", "render_camera", "segment_frames"]


@dataclass(frozen=True)
class SearchBox:
    """The candidate intrinsics: horizontal field of view in [fov_min, fov_max] degrees (square pixels
    unless the fit frees fy) and principal point within ``pp_frac`` of the image size from the centre."""

    fov_min: float = 30.0
    fov_max: float = 110.0
    pp_frac: float = 0.1

    def __post_init__(self):
        if not 0 < self.fov_min < self.fov_max < 170:
            raise UsageError(f"fov range: expected 0 < min < max < 170 degrees, got {self.fov_min}..{self.fov_max}")
        if not 0 <= self.pp_frac < 0.5:
            raise UsageError(f"principal point range: expected a fraction in [0, 0.5), got {self.pp_frac}")

    def focal_range(self, width: int) -> tuple[float, float]:
        """(f_min, f_max) in pixels for an image ``width`` pixels wide."""
        f = lambda deg: (width / 2.0) / math.tan(math.radians(deg) / 2.0)  # noqa: E731
        return f(self.fov_max), f(self.fov_min)


@dataclass
class FrameEdges:
    """One sampled frame: where it is (segment, scene, global ``frame``, video ``frame_id``), its geometric
    edges (normalised coordinates) and its video edges (pixels of the ``image_size`` (H, W) video)."""

    segment: str
    scene: str
    frame: int
    frame_id: int
    geometry: GeometryEdges
    video: VideoEdges
    edge_length: float
    """Total length of the geometric edges found (normalised units: 1 = fx pixels)."""


def pick_segments(release, names=None, *, max_segments: int | None = 12) -> list:
    """Original segments to calibrate from: ``names`` (each must exist and be original), else up to
    ``max_segments`` taken round-robin over the scenes (every scene before a second segment of one)."""
    segs = [s for s in release.segments if not s.is_augmented]
    if names:
        known = {s.name: s for s in release.segments}
        out = []
        for n in names:
            if n not in known:
                raise UsageError(f"segments: unknown segment {n!r}; the release has {len(known)} "
                                 f"(e.g. {', '.join(list(known)[:3])})")
            if known[n].is_augmented:
                raise UsageError(f"segments: {n!r} is an augmented copy (its video shows {known[n].base}); "
                                 "calibrate from original segments")
            out.append(known[n])
        return out
    by_scene: dict[str, list] = {}
    for s in segs:
        by_scene.setdefault(s.scene, []).append(s)
    order = []
    for k in range(max(len(v) for v in by_scene.values()) if by_scene else 0):
        order += [v[k] for v in by_scene.values() if k < len(v)]
    return order if max_segments is None else order[:int(max_segments)]


def frame_indices(release, seg, per_segment: int) -> np.ndarray:
    """(n,) int64 global frames of ``seg`` spread evenly (the middle of ``per_segment`` equal parts), bad
    frames moved to the nearest good frame of their part."""
    if int(per_segment) < 1:
        raise UsageError(f"frames_per_segment: expected >= 1, got {per_segment}")
    n = seg.num_frames
    bounds = np.linspace(0, n, min(int(per_segment), n) + 1)
    out = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        part = np.arange(int(math.ceil(a)), max(int(math.ceil(b)), int(math.ceil(a)) + 1)) + seg.start
        part = part[part < seg.stop]
        good = part[~release.is_bad(part)]
        if len(good):
            mid = 0.5 * (a + b) + seg.start
            out.append(int(good[np.argmin(np.abs(good + 0.5 - mid))]))
    return np.unique(np.asarray(out, np.int64))


def render_camera(box: SearchBox, image_size: tuple[int, int], density: float) -> tuple[np.ndarray, tuple[int, int]]:
    """A wide camera (K (3, 3), (H, W)) whose view covers every candidate of ``box`` for an ``image_size``
    video, at ``density`` pixels per normalised unit (its focal length)."""
    H, W = image_size
    f_min, _ = box.focal_range(W)
    half_x = (0.5 + box.pp_frac) * W / f_min + 2.0 / density
    half_y = (0.5 + box.pp_frac) * H / f_min + 2.0 / density
    w, h = int(math.ceil(2 * half_x * density)), int(math.ceil(2 * half_y * density))
    K = np.array([[density, 0.0, w / 2.0], [0.0, density, h / 2.0], [0.0, 0.0, 1.0]])
    return K, (h, w)


def segment_frames(release, seg, frames: np.ndarray, K_render: np.ndarray, render_size: tuple[int, int], *,
                   body_model, cache: dict, body_margin: float = 0.05, crease_deg: float = 30.0,
                   canny=(20.0, 60.0)) -> list[FrameEdges]:
    """Geometric and video edges of the global ``frames`` of one original segment ``seg`` (checked by
    :func:`trumans_vision.renderers.job.preflight` first: the scene mesh and the video exist, the video
    holds every frame of the segment's motion and decodes, the body and chair poses are finite)."""
    import torch

    from trumans_vision.cameras import follow_cameras
    from trumans_vision.renderers import interpolate, rasterize
    from trumans_vision.renderers.scene import HUMAN_ID, load_segment_scene

    frames = np.asarray(frames, np.int64)
    body_faces = body_model.faces.cpu().numpy().astype(np.int64)
    sc = load_segment_scene(release, seg, frames, body_faces, contact=False, cache=cache)
    cams = follow_cameras(release, seg, pelvis_rest=body_model.rest_joints()[0, 0].detach().cpu().numpy())
    with torch.no_grad():
        params = {k: torch.from_numpy(v) for k, v in release.body_params(frames).items()}
        body_v = body_model(params).vertices.cpu().numpy()
    fids = np.asarray(release.array("frame_id")[frames], np.int64)
    Kr = torch.as_tensor(K_render, dtype=torch.float32)
    out = []
    with release.video(seg.name) as vid:
        for k, fr in enumerate(frames):
            geo = sc.geometry(k, body_v[k])
            T = cams.world_to_cam[int(fr) - seg.start]
            vc = geo.vertices.astype(np.float64) @ T[:3, :3].T + T[:3, 3]
            frags = rasterize(torch.from_numpy(vc.astype(np.float32)), torch.from_numpy(geo.faces), Kr, render_size)
            body = geo.face_instance == HUMAN_ID
            body_px = interpolate(torch.from_numpy(body[:, None]), None, frags, per="face")[..., 0].numpy()
            g = geometry_edges(frags, vc, geo.faces, K_render, counts=~body, masked_pixels=body_px,
                               mask_margin=body_margin, crease_deg=crease_deg)
            rgb = vid.read(int(fids[k]))
            ve = video_edges(rgb, low=canny[0], high=canny[1])
            out.append(FrameEdges(seg.name, seg.scene, int(fr), int(fids[k]), g, ve,
                                  float(len(g)) / float(K_render[0, 0])))
    if not out:
        raise DataError(f"segment {seg.name}: no frame to calibrate from (every frame is in bad_frames.npy)")
    return out
