"""Rewrite a rendered dataset of format version 1 into version 2 in place (``trumans-vision migrate``), and
add the SMPL fit to a render made without it (``migrate --smpl-fit``, :func:`add_smpl_fits`).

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

__all__ = ["migrate_to_v2", "add_smpl_fits", "MigrateSummary"]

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


def add_smpl_fits(root: str | Path, *, release: str | Path | None = None, model_path=None, device="cpu",
                  body_chunk: int = 16, progress: bool = True) -> MigrateSummary:
    """Add fitted SMPL rows (and, when the render has contact, SMPL contact) to every segment of the version 2
    rendered dataset ``root`` that lacks them: what ``render --smpl-fit`` writes, from the stored SMPL-X rows
    (:mod:`.smpl_fit`, the same chunks of ``body_chunk`` frames). Contact needs the scene: the release at
    ``release`` (default: the manifest's ``source_release``). ``model_path``: where the render's SMPL-X model
    is (its SMPL is looked for beside it); another SMPL-X model than the recorded one is refused. Resumable:
    a segment's ``meta.json`` gains ``smpl`` last, the manifest header gains ``smpl_fit`` when all have it."""
    import torch
    from tqdm import tqdm

    from trumans_vision._checks import UsageError
    from trumans_vision.body import shared_body_model
    from trumans_vision.body.provenance import describe_model, model_mismatch, model_record
    from trumans_vision.io.segment_arrays import SegmentArrays, write_smpl_arrays

    from .manifest import merge_manifest
    from .outputs import smpl_with_labels
    from .smpl_fit import SegmentSmplFit, smpl_fitter_for, smpl_record

    root = Path(root)
    man = read_manifest(root)
    if man is None:
        raise FileNotFoundError(f"{root / 'manifest.json'}: rendered dataset manifest not found")
    if int(man.get("format_version", 0)) != 2:
        raise DataError(f"{root / 'manifest.json'}: format version {man.get('format_version')}: migrate to 2 first")
    device = torch.device(device)
    body = shared_body_model("smplx", man.get("gender", "male"), model_path, device,
                             flat_hand_mean=bool(man.get("flat_hand_mean", True)))
    why = model_mismatch(man, model_record(body))
    if why is not None:
        raise UsageError(f"{root / 'manifest.json'}: rendered with the {describe_model(man)} body model, not "
                         f"{body.model_file} ({why}); pass --model-path of the render")
    fitter = smpl_fitter_for(body, device)
    record = smpl_record(fitter, body_chunk)
    if man.get("smpl_fit") not in (None, record):
        raise UsageError(f"{root / 'manifest.json'}: already fitted with other settings or another SMPL model "
                         f"({describe_model(man['smpl_fit'])}); nothing to add")
    contact = bool(man.get("contact"))
    rel = None
    if contact:
        from trumans_vision.release import TrumansRelease

        src = Path(release if release is not None else man.get("source_release", ""))
        if not (src / "seg_name.npy").is_file():
            raise FileNotFoundError(f"{src}: the release the dataset was rendered from is not there (SMPL contact "
                                    "needs its scenes); pass --release")
        rel = TrumansRelease(src, rotation=man.get("rotation", "official"))
        by_name = {g.name: g for g in rel.segments}
    clamp, threshold = float(man.get("contact_clamp", 0.1)), float(man.get("contact_threshold", 0.02))
    migrated, skipped, cache = [], [], {}
    for seg in tqdm(sorted(man.get("segments", {})), desc="smpl fit", unit="segment", disable=not progress):
        arrays = SegmentArrays(root / seg)
        if arrays.has_smpl:
            skipped.append(seg)
            continue
        rows = arrays.array("body").read()
        params = {k: rows[:, a:b] for k, (a, b) in sorted(arrays.meta["body_blocks"].items())}
        frames = arrays.array("frames").read()
        sc = None
        if contact:
            from .scene import load_segment_scene

            if seg not in by_name:
                raise DataError(f"{rel.root}: no segment {seg} in the release the dataset was rendered from")
            sc = load_segment_scene(rel, by_name[seg], frames, body.faces.cpu().numpy(), contact=True, cache=cache)

            def signed(k, v, sc=sc):
                return np.clip(sc.signed_distances(k, v.cpu().numpy(), clamp=clamp), -clamp, clamp)
        fit = SegmentSmplFit(fitter, len(frames), contact)
        for a in range(0, len(frames), int(body_chunk)):
            chunk = {k: torch.from_numpy(np.ascontiguousarray(v[a:a + body_chunk])) for k, v in params.items()}
            with torch.no_grad():
                verts = body(chunk).vertices
            fit.add(a, chunk, verts, signed if contact else None)
        write_smpl_arrays(root / seg, smpl_with_labels(fit.rows(man.get("gender", "male")), threshold))
        migrated.append(seg)
    header = {k: v for k, v in man.items() if k != "segments"}
    header["smpl_fit"] = record
    merge_manifest(root, header)
    return MigrateSummary(root, migrated, skipped, 0)
