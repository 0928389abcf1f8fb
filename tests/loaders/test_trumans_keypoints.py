"""TrumansFrames' keypoints2d and has_bbox against an independent computation: the synthesiser's arrays
posed with smplx.create directly, COCO-18 picked by the SMPLify-X table, projected by hand, visibility
from the rendered depth map."""

import contextlib
import io
import json
import warnings

import numpy as np
import pytest
import torch

from trumans_vision.cli import main

# SMPLify-X smpl_to_openpose("smplx", "coco19") without its mid-hip (index 8): COCO-18
COCO18_FROM_SMPLX_JOINTS = [55, 12, 17, 19, 21, 16, 18, 20, 2, 5, 8, 1, 4, 7, 56, 57, 58, 59]


@pytest.fixture(scope="module")
def rendered(trumans_synth, tmp_path_factory):
    out = tmp_path_factory.mktemp("kp") / "out"
    assert main(["render", str(trumans_synth.root), str(out), "--segments", trumans_synth.segments[0]["name"],
                 "--views", "follow,ego,orbit:2", "--modalities", "rgb,depth,seg", "--scale", "0.5", "--every", "20",
                 "--no-contact", "--quiet"]) == 0
    return out


def _smplx_joints(arrays, frame):
    """(127, 3) world-frame joints of smplx's own forward pass (55 kinematic + face landmarks ...)."""
    import smplx

    from trumans_vision.body import resolve_model_file

    path, _ = resolve_model_file("smplx", "male")
    with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
        warnings.simplefilter("ignore")
        m = smplx.create(str(path), model_type="smplx", gender="male", use_pca=False, ext="npz",
                         flat_hand_mean=True, num_betas=10, num_expression_coeffs=10)
    a = {k: torch.as_tensor(np.asarray(arrays[k][frame : frame + 1], np.float32))
         for k in ("human_orient", "human_pose", "human_transl", "left_hand_pose", "right_hand_pose")}
    with torch.no_grad():
        out = m(global_orient=a["human_orient"], body_pose=a["human_pose"], transl=a["human_transl"],
                left_hand_pose=a["left_hand_pose"], right_hand_pose=a["right_hand_pose"])
    return out.joints[0].numpy().astype(np.float64)


def test_keypoints_and_boxes_match_an_independent_projection(rendered, trumans_synth):
    from trumans_vision.loaders import TrumansFrames

    ds = TrumansFrames(rendered, views=["follow", "ego", "orbit_0", "orbit_1"], modalities=["rgb", "depth", "seg"])
    assert len(ds) == 8
    seen = {"follow": 0, "ego": 0, "orbit": 0}
    boxes = 0
    for i in range(len(ds)):
        s = ds[i]
        seg = ds.segments[0]
        frame = int(trumans_synth.segments[0]["start"]) + int(s["meta"]["frame"]) - int(
            json.loads((rendered / "manifest.json").read_text())["segments"][seg]["frame_ids"][0])
        T = s["world_to_cam"].numpy().astype(np.float64)
        K = s["K"].numpy().astype(np.float64)
        pts = _smplx_joints(trumans_synth.arrays, frame)[COCO18_FROM_SMPLX_JOINTS]
        cam = pts @ T[:3, :3].T + T[:3, 3]
        h, w = s["image"].shape[1:]
        z = cam[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = K[0, 0] * cam[:, 0] / z + K[0, 2]
            v = K[1, 1] * cam[:, 1] / z + K[1, 2]
        vis = (z > 1e-3) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
        depth = s["depth"][0].numpy()
        for j in np.flatnonzero(vis):
            d = depth[int(v[j]), int(u[j])]
            if 0 < d < z[j] - 0.15:  # a surface well in front of the joint hides it
                vis[j] = False
        kp = s["keypoints2d"].numpy()
        assert bool(s["has_keypoints2d"])
        np.testing.assert_array_equal(kp[:, 2], vis.astype(np.float32))
        np.testing.assert_allclose(kp[vis, 0], u[vis], atol=2e-3)
        np.testing.assert_allclose(kp[vis, 1], v[vis], atol=2e-3)
        assert (kp[~vis] == 0).all()
        view = s["meta"]["view"]
        seen["orbit" if view.startswith("orbit") else view] += int(vis.sum())
        # has_bbox: exactly when the person has pixels in the view
        human = [int(k) for k, x in json.loads(s["meta"]["instances"]).items() if x["class"] == "human"]
        visible = bool(np.isin(s["segmentation"].numpy(), human).any())
        assert bool(s["has_bbox"]) == visible
        if not visible:
            assert s["bbox"].eq(0).all()
        boxes += visible
    assert seen["follow"] >= 2 * 12 and seen["orbit"] >= 4 * 8  # the person is in those views
    assert boxes == 6 and seen["ego"] == 0, (seen, boxes)  # the ego camera (at the head) sees no one here
