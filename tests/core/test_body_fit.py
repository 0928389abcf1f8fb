"""SMPL fitted to SMPL-X (trumans_vision.body.fit) on a test-only SMPL whose shape space differs.

The mannequins share one shape space between SMPL and SMPL-X, so copying betas is exact on them;
tests/fixtures/models.write_other_smpl builds an SMPL with mixed shape directions and another mean
body, where the right SMPL betas are known by construction (``A^-1 (b - delta)``) and a copy is wrong.
References: that construction, bodies posed with known parameters, the mannequin SMPL template (the
same surface as SMPL-X's rest mesh, so its nearest-surface map is the true correspondence).
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import scipy.sparse as sp
import torch

from tests.fixtures.models import OTHER_SMPL_DELTA, other_smpl_mixing
from trumans_vision._checks import UsageError
from trumans_vision.body import BodyModel, convert_body
from trumans_vision.body.fit import (
    SmplFitter,
    fit_pose,
    fit_residual,
    register_templates,
    rest_shape,
    smplx_to_smpl,
)
from trumans_vision.contact.transfer import VertexTransfer, correspondence_from_templates
from trumans_vision.synthetic.motion import ANGLES, body_pose_from_angles


@pytest.fixture(scope="module")
def other(other_smpl_models):
    folder = other_smpl_models
    bx = BodyModel("smplx", "male", model_path=folder)
    bs = BodyModel("smpl", "male", model_path=folder)
    return folder, bx, bs


@pytest.fixture(scope="module")
def fitter(other):
    folder, bx, bs = other
    return SmplFitter(bx, bs, model_path=folder)


def _true_transfer(bx):
    """SMPL-X -> SMPL map from the mannequin SMPL template, which has SMPL-X's rest surface (shared shape
    space): the correspondence the registration has to find."""
    mann = BodyModel("smpl", "male")
    return VertexTransfer(correspondence_from_templates(bx.smplx.v_template.double(), bx.faces,
                                                        mann.smplx.v_template.double()), source="smplx", target="smpl")


def _posed_frames(n: int, seed: int = 0) -> dict[str, torch.Tensor]:
    """SMPL-X world-frame blocks of ``n`` posed frames (the synthetic motion's joint angles, random)."""
    rng = np.random.default_rng(seed)
    pose = np.stack([body_pose_from_angles({k: rng.uniform(-0.9, 0.9) for k in ANGLES}) for _ in range(n)])
    f32 = lambda a: torch.as_tensor(a, dtype=torch.float32)  # noqa: E731
    return {"global_orient": f32(rng.normal(0, 0.4, (n, 3))), "body_pose": f32(pose),
            "transl": f32(rng.normal(0, 1.5, (n, 3))), "betas": torch.zeros(n, 10)}


def _exact_betas(b_x: np.ndarray) -> np.ndarray:
    """The test SMPL's betas of the SMPL-X (male) body with betas ``b_x``: ``A^-1 (b - delta)``."""
    return np.linalg.solve(other_smpl_mixing(), np.asarray(b_x, np.float64) - OTHER_SMPL_DELTA)


def test_rest_shape_recovers_known_betas_exactly(other):
    _, _, bs = other
    rng = np.random.default_rng(1)
    b = torch.as_tensor(rng.normal(0, 1.0, (3, 10)), dtype=torch.float32)
    offset = torch.tensor([[0.01, -0.02, 0.03]]).expand(3, 3)
    with torch.no_grad():
        rest = bs({"betas": b}).vertices + offset[:, None]
    got_b, got_o = rest_shape(bs, rest)
    assert torch.allclose(got_b, b, atol=1e-4)
    assert torch.allclose(got_o, offset, atol=1e-5)


def test_registration_finds_the_constructed_shape(other):
    _, bx, bs = other
    betas, offset, dist = register_templates(bs, bx.smplx.v_template.double(), bx.faces, iterations=6)
    want = bs({"betas": torch.as_tensor(_exact_betas(np.zeros(10))[None], dtype=torch.float32)}).vertices[0]
    got = bs({"betas": torch.as_tensor(betas[None], dtype=torch.float32)}).vertices[0] + torch.as_tensor(offset).float()
    err = (got - want).norm(dim=-1) * 1000
    assert float(err.mean()) < 1.0 and float(err.max()) < 6.0, (float(err.mean()), float(err.max()))
    assert dist < 1e-3
    # without registration the two templates differ by centimetres (that is what makes the copy wrong)
    raw = (bs.smplx.v_template - want.detach()).norm(dim=-1) * 1000
    assert float(raw.mean()) > 10.0


def test_registered_correspondence_matches_the_true_one(fitter, other):
    _, bx, _ = other
    assert fitter.transfer.origin.startswith("registered templates")
    with torch.no_grad():
        v = bx(_posed_frames(4)).vertices
    d = (fitter.transfer.vertices(v) - _true_transfer(bx).vertices(v)).norm(dim=-1) * 1000
    assert float(d.mean()) < 1.0 and float(d.max()) < 10.0, (float(d.mean()), float(d.max()))


def test_normal_equations_match_autograd(other):
    """H = J^T J and g = J^T r of the analytic skinning Jacobian equal those of autograd's Jacobian of
    BodyModel's own forward pass (smplx) under world-frame rotation increments of each joint's subtree
    (the mannequins have no pose blend shapes, so the analytic Jacobian is exact here)."""
    from trumans_vision.body.fit import _Skinning
    from trumans_vision.geometry import axis_angle_to_matrix, matrix_to_axis_angle

    _, _, bs = other
    rng = np.random.default_rng(8)
    betas = torch.as_tensor(rng.normal(0, 1, (2, 10)), dtype=torch.float32)
    pose = torch.as_tensor(rng.normal(0, 0.4, (2, 72)), dtype=torch.float32)
    transl = torch.as_tensor(rng.normal(0, 1, (2, 3)), dtype=torch.float32)
    ids = torch.arange(0, 6890, 37)
    target = torch.as_tensor(rng.normal(0, 0.5, (2, len(ids), 3)), dtype=torch.float32)
    skin = _Skinning(bs, betas, ids)
    r, H, g, rg = skin.normal_equations(pose, transl, target)
    full = bs({"betas": betas, "global_orient": pose[:, :3], "body_pose": pose[:, 3:], "transl": transl})
    assert torch.allclose(skin.vertices(pose, transl), full.vertices[:, ids], atol=1e-5)
    for b in range(2):
        def f(x, b=b):
            local = torch.einsum("kca,kc->ka", rg[b], x[:72].reshape(24, 3))       # R^g_k^T w_k
            rot = axis_angle_to_matrix(pose[b].reshape(24, 3)) @ axis_angle_to_matrix(local)
            aa = matrix_to_axis_angle(rot).reshape(1, 72)
            out = bs({"betas": betas[b:b + 1], "global_orient": aa[:, :3], "body_pose": aa[:, 3:],
                      "transl": transl[b:b + 1] + x[72:]})
            return out.vertices[0, ids].reshape(-1)
        x0 = torch.full((75,), 1e-6)
        J = torch.autograd.functional.jacobian(f, x0)
        res = f(x0).detach() - target[b].reshape(-1)
        assert torch.allclose(r[b].reshape(-1), res, atol=1e-5)
        assert torch.allclose(H[b], J.T @ J, atol=2e-3 * float((J.T @ J).abs().max()))
        assert torch.allclose(g[b], J.T @ res, atol=2e-3 * float((J.T @ res).abs().max()))


def test_fit_pose_recovers_a_known_smpl_body(other):
    _, _, bs = other
    rng = np.random.default_rng(2)
    n = 4
    truth = {"betas": torch.as_tensor(rng.normal(0, 1, (n, 10)), dtype=torch.float32),
             "global_orient": torch.as_tensor(rng.normal(0, 0.5, (n, 3)), dtype=torch.float32),
             "body_pose": torch.as_tensor(rng.normal(0, 0.3, (n, 69)), dtype=torch.float32),
             "transl": torch.as_tensor(rng.normal(0, 1, (n, 3)), dtype=torch.float32)}
    with torch.no_grad():
        target = bs(truth).vertices
    init = {k: truth[k] + torch.as_tensor(rng.normal(0, s, truth[k].shape), dtype=torch.float32)
            for k, s in (("global_orient", 0.1), ("body_pose", 0.1), ("transl", 0.03))}
    with torch.no_grad():
        start = fit_residual(bs({**init, "betas": truth["betas"]}).vertices, target)
    got = fit_pose(bs, target, truth["betas"], init, iterations=20)
    with torch.no_grad():
        mean, mx = fit_residual(bs({**got, "betas": truth["betas"]}).vertices, target)
    assert float(start[0].min()) > 15.0                      # the start is centimetres off
    assert float(mean.max()) < 0.5 and float(mx.max()) < 3.0, (mean, mx)


def test_fitted_smpl_matches_posed_smplx_where_the_copy_does_not(fitter, other, trumans_synth):
    """The issue's acceptance numbers: fitted SMPL within 5 mm mean / 20 mm max of the corresponded
    SMPL-X vertices on posed frames (the synthetic release's walk / sit / touch motion and random joint
    angles); today's copy (convert_body: pose copied, betas copied between the two spaces) is off."""
    from trumans_vision.release import TrumansRelease

    folder, bx, bs = other
    rel = TrumansRelease(trumans_synth.root)
    frames = np.concatenate([np.arange(s.start, s.stop, 4) for s in rel.segments])
    rel_p = {k: torch.as_tensor(v, dtype=torch.float32) for k, v in rel.body_params(frames).items()}
    rnd = _posed_frames(16, seed=3)
    fitter.reset()
    fit_err, copy_err = [], []
    for params in (rel_p, rnd):
        with torch.no_grad():
            vx = bx(params).vertices
        target = fitter.transfer.vertices(vx)
        out = fitter(params, vx)
        assert out.params["body_pose"].shape == (len(vx), 69) and out.params["betas"].shape == (len(vx), 10)
        fit_err.append((out.vertices - target).norm(dim=-1) * 1000)
        assert torch.allclose(out.mean_mm, fit_err[-1].mean(-1), atol=1e-3)
        assert torch.allclose(out.max_mm, fit_err[-1].amax(-1), atol=1e-3)
        copies = [convert_body({k: v[i].numpy() for k, v in params.items()}, "smplx", "smpl", gender="male",
                               model_path=str(folder)) for i in range(len(vx))]
        with torch.no_grad():
            vc = bs({k: torch.as_tensor(np.stack([c[k] for c in copies]), dtype=torch.float32)
                     for k in copies[0]}).vertices
        copy_err.append((vc - target).norm(dim=-1) * 1000)
    fit_err, copy_err = torch.cat(fit_err), torch.cat(copy_err)
    assert float(fit_err.mean()) < 5.0 and float(fit_err.max()) < 20.0, (float(fit_err.mean()), float(fit_err.max()))
    assert float(copy_err.mean()) > 3 * float(fit_err.mean()) and float(copy_err.mean()) > 10.0
    # the fitted shape is the constructed one (one shape for every frame of the person)
    want = bs({"betas": torch.as_tensor(_exact_betas(np.zeros(10))[None], dtype=torch.float32)}).vertices[0]
    got = bs({"betas": out.params["betas"][:1]}).vertices[0]
    assert float(((got - want) - (got - want).mean(0)).norm(dim=-1).mean()) * 1000 < 1.5


def test_official_file_is_used_when_present(other, tmp_path):
    """An ``smplx2smpl_deftrafo_setup.pkl`` (dict ``mtx``: sparse (6890, 2 * 10475), normals half) in the
    body-model folder is the correspondence; the fit through it meets the same bounds."""
    import shutil

    folder, bx, _ = other
    m = _true_transfer(bx).matrix
    mtx = sp.hstack([m, sp.csr_matrix(m.shape)]).tocsr()
    local = tmp_path / "models"
    shutil.copytree(folder, local)
    with open(local / "smplx2smpl_deftrafo_setup.pkl", "wb") as f:
        pickle.dump({"mtx": mtx}, f, protocol=2)
    bx2, bs2 = BodyModel("smplx", "male", model_path=local), BodyModel("smpl", "male", model_path=local)
    t = smplx_to_smpl(bx2, bs2)                             # found next to the model files
    assert t.origin == str(local / "smplx2smpl_deftrafo_setup.pkl")
    assert abs(t.matrix - m).max() < 1e-12
    params = _posed_frames(6, seed=4)
    out = SmplFitter(bx2, bs2, t)(params)
    assert float(out.mean_mm.mean()) < 5.0 and float(out.max_mm.max()) < 20.0


def test_warm_start_carries_the_last_correction(fitter, other):
    _, bx, _ = other
    params = _posed_frames(4, seed=5)
    fitter.reset()
    fitter.iterations = 0
    try:
        cold = fitter(params)                 # the copy with fitted betas, no pose fit
        fitter.iterations = 30
        fitter.reset()
        fitter({k: v[:2] for k, v in params.items()})
        fitter.iterations = 0
        warm = fitter({k: v[2:] for k, v in params.items()})
    finally:
        fitter.iterations = 30
        fitter.reset()
    # same frames, no iterations: the warm start moved the copy by the previous frames' correction
    assert not torch.allclose(warm.params["body_pose"], cold.params["body_pose"][2:])
    assert torch.allclose(warm.params["betas"], cold.params["betas"][2:])


def test_bad_arguments(other, fitter):
    _, bx, bs = other
    with pytest.raises(UsageError, match="expected an smplx and an smpl"):
        SmplFitter(bs, bx)
    with pytest.raises(UsageError, match="vertices_x"):
        fitter(_posed_frames(2), torch.zeros(2, 6890, 3))
    with pytest.raises(UsageError, match="targets"):
        fit_pose(bs, torch.zeros(2, 10475, 3), torch.zeros(2, 10), {})


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_fit_on_cuda_matches_cpu(other, fitter):
    _, bx, bs = other
    params = _posed_frames(4, seed=6)
    fitter.reset()
    cpu = fitter(params)
    fitter.reset()
    gpu = SmplFitter(BodyModel("smplx", "male", model_path=bx.model_file, device="cuda"),
                     BodyModel("smpl", "male", model_path=bs.model_file, device="cuda"), fitter.transfer)(params)
    assert gpu.vertices.device.type == "cuda"
    assert float((gpu.vertices.cpu() - cpu.vertices).norm(dim=-1).max()) < 2e-3
