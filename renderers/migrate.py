"""Bring a rendered dataset up to the current format in place (``trumans-vision migrate``), resumably.

1. Format version 1 -> 2: per segment, the v1 archives (``contact.npz``, ``body.npz``,
   ``<view>/cameras.npz``) become the v2 per-array files (:mod:`trumans_vision.io.segment_arrays`,
   ``arrays/meta.json`` written last); when every segment has them, ``manifest.json`` is re-merged with
   ``format_version`` 2, and only then are the v1 archives deleted. Until the manifest says 2 the folder
   still reads as version 1, afterwards as version 2.
2. Per-view annotation rows (``ann.<view>.*``, :mod:`.labels`): per segment without them, computed from
   its arrays and frame files exactly as the job computes them while rendering (the body posed in each
   view with the manifest's body model, the rendered depth and segmentation read back), added beside the
   other rows, ``meta.json`` rewritten last; when every segment has them, ``manifest.json`` gets
   ``annotations``. On the CPU the folder is then byte-identical to a fresh render of the same settings.

3. With ``--smpl-fit`` (:func:`add_smpl_fits`, issue 22): the SMPL fit added to a render made without it.

Each step is atomic and a re-run continues where a killed run stopped. Frame files are untouched.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from trumans_vision._checks import DataError, UsageError
from trumans_vision.rendered_format import ANNOTATIONS_VERSION, SMPLX_BLOCKS

from .manifest import read_manifest, write_json

__all__ = ["migrate", "migrate_to_v2", "add_annotations", "add_smpl_fits", "MigrateSummary"]


@dataclass
class MigrateSummary:
    """Segments rewritten now (v1 -> v2), found already rewritten, v1 files removed, segments given their
    annotation rows now."""

    out: Path
    migrated: list[str]
    skipped: list[str]
    removed: int
    annotated: list[str] = field(default_factory=list)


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
                         body={k: np.asarray(b[k], np.float32) for k in SMPLX_BLOCKS if k in b},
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


def _annotate_segment(root: Path, seg: str, man: dict, body_model) -> None:
    from trumans_vision.cameras import Cameras
    from trumans_vision.io.segment_arrays import SegmentArrays, add_segment_rows

    from .labels import SegmentLabels, annotation_record

    a = SegmentArrays(root / seg)
    m = a.meta
    frames = a.array("frames").read()
    views = {v: Cameras(v, np.asarray(m["K"][v], np.float64), a.array(f"cam.{v}.world_to_cam").read(), frames,
                        tuple(int(x) for x in m["image_size"][v])) for v in man["views"]}
    full = a.array("body").read()
    body = {k: full[:, i:j] for k, (i, j) in m["body_blocks"].items()}
    p = root / seg / man["views"][0] / "instances.json"
    if not p.is_file():
        raise FileNotFoundError(f"{p}: instance table not found")
    import json

    labels = SegmentLabels(root, seg, views, man["modalities"], body, m["pelvis_rest"], body_model,
                           json.loads(p.read_text()))
    fids = a.array("frame_ids").read()
    for k, fid in enumerate(fids):
        for v in views:
            labels.frame(k, int(fid), v)
    add_segment_rows(root / seg, labels.arrays(), {"annotations": annotation_record(man["modalities"])})


def _body_model_of(man: dict, root: Path, model_path):
    """The SMPL-X model the frames were rendered with (the manifest's record; UsageError, one line, when
    ``model_path`` resolves to another file)."""
    from trumans_vision.body import BodyModel, resolve_model_file
    from trumans_vision.body.provenance import describe_model, file_sha256

    gender = man.get("gender", "male")
    path, _ = resolve_model_file("smplx", gender, model_path)
    want = man.get("body_model_sha256")
    if want is not None and file_sha256(path) != want:
        raise UsageError(f"{root / 'manifest.json'}: rendered with the {describe_model(man)} body model, {path} is "
                         "another file; pass --model-path with the model the frames were rendered with")
    return BodyModel("smplx", gender=gender, model_path=model_path, flat_hand_mean=bool(man.get("flat_hand_mean",
                                                                                                 True)))


def add_annotations(root: str | Path, *, model_path=None, progress: bool = True) -> list[str]:
    """Step 2 of the module docstring on a version 2 folder; returns the segments annotated now."""
    from tqdm import tqdm

    root = Path(root)
    man = read_manifest(root)
    if man is None:
        raise FileNotFoundError(f"{root / 'manifest.json'}: rendered dataset manifest not found")
    if man.get("annotations") == ANNOTATIONS_VERSION:
        return []
    bm = None
    done = []
    for seg in tqdm(sorted(man.get("segments", {})), desc="annotate", unit="segment", disable=not progress):
        from trumans_vision.io.segment_arrays import SegmentArrays

        if "annotations" in SegmentArrays(root / seg).meta:
            continue
        bm = bm or _body_model_of(man, root, model_path)
        _annotate_segment(root, seg, man, bm)
        done.append(seg)
    write_json(root / "manifest.json", dict(man, annotations=ANNOTATIONS_VERSION))  # last: the folder is current
    return done


def migrate(root: str | Path, *, model_path=None, progress: bool = True) -> MigrateSummary:
    """Both steps of the module docstring (format 1 -> 2, then the annotation rows); resumable."""
    s = migrate_to_v2(root, progress=progress)
    s.annotated = add_annotations(root, model_path=model_path, progress=progress)
    return s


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
