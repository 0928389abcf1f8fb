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

__all__ = ["HUMAN_ID", "SCENE_ID", "CLASS_COLORS", "SceneObject", "SegmentScene", "SoupLayout", "FrameGeometry",
           "load_segment_scene", "object_class"]

HUMAN_ID = 1
SCENE_ID = 2
CLASS_COLORS = {"human": (0.85, 0.62, 0.5), "scene": (0.75, 0.75, 0.72), "chair": (0.35, 0.45, 0.7)}
OTHER_OBJECT_COLOR = (0.6, 0.5, 0.4)     # an ``Object_all`` object without vertex colours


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
        return _face_colors(self.colors, self.faces,
                            CLASS_COLORS["chair"] if self.cls == "chair" else OTHER_OBJECT_COLOR)


@dataclass(frozen=True)
class SoupLayout:
    """The order of one frame's triangle soup, written here and nowhere else: the scene, then the objects
    present in the frame (in the segment's object order), then the body.

    ``objects``: indices into ``SegmentScene.objects`` of the present objects, in soup order;
    ``vertex_starts`` (P,): first vertex of each part (scene, objects..., body; the body's vertices run to
    the end); ``face_starts`` (P + 1,): first face of each part, then the number of faces. Hashable: a
    frame's layout is the cache key of everything that depends only on which objects are present.
    """

    objects: tuple[int, ...]
    vertex_starts: tuple[int, ...]
    face_starts: tuple[int, ...]

    @classmethod
    def build(cls, scene: tuple[int, int], objects: list[tuple[int, int]], present, body_faces: int) -> SoupLayout:
        """From the (vertex, face) counts of the scene and of each of the segment's objects, which objects
        are ``present`` (one bool per object) and the body's face count."""
        idx = tuple(i for i, p in enumerate(present) if p)
        vs, fs = [0], [0]
        for nv, nf in [scene] + [objects[i] for i in idx]:
            vs.append(vs[-1] + int(nv))
            fs.append(fs[-1] + int(nf))
        fs.append(fs[-1] + int(body_faces))
        return cls(idx, tuple(vs), tuple(fs))

    def arrange(self, scene, objects, body=None) -> list:
        """The items of each part in soup order: ``scene``, ``objects[i]`` (or ``objects(i)`` when a callable)
        for each present object ``i``, then ``body`` (left out when None)."""
        pick = objects if callable(objects) else objects.__getitem__
        return [scene, *(pick(i) for i in self.objects)] + ([] if body is None else [body])

    @property
    def body_start(self) -> int:
        """First vertex of the body (the number of vertices of the scene and the present objects)."""
        return self.vertex_starts[-1]

    @property
    def num_faces(self) -> int:
        return self.face_starts[-1]

    def faces_of(self, part: int) -> slice:
        """The face range of part ``part`` (0 = scene, 1.. the present objects, -1 = the body)."""
        part = part % (len(self.face_starts) - 1)
        return slice(self.face_starts[part], self.face_starts[part + 1])


@dataclass
class FrameGeometry:
    """One frame's triangle soup (:class:`SoupLayout` order): ``vertices`` (N, 3) float32 world m, ``faces``
    (F, 3) int64, ``face_instance`` (F,) int32 ids, ``face_colors`` (F, 3) float32 in [0, 1], and the body's
    vertex range ``body`` (slice into vertices)."""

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

    def layout(self, k: int) -> SoupLayout:
        """The :class:`SoupLayout` of rendered frame ``k`` (index into ``frames``), cached per set of present
        objects."""
        present = tuple(bool(o.present[k]) for o in self.objects)
        cache = self.__dict__.setdefault("_layouts", {})
        hit = cache.get(present)
        if hit is None:
            hit = cache[present] = SoupLayout.build((len(self.scene_vertices), len(self.scene_faces)),
                                                    [(len(o.vertices), len(o.faces)) for o in self.objects],
                                                    present, len(self.body_faces))
        return hit

    def posed_object_vertices(self, i: int, k: int) -> np.ndarray:
        """(n, 3) float32 world m: object ``i`` posed in rendered frame ``k``."""
        o, T = self.objects[i], self.objects[i].poses[k]
        return (o.vertices @ T[:3, :3].T + T[:3, 3]).astype(np.float32)

    def scene_vertices32(self) -> np.ndarray:
        """(n, 3) float32 world m: the scene's vertices (converted once per segment, not per frame)."""
        if "_scene_v32" not in self.__dict__:
            self.__dict__["_scene_v32"] = self.scene_vertices.astype(np.float32)
        return self.__dict__["_scene_v32"]

    def soup_faces(self, layout: SoupLayout) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The soup's faces (F, 3) int64 (into its vertices), ``face_instance`` (F,) int32 and ``face_colors``
        (F, 3) float32 for a frame's ``layout``: all of :meth:`geometry` but the vertices."""
        faces = layout.arrange(self.scene_faces, lambda i: self.objects[i].faces, self.body_faces)
        faces = [faces[0]] + [f + n for f, n in zip(faces[1:], layout.vertex_starts[1:])]
        inst = layout.arrange(np.full(len(self.scene_faces), SCENE_ID, np.int32),
                              lambda i: np.full(len(self.objects[i].faces), self.objects[i].instance, np.int32),
                              np.full(len(self.body_faces), HUMAN_ID, np.int32))
        cols = layout.arrange(self.scene_face_colors, lambda i: self.objects[i].face_colors(),
                              np.tile(np.asarray(CLASS_COLORS["human"], np.float32), (len(self.body_faces), 1)))
        return np.concatenate(faces), np.concatenate(inst), np.concatenate(cols)

    def geometry(self, k: int, body_vertices: np.ndarray) -> FrameGeometry:
        """The soup of rendered frame ``k`` (index into ``frames``) with the posed body (10475, 3) world m."""
        lay = self.layout(k)
        bv = np.asarray(body_vertices, dtype=np.float32)
        verts = lay.arrange(self.scene_vertices32(), lambda i: self.posed_object_vertices(i, k), bv)
        return FrameGeometry(np.concatenate(verts), *self.soup_faces(lay),
                             slice(lay.body_start, lay.body_start + len(bv)))

    def signed_distances(self, k: int, body_vertices: np.ndarray, *, clamp: float) -> np.ndarray:
        """Clamped signed distances (V,) float32 m of the body vertices of frame ``k`` to the scene
        components and the present objects (ARCHITECTURE.md "Contact labels")."""
        pieces, poses = self.contact_pieces(k)
        return signed_distances(np.asarray(body_vertices, np.float64), pieces, poses, clamp=clamp)

    def contact_pieces(self, k: int) -> tuple[list[MeshPiece], list]:
        """The contact pieces of rendered frame ``k`` and their poses: the scene components (pose None),
        then each present object's piece with its object-to-world (4, 4)."""
        objects = self.layout(k).objects
        pieces = list(self.pieces) + [self.objects[i].piece for i in objects]
        poses = [None] * len(self.pieces) + [self.objects[i].poses[k] for i in objects]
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
    face_cols = _face_colors(m.colors, m.faces, CLASS_COLORS["scene"])
    return SegmentScene(segment.name, scene, frames, m.vertices, m.faces, face_cols, out,
                        np.asarray(body_faces, dtype=np.int64), list(pieces))
