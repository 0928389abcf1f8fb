"""Metrics against hand-computed cases (peers.md definitions)."""

import numpy as np
import pytest
import torch
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from trumans_vision import metrics as M


def _rng(seed=0):
    return np.random.default_rng(seed)


def test_mpjpe_hand_and_root():
    gt = _rng().normal(size=(3, 24, 3))
    pred = gt + np.array([0.003, 0.004, 0.0])  # 5 mm everywhere
    np.testing.assert_allclose(M.mpjpe(pred, gt), 5.0)
    np.testing.assert_allclose(M.mpjpe(pred, gt, root=0), 0.0, atol=1e-9)
    out = M.mpjpe(torch.tensor(pred, dtype=torch.float32), torch.tensor(gt, dtype=torch.float32))
    assert isinstance(out, torch.Tensor) and out.dtype == torch.float32 and out.shape == (3,)
    np.testing.assert_allclose(out.numpy(), 5.0, rtol=1e-5)


def test_pa_recovers_similarity_exactly():
    gt = _rng(1).normal(size=(4, 14, 3))
    R = Rotation.random(4, random_state=2).as_matrix()
    s = np.array([0.5, 1.0, 2.0, 3.3])
    t = _rng(3).normal(size=(4, 3))
    pred = s[:, None, None] * gt @ R.transpose(0, 2, 1) + t[:, None]
    np.testing.assert_allclose(M.pa_mpjpe(pred, gt), 0.0, atol=1e-6)
    s2, R2, t2 = M.umeyama(gt, pred)
    np.testing.assert_allclose(s2.numpy(), s, rtol=1e-9)
    np.testing.assert_allclose(R2.numpy(), R, atol=1e-9)
    np.testing.assert_allclose(t2.numpy(), t, atol=1e-9)
    assert M.mpjpe(pred, gt).min() > 100  # the raw error is large


def _brute_pa(p, g):
    """Least-squares similarity over proper rotations and scale >= 0 by numeric search; mean error in m."""
    pc, gc = p - p.mean(0), g - g.mean(0)

    def fit(rv):
        q = pc @ Rotation.from_rotvec(rv).as_matrix().T
        s = max((q * gc).sum() / (q * q).sum(), 0.0)  # a negative scale would be a reflection in 3D
        return s * q - gc

    starts = Rotation.random(30, random_state=0).as_rotvec()
    runs = [minimize(lambda rv: (fit(rv) ** 2).sum(), x0, method="Nelder-Mead",
                     options={"xatol": 1e-10, "fatol": 1e-14, "maxiter": 4000}) for x0 in starts]
    best = min(runs, key=lambda r: r.fun)
    return np.linalg.norm(fit(best.x), axis=1).mean()


def test_pa_reflection_is_not_allowed():
    g = np.array([[0, 0, 0], [1, 0, 0], [0, 2, 0], [0, 0, 3], [1, 1, 1]], float)
    p = g * np.array([-1.0, 1.0, 1.0])  # a mirror image: only a reflection would align it exactly
    _, R, _ = M.umeyama(p[None], g[None])
    assert np.linalg.det(R[0].numpy()) == pytest.approx(1.0)
    ours = M.pa_mpjpe(p[None], g[None])[0]
    assert ours > 50.0  # an unconstrained SVD (reflection allowed) would give 0 here
    # the best proper rotation with a non-negative scale, found by numeric search, is the same fit
    assert ours == pytest.approx(_brute_pa(p, g) * 1000, rel=1e-5)


def test_mpve_alignments():
    gt = _rng(4).normal(size=(2, 100, 3))
    pred = gt + np.array([0.01, 0, 0])
    np.testing.assert_allclose(M.mpve(pred, gt, align="none"), 10.0)
    np.testing.assert_allclose(M.mpve(pred, gt, align="centroid"), 0.0, atol=1e-9)
    np.testing.assert_allclose(M.mpve(pred, gt, align="procrustes"), 0.0, atol=1e-6)
    np.testing.assert_allclose(M.mpve(pred, gt, align="root", pred_root=pred[:, 0], gt_root=gt[:, 0]), 0.0,
                               atol=1e-9)
    with pytest.raises(ValueError, match="pred_root"):
        M.mpve(pred, gt, align="root")
    with pytest.raises(ValueError, match="align"):
        M.mpve(pred, gt, align="pelvis?")
    with pytest.raises(TypeError):
        M.mpve(pred, gt)  # the alignment must be named
    with pytest.raises(ValueError, match="pred"):
        M.mpjpe(pred[:, :5], gt)


def test_pck_auc_hand():
    gt = np.zeros((1, 4, 3))
    pred = gt.copy()
    pred[0, :, 0] = [0.010, 0.060, 0.0, 0.250]  # errors 10, 60, 0, 250 mm
    assert M.pck(pred, gt, threshold_mm=50)[0] == pytest.approx(0.5)
    # thresholds 0, 5, ..., 200 (41): joint 0 mm below 40 of them, 10 mm below 38, 60 mm below 28, 250 below 0
    assert M.auc(pred, gt)[0] == pytest.approx(106 / 164)


def test_protocol_h36m14_with_regressor_file(tmp_path):
    rng = _rng(5)
    verts_gt = rng.normal(size=(3, 30, 3))
    verts_pred = verts_gt + rng.normal(scale=0.01, size=verts_gt.shape)
    reg = np.zeros((17, 30))
    reg[np.arange(17), np.arange(17)] = 0.5
    reg[np.arange(17), np.arange(17) + 10] = 0.5
    np.save(tmp_path / "J_regressor_h36m.npy", reg)
    out = M.evaluate_mesh("h36m-14", pred_vertices=verts_pred, gt_vertices=verts_gt,
                          regressor=tmp_path / "J_regressor_h36m.npy")
    jp, jg = reg @ verts_pred, reg @ verts_gt
    jp, jg = (jp - jp[:, :1])[:, list(M.H36M_TO_J14)], (jg - jg[:, :1])[:, list(M.H36M_TO_J14)]
    manual = np.linalg.norm(jp - jg, axis=-1).mean(1) * 1000
    np.testing.assert_allclose(out["mpjpe"], manual)
    np.testing.assert_allclose(out["pa_mpjpe"], M.pa_mpjpe(jp, jg))
    assert set(out) == {"mpve", "mpjpe", "pa_mpjpe"}
    with pytest.raises(ValueError, match="regressor"):
        M.evaluate_mesh("h36m-14", pred_vertices=verts_pred, gt_vertices=verts_gt)
    with pytest.raises(ValueError, match="3dpw-official"):
        M.get_protocol("3dpw")


def test_protocol_3dpw_official_valid_frames():
    rng = _rng(6)
    jg = rng.normal(size=(4, 24, 3))
    jp = jg + np.array([0.0, 0.02, 0.0])
    jp[3] += 1.0  # an invalid frame with a huge error, dropped
    jp[3, 0] -= 1.0
    vg = rng.normal(size=(4, 50, 3))
    poses2d = np.ones((4, 3, 18))
    poses2d[2] = 0  # undetected
    valid = M.valid_3dpw_frames([True, True, True, False], poses2d)
    assert valid.tolist() == [True, True, False, False]
    out = M.evaluate_mesh("3dpw-official", pred_vertices=vg, gt_vertices=vg, pred_joints=jp, gt_joints=jg,
                          valid=valid)
    assert out["mpjpe"].shape == (2,)
    np.testing.assert_allclose(out["mpjpe"], 0.0, atol=1e-9)  # a constant offset vanishes root-relative
    np.testing.assert_allclose(out["pck50"], 1.0)
    # mpve aligned by the root joints: the root moved by 2 cm in pred, so every vertex is 2 cm off
    np.testing.assert_allclose(out["mpve"], 20.0)


def test_contact_prf_hand_and_empty_sets():
    gt = np.array([[1, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]], float)
    pred = np.array([[0.9, 0.2, 0.7, 0.1], [0.1, 0.1, 0.1, 0.1], [0.9, 0.1, 0.1, 0.1], [0.1, 0.1, 0.1, 0.1]])
    d = M.contact_prf(pred, gt, semantics="deco")
    np.testing.assert_allclose(d["precision"], [0.5, 1.0, 0.0, 1.0])  # row 3: no prediction wins
    np.testing.assert_allclose(d["recall"], [0.5, 0.0, 1.0, 0.0])
    np.testing.assert_allclose(d["f1"], [0.5, 0.0, 0.0, 0.0])
    b = M.contact_prf(pred, gt, semantics="bstro")
    np.testing.assert_allclose(b["precision"], [0.5, 0.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(b["recall"], [0.5, 0.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(b["f1"], [0.5, 0.0, 0.0, 0.0], atol=1e-9)
    # threshold is >= (DECO): exactly 0.5 counts as contact
    assert M.contact_prf(np.array([[0.5, 0.0]]), np.array([[1.0, 0.0]]))["f1"][0] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="semantics"):
        M.contact_prf(pred, gt, semantics="rich")


def test_3dpw_official_pck_auc_follow_the_official_script():
    """PCK@50 / AUC under 3dpw-official: the 12 limb joints, error <= t, trapezoid AUC over 0..199 mm."""
    from trumans_vision.metrics import PW3D_PCK_JOINTS, evaluate_mesh, pck

    gt = np.zeros((1, 24, 3))
    pred = np.zeros((1, 24, 3))
    limbs = list(PW3D_PCK_JOINTS)
    for k, j in enumerate(limbs):  # half the limb joints 30.5 mm off, half 100.5 mm off; the rest exact
        pred[0, j, 0] = 0.0305 if k % 2 == 0 else 0.1005
    verts = np.zeros((1, 10, 3))
    out = evaluate_mesh("3dpw-official", pred_vertices=verts, gt_vertices=verts, pred_joints=pred, gt_joints=gt)
    assert out["pck50"][0] == pytest.approx(0.5)  # 6 of the 12 limb joints (all 24 would give 0.75)
    # curve: 0 for t <= 30, 0.5 for 31..100, 1 for 101..199; trapezoid with dx = 1/199
    assert out["auc"][0] == pytest.approx((0.25 + 69 * 0.5 + 0.75 + 98 * 1.0) / 199)
    # <= vs <: an error exactly at the threshold counts only when inclusive
    p1 = np.zeros((1, 2, 3))
    p1[0, 1, 0] = 0.0625  # 62.5 mm, exact in binary
    assert pck(p1, np.zeros((1, 2, 3)), threshold_mm=62.5, inclusive=True)[0] == 1.0
    assert pck(p1, np.zeros((1, 2, 3)), threshold_mm=62.5)[0] == 0.5
