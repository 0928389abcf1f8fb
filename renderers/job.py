"""The regeneration job: TRUMANS release -> rendered dataset (views, depth, segmentation, normals, contact).

This module is the loop (selection, sharding, preflight, resume); its settings (checked once) are
:class:`~.settings.RenderSettings`, the file writers are in :mod:`.outputs`, the manifest in :mod:`.manifest`,
the per-frame geometry in :mod:`.scene`.

Writes the versioned on-disk format of ARCHITECTURE.md ("Rendered dataset on disk")::

    <out>/manifest.json                 format + version, source release, views, modalities, contact
                                        threshold/clamp, every, image size, intrinsics, complete segments
    <out>/manifest.d/<seg>.json         one entry per complete segment (the manifest is their merge)
    <out>/<seg>/arrays/*.npy, meta.json format version 2 (trumans_vision.rendered_format.ROWS): one .npy per
                                        array, one frame's rows read alone: contact.labels (T, 1310) uint8
                                        bit-packed, contact.signed (T, 10475) float16 m clamped, body (T, D)
                                        float32 world frame, cam.<view>.world_to_cam (T, 4, 4), frame_ids,
                                        frames, and per view the annotations (.labels, view_labels):
                                        ann.<view>.global_orient / transl (camera frame), keypoints2d
                                        (T, 18, 3), box_seg / box_vertices (T, 4), visible_fraction (T,);
                                        meta.json: K / image size per view, pelvis_rest, gender, annotations;
                                        with ``smpl_fit`` also smpl.body (T, 85), smpl.pelvis_rest, smpl.fit_mm
                                        (T, 2) mm, smpl.contact.labels / .signed (6890 vertices; .smpl_fit)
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

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from trumans_vision._checks import DataError

from .manifest import check_header, job_header, merge_header_views, merge_manifest, read_manifest, write_segment_entry
from .outputs import remove_stale_temporaries, write_segment, write_view_files
from .settings import RenderSettings
from .work_split import balanced_shards, parse_shard, shard_from_env

__all__ = ["RenderSummary", "RenderSettings", "render_release", "parse_shard", "shard_from_env", "preflight"]


@dataclass
class RenderSummary:
    """What a run did: segments rendered / skipped, frames written, seconds, the output folder."""

    out: Path
    rendered: list[str]
    skipped: list[str]
    frames: int
    seconds: float


@dataclass
class RunContext:
    """What one run builds once and every segment reads: its settings, the open release, the output folder,
    the manifest header (per-view intrinsics / image sizes added as segments render), the body model (where
    it is, for the cameras) and its copy on the job's device (for posing), the body faces (F, 3) int64, the
    rest pelvis (3,) float64 m, the writer pool, the progress bar, the static-scene cache and, with
    ``smpl_fit``, the :class:`~trumans_vision.body.fit.SmplFitter` on the job's device."""

    settings: RenderSettings
    release: object
    out: Path
    header: dict
    body_model: object
    pose_model: object
    body_faces: np.ndarray
    pelvis: np.ndarray
    pool: object
    bar: object
    cache: dict = field(default_factory=dict)
    smpl_fitter: object | None = None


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


def render_release(release_root: str | Path, out: str | Path, *, settings: RenderSettings | None = None,
                   **keywords) -> RenderSummary:
    """Render ``views`` x ``modalities`` (+ contact) of a TRUMANS release into ``out``.

    Args:
        release_root: the ``Data_release/`` folder (official layout).
        out: output folder of the rendered dataset (created; resumable).
        settings: a :class:`~trumans_vision.renderers.settings.RenderSettings` (default: its defaults).
        **keywords: fields of :class:`~trumans_vision.renderers.settings.RenderSettings` (``views``,
            ``modalities``, ``contact``, ``threshold``, ``clamp``, ``every``, ``segments``, ``shard``,
            ``rotation``, ``scale``, ``body_model``, ``model_path``, ``flat_hand_mean``, ``appearance``,
            ``progress``, ``device``, ``compile``, ``writers``, ``body_chunk``); with ``settings`` they replace its
            fields.
            Checked there (UsageError, one line, naming the field).
    """
    import time

    from tqdm import tqdm

    from trumans_vision.io.writer_pool import WriterPool
    from trumans_vision.release import TrumansRelease

    t0 = time.perf_counter()
    if settings is None:
        settings = RenderSettings(**keywords)
    elif not isinstance(settings, RenderSettings):
        raise TypeError(f"settings: expected RenderSettings, got {type(settings).__name__}")
    elif keywords:
        settings = replace(settings, **keywords)
    s = settings
    out = Path(out)
    shard = s.resolved_shard()
    rel = TrumansRelease(release_root, rotation=s.rotation)
    selected = s.select(rel.segments)
    lengths = [len(range(g.start, g.stop, s.every)) for g in selected]
    mine = [selected[i] for i in balanced_shards(lengths, shard[1])[shard[0]]]
    body_model = s.body_model
    if body_model is None:
        from trumans_vision.body import BodyModel

        body_model = BodyModel("smplx", gender="male", model_path=s.model_path, flat_hand_mean=s.flat_hand_mean)
    pose_model = body_model                    # cameras use body_model where it is; posing runs on device
    if body_model.device != s.device:
        import copy

        pose_model = copy.deepcopy(body_model).to(s.device)
    fitter = None
    if s.smpl_fit:
        from .smpl_fit import smpl_fitter_for, smpl_record

        fitter = smpl_fitter_for(pose_model, s.device)
    header = job_header(release_root, s, body_model=body_model,
                        smpl_fit=None if fitter is None else smpl_record(fitter, s.body_chunk))
    check_header(out, header)
    done_dir = out / "manifest.d"
    todo, skipped = [], []
    for seg in mine:
        (skipped if (done_dir / f"{seg.name}.json").is_file() else todo).append(seg)
    plans = []
    for seg in todo:
        frames = np.arange(seg.start, seg.stop, s.every, dtype=np.int64)
        preflight(rel, seg, frames, "follow" in s.view_names and "rgb" in s.modalities)
        plans.append((seg, frames))
    written = 0
    total = sum(len(f) for _, f in plans)
    bar = tqdm(total=total, desc=f"render {shard[0]}/{shard[1]}", unit="frame", disable=not s.progress)
    rendered = []
    try:
        # about two frames of files in flight: enough to overlap encoding with the next frame, bounded memory
        with WriterPool(workers=s.writers, max_pending=2 * max(1, len(s.view_names) * len(s.modalities))) as pool:
            run = RunContext(s, rel, out, header, body_model, pose_model,
                             body_faces=body_model.faces.to(torch.int64).cpu().numpy(),
                             pelvis=body_model.rest_joints()[0, 0].detach().cpu().numpy().astype(np.float64),
                             pool=pool, bar=bar, smpl_fitter=fitter)
            for seg, frames in plans:
                written += _render_segment(run, seg, frames)
                rendered.append(seg.name)
    finally:
        bar.close()
    if not plans:
        old = read_manifest(out)
        if old is not None:
            header.setdefault("intrinsics", old.get("intrinsics", {}))
            header.setdefault("image_size", old.get("image_size", {}))
    merge_header_views(out, header)
    return RenderSummary(out, rendered, [g.name for g in skipped], written, time.perf_counter() - t0)


def _segment_views(run: RunContext, seg, frames, sc) -> dict:
    """The segment's cameras per view name, restricted to ``frames`` and scaled by ``settings.scale``; the
    orbit cameras take the scene mesh of ``sc`` (the job's cached :class:`~.scene.SegmentScene`) instead of
    reading it again."""
    from trumans_vision.cameras import cameras_for_views

    scale = run.settings.scale
    cams = cameras_for_views(run.release, seg, list(run.settings.view_specs), body_model=run.body_model,
                             scene_mesh=(sc.scene_vertices, sc.scene_faces))
    local = frames - seg.start
    views_k = {}
    given = run.settings.follow_intrinsics
    for name in run.settings.view_names:
        c = cams[name]
        K, size = np.asarray(c.K, np.float64), tuple(int(x) for x in c.image_size)
        if name == "follow" and given is not None:  # --intrinsics: measured (calibrate) or given
            K = np.array(given[0], np.float64)
        if scale != 1.0:
            K = K.copy()
            K[:2] *= scale
            size = (int(round(size[0] * scale)), int(round(size[1] * scale)))
        views_k[name] = type(c)(c.name, K, np.asarray(c.world_to_cam)[local], frames, size)
    return views_k


def _render_segment(run: RunContext, seg, frames) -> int:
    """Render one segment's frames, then (all its files written) its contact / body arrays and its
    ``manifest.d`` entry. Returns the number of frames rendered."""
    from .frames import SegmentRenderer
    from .labels import SegmentLabels
    from .scene import load_segment_scene

    s, rel, out, header, pool = run.settings, run.release, run.out, run.header, run.pool
    fids = np.asarray(rel.array("frame_id")[frames], dtype=np.int64)
    sc = load_segment_scene(rel, seg, frames, run.body_faces, contact=s.contact, cache=run.cache)
    views_k = _segment_views(run, seg, frames, sc)
    app = None
    if s.active_appearance is not None and "rgb" in s.modalities:
        from .appearance import SegmentAppearance

        app = SegmentAppearance.build(s.active_appearance, sc, run.body_model, run.cache)
    seg_dir = out / seg.name
    remove_stale_temporaries(seg_dir)
    header.setdefault("intrinsics", {})
    header.setdefault("image_size", {})
    write_view_files(seg_dir, views_k, frames, fids, sc.instances)
    for name, c in views_k.items():
        header["intrinsics"][name] = np.asarray(c.K, np.float64).tolist()
        header["image_size"][name] = [int(x) for x in c.image_size]
    params = rel.body_params(frames)
    video = rel.video(seg.name) if ("follow" in views_k and "rgb" in s.modalities) else None
    renderer = SegmentRenderer(sc, views_k, s.modalities, out, device=s.device, pool=pool, compiled=s.compile)
    labels = SegmentLabels(out, seg.name, views_k, s.modalities, params, run.pelvis, run.pose_model, sc.instances,
                           compiled=renderer.compiled)
    num_vertices, clamp, chunk = run.body_model.num_vertices, s.clamp, s.body_chunk
    signed_all = np.zeros((len(frames), num_vertices), np.float16)
    smpl = None
    if run.smpl_fitter is not None:
        from .smpl_fit import SegmentSmplFit

        smpl = SegmentSmplFit(run.smpl_fitter, len(frames), s.contact)

        def smpl_signed(k, v):
            return np.clip(renderer.signed_distances(k, v, clamp=clamp), -clamp, clamp)
    try:
        for a in range(0, len(frames), chunk):
            with torch.no_grad():
                verts = run.pose_model({k: torch.from_numpy(v[a:a + chunk]) for k, v in params.items()}).vertices
                for j in range(len(verts)):
                    k = a + j
                    rgb_video = (lambda v=video, f=int(fids[k]): v.read(f)) if video is not None else None
                    maps = renderer.render(k, int(fids[k]), verts[j], rgb_video,
                                           None if app is None else app.frame(sc, k))
                    for name in views_k:  # the annotation rows, from the maps just rendered (or their files)
                        labels.frame(k, int(fids[k]), name, **maps.get(name, {}))
                    if s.contact:
                        signed_all[k] = np.clip(renderer.signed_distances(k, verts[j], clamp=clamp), -clamp, clamp)
                    run.bar.update(1)
            if smpl is not None:
                smpl.add(a, {k: v[a:a + chunk] for k, v in params.items()}, verts, smpl_signed)
    finally:
        if video is not None:
            video.close()
    pool.flush()  # every frame file of the segment exists before its arrays and entry
    write_segment(seg_dir, views_k, params, frames, fids, signed=signed_all if s.contact else None,
                  threshold=s.threshold, clamp=clamp, num_vertices=num_vertices,
                  pelvis_rest=run.pelvis, gender=header["gender"],
                  smpl=None if smpl is None else smpl.rows(header["gender"]), labels=labels)
    write_segment_entry(out, seg, fids, s.view_names, appearance=None if app is None else app.record())
    merge_manifest(out, header)
    return len(frames)
