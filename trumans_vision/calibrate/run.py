"""``calibrate_release``: the follow camera's intrinsics measured from a release's videos.

Frames are sampled across original segments and scenes (:mod:`.frames`), each rasterized once wide; the
fit (:mod:`.fit`) runs a coarse grid search then point-to-line least squares over all frames together.
Confidence: the same refinement per frame and per scene from the joint estimate (their spread says
whether one camera explains every video), the RMS point-to-line residual in pixels and the fraction of
geometric edge points that found a video edge. The calibration is refused (``DataError``, one line) when
the data cannot support one: fewer than ``min_frames`` frames with scene edges in view, or too few
geometric edges matching video edges after the fit.

Example::

    cal = calibrate_release("Data_release", frames_per_segment=8)
    cal.K                  # (3, 3) float64
    write_intrinsics("intrinsics.json", cal.record())      # what `render --intrinsics` reads
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from trumans_vision._checks import DataError, UsageError

from . import fit as F
from .frames import SearchBox, frame_indices, pick_segments, render_camera, segment_frames

__all__ = ["Calibration", "calibrate_release", "MIN_EDGE_LENGTH", "MIN_FRAME_INLIERS", "MIN_INLIER_FRACTION"]

log = logging.getLogger(__name__)

MIN_EDGE_LENGTH = 1.0
"""A frame is usable when its geometric edges (scene and objects, body masked) are at least this long in
normalised units (1 = fx pixels; about two thirds of the image width at the 76-degree guess)."""
MIN_FRAME_INLIERS = 100
"""A frame gets its own estimate (for the spread) with at least this many matched edge points."""
MIN_INLIER_FRACTION = 0.3
"""Below this fraction of inside geometric edge points matching a video edge the fit is refused."""
MAX_CONDITION = 1e4
"""A frame's own estimate needs a least-squares normal matrix better conditioned than this (edges in one
direction only cannot fix the focal length and the principal point together)."""
RENDER_DENSITY = 300.0
"""Pixels per normalised unit of the wide rasterization (its focal length)."""


@dataclass
class Calibration:
    """A measured video camera: ``K`` (3, 3) float64 for ``image_size`` (H, W) videos and its confidence.

    ``per_frame``: one dict per sampled frame (segment, scene, frame, frame_id, edge_length, and, where
    the frame supports its own estimate, fx, fy, cx, cy, inliers, residual_px); ``per_scene``: scene ->
    estimate over its frames; ``spread``: robust standard deviations (1.4826 MAD) of the per-frame fx, fy,
    cx, cy in pixels and of fx in percent; ``residual_px``: RMS point-to-line residual of the matched
    points; ``inlier_fraction``: matched / inside geometric edge points.
    """

    K: np.ndarray
    image_size: tuple[int, int]
    fixed_aspect: bool
    frames_sampled: int
    frames_used: int
    residual_px: float
    median_abs_px: float
    inlier_fraction: float
    spread: dict
    per_scene: dict
    per_frame: list
    source_release: str
    seconds: float
    search: dict = field(default_factory=dict)

    @property
    def fov_x_deg(self) -> float:
        return math.degrees(2 * math.atan(self.image_size[1] / 2.0 / self.K[0, 0]))

    def record(self) -> dict:
        """The JSON record (:mod:`trumans_vision.intrinsics` format) of this calibration."""
        from trumans_vision.intrinsics import FORMAT, FORMAT_VERSION

        H, W = self.image_size
        return {
            "format": FORMAT, "format_version": FORMAT_VERSION, "camera": "follow",
            "K": self.K.tolist(), "fx": float(self.K[0, 0]), "fy": float(self.K[1, 1]), "cx": float(self.K[0, 2]),
            "cy": float(self.K[1, 2]), "image_size": [int(H), int(W)], "fov_x_deg": self.fov_x_deg,
            "fixed_aspect": self.fixed_aspect,
            "method": "geometric edges of the scene and object meshes (creases, occlusions; body masked) matched "
                      "one-sided to the videos' Canny edges: coarse grid on the truncated distance transform, "
                      "then point-to-line least squares",
            "source_release": self.source_release, "frames_sampled": self.frames_sampled,
            "frames_used": self.frames_used, "residual_px": self.residual_px, "median_abs_px": self.median_abs_px,
            "inlier_fraction": self.inlier_fraction, "spread": self.spread, "per_scene": self.per_scene,
            "per_frame": self.per_frame, "seconds": self.seconds, "search": self.search,
        }


def _robust_std(x: np.ndarray) -> float:
    x = np.asarray(x, np.float64)
    if len(x) < 2:
        return float("nan")
    return float(1.4826 * np.median(np.abs(x - np.median(x))))


def _theta_dict(theta) -> dict:
    return {"fx": float(theta[0]), "fy": float(theta[1]), "cx": float(theta[2]), "cy": float(theta[3])}


def calibrate_release(root: str | Path, *, segments=None, frames_per_segment: int = 8, max_segments: int = 12,
                      fixed_aspect: bool = True, search: SearchBox | None = None, min_frames: int = 3,
                      progress: bool = False, threads: int | None = 1) -> Calibration:
    """Measure the follow camera's intrinsics from the videos of the release at ``root``.

    Args:
        segments: original segment names to use (default: up to ``max_segments``, round-robin over scenes).
        frames_per_segment: frames sampled per segment (evenly spread, bad frames avoided).
        fixed_aspect: square pixels (fx = fy); False fits fx and fy apart.
        search: the candidate box (:class:`~trumans_vision.calibrate.frames.SearchBox`: FOV 30-110 degrees,
            principal point within 10 % of the image size of the centre).
        min_frames: fewest usable frames (scene edges in view) to give an answer.
        progress: a tqdm bar over the sampled frames.
        threads: torch threads while rasterizing (restored afterwards; None leaves the setting).

    Raises FileNotFoundError (no ``video_render/`` folder, a missing video or scene mesh) or DataError
    (a video shorter than its segment's motion or undecodable, no usable edges, a failed fit), one line
    naming the file or segment.
    """
    import torch

    from trumans_vision.release import TrumansRelease

    t0 = time.perf_counter()
    search = SearchBox() if search is None else search
    if int(min_frames) < 1:
        raise UsageError(f"min_frames: expected >= 1, got {min_frames}")
    rel = TrumansRelease(root)
    vdir = rel.path("video_render")
    if not vdir.is_dir() or not any(vdir.glob("*.pkl.mp4")):
        raise FileNotFoundError(f"{vdir}: no videos (video_render/<segment>.pkl.mp4); the intrinsics are "
                                "measured from the videos")
    segs = pick_segments(rel, segments, max_segments=max_segments)
    if not segs:
        raise DataError(f"{rel.path('seg_name.npy')}: no original segment to calibrate from")
    plans = [(s, frame_indices(rel, s, frames_per_segment)) for s in segs]
    old = torch.get_num_threads()
    if threads is not None:
        torch.set_num_threads(int(threads))
    try:
        frames, size = _sample(rel, plans, search, progress)
    finally:
        torch.set_num_threads(old)
    usable = [f for f in frames if f.edge_length >= MIN_EDGE_LENGTH]
    if len(usable) < int(min_frames):
        bad = sorted({f.segment for f in frames} - {f.segment for f in usable})
        scenes = sorted({str(rel.path("Scene_mesh", f"{f.scene}.obj")) for f in frames if f.segment in bad})
        raise DataError(f"segment {', '.join(bad) or segs[0].name}: {len(usable)} of {len(frames)} sampled frames "
                        f"have scene edges in view (need {min_frames}); the scene mesh "
                        f"({', '.join(scenes) or 'Scene_mesh'}) and objects show no usable creases or outlines")
    data = F.FitFrames.from_edges(usable)
    theta = F.coarse_search(data, search.focal_range(size[1]), search.pp_frac)
    theta, stats = F.icp(data, theta, fixed_aspect=fixed_aspect)
    if stats.inlier_fraction < MIN_INLIER_FRACTION or not np.isfinite(theta).all():
        raise DataError(f"{rel.root}: the videos do not match the scene meshes: {100 * stats.inlier_fraction:.0f} % "
                        f"of the geometric edges found a video edge after the fit (need "
                        f"{100 * MIN_INLIER_FRACTION:.0f} %); residual {stats.residual_px:.2f} px")
    per_frame, spread, per_scene = _confidence(rel, data, theta, usable, frames, fixed_aspect, int(min_frames))
    K = np.array([[theta[0], 0.0, theta[2]], [0.0, theta[1], theta[3]], [0.0, 0.0, 1.0]])
    return Calibration(K, size, bool(fixed_aspect), len(frames), spread["frames"], stats.residual_px,
                       stats.median_abs_px, stats.inlier_fraction, spread, per_scene, per_frame,
                       str(rel.root.resolve()), time.perf_counter() - t0,
                       {"fov_deg": [search.fov_min, search.fov_max], "principal_point_frac": search.pp_frac,
                        "frames_per_segment": int(frames_per_segment),
                        "segments": [s.name for s in segs]})


def _confidence(rel, data, theta, usable: list, frames: list, fixed_aspect: bool, min_frames: int):
    """Per-frame estimates (the refinement of one frame from the joint ``theta``; a frame needs
    :data:`MIN_FRAME_INLIERS` matched points and edges that pin every parameter down), their robust spread
    and per-scene estimates -> (per_frame rows, spread dict, per_scene dict)."""
    per_frame, est = [], []
    for i, f in enumerate(usable):
        # the frame alone (its points in the same order): each refinement maps its own points, not all frames'
        th, st = F.icp(data.subset([i]), theta, radii=(1.5,), fixed_aspect=fixed_aspect)
        row = {"segment": f.segment, "scene": f.scene, "frame": f.frame, "frame_id": f.frame_id,
               "edge_length": round(f.edge_length, 3), "inliers": int(st.inliers[0])}
        if st.inliers[0] >= MIN_FRAME_INLIERS and np.linalg.cond(st.normal_matrix) < MAX_CONDITION:
            row.update(_theta_dict(th), residual_px=float(st.rms[0]))
            est.append(th)
        per_frame.append(row)
    per_frame += [{"segment": f.segment, "scene": f.scene, "frame": f.frame, "frame_id": f.frame_id,
                   "edge_length": round(f.edge_length, 3), "inliers": 0, "unusable": True}
                  for f in frames if f.edge_length < MIN_EDGE_LENGTH]
    if len(est) < min_frames:
        raise DataError(f"{rel.root}: only {len(est)} frames match enough video edges for their own estimate "
                        f"(need {min_frames}); the calibration cannot be trusted")
    est = np.array(est)
    spread = {k: _robust_std(est[:, j]) for j, k in enumerate(("fx", "fy", "cx", "cy"))}
    spread["fx_percent"] = 100.0 * spread["fx"] / float(theta[0])
    spread["frames"] = len(est)
    per_scene = {}
    for scene in dict.fromkeys(f.scene for f in usable):
        idx = [i for i, f in enumerate(usable) if f.scene == scene]
        th, st = F.icp(data, theta, radii=(2.5, 1.5), fixed_aspect=fixed_aspect, frames=idx)
        per_scene[scene] = {**_theta_dict(th), "frames": len(idx), "residual_px": st.residual_px,
                            "inlier_fraction": st.inlier_fraction}
    return per_frame, spread, per_scene


def _sample(rel, plans, search: SearchBox, progress: bool):
    """Edges of every planned frame -> (list of FrameEdges, video size (H, W))."""
    from tqdm import tqdm

    from trumans_vision.renderers.job import preflight

    for seg, _ in plans:  # every segment checked before any work: bad input stops in seconds
        preflight(rel, seg, np.arange(seg.start, seg.stop, dtype=np.int64), True)
    with rel.video(plans[0][0].name) as v:
        w, h = v.size
    size = (int(h), int(w))
    Kr, rsize = render_camera(search, size, RENDER_DENSITY)
    body_model = rel.body_model()
    out = []
    cache: dict = {}
    with tqdm(total=sum(len(f) for _, f in plans), desc="calibrate frames", unit="frame",
              disable=not progress) as bar:
        for seg, frames in plans:
            got = segment_frames(rel, seg, frames, Kr, rsize, body_model=body_model, cache=cache)
            for f in got:
                if f.video.size != size:
                    raise DataError(f"{rel.video_path(seg.name)}: video is {f.video.size[1]}x{f.video.size[0]}, "
                                    f"the first video was {size[1]}x{size[0]} (one camera per release)")
            out += got
            bar.update(len(frames))
    return out, size
