"""Writers of the rendered dataset's files (format: ``renderers/job.py``'s docstring and ARCHITECTURE.md):
per-frame rgb / depth / seg / normal files of every view, and per-segment ``cameras.npz``,
``instances.json``, ``contact.npz`` and ``body.npz``. Every file goes through
:func:`trumans_vision.io.atomic_write` (temporary name, then rename)."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np
import torch

from trumans_vision.contact.sdf import pack_labels

from .manifest import write_json

__all__ = ["MODALITIES", "JPEG_QUALITY", "frame_file", "save_npz", "render_views", "write_view_files",
           "write_contact", "write_body", "remove_stale_temporaries"]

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
    """``<seg>/<view>/cameras.npz`` (K, world_to_cam, frames, frame_ids, image_size) and ``instances.json``."""
    for name, c in views.items():
        vd = seg_dir / name
        vd.mkdir(parents=True, exist_ok=True)
        save_npz(vd / "cameras.npz", K=np.asarray(c.K, np.float64), world_to_cam=c.world_to_cam,
                 frames=frames, frame_ids=frame_ids, image_size=np.asarray(c.image_size, np.int64))
        write_json(vd / "instances.json", {str(k): v for k, v in instances.items()})


def write_contact(seg_dir: Path, signed: np.ndarray, frames, frame_ids, *, threshold: float, clamp: float,
                  num_vertices: int) -> None:
    """``<seg>/contact.npz``: labels (signed < threshold) bit-packed, signed (T, V) float16 clamped, metadata."""
    labels = signed.astype(np.float32) < threshold
    save_npz(seg_dir / "contact.npz", labels=pack_labels(labels), signed=signed, frames=frames,
             frame_ids=frame_ids, threshold=np.float32(threshold), clamp=np.float32(clamp),
             num_vertices=np.int64(num_vertices))


def write_body(seg_dir: Path, params: dict, frames, frame_ids, *, pelvis_rest: np.ndarray, gender: str) -> None:
    """``<seg>/body.npz``: world-frame SMPL-X parameters (T, n) float32 of the rendered frames, frames,
    frame ids, ``pelvis_rest`` (3,), body model and gender."""
    save_npz(seg_dir / "body.npz", frames=frames, frame_ids=frame_ids, pelvis_rest=pelvis_rest,
             body_model=np.array("smplx"), gender=np.array(gender),
             **{k: v.astype(np.float32) for k, v in params.items()})


def remove_stale_temporaries(seg_dir: Path) -> None:
    """Delete temporary files a killed run left behind (atomic_write names them ``.<name>.*.tmp<ext>``)."""
    if seg_dir.is_dir():
        for p in seg_dir.rglob(".*.tmp*"):
            if p.is_file():
                p.unlink()
