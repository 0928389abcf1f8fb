"""The per-view annotation rows of one segment (``ann.<view>.*``, :mod:`trumans_vision.view_labels`), built
frame by frame by the regeneration job (from the depth and segmentation it just rendered) and by
``trumans-vision migrate`` (from the frame files of an older render): the same code on the same values,
so a migrated render equals a fresh one byte for byte (on the CPU).

Only what the render holds is used: the depth map when the depth modality is rendered, the segmentation
when seg is; the body is posed in each view's camera (batch of one, moved there with the float32
``world_to_cam`` a sample serves and projected with its float32 ``K``) and, for the visible fraction,
rasterized alone in the view (:func:`~trumans_vision.renderers.rasterize`).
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
    pose_in_camera,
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
    ``instances``: the instance table; ``out`` / ``segment``: where missing maps are read from.
    """

    def __init__(self, out: Path, segment: str, views: dict, modalities, body: dict, pelvis_rest, body_model,
                 instances: dict):
        self.out, self.segment, self.views = Path(out), segment, views
        self.modalities = tuple(modalities)
        self.body = {k: np.asarray(v, np.float32) for k, v in body.items()}
        self.pelvis = np.asarray(pelvis_rest, np.float64)
        self.bm = body_model
        self.human = human_ids(instances)
        T = len(next(iter(self.body.values())))
        self.rows = {v: empty_labels(T) for v in views}
        self._faces = body_model.faces.to(torch.int64)
        self._K = {n: torch.from_numpy(np.asarray(c.K, np.float32)).to(body_model.device) for n, c in views.items()}

    def _read(self, view: str, modality: str, fid: int):
        a = MODALITIES[modality].read(frame_file(self.out, self.segment, view, modality, fid))
        return a[:, :, 0] if a.ndim == 3 else a

    def frame(self, k: int, fid: int, view: str, *, depth: np.ndarray | None = None,
              seg: np.ndarray | None = None) -> None:
        """Fill row ``k`` (release frame id ``fid``) of ``view``; ``depth`` (H, W) m / ``seg`` (H, W) ids: the
        maps just rendered (read from the frame files when not given and the modality is rendered)."""
        from .raster import rasterize

        cam = self.views[view]
        hw = tuple(int(x) for x in cam.image_size)
        # the K and world_to_cam a sample serves (float32): labels that a user reproduces from the sample
        K = np.asarray(cam.K, np.float32)
        params = camera_params({b: v[k] for b, v in self.body.items()},
                               np.asarray(cam.world_to_cam[k], np.float32), self.pelvis)
        verts, joints = pose_in_camera(self.bm, params)
        if depth is None and "depth" in self.modalities:
            depth = self._read(view, "depth", fid)
        if seg is None and "seg" in self.modalities:
            seg = self._read(view, "seg", fid)
        pixels = None
        if seg is not None:
            v = torch.from_numpy(verts.astype(np.float32)).to(self.bm.device)
            pixels = int((rasterize(v, self._faces, self._K[view], image_size=hw).face_id >= 0).sum())
        labs = frame_labels(params, verts, joints, K, hw, depth=depth, seg=seg, human=self.human,
                            body_pixels=pixels)
        for f in LABEL_FIELDS:
            self.rows[view][f][k] = labs[f]

    def arrays(self) -> dict[str, np.ndarray]:
        """Row name (``ann.<view>.<field>``) -> (T, ...) array, for :func:`write_segment_arrays` ``rows=``."""
        return {row_name(f"ann.{{view}}.{f}", v): a for v, r in self.rows.items() for f, a in r.items()}
