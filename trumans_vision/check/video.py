"""The checker's ``video_alignment`` score: our regenerated scene edges against the video frame.

For a follow-view frame of a rendered dataset (or a frame of the release itself) the sample names its
source release (``sample["video_release"]``, set by :mod:`.sources`), so the scene and object meshes are at
hand: the frame's scene and objects are rasterized with the sample's ``K`` and camera (the posed body,
which the checker renders anyway, hides what it covers), their exact geometric edges drawn
(:func:`trumans_vision.calibrate.edges.geometry_edges`, body masked) and
compared with the image's edges by :func:`trumans_vision.calibrate.align.frame_alignment`. A label set
drawn with the wrong intrinsics shows up as a best focal scale or shift away from (1, 0, 0).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["VideoScenes", "alignment_overlay", "score_video_alignment"]

MARGIN = 0.2
"""The geometry is rasterized this fraction of the image size beyond each side (the search's zoom-out
brings points from outside the image in)."""


class VideoScenes:
    """Source releases and their segments' static scenes, opened once per checker run."""

    def __init__(self):
        self._releases: dict = {}
        self._cache: dict = {}

    def _release(self, root: str):
        from trumans_vision.release import TrumansRelease

        if root not in self._releases:
            self._releases[root] = TrumansRelease(root)
        return self._releases[root]

    def edges(self, root: str, segment: str, frame_id: int, world_to_cam: np.ndarray, K: np.ndarray,
              size: tuple[int, int], body_depth: np.ndarray | None):
        """Geometric edges (:class:`~trumans_vision.calibrate.edges.GeometryEdges`) of release frame
        ``frame_id`` of ``segment`` seen by ``world_to_cam`` (4, 4) / ``K`` (3, 3) at ``size`` (H, W): the
        scene and objects rasterized (with a margin), pixels where ``body_depth`` (H, W) m (the checker's
        render of the posed body, 0 = none) is nearer masked out; None when the segment or frame is not in
        the release."""
        import torch

        from trumans_vision.calibrate.edges import geometry_edges
        from trumans_vision.renderers import rasterize
        from trumans_vision.renderers.scene import load_segment_scene

        rel = self._release(root)
        try:
            seg = rel.segment(segment)
        except KeyError:
            return None
        fids = np.asarray(rel.array("frame_id")[seg.start:seg.stop], np.int64)
        hit = np.flatnonzero(fids == int(frame_id))
        if not len(hit):
            return None
        frame = seg.start + int(hit[0])
        sc = load_segment_scene(rel, seg, np.array([frame]), np.zeros((0, 3), np.int64), contact=False,
                                cache=self._cache)
        geo = sc.geometry(0, np.zeros((0, 3), np.float32))
        T = np.asarray(world_to_cam, np.float64)
        vc = geo.vertices.astype(np.float64) @ T[:3, :3].T + T[:3, 3]
        H, W = size
        mx, my = int(round(MARGIN * W)), int(round(MARGIN * H))
        Kr = np.asarray(K, np.float64).copy()
        Kr[0, 2] += mx
        Kr[1, 2] += my
        fr = rasterize(torch.from_numpy(vc.astype(np.float32)), torch.from_numpy(geo.faces),
                       torch.from_numpy(Kr.astype(np.float32)), (H + 2 * my, W + 2 * mx))
        hidden = None
        if body_depth is not None:  # where the posed body is nearer than the scene: masked, with a margin
            bd = np.zeros(tuple(fr.depth.shape), np.float32)
            bd[my:my + H, mx:mx + W] = body_depth
            depth = fr.depth.numpy()
            hidden = (bd > 0) & ((depth == 0) | (bd < depth))
        return geometry_edges(fr, vc, geo.faces, Kr, counts=np.ones(len(geo.faces), bool), masked_pixels=hidden)


def alignment_overlay(image: np.ndarray, video_edges: np.ndarray, al) -> np.ndarray:
    """The image (H, W, 3) uint8 darkened, its edges (H, W) bool in grey, the geometric edges under the
    sample's K in red and under the best focal scale and shift in green."""
    out = (image.astype(np.float32) * 0.55).astype(np.uint8)
    out[video_edges] = (170, 170, 170)
    H, W = out.shape[:2]
    for pts, col in ((al.best_points, (40, 230, 40)), (al.points, (255, 40, 40))):
        ij = np.floor(pts).astype(np.int64)
        ok = (ij[:, 0] >= 0) & (ij[:, 0] < W) & (ij[:, 1] >= 0) & (ij[:, 1] < H)
        out[ij[ok, 1], ij[ok, 0]] = col
    return out


def score_video_alignment(res, sample: dict, image: np.ndarray, K: np.ndarray, world_to_cam: np.ndarray,
                          body_depth: np.ndarray | None, scenes: VideoScenes, out_dir: Path | None) -> None:
    """Fill ``res`` (a FrameResult) with ``video_alignment`` (score, raw = best focal scale), a note with the
    agreements and the best shift, and (with ``out_dir``) the overlay picture. ``image`` (3, H, W) uint8 and
    ``K`` as checked; ``body_depth`` (H, W) m: the posed body rendered with K (0 = none), or None."""
    from trumans_vision.calibrate.align import frame_alignment
    from trumans_vision.calibrate.edges import video_edges

    meta = sample.get("meta", {}) or {}
    h, w = image.shape[-2:]
    geo = scenes.edges(str(sample["video_release"]), str(meta.get("sequence", "")), int(meta.get("frame", -1)),
                       world_to_cam, K, (h, w), body_depth)
    if geo is None:
        res.notes.append(f"video_alignment: frame not found in the source release {sample['video_release']}")
        res.scores["video_alignment"] = None
        return
    rgb = np.ascontiguousarray(np.transpose(image, (1, 2, 0)))
    ve = video_edges(rgb, oriented=True)
    al = frame_alignment(geo, ve, K)
    res.scores["video_alignment"] = al.score
    res.raw["video_alignment"] = al.scale if al.score is not None else None
    if al.score is None:
        res.notes.append(f"video_alignment: n/a ({al.count} scene edge points in view, best agreement "
                         f"{al.best_agreement:.2f})")
    else:
        res.notes.append(f"video_alignment: {100 * al.agreement:.0f} % of {al.count} scene edge points on video "
                         f"edges under K, {100 * al.best_agreement:.0f} % under the best camera: focal scale "
                         f"{al.scale:.3f}, shift ({al.shift[0]:+.1f}, {al.shift[1]:+.1f}) px")
    if out_dir is not None:
        from .overlays import write_png

        name = f"{res.key}_video_alignment.png"
        write_png(Path(out_dir) / "frames" / name, alignment_overlay(rgb, ve.edges, al))
        res.pictures["video_alignment"] = f"frames/{name}"
