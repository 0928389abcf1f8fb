"""Per-frame consistency scores of the label checker: pure functions over arrays.

Every score is a float in [0, 1] where 1 is "consistent" and a frame is *flagged* on a score when
its value falls below that score's threshold (see :data:`SCORES`). ``None`` means "not measurable
on this frame" (e.g. no segmentation). Each function also returns the raw measurement it is built
from (an IoU, a residual in metres, a fitted focal scale), which the report shows next to it.

All images here are numpy arrays: masks (H, W) bool, depth (H, W) float32 metres along camera z
(0 = no surface), points (N, 3) float metres in the OpenCV camera frame of the sample.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

__all__ = [
    "ScoreSpec", "SCORES", "silhouette_iou", "depth_agreement", "intrinsics_fit", "contact_support",
    "contact_coherence", "floor_contact", "colour_scores", "colour_features", "camera_consistency",
    "distance_score", "vertex_adjacency", "smpl_fit_score", "OCCLUSION_TOL", "CONTACT_MIN_SEEN", "SMPL_FIT_TOL",
]


@dataclass(frozen=True)
class ScoreSpec:
    """What a score measures, its threshold (flagged below) and the unit of its raw measurement."""

    name: str
    title: str
    measures: str
    threshold: float
    raw_unit: str = ""


OCCLUSION_TOL = 0.03
"""A labelled vertex is hidden (not checked by contact_support) when the observed depth at its pixel is
nearer than the vertex by more than this (m)."""
CONTACT_MIN_SEEN = 20
"""contact_support is n/a (None) with fewer seen labelled vertices than this."""
SMPL_FIT_TOL = 0.005
"""smpl_fit scores 0.5 at this mean fit residual (m): the bound the fit is tested to on posed frames."""


SCORES: dict[str, ScoreSpec] = {s.name: s for s in (
    ScoreSpec("integrity", "Frame files intact",
              "1 if every file of the frame (image, depth, segmentation) reads completely and decodes without "
              "a damage warning (JPEG end marker, PNG IEND chunk, EXR chunks, the decoder's own checks), else "
              "0 with the file and the decoder's reason in the notes; the other scores are then skipped", 0.5),
    ScoreSpec("schema", "Schema", "1 if the sample passes validate_sample, else 0 (the message is in the notes)",
              0.5),
    ScoreSpec("finite", "Finite parameters",
              "1 if every body parameter, K and world_to_cam is finite, else 0", 0.5),
    ScoreSpec("bad_frame", "Not in bad_frames",
              "0 if the frame is listed in the release's bad_frames (broken motion capture), else 1", 0.5),
    ScoreSpec("silhouette_iou", "Silhouette IoU",
              "IoU of the posed body rendered under K against the human segment; pixels where another "
              "instance lies in front of the body (observed depth nearer) are left out", 0.7, "IoU"),
    ScoreSpec("depth_agreement", "Depth on the body",
              "fraction of rendered body pixels whose observed depth is within 5 cm of the rendered body "
              "depth (pixels hidden by a nearer non-human surface are left out); raw = median |residual|",
              0.8, "m"),
    ScoreSpec("intrinsics_fit", "Intrinsics fit",
              "how far the focal scale s* that best aligns the projected body with the human segment (or "
              "the 2D keypoints) is from 1: 1 - |log s*| / (2 log 1.1), so s* = 1.1 scores 0.5; raw = s*",
              0.5, "scale"),
    ScoreSpec("camera_consistency", "In-camera vs world",
              "TRUMANS: mean vertex distance between the in-camera pickle's body and the world body moved "
              "by the recovered camera; 1 - d / 4 cm, so 2 cm scores 0.5; raw = d", 0.5, "m"),
    ScoreSpec("smpl_fit", "SMPL fit",
              "TRUMANS rendered with the SMPL fit: mean distance between the frame's fitted SMPL mesh and the "
              "SMPL-X mesh carried over by the SMPL-X -> SMPL correspondence (the render job's residual); "
              f"1 - d / {2 * SMPL_FIT_TOL * 100:g} cm, so {SMPL_FIT_TOL * 1000:g} mm scores 0.5; raw = d "
              "(the max is in the notes)", 0.5, "m"),
    ScoreSpec("contact_support", "Contact near a surface",
              "fraction of the contact-labelled vertices the camera sees that lie within 10 cm of an observed "
              "non-human surface (depth unprojected) or of the floor; a vertex counts as seen when it is on "
              "the body's front surface and the observed depth at its pixel is not more than "
              f"{OCCLUSION_TOL * 100:g} cm nearer (not hidden behind a wall or table); n/a with fewer than "
              f"{CONTACT_MIN_SEEN} seen labelled vertices, shrunk "
              "towards 1 by 3 pseudo-vertices; raw = how many were checked", 0.5, "vertices"),
    ScoreSpec("contact_coherence", "Contact coherence",
              "mean fraction of a labelled vertex's mesh neighbours that are labelled too (labels from "
              "distances form patches; shuffled labels do not), shrunk towards 1 for few labels", 0.4),
    ScoreSpec("contact_floor", "Feet on the floor labelled",
              "fraction of foot-sole vertices within 1 cm of the floor (TRUMANS: world y = 0) that carry "
              "a contact label; raw = number of such vertices", 0.5, "vertices"),
    ScoreSpec("video_alignment", "Scene edges on the video",
              "follow / video frames: fraction of our scene and object edges (creases and outlines, drawn with "
              "the sample's K and camera, body masked) within 1.5 px of a video edge running along them, "
              "relative to the same fraction under the best focal scale and pixel shift (points weighted by "
              "how much a focal change moves them off their edge); n/a with fewer than 50 edge points in view "
              "or when no camera puts a quarter of them on video edges; raw = the best focal scale", 0.8,
              "scale"),
    ScoreSpec("colour", "Colour channel order",
              "d_swap / (d_plain + d_swap): distances of the frame's channel means (image and human "
              "region) to the dataset's median, as given and with channels permuted (worst permutation); "
              "below 0.5 a permuted frame looks more typical than the frame as given (needs >= 3 frames of the "
              "dataset)", 0.4),
)}


def distance_score(d: float, tol: float) -> float:
    """Map a distance ``d`` to [0, 1]: 1 at 0, 0.5 at ``tol``, 0 from ``2 tol`` on."""
    return float(np.clip(1.0 - d / (2.0 * tol), 0.0, 1.0))


def silhouette_iou(body_mask: np.ndarray, human_mask: np.ndarray, ignore: np.ndarray | None = None):
    """IoU of two (H, W) bool masks over the pixels not in ``ignore``; returns (score, raw) or (None, None)."""
    keep = ~ignore if ignore is not None else np.ones_like(body_mask, dtype=bool)
    a, b = body_mask & keep, human_mask & keep
    union = np.count_nonzero(a | b)
    if union == 0:
        return None, None
    iou = np.count_nonzero(a & b) / union
    return float(iou), float(iou)


def occluded_pixels(body_depth: np.ndarray, observed_depth: np.ndarray, human_mask: np.ndarray | None,
                    tol: float = 0.05) -> np.ndarray:
    """(H, W) bool: rendered body pixels where a nearer surface that is not the person hides the body."""
    nearer = (observed_depth > 0) & (body_depth > 0) & (observed_depth < body_depth - tol)
    if human_mask is not None:
        nearer &= ~human_mask
    return nearer


def depth_agreement(body_depth: np.ndarray, observed_depth: np.ndarray, human_mask: np.ndarray | None = None,
                    tol: float = 0.05):
    """Agreement of the observed depth with the rendered body depth on the rendered body.

    body_depth, observed_depth: (H, W) float32 metres, 0 = none. Returns (score, median |residual| m)
    or (None, None) when the body covers no pixel with observed depth.
    """
    on = (body_depth > 0) & (observed_depth > 0) & ~occluded_pixels(body_depth, observed_depth, human_mask, tol)
    if not on.any():
        return None, None
    res = np.abs(observed_depth[on] - body_depth[on])
    return float(np.mean(res < tol)), float(np.median(res))


def _scale_about(mask: np.ndarray, s: float, centre: tuple[float, float]) -> np.ndarray:
    """(H, W) float mask scaled by ``s`` about ``centre`` (continuous pixel coordinates, centres at +0.5)."""
    import cv2

    h, w = mask.shape
    # continuous u' = c + s (u - c); OpenCV indexes pixel centres at integers: i = u - 0.5
    tx = centre[0] * (1 - s) + 0.5 * s - 0.5
    ty = centre[1] * (1 - s) + 0.5 * s - 0.5
    M = np.array([[s, 0.0, tx], [0.0, s, ty]])
    return cv2.warpAffine(mask.astype(np.float32), M, (w, h), flags=cv2.INTER_LINEAR, borderValue=0.0)


def _project(points: np.ndarray, K: np.ndarray) -> np.ndarray:
    q = points @ K.T
    with np.errstate(divide="ignore", invalid="ignore"):
        return q[:, :2] / q[:, 2:3]


DEFAULT_SCALES = tuple(float(s) for s in np.exp(np.linspace(np.log(0.7), np.log(1.4), 29)))


def intrinsics_fit(K: np.ndarray, *, body_mask: np.ndarray | None = None, human_mask: np.ndarray | None = None,
                   joints2d: tuple[np.ndarray, np.ndarray] | None = None, scales=DEFAULT_SCALES,
                   work_size: int = 200, min_gain: float = 0.02):
    """Fit a scale ``s*`` of ``K`` under which the body best matches the observation.

    Two families of intrinsics are tried: focal lengths scaled by ``s`` about the principal point, and
    the whole K (principal point too) scaled about the image origin. Either changes a projected
    silhouette by a pure 2D scaling (about the principal point, or about pixel (0, 0)), so the
    silhouette ``body_mask`` (H, W) bool rendered under ``K`` is scaled in the image instead of
    re-rendered, and compared by IoU with ``human_mask`` (H, W) bool at ``work_size`` pixels on the
    long side. With ``joints2d = (joints_cam (J, 3) m, keypoints (J, 3) pixels + confidence)`` instead
    the match is the confidence-weighted reprojection error relative to the keypoints' extent.
    A scale is only preferred over 1 when it improves the match by ``min_gain``.
    Returns (score, s*) or (None, None).
    """
    K = np.asarray(K, np.float64)
    if body_mask is not None and human_mask is not None:
        import cv2

        if not human_mask.any() or not body_mask.any():
            return None, None
        h, w = human_mask.shape
        f = min(1.0, work_size / max(h, w))
        hs, ws = max(1, round(h * f)), max(1, round(w * f))

        def down(m):
            return cv2.resize(m.astype(np.float32), (ws, hs), interpolation=cv2.INTER_AREA)

        target = down(human_mask) > 0.5
        body = down(body_mask)
        pp = (K[0, 2] * ws / w, K[1, 2] * hs / h)

        def match(s, about_origin):
            m = _scale_about(body, s, (0.0, 0.0) if about_origin else pp) > 0.5
            return silhouette_iou(m, target)[0] or 0.0
    elif joints2d is not None:
        jc, kp = joints2d
        conf = kp[:, 2]
        if (conf > 0).sum() < 4:
            return None, None
        size = np.ptp(kp[conf > 0, :2], axis=0).max() + 1e-6

        def match(s, about_origin):
            Ks = K.copy()
            if about_origin:
                Ks[:2] *= s
            else:
                Ks[0, 0] *= s
                Ks[1, 1] *= s
            err = np.linalg.norm(_project(jc, Ks) - kp[:, :2], axis=1)
            err = np.where(np.isfinite(err), err, 1e6)
            return 1.0 - float((err * conf).sum() / conf.sum() / size)
    else:
        return None, None
    base = match(1.0, False)
    best_s, best = 1.0, base
    for about_origin, s in itertools.product((False, True), scales):
        v = match(s, about_origin)
        if v > best:
            best_s, best = s, v
    if best - base < min_gain:
        best_s = 1.0
    score = float(np.clip(1.0 - abs(np.log(best_s)) / (2 * np.log(1.1)), 0.0, 1.0))
    return score, float(best_s)


def contact_support(contact_points: np.ndarray, surface_points: np.ndarray, *, floor_distance: np.ndarray | None = None,
                    tol: float = 0.10, prior_count: float = 3.0, min_count: int = CONTACT_MIN_SEEN):
    """Fraction of labelled vertices (N, 3) within ``tol`` m of a surface point (M, 3) or of the floor.

    Pass only the labelled vertices the camera sees: the surface under a hidden one (a seated body's
    buttocks, a body behind a wall) is not in the depth map (the checker's driver drops vertices off the
    body's front surface and those with an observed depth more than :data:`OCCLUSION_TOL` nearer).
    ``floor_distance`` (N,) gives each vertex's distance to the floor plane when one is known. The
    fraction is shrunk towards 1 by ``prior_count`` pseudo-vertices (few checkable labels are weak
    evidence). Returns (score, N), or (None, N) when N < ``min_count`` (too few to judge) or there is
    no surface to check against.
    """
    n = len(contact_points)
    if n == 0 or n < min_count or (len(surface_points) == 0 and floor_distance is None):
        return None, n
    near = np.zeros(n, bool)
    if len(surface_points):
        from scipy.spatial import cKDTree

        d, _ = cKDTree(surface_points).query(contact_points, k=1, distance_upper_bound=tol)
        near |= np.isfinite(d)
    if floor_distance is not None:
        near |= np.abs(floor_distance) < tol
    return float((near.sum() + prior_count) / (n + prior_count)), n


def vertex_adjacency(faces: np.ndarray, num_vertices: int):
    """Vertex-vertex adjacency of a triangle mesh as a scipy CSR matrix (V, V) of 0/1."""
    import scipy.sparse as sp

    f = np.asarray(faces, np.int64)
    i = np.concatenate([f[:, 0], f[:, 1], f[:, 2], f[:, 1], f[:, 2], f[:, 0]])
    j = np.concatenate([f[:, 1], f[:, 2], f[:, 0], f[:, 0], f[:, 1], f[:, 2]])
    a = sp.coo_matrix((np.ones_like(i, dtype=np.float32), (i, j)), shape=(num_vertices, num_vertices)).tocsr()
    a.data[:] = 1.0
    return a


def contact_coherence(labels: np.ndarray, adjacency, prior_count: float = 5.0):
    """Spatial coherence of per-vertex 0/1 ``labels`` (V,) on a mesh ``adjacency`` (V, V).

    For each labelled vertex, the fraction of its neighbours also labelled; the mean over labelled
    vertices, shrunk towards 1 by ``prior_count`` pseudo-vertices (few labels are weak evidence).
    Returns (score, mean fraction) or (None, None) with no labels.
    """
    lab = np.asarray(labels) > 0.5
    n = int(lab.sum())
    if n == 0:
        return None, None
    deg = np.asarray(adjacency.sum(1)).ravel()
    nb = np.asarray(adjacency @ lab.astype(np.float32)).ravel()
    frac = nb[lab] / np.maximum(deg[lab], 1)
    raw = float(frac.mean())
    return float((raw * n + prior_count) / (n + prior_count)), raw


def floor_contact(labels: np.ndarray, sole_ids: np.ndarray, sole_floor_distance: np.ndarray, tol: float = 0.01):
    """Fraction of sole vertices within ``tol`` m of the floor that are labelled; (score, count) or (None, 0)."""
    on = np.abs(sole_floor_distance) < tol
    n = int(on.sum())
    if n == 0:
        return None, 0
    return float((np.asarray(labels)[sole_ids[on]] > 0.5).mean()), n


def colour_features(image: np.ndarray, human_mask: np.ndarray | None = None) -> np.ndarray:
    """(6,) float: channel means in [0, 1] of the (3, H, W) uint8 image and of its human region.

    The human part repeats the whole-image means when there is no human mask.
    """
    img = image.reshape(3, -1).astype(np.float64) / 255.0
    whole = img.mean(1)
    if human_mask is not None and human_mask.any():
        hum = img[:, human_mask.reshape(-1)].mean(1)
    else:
        hum = whole
    return np.concatenate([whole, hum])


_PERMS = [p for p in itertools.permutations(range(3)) if p != (0, 1, 2)]


def colour_scores(features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Score each frame's channel order against the set's median colour statistics.

    features: (N, 6) from :func:`colour_features` (frames of one dataset). For each frame, ``d0`` is
    its distance to the median feature and ``d_p`` the distance with the channels permuted by ``p``;
    the score is ``min_p d_p / (d0 + d_p)``: near 1 when the frame is typical as given, near 0 when a
    permuted frame is typical. Returns (scores (N,), index of the worst permutation (N,)).
    """
    f = np.asarray(features, np.float64)
    med = np.median(f, axis=0)
    d0 = np.linalg.norm(f - med, axis=1)
    ratios = []
    for p in _PERMS:
        idx = list(p) + [3 + i for i in p]
        dp = np.linalg.norm(f[:, idx] - med, axis=1)
        ratios.append(dp / np.maximum(d0 + dp, 1e-9))
    r = np.stack(ratios, 1)
    return r.min(1), r.argmin(1)


def camera_consistency(vertices_cam: np.ndarray, vertices_world: np.ndarray, world_to_cam: np.ndarray,
                       tol: float = 0.02):
    """Mean distance (m) between ``vertices_cam`` (V, 3) and ``vertices_world`` (V, 3) moved by world_to_cam."""
    T = np.asarray(world_to_cam, np.float64)
    moved = vertices_world @ T[:3, :3].T + T[:3, 3]
    d = float(np.linalg.norm(moved - vertices_cam, axis=1).mean())
    if not np.isfinite(d):
        return 0.0, d
    return distance_score(d, tol), d



def smpl_fit_score(mean_mm: float, tol: float = SMPL_FIT_TOL):
    """(score, mean residual m) of a fitted SMPL body from its mean fit residual ``mean_mm`` (mm)."""
    d = float(mean_mm) / 1000.0
    if not np.isfinite(d):
        return 0.0, d
    return distance_score(d, tol), d
