"""Objects of a TRUMANS segment and the ONE path that poses them (used by the reader and the renderers).

Two sources (``docs/FORMATS.md``): the sittable chairs of ``object_list``, present
where ``object_flag >= 0`` (the flag is the slot into ``object_mat``, read by the release's rotation
convention), and the ``Object_all`` objects, posed by their Euler tracks
``Object_all/Object_pose/<seg>.npy``, row ``frame_id``. Tracks exist for original segments only; an
augmented copy uses its base's tracks (its motion, video and pickles are the base's: docs/DESIGN.md).
A present object with a non-finite or missing pose in a requested frame is bad input (one-line
``DataError`` naming the file).
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from trumans_vision._checks import DataError

__all__ = ["ChairPose", "ObjectTrack", "PosedObject", "ObjectPoses", "object_class", "segment_object_poses",
           "apply_transform"]

log = logging.getLogger(__name__)


def object_class(name: str) -> str:
    """Class of an ``Object_all`` object: its name without a trailing ``_NN`` number."""
    return re.sub(r"[_\-]?\d+$", "", name) or name


def apply_transform(T: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Points (V, 3) through a column-form transform (4, 4) -> (V, 3) float32."""
    return (np.asarray(v, np.float64) @ T[:3, :3].T + T[:3, 3]).astype(np.float32)


@dataclass(frozen=True)
class ChairPose:
    """A chair present in one frame: name from object_list, its slot in object_mat, the stored matrix and
    the column-form object-to-world transform (4, 4) float64 (NaN when the stored entry is not finite)."""

    name: str
    index: int
    slot: int
    stored: np.ndarray
    transform: np.ndarray
    finite: bool


@dataclass(frozen=True)
class ObjectTrack:
    """Pose track of one object over a segment: location (T, 3) m, rotation (T, 3) xyz Euler radians."""

    name: str
    location: np.ndarray
    rotation: np.ndarray

    def matrices(self) -> np.ndarray:
        """(T, 4, 4) float64 object-to-world transforms ``p' = R p + t`` with R = Rz Ry Rx (extrinsic xyz)."""
        return self.matrices_at(np.arange(len(self.location)))

    def matrices_at(self, rows) -> np.ndarray:
        """(len(rows), 4, 4) float64 transforms of the given track rows (see :meth:`matrices`)."""
        import torch

        from trumans_vision.geometry import euler_xyz_to_matrix

        rows = np.asarray(rows, dtype=np.int64)
        R = euler_xyz_to_matrix(torch.as_tensor(self.rotation[rows], dtype=torch.float64)).numpy()
        T = np.tile(np.eye(4), (len(rows), 1, 1))
        T[:, :3, :3] = R
        T[:, :3, 3] = self.location[rows]
        return T


@dataclass(frozen=True)
class PosedObject:
    """A mesh placed in the world for one frame: ``kind`` is ``"chair"`` (object_mat) or ``"object"``
    (Object_pose track); ``transform`` (4, 4) column-form object-to-world; ``vertices`` (V, 3) float32 world
    metres; ``faces`` (F, 3) int64."""

    name: str
    kind: str
    transform: np.ndarray
    vertices: np.ndarray
    faces: np.ndarray


@dataclass
class ObjectPoses:
    """One object over the requested frames (T,): ``kind`` ``"chair"`` or ``"object"``, ``cls`` (``chair``
    or :func:`object_class`), ``poses`` (T, 4, 4) float64 column-form object-to-world (identity where
    absent), ``present`` (T,) bool, ``mesh`` the path of its mesh in object coordinates."""

    name: str
    kind: str
    cls: str
    poses: np.ndarray
    present: np.ndarray
    mesh: Path


def segment_object_poses(release, segment, frames, *, chairs: bool = True,
                         tracks: bool = True) -> list[ObjectPoses]:
    """Every object of ``segment`` (a Segment of ``release``) present in any of the global ``frames`` (T,),
    sorted by name. Chairs through ``release.chairs(frame, strict=True)``; Object_all tracks of the
    segment's base, row ``frame_id[frame]``. No pose file: no Object_all objects (logged)."""
    frames = np.asarray(frames, dtype=np.int64)
    out: list[ObjectPoses] = []
    if chairs:
        names = release.object_list
        flags = np.asarray(release.array("object_flag")[frames]).reshape(len(frames), -1)
        cols = np.flatnonzero((flags >= 0).any(0))
        poses = {int(idx): np.tile(np.eye(4), (len(frames), 1, 1)) for idx in cols}
        for k in np.flatnonzero((flags >= 0).any(1)):  # one read of each frame's chairs
            for chair in release.chairs(int(frames[k]), strict=True):
                poses[chair.index][k] = chair.transform
        for idx in cols:
            name = names[idx]
            out.append(ObjectPoses(name, "chair", "chair", poses[int(idx)], flags[:, idx] >= 0,
                                   release.path("Object_chairs", "Object_mesh", f"{name}.obj")))
    if tracks:
        pose_file = release.path("Object_all", "Object_pose", f"{segment.base}.npy")
        if pose_file.is_file():
            fid = np.asarray(release.array("frame_id")[frames], dtype=np.int64)
            for name, tr in sorted(release.cached_object_tracks(segment.base).items()):
                if len(fid) and (fid.min() < 0 or fid.max() >= len(tr.location)):
                    raise DataError(f"{pose_file}: track of {name!r} has {len(tr.location)} frames, segment "
                                    f"{segment.name} needs frame_id {int(fid.max())}")
                M = tr.matrices_at(fid)
                if not np.isfinite(M).all():
                    bad = int(fid[~np.isfinite(M).all(axis=(1, 2))][0])
                    raise DataError(f"{pose_file}: non-finite pose of {name!r} at frame_id {bad}")
                out.append(ObjectPoses(name, "object", object_class(name), M, np.ones(len(frames), bool),
                                       release.path("Object_all", "Object_mesh", f"{name}.obj")))
        else:
            log.info("%s: no object pose file; no Object_all objects", pose_file)
    out.sort(key=lambda o: o.name)
    return out
