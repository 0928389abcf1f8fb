"""What a TRUMANS release folder holds: present, missing and inconsistent pieces (``trumans-vision info``).

:func:`inspect_release` never raises for a broken release: every problem becomes one line in the report,
naming the file. Errors are pieces the reader or the regeneration job would fail on (a missing array or
scene file, length mismatches, non-finite chair transforms, unreadable pickles or videos); warnings are
known gaps of the real release (missing Actions, unused scenes without files, no betas.npy).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from trumans_vision._checks import DataError
from trumans_vision.io.npy_header import read_npy_header_file

from .conventions import FRAME_ARRAYS, GRID_SHAPE, NUM_CHAIR_NAMES, NUM_OBJECT_SLOTS, OTHER_ARRAYS
from .reader import TrumansRelease

__all__ = ["ReleaseReport", "inspect_release"]


@dataclass
class ReleaseReport:
    """present / missing / errors / warnings: lists of one-line strings; ``counts`` summary numbers."""

    root: Path
    present: list[str] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.errors

    def lines(self) -> list[str]:
        c = self.counts
        out = [f"release {self.root}: {c.get('frames', 0)} frames, {c.get('segments', 0)} segments "
               f"({c.get('augmented', 0)} augmented), {c.get('scenes', 0)} scenes, "
               f"{c.get('bad_frames', 0)} bad frames"]
        out += [f"present: {p}" for p in self.present]
        out += [f"missing: {m}" for m in self.missing]
        out += [f"error: {e}" for e in self.errors]
        out += [f"warning: {w}" for w in self.warnings]
        out.append(f"{len(self.errors)} error(s), {len(self.warnings)} warning(s)")
        return out


def _header_problem(path: Path, e: Exception) -> str:
    """One report line for a header that could not be read (DataError already names the file)."""
    return str(e) if isinstance(e, DataError) else f"{path}: not readable ({e})"


def _count(rep: ReleaseReport, what: str, items: list[str], limit: int = 5) -> str:
    more = f" (+{len(items) - limit} more)" if len(items) > limit else ""
    return f"{what}: {', '.join(items[:limit])}{more}"


def inspect_release(root: str | Path, *, deep: bool = False, quick: bool = False) -> ReleaseReport:
    """Check a release folder.

    Default: headers of every array, every scene/chair file's presence, every per-segment pickle loaded
    and every video opened (frame count, size, last needed frame decoded). ``quick=True`` only checks that
    per-segment files exist; ``deep=True`` also decodes every video frame (slow, exact counts).
    """
    root = Path(root)
    rep = ReleaseReport(root)
    if not root.is_dir():
        rep.errors.append(f"{root}: not a folder")
        return rep
    rel = TrumansRelease(root)

    # ---- top-level arrays: presence, shapes, truncation --------------------------------------------
    lengths: dict[str, int] = {}
    ok_arrays: set[str] = set()
    for name in list(FRAME_ARRAYS) + list(OTHER_ARRAYS):
        p = root / f"{name}.npy"
        if not p.is_file():
            rep.missing.append(f"{p.name}")
            rep.errors.append(f"{p}: missing")
            continue
        try:
            h = read_npy_header_file(p)
        except (DataError, OSError) as e:  # report, never raise
            rep.errors.append(_header_problem(p, e))
            continue
        shape = h.shape
        if not h.dtype.hasobject:
            need = h.data_offset + h.data_bytes
            if p.stat().st_size < need:
                rep.errors.append(f"{p}: truncated ({p.stat().st_size} of {need} bytes)")
                continue
        if name in FRAME_ARRAYS:
            want = FRAME_ARRAYS[name]
            if len(shape) < 1 or tuple(shape[1:]) != want:
                rep.errors.append(f"{p}: expected shape (N{''.join(', ' + str(w) for w in want)}), got {shape}")
                continue
            lengths[name] = shape[0]
        ok_arrays.add(name)
    rep.present.append(f"{len(ok_arrays)} of {len(FRAME_ARRAYS) + len(OTHER_ARRAYS)} top-level arrays")
    if not (root / "betas.npy").is_file():
        rep.warnings.append(f"{root / 'betas.npy'}: absent (optional; zero betas are used)")
    if lengths:
        n = lengths.get("seg_name", max(lengths.values()))
        bad = [f"{k} {v}" for k, v in lengths.items() if v != n]
        if bad:
            rep.errors.append(_count(rep, f"{root}: frame arrays disagree with seg_name.npy ({n} frames)", bad))
        rep.counts["frames"] = int(n)
    if not {"seg_name", "scene_flag", "scene_list"} <= ok_arrays or any(v != rep.counts.get("frames")
                                                                       for v in lengths.values()):
        return rep

    # ---- segments and scenes ------------------------------------------------------------------------
    try:
        segs = rel.segments
    except (DataError, OSError, ValueError) as e:
        rep.errors.append(str(e).splitlines()[0])
        return rep
    names = [s.name for s in segs]
    rep.counts["segments"] = len(segs)
    rep.counts["augmented"] = sum(s.is_augmented for s in segs)
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        rep.errors.append(_count(rep, f"{root / 'seg_name.npy'}: segment names in more than one run", dup))
    flags = np.asarray(rel.array("scene_flag"))
    for s in segs:
        if len(np.unique(flags[s.start:s.stop])) > 1:
            rep.errors.append(f"{root / 'scene_flag.npy'}: segment {s.name} spans several scenes")
    used = set(np.unique(flags).tolist())
    rep.counts["scenes"] = len(rel.scene_list)
    out_of_range = sorted(f for f in used if not 0 <= f < len(rel.scene_list))
    if out_of_range:
        rep.errors.append(f"{root / 'scene_flag.npy'}: flags {out_of_range[:5]} outside scene_list "
                          f"({len(rel.scene_list)} entries)")
    for i, scene in enumerate(rel.scene_list):
        for folder, ext, what in (("Scene", ".npy", "occupancy grid"), ("Scene_mesh", ".obj", "scene mesh")):
            p = root / folder / f"{scene}{ext}"
            if not p.is_file():
                rep.missing.append(f"{folder}/{scene}{ext}")
                (rep.errors if i in used else rep.warnings).append(
                    f"{p}: {what} missing for scene_list[{i}]" + ("" if i in used else " (no frame uses it)"))
            elif folder == "Scene":
                try:
                    shape = read_npy_header_file(p).shape
                    if shape != GRID_SHAPE:
                        rep.errors.append(f"{p}: expected occupancy shape {GRID_SHAPE}, got {shape}")
                except (DataError, OSError) as e:
                    rep.errors.append(_header_problem(p, e))
    rep.present.append(f"{len(rel.scene_list)} scenes in scene_list")

    # ---- chairs ---------------------------------------------------------------------------------
    if {"object_list", "object_flag", "object_mat"} <= ok_arrays:
        olist = rel.object_list
        if len(olist) != NUM_CHAIR_NAMES:
            rep.warnings.append(f"{root / 'object_list.npy'}: {len(olist)} names (expected {NUM_CHAIR_NAMES})")
        of = np.asarray(rel.array("object_flag"))
        if of.max(initial=-1) >= NUM_OBJECT_SLOTS:
            rep.errors.append(f"{root / 'object_flag.npy'}: slot {int(of.max())} >= {NUM_OBJECT_SLOTS}")
        used_cols = np.flatnonzero((of >= 0).any(axis=0))
        for c in range(min(len(olist), of.shape[1])):
            for folder, ext in (("Object", ".npy"), ("Object_mesh", ".obj")):
                p = root / "Object_chairs" / folder / f"{olist[c]}{ext}"
                if not p.is_file():
                    rep.missing.append(f"Object_chairs/{folder}/{olist[c]}{ext}")
                    (rep.errors if c in used_cols else rep.warnings).append(f"{p}: chair file missing")
        try:
            bad = rel.nonfinite_chairs()
        except (DataError, IndexError, ValueError) as e:
            rep.errors.append(str(e).splitlines()[0])
            bad = np.zeros((0, 2), np.int64)
        if len(bad):
            rep.errors.append(f"{root / 'object_mat.npy'}: {len(bad)} non-finite transform(s) of present chairs, "
                              f"first at frame {int(bad[0, 0])} slot {int(bad[0, 1])}")
    if "bad_frames" in ok_arrays:
        bf = rel.bad_frames
        rep.counts["bad_frames"] = len(bf)
        if len(bf) and (bf.min() < 0 or bf.max() >= rep.counts["frames"]):
            rep.errors.append(f"{root / 'bad_frames.npy'}: indices outside [0, {rep.counts['frames']})")
    if "action_label" in ok_arrays:
        al = np.asarray(rel.array("action_label"))
        odd = ~((al == 0) | ((al >= 1) & (al <= 2)))
        if odd.any():
            rep.warnings.append(f"{root / 'action_label.npy'}: {int(odd.sum())} values outside 0 or [1, 2]")

    # ---- per-segment files ----------------------------------------------------------------------
    fid = np.asarray(rel.array("frame_id")) if "frame_id" in ok_arrays else None
    miss_actions, miss_pose = [], []
    for s in segs:
        need = int(fid[s.start:s.stop].max()) + 1 if fid is not None and s.num_frames else s.num_frames
        if not s.is_augmented:
            for in_cam in (False, True):
                p = rel.pickle_path(s.name, in_cam=in_cam)
                if not p.is_file():
                    rep.missing.append(str(p.relative_to(root)))
                    rep.errors.append(f"{p}: missing")
                    continue
                if quick:
                    continue
                try:
                    d = rel.smplx_result(s.name, in_cam=in_cam)
                    if len(d["global_orient"]) < need:
                        rep.errors.append(f"{p}: {len(d['global_orient'])} frames, segment needs {need}")
                except (DataError, OSError, ValueError) as e:
                    rep.errors.append(str(e).splitlines()[0])
            p = rel.path("Object_all", "Object_pose", f"{s.name}.npy")
            if not p.is_file():
                miss_pose.append(s.name)
        p = rel.video_path(s.name)
        if not p.is_file():
            rep.missing.append(str(p.relative_to(root)))
            rep.errors.append(f"{p}: video missing")
        elif not quick and (not s.is_augmented or p.name.startswith(s.name)):
            try:
                with rel.video(s.name) as vr:
                    n = vr.count_frames() if deep else vr.reported_frame_count
                    w, h = vr.size
                    if n < need:
                        rep.errors.append(f"{p}: {n} frames, segment needs {need} (truncated?)")
                    if not deep:
                        vr.read(max(need - 1, 0))
                    if (w, h) != (648, 484):
                        rep.warnings.append(f"{p}: {w}x{h} (expected 648x484)")
            except (DataError, OSError) as e:
                rep.errors.append(str(e).splitlines()[0])
        if not rel.has_actions(s.name) and not s.is_augmented:
            miss_actions.append(s.name)
    if miss_actions:
        rep.missing.append(_count(rep, "Actions", [f"{n}.txt" for n in miss_actions]))
        rep.warnings.append(_count(rep, f"{root / 'Actions'}: no action file for {len(miss_actions)} segment(s)",
                                   miss_actions))
    if miss_pose:
        rep.warnings.append(_count(rep, f"{root / 'Object_all' / 'Object_pose'}: no object tracks for "
                                        f"{len(miss_pose)} segment(s)", miss_pose))
    nseg = sum(not s.is_augmented for s in segs)
    rep.present.append(f"{nseg - len(miss_actions)} of {nseg} original segments with Actions")
    for folder, pattern in (("smplx_result", "*_smplx_results.pkl"), ("smplx_result_in_cam", "*_smplx_results.pkl"),
                            ("video_render", "*.pkl.mp4"), ("Object_all/Object_pose", "*.npy"),
                            ("Object_all/Object_mesh", "*.obj"), ("Scene_occ_render", "*")):
        d = root / folder
        n = sum(1 for _ in d.glob(pattern)) if d.is_dir() else 0
        rep.present.append(f"{folder}/: {n} file(s)")
    if (root / "Recordings_blend").is_dir():
        rep.present.append("Recordings_blend/")
    return rep
