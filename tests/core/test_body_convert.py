"""SMPL <-> SMPL-X parameter conversion keeps the posed pelvis and, on the mannequins, the body."""

import numpy as np
import pytest
import torch

from trumans_vision.body import BodyModel, convert_body, rest_pelvis


def _body(seed=0):
    g = torch.Generator().manual_seed(seed)
    return {"global_orient": torch.randn(3, generator=g) * 0.4, "body_pose": torch.randn(63, generator=g) * 0.2,
            "betas": torch.randn(10, generator=g) * 0.5, "transl": torch.tensor([0.3, 0.9, 2.0]),
            "body_model": "smplx", "gender": "neutral"}


def _pose(kind, body):
    bm = BodyModel(kind)
    with torch.no_grad():
        out = bm({k: v[None].float() for k, v in body.items() if isinstance(v, torch.Tensor)})
    return out.vertices[0].numpy(), out.joints[0].numpy()


def test_pelvis_stays_and_blocks_follow_the_target():
    body = _body()
    smpl = convert_body(body, "smplx", "smpl")
    assert smpl["body_model"] == "smpl" and smpl["gender"] == "neutral"
    assert set(smpl) == {"global_orient", "body_pose", "betas", "transl", "body_model", "gender"}
    assert smpl["body_pose"].shape == (69,) and smpl["body_pose"][63:].abs().sum() == 0
    assert torch.equal(smpl["body_pose"][:63], body["body_pose"])
    _, jx = _pose("smplx", body)
    _, js = _pose("smpl", smpl)
    assert np.abs(jx[0] - js[0]).max() < 1e-5  # the posed pelvis does not move
    back = convert_body(smpl, "smpl", "smplx")
    assert back["left_hand_pose"].shape == (45,) and back["expression"].abs().sum() == 0
    assert torch.allclose(back["transl"], body["transl"], atol=1e-6)


def test_mannequin_bodies_agree_after_conversion():
    body = _body(1)
    vx, jx = _pose("smplx", body)
    _, js = _pose("smpl", convert_body(body, "smplx", "smpl"))
    # the mannequins share skeleton and shape space: the 22 shared joints land together
    assert np.abs(jx[:22] - js[:22]).max() < 5e-3


def test_numpy_in_numpy_out_and_rest_pelvis_matches_the_model():
    body = {k: v.numpy() for k, v in _body().items() if isinstance(v, torch.Tensor)}
    out = convert_body(body, "smplx", "smpl", gender="neutral")
    assert isinstance(out["transl"], np.ndarray) and out["body_pose"].shape == (69,)
    betas = np.linspace(-1, 1, 10).astype(np.float32)
    expect = BodyModel("smpl").rest_joints(torch.from_numpy(betas)[None])[0, 0].numpy()
    assert np.allclose(rest_pelvis("smpl", betas=betas), expect, atol=1e-7)
    with pytest.raises(ValueError, match="target: expected one of smplx, smpl"):
        convert_body(body, "smplx", "smplh")
