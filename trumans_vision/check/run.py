"""The checker's driver: score every sample, draw its pictures, rank the frames, write the report."""

from __future__ import annotations

import heapq
import json
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
import torch

from trumans_vision.calibrate.edges import dilate

from . import scores as S
from .bodies import COCO18_FROM_BODY, BodyCache, body_views, pose_body, render_depth
from .results import FrameResult, Report

__all__ = ["FrameResult", "Report", "run_check", "check_sample"]


def _human_ids(instances_json: str) -> tuple[list[int], list[dict]]:
    from .overlays import instance_colour

    try:
        table = json.loads(instances_json or "{}")
    except json.JSONDecodeError:
        table = {}
    ids, legend = [], []
    for k, v in sorted(table.items(), key=lambda kv: int(kv[0]) if str(kv[0]).lstrip("-").isdigit() else 0):
        try:
            i = int(k)
        except ValueError:
            continue
        v = v if isinstance(v, dict) else {"name": str(v), "class": ""}
        legend.append({"id": i, "name": str(v.get("name", "")), "class": str(v.get("class", "")),
                       "colour": "#{:02x}{:02x}{:02x}".format(*instance_colour(i))})
        if str(v.get("class", "")).lower() in ("human", "person"):
            ids.append(i)
    return ids, legend


def _finite(sample) -> bool:
    parts = [sample.get("K"), sample.get("world_to_cam")]
    body = sample.get("body") or {}
    parts += [v for k, v in body.items() if k not in ("body_model", "gender")]
    for p in parts:
        if p is None:
            continue
        if not bool(torch.isfinite(torch.as_tensor(p, dtype=torch.float64)).all()):
            return False
    return True


def _flag(x) -> bool:
    return bool(torch.as_tensor(x).item()) if x is not None else False


def check_sample(sample: dict, key: str, cache: BodyCache, *, out_dir: Path | None = None,
                 bad_frames: Callable[[dict], bool] | None = None, floor: str | None = "auto",
                 pictures: bool = True, max_size: int | None = 720, video_scenes=None
                 ) -> tuple[FrameResult, np.ndarray | None, tuple | None]:
    """Score one sample (and draw its pictures under ``out_dir/frames`` when ``pictures``).

    Images larger than ``max_size`` pixels on the long side are checked at that size (K scaled).
    A sample with a ``damaged`` entry (a frame whose files did not read, from
    :func:`trumans_vision.check.sources.damaged_sample`) gets only the ``integrity`` score 0.
    Returns the :class:`FrameResult` (without the colour score, which needs the whole set), the
    frame's colour features (6,) for :func:`trumans_vision.check.scores.colour_scores` (None when the
    sample breaks the schema: then only ``schema``, ``finite`` and ``bad_frame`` are scored), and what
    :func:`draw_contact_views` needs later (or None): the posed body and its contact labels.
    """
    from trumans_vision.sample import validate_sample

    meta = sample.get("meta", {}) or {}
    res = FrameResult(key=key, dataset=str(meta.get("dataset", "")), sequence=str(meta.get("sequence", "")),
                      frame=int(meta.get("frame", -1)), view=str(meta.get("view", "")))
    res.scores["integrity"] = 0.0 if "damaged" in sample else 1.0  # see sources.damaged_sample
    if "damaged" in sample:
        res.notes.append(f"integrity: {sample['damaged']}")
        return res, None, None
    try:
        validate_sample(sample)
        res.scores["schema"] = 1.0
    except ValueError as e:
        res.scores["schema"] = 0.0
        res.notes.append(f"schema: {e}")
    finite = _finite(sample)
    res.scores["finite"] = 1.0 if finite else 0.0
    if not finite:
        res.notes.append("non-finite values in the body parameters, K or world_to_cam")
    bad = None
    if "bad_frame" in sample:
        bad = _flag(sample["bad_frame"])
    elif bad_frames is not None:
        bad = bool(bad_frames(meta))
    if bad is not None:
        res.scores["bad_frame"] = 0.0 if bad else 1.0
        if bad:
            res.notes.append("listed in bad_frames (broken motion capture)")

    if res.scores["schema"] == 0.0:  # shapes cannot be trusted: only the flags above are scored
        res.notes.append("the other scores are skipped: the sample breaks the schema")
        return res, None, None

    fit = sample.get("smpl_fit_mm")
    if fit is not None:  # TRUMANS with the SMPL fit: (mean, max) mm of the frame's fitted SMPL
        mean_mm, max_mm = (float(x) for x in np.asarray(fit, np.float64).reshape(2))
        res.scores["smpl_fit"], res.raw["smpl_fit"] = S.smpl_fit_score(mean_mm)
        if res.scores["smpl_fit"] < S.SCORES["smpl_fit"].threshold:
            res.notes.append(f"SMPL fit residual: mean {mean_mm:.1f} mm, max {max_mm:.1f} mm")

    image = torch.as_tensor(sample["image"])
    h0, w0 = int(image.shape[-2]), int(image.shape[-1])
    img = image.numpy()
    K = torch.as_tensor(sample["K"], dtype=torch.float64).numpy()
    f = min(1.0, max_size / max(h0, w0)) if max_size else 1.0
    h, w = (max(1, round(h0 * f)), max(1, round(w0 * f))) if f < 1 else (h0, w0)
    if f < 1:  # work at a smaller size: continuous pixel coordinates scale exactly (centres at +0.5)
        import cv2

        res.notes.append(f"checked at {w}x{h} (image {w0}x{h0})")
        img = cv2.resize(np.ascontiguousarray(img.transpose(1, 2, 0)), (w, h), interpolation=cv2.INTER_AREA)
        img = np.ascontiguousarray(img.transpose(2, 0, 1))
        K = np.diag([w / w0, h / h0, 1.0]) @ K
    w2c = torch.as_tensor(sample["world_to_cam"], dtype=torch.float64).numpy()
    has_seg = _flag(sample.get("has_segmentation"))
    has_depth = _flag(sample.get("has_depth"))
    has_contact = _flag(sample.get("has_contact")) and _flag(sample.get("contact_valid", True))
    has_kp = _flag(sample.get("has_keypoints2d"))
    seg = torch.as_tensor(sample["segmentation"]).numpy() if has_seg else None
    depth = torch.as_tensor(sample["depth"], dtype=torch.float32).numpy()[0] if has_depth else None
    if f < 1:  # labels: the source pixel under each work pixel's centre
        rows = np.minimum(((np.arange(h) + 0.5) * h0 / h).astype(np.int64), h0 - 1)
        cols = np.minimum(((np.arange(w) + 0.5) * w0 / w).astype(np.int64), w0 - 1)
        seg = seg[rows[:, None], cols] if seg is not None else None
        depth = depth[rows[:, None], cols] if depth is not None else None
    human_ids, res.instances = _human_ids(meta.get("instances", "{}"))
    human = np.isin(seg, human_ids) if (seg is not None and human_ids) else None
    if seg is not None and not human_ids:
        res.notes.append("segmentation has no instance of class 'human'")
    kp = torch.as_tensor(sample["keypoints2d"], dtype=torch.float64).numpy().copy() if has_kp else None
    if kp is not None and f < 1:
        kp[:, :2] *= [w / w0, h / h0]

    posed = None
    if _flag(sample.get("has_body")) and finite:
        posed = pose_body(sample["body"], cache)
        if not np.isfinite(posed.vertices).all() or (posed.vertices[:, 2] <= 0.01).mean() > 0.5:
            res.notes.append("the posed body lies behind the camera")
    body_depth = np.zeros((h, w), np.float32)
    body_mask = np.zeros((h, w), bool)
    if posed is not None and finite:
        body_depth, _ = render_depth(posed.vertices, posed.faces, K, (h, w))
        body_mask = body_depth > 0

    # --- body against the image's labels
    if posed is not None:
        if human is not None:
            ignore = S.occluded_pixels(body_depth, depth, human) if depth is not None else None
            res.scores["silhouette_iou"], res.raw["silhouette_iou"] = S.silhouette_iou(body_mask, human, ignore)
        if depth is not None:
            res.scores["depth_agreement"], res.raw["depth_agreement"] = S.depth_agreement(body_depth, depth, human)
        joints2d = None
        if kp is not None:
            sel = COCO18_FROM_BODY >= 0
            joints2d = (posed.joints[COCO18_FROM_BODY[sel]].astype(np.float64), kp[sel])
        res.scores["intrinsics_fit"], res.raw["intrinsics_fit"] = S.intrinsics_fit(
            K, body_mask=body_mask, human_mask=human, joints2d=None if human is not None else joints2d)
        world_body = sample.get("world_body")
        if world_body is not None:
            wposed = pose_body(world_body, cache)
            res.scores["camera_consistency"], res.raw["camera_consistency"] = S.camera_consistency(
                posed.vertices, wposed.vertices, w2c)

    # --- contact labels
    floor_known = floor == "y0" or (floor == "auto" and res.dataset.startswith("trumans"))
    contact = None
    if posed is not None and has_contact:
        contact = torch.as_tensor(sample["contact"], dtype=torch.float32).numpy()
        lab = contact > 0.5
        v = posed.vertices.astype(np.float64)
        floor_d = None
        if floor_known:
            c2w = np.linalg.inv(w2c)
            floor_d = (v @ c2w[:3, :3].T + c2w[:3, 3])[:, 1]  # world y-up, floor at y = 0
        surf = np.zeros((0, 3))
        if depth is not None:
            free = depth > 0
            free &= ~human if human is not None else ~dilate(body_mask, 3)
            vv, uu = np.nonzero(free)
            step = max(1, int(np.ceil(len(uu) / 40000)))
            uu, vv = uu[::step], vv[::step]
            z = depth[vv, uu]
            surf = np.stack([(uu + 0.5 - K[0, 2]) / K[0, 0] * z, (vv + 0.5 - K[1, 2]) / K[1, 1] * z, z], 1)
        # hidden contacts (under a seated body, behind a wall) cannot be verified
        seen = lab & _seen(v, K, body_depth, depth)
        res.scores["contact_support"], res.raw["contact_support"] = S.contact_support(
            v[seen], surf, floor_distance=None if floor_d is None else floor_d[seen])
        adj = cache.adjacency(posed.body_model, posed.faces, len(v))
        res.scores["contact_coherence"], res.raw["contact_coherence"] = S.contact_coherence(contact, adj)
        if floor_d is not None:
            soles = cache.sole_vertices(posed.body_model)
            res.scores["contact_floor"], res.raw["contact_floor"] = S.floor_contact(contact, soles, floor_d[soles])
    if sample.get("video_release") and finite:  # our scene edges against the video frame (.video)
        from .video import VideoScenes, score_video_alignment

        video_scenes = VideoScenes() if video_scenes is None else video_scenes
        score_video_alignment(res, sample, img, K, w2c, body_depth if posed is not None else None, video_scenes,
                              out_dir if pictures else None)
    feats = S.colour_features(img, human if human is not None else (body_mask if body_mask.any() else None))

    later = None
    if pictures and out_dir is not None:
        _draw(res, out_dir, img, posed, body_mask, body_depth, depth, seg, kp, K, contact)
        if contact is not None and posed is not None:
            later = (posed, contact, h)
    return res, feats, later


def _depth_at_vertices(v: np.ndarray, K: np.ndarray, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For vertices ``v`` (V, 3) m (camera frame): ``ok`` (V,) bool, they lie in front of the camera and
    project inside the (H, W) image, and ``d`` (ok.sum(),) the ``depth`` value at their pixels."""
    h, w = depth.shape
    with np.errstate(divide="ignore", invalid="ignore"):
        q = v @ K.T
        uv = q[:, :2] / q[:, 2:3]
    ok = np.isfinite(uv).all(1) & (v[:, 2] > 0)
    ij = np.zeros((len(v), 2), np.int64)
    ij[ok] = np.floor(uv[ok]).astype(np.int64)
    ok &= (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
    return ok, depth[ij[ok, 1], ij[ok, 0]]


def _visible(v: np.ndarray, K: np.ndarray, body_depth: np.ndarray, tol: float = 0.02) -> np.ndarray:
    """(V,) bool: vertex (camera frame) projects inside the image onto the body's own front surface."""
    ok, d = _depth_at_vertices(v, K, body_depth)
    vis = np.zeros(len(v), bool)
    vis[ok] = (d > 0) & (v[ok, 2] <= d + tol)
    return vis


def _observed_nearer(v: np.ndarray, K: np.ndarray, depth: np.ndarray, tol: float = 0.03) -> np.ndarray:
    """(V,) bool: the observed ``depth`` (H, W) m at the pixel of vertex ``v`` (V, 3) (camera frame) is
    nearer than the vertex by more than ``tol`` m, i.e. another surface hides it. False where the vertex
    projects outside the image, lies behind the camera or its pixel has no observed depth (0)."""
    ok, d = _depth_at_vertices(v, K, depth)
    out = np.zeros(len(v), bool)
    out[ok] = (d > 0) & (d < v[ok, 2] - tol)
    return out


def _seen(v: np.ndarray, K: np.ndarray, body_depth: np.ndarray, depth: np.ndarray | None,
          tol: float = S.OCCLUSION_TOL) -> np.ndarray:
    """(V,) bool: vertex ``v`` (V, 3) (camera frame) is on the body's own front surface in the image
    (:func:`_visible`) and, when the observed ``depth`` (H, W) is known, no observed surface lies more
    than ``tol`` m in front of it (a wall or table between the camera and the body)."""
    vis = _visible(v, K, body_depth)
    if depth is not None:
        vis &= ~_observed_nearer(v, K, depth, tol)
    return vis


def _draw(res: FrameResult, out_dir: Path, img, posed, body_mask, body_depth, depth, seg, kp, K, contact) -> None:
    from . import overlays as O

    rgb = O.to_hwc(img)
    fdir = Path(out_dir) / "frames"
    rel = f"frames/{res.key}"

    def put(name, pic):
        O.write_png(fdir / f"{res.key}_{name}.png", pic)
        res.pictures[name] = f"{rel}_{name}.png"

    uv = None
    if posed is not None:
        with np.errstate(divide="ignore", invalid="ignore"):
            q = posed.joints.astype(np.float64) @ K.T
            uv = q[:, :2] / q[:, 2:3]
    body = O.body_overlay(rgb, body_mask, uv, posed.parents if posed is not None else None, kp)
    put("body", body)
    put("thumb", O.thumbnail(body, 160))
    if contact is not None and posed is not None:
        lab = contact > 0.5
        v = posed.vertices[lab].astype(np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            q = v @ K.T
            cuv = q[:, :2] / q[:, 2:3]
        vis = _seen(v, K, body_depth, depth)
        put("contact_image", O.contact_overlay(rgb, cuv, vis))
    if seg is not None:
        put("segmentation", O.segmentation_overlay(rgb, seg))
    if depth is not None or body_mask.any():
        dmap, rmap = O.depth_panels(depth, body_depth)
        put("depth", O.hstack([dmap, rmap]))


def draw_contact_views(res: FrameResult, out_dir: Path, later: tuple) -> None:
    """Render the front and back views of the body with its contact labels (two rasterizations) and
    write the frame's ``contact`` picture: the image with the labels, then the two views."""
    from . import overlays as O

    posed, contact, h = later
    front, back = body_views(posed, contact, size=max(160, min(320, h)))
    pics = [front, back]
    if "contact_image" in res.pictures:
        import cv2

        im = cv2.imread(str(Path(out_dir) / res.pictures["contact_image"]), cv2.IMREAD_COLOR)[..., ::-1]
        pics.insert(0, im)
    name = f"{res.key}_contact.png"
    O.write_png(Path(out_dir) / "frames" / name, O.hstack(pics, height=h))
    res.pictures["contact"] = f"frames/{name}"


def run_check(samples: Iterable[dict], out_dir: str | Path, *, bad_frames=None, model_path=None,
              device: str = "cpu", pictures: bool = True, floor: str | None = "auto", progress: bool = True,
              total: int | None = None, title: str = "trumans-vision label check", write: bool = True,
              contact_views: int = 50, max_size: int | None = 720) -> Report:
    """Check every sample of ``samples`` and write the HTML report under ``out_dir``.

    samples: any iterable of schema dicts (:mod:`trumans_vision.sample`); a sample may also carry
    ``bad_frame`` (bool), ``world_body`` (a body dict in the world frame, posed and moved by
    ``world_to_cam`` to check the in-camera body) and ``smpl_fit_mm`` ((mean, max) mm residual of the
    frame's fitted SMPL, scored as ``smpl_fit``). bad_frames: a set of ``(sequence, frame)`` pairs or
    a callable ``meta -> bool``. floor: ``"auto"`` (world y = 0 for TRUMANS datasets), ``"y0"`` or None.
    contact_views: how many of the worst frames with contact labels also get front and back renders
    of the labelled body (two rasterizations each). max_size: long side (pixels) frames are checked at.
    Returns a :class:`Report`; ``out_dir/index.html`` opens from the file system.

    Example::

        report = run_check(TrumansFrames(root), "check_out")
        print(report.worst(n=5))
    """
    from tqdm.auto import tqdm

    out_dir = Path(out_dir)
    if bad_frames is not None and not callable(bad_frames):
        listed = {(str(s), int(f)) for s, f in bad_frames}

        def bad_frames(meta, _listed=listed):
            return (str(meta.get("sequence", "")), int(meta.get("frame", -1))) in _listed
    from .video import VideoScenes

    cache = BodyCache(model_path=model_path, device=device)
    scenes = VideoScenes()
    frames, feats, heap = [], [], []
    for i, sample in enumerate(tqdm(samples, total=total, disable=not progress, desc="check", unit="frame")):
        r, f, later = check_sample(sample, f"{i:06d}", cache, out_dir=out_dir, bad_frames=bad_frames,
                                   floor=floor, pictures=pictures and write, max_size=max_size,
                                   video_scenes=scenes)
        frames.append(r)
        feats.append(f)
        if later is not None and contact_views > 0:  # keep the worst frames' bodies for their views
            heapq.heappush(heap, (-r.margin, i, later))
            if len(heap) > contact_views:
                heapq.heappop(heap)
    for _, i, later in sorted(heap, reverse=True):
        draw_contact_views(frames[i], out_dir, later)
    by_ds: dict[str, list[int]] = {}
    for i, r in enumerate(frames):
        if feats[i] is not None:
            by_ds.setdefault(r.dataset, []).append(i)
    for idx in by_ds.values():
        if len(idx) < 3:
            continue  # no population to compare against
        sc, _ = S.colour_scores(np.stack([feats[i] for i in idx]))
        for i, s in zip(idx, sc):
            frames[i].scores["colour"] = float(s)
            frames[i].raw["colour"] = float(s)
    report = Report(out_dir=out_dir, frames=frames)
    if write:
        from .report import write_report

        write_report(report, title=title)
    return report
