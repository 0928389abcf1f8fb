"""Camera maths and the view rigs of TRUMANS segments (the one camera module): :func:`look_at`,
:func:`intrinsics_from_fov`, the recovered video camera and the rigs ``follow``, ``ego``, ``orbit:N``
(pulled in front of walls) and ``file:PATH``, as plain numpy functions returning :class:`Cameras`.
Rotation conversions go through :mod:`trumans_vision.geometry` (kornia); the body's move into a camera
is :func:`trumans_vision.geometry.move_body_to_camera`.

About 500 lines on purpose: one vocabulary (camera maths + rigs) that callers import as one.

Conventions: world y-up metres; OpenCV camera axes (x right, y down, z forward); ``world_to_cam`` 4x4 with
``X_cam = R X_world + t``; ``K`` 3x3; pixel centres at integer + 0.5.

The video camera is not shipped; it follows from the two per-segment pickles (format doc): with R_w, t_w
the world root and R_c, t_c the in-camera root and J0 the rest pelvis of the body model (MALE SMPL-X,
zero betas), ``R_cw = R_c R_w^T`` and ``t_cw = J0 + t_c - R_cw (J0 + t_w)``.

``orbit:N`` cameras ring the segment-average pelvis; by default (``keep_inside``) each one is pulled in
along its line of sight in front of the first wall or object between it and the person (vectorised
Moller-Trumbore ray casts, :func:`trumans_vision.geometry.ray_mesh_hits`), so no orbit camera ends outside the room.

``file:PATH`` cameras: an ``.npz`` with ``K`` (3, 3) and ``world_to_cam`` (4, 4) (one fixed camera) or
(T, 4, 4) (one per frame of the segment, T = segment length), optional ``image_size`` (2,) = (H, W).

Example::

    views = parse_views("follow,ego,orbit:4")
    cams = cameras_for_views(rel, "2023-02-12@22-16-01", views)   # {"follow": Cameras, "ego": ..., "orbit_0": ...}
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from trumans_vision._checks import DataError, UsageError
from trumans_vision.geometry import ray_mesh_hits

log = logging.getLogger(__name__)

__all__ = [
    "DEFAULT_FOV_X_DEG", "DEFAULT_IMAGE_SIZE", "DEFAULT_K", "VIEW_KINDS", "HEAD_CHAIN", "EGO_OFFSET",
    "Cameras", "ViewSpec", "default_intrinsics", "intrinsics_from_fov", "look_at",
    "recover_video_camera", "video_root_in_camera", "head_transforms", "ego_from_heads", "orbit_eyes",
    "follow_cameras", "ego_cameras", "orbit_cameras_for", "file_cameras",
    "parse_views", "cameras_for_views", "pull_in_eyes", "ORBIT_MARGIN", "ORBIT_MIN_DISTANCE",
]

DEFAULT_FOV_X_DEG = 76.0
DEFAULT_IMAGE_SIZE = (484, 648)  # (H, W) of video_render/*.pkl.mp4
DEFAULT_K = np.array([[414.70108, 0.0, 324.0], [0.0, 414.70108, 242.0], [0.0, 0.0, 1.0]])
"""The users' guess for the video intrinsics: 76 deg horizontal FOV at 648x484 (not shipped)."""
VIEW_KINDS = ("follow", "ego", "orbit:N", "file:PATH")
# SMPL-X joints from the pelvis to the head: pelvis 0, spine1 3, spine2 6, spine3 9, neck 12, head 15
HEAD_CHAIN = (0, 3, 6, 9, 12, 15)
HEAD_JOINT = 15


@dataclass
class Cameras:
    """One view over a segment: ``K`` (3, 3) float64, ``world_to_cam`` (T, 4, 4) float64 (OpenCV axes),
    ``frames`` (T,) int64 global frame indices, ``image_size`` (H, W)."""

    name: str
    K: np.ndarray
    world_to_cam: np.ndarray
    frames: np.ndarray
    image_size: tuple[int, int] = DEFAULT_IMAGE_SIZE

    def __len__(self) -> int:
        return len(self.frames)


@dataclass(frozen=True)
class ViewSpec:
    """A parsed view: kind ``follow``/``ego``/``orbit``/``file``; ``arg`` N for orbit, the path for file."""

    kind: str
    arg: int | str | None = None

    @property
    def names(self) -> list[str]:
        """Output view names: ``follow``, ``ego``, ``orbit_0..orbit_{N-1}``, ``file_<stem>``."""
        if self.kind == "orbit":
            return [f"orbit_{k}" for k in range(int(self.arg))]
        if self.kind == "file":
            return [f"file_{Path(str(self.arg)).stem}"]
        return [self.kind]


def intrinsics_from_fov(fov_x_deg: float, width: int, height: int) -> np.ndarray:
    """(3, 3) float64 pinhole K with horizontal field of view ``fov_x_deg``, square pixels, centred.

    ``fx = fy = (W / 2) / tan(fov_x / 2)``, ``cx = W / 2``, ``cy = H / 2`` (pixel centres at +0.5, so the
    image centre is exactly on the optical axis).
    """
    if not 0 < fov_x_deg < 180:
        raise UsageError(f"fov_x_deg: expected a field of view in (0, 180) degrees, got {fov_x_deg}")
    if int(width) <= 0 or int(height) <= 0:
        raise UsageError(f"width, height: expected positive pixel sizes, got {width}x{height}")
    f = (width / 2.0) / math.tan(math.radians(fov_x_deg) / 2.0)
    return np.array([[f, 0.0, width / 2.0], [0.0, f, height / 2.0], [0.0, 0.0, 1.0]])


def default_intrinsics() -> np.ndarray:
    """A copy of DEFAULT_K (fx = fy = 414.70108, cx = 324, cy = 242)."""
    return DEFAULT_K.copy()


def look_at(eye, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """world_to_cam (..., 4, 4) float64 for cameras at ``eye`` (..., 3) looking at ``target`` (world m).

    OpenCV axes: camera z from ``eye`` to ``target``, y "down" (against ``up`` projected on the image
    plane), x to the right. Raises UsageError when the view direction is parallel to ``up``.
    """
    eye = np.asarray(eye, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    up = np.broadcast_to(np.asarray(up, dtype=np.float64), eye.shape)
    z = target - eye
    nz = np.linalg.norm(z, axis=-1, keepdims=True)
    if np.any(nz < 1e-12):
        raise UsageError("look_at: eye and target coincide (zero-length view direction)")
    z = z / nz
    x = np.cross(z, up)
    n = np.linalg.norm(x, axis=-1, keepdims=True)
    if np.any(n < 1e-9):
        raise UsageError("look_at: viewing direction is parallel to up")
    x = x / n
    y = np.cross(z, x)
    R = np.stack([x, y, z], axis=-2)
    T = np.zeros(eye.shape[:-1] + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = -(R @ eye[..., None])[..., 0]
    T[..., 3, 3] = 1.0
    return T


def _aa_to_R(aa) -> np.ndarray:
    """Axis-angle (..., 3) -> (..., 3, 3) float64 through :func:`trumans_vision.geometry.axis_angle_to_matrix`."""
    import torch

    from trumans_vision.geometry import axis_angle_to_matrix

    aa = np.asarray(aa, dtype=np.float64)
    return axis_angle_to_matrix(torch.from_numpy(aa.reshape(-1, 3))).numpy().reshape(aa.shape[:-1] + (3, 3))


def recover_video_camera(orient_world, transl_world, orient_cam, transl_cam, pelvis_rest) -> np.ndarray:
    """world_to_cam (T, 4, 4) float64 from the world and in-camera roots of the same frames.

    orient_*: (T, 3) axis-angle; transl_*: (T, 3) m; pelvis_rest: (3,) m, the rest pelvis J0.
    ``R_cw = R_c R_w^T``, ``t_cw = J0 + t_c - R_cw (J0 + t_w)``.
    """
    Rw, Rc = _aa_to_R(orient_world), _aa_to_R(orient_cam)
    j0 = np.asarray(pelvis_rest, dtype=np.float64).reshape(3)
    tw = np.asarray(transl_world, dtype=np.float64)
    tc = np.asarray(transl_cam, dtype=np.float64)
    if Rw.shape != Rc.shape or tw.shape != tc.shape or tw.shape[:-1] != Rw.shape[:-2]:
        raise UsageError(f"recover_video_camera: world/camera rows differ ({tw.shape} vs {tc.shape})")
    R = Rc @ np.swapaxes(Rw, -1, -2)
    t = j0 + tc - (R @ (j0 + tw)[..., None])[..., 0]
    T = np.zeros(R.shape[:-2] + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def video_root_in_camera(orient_world, transl_world, world_to_cam, pelvis_rest) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`recover_video_camera`: the in-camera root (orient (T,3), transl (T,3)) float64
    (:func:`trumans_vision.geometry.move_body_to_camera` on numpy arrays)."""
    import torch

    from trumans_vision.geometry import move_body_to_camera

    f = lambda x: torch.as_tensor(np.asarray(x, dtype=np.float64))  # noqa: E731
    orient, transl = move_body_to_camera(f(orient_world), f(transl_world), f(world_to_cam),
                                         f(pelvis_rest).reshape(3))
    return orient.numpy(), transl.numpy()


def _segment(release, segment):
    return release.segment(segment) if isinstance(segment, str) else segment


def follow_cameras(release, segment, *, pelvis_rest=None, K=None) -> Cameras:
    """The video camera per frame of ``segment`` (name or Segment), recovered from the two pickles.

    Rows of the pickles are picked by frame_id (frame number inside the original segment). An augmented
    segment uses its base's pickles (the video shows the original). ``pelvis_rest`` (3,) defaults to the
    MALE SMPL-X rest pelvis; ``K`` defaults to DEFAULT_K.
    """
    from trumans_vision.body import rest_pelvis

    seg = _segment(release, segment)
    j0 = rest_pelvis("smplx", "male") if pelvis_rest is None else np.asarray(pelvis_rest, dtype=np.float64)
    w = release.smplx_result(seg.name, in_cam=False)
    c = release.smplx_result(seg.name, in_cam=True)
    fid = np.asarray(release.array("frame_id")[seg.start:seg.stop], dtype=np.int64)
    for d, in_cam in ((w, False), (c, True)):
        n = len(d["global_orient"])
        if fid.size and (fid.min() < 0 or fid.max() >= n):
            raise DataError(f"{release.pickle_path(seg.name, in_cam=in_cam)}: has {n} frames, segment {seg.name} "
                            f"needs frame_id up to {int(fid.max())}")
    T = recover_video_camera(w["global_orient"][fid], w["transl"][fid], c["global_orient"][fid],
                             c["transl"][fid], j0)
    return Cameras("follow", default_intrinsics() if K is None else np.asarray(K, np.float64), T,
                   np.arange(seg.start, seg.stop, dtype=np.int64))


def head_transforms(body_pose, global_orient, transl, rest_joints) -> np.ndarray:
    """Head-to-world transforms (T, 4, 4) float64 by forward kinematics along pelvis-spine-neck-head.

    body_pose (T, 63), global_orient (T, 3) axis-angle; transl (T, 3) m; rest_joints (J >= 16, 3) m.
    The head's axes are those of the body's canonical frame: +z forward (face), +y up, +x left.
    """
    bp = np.asarray(body_pose, dtype=np.float64).reshape(len(body_pose), -1, 3)
    rj = np.asarray(rest_joints, dtype=np.float64)
    R = _aa_to_R(global_orient)
    p = rj[0] + np.asarray(transl, dtype=np.float64)
    for parent, child in zip(HEAD_CHAIN[:-1], HEAD_CHAIN[1:]):
        p = p + (R @ (rj[child] - rj[parent])[:, None])[..., 0]
        R = R @ _aa_to_R(bp[:, child - 1])
    T = np.tile(np.eye(4), (len(p), 1, 1))
    T[:, :3, :3] = R
    T[:, :3, 3] = p
    return T


EGO_OFFSET = (0.0, 0.09, 0.12)
"""Default ego-camera position in the head frame (m): 9 cm above the head joint (eye height) and 12 cm
forward, i.e. just in front of the eyes, so the camera sits outside the head mesh."""


def ego_from_heads(heads, offset=EGO_OFFSET) -> np.ndarray:
    """world_to_cam (T, 4, 4) float64 of cameras fixed to heads (T, 4, 4) head-to-world (+z forward, +y up):
    at the head origin plus ``offset`` (x, y, z) m in the head frame, looking along the head's +z, image
    up = head +y."""
    H = np.asarray(heads, dtype=np.float64).reshape(-1, 4, 4)
    fwd, up = H[:, :3, 2], H[:, :3, 1]
    eye = H[:, :3, 3] + H[:, :3, :3] @ np.asarray(offset, dtype=np.float64)
    return look_at(eye, eye + fwd, up)


def ego_cameras(release, segment, *, body_model=None, K=None, offset=EGO_OFFSET) -> Cameras:
    """Ego view from the head: camera at the head joint plus ``offset`` (x, y, z) metres in the head frame
    (+z forward, +y up; ``(0, 0, 0)`` = exactly at the joint), looking along the head's forward (+z) axis,
    image up = head +y. Uses the world-frame frame arrays of the segment (right for augmented copies too).
    """
    seg = _segment(release, segment)
    if body_model is None:  # the release's: MALE SMPL-X (mannequin without licensed files)
        from trumans_vision.body import shared_body_model

        body_model = shared_body_model("smplx", "male")
    rj = body_model.rest_joints()[0].detach().cpu().numpy()
    fr = np.arange(seg.start, seg.stop)
    p = release.body_params(fr)
    T = ego_from_heads(head_transforms(p["body_pose"], p["global_orient"], p["transl"], rj), offset)
    return Cameras("ego", default_intrinsics() if K is None else np.asarray(K, np.float64), T,
                   fr.astype(np.int64))


ORBIT_MARGIN = 0.15
"""Clearance (m, along the view ray) kept between a pulled-in orbit camera and the surface it met."""
ORBIT_MIN_DISTANCE = 0.8
"""Closest (m) a pulled-in orbit camera comes to the point it looks at."""


def pull_in_eyes(centre, eyes, vertices, faces, *, margin: float = ORBIT_MARGIN,
                 min_distance: float = ORBIT_MIN_DISTANCE) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Move each camera ``eyes`` (N, 3) towards ``centre`` (3,) until no surface of the mesh
    (``vertices`` (V, 3), ``faces`` (F, 3), world metres) lies between them.

    For camera k at distance ``D_k = |eye_k - centre|`` a ray is cast from ``centre`` towards ``eye_k``.
    With ``t1`` the first surface hit closer than ``D_k + margin``:

    * no hit: the camera stays where it is;
    * ``t1 - margin >= min_distance``: the camera moves to distance ``t1 - margin`` on the same ray (its
      view direction does not change);
    * otherwise the surface is too close to the centre to be avoided (a chair backrest, a wall next to the
      person): the camera goes just in front of the next hit beyond ``min_distance + margin`` if there
      is one (``min(D_k, t2 - margin)``), else to ``min_distance``; the camera is reported ``blocked``.

    Returns (eyes (N, 3) float64, distances (N,) float64 m, blocked (N,) bool).
    """
    c = np.asarray(centre, dtype=np.float64).reshape(3)
    e = np.asarray(eyes, dtype=np.float64).reshape(-1, 3)
    if margin < 0 or min_distance <= 0:
        raise UsageError(f"pull_in_eyes: need margin >= 0 and min_distance > 0, got {margin}, {min_distance}")
    vec = e - c
    nominal = np.linalg.norm(vec, axis=1)
    if np.any(nominal < 1e-9):
        raise UsageError("pull_in_eyes: a camera sits at the centre it looks at")
    dirs = vec / nominal[:, None]
    dist = nominal.copy()
    blocked = np.zeros(len(e), bool)
    t1 = ray_mesh_hits(np.tile(c, (len(e), 1)), dirs, vertices, faces, t_max=float(nominal.max() + margin))
    hit = t1 < nominal + margin
    far = hit & (t1 - margin >= min_distance)
    dist[far] = t1[far] - margin
    near = np.flatnonzero(hit & ~far)
    if near.size:
        blocked[near] = True
        t2 = ray_mesh_hits(np.tile(c, (near.size, 1)), dirs[near], vertices, faces,
                           t_min=min_distance + margin, t_max=float(nominal[near].max() + margin))
        dist[near] = np.where(t2 < nominal[near] + margin, np.minimum(nominal[near], t2 - margin), min_distance)
    dist = np.minimum(dist, nominal)
    return c + dirs * dist[:, None], dist, blocked


def _segment_obstacles(release, seg, scene_mesh=None) -> tuple[np.ndarray, np.ndarray]:
    """The segment's scene mesh (``scene_mesh`` (vertices, faces) when the caller has read it, else from the
    release) and the objects posed at its first and last frames, merged (world m)."""
    verts, faces = [], []
    n = 0
    sv, sf = release.scene_mesh(seg.scene) if scene_mesh is None else scene_mesh
    parts = [(sv, sf)]
    for fr in sorted({seg.start, seg.stop - 1}):
        try:
            parts += [(o.vertices, o.faces) for o in release.posed_objects(int(fr))]
        except DataError as err:
            log.warning("orbit cameras of %s: objects of frame %d left out of the inside test (%s)",
                        seg.name, fr, err)
    for v, f in parts:
        verts.append(np.asarray(v, np.float64).reshape(-1, 3))
        faces.append(np.asarray(f, np.int64).reshape(-1, 3) + n)
        n += len(verts[-1])
    return np.concatenate(verts), np.concatenate(faces)


def orbit_eyes(centre, n: int, *, radius: float = 2.2, height: float = 1.6) -> np.ndarray:
    """(n, 3) float64 nominal orbit eyes: on a circle of ``radius`` m about the vertical through ``centre``
    (3,), at ABSOLUTE world height ``height`` m; eye k at angle 2 pi k / n from +z about the y axis."""
    if int(n) < 1:
        raise UsageError(f"orbit: expected N >= 1, got {n}")
    if not radius > 0:
        raise UsageError(f"radius: expected a positive distance in metres, got {radius}")
    c = np.asarray(centre, dtype=np.float64).reshape(3)
    a = 2 * math.pi * np.arange(n) / n
    return np.stack([c[0] + radius * np.sin(a), np.full(n, float(height)), c[2] + radius * np.cos(a)], 1)


def orbit_cameras_for(release, segment, n: int, *, radius: float = 2.2, height: float = 1.6,
                      K=None, keep_inside: bool = True, margin: float = ORBIT_MARGIN,
                      min_distance: float = ORBIT_MIN_DISTANCE, scene_mesh=None) -> list[Cameras]:
    """``n`` fixed cameras around the segment-average pelvis c (from human_joints[:, 0]), all looking at c.

    Nominal placement: on a circle of ``radius`` m about the vertical through c, at world height
    ``height`` m; camera k sits at angle 2 pi k / n from +z about the y axis.

    ``keep_inside`` (default): a camera whose line of sight to c crosses a surface of the scene mesh or of
    an object posed at the segment's first or last frame is pulled towards c along that line, to the hit
    distance minus ``margin`` m, never closer than ``min_distance`` m (see :func:`pull_in_eyes`); so a
    camera never ends behind a wall. When even that is blocked a warning is logged. With
    ``keep_inside=False`` the nominal circle is returned unchanged (no mesh is read). ``scene_mesh``: the
    segment's scene mesh (vertices (V, 3) m, faces (F, 3)) when the caller has it (the job's scene cache),
    else it is read from the release.
    """
    if n < 1:
        raise UsageError(f"orbit: expected N >= 1, got {n}")
    seg = _segment(release, segment)
    c = np.asarray(release.array("human_joints")[seg.start:seg.stop, 0], dtype=np.float64).mean(0)
    fr = np.arange(seg.start, seg.stop, dtype=np.int64)
    eyes = orbit_eyes(c, n, radius=radius, height=height)
    if keep_inside:
        v, f = _segment_obstacles(release, seg, scene_mesh)
        eyes, dist, blocked = pull_in_eyes(c, eyes, v, f, margin=margin, min_distance=min_distance)
        for k in np.flatnonzero(blocked):
            log.warning("orbit_%d of segment %s: a surface lies within %.2f m of the person on its line of "
                        "sight; the camera is placed %.2f m from the person and may not see them",
                        k, seg.name, min_distance + margin, dist[k])
    out = []
    for k in range(n):
        T = look_at(eyes[k], c)
        out.append(Cameras(f"orbit_{k}", default_intrinsics() if K is None else np.asarray(K, np.float64),
                           np.tile(T, (len(fr), 1, 1)), fr))
    return out


def file_cameras(path: str | Path, release, segment) -> Cameras:
    """User cameras from an ``.npz`` (K (3,3); world_to_cam (4,4) or (T,4,4); optional image_size (H, W))."""
    from trumans_vision.io import safe_load_npz

    seg = _segment(release, segment)
    d = safe_load_npz(path)
    for key in ("K", "world_to_cam"):
        if key not in d:
            raise DataError(f"{path}: missing array {key!r} (expected K (3,3), world_to_cam (4,4) or (T,4,4))")
    K = np.asarray(d["K"], dtype=np.float64)
    W = np.asarray(d["world_to_cam"], dtype=np.float64)
    if K.shape != (3, 3):
        raise DataError(f"{path}: K expected shape (3, 3), got {K.shape}")
    if W.shape == (4, 4):
        W = np.tile(W, (seg.num_frames, 1, 1))
    if W.shape != (seg.num_frames, 4, 4):
        raise DataError(f"{path}: world_to_cam expected (4, 4) or ({seg.num_frames}, 4, 4) for segment "
                        f"{seg.name}, got {W.shape}")
    if not np.isfinite(W).all() or not np.isfinite(K).all():
        raise DataError(f"{path}: non-finite camera values")
    size = tuple(int(x) for x in d["image_size"]) if "image_size" in d else DEFAULT_IMAGE_SIZE
    return Cameras(f"file_{Path(path).stem}", K, W, np.arange(seg.start, seg.stop, dtype=np.int64), size)


def parse_views(spec: str) -> list[ViewSpec]:
    """Parse ``"follow,ego,orbit:4,file:cams.npz"`` into ViewSpecs; unknown names raise one line."""
    out: list[ViewSpec] = []
    for raw in str(spec).split(","):
        tok = raw.strip()
        if not tok:
            continue
        name, _, arg = tok.partition(":")
        if name in ("follow", "ego") and not arg:
            out.append(ViewSpec(name))
        elif name == "orbit":
            if not arg.isdigit() or int(arg) < 1:
                raise UsageError(f"views: orbit needs a camera count, e.g. orbit:4; got {tok!r}")
            out.append(ViewSpec("orbit", int(arg)))
        elif name == "file" and arg:
            out.append(ViewSpec("file", arg))
        else:
            raise UsageError(f"views: unknown view {tok!r}; expected {', '.join(VIEW_KINDS)}")
    if not out:
        raise UsageError(f"views: no view given; expected a comma list of {', '.join(VIEW_KINDS)}")
    names = [n for v in out for n in v.names]
    if len(set(names)) != len(names):
        raise UsageError(f"views: a view is named twice in {spec!r}")
    return out


def cameras_for_views(release, segment, views, *, body_model=None, K=None, scene_mesh=None) -> dict[str, Cameras]:
    """All cameras of ``views`` (a spec string or ViewSpecs) for one segment: view name -> Cameras.

    ``body_model`` (the job's) gives the rest pelvis the follow camera is recovered about and the
    rest joints of the ego view (default: MALE SMPL-X as resolved by ``BodyModel``); ``scene_mesh``
    (vertices, faces) of the segment's scene, when the caller has read it, for the orbit cameras.
    """
    if isinstance(views, str):
        views = parse_views(views)
    out: dict[str, Cameras] = {}
    for v in views:
        if v.kind == "follow":
            j0 = None if body_model is None else body_model.rest_joints()[0, 0].detach().cpu().numpy()
            out["follow"] = follow_cameras(release, segment, K=K, pelvis_rest=j0)
        elif v.kind == "ego":
            out["ego"] = ego_cameras(release, segment, body_model=body_model, K=K)
        elif v.kind == "orbit":
            for c in orbit_cameras_for(release, segment, int(v.arg), K=K, scene_mesh=scene_mesh):
                out[c.name] = c
        elif v.kind == "file":
            c = file_cameras(v.arg, release, segment)
            out[c.name] = c
    return out
