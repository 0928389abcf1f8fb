"""Frames and cameras: y-up <-> z-up worlds, OpenGL <-> OpenCV camera axes, rigid transforms, projection.

Conventions (ARCHITECTURE.md): metres; TRUMANS world is y-up; cameras use OpenCV axes (x right,
y down, z forward); ``world_to_cam`` is a 4x4 rigid transform with ``X_cam = R @ X_world + t``; pixel
centres sit at integer + 0.5, so a point projects to ``u = fx * x / z + cx`` in continuous pixel
coordinates and pixel index ``floor(u)`` contains it. Rotation conversions come from kornia.

All functions take torch tensors (any float dtype/device) and broadcast over leading dims.
"""

from __future__ import annotations

import kornia.geometry.conversions as kc
import torch

from ._checks import check_shape

__all__ = [
    "YUP_FROM_ZUP", "ZUP_FROM_YUP", "GL_TO_CV",
    "zup_to_yup", "yup_to_zup", "opengl_to_opencv", "opencv_to_opengl",
    "rigid", "invert_rigid", "transform_points", "project", "unproject",
    "axis_angle_to_matrix", "matrix_to_axis_angle", "euler_xyz_to_matrix",
    "move_body_to_camera",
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
