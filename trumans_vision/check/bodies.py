"""Posing and rendering the labelled body for the checker (BodyModel + our rasterizer)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

__all__ = ["BodyCache", "PosedBody", "pose_body", "render_depth", "body_views", "COCO18_FROM_BODY"]

# OpenPose COCO-18 keypoint -> kinematic joint of SMPL / SMPL-X (-1 = no matching joint):
# nose, neck, r_shoulder, r_elbow, r_wrist, l_shoulder, l_elbow, l_wrist, r_hip, r_knee, r_ankle,
# l_hip, l_knee, l_ankle, r_eye, l_eye, r_ear, l_ear.
COCO18_FROM_BODY = np.array([-1, 12, 17, 19, 21, 16, 18, 20, 2, 5, 8, 1, 4, 7, -1, -1, -1, -1])


@dataclass
class PosedBody:
    """A posed body in the sample's camera frame (OpenCV axes, metres)."""

    vertices: np.ndarray  # (V, 3) float32
    joints: np.ndarray  # (J, 3) float32, kinematic joints
    faces: np.ndarray  # (F, 3) int64
    parents: np.ndarray  # (J,) int64, -1 for the root
    body_model: str


class BodyCache:
    """One :class:`trumans_vision.body.BodyModel` per (topology, gender), created on first use."""

    def __init__(self, model_path=None, device: str = "cpu"):
        self.model_path = model_path
        self.device = device
        self._models: dict = {}
        self._adjacency: dict = {}
        self._parts: dict = {}

    def model(self, body_model: str, gender: str = "neutral"):
        key = (body_model, gender)
        if key not in self._models:
            from trumans_vision.body import BodyModel

            self._models[key] = BodyModel(body_model, gender=gender, model_path=self.model_path,
                                          device=self.device)
        return self._models[key]

    def adjacency(self, body_model: str, faces: np.ndarray, num_vertices: int):
        if body_model not in self._adjacency:
            from .scores import vertex_adjacency

            self._adjacency[body_model] = vertex_adjacency(faces, num_vertices)
        return self._adjacency[body_model]

    def sole_vertices(self, body_model: str) -> np.ndarray:
        if body_model not in self._parts:
            from trumans_vision.body import body_part_vertices

            parts = body_part_vertices(body_model)
            self._parts[body_model] = np.unique(np.concatenate(
                [np.asarray(parts["left_foot_sole"]), np.asarray(parts["right_foot_sole"])]))
        return self._parts[body_model]


def pose_body(body: dict, cache: BodyCache) -> PosedBody:
    """Pose a sample's ``body`` dict (smplx argument names, camera frame) -> :class:`PosedBody`."""
    model = cache.model(body["body_model"], body.get("gender", "neutral") or "neutral")
    params = {k: torch.as_tensor(v, dtype=torch.float32).reshape(1, -1).to(cache.device)
              for k, v in body.items() if k not in ("body_model", "gender")}
    with torch.no_grad():
        out = model(params)
    return PosedBody(
        vertices=out.vertices[0].detach().cpu().numpy().astype(np.float32),
        joints=out.joints[0].detach().cpu().numpy().astype(np.float32),
        faces=model.faces.detach().cpu().numpy().astype(np.int64),
        parents=model.parents.detach().cpu().numpy().astype(np.int64),
        body_model=body["body_model"],
    )


def render_depth(vertices: np.ndarray, faces: np.ndarray, K: np.ndarray, image_size: tuple[int, int], *,
                 cull_backfaces: bool = True):
    """Rasterize a mesh in the camera frame; returns (depth (H, W) float32 m, 0 = none; face_id (H, W) int64).

    The body meshes are closed and outward-facing, so culling back faces (half the work) changes nothing.
    """
    from trumans_vision.renderers import rasterize

    frags = rasterize(torch.as_tensor(vertices, dtype=torch.float32), torch.as_tensor(faces, dtype=torch.int64),
                      torch.as_tensor(K, dtype=torch.float32), image_size=tuple(int(s) for s in image_size),
                      cull_backfaces=cull_backfaces)
    return frags.depth.numpy().astype(np.float32), frags.face_id.numpy()


def body_views(posed: PosedBody, contact: np.ndarray | None, size: int = 240):
    """Front and back views of the body alone, contact vertices in red: two (size, size, 3) uint8 RGB.

    The cameras look at the body's centre along its facing direction (the root's z axis for
    SMPL/SMPL-X), from in front and from behind, with the body's up (root y axis) up in the picture.
    """
    from trumans_vision.cameras import look_at
    from trumans_vision.renderers import interpolate, rasterize

    v = posed.vertices.astype(np.float64)
    centre = 0.5 * (v.min(0) + v.max(0))
    # facing direction: the pelvis -> body frame; estimate from the hips and the spine
    j = posed.joints.astype(np.float64)
    up = j[12] - j[0] if len(j) > 12 else np.array([0.0, -1.0, 0.0])
    up /= np.linalg.norm(up) + 1e-9
    left = j[1] - j[2]
    fwd = np.cross(left, up)
    fwd /= np.linalg.norm(fwd) + 1e-9
    extent = np.linalg.norm(v.max(0) - v.min(0))
    f = size * 1.6
    K = np.array([[f, 0, size / 2], [0, f, size / 2], [0, 0, 1]], np.float32)
    dist = extent * f / (0.9 * size)
    faces = torch.as_tensor(posed.faces)
    colours = np.tile(np.array([[0.78, 0.78, 0.80]]), (len(v), 1))
    if contact is not None:
        colours[np.asarray(contact) > 0.5] = [0.90, 0.10, 0.10]
    out = []
    for sign in (1.0, -1.0):
        T = look_at(centre + sign * fwd * dist, centre, up).astype(np.float32).astype(np.float64)
        vc = v @ T[:3, :3].T + T[:3, 3]
        frags = rasterize(torch.as_tensor(vc, dtype=torch.float32), faces, torch.as_tensor(K),
                          image_size=(size, size), cull_backfaces=True)
        # Lambert shading with a head light
        e0 = vc[posed.faces[:, 1]] - vc[posed.faces[:, 0]]
        e1 = vc[posed.faces[:, 2]] - vc[posed.faces[:, 0]]
        n = np.cross(e0, e1)
        n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-12
        centre_f = vc[posed.faces].mean(1)
        lam = np.abs((n * centre_f).sum(1) / (np.linalg.norm(centre_f, axis=1) + 1e-12))
        col = interpolate(torch.as_tensor(colours, dtype=torch.float32), faces, frags)[..., :3].numpy()
        shade = interpolate(torch.as_tensor(lam)[:, None], None, frags, per="face")[..., 0].numpy()
        img = np.where(frags.mask.numpy()[..., None], col * (0.35 + 0.65 * shade[..., None]), 1.0)
        out.append((np.clip(img, 0, 1) * 255).astype(np.uint8))
    return out[0], out[1]
