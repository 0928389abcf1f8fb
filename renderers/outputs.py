"""Writers of the rendered dataset's files (format: ``renderers/job.py``'s docstring and ARCHITECTURE.md):
per-frame rgb / depth / seg / normal files of every view, ``<view>/instances.json``, and the segment's
per-frame arrays in format version 2 (:mod:`trumans_vision.io.segment_arrays`: contact labels and signed
distances, world-frame body parameters, world_to_cam per view, one ``.npy`` each). Every file goes
through :func:`trumans_vision.io.atomic_write` (temporary name, then rename)."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np
import torch

from trumans_vision.contact.sdf import pack_labels

from .manifest import write_json

__all__ = ["MODALITIES", "JPEG_QUALITY", "frame_file", "save_npz", "render_views", "write_view_files",
           "write_segment", "remove_stale_temporaries"]

MODALITIES = ("rgb", "depth", "seg", "normal")
_EXT = {"rgb": "jpg", "depth": "exr", "seg": "png", "normal": "exr"}
JPEG_QUALITY = 95


def frame_file(out: Path, segment: str, view: str, modality: str, frame_id: int) -> Path:
    """Path of one frame's file in the rendered dataset."""
    return Path(out) / segment / view / modality / f"{int(frame_id):06d}.{_EXT[modality]}"


def save_npz(path: Path, **arrays) -> Path:
    """Write an uncompressed ``.npz`` atomically and byte-deterministically (fixed zip timestamps)."""
    from trumans_vision.io import atomic_write

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as zf:
        for name in sorted(arrays):
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            b = io.BytesIO()
            np.lib.format.write_array(b, np.asanyarray(arrays[name]), allow_pickle=False)
            zf.writestr(info, b.getvalue())
    with atomic_write(path) as tmp:
        tmp.write_bytes(buf.getvalue())
    return Path(path)


def render_views(geo, views: dict, k: int, modalities, rgb_video, out, seg, fid, torch_faces, appearance=None):
    """Rasterize frame ``k`` in every view and write the modalities whose files are missing. ``appearance``:
    a :class:`~trumans_vision.renderers.appearance.FrameAppearance` for the non-follow RGB (None: flat
    Lambert); depth, seg and normals never depend on it."""
    import cv2

    from trumans_vision.io import atomic_write, write_exr, write_png16
    from trumans_vision.renderers import rasterize
    from trumans_vision.renderers.shading import normal_map, segmentation_image, shade_lambert

    v_world = torch.from_numpy(geo.vertices.astype(np.float32))
    inst = torch.from_numpy(geo.face_instance)
    cols = torch.from_numpy(geo.face_colors)
    for name, cam in views.items():
        todo = [m for m in modalities if not frame_file(out, seg, name, m, fid).is_file()]
        if not todo:
            continue
        T = torch.from_numpy(cam.world_to_cam[k].astype(np.float32))
        v_cam = v_world @ T[:3, :3].T + T[:3, 3]
        K = torch.from_numpy(np.asarray(cam.K, np.float32))
        frags = rasterize(v_cam, torch_faces, K, image_size=tuple(cam.image_size))
        for m in todo:
            path = frame_file(out, seg, name, m, fid)
            path.parent.mkdir(parents=True, exist_ok=True)
            if m == "rgb":
                if name == "follow" and rgb_video is not None:
                    rgb = rgb_video()
                    h, w = (int(x) for x in cam.image_size)
                    if rgb.shape[:2] != (h, w):
                        rgb = cv2.resize(rgb, (w, h), interpolation=cv2.INTER_AREA)
                elif appearance is not None:
                    rgb = appearance.shade(frags, v_cam, torch_faces, K, T[:3, :3]).permute(1, 2, 0).numpy()
                else:
                    rgb = shade_lambert(frags, v_cam, torch_faces, face_colors=cols).permute(1, 2, 0).numpy()
                with atomic_write(path) as tmp:
                    if not cv2.imwrite(str(tmp), cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR),
                                       [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY]):
                        raise OSError(f"{path}: cannot write JPEG")
            elif m == "depth":
                write_exr(path, frags.depth.numpy().astype(np.float32))
            elif m == "seg":
                write_png16(path, segmentation_image(inst, frags).numpy().astype(np.uint16))
            elif m == "normal":
                n = normal_map(frags, v_cam, torch_faces).permute(1, 2, 0).numpy()
                write_exr(path, n, half=True)


def write_view_files(seg_dir: Path, views: dict, frames, frame_ids, instances: dict) -> None:
    """``<seg>/<view>/instances.json`` for every view (the cameras go into the segment arrays)."""
    for name in views:
        vd = seg_dir / name
        vd.mkdir(parents=True, exist_ok=True)
        write_json(vd / "instances.json", {str(k): v for k, v in instances.items()})


def write_segment(seg_dir: Path, views: dict, params: dict, frames, frame_ids, *, signed: np.ndarray | None,
                  threshold: float, clamp: float, num_vertices: int, pelvis_rest: np.ndarray, gender: str) -> None:
    """The segment's per-frame arrays, format version 2 (``<seg>/arrays/``, ``meta.json`` last): world-frame
    SMPL-X parameters (T, n) float32, K + world_to_cam (T, 4, 4) + image size per view, and with ``signed``
    (T, V) float16 clamped distances the contact labels (signed < threshold) bit-packed."""
    from trumans_vision.io.segment_arrays import write_segment_arrays

    labels = None if signed is None else pack_labels(signed.astype(np.float32) < threshold)
    write_segment_arrays(seg_dir, frame_ids=frame_ids, frames=frames, body=params, pelvis_rest=pelvis_rest,
                         cameras={n: (c.K, c.world_to_cam, c.image_size) for n, c in views.items()},
                         gender=gender, labels=labels, signed=signed, num_vertices=num_vertices,
                         threshold=threshold, clamp=clamp)


def remove_stale_temporaries(seg_dir: Path) -> None:
    """Delete temporary files a killed run left behind (atomic_write names them ``.<name>.*.tmp<ext>``)."""
    if seg_dir.is_dir():
        for p in seg_dir.rglob(".*.tmp*"):
            if p.is_file():
                p.unlink()
