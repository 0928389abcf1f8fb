"""Hand-computed cases for the checker's pure score functions."""

import numpy as np
import pytest

from trumans_vision.check import SCORES
from trumans_vision.check import scores as S


def test_every_score_documents_its_threshold():
    for name, spec in SCORES.items():
        assert spec.name == name and spec.measures and 0.0 < spec.threshold < 1.0


def test_distance_score_maps_tol_to_half():
    assert S.distance_score(0.0, 0.02) == 1.0
    assert S.distance_score(0.02, 0.02) == pytest.approx(0.5)
    assert S.distance_score(0.05, 0.02) == 0.0


def test_silhouette_iou_counts_pixels_and_ignores():
    a = np.zeros((4, 4), bool)
    b = np.zeros((4, 4), bool)
    a[0, :] = True  # 4 pixels
    b[0, :2] = True
    b[1, 0] = True  # 3 pixels, 2 shared
    assert S.silhouette_iou(a, b)[0] == pytest.approx(2 / 5)
    ignore = np.zeros((4, 4), bool)
    ignore[1, 0] = True
    assert S.silhouette_iou(a, b, ignore)[0] == pytest.approx(2 / 4)
    assert S.silhouette_iou(np.zeros((2, 2), bool), np.zeros((2, 2), bool)) == (None, None)


def test_depth_agreement_fraction_and_occluders():
    body = np.full((2, 3), 2.0, np.float32)
    obs = np.array([[2.01, 2.2, 2.0], [1.0, 2.0, 0.0]], np.float32)  # one 20 cm off, one nearer, one missing
    human = np.array([[1, 1, 1], [0, 1, 1]], bool)  # the nearer pixel is an occluder (not human)
    score, med = S.depth_agreement(body, obs, human)
    assert score == pytest.approx(3 / 4)  # occluder left out, missing depth left out
    assert med == pytest.approx(0.005, abs=1e-6)
    # without segmentation a nearer surface is taken as an occluder too
    assert S.depth_agreement(body, obs)[0] == pytest.approx(3 / 4)
    # the same nearer pixel labelled human is a real disagreement
    assert S.depth_agreement(body, obs, np.ones((2, 3), bool))[0] == pytest.approx(3 / 5)


def _box_points(centre, size, n=40):
    t = np.linspace(-0.5, 0.5, n)
    g = np.stack(np.meshgrid(t, t, indexing="ij"), -1).reshape(-1, 2)
    faces = []
    for axis in range(3):
        for side in (-0.5, 0.5):
            p = np.zeros((len(g), 3))
            p[:, axis] = side
            p[:, [a for a in range(3) if a != axis]] = g
            faces.append(p)
    return np.concatenate(faces) * size + centre


def _hull_mask(pts, K, size):
    import cv2

    hull = cv2.convexHull(S._project(pts, K).astype(np.float32) - 0.5)  # OpenCV pixel centres are integers
    return cv2.fillConvexPoly(np.zeros(size, np.uint8), np.round(hull * 16).astype(np.int32), 1, shift=4) > 0


def test_intrinsics_fit_recovers_a_scaled_focal():
    K = np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]])
    pts = _box_points(np.array([0.1, 0.0, 2.5]), np.array([0.5, 1.2, 0.3]), n=10)
    target = _hull_mask(pts, K, (240, 320))
    score, s = S.intrinsics_fit(K, body_mask=target, human_mask=target)
    assert s == 1.0 and score == 1.0
    K_bad = K.copy()
    K_bad[0, 0] *= 1.2
    K_bad[1, 1] *= 1.2
    score, s = S.intrinsics_fit(K_bad, body_mask=_hull_mask(pts, K_bad, (240, 320)), human_mask=target)
    assert s == pytest.approx(1 / 1.2, rel=0.03) and score < 0.1
    # scaling the whole K (principal point too) is found by the second family
    K_bad = np.diag([1.2, 1.2, 1.0]) @ K
    score, s = S.intrinsics_fit(K_bad, body_mask=_hull_mask(pts, K_bad, (240, 320)), human_mask=target)
    assert s == pytest.approx(1 / 1.2, rel=0.03) and score < 0.1
    # a 5 % scale is within the grid step of the search and scores above the threshold
    K_near = K * np.array([[1.05], [1.05], [1]])
    score, s = S.intrinsics_fit(K_near, body_mask=_hull_mask(pts, K_near, (240, 320)), human_mask=target)
    assert s == pytest.approx(1 / 1.05, rel=0.03) and score > SCORES["intrinsics_fit"].threshold


def test_intrinsics_fit_from_keypoints():
    K = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])
    rng = np.random.default_rng(0)
    joints = rng.uniform([-0.4, -0.8, 2.8], [0.4, 0.8, 3.2], (13, 3))
    uv = S._project(joints, K)
    kp = np.concatenate([uv, np.ones((13, 1))], 1)
    assert S.intrinsics_fit(K, joints2d=(joints, kp))[1] == 1.0
    s = S.intrinsics_fit(K * np.array([[1.2], [1.2], [1]]), joints2d=(joints, kp))[1]
    assert s == pytest.approx(1 / 1.2, rel=0.03)
    assert S.intrinsics_fit(K) == (None, None)


def test_contact_coherence_patches_vs_shuffled():
    # a 30 x 30 grid mesh; a 6 x 6 patch of labels vs the same count scattered
    n = 30
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([b, d, c], 1)])
    adj = S.vertex_adjacency(faces, n * n)
    assert adj[idx[5, 5]].sum() == 6  # interior vertex of this triangulation has 6 neighbours
    lab = np.zeros(n * n, np.float32)
    lab[idx[10:16, 10:16].ravel()] = 1
    patch, raw_patch = S.contact_coherence(lab, adj)
    shuffled = np.random.default_rng(0).permutation(lab)
    mixed, raw_mixed = S.contact_coherence(shuffled, adj)
    assert raw_patch > 0.6 and raw_mixed < 0.15 and patch > SCORES["contact_coherence"].threshold > mixed
    single = np.zeros(n * n, np.float32)
    single[idx[3, 3]] = 1
    assert S.contact_coherence(single, adj) == (pytest.approx(5 / 6), 0.0)  # shrunk towards 1
    assert S.contact_coherence(np.zeros(n * n), adj) == (None, None)


def test_contact_support_and_floor():
    surf = np.array([[0.0, 0.0, 2.0], [1.0, 0.0, 2.0]])
    pts = np.array([[0.05, 0.0, 2.0], [0.5, 0.0, 2.0], [1.0, 0.0, 2.09]])
    assert S.contact_support(pts, surf, prior_count=0, min_count=0)[0] == pytest.approx(2 / 3)
    assert S.contact_support(pts, surf, min_count=0)[0] == pytest.approx((2 + 3) / (3 + 3))
    assert S.contact_support(pts, surf, floor_distance=np.array([1.0, 0.0, 1.0]), min_count=0)[0] == 1.0
    assert S.contact_support(pts[:0], surf) == (None, 0)
    # fewer than CONTACT_MIN_SEEN (20) seen vertices: n/a, with the count as raw
    assert S.CONTACT_MIN_SEEN == 20
    assert S.contact_support(pts, surf) == (None, 3)
    many = np.concatenate([np.tile(pts[:1], (10, 1)), np.tile(pts[1:2], (10, 1))])  # 10 near, 10 far
    assert S.contact_support(many, surf, prior_count=0) == (pytest.approx(0.5), 20)
    assert S.contact_support(many[:19], surf)[0] is None
    labels = np.array([1, 0, 0, 1, 0], np.float32)
    soles = np.array([0, 1, 2, 3])
    score, n = S.floor_contact(labels, soles, np.array([0.0, 0.005, 0.3, 0.002]))
    assert n == 3 and score == pytest.approx(2 / 3)


def test_colour_scores_rank_a_swapped_frame_last():
    rng = np.random.default_rng(1)
    imgs = []
    for _ in range(20):
        base = np.array([170, 120, 80]) + rng.normal(0, 8, 3)
        imgs.append(np.clip(base[:, None, None] + rng.normal(0, 20, (3, 8, 8)), 0, 255).astype(np.uint8))
    imgs[7] = imgs[7][::-1].copy()  # RGB -> BGR
    feats = np.stack([S.colour_features(im) for im in imgs])
    sc, perm = S.colour_scores(feats)
    assert int(np.argmin(sc)) == 7 and sc[7] < 0.2
    others = np.delete(sc, 7)
    assert others.min() > SCORES["colour"].threshold
    assert S._PERMS[perm[7]] == (2, 1, 0)


def test_camera_consistency_distance():
    v = np.random.default_rng(2).normal(size=(50, 3))
    T = np.eye(4)
    T[:3, 3] = [0.0, 0.0, 2.0]
    score, d = S.camera_consistency(v + [0, 0, 2.0], v, T)
    assert d == pytest.approx(0.0, abs=1e-12) and score == 1.0
    score, d = S.camera_consistency(v + [0.02, 0, 2.0], v, T)
    assert d == pytest.approx(0.02) and score == pytest.approx(0.5)


def test_smpl_fit_score_maps_5_mm_to_half():
    assert S.smpl_fit_score(0.0) == (1.0, 0.0)
    assert S.smpl_fit_score(2.5)[0] == pytest.approx(0.75) and S.smpl_fit_score(2.5)[1] == pytest.approx(0.0025)
    assert S.smpl_fit_score(5.0)[0] == pytest.approx(0.5)
    assert S.smpl_fit_score(12.0)[0] == 0.0
    assert S.smpl_fit_score(float("nan"))[0] == 0.0


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_checker_scores_the_smpl_fit_residual(smpl_fit_render, other_smpl_models, tmp_path):
    """``check --dataset trumans`` on a render with the SMPL fit: every frame gets the smpl_fit score from its
    stored residual; a poor fit is flagged with a note."""
    from trumans_vision.check import run_check
    from trumans_vision.check.sources import open_samples
    from trumans_vision.loaders import TrumansFrames

    samples, n = open_samples("trumans", smpl_fit_render, model_path=other_smpl_models, limit=3)
    samples = list(samples)
    ds = TrumansFrames(smpl_fit_render, model_path=other_smpl_models)
    bad = dict(samples[0], smpl_fit_mm=np.array([8.0, 30.0], np.float32))
    report = run_check(samples + [bad], tmp_path / "check", model_path=other_smpl_models, pictures=False,
                       progress=False, write=False)
    for i, f in enumerate(report.frames[:3]):
        assert f.raw["smpl_fit"] == pytest.approx(float(ds.smpl_fit_residual(i)[0]) / 1000, rel=1e-6)
        assert f.scores["smpl_fit"] > 0.5 and "smpl_fit" not in f.flagged
    assert "smpl_fit" in report.frames[3].flagged
    assert any("SMPL fit residual: mean 8.0 mm, max 30.0 mm" in note for note in report.frames[3].notes)
