"""The reader on one real TRUMANS pickle (../shared/real, never copied into the repository)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from trumans_vision.release import PICKLE_KEYS, load_smplx_result

REAL = Path(__file__).resolve().parents[2] / ".." / "shared" / "real"
PKL = REAL / "2023-02-12@22-16-01_smplx_results.pkl"

pytestmark = pytest.mark.skipif(not PKL.is_file(), reason=f"{PKL} not present")


def test_real_pickle_through_the_restricted_unpickler():
    d = load_smplx_result(PKL)
    assert set(d) == set(PICKLE_KEYS)
    assert d["betas"].shape == (0,) and d["gender"] == ""
    widths = {"global_orient": 3, "body_pose": 63, "left_hand_pose": 45, "right_hand_pose": 45,
              "jaw_pose": 3, "expression": 10, "transl": 3}
    for k, w in widths.items():
        assert d[k].shape == (2660, w) and d[k].dtype == np.float32, k
    for k in ("start_losses", "final_losses", "final_steps"):
        assert d[k].shape == (2660,) and d[k].dtype == np.float32, k
    assert np.isfinite(d["transl"]).all()
    # world frame, y-up, metres: the root stays at standing/sitting heights inside one room
    assert 0.5 < float(np.median(d["transl"][:, 1])) < 2.0
    assert float(np.ptp(d["transl"][:, [0, 2]], axis=0).max()) < 8.0


def test_real_pickle_poses_with_the_body_model():
    import torch

    from trumans_vision.body import BodyModel

    d = load_smplx_result(PKL)
    bm = BodyModel("smplx", gender="male", flat_hand_mean=False)
    idx = np.arange(0, 2660, 400)
    p = {k: torch.as_tensor(d[k][idx]) for k in ("global_orient", "body_pose", "left_hand_pose",
                                                 "right_hand_pose", "jaw_pose", "expression", "transl")}
    with torch.no_grad():
        out = bm(p)
    assert out.vertices.shape == (len(idx), 10475, 3)
    assert torch.isfinite(out.joints).all()
