"""The per-view annotation rows of one segment (``ann.<view>.*``, :mod:`trumans_vision.view_labels`), built
frame by frame by the regeneration job (from the depth and segmentation it just rendered) and by
``trumans-vision migrate`` (from the frame files of an older render): the same code on the same values,
so a migrated render equals a fresh one byte for byte (on the CPU).

Only what the render holds is used: the depth map when the depth modality is rendered, the segmentation
when seg is. Keypoints: the joints and the 5 landmark vertices posed in each view's camera (batch of one,
moved there with the float32 ``world_to_cam`` a sample serves, projected with its float32 ``K``): what
TrumansFrames computed per sample before, bit for bit. Box and visible fraction: the frame's body posed
once (batch of one, world frame), moved into each camera; for the fraction rasterized alone in the view
(:func:`~trumans_vision.renderers.rasterize`, in the viewport of its box; not at all when no vertex
projects into the image).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from trumans_vision.rendered_format import ANNOTATIONS_VERSION, MODALITIES, frame_file, row_name
from trumans_vision.view_labels import (
    LABEL_FIELDS,
    camera_params,
    empty_labels,
    frame_labels,
    human_ids,
)

__all__ = ["SegmentLabels", "annotation_record"]


def annotation_record(modalities) -> dict:
    """The ``meta.json`` record of the rows: version and which rendered maps they used."""
    mods = set(modalities)
    return {"version": ANNOTATIONS_VERSION, "occlusion": "depth" if "depth" in mods else "none",
            "segmentation": "seg" in mods}


class SegmentLabels:
    """Label rows of one segment's views.

    ``views``: name -> camera (``K`` (3, 3), ``world_to_cam`` (T, 4, 4), ``image_size`` (H, W)) of the
    segment's rendered frames; ``body``: block -> (T, n) world-frame SMPL-X parameters; ``pelvis_rest``
    (3,) m; ``body_model``: the SMPL-X model the frames were rendered with (posing runs where it is);
    ``instances``: the instance table; ``out`` / ``segment``: where missing maps are read from;
    ``compiled``: rasterize the body alone with the compiled rasterizer (the same fragments bit for bit; the
    eager one where no compiler works).
    """

    def __init__(self, out: Path, segment: str, views: dict, modalities, body: dict, pelvis_rest, body_model,
                 instances: dict, *, compiled: bool = False):
        self.out, self.segment, self.views = Path(out), segment, views
        self.compiled = bool(compiled)
        self.modalities = tuple(modalities)
        self.body = {k: np.asarray(v, np.float32) for k, v in body.items()}
        self.pelvis = np.asarray(pelvis_rest, np.float64)
        self.bm = body_model
        self.human = human_ids(instances)
        T = len(next(iter(self.body.values())))
        self.rows = {v: empty_labels(T) for v in views}
        self._faces = body_model.faces.to(torch.int64)
        self._world = None
        self._K = {n: torch.from_numpy(np.asarray(c.K, np.float32)).to(body_model.device) for n, c in views.items()}

    def _read(self, view: str, modality: str, fid: int):
        a = MODALITIES[modality].read(frame_file(self.out, self.segment, view, modality, fid))
        return a[:, :, 0] if a.ndim == 3 else a

    def _world_vertices(self, k: int) -> np.ndarray:
        """(V, 3) float64 world m of frame ``k``'s body posed alone (batch of one; once per frame)."""
        if self._world is None or self._world[0] != k:
            from trumans_vision.view_labels import pose_in_camera as pose

            params = {b: v[k] for b, v in self.body.items()}
            self._world = (k, pose(self.bm, params)[0])
        return self._world[1]

    def _body_pixels(self, view: str, verts_cam: np.ndarray, hw) -> int:
        """Pixels the body covers rasterized alone in the view; rasterized in the viewport of its vertex box
        (K shifted by whole pixels) when every vertex is in front of the near plane (the silhouette lies
        inside the box then), else in the whole image."""
        from .raster import rasterize

        K = self._K[view]
        h, w = hw
        v = torch.from_numpy(verts_cam.astype(np.float32)).to(self.bm.device)
        if verts_cam[:, 2].min() > 0.02:
            uv = verts_cam[:, :2] / verts_cam[:, 2:] * np.asarray(self.views[view].K, np.float64)[[0, 1], [0, 1]] + \
                np.asarray(self.views[view].K, np.float64)[[0, 1], [2, 2]]
            x0, y0 = (max(int(np.floor(c)) - 1, 0) for c in uv.min(0))
            x1, y1 = min(int(np.ceil(uv[:, 0].max())) + 1, w), min(int(np.ceil(uv[:, 1].max())) + 1, h)
            if x1 <= x0 or y1 <= y0:
                return 0
            K = K.clone()
            K[0, 2] -= x0
            K[1, 2] -= y0
            hw = (y1 - y0, x1 - x0)
        return int((rasterize(v, self._faces, K, image_size=hw, compiled=self.compiled).face_id >= 0).sum())

    def frame(self, k: int, fid: int, view: str, *, depth: np.ndarray | None = None,
              seg: np.ndarray | None = None) -> None:
        """Fill row ``k`` (release frame id ``fid``) of ``view``; ``depth`` (H, W) m / ``seg`` (H, W) ids: the
        maps just rendered (read from the frame files when not given and the modality is rendered)."""
        from trumans_vision.keypoints import coco18_from_parts, coco18_vertex_ids

        cam = self.views[view]
        hw = tuple(int(x) for x in cam.image_size)
        # the K and world_to_cam a sample serves (float32): labels that a user reproduces from the sample
        K = np.asarray(cam.K, np.float32)
        T = np.asarray(cam.world_to_cam[k], np.float32)
        params = camera_params({b: v[k] for b, v in self.body.items()}, T, self.pelvis)
        # keypoints: joints + the 5 landmark vertices posed in the camera (what a full pose gives there)
        with torch.no_grad():
            j, fv = self.bm.joints_and_vertices({n: torch.from_numpy(np.asarray(x, np.float32))[None].to(
                self.bm.device) for n, x in params.items()}, coco18_vertex_ids("smplx"))
        pts = coco18_from_parts(j.double().cpu().numpy(), fv.double().cpu().numpy())[0]
        # box and silhouette: the frame's world-posed body moved into the camera (float64)
        T64 = T.astype(np.float64)
        verts = self._world_vertices(k) @ T64[:3, :3].T + T64[:3, 3]
        if depth is None and "depth" in self.modalities:
            depth = self._read(view, "depth", fid)
        if seg is None and "seg" in self.modalities:
            seg = self._read(view, "seg", fid)
        labs = frame_labels(params, verts, None, K, hw, depth=depth, seg=seg, human=self.human, points=pts,
                            body_pixels=lambda: self._body_pixels(view, verts, hw))
        for f in LABEL_FIELDS:
            self.rows[view][f][k] = labs[f]

    def arrays(self) -> dict[str, np.ndarray]:
        """Row name (``ann.<view>.<field>``) -> (T, ...) array, for :func:`write_segment_arrays` ``rows=``."""
        return {row_name(f"ann.{{view}}.{f}", v): a for v, r in self.rows.items() for f, a in r.items()}
