"""The rendered dataset's on-disk format, defined once: the job (``renderers/``) writes it and the loaders
(``loaders/trumans_store.py``, ``trumans_frames.py``, ``trumans_shards.py``) read it through these names,
so the writer and the reader cannot drift.

- the format name and version of ``manifest.json`` (:data:`FORMAT`, :data:`FORMAT_VERSION`), the version of
  the per-view annotation rows (:data:`ANNOTATIONS_VERSION`, manifest key ``annotations``) and the tar
  shards' format name (:data:`SHARDS_FORMAT`);
- each frame modality (:data:`MODALITIES`): file extension, tar member extension, encoder (array ->
  file) and decoders (file -> array, bytes -> array);
- the frame path template (:data:`FRAME_TEMPLATE`, :func:`frame_file`);
- the per-frame rows of ``<seg>/arrays/`` (:data:`ROWS`: name, dtype, shape of one row) and the
  deterministic writers (:func:`write_segment_arrays`: one ``.npy`` per row name, ``meta.json`` last;
  :func:`npz_bytes`: an uncompressed ``.npz`` with fixed timestamps, for version 1 archives and shard
  members);
- the body blocks of the ``body`` row (:data:`SMPLX_BLOCKS`).

Adding a row (e.g. a fit stored beside the SMPL-X parameters): add its :class:`RowSpec` to :data:`ROWS`
(``{view}`` in the name for a per-view row), hand the (T, ...) array to :func:`write_segment_arrays` in
``rows=`` (and a record of it in ``meta_extra=`` if readers must tell old segments from new ones), give
``migrate`` a step that adds it to older renders (``io.segment_arrays.add_segment_rows``), read it with
``SegmentArrays.row(name, t)`` in ``loaders/trumans_store.py`` (a ``Row`` field) and carry it in the shard
member (``row_to_npz`` / ``row_from_npz``). A row the writer gets that is not registered here is refused
(one line), so a reader can rely on the table.

Example::

    frame_file(out, "seg_a", "follow", "depth", 120)     # out/seg_a/follow/depth/000120.exr
    MODALITIES["seg"].read(path)                          # (H, W) uint16
    ROWS["ann.{view}.keypoints2d"].shape                  # (18, 3)
"""

from __future__ import annotations

import io
import zipfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._checks import UsageError

__all__ = ["FORMAT", "FORMAT_VERSION", "ANNOTATIONS_VERSION", "SHARDS_FORMAT", "Modality", "MODALITIES", "EXT",
           "MEMBER_OF", "JPEG_QUALITY", "FRAME_TEMPLATE", "frame_file", "frame_path", "RowSpec", "ROWS",
           "ANNOTATION_ROWS", "row_name", "row_spec", "SMPLX_BLOCKS", "npz_bytes", "save_npz",
           "write_segment_arrays", "write_jpeg"]

FORMAT = "trumans-vision-rendered"
FORMAT_VERSION = 2  # 2: per-array .npy segment files (issue 11); TrumansFrames still reads 1
ANNOTATIONS_VERSION = 1  # manifest "annotations": the ann.<view>.* rows are in every segment (issue 19)
SHARDS_FORMAT = "trumans-vision-shards"
JPEG_QUALITY = 95
FRAME_TEMPLATE = "{segment}/{view}/{modality}/{frame:06d}.{ext}"
SMPLX_BLOCKS = ("global_orient", "body_pose", "left_hand_pose", "right_hand_pose", "jaw_pose", "expression",
                "betas", "transl")


# ---------------------------------------------------------------------------------------------------
# frame files
# ---------------------------------------------------------------------------------------------------
def write_jpeg(path: Path, rgb: np.ndarray) -> None:
    """(H, W, 3) uint8 RGB -> JPEG (quality :data:`JPEG_QUALITY`), atomically."""
    import cv2

    from .io import atomic_write

    with atomic_write(path) as tmp:
        if not cv2.imwrite(str(tmp), cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR),
                           [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY]):
            raise OSError(f"{path}: cannot write JPEG")


def _write_exr32(path, a):
    from .io import write_exr

    return write_exr(path, np.asarray(a, np.float32))


def _write_exr16(path, a):
    from .io import write_exr

    return write_exr(path, a, half=True)


def _write_png16(path, a):
    from .io import write_png16

    return write_png16(path, np.asarray(a).astype(np.uint16))


def _reader(name: str):
    def read(path):
        from . import io as tio

        return getattr(tio, name)(path)

    return read


def _decoder(name: str):
    def decode(data: bytes, what: str = "<bytes>"):
        from .io import decode as dec

        return getattr(dec, name)(data, what)

    return decode


@dataclass(frozen=True)
class Modality:
    """One per-frame file kind: ``ext`` on disk, ``member`` in a tar shard, ``array`` what it holds,
    ``write(path, array)``, ``read(path) -> array``, ``decode(bytes, name) -> array``."""

    name: str
    ext: str
    member: str
    array: str
    write: Callable
    read: Callable
    decode: Callable


MODALITIES: dict[str, Modality] = {
    "rgb": Modality("rgb", "jpg", "jpg", "(H, W, 3) uint8 RGB; read/decode give (3, H, W) uint8 tensors",
                    write_jpeg, _reader("read_rgb"), _decoder("decode_rgb")),
    "depth": Modality("depth", "exr", "depth.exr", "(H, W) float32 m along camera z, 0 = none (EXR, 1 channel)",
                      _write_exr32, _reader("read_exr"), _decoder("decode_exr")),
    "seg": Modality("seg", "png", "seg.png", "(H, W) uint16 instance ids, 0 = background",
                    _write_png16, _reader("read_png16"), _decoder("decode_png16")),
    "normal": Modality("normal", "exr", "normal.exr", "(H, W, 3) float16 camera-frame unit normals, 0 = none",
                       _write_exr16, _reader("read_exr"), _decoder("decode_exr")),
}
EXT = {m.name: m.ext for m in MODALITIES.values()}
MEMBER_OF = {m.name: m.member for m in MODALITIES.values()}


def frame_path(root: str, segment: str, view: str, modality: str, frame_id: int) -> str:
    """:data:`FRAME_TEMPLATE` under ``root`` as a str (the loaders' hot path)."""
    return f"{root}/{segment}/{view}/{modality}/{int(frame_id):06d}.{EXT[modality]}"


def frame_file(out: str | Path, segment: str, view: str, modality: str, frame_id: int) -> Path:
    """Path of one frame's file in the rendered dataset ``out`` (:data:`FRAME_TEMPLATE`)."""
    return Path(out) / FRAME_TEMPLATE.format(segment=segment, view=view, modality=modality, frame=int(frame_id),
                                             ext=EXT[modality])


# ---------------------------------------------------------------------------------------------------
# per-frame rows of <seg>/arrays/
# ---------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RowSpec:
    """One array of ``<seg>/arrays/``: ``name`` (``{view}`` for one per view), ``dtype``, ``shape`` of one
    row (ints, or ``"V"`` vertices, ``"V8"`` = ceil(V / 8), ``"D"`` the body width), what it holds."""

    name: str
    dtype: str
    shape: tuple
    doc: str


ROWS: dict[str, RowSpec] = {r.name: r for r in (
    RowSpec("frame_ids", "int64", (), "release frame id (the frame files' names)"),
    RowSpec("frames", "int64", (), "global release frame index"),
    RowSpec("body", "float32", ("D",), "world-frame SMPL-X parameters, blocks side by side (meta body_blocks)"),
    RowSpec("contact.labels", "uint8", ("V8",), "contact labels bit-packed (np.packbits), signed < threshold"),
    RowSpec("contact.signed", "float16", ("V",), "signed distances, m, clamped to +-clamp"),
    RowSpec("cam.{view}.world_to_cam", "float64", (4, 4), "TRUMANS world -> OpenCV camera"),
    # the SMPL fit (issue 22; meta["smpl"] says what is there): io.segment_arrays.write_smpl_arrays
    RowSpec("smpl.body", "float32", ("D",), "world-frame fitted SMPL parameters, blocks side by side "
            "(meta smpl.body_blocks)"),
    RowSpec("smpl.pelvis_rest", "float64", (3,), "SMPL's rest pelvis for the row's betas, m"),
    RowSpec("smpl.fit_mm", "float32", (2,), "fit residual, mm: mean and max vertex distance"),
    RowSpec("smpl.contact.labels", "uint8", (862,), "SMPL contact labels bit-packed"),
    RowSpec("smpl.contact.signed", "float16", (6890,), "signed distances of the fitted SMPL mesh, m, clamped"),
    # per-view annotations (ANNOTATIONS_VERSION 1): what a sample needs, computed once by the job / migrate
    RowSpec("ann.{view}.global_orient", "float32", (3,), "camera-frame global_orient (axis-angle)"),
    RowSpec("ann.{view}.transl", "float32", (3,), "camera-frame transl, m (about the rest pelvis)"),
    RowSpec("ann.{view}.keypoints2d", "float32", (18, 3), "COCO-18 (u, v, 1) px; zeros: behind the camera, "
            "outside the image or hidden in the rendered depth (when rendered)"),
    RowSpec("ann.{view}.box_seg", "float32", (4,), "xyxy px of the human pixels of the rendered seg; NaN: none"),
    RowSpec("ann.{view}.box_vertices", "float32", (4,), "xyxy px of the projected posed vertices, clipped; "
            "NaN: no vertex in front of the camera"),
    RowSpec("ann.{view}.visible_fraction", "float32", (), "human pixels of the rendered seg / pixels of the "
            "body rasterized alone; NaN: no seg rendered or the body covers no pixel"),
)}
ANNOTATION_ROWS = tuple(n for n in ROWS if n.startswith("ann."))


def row_name(template: str, view: str | None = None) -> str:
    """``"ann.{view}.box_seg"``, ``"follow"`` -> ``"ann.follow.box_seg"``."""
    return template.format(view=view) if "{view}" in template else template


def row_spec(name: str) -> RowSpec:
    """The :class:`RowSpec` of a concrete array name (``cam.ego.world_to_cam`` -> ``cam.{view}.world_to_cam``);
    UsageError for a name the format does not define."""
    if name in ROWS:
        return ROWS[name]
    parts = name.split(".")
    if len(parts) >= 3:
        key = ".".join([parts[0], "{view}"] + parts[2:])
        if key in ROWS:
            return ROWS[key]
    raise UsageError(f"segment array {name!r}: not a row of the rendered format (trumans_vision.rendered_format.ROWS)")


def write_segment_arrays(seg_dir, **kwargs):
    """The deterministic writer of ``<seg>/arrays/`` (:func:`trumans_vision.io.segment_arrays.write_segment_arrays`;
    every extra row is checked against :data:`ROWS`)."""
    from .io.segment_arrays import write_segment_arrays as _write

    return _write(seg_dir, **kwargs)


# ---------------------------------------------------------------------------------------------------
# deterministic .npz (version 1 archives, tar shard members)
# ---------------------------------------------------------------------------------------------------
def npz_bytes(arrays: Mapping[str, np.ndarray]) -> bytes:
    """An uncompressed ``.npz`` of ``arrays`` (sorted names, fixed zip timestamps, no pickles): the same
    arrays give the same bytes."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as zf:
        for name in sorted(arrays):
            b = io.BytesIO()
            np.lib.format.write_array(b, np.asanyarray(arrays[name]), allow_pickle=False)
            zf.writestr(zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0)), b.getvalue())
    return buf.getvalue()


def save_npz(path: str | Path, **arrays) -> Path:
    """:func:`npz_bytes` written atomically to ``path``."""
    from .io import atomic_write

    with atomic_write(path) as tmp:
        Path(tmp).write_bytes(npz_bytes(arrays))
    return Path(path)
