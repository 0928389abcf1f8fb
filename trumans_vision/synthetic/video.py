"""The synthetic release's ``video_render/<seg>.pkl.mp4``: the static scene and the posed body rendered
from the follow camera with the rasterizer (flat Lambert, head light), written as mp4v."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .layout import COLORS, FPS, K_VIDEO, VIDEO_SIZE

__all__ = ["face_colors", "render_video"]


def face_colors(pieces_colors: list[tuple[int, tuple]]) -> np.ndarray:
    return np.concatenate([np.tile(np.asarray(c, np.float32), (n, 1)) for n, c in pieces_colors])


def render_video(path: Path, static_v: np.ndarray, static_f: np.ndarray, static_c: np.ndarray,
                  body_v: np.ndarray, body_f: np.ndarray, world_to_cam: np.ndarray, bar=None) -> None:
    """Shaded RGB frames (flat Lambert, head light) of the static scene + the body -> an mp4v .pkl.mp4."""
    import cv2
    import torch

    from trumans_vision.io import atomic_write
    from trumans_vision.renderers import interpolate, rasterize

    H, W = VIDEO_SIZE
    nb = len(body_f)
    faces = torch.as_tensor(np.concatenate([static_f, body_f + len(static_v)]), dtype=torch.int64)
    colors = torch.as_tensor(np.concatenate([static_c, np.tile(np.float32(COLORS["body"]), (nb, 1))]))
    K = torch.as_tensor(K_VIDEO, dtype=torch.float32)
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
                rgb = (img.clamp(0, 1) * 255 + 0.5).to(torch.uint8).numpy()
                writer.write(np.ascontiguousarray(rgb[..., ::-1]))
                if bar is not None:
                    bar.update(1)
        finally:
            writer.release()
