"""Per-frame scene assembly for a TRUMANS segment: the scene mesh, the posed objects and the posed SMPL-X
body as one triangle soup with per-face instance ids, plus the contact pieces of the same frame.

Instance ids (stable within a segment): 0 background, 1 ``human`` (class ``human``), 2 ``scene`` (class
``scene``), 3.. the segment's objects sorted by name (sittable chairs of ``object_list``: class
``chair``; ``Object_all`` objects: class = the name without its trailing ``_NN`` number, e.g.
``oven_door_01`` -> ``oven_door``).

Geometry is in the TRUMANS world (y-up, metres). Chairs are posed by the release's ``object_mat`` (slot
from ``object_flag``; rotation reading as chosen on the :class:`~trumans_vision.loaders.trumans.TrumansRelease`),
``Object_all`` objects by their Euler tracks (original segments only). A present object with a non-finite
transform in a rendered frame is bad input (one-line ``DataError``).

Contact pieces: one piece per connected component of the scene mesh (built once per scene) and one per
object (built once per mesh, queried through its rigid pose), see :mod:`trumans_vision.contact.sdf`.
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from trumans_vision._checks import DataError
from trumans_vision.contact.sdf import MeshPiece, scene_pieces, signed_distances

__all__ = ["HUMAN_ID", "SCENE_ID", "SceneObject", "SegmentScene", "FrameGeometry", "load_segment_scene",
           "object_class"]

log = logging.getLogger(__name__)

HUMAN_ID = 1
SCENE_ID = 2
_COLORS = {"human": (0.85, 0.62, 0.5), "scene": (0.75, 0.75, 0.72), "chair": (0.35, 0.45, 0.7)}


def object_class(name: str) -> str:
    """Class of an ``Object_all`` object: its name without a trailing ``_NN`` number."""
    return re.sub(r"[_\-]?\d+$", "", name) or name


@dataclass
class SceneObject:
    """One object of a segment: mesh in object coordinates, pose per rendered frame (T, 4, 4) float64
    object-to-world (column vectors), ``present`` (T,) bool, instance id and class."""

    name: str
    cls: str
    instance: int
    vertices: np.ndarray
    faces: np.ndarray
    colors: np.ndarray | None
    poses: np.ndarray
    present: np.ndarray
    piece: MeshPiece | None = None


@dataclass
class FrameGeometry:
    """One frame's triangle soup: ``vertices`` (N, 3) float32 world m, ``faces`` (F, 3) int64,
    ``face_instance`` (F,) int32 ids, ``face_colors`` (F, 3) float32 in [0, 1], and the body's vertex
    range ``body`` (slice into vertices)."""

    vertices: np.ndarray
    faces: np.ndarray
    face_instance: np.ndarray
    face_colors: np.ndarray
    body: slice


@dataclass
class SegmentScene:
    """Everything static about one segment's rendering, for the global ``frames`` (T,) it renders."""

    segment: str
    scene: str
    frames: np.ndarray
    scene_vertices: np.ndarray
    scene_faces: np.ndarray
    scene_face_colors: np.ndarray
    objects: list[SceneObject]
    body_faces: np.ndarray
    pieces: list[MeshPiece] = field(default_factory=list)

    @property
    def instances(self) -> dict[int, dict[str, str]]:
        """Instance id -> {"name", "class"} (background 0 is not listed)."""
        out = {HUMAN_ID: {"name": "human", "class": "human"}, SCENE_ID: {"name": self.scene, "class": "scene"}}
        for o in self.objects:
            out[o.instance] = {"name": o.name, "class": o.cls}
        return out

    def geometry(self, k: int, body_vertices: np.ndarray) -> FrameGeometry:
        """The soup of rendered frame ``k`` (index into ``frames``) with the posed body (10475, 3) world m."""
        verts = [self.scene_vertices.astype(np.float32)]
        faces = [self.scene_faces]
        inst = [np.full(len(self.scene_faces), SCENE_ID, np.int32)]
        cols = [self.scene_face_colors]
        n = len(self.scene_vertices)
        for o in self.objects:
            if not o.present[k]:
                continue
            T = o.poses[k]
            verts.append((o.vertices @ T[:3, :3].T + T[:3, 3]).astype(np.float32))
            faces.append(o.faces + n)
            inst.append(np.full(len(o.faces), o.instance, np.int32))
            cols.append(_face_colors(o.colors, o.faces, _COLORS["chair"] if o.cls == "chair" else (0.6, 0.5, 0.4)))
            n += len(o.vertices)
        bv = np.asarray(body_vertices, dtype=np.float32)
        verts.append(bv)
        faces.append(self.body_faces + n)
        inst.append(np.full(len(self.body_faces), HUMAN_ID, np.int32))
        cols.append(np.tile(np.asarray(_COLORS["human"], np.float32), (len(self.body_faces), 1)))
        return FrameGeometry(np.concatenate(verts), np.concatenate(faces), np.concatenate(inst),
                             np.concatenate(cols), slice(n, n + len(bv)))

    def signed_distances(self, k: int, body_vertices: np.ndarray, *, clamp: float) -> np.ndarray:
        """Clamped signed distances (V,) float32 m of the body vertices of frame ``k`` to the scene
        components and the present objects (ARCHITECTURE.md "Contact labels")."""
        pieces = list(self.pieces)
        poses: list = [None] * len(pieces)
        for o in self.objects:
            if o.present[k]:
                pieces.append(o.piece)
                poses.append(o.poses[k])
        return signed_distances(np.asarray(body_vertices, np.float64), pieces, poses, clamp=clamp)


def _face_colors(vertex_colors, faces, default) -> np.ndarray:
    if vertex_colors is None:
        return np.tile(np.asarray(default, np.float32), (len(faces), 1))
    return np.asarray(vertex_colors, np.float32)[faces].mean(1)


def _read_mesh(path: Path, what: str):
    from trumans_vision.io import read_obj

    if not path.is_file():
        raise FileNotFoundError(f"{path}: {what} not found")
    m = read_obj(path)
    if len(m.faces) == 0:
        raise DataError(f"{path}: {what} has no faces")
    if not np.isfinite(m.vertices).all():
        raise DataError(f"{path}: {what} has non-finite vertices")
    return m


def load_segment_scene(release, segment, frames, body_faces, *, contact: bool = True,
                       cache: dict | None = None) -> SegmentScene:
    """Assemble the static parts of ``segment`` (a Segment) for global ``frames`` (T,) of it.

    ``body_faces`` (F, 3) int64 are the body model's faces. ``cache`` (dict) shares meshes and contact
    pieces between segments of one job. Raises FileNotFoundError / DataError with one line naming the file
    for a missing mesh or a non-finite transform.
    """
    from trumans_vision.loaders.trumans import base_name

    cache = {} if cache is None else cache
    frames = np.asarray(frames, dtype=np.int64)
    scene = segment.scene
    key = ("scene", scene)
    if key not in cache:
        m = _read_mesh(release.path("Scene_mesh", f"{scene}.obj"), "scene mesh")
        cache[key] = (m, scene_pieces(m.vertices, m.faces, name=scene) if contact else [])
    m, pieces = cache[key]
    if contact and not pieces:
        pieces = scene_pieces(m.vertices, m.faces, name=scene)
        cache[key] = (m, pieces)
    objects: list[tuple[str, str, np.ndarray, np.ndarray, Path]] = []  # name, cls, poses, present, mesh path
    # chairs: object_flag >= 0 is the slot into object_mat
    names = release.object_list
    flags = np.asarray(release.array("object_flag")[frames])
    for idx in np.flatnonzero((flags >= 0).any(0)):
        name = names[idx]
        poses = np.tile(np.eye(4), (len(frames), 1, 1))
        present = flags[:, idx] >= 0
        for k in np.flatnonzero(present):
            chair = next(c for c in release.chairs(int(frames[k]), strict=True) if c.index == idx)
            poses[k] = chair.transform
        objects.append((name, "chair", poses, present,
                        release.path("Object_chairs", "Object_mesh", f"{name}.obj")))
    # Object_all tracks (original segments only)
    if base_name(segment.name) == segment.name:
        pose_file = release.path("Object_all", "Object_pose", f"{segment.name}.npy")
        if pose_file.is_file():
            fid = np.asarray(release.array("frame_id")[frames], dtype=np.int64)
            for name, tr in sorted(release.object_tracks(segment.name).items()):
                if len(fid) and fid.max() >= len(tr.location):
                    raise DataError(f"{pose_file}: track of {name!r} has {len(tr.location)} frames, segment "
                                    f"{segment.name} needs frame_id {int(fid.max())}")
                M = tr.matrices()[fid]
                if not np.isfinite(M).all():
                    bad = int(fid[~np.isfinite(M).all(axis=(1, 2))][0])
                    raise DataError(f"{pose_file}: non-finite pose of {name!r} at frame_id {bad}")
                objects.append((name, object_class(name), M, np.ones(len(frames), bool),
                                release.path("Object_all", "Object_mesh", f"{name}.obj")))
        else:
            log.info("%s: no object pose file; rendering without Object_all objects", pose_file)
    objects.sort(key=lambda o: o[0])
    out = []
    for i, (name, cls, poses, present, path) in enumerate(objects):
        mk = ("mesh", str(path))
        if mk not in cache:
            om = _read_mesh(path, "chair mesh" if cls == "chair" else "object mesh")
            cache[mk] = (om, MeshPiece.build(om.vertices, om.faces, name=name) if contact else None)
        om, piece = cache[mk]
        if contact and piece is None:
            piece = MeshPiece.build(om.vertices, om.faces, name=name)
            cache[mk] = (om, piece)
        out.append(SceneObject(name, cls, SCENE_ID + 1 + i, om.vertices.astype(np.float64), om.faces,
                               om.colors, poses, present, piece))
    face_cols = _face_colors(m.colors, m.faces, _COLORS["scene"])
    return SegmentScene(segment.name, scene, frames, m.vertices, m.faces, face_cols, out,
                        np.asarray(body_faces, dtype=np.int64), list(pieces))
