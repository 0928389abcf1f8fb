"""Synthetic 3DPW, RICH and DAMON datasets in their exact official on-disk layouts (the peers' part of
the project's fake-data generator; used by the tests, ``make demo`` and ``bench/recipes_smoke.py``).

Bodies are posed with the mannequin body models, so every value a loader should return is known; each
writer returns a ``truth`` dict with the world-frame parameters, cameras (as stored in the files) and
the pixel (OpenCV index convention of the files) the pelvis projects to. Every image carries a white
5x5 marker centred on that pixel. Layouts: ``docs/FORMATS.md``; the sizes are tiny (a few
frames at ~160 x 96 px).

    write_pw3d(root, "train")                  # root/sequenceFiles/train/*.pkl + root/imageFiles/<seq>/*.jpg
    write_rich(root, "train")                  # root/{train,test}/..., scan_calibration, human_scene_contact
    write_damon(root, file="hot_dca_test.npz") # root/hot_dca_*.npz + root/HOT-Annotated/...
"""

from __future__ import annotations

import pickle
import struct
from pathlib import Path

import cv2
import numpy as np
import torch

__all__ = ["write_pw3d", "write_rich", "write_damon", "write_rich_obj", "write_py2_pickle", "marker_image",
           "random_body", "coco18", "COCO18_JOINTS", "DISTORTION"]

# COCO-18 (OpenPose) keypoint -> SMPL/SMPL-X joint (eyes/ears left undetected: confidence 0)
COCO18_JOINTS = (15, 12, 17, 19, 21, 16, 18, 20, 2, 5, 8, 1, 4, 7, -1, -1, -1, -1)


# ---------------------------------------------------------------------------------------------------
# small helpers
# ---------------------------------------------------------------------------------------------------
def _rot(axis_angle) -> np.ndarray:
    return cv2.Rodrigues(np.asarray(axis_angle, dtype=np.float64).reshape(3, 1))[0]


def _T(axis_angle, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = _rot(axis_angle)
    T[:3, 3] = t
    return T


def _pose(kind: str, gender: str, body: dict):
    from trumans_vision.body import shared_body_model

    bm = shared_body_model(kind, gender)
    with torch.no_grad():
        out = bm({k: torch.as_tensor(np.asarray(v), dtype=torch.float32).reshape(1, -1) for k, v in body.items()})
    return out.vertices[0].double().numpy(), out.joints[0].double().numpy()


def _project_cv(points_cam, K) -> np.ndarray:
    """OpenCV-convention pixels (centre of pixel (0, 0) at (0, 0)) of camera-frame points (N, 3)."""
    p = np.asarray(points_cam) @ np.asarray(K).T
    return p[:, :2] / p[:, 2:3]


def _apply(T, points) -> np.ndarray:
    return np.asarray(points) @ T[:3, :3].T + T[:3, 3]


def marker_image(h: int, w: int, uv_cv, seed: int = 0, sigma: float = 1.3) -> np.ndarray:
    """(H, W, 3) uint8 BGR: grey 20 with a Gaussian blob (peak 230) centred exactly on each point
    ``uv_cv`` (OpenCV convention: pixel (i, j) is centred at (i, j)); ``seed`` tints the background."""
    jj, ii = np.mgrid[0:h, 0:w].astype(np.float64)
    g = np.zeros((h, w))
    for u, v in np.atleast_2d(np.asarray(uv_cv, dtype=np.float64)):
        g = np.maximum(g, np.exp(-((ii - u) ** 2 + (jj - v) ** 2) / (2 * sigma**2)))
    img = np.full((h, w, 3), 20.0)
    img[..., seed % 3] += 5.0
    img += 230.0 * g[..., None]
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def random_body(rng, kind: str, scale: float = 0.25) -> dict:
    n_body = 69 if kind == "smpl" else 63
    return {"global_orient": np.array([np.pi, 0.0, 0.0]) + rng.normal(0, 0.2, 3),  # upright in a y-down camera
            "body_pose": rng.normal(0, scale, n_body), "betas": rng.normal(0, 0.8, 10),
            "transl": rng.normal(0, 0.3, 3)}


# ---------------------------------------------------------------------------------------------------
# Python-2 pickles (3DPW): protocol 2, str as py2 byte strings, numpy.core module names
# ---------------------------------------------------------------------------------------------------
class _Py2Pickler(pickle._Pickler):
    """Writes what Python 2's cPickle (protocol 2) wrote: byte strings as BINSTRING, text as py2 str."""

    dispatch = dict(pickle._Pickler.dispatch)

    def _save_py2str(self, data: bytes, obj):
        n = len(data)
        if n < 256:
            self.write(pickle.SHORT_BINSTRING + bytes([n]) + data)
        else:
            self.write(pickle.BINSTRING + struct.pack("<i", n) + data)
        self.memoize(obj)

    def save_bytes(self, obj):
        self._save_py2str(obj, obj)

    def save_str(self, obj):
        try:
            self._save_py2str(obj.encode("ascii"), obj)
        except UnicodeEncodeError:
            pickle._Pickler.save_str(self, obj)

    def save_global(self, obj, name=None):
        name = name or obj.__qualname__
        module = obj.__module__.replace("numpy._core", "numpy.core")
        self.write(pickle.GLOBAL + f"{module}\n{name}\n".encode("ascii"))
        self.memoize(obj)

    dispatch[bytes] = save_bytes
    dispatch[str] = save_str
    dispatch[type] = save_global


def write_py2_pickle(path: Path, obj) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:
        _Py2Pickler(f, protocol=2).dump(obj)


# ---------------------------------------------------------------------------------------------------
# 3DPW
# ---------------------------------------------------------------------------------------------------
def coco18(joints_cam, K, conf: float = 1.0) -> np.ndarray:
    """(3, 18) poses2d (x, y, conf) in the file's pixel convention from camera-frame joints."""
    kp = np.zeros((3, 18))
    for i, j in enumerate(COCO18_JOINTS):
        if j >= 0:
            kp[:2, i] = _project_cv(joints_cam[j][None], K)[0]
            kp[2, i] = conf
    return kp


def write_pw3d(root, split: str = "test", *, sequences=("downtown_walk_00", "courtyard_dancing_01"),
               n_frames: int = 3, size=(160, 96), seed: int = 0) -> dict:
    """Write ``root/sequenceFiles/<split>/<seq>.pkl`` + ``root/imageFiles/<seq>/image_XXXXX.jpg``.

    The second sequence has two actors (genders 'm', 'f'); its frame 1 has ``campose_valid`` False for
    actor 1 and an all-zero 2D pose for actor 0. ``size`` = (H, W) portrait like the release.
    Returns ``truth[seq]`` with ``K``, ``cam_poses`` and per actor ``poses``, ``trans``, ``betas``,
    ``gender`` ('male'/'female'), ``pelvis_cv`` (N, 2) and ``poses2d`` (N, 3, 18).
    """
    root = Path(root)
    rng = np.random.default_rng(seed)
    h, w = size
    folder = {"train": "train", "val": "validation", "validation": "validation", "test": "test"}[split]
    K = np.array([[140.0, 0.0, w / 2 - 0.5 + 3.0], [0.0, 140.0, h / 2 - 0.5 - 2.0], [0.0, 0.0, 1.0]])
    truth = {}
    for s, seq in enumerate(sequences):
        n_act = 1 if s == 0 else 2
        genders = ["m", "f"][:n_act]
        cam_poses = np.stack([_T(rng.normal(0, 0.1, 3), [0.0, 0.3, 0.0]) @ _T([0, 0.3 * i, 0], [0, 0, 0])
                              for i in range(n_frames)])
        actors = []
        for p in range(n_act):
            betas = rng.normal(0, 0.8, 10)
            poses = np.zeros((n_frames, 72))
            trans = np.zeros((n_frames, 3))
            for i in range(n_frames):
                b = random_body(rng, "smpl")
                poses[i] = np.concatenate([b["global_orient"], b["body_pose"]])
                # place the pelvis ~4.5 m in front of the camera (world = camera frame before cam_poses)
                trans[i] = _apply(np.linalg.inv(cam_poses[i]), [[0.5 * p - 0.2, 0.1, 4.5]])[0]
            actors.append({"poses": poses, "trans": trans, "betas": np.concatenate([betas, np.zeros(290)]),
                           "gender": genders[p]})
        poses2d, joints_w, pelvis_cv, valid = [], [], [], []
        for p, a in enumerate(actors):
            g = {"m": "male", "f": "female"}[a["gender"]]
            kp_all, jw_all, pc_all = [], [], []
            for i in range(n_frames):
                body = {"global_orient": a["poses"][i, :3], "body_pose": a["poses"][i, 3:],
                        "betas": a["betas"][:10], "transl": a["trans"][i]}
                _, j = _pose("smpl", g, body)
                jc = _apply(cam_poses[i], j)
                kp = coco18(jc, K)
                if s == 1 and i == 1 and p == 0:
                    kp[:] = 0.0  # undetected
                kp_all.append(kp)
                jw_all.append(j.reshape(-1))
                pc_all.append(_project_cv(jc[:1], K)[0])
            poses2d.append(np.stack(kp_all))
            joints_w.append(np.stack(jw_all))
            pelvis_cv.append(np.stack(pc_all))
            v = np.ones(n_frames, dtype=bool)
            if s == 1 and p == 1:
                v[1] = False
            valid.append(v)
        data = {
            "sequence": seq,
            "betas": [a["betas"] for a in actors],
            "poses": [a["poses"] for a in actors],
            "trans": [a["trans"] for a in actors],
            "poses_60Hz": [np.repeat(a["poses"], 2, 0) for a in actors],
            "trans_60Hz": [np.repeat(a["trans"], 2, 0) for a in actors],
            "betas_clothed": [a["betas"][:10] for a in actors],
            "v_template_clothed": [np.zeros((6890, 3)) for _ in actors],
            "genders": [a["gender"] for a in actors],
            "texture_maps": [np.zeros((4, 4, 3), dtype=np.uint8) for _ in actors],
            "poses2d": poses2d,
            "jointPositions": joints_w,
            "img_frame_ids": np.arange(0, 2 * n_frames, 2),
            "cam_poses": cam_poses,
            "campose_valid": valid,
            "cam_intrinsics": K,
        }
        write_py2_pickle(root / "sequenceFiles" / folder / f"{seq}.pkl", data)
        img_dir = root / "imageFiles" / seq
        img_dir.mkdir(parents=True, exist_ok=True)
        for i in range(n_frames):
            img = marker_image(h, w, [pelvis_cv[p][i] for p in range(n_act)], seed=i)
            cv2.imwrite(str(img_dir / f"image_{i:05d}.jpg"), img, [cv2.IMWRITE_JPEG_QUALITY, 95])
        truth[seq] = {"K": K, "cam_poses": cam_poses, "size": size, "actors": [
            {"poses": a["poses"], "trans": a["trans"], "betas": a["betas"][:10],
             "gender": {"m": "male", "f": "female"}[a["gender"]], "pelvis_cv": pelvis_cv[p],
             "poses2d": poses2d[p], "campose_valid": valid[p]} for p, a in enumerate(actors)]}
    return truth


# ---------------------------------------------------------------------------------------------------
# RICH
# ---------------------------------------------------------------------------------------------------
def _xml(T, K, dist) -> str:
    def mat(name, rows, cols, vals):
        data = " ".join(f"{v:.12g}" for v in np.asarray(vals).reshape(-1))
        return (f'<{name} type_id="opencv-matrix">\n  <rows>{rows}</rows>\n  <cols>{cols}</cols>\n  <dt>d</dt>\n'
                f"  <data>\n    {data}</data></{name}>\n")

    return ('<?xml version="1.0"?>\n<opencv_storage>\n' + mat("CameraMatrix", 3, 4, T[:3, :4])
            + mat("Intrinsics", 3, 3, K) + mat("Distortion", 2, 1, dist) + "</opencv_storage>\n")


def write_rich_obj(path: Path, vertices, faces, contact) -> None:
    """SMPL-X mesh OBJ with contact vertices coloured (0, 255, 0) and the rest (128, 128, 128)."""
    lines = []
    for v, c in zip(vertices, contact):
        col = "0 255 0" if c > 0.5 else "128 128 128"
        lines.append(f"v {v[0]:.6f} {v[1]:.6f} {v[2]:.6f} {col}")
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")


DISTORTION = {("Gym", 1): (-0.6, 0.2)}  # (k1, k2) of one camera; the others are distortion-free


def _distort(uv_cv, K, dist) -> np.ndarray:
    """OpenCV radial model: pinhole pixel -> distorted pixel (both in the file's convention)."""
    k1, k2 = dist
    x = (np.asarray(uv_cv) - K[:2, 2]) / np.array([K[0, 0], K[1, 1]])
    r2 = float(x @ x)
    return x * (1 + k1 * r2 + k2 * r2 * r2) * np.array([K[0, 0], K[1, 1]]) + K[:2, 2]


def write_rich(root, split: str = "train", *, seed: int = 1) -> dict:
    """Write a RICH tree: two sequences (``Pavallion_003_yoga`` at 1/16 raw size in PNG,
    ``Gym_010_pushup`` as 1/8-size JPEGs), 2 frames, subject "003"/"010", cameras 0 (reference, R = I)
    and 1, contact in both topologies (SMPL pickle, SMPL-X OBJ in green), PCA hands (12 comps).

    Returns ``truth[(seq, frame)]`` with the body in the reference frame (``pca`` = the raw hand
    coefficients), ``contact_smpl`` / ``contact_smplx`` (V,) 0/1, and per camera ``world_to_cam``,
    ``K`` (file, raw resolution), ``scale`` and ``pelvis_cv`` (the pinhole pelvis pixel in the stored
    image's index convention). Camera 1 of ``Gym`` has radial distortion (:data:`DISTORTION`): its
    markers sit where the lens images the pelvis, so only an undistorted image matches ``pelvis_cv``.
    """
    from trumans_vision.body import body_part_vertices, shared_body_model

    root = Path(root)
    rng = np.random.default_rng(seed)
    captures = {"Pavallion_003_yoga": ("png", 1 / 16), "Gym_010_pushup": ("jpg", 1 / 8)}
    raw_w, raw_h = 4112, 3008
    K = np.array([[4800.0, 0.0, 2056.0 - 20], [0.0, 4810.0, 1504.0 + 12], [0.0, 0.0, 1.0]])
    rig = {"Pavallion": {0: np.eye(4), 1: _T([0.0, -0.5, 0.05], [1.6, 0.05, 0.9])},
           "Gym": {0: np.eye(4), 1: _T([0.0, -0.72, 0.05], [1.6, 0.05, 0.9])}}  # body off-centre in cam 1
    bm = shared_body_model("smplx", "neutral")
    smpl_parts, smplx_parts = body_part_vertices("smpl"), body_part_vertices("smplx")
    contact_smpl = np.zeros(6890, dtype=np.float32)
    contact_smplx = np.zeros(10475, dtype=np.float32)
    for part in ("left_foot_sole", "right_foot_sole"):
        contact_smpl[np.asarray(smpl_parts[part])] = 1
        contact_smplx[np.asarray(smplx_parts[part])] = 1
    truth = {}
    for seq, (ext, scale) in captures.items():
        capture, subj = seq.split("_")[0], seq.split("_")[1]
        cams = rig[capture]
        calib = root / "data" / "scan_calibration" / capture / "calibration"
        calib.mkdir(parents=True, exist_ok=True)
        for c, T in cams.items():
            (calib / f"{c:03d}.xml").write_text(_xml(T, K, DISTORTION.get((capture, c), (0.0, 0.0))))
        for frame in (0, 5):
            b = random_body(rng, "smplx")
            b["transl"] = np.array([0.2, 0.1, 5.0]) + rng.normal(0, 0.1, 3)
            body = {k: v.reshape(1, -1) for k, v in b.items()}
            body.update(left_hand_pose=rng.normal(0, 0.5, (1, 12)), right_hand_pose=rng.normal(0, 0.5, (1, 12)),
                        jaw_pose=np.zeros((1, 3)), leye_pose=np.zeros((1, 3)), reye_pose=np.zeros((1, 3)),
                        expression=np.zeros((1, 10)))
            fdir = f"{frame:05d}"
            bpath = root / "data" / "bodies" / split / seq / fdir / f"{subj}.pkl"
            bpath.parent.mkdir(parents=True, exist_ok=True)
            with open(bpath, "wb") as f:
                pickle.dump({k: v.astype(np.float32) for k, v in body.items()}, f, protocol=2)
            cdir = root / "data" / "human_scene_contact" / split / seq / fdir
            cdir.mkdir(parents=True, exist_ok=True)
            with open(cdir / f"{subj}.pkl", "wb") as f:
                pickle.dump({"contact": contact_smpl.astype(np.float64),
                             "s2m_dist_id": np.zeros((10475, 3)), "closest_triangles_id": np.zeros((10475, 3, 3))},
                            f, protocol=2)
            base = {k: b[k] for k in ("global_orient", "body_pose", "betas", "transl")}
            verts, joints = _pose("smplx", "neutral", base)
            write_rich_obj(cdir / f"{subj}.obj", verts, bm.faces.numpy(), contact_smplx)
            entry = {"body": {k: v.reshape(-1) for k, v in body.items()}, "contact_smpl": contact_smpl,
                     "contact_smplx": contact_smplx, "cams": {}}
            for c, T in cams.items():
                pc = _project_cv(_apply(T, joints[:1]), K)[0]  # raw-resolution OpenCV pixel (pinhole)
                pd = _distort(pc, K, DISTORTION.get((capture, c), (0.0, 0.0)))  # where the lens puts it
                pix = scale * (pc + 0.5) - 0.5  # the same point in the downsampled image
                w, h = round(raw_w * scale), round(raw_h * scale)
                img = marker_image(h, w, scale * (pd + 0.5) - 0.5, seed=frame + c)
                idir = root / "data" / "images" / split / seq / f"cam_{c:02d}"
                idir.mkdir(parents=True, exist_ok=True)
                name = idir / f"{frame:05d}_{c:02d}.{ext}"
                cv2.imwrite(str(name), img, [cv2.IMWRITE_JPEG_QUALITY, 95] if ext == "jpg" else [])
                entry["cams"][c] = {"world_to_cam": T, "K": K, "scale": scale, "pelvis_cv": pix}
            truth[(seq, frame)] = entry
    return truth


# ---------------------------------------------------------------------------------------------------
# DAMON
# ---------------------------------------------------------------------------------------------------
def _obj_array(items) -> np.ndarray:
    a = np.empty(len(items), dtype=object)
    for i, x in enumerate(items):
        a[i] = x
    return a


def write_damon(root, *, n: int = 3, size=(120, 100), seed: int = 2, imgnames=None,
                file: str = "hot_dca_trainval.npz", drop_key: str | None = None, bad_shape_key: str | None = None):
    """Write ``root/<file>`` (object arrays) and its images/masks under ``root/HOT-Annotated/``.

    imgname entries carry the usual ``datasets/`` prefix (resolved against root without it). ``imgnames``
    overrides them (e.g. to test path confinement); ``drop_key`` / ``bad_shape_key`` break the file.
    Returns ``truth`` with per-image ``body`` (camera frame), ``K`` (file), ``pelvis_cv``, ``contact``,
    ``contact_smplx`` (fractional like the release), ``objectwise``.
    """
    from trumans_vision.body import body_part_vertices

    root = Path(root)
    rng = np.random.default_rng(seed)
    h, w = size
    parts = body_part_vertices("smpl")
    parts_x = body_part_vertices("smplx")
    names, polys, scenes, partsegs = [], [], [], []
    poses, transls, shapes, cam_ks, labels, labels_x, obj, obj_x = [], [], [], [], [], [], [], []
    truth = []
    for i in range(n):
        b = random_body(rng, "smpl")
        b["transl"] = np.array([0.0, 0.1, 6.0]) + rng.normal(0, 0.1, 3)
        K = np.array([[150.0, 0, w / 2], [0, 150.0, h / 2], [0, 0, 1]])
        _, joints = _pose("smpl", "neutral", b)
        pc = _project_cv(joints[:1], K)[0]
        rel = f"HOT-Annotated/images/img_{i:03d}.jpg"
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(root / rel), marker_image(h, w, pc, seed=i), [cv2.IMWRITE_JPEG_QUALITY, 95])
        poly = np.zeros((h, w), np.uint8)
        poly[h // 2:, : w // 3] = 255
        prel = f"HOT-Annotated/masks/img_{i:03d}.png"
        (root / prel).parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(root / prel), poly)
        c = np.zeros(6890, dtype=np.float32)
        feet = np.concatenate([np.asarray(parts["left_foot_sole"]), np.asarray(parts["right_foot_sole"])])
        hand = np.asarray(parts["right_hand"])
        c[feet] = 1
        c[hand] = 1
        cx = np.zeros(10475, dtype=np.float32)
        feet_x = np.concatenate([np.asarray(parts_x["left_foot_sole"]), np.asarray(parts_x["right_foot_sole"])])
        cx[feet_x] = 0.8  # linear map, not re-binarised
        cx[np.asarray(parts_x["right_hand"])] = 0.7
        cx[np.asarray(parts_x["head"])] = 0.3  # below threshold
        names.append("datasets/" + rel)
        polys.append("datasets/" + prel)
        scenes.append(f"datasets/HOT-Annotated/scene_seg/img_{i:03d}.png")
        partsegs.append(f"datasets/HOT-Annotated/part_seg/img_{i:03d}.png")
        poses.append(np.concatenate([b["global_orient"], b["body_pose"]]))
        transls.append(b["transl"])
        shapes.append(b["betas"])
        cam_ks.append(K)
        labels.append(c)
        labels_x.append(cx)
        ob = {"supporting": feet.tolist(), "cup": hand.tolist()}
        obj.append(ob)
        obj_x.append({"supporting": feet_x.tolist(), "cup": np.asarray(parts_x["right_hand"]).tolist()})
        truth.append({"body": b, "K": K, "pelvis_cv": pc, "contact": c, "contact_smplx": cx, "objectwise": ob,
                      "polygon": poly})
    if imgnames is not None:
        names = list(imgnames)
    arrays = {"imgname": _obj_array(names), "pose": np.stack(poses), "transl": np.stack(transls),
              "shape": np.stack(shapes), "cam_k": np.stack(cam_ks), "polygon_2d_contact": _obj_array(polys),
              "contact_label": np.stack(labels), "contact_label_smplx": np.stack(labels_x),
              "contact_label_objectwise": _obj_array(obj), "contact_label_smplx_objectwise": _obj_array(obj_x),
              "scene_seg": _obj_array(scenes), "part_seg": _obj_array(partsegs)}
    if drop_key:
        del arrays[drop_key]
    if bad_shape_key:
        arrays[bad_shape_key] = arrays[bad_shape_key][:, :-1]
    np.savez(root / file, **arrays)
    return truth
