"""TrumansFrames over a rendered dataset written by the real job from the synthetic release."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import torch

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

KEYS = ("global_orient", "body_pose", "left_hand_pose", "right_hand_pose", "jaw_pose", "expression", "betas",
        "transl")


@pytest.fixture(scope="module")
def body():
    from trumans_vision.body import BodyModel

    torch.set_num_threads(1)
    return BodyModel("smplx", gender="male")


@pytest.fixture(scope="module")
def rendered(trumans_synth, tmp_path_factory, body):
    from trumans_vision.renderers.job import render_release

    out = tmp_path_factory.mktemp("frames") / "rendered"
    segs = [s["name"] for s in trumans_synth.segments[:2]]
    render_release(trumans_synth.root, out, views="follow,ego", modalities=("rgb", "depth", "seg"), every=20,
                   scale=0.25, segments=segs, body_model=body, progress=False)
    return out


def test_index_and_schema(rendered):
    from trumans_vision.loaders import TrumansFrames
    from trumans_vision.sample import validate_sample

    ds = TrumansFrames(rendered, views=("follow", "ego"))
    assert len(ds) == 2 * 2 * 2  # segments x views x frames
    assert repr(ds).splitlines()[:2] == ["Dataset TrumansFrames", "    Number of datapoints: 8"]
    s = ds[0]
    validate_sample(s)
    assert s["image"].shape == (3, 121, 162) and s["image"].dtype == torch.uint8
    assert bool(s["has_depth"]) and bool(s["has_segmentation"]) and bool(s["has_contact"])
    assert s["contact"].shape == (10475,)
    assert s["meta"]["dataset"] == "trumans" and s["meta"]["view"] == "follow" and s["meta"]["frame"] == 0


def test_pixels_equal_the_files(rendered):
    from trumans_vision.io import read_exr, read_png16
    from trumans_vision.loaders.trumans_frames import TrumansFrames

    ds = TrumansFrames(rendered, views=("ego",))
    s = ds[1]
    seg, fid = s["meta"]["sequence"], s["meta"]["frame"]
    base = rendered / seg / "ego"
    bgr = cv2.imread(str(base / "rgb" / f"{fid:06d}.jpg"))
    assert torch.equal(s["image"], torch.from_numpy(bgr[:, :, ::-1].copy()).permute(2, 0, 1))  # RGB, not BGR
    assert torch.equal(s["depth"][0], torch.from_numpy(read_exr(base / "depth" / f"{fid:06d}.exr")[:, :, 0]))
    seg_png = read_png16(base / "seg" / f"{fid:06d}.png").astype(np.int32)
    assert torch.equal(s["segmentation"], torch.from_numpy(seg_png))
    arr = rendered / seg / "arrays"  # format version 2, read with plain numpy
    t = list(np.load(arr / "frame_ids.npy")).index(fid)
    np.testing.assert_allclose(s["world_to_cam"].numpy(), np.load(arr / "cam.ego.world_to_cam.npy")[t], atol=1e-6)
    np.testing.assert_allclose(s["K"].numpy(), json.loads((arr / "meta.json").read_text())["K"]["ego"], atol=1e-5)
    inst = json.loads(s["meta"]["instances"])
    assert inst["1"]["class"] == "human"


def test_camera_frame_body_reproduces_the_rendered_body(rendered, body):
    from trumans_vision.loaders.trumans_frames import TrumansFrames

    ds = TrumansFrames(rendered, views=("follow", "ego"))
    for i in (1, 6):
        s = ds[i]
        seg = s["meta"]["sequence"]
        arr = rendered / seg / "arrays"
        blocks = json.loads((arr / "meta.json").read_text())["body_blocks"]
        rows = np.load(arr / "body.npy")
        t = list(np.load(arr / "frame_ids.npy")).index(s["meta"]["frame"])
        with torch.no_grad():
            world = {k: torch.from_numpy(rows[t:t + 1, blocks[k][0]:blocks[k][1]]) for k in KEYS}
            vw = body(world).vertices[0].double()
            vc = body({k: s["body"][k][None] for k in KEYS}).vertices[0].double()
        T = s["world_to_cam"].double()
        assert (vw @ T[:3, :3].T + T[:3, 3] - vc).abs().max() < 1e-4
        # the wrong reading (world parameters left as they are) is far off
        assert (vw - vc).abs().max() > 0.5


def test_bbox_is_the_human_segment(rendered):
    from trumans_vision.loaders.trumans_frames import TrumansFrames

    s = TrumansFrames(rendered, views=("follow",))[1]
    ys, xs = np.nonzero(s["segmentation"].numpy() == 1)
    assert len(xs) > 20
    np.testing.assert_array_equal(s["bbox"].numpy(), [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1])
    # the projected-vertex box contains the visible human pixels (up to a pixel)
    sv = TrumansFrames(rendered, views=("follow",), bbox="vertices")[1]
    x0, y0, x1, y1 = sv["bbox"].numpy()
    assert x0 <= xs.min() + 1 and y0 <= ys.min() + 1 and x1 >= xs.max() and y1 >= ys.max()


def test_contact_and_rethreshold(rendered):
    from trumans_vision.contact.sdf import unpack_labels
    from trumans_vision.loaders.trumans_frames import TrumansFrames

    ds = TrumansFrames(rendered, views=("follow",))
    s = ds[1]
    arr = rendered / s["meta"]["sequence"] / "arrays"
    c = {"labels": np.load(arr / "contact.labels.npy"), "signed": np.load(arr / "contact.signed.npy")}
    t = list(np.load(arr / "frame_ids.npy")).index(s["meta"]["frame"])
    np.testing.assert_array_equal(s["contact"].numpy(), unpack_labels(c["labels"], 10475)[t])
    assert s["contact"].sum() > 0
    loose = TrumansFrames(rendered, views=("follow",), contact_threshold=0.05)[1]
    assert loose["contact"].sum() >= s["contact"].sum()
    np.testing.assert_array_equal(loose["contact"].numpy(), c["signed"][t].astype(np.float32) < 0.05)
    with pytest.raises(ValueError, match="contact_threshold"):
        TrumansFrames(rendered, contact_threshold=0.2)


def test_dataloader_two_workers_matches_direct_indexing(rendered):
    from trumans_vision.loaders.trumans_frames import TrumansFrames

    ds = TrumansFrames(rendered, views=("follow", "ego"))
    dl = torch.utils.data.DataLoader(ds, batch_size=4, num_workers=2)
    batches = list(dl)
    assert sum(len(b["image"]) for b in batches) == len(ds)
    direct = [ds[i] for i in range(4)]
    assert torch.equal(batches[0]["image"], torch.stack([d["image"] for d in direct]))
    assert torch.equal(batches[0]["contact"], torch.stack([d["contact"] for d in direct]))
    assert torch.allclose(batches[0]["body"]["transl"], torch.stack([d["body"]["transl"] for d in direct]))


def test_smpl_topology(rendered):
    from trumans_vision.loaders.trumans_frames import TrumansFrames
    from trumans_vision.sample import validate_sample

    s = TrumansFrames(rendered, views=("follow",), body_model="smpl")[1]
    validate_sample(s)
    assert s["body"]["body_model"] == "smpl" and s["body"]["body_pose"].shape == (69,)
    assert s["contact"].shape == (6890,) and s["contact"].sum() > 0
    x = TrumansFrames(rendered, views=("follow",))[1]
    assert torch.equal(s["body"]["body_pose"][:63], x["body"]["body_pose"])
    assert torch.equal(s["body"]["body_pose"][63:], torch.zeros(6))


def test_errors_and_splits(rendered, tmp_path):
    from trumans_vision.loaders.trumans_frames import TrumansFrames

    with pytest.raises(ValueError, match="views: expected one of follow, ego"):
        TrumansFrames(rendered, views=("orbit_0",))
    with pytest.raises(ValueError, match="modalities"):
        TrumansFrames(rendered, modalities=("rgb", "normal"))
    with pytest.raises(ValueError, match="split"):
        TrumansFrames(rendered, split="test")
    with pytest.raises(FileNotFoundError, match="manifest"):
        TrumansFrames(tmp_path)
    a = TrumansFrames(rendered, split="train")
    b = TrumansFrames(rendered, split="val")
    assert len(a) + len(b) == len(TrumansFrames(rendered))
    assert not set(a.segments) & set(b.segments)
