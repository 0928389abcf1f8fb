"""Rewrite a rendered dataset of format version 1 into version 2 in place (``trumans-vision migrate``).

Per segment, the v1 archives (``contact.npz``, ``body.npz``, ``<view>/cameras.npz``) become the v2
per-array files (:mod:`trumans_vision.io.segment_arrays`, ``arrays/meta.json`` written last); when every
segment has them, ``manifest.json`` is re-merged with ``format_version`` 2, and only then are the v1
archives deleted. Each step is atomic and a re-run continues where a killed run stopped: until the
manifest says 2 the folder still reads as version 1, afterwards as version 2. Frame files are untouched.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from trumans_vision._checks import DataError

from .manifest import read_manifest, write_json

__all__ = ["migrate_to_v2", "MigrateSummary"]

_BLOCKS = ("global_orient", "body_pose", "left_hand_pose", "right_hand_pose", "jaw_pose", "expression", "betas",
           "transl")


@dataclass
class MigrateSummary:
    """Segments rewritten now, found already rewritten, and v1 files removed."""

    out: Path
    migrated: list[str]
    skipped: list[str]
    removed: int


def _v1_files(seg_dir: Path, views) -> list[Path]:
    return [seg_dir / "contact.npz", seg_dir / "body.npz"] + [seg_dir / v / "cameras.npz" for v in views]


def _migrate_segment(seg_dir: Path, views, man: dict) -> None:
    from trumans_vision.io import safe_load_npz
    from trumans_vision.io.segment_arrays import write_segment_arrays

    b = safe_load_npz(seg_dir / "body.npz")
    cams = {}
    for v in views:
        c = safe_load_npz(seg_dir / v / "cameras.npz")
        cams[v] = (c["K"], c["world_to_cam"], [int(x) for x in c["image_size"]])
    kw = {}
    if man.get("contact"):  # threshold / clamp from the manifest (the archives hold them as float32)
        c = safe_load_npz(seg_dir / "contact.npz")
        kw = dict(labels=c["labels"], signed=c["signed"], num_vertices=int(c["num_vertices"]),
                  threshold=float(man["contact_threshold"]), clamp=float(man["contact_clamp"]))
    write_segment_arrays(seg_dir, frame_ids=b["frame_ids"], frames=b["frames"],
                         body={k: np.asarray(b[k], np.float32) for k in _BLOCKS if k in b},
                         pelvis_rest=np.asarray(b["pelvis_rest"], np.float64), cameras=cams,
                         gender=str(b.get("gender", np.array("male"))), **kw)


def migrate_to_v2(root: str | Path, *, progress: bool = True) -> MigrateSummary:
    """Rewrite the rendered dataset ``root`` (format version 1) as version 2, in place; resumable."""
    from tqdm import tqdm

    root = Path(root)
    man = read_manifest(root)
    if man is None:
        raise FileNotFoundError(f"{root / 'manifest.json'}: rendered dataset manifest not found")
    version = int(man.get("format_version", 0))
    if version not in (1, 2):
        raise DataError(f"{root / 'manifest.json'}: format version {version} cannot be migrated (expected 1)")
    views, segs = man["views"], sorted(man.get("segments", {}))
    migrated, skipped = [], []
    for seg in tqdm(segs, desc="migrate", unit="segment", disable=not progress):
        if (root / seg / "arrays" / "meta.json").is_file():
            skipped.append(seg)
            continue
        if version == 2:
            raise DataError(f"{root / seg}: no arrays/meta.json in a version 2 dataset")
        _migrate_segment(root / seg, views, man)
        migrated.append(seg)
    if version == 1:  # the manifest as it is (segments included), version 2, written atomically
        write_json(root / "manifest.json", dict(man, format_version=2))
    removed = 0
    for seg in segs:  # only after the manifest says 2
        for p in _v1_files(root / seg, views):
            if p.is_file():
                p.unlink()
                removed += 1
    return MigrateSummary(root, migrated, skipped, removed)
