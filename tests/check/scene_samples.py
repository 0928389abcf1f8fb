"""Test samples with real pictures and real labels: a posed mannequin in a box room with a chair and a
table, rendered with the project's rasterizer (RGB, depth, segmentation), contact from exact box
distances. World y-up, floor at y = 0; body parameters moved into each camera's frame.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from trumans_vision.geometry import move_body_to_camera
from trumans_vision.renderers import rasterize
from trumans_vision.renderers.synth_scenes import ChairShape, chair_pieces, room_pieces, table_pieces
from trumans_vision.renderers.views import intrinsics_from_fov, look_at
from trumans_vision.sample import make_sample

COLOURS = {"human": (225, 172, 140), "floor": (150, 108, 70), "wall": (205, 198, 180), "chair": (125, 62, 40),
           "table": (88, 96, 140)}


def scene_pieces():
    """(pieces, class per piece): room, a chair at (0.9, 0, 0.2) facing +z, a table at the back."""
    pieces = room_pieces((-2.5, 2.5), (-2.5, 2.5))
    classes = ["floor"] + ["wall"] * 4
    for p in chair_pieces(ChairShape()):
        p.vertices = p.vertices + [0.9, 0.0, 0.2]
        p.box = (p.box[0] + [0.9, 0.0, 0.2], p.box[1] + [0.9, 0.0, 0.2])
        pieces.append(p)
        classes.append("chair")
    for p in table_pieces((-1.4, -0.6), (-1.6, -0.9), 0.74):
        pieces.append(p)
        classes.append("table")
    return pieces, classes


def box_signed_distance(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Exact signed distance (N,) of points (N, 3) to an axis-aligned box (negative inside)."""
    c, h = (lo + hi) / 2, (hi - lo) / 2
    q = np.abs(points - c) - h
    outside = np.linalg.norm(np.maximum(q, 0), axis=1)
    inside = np.minimum(q.max(1), 0)
    return outside + inside


def _aa(axis, deg):
    return np.asarray(axis, np.float64) * math.radians(deg)


def pose(kind: str, rng: np.random.Generator, pelvis_rest: np.ndarray, sole_y: float):
    """World body params (smplx names) for ``standing`` (on the floor) or ``sitting`` (on the chair)."""
    bp = np.zeros((21, 3))
    bp[15] = _aa([0, 0, 1], -60 + rng.uniform(-15, 15))  # left shoulder (joint 16) down
    bp[16] = _aa([0, 0, 1], 60 + rng.uniform(-15, 15))   # right shoulder (joint 17) down
    bp[17] = _aa([0, 1, 0], rng.uniform(0, 40))            # elbows
    bp[18] = _aa([0, 1, 0], -rng.uniform(0, 40))
    if kind == "standing":
        yaw = rng.uniform(-180, 180)
        orient = _aa([0, 1, 0], yaw)
        x, z = rng.uniform(-0.8, 0.2), rng.uniform(-0.4, 0.6)
        transl = np.array([x, -sole_y, z]) - pelvis_rest  # soles on the floor
    else:
        bp[0] = _aa([1, 0, 0], -90)  # hips flexed: thighs forward (+z)
        bp[1] = _aa([1, 0, 0], -90)
        bp[3] = _aa([1, 0, 0], 90)  # knees: shins down
        bp[4] = _aa([1, 0, 0], 90)
        orient = np.zeros(3)
        transl = np.array([0.9, 0.45 + 0.10, 0.2 - 0.05]) - pelvis_rest
    return {"global_orient": orient.astype(np.float32), "body_pose": bp.reshape(-1).astype(np.float32),
            "transl": transl.astype(np.float32)}


def build_samples(n: int, *, seed: int = 0, image_size=(240, 320), model=None):
    """``n`` clean samples (every 4th sitting) with image, depth, segmentation and contact labels."""
    from trumans_vision.body import BodyModel

    rng = np.random.default_rng(seed)
    bm = model or BodyModel("smplx")
    faces_b = bm.faces.numpy()
    j0 = bm.rest_joints()[0, 0].numpy().astype(np.float64)
    rest_v = bm({}).vertices[0].numpy()
    sole_y = float(rest_v[:, 1].min())
    pieces, classes = scene_pieces()
    inst_names = ["person"] + [p.name for p in pieces]
    inst_class = ["human"] + classes
    sv, sf, sfi = [], [], []
    off = 0
    for i, p in enumerate(pieces):
        sv.append(p.vertices)
        sf.append(p.faces + off)
        sfi.append(np.full(len(p.faces), i + 2, np.int32))
        off += len(p.vertices)
    scene_v, scene_f, scene_id = np.concatenate(sv), np.concatenate(sf), np.concatenate(sfi)
    h, w = image_size
    K = intrinsics_from_fov(76.0, w, h).double().numpy()
    instances = {str(i + 1): {"name": nm, "class": c} for i, (nm, c) in enumerate(zip(inst_names, inst_class))}
    palette = np.array([(0, 0, 0)] + [COLOURS[c] for c in inst_class], np.float64)
    samples = []
    for k in range(n):
        kind = "sitting" if k % 4 == 3 else "standing"
        pw = pose(kind, rng, j0, sole_y)
        with torch.no_grad():
            vw = bm({key: torch.as_tensor(v)[None] for key, v in pw.items()}).vertices[0].numpy().astype(np.float64)
        centre = vw.mean(0)
        while True:  # a camera inside the room, 2-2.4 m from the person
            ang = rng.uniform(0, 2 * math.pi) if kind == "standing" else rng.uniform(-0.7, 0.7)
            r = rng.uniform(2.0, 2.4)
            eye = centre + [r * math.sin(ang), rng.uniform(0.3, 0.6), r * math.cos(ang)]
            if np.abs(eye[[0, 2]]).max() < 2.3:
                break
        T = look_at(eye, centre).double().numpy()
        orient_c, transl_c = move_body_to_camera(torch.as_tensor(pw["global_orient"], dtype=torch.float64),
                                                 torch.as_tensor(pw["transl"], dtype=torch.float64),
                                                 torch.as_tensor(T), torch.as_tensor(j0))
        body_c = dict(pw, global_orient=orient_c.numpy().astype(np.float32),
                      transl=transl_c.numpy().astype(np.float32))
        vc = vw @ T[:3, :3].T + T[:3, 3]
        scv = scene_v @ T[:3, :3].T + T[:3, 3]
        allv = np.concatenate([vc, scv]).astype(np.float32)
        allf = np.concatenate([faces_b, scene_f + len(vc)])
        fid_inst = np.concatenate([np.ones(len(faces_b), np.int32), scene_id])
        frags = rasterize(torch.as_tensor(allv), torch.as_tensor(allf), torch.as_tensor(K, dtype=torch.float32),
                          image_size=(h, w), cull_backfaces=True)  # every piece is closed
        fid = frags.face_id.numpy()
        seg = np.where(fid >= 0, fid_inst[np.maximum(fid, 0)], 0).astype(np.int32)
        # flat Lambert shading per face with a light at the camera, plus a little texture noise
        tri = allv[allf].astype(np.float64)
        nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True) + 1e-12
        ctr = tri.mean(1)
        lam = np.abs((nrm * ctr).sum(1)) / (np.linalg.norm(ctr, axis=1) + 1e-12)
        shade = np.where(fid >= 0, lam[np.maximum(fid, 0)], 0.0)
        img = palette[seg] * (0.45 + 0.55 * shade[..., None]) + rng.normal(0, 4, (h, w, 3))
        img = np.clip(img, 0, 255).astype(np.uint8).transpose(2, 0, 1)
        sd = np.min(np.stack([box_signed_distance(vw, *p.box) for p in pieces]), 0)
        contact = (sd < 0.02).astype(np.float32)
        uv = vc[:, :2] / vc[:, 2:] * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
        bbox = [*uv.min(0), *uv.max(0)]
        samples.append(make_sample(image=torch.as_tensor(img), K=K, world_to_cam=T, body=body_c, bbox=bbox,
                                   dataset="trumans", sequence=f"synthetic_{kind}", frame=k, view="orbit",
                                   depth=frags.depth.numpy()[None], segmentation=seg, instances=instances,
                                   contact=contact))
    return samples
