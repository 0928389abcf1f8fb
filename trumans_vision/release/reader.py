"""The reader of the public TRUMANS release as it lies on disk (``Data_release/``), read without Blender.

Facts and conventions: ``docs/FORMATS.md``. Metres, 30 fps, y-up world. Frame arrays
are memory-mapped (numeric) or loaded (str/object, through the restricted unpickler); per-segment files
open lazily on request, so a :class:`TrumansRelease` is cheap to build and safe to hand to DataLoader
workers (no open handles are created in ``__init__`` and none survive pickling).

Expected folder tree::

    Data_release/
      human_pose.npy (N,63)  human_orient.npy (N,3)  human_transl.npy (N,3)
      left_hand_pose.npy (N,45)  right_hand_pose.npy (N,45)  human_joints.npy (N,24,3)
      seg_name.npy (N,) str  frame_id.npy (N,) int  scene_list.npy (S,) str  scene_flag.npy (N,) int
      object_list.npy (35,) str  object_flag.npy (N,35) int  object_mat.npy (N,5,4,4)
      bad_frames.npy  action_label.npy (N,10)  idx_start.npy  norm.npy (pickled dict)  [betas.npy]
      smplx_result/<seg>_smplx_results.pkl  smplx_result_in_cam/<seg>_smplx_results.pkl
      Actions/<seg>.txt  video_render/<seg>.pkl.mp4
      Scene/<scene>.npy (300,100,400)  Scene_mesh/<scene>.obj  Scene_occ_render/
      Object_chairs/Object/<name>.npy (P,3)  Object_chairs/Object_mesh/<name>.obj
      Object_all/Object_mesh/<name>.obj  Object_all/Object_pose/<seg>.npy
      Recordings_blend/<scene>/<scene>.blend

Example::

    rel = TrumansRelease("Data_release")
    seg = rel.segments[0]                      # Segment(name, base, start, stop, scene)
    v, f = rel.scene_mesh(seg.scene)           # (V,3) float32, (F,3) int64, world y-up
    chairs = rel.chairs(seg.start)             # [ChairPose(name, slot, transform (4,4) column form)]
    rgb = rel.video(seg.name).read(0)          # (484, 648, 3) uint8 RGB
"""


from __future__ import annotations

import logging
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from trumans_vision._checks import DataError, check_choice
from trumans_vision.io.video import VideoReader

from .conventions import (
    FRAME_ARRAYS,
    GRID_SHAPE,
    NUM_OBJECT_SLOTS,
    ROTATION_CONVENTIONS,
    base_name,
    chair_matrix_to_column,
    points_to_voxels,
)
from .files import check_frame_rows, load_npy, load_object_pose, load_smplx_result, str_list
from .objects import ChairPose, ObjectTrack, PosedObject, apply_transform, segment_object_poses

__all__ = ["Segment", "Action", "TrumansRelease"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Segment:
    """A contiguous run of equal ``seg_name``: global frames ``[start, stop)`` in scene ``scene``."""

    name: str
    base: str
    start: int
    stop: int
    scene: str

    @property
    def num_frames(self) -> int:
        return self.stop - self.start

    @property
    def is_augmented(self) -> bool:
        return self.name != self.base

    @property
    def frames(self) -> range:
        return range(self.start, self.stop)


@dataclass(frozen=True)
class Action:
    """One line of ``Actions/<seg>.txt``: frames ``start..end`` local to the segment, free text."""

    start: int
    end: int
    text: str


class TrumansRelease:
    """Reader of the official TRUMANS release layout (see the module docstring for the tree).

    Args:
        root: the ``Data_release/`` folder.
        rotation: reading of the chair transforms in object_mat, one of ``ROTATION_CONVENTIONS``
            (``"official"``: row vectors ``points @ M[:3,:3] + M[:3,3]``; ``"column"``: ``R @ p + t``).
        flat_hand_mean: how hand poses are read by :meth:`body_model` (relative to the flat hand when
            True, to the mean hand when False; the release does not say which).

    Frame arrays are reached as ``rel.array(name)`` (or attributes ``rel.human_pose`` ...), indexed by
    the global frame index. Errors for missing or truncated pieces are one line naming the file.
    """

    def __init__(self, root: str | Path, *, rotation: str = "official", flat_hand_mean: bool = True):
        check_choice("rotation", rotation, ROTATION_CONVENTIONS)
        self.root = Path(root)
        if not self.root.is_dir():
            raise FileNotFoundError(f"{self.root}: TRUMANS release folder not found")
        self.rotation = rotation
        self.flat_hand_mean = bool(flat_hand_mean)
        self._arrays: dict[str, np.ndarray] = {}

    # ---- pickling for DataLoader workers: drop memory maps and caches --------------------------
    def __getstate__(self):
        return {"root": self.root, "rotation": self.rotation, "flat_hand_mean": self.flat_hand_mean}

    def __setstate__(self, state):
        self.root = state["root"]
        self.rotation = state["rotation"]
        self.flat_hand_mean = state.get("flat_hand_mean", True)
        self._arrays = {}

    def body_model(self, device: str = "cpu"):
        """The body model the release is posed with: MALE SMPL-X (mannequin without licensed files),
        10 zero betas, full axis-angle hands, ``flat_hand_mean`` as given. Built once per process."""
        from trumans_vision.body import BodyModel

        key = ("_body_model", device)
        cache = self.__dict__.setdefault("_bm_cache", {})
        if key not in cache:
            cache[key] = BodyModel("smplx", gender="male", device=device, flat_hand_mean=self.flat_hand_mean)
        return cache[key]

    def __repr__(self) -> str:
        try:
            n, s = len(self), len(self.segments)
            return (f"TrumansRelease(root='{self.root}', frames={n}, segments={s}, rotation='{self.rotation}', "
                    f"flat_hand_mean={self.flat_hand_mean})")
        except (OSError, ValueError):
            return f"TrumansRelease(root='{self.root}', rotation='{self.rotation}')"

    # ---- arrays ---------------------------------------------------------------------------------
    def path(self, *parts: str) -> Path:
        return self.root.joinpath(*parts)

    def array(self, name: str) -> np.ndarray:
        """A top-level array by file stem (``human_pose`` ...); numeric frame arrays are memory-mapped."""
        if name not in self._arrays:
            path = self.path(f"{name}.npy")
            arr = load_npy(path, mmap=name in FRAME_ARRAYS or name == "betas")
            if name in FRAME_ARRAYS:
                check_frame_rows(arr, path, FRAME_ARRAYS[name])
            self._arrays[name] = arr
        return self._arrays[name]

    def __getattr__(self, name: str):
        if name.startswith("_") or name not in FRAME_ARRAYS:
            raise AttributeError(name)
        return self.array(name)

    def __len__(self) -> int:
        return int(self.array("seg_name").shape[0])

    @cached_property
    def seg_names(self) -> np.ndarray:
        """(N,) str segment name per frame."""
        return np.asarray(self.array("seg_name")).astype(str)

    @cached_property
    def scene_list(self) -> list[str]:
        """Scene names in the stored order (NOT sorted: scene_flag indexes this list)."""
        return str_list(self.array("scene_list"))

    @cached_property
    def object_list(self) -> list[str]:
        """The 35 sittable-object names, in the stored order (object_flag columns)."""
        names = str_list(self.array("object_list"))
        return names

    @cached_property
    def bad_frames(self) -> np.ndarray:
        """(K,) int64 sorted global frame indices with broken motion capture."""
        return np.unique(np.asarray(self.array("bad_frames")).astype(np.int64).reshape(-1))

    def is_bad(self, frames) -> np.ndarray:
        """Bool mask over ``frames`` (global indices): listed in bad_frames.npy."""
        return np.isin(np.asarray(frames, dtype=np.int64), self.bad_frames)

    @cached_property
    def norm(self) -> dict:
        """norm.npy: the motion-synthesis normalisation dict (a pickled dict inside a 0-d object array)."""
        x = self.array("norm")
        return x.item() if isinstance(x, np.ndarray) and x.dtype.hasobject and x.ndim == 0 else x

    # ---- segments and scenes --------------------------------------------------------------------
    @cached_property
    def segments(self) -> list[Segment]:
        """Contiguous runs of equal seg_name, in frame order."""
        names = self.seg_names
        if len(names) == 0:
            return []
        starts = np.concatenate([[0], np.flatnonzero(names[1:] != names[:-1]) + 1])
        stops = np.concatenate([starts[1:], [len(names)]])
        flags = np.asarray(self.array("scene_flag"))
        return [Segment(str(names[a]), base_name(names[a]), int(a), int(b), self.scene_name_of(int(flags[a])))
                for a, b in zip(starts, stops)]

    @cached_property
    def _segment_index(self) -> dict[str, Segment]:
        out: dict[str, Segment] = {}
        for s in self.segments:
            out.setdefault(s.name, s)
        return out

    def segment(self, name: str) -> Segment:
        """The segment called ``name`` (first run if a name repeats); KeyError lists a few valid names."""
        try:
            return self._segment_index[name]
        except KeyError:
            some = ", ".join(list(self._segment_index)[:5])
            raise KeyError(f"segment {name!r} not in {self.path('seg_name.npy')} (e.g. {some})") from None

    @cached_property
    def _starts(self) -> np.ndarray:
        return np.array([s.start for s in self.segments], dtype=np.int64)

    def segment_of(self, frame: int) -> Segment:
        """The segment holding global frame ``frame``."""
        i = int(np.searchsorted(self._starts, frame, side="right")) - 1
        if frame < 0 or frame >= len(self) or i < 0:
            raise IndexError(f"frame {frame} out of range [0, {len(self)})")
        return self.segments[i]

    def scene_name_of(self, flag: int) -> str:
        """scene_list[flag], with a one-line error naming scene_list.npy when out of range."""
        if not 0 <= flag < len(self.scene_list):
            raise DataError(f"{self.path('scene_flag.npy')}: scene flag {flag} outside scene_list "
                            f"({len(self.scene_list)} entries)")
        return self.scene_list[flag]

    def scene_of_frame(self, frame: int) -> str:
        """Scene name of global frame ``frame`` via scene_list[scene_flag[frame]]."""
        return self.scene_name_of(int(self.array("scene_flag")[frame]))

    def scene_mesh(self, scene: str) -> tuple[np.ndarray, np.ndarray]:
        """Scene_mesh/<scene>.obj -> vertices (V, 3) float32 m (world, y-up), faces (F, 3) int64."""
        return self._mesh(self.path("Scene_mesh", f"{scene}.obj"), "scene mesh")

    def occupancy(self, scene: str) -> np.ndarray:
        """Scene/<scene>.npy -> (300, 100, 400) bool occupancy over x [-3,3], y [0,2], z [-4,4], 2 cm voxels."""
        path = self.path("Scene", f"{scene}.npy")
        if not path.is_file():
            raise FileNotFoundError(f"{path}: scene occupancy grid not found")
        g = load_npy(path, mmap=True)
        if tuple(g.shape) != GRID_SHAPE:
            raise DataError(f"{path}: expected occupancy shape {GRID_SHAPE}, got {g.shape}")
        return np.asarray(g).astype(bool)

    def occupied(self, scene: str, points) -> np.ndarray:
        """Occupancy at world points (..., 3) -> bool (...,); False outside the grid."""
        g = self.occupancy(scene)
        idx, inb = points_to_voxels(points)
        out = np.zeros(inb.shape, dtype=bool)
        i = idx[inb]
        out[inb] = g[i[:, 0], i[:, 1], i[:, 2]]
        return out

    # ---- objects ----------------------------------------------------------------------------------
    def _mesh(self, path: Path, what: str) -> tuple[np.ndarray, np.ndarray]:
        from trumans_vision.io import read_mesh

        m = read_mesh(path, what)
        return m.vertices, m.faces

    def chair_mesh(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Object_chairs/Object_mesh/<name>.obj in object coordinates: (V, 3) float32, (F, 3) int64."""
        return self._mesh(self.path("Object_chairs", "Object_mesh", f"{name}.obj"), "chair mesh")

    def chair_points(self, name: str) -> np.ndarray:
        """Object_chairs/Object/<name>.npy -> (P, 3) float32 point set in object coordinates."""
        path = self.path("Object_chairs", "Object", f"{name}.npy")
        p = np.asarray(load_npy(path, mmap=False), dtype=np.float32)
        if p.ndim != 2 or p.shape[1] != 3:
            raise DataError(f"{path}: expected chair points (P, 3), got {p.shape}")
        return p

    def object_mesh(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Object_all/Object_mesh/<name>.obj in object coordinates."""
        return self._mesh(self.path("Object_all", "Object_mesh", f"{name}.obj"), "object mesh")

    def chairs(self, frame: int, *, strict: bool = False) -> list[ChairPose]:
        """Chairs present in global frame ``frame`` (object_flag >= 0 is the slot into object_mat).

        A present chair whose stored matrix is not finite is returned with ``finite=False`` and logged;
        ``strict=True`` raises a one-line DataError naming object_mat.npy instead.
        """
        flags = np.asarray(self.array("object_flag")[frame])
        mats = np.asarray(self.array("object_mat")[frame], dtype=np.float64)
        out = []
        for idx in np.flatnonzero(flags >= 0):
            slot = int(flags[idx])
            if slot >= NUM_OBJECT_SLOTS:
                raise DataError(f"{self.path('object_flag.npy')}: frame {frame} object {idx} has slot {slot} "
                                f"(object_mat has {NUM_OBJECT_SLOTS})")
            M = mats[slot]
            finite = bool(np.isfinite(M).all())
            if not finite:
                msg = (f"{self.path('object_mat.npy')}: non-finite transform at frame {frame} slot {slot} "
                       f"({self.object_list[idx]})")
                if strict:
                    raise DataError(msg)
                log.warning(msg)
            T = chair_matrix_to_column(M, self.rotation) if finite else np.full((4, 4), np.nan)
            out.append(ChairPose(self.object_list[idx], int(idx), slot, M.copy(), T, finite))
        return out

    def nonfinite_chairs(self) -> np.ndarray:
        """(K, 2) int64 (frame, slot) pairs where a present chair's object_mat entry is not finite."""
        flags = np.asarray(self.array("object_flag"))
        mats = self.array("object_mat")
        rows = []
        chunk = 200_000
        for a in range(0, len(flags), chunk):
            f = flags[a:a + chunk]
            bad = ~np.isfinite(np.asarray(mats[a:a + chunk])).all(axis=(2, 3))  # (n, 5)
            fr, col = np.nonzero(f >= 0)
            slots = f[fr, col]
            ok = (slots >= 0) & (slots < NUM_OBJECT_SLOTS)
            fr, slots = fr[ok], slots[ok]
            hit = bad[fr, slots]
            rows.append(np.stack([fr[hit] + a, slots[hit]], axis=1))
        return np.unique(np.concatenate(rows), axis=0) if rows else np.zeros((0, 2), np.int64)

    def object_tracks(self, segment: str) -> dict[str, ObjectTrack]:
        """Object_all/Object_pose/<seg>.npy -> name -> ObjectTrack (location (T,3), xyz Euler (T,3) rad).

        Tracks exist for original segments only; an augmented name raises a KeyError naming its base.
        """
        if base_name(segment) != segment:
            raise KeyError(f"object tracks exist only for original segments; use {base_name(segment)!r} "
                           f"for {segment!r}")
        path = self.path("Object_all", "Object_pose", f"{segment}.npy")
        return {name: ObjectTrack(name, loc, rot) for name, (loc, rot) in load_object_pose(path).items()}

    def posed_objects(self, frame: int, *, chairs: bool = True, tracks: bool = True) -> list[PosedObject]:
        """Every object placed in global frame ``frame``, sorted by name (:func:`segment_object_poses`, the
        one posing path the renderers use too): present chairs and the Object_pose tracks of the frame's
        segment (an augmented copy uses its base's). Meshes are read once per name and cached."""
        out: list[PosedObject] = []
        for o in segment_object_poses(self, self.segment_of(frame), [frame], chairs=chairs, tracks=tracks):
            if o.present[0]:
                v, f = self._cached_mesh(o.kind, o.name)
                out.append(PosedObject(o.name, o.kind, o.poses[0], apply_transform(o.poses[0], v), f))
        return out

    def _cached_mesh(self, kind: str, name: str):
        cache = self.__dict__.setdefault("_mesh_cache", {})
        if (kind, name) not in cache:
            cache[(kind, name)] = self.chair_mesh(name) if kind == "chair" else self.object_mesh(name)
        return cache[(kind, name)]

    def cached_object_tracks(self, seg: str) -> dict[str, ObjectTrack]:
        """:meth:`object_tracks` of ``seg``, read once per reader (the posing path asks for them per frame)."""
        cache = self.__dict__.setdefault("_track_cache", {})
        if seg not in cache:
            cache[seg] = self.object_tracks(seg)
        return cache[seg]

    # ---- actions ------------------------------------------------------------------------------------
    def actions_path(self, segment: str) -> Path:
        return self.path("Actions", f"{base_name(segment)}.txt")

    def has_actions(self, segment: str) -> bool:
        return self.actions_path(segment).is_file()

    def actions(self, segment: str) -> list[Action]:
        """Actions/<base>.txt lines ``start<TAB>end<TAB>text`` (frames local to the segment); [] if no file."""
        path = self.actions_path(segment)
        if not path.is_file():
            return []
        out = []
        for lineno, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            if not line.strip():
                continue
            parts = line.rstrip("\n").split("\t", 2)
            try:
                a, b = int(float(parts[0])), int(float(parts[1]))
            except (ValueError, IndexError):
                raise DataError(f"{path}:{lineno}: expected 'start<TAB>end<TAB>text', got {line[:60]!r}") from None
            out.append(Action(a, b, parts[2].strip() if len(parts) > 2 else ""))
        return out

    def action_labels(self, frames) -> np.ndarray:
        """(len(frames), 10) float32 action channels (0 or 1 + progress); see ACTION_CHANNELS."""
        return np.asarray(self.array("action_label")[np.asarray(frames)], dtype=np.float32)

    # ---- per-segment pickles ---------------------------------------------------------------------
    def pickle_path(self, segment: str, *, in_cam: bool = False) -> Path:
        """smplx_result[_in_cam]/<seg>_smplx_results.pkl; an augmented name falls back to its base's file."""
        folder = "smplx_result_in_cam" if in_cam else "smplx_result"
        p = self.path(folder, f"{segment}_smplx_results.pkl")
        if not p.is_file() and base_name(segment) != segment:
            p = self.path(folder, f"{base_name(segment)}_smplx_results.pkl")
        return p

    def smplx_result(self, segment: str, *, in_cam: bool = False) -> dict[str, np.ndarray]:
        """The per-segment SMPL-X fit (world frame, or the video camera frame with ``in_cam=True``); see
        :func:`load_smplx_result`."""
        return load_smplx_result(self.pickle_path(segment, in_cam=in_cam))

    def body_params(self, frames) -> dict[str, np.ndarray]:
        """SMPL-X world-frame parameters for global ``frames`` from the frame arrays (float32, smplx names).

        ``jaw_pose`` and ``expression`` are not in the frame arrays: they are zero. ``betas`` are 10 zeros
        (the official code poses every frame with zero betas on the MALE model).
        """
        fr = np.asarray(frames, dtype=np.int64)
        n = len(fr)
        g = lambda k: np.asarray(self.array(k)[fr], dtype=np.float32)  # noqa: E731
        return {
            "global_orient": g("human_orient"), "body_pose": g("human_pose"), "transl": g("human_transl"),
            "left_hand_pose": g("left_hand_pose"), "right_hand_pose": g("right_hand_pose"),
            "jaw_pose": np.zeros((n, 3), np.float32), "expression": np.zeros((n, 10), np.float32),
            "betas": np.zeros((n, 10), np.float32),
        }

    # ---- video ----------------------------------------------------------------------------------
    def video_path(self, segment: str) -> Path:
        """video_render/<seg>.pkl.mp4 (an augmented name falls back to its base's video)."""
        p = self.path("video_render", f"{segment}.pkl.mp4")
        if not p.is_file() and base_name(segment) != segment:
            p = self.path("video_render", f"{base_name(segment)}.pkl.mp4")
        return p

    def video(self, segment: str) -> VideoReader:
        """A lazily opened :class:`VideoReader` of the segment's video (index by frame_id)."""
        p = self.video_path(segment)
        if not p.is_file():
            raise FileNotFoundError(f"{p}: video not found")
        return VideoReader(p)

    # ---- cameras ---------------------------------------------------------------------------------
    def video_cameras(self, segment: str, *, pelvis_rest=None, K=None):
        """The video camera per frame of ``segment`` (see :func:`trumans_vision.cameras.follow_cameras`)."""
        from trumans_vision.cameras import follow_cameras

        return follow_cameras(self, segment, pelvis_rest=pelvis_rest, K=K)
