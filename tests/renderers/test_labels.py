"""The per-view annotation rows the job stores (renderers/labels.py): equal to what TrumansFrames computed
per sample before them (the old code path, re-run here), to an independent ray-cast visible fraction, and
read back by a loader that decodes only the asked files and poses no body."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch

from tests.loaders.test_annotation_index import _smplx_calls

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


@pytest.fixture(scope="module")
def rendered(trumans_synth, tmp_path_factory):
    from trumans_vision.cli import main

    torch.set_num_threads(1)
    out = tmp_path_factory.mktemp("labels") / "out"
    assert main(["render", str(trumans_synth.root), str(out), "--segments", trumans_synth.segments[1]["name"],
                 "--views", "follow,ego,orbit:1", "--modalities", "rgb,depth,seg", "--scale", "0.25", "--every", "20",
                 "--quiet"]) == 0
    return out


def _rows(out, seg, view):
    a = out / seg / "arrays"
    return {f: np.load(a / f"ann.{view}.{f}.npy") for f in ("keypoints2d", "box_seg", "box_vertices",
                                                          "visible_fraction", "global_orient", "transl")}


def _old_labels(out, seg, view, t, fid):
    """What TrumansFrames computed per sample before the rows (start commit 2a76085, re-run): the row's world
    body moved into the float32 world_to_cam it served, joints + the 5 face vertices of
    ``joints_and_vertices``, projected with depth visibility; the box of the human pixels, or of all
    vertices posed in the camera."""
    from trumans_vision.body import BodyModel
    from trumans_vision.geometry import move_body_to_camera
    from trumans_vision.io import read_exr, read_png16
    from trumans_vision.keypoints import coco18_from_parts, coco18_vertex_ids, project_keypoints

    a = out / seg / "arrays"
    meta = json.loads((a / "meta.json").read_text())
    body_row = np.load(a / "body.npy")[t]
    params = {k: body_row[i:j].astype(np.float32) for k, (i, j) in meta["body_blocks"].items()}
    T = np.load(a / f"cam.{view}.world_to_cam.npy")[t].astype(np.float32)
    f64 = lambda x: torch.from_numpy(np.asarray(x, np.float64))  # noqa: E731
    go, tr = move_body_to_camera(f64(params["global_orient"]), f64(params["transl"]), f64(T),
                                 f64(meta["pelvis_rest"]))
    params["global_orient"], params["transl"] = go.numpy().astype(np.float32), tr.numpy().astype(np.float32)
    bm = BodyModel("smplx", gender="male")
    batch = {k: torch.from_numpy(v)[None] for k, v in params.items()}
    with torch.no_grad():
        j, v = bm.joints_and_vertices(batch, coco18_vertex_ids("smplx"))
        verts = bm(batch).vertices[0].double().numpy()
    K = np.asarray(meta["K"][view], np.float32)
    hw = tuple(meta["image_size"][view])
    depth = read_exr(out / seg / view / "depth" / f"{fid:06d}.exr")[:, :, 0]
    kp = project_keypoints(coco18_from_parts(j.double().numpy(), v.double().numpy())[0], K, hw, depth=depth)
    segm = read_png16(out / seg / view / "seg" / f"{fid:06d}.png")
    inst = json.loads((out / seg / view / "instances.json").read_text())
    mask = np.isin(segm, [int(k) for k, x in inst.items() if x["class"] == "human"])
    ys, xs = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
    box_seg = np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], np.float32) if len(xs) else None
    front = verts[verts[:, 2] > 1e-3]
    uv = front @ K.astype(np.float64).T
    uv = uv[:, :2] / uv[:, 2:]
    lo, hi = np.clip(uv.min(0), 0, [hw[1], hw[0]]), np.clip(uv.max(0), 0, [hw[1], hw[0]])
    return kp, box_seg, np.concatenate([lo, hi]).astype(np.float32), verts, mask, K, hw


def test_stored_rows_equal_the_per_sample_computation_they_replace(rendered):
    man = json.loads((rendered / "manifest.json").read_text())
    assert man["annotations"] == 1
    (seg,) = man["segments"]
    fids = man["segments"][seg]["frame_ids"]
    checked = {"kp": 0, "seg": 0}
    for view in ("follow", "ego", "orbit_0"):
        rows = _rows(rendered, seg, view)
        for t, fid in enumerate(fids):
            kp, box_seg, box_v, *_ = _old_labels(rendered, seg, view, t, fid)
            np.testing.assert_array_equal(rows["keypoints2d"][t][:, 2], kp[:, 2])
            assert np.abs(rows["keypoints2d"][t] - kp).max() <= 1e-4, (view, t)
            if box_seg is None:
                assert np.isnan(rows["box_seg"][t]).all()
            else:
                np.testing.assert_array_equal(rows["box_seg"][t], box_seg)
                checked["seg"] += 1
            assert np.abs(rows["box_vertices"][t] - box_v).max() <= 1e-3
            checked["kp"] += int(kp[:, 2].sum())
    assert checked["kp"] >= 30 and checked["seg"] >= 3, checked


def test_visible_fraction_against_a_ray_cast_of_the_body_alone(rendered):
    """Human pixels of the seg PNG / pixels whose centre ray hits the posed body mesh (numpy Moller-Trumbore,
    trumans_vision.geometry.ray_mesh_hits: not the rasterizer)."""
    from trumans_vision.body import BodyModel
    from trumans_vision.geometry import ray_mesh_hits

    man = json.loads((rendered / "manifest.json").read_text())
    (seg,) = man["segments"]
    fid = man["segments"][seg]["frame_ids"][0]
    faces = BodyModel("smplx", gender="male").faces.numpy()
    for view in ("follow", "orbit_0"):
        frac = _rows(rendered, seg, view)["visible_fraction"][0]
        _, _, box_v, verts, mask, K, hw = _old_labels(rendered, seg, view, 0, fid)
        x0, y0, x1, y1 = (int(np.floor(box_v[0])), int(np.floor(box_v[1])), int(np.ceil(box_v[2])),
                          int(np.ceil(box_v[3])))
        ys, xs = np.mgrid[y0:y1, x0:x1]
        d = np.stack([(xs.ravel() + 0.5 - K[0, 2]) / K[0, 0], (ys.ravel() + 0.5 - K[1, 2]) / K[1, 1],
                      np.ones(xs.size)], 1)
        alone = int(np.isfinite(ray_mesh_hits(np.zeros_like(d), d, verts, faces, chunk=4096)).sum())
        ref = mask.sum() / alone
        assert alone > 50 and abs(float(frac) - ref) < 0.03, (view, frac, ref, alone)
    assert np.isnan(_rows(rendered, seg, "ego")["visible_fraction"]).all()  # the head camera sees no body


def test_a_sample_reads_rows_decodes_only_the_asked_files_and_poses_nothing(rendered, tmp_path):
    from trumans_vision.loaders import TrumansFrames

    copy = tmp_path / "copy"
    shutil.copytree(rendered, copy)
    for m in ("depth", "seg"):  # the old loader decoded both for every sample (box, keypoint occlusion)
        for p in copy.glob(f"*/*/{m}/*"):
            p.unlink()
    full = TrumansFrames(rendered, views=("follow", "ego", "orbit_0"), modalities=("rgb", "depth", "seg"))
    for bbox in ("auto", "vertices"):
        ds = TrumansFrames(copy, views=("follow", "ego", "orbit_0"), modalities=("rgb",), bbox=bbox)
        ref = TrumansFrames(rendered, views=("follow", "ego", "orbit_0"), modalities=("rgb",), bbox=bbox)
        for i in range(len(ds)):
            assert _smplx_calls(lambda i=i, ds=ds: ds[i]) == []
            s, r = ds[i], ref[i]
            for k in ("image", "keypoints2d", "bbox", "K", "contact"):
                assert torch.equal(s[k], r[k]), k
            assert torch.equal(s["body"]["transl"], full[i]["body"]["transl"])
    assert "lbs" in _smplx_calls(lambda: ds.posed_vertices(0))  # vertices are posed when asked for
    a = ds.annotations(0)
    assert set(a) == {"global_orient", "transl", "keypoints2d", "box_seg", "box_vertices", "visible_fraction"}
