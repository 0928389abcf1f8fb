"""COCO export: loads in pycocotools, masks equal the seg PNGs, keypoints equal smplx's projected joints."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

pytestmark = [pytest.mark.filterwarnings("ignore::UserWarning"),
              pytest.mark.filterwarnings("ignore::DeprecationWarning:pycocotools")]


@pytest.fixture(scope="module")
def rendered(trumans_synth, tmp_path_factory):
    from trumans_vision.body import BodyModel
    from trumans_vision.renderers.job import render_release

    torch.set_num_threads(1)
    out = tmp_path_factory.mktemp("coco") / "rendered"
    segs = [s["name"] for s in trumans_synth.segments[:2]]
    render_release(trumans_synth.root, out, views="follow,ego,orbit:1", modalities=("rgb", "depth", "seg"),
                   every=20, scale=0.25, segments=segs, body_model=BodyModel("smplx", gender="male"), progress=False)
    return out


@pytest.fixture(scope="module")
def exported(rendered):
    from trumans_vision.loaders.trumans_coco import export_coco

    out = rendered.parent / "coco.json"
    n = export_coco(rendered, out, progress=False)
    assert n["images"] == 12
    return out


def test_coco_loads_and_masks_equal_seg_png(rendered, exported):
    import cv2
    from pycocotools.coco import COCO

    coco = COCO(str(exported))
    cats = {c["id"]: c["name"] for c in coco.loadCats(coco.getCatIds())}
    assert cats[1] == "person" and cats[2] == "scene" and "chair" in cats.values()
    n_checked = 0
    for img in coco.loadImgs(coco.getImgIds()):
        png = cv2.imread(str(rendered / img["segment"] / img["view"] / "seg" / f"{img['frame']:06d}.png"),
                         cv2.IMREAD_UNCHANGED)
        inst = json.loads((rendered / img["segment"] / img["view"] / "instances.json").read_text())
        anns = coco.loadAnns(coco.getAnnIds(imgIds=img["id"]))
        assert sorted(a["instance_id"] for a in anns) == sorted(int(x) for x in np.unique(png) if x)
        for a in anns:
            m = png == a["instance_id"]
            assert np.array_equal(coco.annToMask(a).astype(bool), m)
            ys, xs = np.nonzero(m)
            assert a["bbox"] == [xs.min(), ys.min(), xs.max() - xs.min() + 1, ys.max() - ys.min() + 1]
            assert a["area"] == m.sum()
            want = {"human": "person"}.get(inst[str(a["instance_id"])]["class"], inst[str(a["instance_id"])]["class"])
            assert cats[a["category_id"]] == want
            n_checked += 1
    assert n_checked >= 30


def test_keypoints_equal_projected_smplx_joints(rendered, exported):
    """Independent: smplx.create on the same model file, smplx's own named landmark joints, numpy projection."""
    import smplx
    from smplx.joint_names import JOINT_NAMES

    from trumans_vision.body import BodyModel
    from trumans_vision.loaders import TrumansFrames
    from trumans_vision.loaders.trumans_coco import COCO_KEYPOINTS

    path = BodyModel("smplx", gender="male").model_file
    m = smplx.create(str(path), model_type="smplx", gender="male", use_pca=False, flat_hand_mean=True,
                     num_expression_coeffs=10, num_betas=10)
    sel = [JOINT_NAMES.index(n) for n in COCO_KEYPOINTS]
    coco = json.loads(exported.read_text())
    person = {a["image_id"]: a for a in coco["annotations"] if a["category_id"] == 1}
    ds = TrumansFrames(rendered, views=("follow", "ego", "orbit_0"))
    n_vis = n_hidden = 0
    for img in coco["images"]:
        if img["id"] not in person:
            continue
        i = ds._index.find(img["segment"], img["view"], img["frame"])
        s = ds[i]
        with torch.no_grad():
            j = m(**{k: v[None] for k, v in s["body"].items() if isinstance(v, torch.Tensor)}).joints[0, sel].numpy()
        uv = j.astype(np.float64) @ s["K"].numpy().astype(np.float64).T
        uv = uv[:, :2] / uv[:, 2:]
        kp = np.asarray(person[img["id"]]["keypoints"], np.float64).reshape(17, 3)
        lab = kp[:, 2] > 0
        h, w = img["height"], img["width"]
        inside = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h) & (j[:, 2] > 0)
        assert np.array_equal(lab, inside)
        assert np.abs(kp[lab, :2] - uv[lab]).max() < 1.0
        n_vis += int((kp[:, 2] == 2).sum())
        n_hidden += int((kp[:, 2] == 1).sum())
    assert n_vis >= 40


def test_visibility_from_depth_hand_case():
    from trumans_vision.loaders.trumans_coco import project_keypoints

    K = np.array([[100.0, 0, 50], [0, 100.0, 40], [0, 0, 1]])
    pts = np.array([[0.0, 0, 2], [0.1, 0.1, 2], [-0.2, -0.1, 2], [0, 0, -1], [5.0, 0, 2]])  # last: x = 300 px
    depth = np.full((80, 100), 2.5, np.float32)
    depth[45:50, 55:60] = 1.0  # a nearer surface over keypoint 1 (u = 55, v = 45)
    person = np.zeros((80, 100), bool)
    person[33:38, 38:43] = True
    depth[33:38, 38:43] = 1.0  # nearer over keypoint 2 (u = 40, v = 35), but it is the person: visible
    kp = project_keypoints(pts, K, (80, 100), depth, person)
    assert np.allclose(kp[0], [50, 40, 2]) and np.allclose(kp[1], [55, 45, 1])
    assert kp[2, 2] == 2 and kp[3].tolist() == [0, 0, 0] and kp[4].tolist() == [0, 0, 0]
    person[45:50, 55:60] = True  # the nearer surface is the person itself: visible
    assert project_keypoints(pts, K, (80, 100), depth, person)[1, 2] == 2


def test_checker_reads_exported_keypoints(rendered, exported):
    """The label checker scores the export's keypoints against the body: right keypoints fit at s* = 1,
    keypoints scaled 1.3 about the principal point move s* away from 1."""
    from trumans_vision.check.bodies import BodyCache
    from trumans_vision.check.run import check_sample
    from trumans_vision.loaders import TrumansFrames
    from trumans_vision.loaders.trumans_coco import CocoKeypoints

    ds = TrumansFrames(rendered, views=("follow",), modalities=("rgb", "depth"), transform=CocoKeypoints(exported))
    s = ds[0]
    assert bool(s["has_keypoints2d"]) and s["keypoints2d"][:, 2].sum() >= 12
    cache = BodyCache()
    res, _, _ = check_sample(s, "k", cache, pictures=False)
    assert res.raw["intrinsics_fit"] == pytest.approx(1.0, abs=0.02)
    bad = dict(s)
    kp = s["keypoints2d"].clone()
    c = s["K"][:2, 2]
    kp[:, :2] = c + (kp[:, :2] - c) * 1.3
    bad["keypoints2d"] = kp
    res_bad, _, _ = check_sample(bad, "k", cache, pictures=False)
    assert abs(res_bad.raw["intrinsics_fit"] - 1.0) > 0.1


def test_check_cli_reads_exported_keypoints(rendered, exported, tmp_path, capsys):
    from trumans_vision.check.sources import open_samples
    from trumans_vision.cli import main

    samples, n = open_samples("trumans", rendered, views=["follow"], keypoints=exported)
    got = list(samples)
    assert n == 4 and all(bool(s["has_keypoints2d"]) for s in got)
    coco = json.loads(exported.read_text())
    img = next(im for im in coco["images"] if im["segment"] == got[0]["meta"]["sequence"] and im["view"] == "follow"
               and im["frame"] == got[0]["meta"]["frame"])
    kp = next(a["keypoints"] for a in coco["annotations"] if a["image_id"] == img["id"] and a["category_id"] == 1)
    assert got[0]["keypoints2d"][0, :2].tolist() == pytest.approx(kp[:2], abs=1e-4)  # nose -> OpenPose 0
    out = tmp_path / "chk"
    assert main(["check", str(rendered), "--dataset", "trumans", "--views", "follow", "--limit", "1",
                 "--keypoints", str(exported), "--no-pictures", "--out", str(out)]) == 0
    assert "checked 1 frames" in capsys.readouterr().out
