"""A small synthetic TRUMANS release in the exact official layout (``../shared/formats/trumans_release.md``).

Two procedural box rooms (watertight pieces: floor slab, four wall slabs, in the second room a table),
two original segments and one augmented copy:

* segment A: a mannequin walks, turns and sits on a chair (buttocks and thighs on the seat, feet on the
  floor); a stool stands elsewhere; a vase lies on the floor (an Object_all track with a tilted Euler pose);
* segment B: a mannequin walks to a table and puts its right hand on the top; a bottle stands on it;
* segment A + "_augment1": the same motion with an augmented chair shape (same seat, other backrest).

Every file of the format doc is written, atomically: frame arrays, both per-segment SMPL-X pickles (the
real key set and dtypes), Actions, Scene grids (300, 100, 400), Scene_mesh / Object meshes as OBJ, chair
point sets, Object_pose tracks, a 648x484 30 fps ``.pkl.mp4`` per original segment rendered from the follow
camera with the rasterizer, top-down grid pictures, and a note in Recordings_blend/ (``.blend`` files
cannot be written without Blender). ``scene_list`` is deliberately NOT sorted. Deterministic for a seed.

Example::

    info = synth_release("synth_release", frames=72, seed=0)
    info.segments   # [{'name': ..., 'start': 0, 'stop': 72, 'scene': ...}, ...]
"""

from __future__ import annotations

import math
import pickle
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from trumans_vision.renderers import synth_scenes as sc
from trumans_vision.renderers.synth_motion import walk_and_sit, walk_and_touch

__all__ = ["SynthRelease", "synth_release", "follow_camera_path", "DEFAULT_FRAMES", "SEGMENT_NAMES"]

DEFAULT_FRAMES = 72
SEGMENT_NAMES = ("2099-01-01@10-00-01", "2099-01-01@10-00-02")
AUGMENT_SUFFIX = "_augment1"
NUM_CHAIRS = 35
USED_CHAIR, STOOL = 7, 3
AUG_CHAIR = 20 + USED_CHAIR
HUMAN_JOINT_IDS = list(range(22)) + [25, 40]
K_VIDEO = np.array([[414.70108, 0.0, 324.0], [0.0, 414.70108, 242.0], [0.0, 0.0, 1.0]])
VIDEO_SIZE = (484, 648)
FPS = 30
FOLLOW_DISTANCE = 2.1
COLORS = {"floor": (0.55, 0.5, 0.45), "wall": (0.82, 0.82, 0.78), "table": (0.45, 0.3, 0.18),
          "chair": (0.6, 0.35, 0.15), "stool": (0.3, 0.45, 0.6), "object": (0.2, 0.6, 0.35),
          "body": (0.85, 0.7, 0.6)}


@dataclass
class SynthRelease:
    """What :func:`synth_release` wrote: ``root``, per-segment facts (name, base, start, stop, scene,
    phases), scene names in stored order, chair placements (column-form 4x4 world transforms), the table
    box, object tracks, the follow cameras (world_to_cam (T, 4, 4) per original segment), the top-level
    arrays as written and timings (seconds)."""

    root: Path
    segments: list[dict]
    scene_list: list[str]
    object_list: list[str]
    chairs: dict[str, dict]
    table: dict
    objects: dict[str, dict]
    cameras: dict[str, np.ndarray]
    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)


def _uuid(rng: np.random.Generator, first: str) -> str:
    h = "".join(rng.choice(list("0123456789abcdef"), size=32))
    h = first + h[1:]
    return f"{h[:8]}-{h[8:12]}-{h[12:16]}-{h[16:20]}-{h[20:]}"


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rigid(R: np.ndarray, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def _euler_xyz(e) -> np.ndarray:
    """R = Rz Ry Rx (extrinsic xyz, Blender 'XYZ')."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("xyz", e).as_matrix()


def follow_camera_path(pelvis: np.ndarray, side: np.ndarray, *, distance: float = FOLLOW_DISTANCE,
                       above: float = 0.5, smooth: float = 0.15) -> np.ndarray:
    """Follow-camera world_to_cam (T, 4, 4) float64: an exponentially smoothed pelvis target, the eye
    ``distance`` m away along the horizontal unit ``side`` and ``above`` m higher (OpenCV axes)."""
    import torch

    from trumans_vision.renderers.views import look_at

    s = np.array(pelvis, dtype=np.float64)
    for t in range(1, len(s)):
        s[t] = s[t - 1] + smooth * (pelvis[t] - s[t - 1])
    eye = s + distance * np.asarray(side, np.float64) + np.array([0.0, above, 0.0])
    return look_at(torch.as_tensor(eye), torch.as_tensor(s)).double().numpy()


def _save_npy(path: Path, arr) -> None:
    from trumans_vision.io import atomic_write

    with atomic_write(path) as tmp, open(tmp, "wb") as f:
        np.save(f, arr, allow_pickle=isinstance(arr, np.ndarray) and arr.dtype.hasobject)


def _save_obj_dict(path: Path, d: dict) -> None:
    """np.save of a dict (a 0-d object array, pickled inside), as the release's norm.npy / Object_pose."""
    from trumans_vision.io import atomic_write

    arr = np.empty((), dtype=object)
    arr[()] = d
    with atomic_write(path) as tmp, open(tmp, "wb") as f:
        np.save(f, arr, allow_pickle=True)


def _write_pickle(path: Path, d: dict) -> None:
    from trumans_vision.io import atomic_write_bytes

    atomic_write_bytes(path, pickle.dumps(d, protocol=4))


def _chair_shapes(rng, seat_height: float, seat_depth: float, back_thickness: float) -> list[sc.ChairShape]:
    shapes = []
    for _ in range(NUM_CHAIRS):
        shapes.append(sc.ChairShape(seat_height=float(rng.uniform(0.42, 0.5)), seat_width=float(rng.uniform(0.4, 0.55)),
                                    seat_depth=float(rng.uniform(0.38, 0.5)), back_height=float(rng.uniform(0.3, 0.55)),
                                    back_thickness=0.04, leg=float(rng.uniform(0.03, 0.05))))
    shapes[USED_CHAIR] = sc.ChairShape(seat_height=seat_height, seat_width=0.5, seat_depth=seat_depth,
                                       back_height=0.45, back_thickness=back_thickness, leg=0.04)
    shapes[AUG_CHAIR] = sc.ChairShape(seat_height=seat_height, seat_width=0.5, seat_depth=seat_depth,
                                      back_height=0.62, back_thickness=back_thickness, leg=0.055)
    shapes[STOOL] = sc.ChairShape(seat_height=0.5, seat_width=0.36, seat_depth=0.36, back_height=0.0, leg=0.04)
    return shapes


def _fake_losses(rng, T: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    start = (6e-5 + 2e-5 * rng.random(T)).astype(np.float32)
    final = (start * (0.2 + 0.1 * rng.random(T))).astype(np.float32)
    steps = rng.integers(20, 90, size=T).astype(np.float32)
    return start, final, steps


def _face_colors(pieces_colors: list[tuple[int, tuple]]) -> np.ndarray:
    return np.concatenate([np.tile(np.asarray(c, np.float32), (n, 1)) for n, c in pieces_colors])


def _render_video(path: Path, static_v: np.ndarray, static_f: np.ndarray, static_c: np.ndarray,
                  body_v: np.ndarray, body_f: np.ndarray, world_to_cam: np.ndarray, bar=None) -> None:
    """Shaded RGB frames (flat Lambert, head light) of the static scene + the body -> an mp4v .pkl.mp4."""
    import cv2
    import torch

    from trumans_vision.io import atomic_write
    from trumans_vision.renderers import rasterize

    H, W = VIDEO_SIZE
    nb = len(body_f)
    faces = torch.as_tensor(np.concatenate([static_f, body_f + len(static_v)]), dtype=torch.int64)
    colors = torch.as_tensor(np.concatenate([static_c, np.tile(np.float32(COLORS["body"]), (nb, 1))]))
    K = torch.as_tensor(K_VIDEO, dtype=torch.float32)
    sv = torch.as_tensor(static_v, dtype=torch.float64)
    bg = torch.tensor([0.1, 0.1, 0.12])
    with atomic_write(path, suffix=".mp4") as tmp:
        writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), FPS, (W, H))
        if not writer.isOpened():
            raise RuntimeError(f"{path}: OpenCV cannot write mp4v video")
        try:
            for t in range(len(body_v)):
                T = torch.as_tensor(world_to_cam[t], dtype=torch.float64)
                v = torch.cat([sv, torch.as_tensor(body_v[t], dtype=torch.float64)])
                vc = (v @ T[:3, :3].T + T[:3, 3]).to(torch.float32)
                fr = rasterize(vc, faces, K, (H, W), cull_backfaces=True)  # every piece is closed
                tri = vc[faces]
                n = torch.linalg.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
                n = n / n.norm(dim=1, keepdim=True).clamp_min(1e-12)
                view = tri.mean(1)
                view = view / view.norm(dim=1, keepdim=True).clamp_min(1e-12)
                shade = 0.25 + 0.75 * (n * view).sum(1).abs()
                fc = colors * shade[:, None]
                fid = fr.face_id
                img = torch.where((fid >= 0)[..., None], fc[fid.clamp_min(0)], bg)
                rgb = (img.clamp(0, 1) * 255 + 0.5).to(torch.uint8).numpy()
                writer.write(np.ascontiguousarray(rgb[..., ::-1]))
                if bar is not None:
                    bar.update(1)
        finally:
            writer.release()


def synth_release(out: str | Path, *, frames: int = DEFAULT_FRAMES, seed: int = 0, video: bool = True,
                  overwrite: bool = False, progress: bool = False, threads: int | None = 1) -> SynthRelease:
    """Write the synthetic release into ``out`` and return what was written.

    Args:
        out: target folder. It is built beside ``out`` and moved into place when complete; an existing
            non-empty ``out`` is kept (FileExistsError) unless ``overwrite``.
        frames: frames per segment (>= 30); three segments are written (A, B, A_augment1).
        seed: picks scene names, start positions and the unused chair shapes.
        video: render the two ``.pkl.mp4`` videos (the slowest step).
        progress: show a tqdm bar over the videos.
        threads: torch intra-op threads while synthesising (restored afterwards; None leaves the setting).
    The rasterizer runs many small ops, for which one thread is fastest on a shared machine (measured on
    the 2-core box under load: 0.2 s per 648x484 frame with 1 thread, 2-3 s with 2).
    """
    import torch

    old = torch.get_num_threads()
    if threads is not None:
        torch.set_num_threads(int(threads))
    try:
        return _synth_atomic(Path(out), frames=frames, seed=seed, video=video, overwrite=overwrite,
                             progress=progress)
    finally:
        torch.set_num_threads(old)


def _synth_atomic(out: Path, *, overwrite: bool, **kw) -> SynthRelease:
    """Build the release in a sibling folder and move it into place only when complete, so a killed or
    failing run never leaves a half-written release (nor damages the one already there)."""
    import os
    import shutil

    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"{out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()):
        if (out / "seg_name.npy").exists():
            if not overwrite:
                raise FileExistsError(f"{out}: already holds a release (seg_name.npy); pass overwrite=True / --force")
        elif not overwrite:
            raise FileExistsError(f"{out}: exists and is not empty; pass overwrite=True / --force")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.partial-{os.getpid()}")
    if tmp.exists():
        shutil.rmtree(tmp)
    try:
        info = _synth(tmp, **kw)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if out.exists():
        old = out.with_name(f".{out.name}.old-{os.getpid()}")
        os.replace(out, old)
    os.replace(tmp, out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    info.root = out
    return info


def _synth(out: str | Path, *, frames: int, seed: int, video: bool, progress: bool) -> SynthRelease:
    """The body of :func:`synth_release` (threads already set)."""
    import torch
    from tqdm import tqdm

    from trumans_vision.body import BodyModel, body_part_vertices
    from trumans_vision.geometry import move_body_to_camera
    from trumans_vision.io import atomic_write_bytes, atomic_write_text, write_obj

    if frames < 30:
        raise ValueError(f"frames: expected at least 30 frames per segment, got {frames}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    timings: dict[str, float] = {}
    rng = np.random.default_rng(seed)
    T = int(frames)
    scene_a = _uuid(rng, "e")
    scene_b = _uuid(rng, "3") + "-copy"
    scene_list = [scene_a, scene_b]  # stored order: sorted() would swap them
    seg_a, seg_b = SEGMENT_NAMES
    seg_aug = seg_a + AUGMENT_SUFFIX

    # ---- motion ------------------------------------------------------------------------------------
    bm = BodyModel("smplx", gender="male")
    parts = {k: np.asarray(v) for k, v in body_part_vertices("smplx").items()}
    body_f = bm.faces.cpu().numpy().astype(np.int64)
    jit = rng.uniform(-0.05, 0.05, size=4)
    walk_yaw_a = math.radians(30.0) + float(jit[0])
    mA = walk_and_sit(bm, parts, T, start_xz=(-0.8 + jit[1], -1.4 + jit[2]), walk_yaw=walk_yaw_a)
    mB = walk_and_touch(bm, parts, T, start_xz=(-1.6 + jit[3], 0.3), walk_yaw=math.pi / 2)
    timings["motion"] = time.perf_counter() - t0

    # ---- furniture fitted to the motion -------------------------------------------------------------
    fa = mA.fit
    shapes = _chair_shapes(rng, fa["seat_height"], fa["seat_depth"], fa["back_thickness"])
    object_list = [f"chair_{k:02d}" for k in range(20)] + [f"chair_{k:02d}(augment_1)" for k in range(15)]
    chair_T = _rigid(_ry(fa["yaw"]), [fa["seat_centre_xz"][0], 0.0, fa["seat_centre_xz"][1]])
    stool_T = _rigid(_ry(0.3), [-1.8, 0.0, 2.0])
    fb = mB.fit
    hand = fb["hand_centre"]
    table_x = (fb["edge_along_heading"], fb["edge_along_heading"] + 0.8)
    table_z = (float(hand[2]) - 0.6, float(hand[2]) + 0.6)
    table_top = fb["table_top"]
    rooms = {
        scene_a: sc.room_pieces((-2.5, 2.5), (-3.0, 3.0)),
        scene_b: sc.room_pieces((-2.5, 2.5), (-2.5, 2.5)) + sc.table_pieces(table_x, table_z, table_top),
    }
    vase_r, vase_h = 0.08, 0.35
    vase_loc = np.array([1.6, vase_r, 2.2])
    vase_rot = np.array([math.pi / 2, 0.6, 0.0])
    bottle_loc = np.array([table_x[0] + 0.45, table_top, table_z[0] + 0.9])
    bottle_rot = np.array([0.0, 1.1, 0.0])
    meshes_all = {"vase_01": sc.cylinder("vase_01", [0, 0, 0], vase_r, vase_h),
                  "bottle_01": sc.cylinder("bottle_01", [0, 0, 0], 0.035, 0.25, n=16)}
    objects = {"vase_01": {"segment": seg_a, "location": vase_loc, "rotation": vase_rot},
               "bottle_01": {"segment": seg_b, "location": bottle_loc, "rotation": bottle_rot}}

    # ---- frame arrays ----------------------------------------------------------------------------
    segs = [(seg_a, mA, 0), (seg_b, mB, 1), (seg_aug, mA, 0)]
    N = 3 * T
    cat = lambda key: np.concatenate([m.params[key] for _, m, _ in segs])  # noqa: E731
    joints = np.concatenate([m.joints[:, HUMAN_JOINT_IDS] for _, m, _ in segs]).astype(np.float32)
    seg_name = np.array(sum([[n] * T for n, _, _ in segs], []))
    frame_id = np.tile(np.arange(T, dtype=np.int64), 3)
    scene_flag = np.repeat(np.array([f for _, _, f in segs], dtype=np.int64), T)
    object_flag = np.full((N, NUM_CHAIRS), -1, dtype=np.int64)
    object_mat = np.full((N, 5, 4, 4), np.nan, dtype=np.float32)

    def stored(Tc: np.ndarray) -> np.ndarray:  # official row-vector form: points @ M[:3,:3] + M[:3,3]
        M = np.eye(4)
        M[:3, :3] = Tc[:3, :3].T
        M[:3, 3] = Tc[:3, 3]
        return M.astype(np.float32)

    for k, (name, _, _) in enumerate(segs):
        if name == seg_b:
            continue
        sl = slice(k * T, (k + 1) * T)
        object_flag[sl, STOOL] = 0
        object_flag[sl, AUG_CHAIR if name == seg_aug else USED_CHAIR] = 1
        object_mat[sl, 0] = stored(stool_T)
        object_mat[sl, 1] = stored(chair_T)
    action_label = np.zeros((N, 10), dtype=np.float32)
    r0, r1 = mB.phases["reach"][0], T
    action_label[T + r0:T + r1, 7] = 1.0 + np.linspace(0.0, 1.0, r1 - r0, dtype=np.float32)
    bad_frames = np.array([T + 5, 2 * T + 10], dtype=np.int64)
    arrays = {
        "human_pose": cat("body_pose"), "human_orient": cat("global_orient"), "human_transl": cat("transl"),
        "left_hand_pose": cat("left_hand_pose"), "right_hand_pose": cat("right_hand_pose"),
        "human_joints": joints, "seg_name": seg_name, "frame_id": frame_id,
        "scene_list": np.array(scene_list), "scene_flag": scene_flag, "object_list": np.array(object_list),
        "object_flag": object_flag, "object_mat": object_mat, "bad_frames": bad_frames,
        "action_label": action_label, "idx_start": np.array([0, T, 2 * T], dtype=np.int64),
        "betas": np.zeros((N, 10), dtype=np.float32),
    }
    for name, arr in arrays.items():
        _save_npy(out / f"{name}.npy", arr)
    flat = joints.reshape(N, -1)
    _save_obj_dict(out / "norm.npy", {"mean": flat.mean(0).astype(np.float32),
                                      "std": (flat.std(0) + 1e-6).astype(np.float32)})

    # ---- per-segment pickles, actions, object tracks ---------------------------------------------------
    j0 = bm.rest_joints()[0, 0].detach().cpu().numpy().astype(np.float64)
    sides = {seg_a: np.array([math.cos(walk_yaw_a), 0.0, -math.sin(walk_yaw_a)]),
             seg_b: np.array([0.0, 0.0, -1.0])}
    cameras = {}
    for name, m in ((seg_a, mA), (seg_b, mB)):
        p = m.params
        W = follow_camera_path(m.joints[:, 0].astype(np.float64), sides[name])
        cameras[name] = W
        oc, tc = (x.numpy() for x in move_body_to_camera(
            torch.as_tensor(p["global_orient"], dtype=torch.float64), torch.as_tensor(p["transl"], dtype=torch.float64),
            torch.as_tensor(W), torch.as_tensor(j0)))
        for in_cam in (False, True):
            d = {"betas": np.zeros((0,), np.float32)}
            for key in ("global_orient", "body_pose", "left_hand_pose", "right_hand_pose", "jaw_pose",
                        "expression", "transl"):
                d[key] = p[key].astype(np.float32).copy()
            if in_cam:
                d["global_orient"], d["transl"] = oc.astype(np.float32), tc.astype(np.float32)
            d["start_losses"], d["final_losses"], d["final_steps"] = _fake_losses(rng, T)
            d["gender"] = ""
            folder = "smplx_result_in_cam" if in_cam else "smplx_result"
            _write_pickle(out / folder / f"{name}_smplx_results.pkl", d)
    pa, pb = mA.phases, mB.phases
    atomic_write_text(out / "Actions" / f"{seg_a}.txt",
                      f"{pa['walk'][0]}\t{pa['walk'][1] - 1}\twalk towards the chair\n"
                      f"{pa['sit_down'][0]}\t{T - 1}\tsit down on the chair\n")
    atomic_write_text(out / "Actions" / f"{seg_b}.txt",
                      f"{pb['reach'][0]}\t{T - 1}\tput the right hand on the table next to the bottle\n")
    for obj, o in objects.items():
        _save_obj_dict(out / "Object_all" / "Object_pose" / f"{o['segment']}.npy",
                       {obj: {"location": np.tile(o["location"], (T, 1)).astype(np.float32),
                              "rotation": np.tile(o["rotation"], (T, 1)).astype(np.float32)}})
    timings["arrays"] = time.perf_counter() - t0 - sum(timings.values())

    # ---- meshes, grids, pictures -------------------------------------------------------------------
    import cv2

    for scene, pieces in rooms.items():
        v, f = sc.merge(pieces)
        write_obj(out / "Scene_mesh" / f"{scene}.obj", v, f)
        grid = sc.occupancy_from_boxes([p.box for p in pieces])
        _save_npy(out / "Scene" / f"{scene}.npy", grid)
        ok, png = cv2.imencode(".png", sc.occupancy_picture(grid))
        atomic_write_bytes(out / "Scene_occ_render" / f"{scene}.png", png.tobytes())
        atomic_write_text(out / "Recordings_blend" / scene / "README.txt",
                          f"Placeholder: {scene}.blend (Blender scene, z-up) is not written by the synthetic "
                          "release; Blender files cannot be produced without Blender.\n")
    chair_meshes = {}
    for k, name in enumerate(object_list):
        v, f = sc.merge(sc.chair_pieces(shapes[k]))
        chair_meshes[name] = (v, f)
        write_obj(out / "Object_chairs" / "Object_mesh" / f"{name}.obj", v, f)
        _save_npy(out / "Object_chairs" / "Object" / f"{name}.npy", sc.sample_surface(v, f, 1024, rng))
    for name, piece in meshes_all.items():
        write_obj(out / "Object_all" / "Object_mesh" / f"{name}.obj", *sc.merge([piece]))
    timings["meshes"] = time.perf_counter() - t0 - sum(timings.values())

    # ---- videos from the follow camera -----------------------------------------------------------
    def static_scene(scene, chairs, objs):
        pieces_c = []
        for p in rooms[scene]:
            kind = "floor" if p.name == "floor" else ("table" if p.name.startswith("table") else "wall")
            pieces_c.append((p, COLORS[kind]))
        for name, Tc, kind in chairs:
            v, f = chair_meshes[name]
            pieces_c.append((sc.transform(sc.Piece(name, v.astype(np.float64), f), Tc), COLORS[kind]))
        for name in objs:
            o = objects[name]
            Tc = _rigid(_euler_xyz(o["rotation"]), o["location"])
            pieces_c.append((sc.transform(meshes_all[name], Tc), COLORS["object"]))
        v, f = sc.merge([p for p, _ in pieces_c])
        c = _face_colors([(len(p.faces), col) for p, col in pieces_c])
        return v, f, c

    if video:
        jobs = [(seg_a, mA, static_scene(scene_a, [(object_list[USED_CHAIR], chair_T, "chair"),
                                                   (object_list[STOOL], stool_T, "stool")], ["vase_01"])),
                (seg_b, mB, static_scene(scene_b, [], ["bottle_01"]))]
        with tqdm(total=sum(m.num_frames for _, m, _ in jobs), desc="synth video frames", unit="frame",
                  disable=not progress) as bar:
            for name, m, (sv, sf, scol) in jobs:
                _render_video(out / "video_render" / f"{name}.pkl.mp4", sv, sf, scol, m.vertices, body_f,
                              cameras[name], bar)
    timings["video"] = time.perf_counter() - t0 - sum(timings.values())
    timings["total"] = time.perf_counter() - t0

    seg_info = []
    for k, (name, m, flag) in enumerate(segs):
        seg_info.append({"name": name, "base": name.split("_augment")[0], "start": k * T, "stop": (k + 1) * T,
                         "scene": scene_list[flag], "phases": dict(m.phases)})
    chairs = {
        object_list[USED_CHAIR]: {"transform": chair_T, "slot": 1, "segments": [seg_a], "shape": shapes[USED_CHAIR]},
        object_list[AUG_CHAIR]: {"transform": chair_T, "slot": 1, "segments": [seg_aug], "shape": shapes[AUG_CHAIR]},
        object_list[STOOL]: {"transform": stool_T, "slot": 0, "segments": [seg_a, seg_aug], "shape": shapes[STOOL]},
    }
    table = {"x": table_x, "z": table_z, "top": table_top, "scene": scene_b}
    return SynthRelease(out, seg_info, scene_list, object_list, chairs, table, objects, cameras, arrays, timings)

