"""The synthetic release's ``video_render/<seg>.pkl.mp4``: the static scene and the posed body rendered
from the follow camera with the rasterizer (flat Lambert, head light), written as mp4v.

Options (the defaults give the release's usual bytes): ``K``, the video camera's intrinsics (default
:data:`.layout.K_VIDEO`, the 76-degree guess), and ``distractors``, texture edges painted into the video only
(:class:`.distractors.Distractors`: a checker floor, posters), for testing a calibration of the intrinsics."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .layout import COLORS, FPS, K_VIDEO, VIDEO_SIZE

__all__ = ["face_colors", "render_video"]


def face_colors(pieces_colors: list[tuple[int, tuple]]) -> np.ndarray:
    return np.concatenate([np.tile(np.asarray(c, np.float32), (n, 1)) for n, c in pieces_colors])


def render_video(path: Path, static_v: np.ndarray, static_f: np.ndarray, static_c: np.ndarray,
                  body_v: np.ndarray, body_f: np.ndarray, world_to_cam: np.ndarray, bar=None, *,
                  K: np.ndarray | None = None, distractors=None, static_kinds: np.ndarray | None = None) -> None:
    """Shaded RGB frames (flat Lambert, head light) of the static scene + the body -> an mp4v .pkl.mp4.

    static_v (V, 3) / static_f (F, 3) / static_c (F, 3): the static soup, world m; body_v (T, Vb, 3) world m;
    world_to_cam (T, 4, 4). ``K`` (3, 3): the video intrinsics (default K_VIDEO). ``distractors``: a
    :class:`~trumans_vision.synthetic.distractors.Distractors` painted over the faces whose ``static_kinds``
    (F,) int is FLOOR or WALL (both needed together).
    """
    import cv2
    import torch

    from trumans_vision.io import atomic_write
    from trumans_vision.renderers import interpolate, rasterize

    H, W = VIDEO_SIZE
    nb = len(body_f)
    faces = torch.as_tensor(np.concatenate([static_f, body_f + len(static_v)]), dtype=torch.int64)
    colors = torch.as_tensor(np.concatenate([static_c, np.tile(np.float32(COLORS["body"]), (nb, 1))]))
    if (distractors is None) != (static_kinds is None):
        raise TypeError("render_video: distractors and static_kinds go together")
    K64 = np.asarray(K_VIDEO if K is None else K, np.float64)
    K = torch.as_tensor(K64, dtype=torch.float32)
    if distractors is not None:
        kinds = torch.from_numpy(np.concatenate([np.asarray(static_kinds, np.int64), np.zeros(nb, np.int64)])[:, None])
        ray = _pixel_rays(K64, H, W)
    sv = torch.as_tensor(static_v, dtype=torch.float64)
    bg = torch.tensor([0.1, 0.1, 0.12])
    with atomic_write(path, suffix=".mp4") as tmp:
        writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), FPS, (W, H))
        if not writer.isOpened():
            raise RuntimeError(f"{path}: OpenCV cannot write mp4v video")
        try:
            for t in range(len(body_v)):
                T = torch.as_tensor(world_to_cam[t], dtype=torch.float64)
                v = torch.cat([sv, torch.as_tensor(body_v[t], dtype=torch.float64)])
                vc = (v @ T[:3, :3].T + T[:3, 3]).to(torch.float32)
                fr = rasterize(vc, faces, K, (H, W), cull_backfaces=True)  # every piece is closed
                tri = vc[faces]
                n = torch.linalg.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
                n = n / n.norm(dim=1, keepdim=True).clamp_min(1e-12)
                view = tri.mean(1)
                view = view / view.norm(dim=1, keepdim=True).clamp_min(1e-12)
                shade = 0.25 + 0.75 * (n * view).sum(1).abs()
                fc = colors * shade[:, None]
                img = torch.where(fr.mask[..., None], interpolate(fc, None, fr, per="face"), bg)
                if distractors is not None:
                    kind = interpolate(kinds, None, fr, per="face")[..., 0].numpy()      # OTHER where no face
                    img = torch.from_numpy(_paint(img.numpy(), distractors, fr.depth.numpy(), ray, kind,
                                                  world_to_cam[t]))
                rgb = (img.clamp(0, 1) * 255 + 0.5).to(torch.uint8).numpy()
                writer.write(np.ascontiguousarray(rgb[..., ::-1]))
                if bar is not None:
                    bar.update(1)
        finally:
            writer.release()


def _pixel_rays(K: np.ndarray, H: int, W: int) -> np.ndarray:
    """(H, W, 3) float64 camera-frame rays through the pixel centres with z = 1."""
    u, v = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    return np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)


def _paint(img: np.ndarray, distractors, depth: np.ndarray, ray: np.ndarray, kind: np.ndarray,
           world_to_cam: np.ndarray) -> np.ndarray:
    """The frame ``img`` (H, W, 3) float with the distractors painted at the pixels' world points."""
    T = np.asarray(world_to_cam, np.float64)
    cam = ray * depth[..., None].astype(np.float64)
    world = (cam - T[:3, 3]) @ T[:3, :3]                  # R^T (X_cam - t), row vectors
    return distractors.paint(img, world, np.where(depth > 0, kind, 0))
