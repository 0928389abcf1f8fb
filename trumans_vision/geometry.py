"""Frames and cameras: y-up <-> z-up worlds, OpenGL <-> OpenCV camera axes, rigid transforms, projection.

Conventions (ARCHITECTURE.md): metres; TRUMANS world is y-up; cameras use OpenCV axes (x right,
y down, z forward); ``world_to_cam`` is a 4x4 rigid transform with ``X_cam = R @ X_world + t``; pixel
centres sit at integer + 0.5, so a point projects to ``u = fx * x / z + cx`` in continuous pixel
coordinates and pixel index ``floor(u)`` contains it. Rotation conversions come from kornia.

All functions take torch tensors (any float dtype/device) and broadcast over leading dims, except the
numpy float64 ray caster :func:`ray_mesh_hits` (camera placement against scene meshes).
"""

from __future__ import annotations

import math

import kornia.geometry.conversions as kc
import numpy as np
import torch

from ._checks import UsageError, check_shape

__all__ = [
    "YUP_FROM_ZUP", "ZUP_FROM_YUP", "GL_TO_CV",
    "zup_to_yup", "yup_to_zup", "opengl_to_opencv", "opencv_to_opengl",
    "rigid", "invert_rigid", "transform_points", "project", "unproject",
    "axis_angle_to_matrix", "matrix_to_axis_angle", "euler_xyz_to_matrix",
    "move_body_to_camera", "ray_mesh_hits",
]

# (x, y, z)_zup -> (x, z, -y)_yup  (Blender z-up to TRUMANS y-up)
YUP_FROM_ZUP = torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
ZUP_FROM_YUP = YUP_FROM_ZUP.T.contiguous()
# OpenGL camera axes (x right, y up, looking down -z) -> OpenCV axes (x right, y down, z forward)
GL_TO_CV = torch.diag(torch.tensor([1.0, -1.0, -1.0, 1.0]))


def _t(x, like: torch.Tensor | None = None) -> torch.Tensor:
    if isinstance(x, torch.Tensor):
        return x
    dtype = like.dtype if like is not None else torch.float32
    return torch.as_tensor(x, dtype=dtype)


def zup_to_yup(points) -> torch.Tensor:
    """Points (..., 3) in a z-up world (Blender) -> the y-up world: (x, y, z) -> (x, z, -y)."""
    p = _t(points)
    check_shape("points", p, ("...", 3))
    return p @ YUP_FROM_ZUP.to(p).T


def yup_to_zup(points) -> torch.Tensor:
    """Points (..., 3) in the y-up world -> z-up (Blender): (x, y, z) -> (x, -z, y)."""
    p = _t(points)
    check_shape("points", p, ("...", 3))
    return p @ ZUP_FROM_YUP.to(p).T


def opengl_to_opencv(cam_to_world_gl) -> torch.Tensor:
    """A camera-to-world matrix (..., 4, 4) in OpenGL camera axes -> the same camera in OpenCV axes.

    Multiplies on the right by diag(1, -1, -1, 1) (the camera's y and z axes flip; its centre stays).
    """
    m = _t(cam_to_world_gl)
    check_shape("cam_to_world_gl", m, ("...", 4, 4))
    return m @ GL_TO_CV.to(m)


def opencv_to_opengl(cam_to_world_cv) -> torch.Tensor:
    """Inverse of :func:`opengl_to_opencv` (the same matrix: diag(1, -1, -1, 1) is its own inverse)."""
    m = _t(cam_to_world_cv)
    check_shape("cam_to_world_cv", m, ("...", 4, 4))
    return m @ GL_TO_CV.to(m)


def rigid(R, t) -> torch.Tensor:
    """Build (..., 4, 4) from rotation (..., 3, 3) and translation (..., 3): ``X' = R X + t``."""
    R = _t(R)
    t = _t(t, R)
    check_shape("R", R, ("...", 3, 3))
    check_shape("t", t, ("...", 3))
    batch = torch.broadcast_shapes(R.shape[:-2], t.shape[:-1])
    out = torch.zeros(*batch, 4, 4, dtype=R.dtype, device=R.device)
    out[..., :3, :3] = R
    out[..., :3, 3] = t
    out[..., 3, 3] = 1
    return out


def invert_rigid(T) -> torch.Tensor:
    """Inverse of rigid transforms (..., 4, 4) using R^T (exact for rotations, no general inverse)."""
    T = _t(T)
    check_shape("T", T, ("...", 4, 4))
    R = T[..., :3, :3]
    t = T[..., :3, 3]
    Rt = R.transpose(-1, -2)
    return rigid(Rt, -(Rt @ t.unsqueeze(-1)).squeeze(-1))


def transform_points(T, points) -> torch.Tensor:
    """Apply (..., 4, 4) to points (..., N, 3): ``R p + t`` for column vectors."""
    T = _t(T)
    p = _t(points, T)
    check_shape("T", T, ("...", 4, 4))
    check_shape("points", p, ("...", 3))
    return p @ T[..., :3, :3].transpose(-1, -2) + T[..., None, :3, 3]


def project(points_cam, K) -> torch.Tensor:
    """Project camera-frame points (..., N, 3) with K (..., 3, 3) to continuous pixels (..., N, 2).

    u = fx x / z + cx, v = fy y / z + cy (pixel centres at integer + 0.5). Points need z > 0.
    """
    p = _t(points_cam)
    K = _t(K, p)
    check_shape("points_cam", p, ("...", 3))
    check_shape("K", K, ("...", 3, 3))
    q = p @ K.transpose(-1, -2)
    return q[..., :2] / q[..., 2:3]


def unproject(uv, depth, K) -> torch.Tensor:
    """Pixels (..., N, 2) with camera-z depth (..., N) in metres -> camera-frame points (..., N, 3)."""
    uv = _t(uv)
    depth = _t(depth, uv)
    K = _t(K, uv)
    check_shape("uv", uv, ("...", 2))
    check_shape("K", K, ("...", 3, 3))
    fx, fy = K[..., 0, 0, None], K[..., 1, 1, None]
    cx, cy = K[..., 0, 2, None], K[..., 1, 2, None]
    x = (uv[..., 0] - cx) / fx * depth
    y = (uv[..., 1] - cy) / fy * depth
    return torch.stack([x, y, depth], dim=-1)


def axis_angle_to_matrix(aa) -> torch.Tensor:
    """Axis-angle (..., 3) radians -> rotation matrices (..., 3, 3) (kornia)."""
    aa = _t(aa)
    check_shape("axis_angle", aa, ("...", 3))
    shape = aa.shape[:-1]
    return kc.axis_angle_to_rotation_matrix(aa.reshape(-1, 3)).reshape(*shape, 3, 3)


def matrix_to_axis_angle(R) -> torch.Tensor:
    """Rotation matrices (..., 3, 3) -> axis-angle (..., 3) radians (kornia)."""
    R = _t(R)
    check_shape("R", R, ("...", 3, 3))
    shape = R.shape[:-2]
    return kc.rotation_matrix_to_axis_angle(R.reshape(-1, 3, 3).contiguous()).reshape(*shape, 3)


def euler_xyz_to_matrix(euler) -> torch.Tensor:
    """Extrinsic xyz Euler angles (..., 3) radians -> (..., 3, 3), ``R = Rz @ Ry @ Rx``.

    This is Blender's default 'XYZ' rotation mode (and scipy's ``Rotation.from_euler('xyz', ...)``):
    rotate about world x first, then y, then z.
    """
    e = _t(euler)
    check_shape("euler", e, ("...", 3))
    cx, cy, cz = torch.cos(e).unbind(-1)
    sx, sy, sz = torch.sin(e).unbind(-1)
    one, zero = torch.ones_like(cx), torch.zeros_like(cx)
    Rx = torch.stack([one, zero, zero, zero, cx, -sx, zero, sx, cx], -1).reshape(*e.shape[:-1], 3, 3)
    Ry = torch.stack([cy, zero, sy, zero, one, zero, -sy, zero, cy], -1).reshape(*e.shape[:-1], 3, 3)
    Rz = torch.stack([cz, -sz, zero, sz, cz, zero, zero, zero, one], -1).reshape(*e.shape[:-1], 3, 3)
    return Rz @ Ry @ Rx


def move_body_to_camera(global_orient, transl, world_to_cam, pelvis_rest) -> tuple[torch.Tensor, torch.Tensor]:
    """Express SMPL/SMPL-X root parameters in a camera frame.

    The body's root rotation acts about the rest pelvis ``J0`` (for the body's betas), then ``transl``
    is added; so for ``X_cam = R X_world + t``: ``global_orient -> R @ global_orient`` and
    ``transl -> R (J0 + transl) + t - J0``.

    global_orient: (..., 3) axis-angle; transl: (..., 3) m; world_to_cam: (..., 4, 4);
    pelvis_rest: (..., 3) m (``BodyModel.rest_joints(betas)[:, 0]``). Returns (orient, transl) in camera.
    """
    go = _t(global_orient)
    tr = _t(transl, go)
    T = _t(world_to_cam, go)
    j0 = _t(pelvis_rest, go)
    R = T[..., :3, :3]
    t = T[..., :3, 3]
    orient = matrix_to_axis_angle(R @ axis_angle_to_matrix(go))
    new_t = (R @ (j0 + tr).unsqueeze(-1)).squeeze(-1) + t - j0
    return orient, new_t


def ray_mesh_hits(origins, directions, vertices, faces, *, t_min: float = 1e-6, t_max: float = math.inf,
                  chunk: int = 65536) -> np.ndarray:
    """Nearest ray/triangle hit distance per ray (vectorised Moller-Trumbore, both faces count).

    origins, directions: (R, 3) float world metres (directions need not be unit: distances are in
    units of ``|direction|``); vertices (V, 3) float; faces (F, 3) int. Only hits with ``t_min <= t <=
    t_max`` count. Triangles are processed ``chunk`` at a time, so memory is O(R * chunk) for meshes
    of any size (real TRUMANS scenes have 1e5-1e6 triangles). Degenerate triangles never hit.
    Returns (R,) float64 distances, ``inf`` where a ray hits nothing.
    """
    o = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
    d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    if o.shape != d.shape:
        raise UsageError(f"ray_mesh_hits: origins {o.shape} and directions {d.shape} differ")
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    best = np.full(len(o), np.inf)
    if len(f) == 0 or len(o) == 0:
        return best
    if f.min() < 0 or f.max() >= len(v):
        raise UsageError(f"ray_mesh_hits: face indices outside [0, {len(v)})")
    eps = 1e-12
    for a in range(0, len(f), chunk):
        tri = v[f[a:a + chunk]]  # (C, 3, 3)
        v0 = tri[:, 0]
        e1, e2 = tri[:, 1] - v0, tri[:, 2] - v0  # (C, 3)
        p = np.cross(d[:, None, :], e2[None])  # (R, C, 3)
        det = np.einsum("rcj,cj->rc", p, e1)
        ok = np.abs(det) > eps * np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1) * \
            np.linalg.norm(d, axis=1)[:, None]
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        s = o[:, None, :] - v0[None]  # (R, C, 3)
        u = np.einsum("rcj,rcj->rc", s, p) * inv
        q = np.cross(s, e1[None])  # (R, C, 3)
        w = np.einsum("rj,rcj->rc", d, q) * inv
        t = np.einsum("cj,rcj->rc", e2, q) * inv
        hit = ok & (u >= 0.0) & (w >= 0.0) & (u + w <= 1.0) & (t >= t_min) & (t <= t_max)
        if hit.any():
            best = np.minimum(best, np.where(hit, t, np.inf).min(axis=1))
    return best
