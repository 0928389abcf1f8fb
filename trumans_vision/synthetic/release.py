"""A small synthetic TRUMANS release (like torchvision's FakeData, but files on disk) in the exact official
layout (``docs/FORMATS.md``).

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
Writers: :mod:`.arrays` (frame arrays), :mod:`.pickles` (SMPL-X fits, Actions, Object_pose),
:mod:`.meshes` (scene/chair/object meshes, grids), :mod:`.video` (the follow-camera videos); motion and
shapes in :mod:`.motion` and :mod:`.shapes`. This module orchestrates them.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from trumans_vision._checks import DataError, UsageError

from . import shapes as sc
from .arrays import write_frame_arrays
from .layout import AUG_CHAIR, AUGMENT_SUFFIX, DEFAULT_FRAMES, K_VIDEO, SEGMENT_NAMES, STOOL, USED_CHAIR
from .meshes import chair_shapes, rigid, ry, static_scene, write_meshes
from .motion import walk_and_sit, walk_and_touch
from .pickles import follow_camera_path, write_actions, write_object_tracks, write_smplx_pickles
from .video import render_video

__all__ = ["SynthRelease", "synth_release", "follow_camera_path", "DEFAULT_FRAMES", "SEGMENT_NAMES"]


@dataclass
class SynthRelease:
    """What :func:`synth_release` wrote: ``root``, per-segment facts (name, base, start, stop, scene,
    phases), scene names in stored order, chair placements (column-form 4x4 world transforms), the table
    box, object tracks, the follow cameras (world_to_cam (T, 4, 4) per original segment), the top-level
    arrays as written, timings (seconds) and the videos' intrinsics."""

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
    video_K: np.ndarray = field(default_factory=lambda: K_VIDEO.copy())
    """(3, 3) intrinsics the videos were rendered with (the truth a calibration should find)."""


def _uuid(rng: np.random.Generator, first: str) -> str:
    h = "".join(rng.choice(list("0123456789abcdef"), size=32))
    h = first + h[1:]
    return f"{h[:8]}-{h[8:12]}-{h[12:16]}-{h[16:20]}-{h[20:]}"


def synth_release(out: str | Path, *, frames: int = DEFAULT_FRAMES, seed: int = 0, video: bool = True,
                  overwrite: bool = False, progress: bool = False, threads: int | None = 1,
                  video_K=None, video_distractors: bool = False) -> SynthRelease:
    """Write the synthetic release into ``out`` and return what was written.

    Args:
        out: target folder. It is built beside ``out`` and moved into place when complete; an existing
            non-empty ``out`` is kept (FileExistsError) unless ``overwrite``.
        frames: frames per segment (>= 30); three segments are written (A, B, A_augment1).
        seed: picks scene names, start positions and the unused chair shapes.
        video: render the two ``.pkl.mp4`` videos (the slowest step).
        progress: show a tqdm bar over the videos.
        threads: torch intra-op threads while synthesising (restored afterwards; None leaves the setting).
        video_K: (3, 3) intrinsics of the video camera (default :data:`.layout.K_VIDEO`, the 76-degree
            guess); the pickles and meshes do not depend on it. For testing ``trumans-vision calibrate``.
        video_distractors: paint a checker floor and wall posters into the videos only (texture edges that
            no mesh has, :mod:`.distractors`).
    With both at their defaults the release's bytes are those of earlier versions.
    The rasterizer runs many small ops, for which one thread is fastest on a shared machine (measured on
    the 2-core box under load: 0.2 s per 648x484 frame with 1 thread, 2-3 s with 2).
    """
    import torch

    video_K = _video_intrinsics(video_K)
    old = torch.get_num_threads()
    if threads is not None:
        torch.set_num_threads(int(threads))
    try:
        return _synth_atomic(Path(out), frames=frames, seed=seed, video=video, overwrite=overwrite,
                             progress=progress, video_K=video_K, video_distractors=bool(video_distractors))
    finally:
        torch.set_num_threads(old)


def _video_intrinsics(K) -> np.ndarray | None:
    """``video_K`` checked (:func:`trumans_vision.intrinsics.check_K`): None, or a (3, 3) pinhole K."""
    if K is None:
        return None
    from trumans_vision.intrinsics import check_K

    try:
        return check_K(K, "video_K")
    except DataError as e:
        raise UsageError(str(e)) from None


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


def _synth(out: str | Path, *, frames: int, seed: int, video: bool, progress: bool, video_K=None,
           video_distractors: bool = False) -> SynthRelease:
    """The body of :func:`synth_release` (threads already set)."""
    from tqdm import tqdm

    from trumans_vision.body import BodyModel, body_part_vertices

    if frames < 30:
        raise UsageError(f"frames: expected at least 30 frames per segment, got {frames}")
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
    shapes = chair_shapes(rng, fa["seat_height"], fa["seat_depth"], fa["back_thickness"])
    object_list = [f"chair_{k:02d}" for k in range(20)] + [f"chair_{k:02d}(augment_1)" for k in range(15)]
    chair_T = rigid(ry(fa["yaw"]), [fa["seat_centre_xz"][0], 0.0, fa["seat_centre_xz"][1]])
    stool_T = rigid(ry(0.3), [-1.8, 0.0, 2.0])
    fb = mB.fit
    hand = fb["hand_centre"]
    table_x = (fb["edge_along_heading"], fb["edge_along_heading"] + 0.8)
    table_z = (float(hand[2]) - 0.6, float(hand[2]) + 0.6)
    table_top = fb["table_top"]
    bounds = {scene_a: ((-2.5, 2.5), (-3.0, 3.0)), scene_b: ((-2.5, 2.5), (-2.5, 2.5))}
    rooms = {
        scene_a: sc.room_pieces(*bounds[scene_a]),
        scene_b: sc.room_pieces(*bounds[scene_b]) + sc.table_pieces(table_x, table_z, table_top),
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

    # ---- frame arrays, pickles, actions, object tracks ------------------------------------------------
    segs = [(seg_a, mA, 0), (seg_b, mB, 1), (seg_aug, mA, 0)]
    arrays = write_frame_arrays(out, segs, T, scene_list, object_list, chair_T, stool_T, mB.phases["reach"][0])
    j0 = bm.rest_joints()[0, 0].detach().cpu().numpy().astype(np.float64)
    sides = {seg_a: np.array([math.cos(walk_yaw_a), 0.0, -math.sin(walk_yaw_a)]),
             seg_b: np.array([0.0, 0.0, -1.0])}
    cameras = write_smplx_pickles(out, rng, [(seg_a, mA, sides[seg_a]), (seg_b, mB, sides[seg_b])], j0, T)
    write_actions(out, seg_a, mA.phases, seg_b, mB.phases, T)
    write_object_tracks(out, objects, T)
    timings["arrays"] = time.perf_counter() - t0 - sum(timings.values())

    # ---- meshes, grids, pictures -------------------------------------------------------------------
    chair_meshes = write_meshes(out, rng, rooms, object_list, shapes, meshes_all)
    timings["meshes"] = time.perf_counter() - t0 - sum(timings.values())

    # ---- videos from the follow camera -----------------------------------------------------------
    if video:
        from .distractors import Distractors

        chairs_a = [(object_list[USED_CHAIR], chair_T, "chair"), (object_list[STOOL], stool_T, "stool")]
        d = video_distractors
        jobs = [(seg_a, mA, scene_a, static_scene(rooms[scene_a], chairs_a, ["vase_01"], chair_meshes, objects,
                                                  meshes_all, kinds=d)),
                (seg_b, mB, scene_b, static_scene(rooms[scene_b], [], ["bottle_01"], chair_meshes, objects,
                                                  meshes_all, kinds=d))]
        with tqdm(total=sum(m.num_frames for _, m, _, _ in jobs), desc="synth video frames", unit="frame",
                  disable=not progress) as bar:
            for name, m, scene, (sv, sf, scol, *kinds) in jobs:
                paint = Distractors.for_room(*bounds[scene]) if d else None
                render_video(out / "video_render" / f"{name}.pkl.mp4", sv, sf, scol, m.vertices, body_f,
                             cameras[name], bar, K=video_K, distractors=paint, static_kinds=kinds[0] if d else None)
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
    return SynthRelease(out, seg_info, scene_list, object_list, chairs, table, objects, cameras, arrays, timings,
                        K_VIDEO.copy() if video_K is None else np.array(video_K, np.float64))

