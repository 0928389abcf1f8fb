"""Camera rigs: look-at, orbit rings, ego (head-mounted) cameras and intrinsics from a field of view.

All poses are ``world_to_cam`` (4, 4) float32 matrices mapping TRUMANS world points (y-up, metres) to the
OpenCV camera frame (x right, y down, z forward): ``p_cam = R @ p_world + t``. Intrinsics follow the
pixel-centre-at-integer-+0.5 convention, so the principal point of a W x H image is (W / 2, H / 2).

Example::

    K = intrinsics_from_fov(60.0, 648, 484)
    w2c = look_at(eye=(0.0, 1.6, 3.0), target=(0.0, 1.0, 0.0))     # (4, 4)
    ring = orbit_cameras(center=(0.0, 1.0, 0.0), radius=3.0, height=0.5, n=8)   # (8, 4, 4)
"""

from __future__ import annotations

import math

import torch

from trumans_vision._checks import check_choice, check_shape

__all__ = ["look_at", "orbit_cameras", "ego_camera", "intrinsics_from_fov"]

_AXES = {"+x": (1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0), "+y": (0.0, 1.0, 0.0), "-y": (0.0, -1.0, 0.0),
         "+z": (0.0, 0.0, 1.0), "-z": (0.0, 0.0, -1.0)}


def _vec3(name: str, x, dtype=torch.float64) -> torch.Tensor:
    t = torch.as_tensor(x, dtype=dtype)
    check_shape(name, t, ["...", 3])
    return t


def _normalize(v: torch.Tensor, name: str) -> torch.Tensor:
    n = torch.linalg.norm(v, dim=-1, keepdim=True)
    if bool((n < 1e-12).any()):
        raise ValueError(f"{name}: degenerate (zero-length) direction")
    return v / n


def look_at(eye, target, up=(0.0, 1.0, 0.0)) -> torch.Tensor:
    """World-to-camera (4, 4) float32 for a camera at ``eye`` looking at ``target`` (world metres).

    Camera z points from ``eye`` to ``target``, camera y points "down" (against the world ``up``
    projected on the image plane), camera x to the right. ``eye``/``target`` may be (..., 3) for a batch.
    Raises ValueError when the view direction is parallel to ``up``.
    """
    eye, target, up = _vec3("eye", eye), _vec3("target", target), _vec3("up", up)
    fwd = _normalize(target - eye, "target - eye")
    right = torch.linalg.cross(fwd, up.expand_as(fwd))
    if bool((torch.linalg.norm(right, dim=-1) < 1e-9).any()):
        raise ValueError("up: view direction is parallel to the up vector")
    right = _normalize(right, "right")
    down = torch.linalg.cross(fwd, right)
    R = torch.stack([right, down, fwd], -2)                             # rows: camera axes in world
    t = -(R @ eye[..., None])[..., 0]
    T = torch.zeros(R.shape[:-2] + (4, 4), dtype=torch.float64)
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T.to(torch.float32)


def orbit_cameras(center, radius: float, height: float, n: int, *, start_deg: float = 0.0,
                  up=(0.0, 1.0, 0.0)) -> torch.Tensor:
    """``n`` cameras evenly spaced on a horizontal circle, all looking at ``center``; (n, 4, 4) float32.

    Camera i sits at ``center + radius * (sin a_i, 0, cos a_i) + height * up`` (y-up world, metres) with
    ``a_i = start_deg + 360 * i / n`` degrees, so camera 0 is on the +z side of the centre.
    """
    if int(n) < 1:
        raise ValueError(f"n: expected a positive number of cameras, got {n}")
    if not radius > 0:
        raise ValueError(f"radius: expected a positive distance in metres, got {radius}")
    center, upv = _vec3("center", center), _normalize(_vec3("up", up), "up")
    a = torch.deg2rad(torch.tensor(float(start_deg), dtype=torch.float64)) + \
        torch.arange(int(n), dtype=torch.float64) * (2 * math.pi / int(n))
    # horizontal basis orthogonal to up (for the default up = +y this is world x and z)
    ref = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)
    if abs(float(upv @ ref)) > 0.9:
        ref = torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64)
    ez = _normalize(ref - (ref @ upv) * upv, "up")
    ex = torch.linalg.cross(upv, ez)
    eyes = center + radius * (torch.sin(a)[:, None] * ex + torch.cos(a)[:, None] * ez) + height * upv
    return look_at(eyes, center.expand_as(eyes), upv)


def ego_camera(head_transform, *, forward: str = "+z", up: str = "+y", offset=(0.0, 0.0, 0.0)) -> torch.Tensor:
    """World-to-camera (4, 4) float32 of a camera fixed to a head.

    Args:
        head_transform: (4, 4) head-to-world transform (world y-up, metres), e.g. a posed head joint.
        forward: head-frame axis the eyes look along ("+z" for SMPL-X, whose rest pose faces +z).
        up: head-frame axis pointing up ("+y" for SMPL-X).
        offset: camera position in the head frame, metres (e.g. (0, 0.08, 0.1) for between the eyes).
    """
    T = torch.as_tensor(head_transform, dtype=torch.float64)
    check_shape("head_transform", T, [4, 4])
    check_choice("forward", forward, list(_AXES))
    check_choice("up", up, list(_AXES))
    f, u = torch.tensor(_AXES[forward], dtype=torch.float64), torch.tensor(_AXES[up], dtype=torch.float64)
    if abs(float(f @ u)) > 0.5:
        raise ValueError(f"up: expected an axis orthogonal to forward {forward}, got {up}")
    y = -u
    x = torch.linalg.cross(y, f)
    cam_in_head = torch.eye(4, dtype=torch.float64)
    cam_in_head[:3, :3] = torch.stack([x, y, f], 1)                     # columns: camera axes in head frame
    cam_in_head[:3, 3] = _vec3("offset", offset)
    cam_to_world = T @ cam_in_head
    R, t = cam_to_world[:3, :3], cam_to_world[:3, 3]
    out = torch.eye(4, dtype=torch.float64)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ t
    return out.to(torch.float32)


def intrinsics_from_fov(fov_x_deg: float, width: int, height: int) -> torch.Tensor:
    """(3, 3) float32 pinhole K with horizontal field of view ``fov_x_deg``, square pixels, centred.

    ``fx = fy = (W / 2) / tan(fov_x / 2)``, ``cx = W / 2``, ``cy = H / 2`` (pixel centres at +0.5, so the
    image centre is exactly on the optical axis).
    """
    if not 0 < fov_x_deg < 180:
        raise ValueError(f"fov_x_deg: expected a field of view in (0, 180) degrees, got {fov_x_deg}")
    if int(width) <= 0 or int(height) <= 0:
        raise ValueError(f"width, height: expected positive pixel sizes, got {width}x{height}")
    f = (width / 2.0) / math.tan(math.radians(fov_x_deg) / 2.0)
    return torch.tensor([[f, 0.0, width / 2.0], [0.0, f, height / 2.0], [0.0, 0.0, 1.0]], dtype=torch.float32)
