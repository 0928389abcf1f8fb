"""Per-frame scene assembly for a TRUMANS segment: the scene mesh, the posed objects and the posed SMPL-X
body as one triangle soup with per-face instance ids, plus the contact pieces of the same frame.

Instance ids (stable within a segment): 0 background, 1 ``human`` (class ``human``), 2 ``scene`` (class
``scene``), 3.. the segment's objects sorted by name (sittable chairs of ``object_list``: class
``chair``; ``Object_all`` objects: class = the name without its trailing ``_NN`` number, e.g.
``oven_door_01`` -> ``oven_door``).

Geometry is in the TRUMANS world (y-up, metres). Chairs are posed by the release's ``object_mat`` (slot
from ``object_flag``; rotation reading as chosen on the :class:`~trumans_vision.release.TrumansRelease`),
``Object_all`` objects by their Euler tracks (an augmented copy uses its base's), both through the one
posing path :func:`trumans_vision.release.segment_object_poses`. A present object with a non-finite
transform in a rendered frame is bad input (one-line ``DataError``).

Contact pieces: one piece per connected component of the scene mesh (built once per scene) and one per
object (built once per mesh, queried through its rigid pose), see :mod:`trumans_vision.contact.sdf`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from trumans_vision.contact.sdf import MeshPiece, scene_pieces, signed_distances
from trumans_vision.io import read_mesh
from trumans_vision.release.objects import object_class, segment_object_poses

__all__ = ["HUMAN_ID", "SCENE_ID", "SceneObject", "SegmentScene", "FrameGeometry", "load_segment_scene",
           "object_class"]

HUMAN_ID = 1
SCENE_ID = 2
_COLORS = {"human": (0.85, 0.62, 0.5), "scene": (0.75, 0.75, 0.72), "chair": (0.35, 0.45, 0.7)}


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

    def face_colors(self) -> np.ndarray:
        """(F, 3) float32 in [0, 1]: the mean vertex colour of each face, else the class colour."""
        return _face_colors(self.colors, self.faces, _COLORS["chair"] if self.cls == "chair" else (0.6, 0.5, 0.4))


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

    def static_vertices(self, k: int) -> np.ndarray:
        """(N, 3) float32 world m: the scene's vertices, then those of each object present in rendered frame
        ``k`` posed (in ``objects`` order): the soup of :meth:`geometry` without the body."""
        if "_scene_v32" not in self.__dict__:  # converted once per segment, not per frame
            self.__dict__["_scene_v32"] = self.scene_vertices.astype(np.float32)
        verts = [self.__dict__["_scene_v32"]]
        for o in self.objects:
            if o.present[k]:
                T = o.poses[k]
                verts.append((o.vertices @ T[:3, :3].T + T[:3, 3]).astype(np.float32))
        return np.concatenate(verts) if len(verts) > 1 else verts[0]

    def geometry(self, k: int, body_vertices: np.ndarray) -> FrameGeometry:
        """The soup of rendered frame ``k`` (index into ``frames``) with the posed body (10475, 3) world m."""
        static = self.static_vertices(k)
        faces = [self.scene_faces]
        inst = [np.full(len(self.scene_faces), SCENE_ID, np.int32)]
        cols = [self.scene_face_colors]
        n = len(self.scene_vertices)
        for o in self.objects:
            if not o.present[k]:
                continue
            faces.append(o.faces + n)
            inst.append(np.full(len(o.faces), o.instance, np.int32))
            cols.append(o.face_colors())
            n += len(o.vertices)
        bv = np.asarray(body_vertices, dtype=np.float32)
        verts = [static, bv]
        faces.append(self.body_faces + n)
        inst.append(np.full(len(self.body_faces), HUMAN_ID, np.int32))
        cols.append(np.tile(np.asarray(_COLORS["human"], np.float32), (len(self.body_faces), 1)))
        return FrameGeometry(np.concatenate(verts), np.concatenate(faces), np.concatenate(inst),
                             np.concatenate(cols), slice(n, n + len(bv)))

    def signed_distances(self, k: int, body_vertices: np.ndarray, *, clamp: float) -> np.ndarray:
        """Clamped signed distances (V,) float32 m of the body vertices of frame ``k`` to the scene
        components and the present objects (ARCHITECTURE.md "Contact labels")."""
        pieces, poses = self.contact_pieces(k)
        return signed_distances(np.asarray(body_vertices, np.float64), pieces, poses, clamp=clamp)

    def contact_pieces(self, k: int) -> tuple[list[MeshPiece], list]:
        """The contact pieces of rendered frame ``k`` and their poses: the scene components (pose None),
        then each present object's piece with its object-to-world (4, 4)."""
        pieces = list(self.pieces)
        poses: list = [None] * len(pieces)
        for o in self.objects:
            if o.present[k]:
                pieces.append(o.piece)
                poses.append(o.poses[k])
        return pieces, poses


def _face_colors(vertex_colors, faces, default) -> np.ndarray:
    if vertex_colors is None:
        return np.tile(np.asarray(default, np.float32), (len(faces), 1))
    return np.asarray(vertex_colors, np.float32)[faces].mean(1)


def load_segment_scene(release, segment, frames, body_faces, *, contact: bool = True,
                       cache: dict | None = None) -> SegmentScene:
    """Assemble the static parts of ``segment`` (a Segment) for global ``frames`` (T,) of it.

    ``body_faces`` (F, 3) int64 are the body model's faces. ``cache`` (dict) shares meshes and contact
    pieces between segments of one job. Raises FileNotFoundError / DataError with one line naming the file
    for a missing mesh or a non-finite transform.
    """
    cache = {} if cache is None else cache
    frames = np.asarray(frames, dtype=np.int64)
    scene = segment.scene
    key = ("scene", scene)
    if key not in cache:
        m = read_mesh(release.path("Scene_mesh", f"{scene}.obj"), "scene mesh")
        cache[key] = (m, scene_pieces(m.vertices, m.faces, name=scene) if contact else [])
    m, pieces = cache[key]
    if contact and not pieces:
        pieces = scene_pieces(m.vertices, m.faces, name=scene)
        cache[key] = (m, pieces)
    out = []
    for i, o in enumerate(segment_object_poses(release, segment, frames)):  # sorted by name: stable ids
        mk = ("mesh", str(o.mesh))
        if mk not in cache:
            om = read_mesh(o.mesh, f"{o.kind} mesh")
            cache[mk] = (om, MeshPiece.build(om.vertices, om.faces, name=o.name) if contact else None)
        om, piece = cache[mk]
        if contact and piece is None:
            piece = MeshPiece.build(om.vertices, om.faces, name=o.name)
            cache[mk] = (om, piece)
        out.append(SceneObject(o.name, o.cls, SCENE_ID + 1 + i, om.vertices.astype(np.float64), om.faces,
                               om.colors, o.poses, o.present, piece))
    face_cols = _face_colors(m.colors, m.faces, _COLORS["scene"])
    return SegmentScene(segment.name, scene, frames, m.vertices, m.faces, face_cols, out,
                        np.asarray(body_faces, dtype=np.int64), list(pieces))
