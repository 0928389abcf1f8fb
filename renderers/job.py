"""The regeneration job: TRUMANS release -> rendered dataset (views, depth, segmentation, normals, contact).

This module is the loop (selection, sharding, preflight, resume); the file writers are in
:mod:`.outputs`, the manifest in :mod:`.manifest`, the per-frame geometry in :mod:`.scene`.

Writes the versioned on-disk format of ARCHITECTURE.md ("Rendered dataset on disk")::

    <out>/manifest.json                 format + version, source release, views, modalities, contact
                                        threshold/clamp, every, image size, intrinsics, complete segments
    <out>/manifest.d/<seg>.json         one entry per complete segment (the manifest is their merge)
    <out>/<seg>/arrays/*.npy, meta.json format version 2 (trumans_vision.io.segment_arrays): one .npy per
                                        array, one frame's rows read alone: contact.labels (T, 1310) uint8
                                        bit-packed, contact.signed (T, 10475) float16 m clamped, body (T, D)
                                        float32 world frame, cam.<view>.world_to_cam (T, 4, 4), frame_ids,
                                        frames; meta.json: K / image size per view, pelvis_rest, gender
    <out>/<seg>/<view>/instances.json   instance id -> {"name", "class"}
    <out>/<seg>/<view>/rgb/<frame_id:06d>.jpg     follow: the video frame; other views: Lambert-shaded (flat
                                                  colours, or textures / palettes / room light: .appearance)
    <out>/<seg>/<view>/depth/<frame_id:06d>.exr   float32 metres along camera z, 0 = none
    <out>/<seg>/<view>/seg/<frame_id:06d>.png     uint16 instance ids, 0 = background
    <out>/<seg>/<view>/normal/<frame_id:06d>.exr  float16 (H, W, 3) camera-frame unit normals, 0 = none

Every file is written through :func:`trumans_vision.io.atomic_write` (temporary name, then rename), so a
file that exists is complete. A segment is complete when its ``manifest.d`` entry exists; a re-run skips
complete segments and, inside an incomplete one, re-renders only the frames whose files are missing
(outputs are deterministic, so the result is byte-identical to an uninterrupted run). A run whose
settings differ from an existing output's manifest stops before writing anything.

Sharding (:mod:`.work_split`): the selected segments are dealt by frame counts (longest first, each to the
shard with the fewest frames; deterministic, disjoint), shard ``(i, N)`` from ``shard=``, torchrun's
``RANK``/``WORLD_SIZE`` or Slurm's task ids. Shards write disjoint segment folders and their own
``manifest.d`` entries; ``manifest.json`` is re-merged from all entries under an exclusive file lock, so
concurrent shards never lose each other's entries.

Speed (:mod:`.frames`): static scene state cached per segment, the body posed for chunks of frames, one
pixel-normal pass per view, contact on the job's device; JPEG / EXR / PNG encoding and fsync run on a
small writer pool (:class:`~trumans_vision.io.writer_pool.WriterPool`, bounded queue) that overlaps the
next frame's compute. The pool is flushed before a segment's ``manifest.d`` entry is written, and the
first write error stops the job (files are atomic, so none is partial). ``device="cuda"``: body posing,
rasterization, shading and contact on the GPU, only encoding on the CPU.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from trumans_vision._checks import DataError, UsageError, check_choice
from trumans_vision.contact.sdf import DEFAULT_CLAMP, DEFAULT_THRESHOLD

from .manifest import check_header, job_header, merge_header_views, merge_manifest, read_manifest, write_segment_entry
from .outputs import MODALITIES, remove_stale_temporaries, write_segment, write_view_files
from .work_split import balanced_shards, parse_shard, shard_from_env

__all__ = ["RenderSummary", "render_release", "parse_shard", "shard_from_env", "preflight"]


@dataclass
class RenderSummary:
    """What a run did: segments rendered / skipped, frames written, seconds, the output folder."""

    out: Path
    rendered: list[str]
    skipped: list[str]
    frames: int
    seconds: float


def preflight(release, seg, frames, views_needing_video: bool) -> None:
    """Fail early (one line) on bad input, before anything of the segment is written."""
    scene_obj = release.path("Scene_mesh", f"{seg.scene}.obj")
    if not scene_obj.is_file():
        raise FileNotFoundError(f"{scene_obj}: scene mesh not found")
    if views_needing_video:
        fid = np.asarray(release.array("frame_id")[frames], dtype=np.int64)
        vid = release.video(seg.name)
        try:
            need = int(fid.max())
            rep = vid.reported_frame_count
            if rep and rep <= need:
                raise DataError(f"{vid.path}: video has {rep} frames, segment {seg.name} needs frame {need}")
            vid.read(need)  # decodes up to the last needed frame: catches truncated files
        finally:
            vid.close()
    body = release.body_params(frames)
    for k, v in body.items():
        if not np.isfinite(v).all():
            raise DataError(f"{release.root}: non-finite {k} in segment {seg.name}")
    for fr in frames:
        release.chairs(int(fr), strict=True)


def render_release(release_root: str | Path, out: str | Path, *, views: str = "follow,ego,orbit:4",
                   modalities: Sequence[str] = ("rgb", "depth", "seg"), contact: bool = True,
                   threshold: float = DEFAULT_THRESHOLD, clamp: float = DEFAULT_CLAMP, every: int = 1,
                   segments: Sequence[str] | None = None, shard: tuple[int, int] | None = None,
                   rotation: str = "official", scale: float = 1.0, body_model=None, model_path=None,
                   flat_hand_mean: bool = True, appearance=None, progress: bool = True,
                   device: str | torch.device = "cpu", writers: int = 2, body_chunk: int = 16) -> RenderSummary:
    """Render ``views`` x ``modalities`` (+ contact) of a TRUMANS release into ``out``.

    Args:
        release_root: the ``Data_release/`` folder (official layout).
        out: output folder of the rendered dataset (created; resumable).
        views: comma list of ``follow``, ``ego``, ``orbit:N``, ``file:PATH``.
        modalities: subset of :data:`MODALITIES`.
        contact: also write the contact arrays (labels = signed distance < ``threshold``; distances
            clamped to [-clamp, clamp] m, float16).
        every: render every K-th frame of each segment (local index 0, K, 2K, ...).
        segments: segment names to render (default all, in release order).
        shard: (i, N): render shard i of N of the selection, dealt by frame counts (default: RANK/WORLD_SIZE,
            else Slurm's SLURM_PROCID/SLURM_NTASKS and array task ids, see :mod:`.work_split`).
        rotation: chair-matrix reading passed to TrumansRelease.
        scale: image scale for every view (K scaled, image size rounded; the follow video frame is
            resized with area averaging), e.g. 0.25 for quick previews and tests.
        body_model: a ``trumans_vision.body.BodyModel`` (default MALE SMPL-X, as the official code,
            from ``model_path`` and with ``flat_hand_mean``); it poses the body, gives the follow and
            ego cameras their rest joints, and is recorded in the manifest.
        model_path: SMPL-X model file or folder for the default body model (else
            ``$TRUMANS_VISION_BODY_MODELS``, else the mannequins).
        flat_hand_mean: read the released hand poses relative to the flat hand (True, the official
            Blender add-on and the data; see docs/DESIGN.md) or to the model's mean hand (False).
        appearance: a :class:`~trumans_vision.renderers.appearance.AppearanceOptions` (textured scenes,
            body palette / texture, room light) for the RGB of the non-follow views; None or the defaults
            render flat Lambert colours as before. Recorded in the manifest (header and per segment).
        device: where body posing, rasterization, shading and contact run (``"cpu"``, ``"cuda"``, ...).
        writers: writer threads for encoding + fsync (0: write inline).
        body_chunk: frames posed per body-model call.
    """
    import time

    from tqdm import tqdm

    from trumans_vision.cameras import parse_views
    from trumans_vision.io.writer_pool import WriterPool
    from trumans_vision.release import TrumansRelease

    t0 = time.perf_counter()
    out = Path(out)
    modalities = tuple(dict.fromkeys(modalities))
    for m in modalities:
        check_choice("modalities", m, MODALITIES)
    if not modalities and not contact:
        raise UsageError("modalities: nothing to render (no modality and no contact)")
    if int(every) < 1:
        raise UsageError(f"every: expected a positive frame step, got {every}")
    if not 0 < clamp:
        raise UsageError(f"clamp: expected a positive distance in metres, got {clamp}")
    if not -clamp < threshold < clamp:
        raise UsageError(f"threshold: expected a value inside (-{clamp}, {clamp}) m (the stored clamp), "
                         f"got {threshold}")
    if not 0 < scale <= 4:
        raise UsageError(f"scale: expected a factor in (0, 4], got {scale}")
    view_specs = parse_views(views)
    view_names = [n for v in view_specs for n in v.names]
    shard = shard_from_env() if shard is None else shard
    rel = TrumansRelease(release_root, rotation=rotation)
    all_segs = rel.segments
    if segments:
        known = {s.name: s for s in all_segs}
        for name in segments:
            if name not in known:
                raise UsageError(f"segments: unknown segment {name!r}; the release has {len(known)} "
                                 f"(e.g. {', '.join(list(known)[:3])})")
        wanted = set(segments)
        all_segs = [s for s in all_segs if s.name in wanted]
    device = torch.device(device)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise UsageError(f"device: {device} asked but torch sees no CUDA device")
    lengths = [len(range(s.start, s.stop, int(every))) for s in all_segs]
    mine = [all_segs[i] for i in balanced_shards(lengths, shard[1])[shard[0]]]
    if body_model is None:
        from trumans_vision.body import BodyModel

        body_model = BodyModel("smplx", gender="male", model_path=model_path, flat_hand_mean=flat_hand_mean)
    pose_model = body_model                    # cameras use body_model where it is; posing runs on device
    if body_model.device != device:
        import copy

        pose_model = copy.deepcopy(body_model).to(device)
    pelvis = body_model.rest_joints()[0, 0].detach().cpu().numpy().astype(np.float64)
    header = job_header(release_root, rotation=rotation, view_names=view_names, view_spec=views,
                        modalities=modalities, contact=contact, threshold=threshold, clamp=clamp, every=every,
                        scale=scale, body_model=body_model)
    if appearance is not None and not appearance.is_default:
        header["appearance"] = appearance.header()
    else:
        appearance = None
    check_header(out, header)
    done_dir = out / "manifest.d"
    todo, skipped = [], []
    for seg in mine:
        (skipped if (done_dir / f"{seg.name}.json").is_file() else todo).append(seg)
    plans = []
    for seg in todo:
        frames = np.arange(seg.start, seg.stop, int(every), dtype=np.int64)
        preflight(rel, seg, frames, "follow" in view_names and "rgb" in modalities)
        plans.append((seg, frames))
    faces_t = body_model.faces.to(torch.int64)
    body_faces = faces_t.cpu().numpy()
    written = 0
    cache: dict = {}
    total = sum(len(f) for _, f in plans)
    bar = tqdm(total=total, desc=f"render {shard[0]}/{shard[1]}", unit="frame", disable=not progress)
    rendered = []
    try:
        # about two frames of files in flight: enough to overlap encoding with the next frame, bounded memory
        with WriterPool(workers=writers, max_pending=2 * max(1, len(view_names) * len(modalities))) as pool:
            for seg, frames in plans:
                written += _render_segment(rel, seg, frames, out, header, view_specs, view_names, modalities,
                                           contact, threshold, clamp, scale, body_model, pose_model, body_faces,
                                           pelvis, cache, pool, device, body_chunk, bar, appearance)
                rendered.append(seg.name)
    finally:
        bar.close()
    if not plans:
        old = read_manifest(out)
        if old is not None:
            header.setdefault("intrinsics", old.get("intrinsics", {}))
            header.setdefault("image_size", old.get("image_size", {}))
    merge_header_views(out, header)
    return RenderSummary(out, rendered, [s.name for s in skipped], written, time.perf_counter() - t0)


def _render_segment(rel, seg, frames, out, header, view_specs, view_names, modalities, contact, threshold, clamp,
                    scale, body_model, pose_model, body_faces, pelvis, cache, pool, device, body_chunk,
                    bar, appearance=None) -> int:
    """Render one segment's frames, then (all its files written) its contact / body arrays and its
    ``manifest.d`` entry. Returns the number of frames rendered."""
    from trumans_vision.cameras import cameras_for_views

    from .frames import SegmentRenderer
    from .scene import load_segment_scene

    fids = np.asarray(rel.array("frame_id")[frames], dtype=np.int64)
    cams = cameras_for_views(rel, seg, view_specs, body_model=body_model)
    local = frames - seg.start
    views_k = {}
    for name in view_names:
        c = cams[name]
        K, size = np.asarray(c.K, np.float64), tuple(int(x) for x in c.image_size)
        if scale != 1.0:
            K = K.copy()
            K[:2] *= scale
            size = (int(round(size[0] * scale)), int(round(size[1] * scale)))
        views_k[name] = type(c)(c.name, K, np.asarray(c.world_to_cam)[local], frames, size)
    sc = load_segment_scene(rel, seg, frames, body_faces, contact=contact, cache=cache)
    app = None
    if appearance is not None and "rgb" in modalities:
        from .appearance import SegmentAppearance

        app = SegmentAppearance.build(appearance, sc, body_model, cache)
    seg_dir = out / seg.name
    remove_stale_temporaries(seg_dir)
    header.setdefault("intrinsics", {})
    header.setdefault("image_size", {})
    write_view_files(seg_dir, views_k, frames, fids, sc.instances)
    for name, c in views_k.items():
        header["intrinsics"][name] = np.asarray(c.K, np.float64).tolist()
        header["image_size"][name] = [int(x) for x in c.image_size]
    params = rel.body_params(frames)
    video = rel.video(seg.name) if ("follow" in views_k and "rgb" in modalities) else None
    renderer = SegmentRenderer(sc, views_k, modalities, out, device=device, pool=pool)
    signed_all = np.zeros((len(frames), body_model.num_vertices), np.float16)
    try:
        for a in range(0, len(frames), body_chunk):
            with torch.no_grad():
                verts = pose_model({k: torch.from_numpy(v[a:a + body_chunk]) for k, v in params.items()}).vertices
                for j in range(len(verts)):
                    k = a + j
                    rgb_video = (lambda v=video, f=int(fids[k]): v.read(f)) if video is not None else None
                    renderer.render(k, int(fids[k]), verts[j], rgb_video,
                                    None if app is None else app.frame(sc, k))
                    if contact:
                        signed_all[k] = np.clip(renderer.signed_distances(k, verts[j], clamp=clamp), -clamp, clamp)
                    bar.update(1)
    finally:
        if video is not None:
            video.close()
    pool.flush()  # every frame file of the segment exists before its arrays and entry
    write_segment(seg_dir, views_k, params, frames, fids, signed=signed_all if contact else None,
                  threshold=threshold, clamp=clamp, num_vertices=body_model.num_vertices,
                  pelvis_rest=pelvis, gender=header["gender"])
    write_segment_entry(out, seg, fids, view_names, appearance=None if app is None else app.record())
    merge_manifest(out, header)
    return len(frames)
