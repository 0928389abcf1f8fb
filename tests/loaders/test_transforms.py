"""Flip-aware transforms: K/keypoints/labels follow the pixels, flips are involutions, batched == per sample."""

import numpy as np
import pytest
import torch
from torch.utils.data import default_collate

from tests.fixtures.peers import marker_centroid, write_pw3d, write_rich
from trumans_vision.loaders.transforms import (
    COCO18_FLIP,
    ColorJitter,
    Compose,
    CropAroundBox,
    RandomHorizontalFlip,
    Resize,
    crop_box,
    crop_resize,
    hflip,
)
from trumans_vision.sample import make_sample, validate_sample

torch.set_num_threads(1)


def _synthetic(h=40, w=60, seed=0):
    g = torch.Generator().manual_seed(seed)
    img = torch.randint(0, 256, (3, h, w), dtype=torch.uint8, generator=g)
    depth = torch.rand(1, h, w, generator=g) * 3
    depth[:, :5] = 0
    seg = torch.randint(0, 4, (h, w), generator=g).to(torch.int32)
    kp = torch.zeros(18, 3)
    kp[:14, 0] = torch.linspace(10, 50, 14)
    kp[:14, 1] = torch.linspace(5, 35, 14)
    kp[:14, 2] = 0.9
    K = torch.tensor([[50.0, 0.3, 31.0], [0.0, 52.0, 19.0], [0.0, 0.0, 1.0]])
    return make_sample(image=img, K=K, world_to_cam=torch.eye(4), body=None, bbox=torch.tensor([10.0, 5, 50, 35]),
                       dataset="synthetic", sequence="s", frame=0, body_model="smpl", depth=depth, segmentation=seg,
                       keypoints2d=kp, contact=torch.zeros(6890))


def test_crop_resize_moves_K_keypoints_and_boxes_exactly():
    s = _synthetic()
    box = torch.tensor([8.0, 4.0, 28.0, 24.0])  # 20 x 20 -> 40 x 40: scale 2
    out = crop_resize(s, box, (40, 40))
    validate_sample(out)
    p = torch.tensor([[0.3, -0.1, 2.0]])
    uv0 = (p @ s["K"].T)[:, :2] / 2.0
    uv1 = (p @ out["K"].T)[:, :2] / 2.0
    assert torch.allclose(uv1, (uv0 - box[:2]) * 2, atol=1e-5)
    assert torch.allclose(out["keypoints2d"][:14, :2], (s["keypoints2d"][:14, :2] - box[:2]) * 2, atol=1e-5)
    assert torch.equal(out["keypoints2d"][14:], torch.zeros(4, 3))
    assert torch.allclose(out["bbox"], torch.tensor([4.0, 2.0, 40.0, 40.0]))  # clipped to the crop
    # scale 2, nearest: output pixel (i, j) takes source pixel (8 + i // 2, 4 + j // 2): values copied exactly
    seg = s["segmentation"][4:24, 8:28].repeat_interleave(2, 0).repeat_interleave(2, 1)
    assert torch.equal(out["segmentation"], seg)
    assert torch.equal(out["depth"], s["depth"][:, 4:24, 8:28].repeat_interleave(2, 1).repeat_interleave(2, 2))
    # integer-aligned crop at scale 1 copies the image exactly; outside the image is zero
    same = crop_resize(s, torch.tensor([-4.0, 0.0, 36.0, 40.0]), (40, 40))
    assert torch.equal(same["image"][:, :, 4:], s["image"][:, :, :36]) and same["image"][:, :, :4].eq(0).all()
    assert same["depth"][:, :, :4].eq(0).all() and same["segmentation"][:, :4].eq(0).all()


def test_crop_box_and_resize():
    bb = torch.tensor([10.0, 20.0, 30.0, 60.0])
    box = crop_box(bb, (64, 32), scale=1.5)
    assert torch.allclose(box, torch.tensor([-10.0, -20.0, 50.0, 100.0]))  # 60 wide, 120 tall, centred
    boxes = crop_box(bb.expand(100, 4), (32, 32), scale=1.0, scale_jitter=0.2, shift_jitter=0.1)
    side = boxes[:, 2] - boxes[:, 0]
    assert side.min() >= 32 - 1e-4 and side.max() <= 48 + 1e-4 and side.std() > 0
    s = Resize((20, 30))(_synthetic())
    assert s["image"].shape == (3, 20, 30) and torch.allclose(s["K"][0, 0], torch.tensor(25.0))


def test_colour_jitter_only_touches_the_image():
    s = _synthetic()
    torch.manual_seed(0)
    out = ColorJitter(0.5, 0.5, 0.5, 0.1)(s)
    assert out["image"].dtype == torch.uint8 and not torch.equal(out["image"], s["image"])
    for k in ("K", "depth", "segmentation", "keypoints2d", "bbox"):
        assert torch.equal(out[k], s[k])
    assert torch.equal(ColorJitter()(s)["image"], s["image"])


# ---------------------------------------------------------------------------------------------------
# flips (need the body models)
# ---------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def samples(tmp_path_factory):
    from trumans_vision.loaders.pw3d import PW3D
    from trumans_vision.loaders.rich import RICH

    root = tmp_path_factory.mktemp("peers")
    write_pw3d(root / "3dpw", "test", sequences=("s0",), n_frames=2)
    write_rich(root / "rich", "train")
    return PW3D(root / "3dpw", "test")[0], RICH(root / "rich", "train", cameras=[1])[0]


def _pose(body):
    from trumans_vision.loaders._peer_common import body_model

    params = {k: v.reshape(1, -1).float() for k, v in body.items() if isinstance(v, torch.Tensor)}
    with torch.no_grad():
        out = body_model(body["body_model"], body["gender"])(params)
    return out.vertices[0].double(), out.joints[0].double()


def _proj(p, K):
    uvw = p @ K.double().T
    return uvw[..., :2] / uvw[..., 2:]


def _close(a, b, atol=1e-5):
    if isinstance(a, dict):
        return all(_close(a[k], b[k], atol) for k in a)
    if isinstance(a, torch.Tensor):
        return a.shape == b.shape and bool(torch.allclose(a.double(), b.double(), atol=atol))
    return a == b


def test_flip_twice_is_the_identity(samples):
    for s in samples:
        twice = hflip(hflip(s))
        validate_sample(twice)
        for k in ("image", "depth", "segmentation", "contact", "keypoints2d"):
            assert torch.equal(twice[k], s[k]), k
        assert _close(twice["body"], s["body"], 1e-5)
        assert _close(twice["K"], s["K"]) and _close(twice["world_to_cam"], s["world_to_cam"])
        assert _close(twice["bbox"], s["bbox"])


def test_flipped_sample_projects_onto_flipped_pixels(samples):
    from trumans_vision.body import flip_map

    for s in samples:
        f = hflip(s)
        validate_sample(f)
        w = s["image"].shape[-1]
        v0, j0 = _pose(s["body"])
        v1, j1 = _pose(f["body"])
        pel0, pel1 = _proj(j0[:1], s["K"])[0], _proj(j1[:1], f["K"])[0]
        assert abs(float(pel1[0] - (w - pel0[0]))) < 1e-3 and abs(float(pel1[1] - pel0[1])) < 1e-3
        # ... and onto the marker of the flipped image
        assert (pel1 - torch.tensor(marker_centroid(f["image"], pel1))).abs().max() < 0.2
        # the whole mesh is mirrored: flipped vertex i = mirror of original vertex flip_map[i]
        mirror = torch.tensor([-1.0, 1.0, 1.0], dtype=torch.float64)
        vmap = torch.as_tensor(flip_map(s["body"]["body_model"]))
        assert (v1 - v0[vmap] * mirror).abs().max() < 1e-4
        # world points seen by the flipped camera land on the flipped pixels too (world_to_cam is mirrored)
        Tw = torch.linalg.inv(s["world_to_cam"].double())
        X = torch.tensor([[0.3, -0.2, 4.0], [-0.5, 0.4, 6.0]], dtype=torch.float64) @ Tw[:3, :3].T + Tw[:3, 3]
        c0 = X @ s["world_to_cam"].double()[:3, :3].T + s["world_to_cam"].double()[:3, 3]
        c1 = X @ f["world_to_cam"].double()[:3, :3].T + f["world_to_cam"].double()[:3, 3]
        assert torch.allclose(_proj(c1, f["K"])[:, 0], w - _proj(c0, s["K"])[:, 0], atol=1e-3)


def test_flipped_keypoints_follow_the_flipped_joints(samples):
    s = samples[0]  # 3DPW: COCO-18 keypoints from the joints
    f = hflip(s)
    _, j1 = _pose(f["body"])
    kp = f["keypoints2d"].double()
    for joint, coco in ((1, 11), (2, 8), (16, 5), (17, 2), (4, 12), (5, 9)):
        assert (_proj(j1[joint:joint + 1], f["K"])[0] - kp[coco, :2]).norm() < 0.5, (joint, coco)
    w = s["image"].shape[-1]
    assert torch.allclose(kp[list(COCO18_FLIP), 0][:14], (w - s["keypoints2d"][:14, 0]).double(), atol=1e-4)


def test_flipped_contact_uses_the_symmetry_map(samples):
    from trumans_vision.body import body_part_vertices

    s = samples[1]  # RICH: contact on both soles of SMPL-X
    parts = body_part_vertices("smplx")
    lab = torch.zeros(10475)
    lab[torch.as_tensor(parts["left_foot_sole"])] = 1
    s = dict(s, contact=lab)
    f = hflip(s)
    right = torch.zeros(10475, dtype=torch.bool)
    right[torch.as_tensor(parts["right_foot_sole"])] = True
    assert float(f["contact"][right].mean()) > 0.9 and float(f["contact"][~right].sum()) < 0.1 * right.sum()


def test_batched_flip_equals_per_sample(samples):
    s = samples[0]
    batch = default_collate([s, s])
    out = hflip(batch, torch.tensor([True, False]))
    one = hflip(s)
    for k in ("image", "K", "keypoints2d", "contact", "world_to_cam", "bbox"):
        assert torch.allclose(out[k][0].double(), one[k].double(), atol=1e-6), k
        assert torch.equal(out[k][1], batch[k][1]), k
    assert _close({k: v[0] for k, v in out["body"].items() if isinstance(v, torch.Tensor)},
                  {k: v for k, v in one["body"].items() if isinstance(v, torch.Tensor)}, 1e-6)
    # crop + resize batched == per sample
    box = crop_box(batch["bbox"], (48, 48), 1.3)
    cb = crop_resize(batch, box, (48, 48))
    c1 = crop_resize(s, box[0], (48, 48))  # OpenCV per sample, kornia batched: within one grey level
    assert (cb["image"][0].int() - c1["image"].int()).abs().max() <= 1 and torch.allclose(cb["K"][0], c1["K"])


def test_composed_pipeline_on_a_sample_and_a_batch(samples):
    t = Compose([CropAroundBox((64, 64), scale=1.3, scale_jitter=0.1, shift_jitter=0.05), ColorJitter(0.2, 0.2),
                 RandomHorizontalFlip(0.5)])
    torch.manual_seed(3)
    out = t(samples[0])
    validate_sample(out)
    assert out["image"].shape == (3, 64, 64)
    b = t(default_collate([samples[0]] * 3))
    assert b["image"].shape == (3, 3, 64, 64) and b["contact"].shape == (3, 6890)
    assert "CropAroundBox" in repr(t)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_batched_transforms_on_the_gpu(samples):
    batch = {k: v for k, v in default_collate([samples[0]] * 2).items()}

    def to(x):
        if isinstance(x, torch.Tensor):
            return x.cuda()
        return {k: to(v) for k, v in x.items()} if isinstance(x, dict) else x

    g = to(batch)
    out = hflip(crop_resize(g, crop_box(g["bbox"], (64, 64)), (64, 64)))
    ref = hflip(crop_resize(batch, crop_box(batch["bbox"], (64, 64)), (64, 64)))
    assert out["image"].is_cuda
    assert (out["image"].cpu().int() - ref["image"].int()).abs().max() <= 1
    assert torch.allclose(out["body"]["transl"].cpu(), ref["body"]["transl"], atol=1e-5)
    assert np.allclose(out["K"].cpu().numpy(), ref["K"].numpy(), atol=1e-4)


def test_damon_extras_follow_crops_and_flips(tmp_path):
    import json

    from tests.fixtures.peers import write_damon
    from trumans_vision.body import flip_map
    from trumans_vision.loaders.damon import DAMON

    write_damon(tmp_path, n=1)
    s = DAMON(tmp_path, "train", extras=True)[0]
    f = hflip(s)
    assert torch.equal(f["extra"]["polygon_mask"], s["extra"]["polygon_mask"].flip(-1))
    vmap = flip_map("smpl")
    obj0, obj1 = json.loads(s["extra"]["objectwise"]), json.loads(f["extra"]["objectwise"])
    assert obj1["cup"] == [int(vmap[i]) for i in obj0["cup"]]
    lab = torch.zeros(6890)
    lab[obj1["cup"]] = 1
    assert torch.equal(lab, f["contact"] * lab)  # the flipped object contact is part of the flipped contact
    back = hflip(f)
    assert back["extra"]["objectwise"] == s["extra"]["objectwise"]
    c = crop_resize(s, torch.tensor([0.0, 0.0, 50.0, 60.0]), (120, 100))  # scale 2, nearest
    m = s["extra"]["polygon_mask"][:60, :50].repeat_interleave(2, 0).repeat_interleave(2, 1)
    assert torch.equal(c["extra"]["polygon_mask"], m) and c["extra"]["polygon_mask"].dtype == torch.uint8


def test_crop_around_box_without_a_box_resizes_the_whole_image():
    """A sample without a person (has_bbox False) is not cropped to a 1-pixel box: the whole image is
    resized into the output, padded to its aspect ratio; the box stays zeros and has_bbox False."""
    s = _synthetic()
    none = make_sample(**{**_args(s), "bbox": None})
    assert not none["has_bbox"] and none["bbox"].eq(0).all()
    zero_area = make_sample(**{**_args(s), "bbox": torch.zeros(4)})  # what TRUMANS gave for an unseen person
    assert not zero_area["has_bbox"]
    out = CropAroundBox((40, 60), scale=1.2, scale_jitter=0.3, shift_jitter=0.2)(none)
    validate_sample(out)
    assert torch.equal(out["image"], s["image"])  # 40 x 60 -> 40 x 60: the image itself
    assert torch.equal(out["K"], s["K"]) and not out["has_bbox"] and out["bbox"].eq(0).all()
    # 40 x 60 into 60 x 60: padded by 10 rows above and below, nothing cropped
    sq = CropAroundBox((60, 60))(none)
    assert torch.equal(sq["image"][:, 10:50], s["image"]) and sq["image"][:, :10].eq(0).all()
    assert torch.equal(sq["segmentation"][10:50], s["segmentation"])
    # a batch mixing a sample with a box and one without: each handled on its own
    batch = default_collate([s, none])
    bout = CropAroundBox((40, 60))(batch)
    assert torch.equal(bout["image"][1], s["image"]) and bout["has_bbox"].tolist() == [True, False]
    one = CropAroundBox((40, 60))(s)  # per sample: OpenCV; the batch: kornia (within one grey level)
    assert (bout["image"][0].int() - one["image"].int()).abs().max() <= 1
    assert bout["bbox"][1].eq(0).all() and (bout["bbox"][0] > 0).any()
    flipped = hflip(none)
    assert flipped["bbox"].eq(0).all() and not flipped["has_bbox"]


def _args(s):
    return dict(image=s["image"], K=s["K"], world_to_cam=s["world_to_cam"], body=None, bbox=s["bbox"],
                dataset="synthetic", sequence="s", frame=0, body_model="smpl", depth=s["depth"],
                segmentation=s["segmentation"], keypoints2d=s["keypoints2d"], contact=s["contact"])


# ---------------------------------------------------------------------------------------------------
# the per-sample OpenCV crop against independent numpy references
# ---------------------------------------------------------------------------------------------------
def _source_index(box, size):
    """Source pixel-index coordinates (H', W', 2) of each output pixel of a crop of ``box`` to ``size``
    (output pixel centre q + 0.5 maps to x0 + (q + 0.5) (x1 - x0) / W)."""
    (x0, y0, x1, y1), (h, w) = [float(v) for v in box], size
    qx, qy = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    return np.stack([x0 + qx * (x1 - x0) / w - 0.5, y0 + qy * (y1 - y0) / h - 0.5], -1)


def _bilinear_ref(img, p):
    """Bilinear samples (float) of ``img`` (H, W, C) at index coordinates ``p`` (..., 2), zero outside."""
    h, w = img.shape[:2]
    x, y = p[..., 0], p[..., 1]
    xf, yf = np.floor(x).astype(int), np.floor(y).astype(int)
    out = np.zeros(p.shape[:-1] + img.shape[2:])
    for dx in (0, 1):
        for dy in (0, 1):
            xi, yi = xf + dx, yf + dy
            wgt = (1 - np.abs(x - xi)) * (1 - np.abs(y - yi))
            ok = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
            v = np.zeros(out.shape)
            v[ok] = img[yi[ok], xi[ok]]
            out += (wgt * ok)[..., None] * v if img.ndim == 3 else wgt * ok * v
    return out


def test_cv2_crop_matches_numpy_bilinear_and_nearest_references():
    s = _synthetic(40, 60, seed=4)
    box = torch.tensor([7.3, 3.1, 41.9, 30.2])
    size = (36, 48)
    out = crop_resize(s, box, size)
    validate_sample(out)
    p = _source_index(box, size)
    ref = _bilinear_ref(s["image"].permute(1, 2, 0).numpy().astype(np.float64), p)
    assert np.abs(out["image"].permute(1, 2, 0).numpy() - np.rint(ref)).max() <= 1  # OpenCV weighs in 1/32
    # nearest: the source pixel whose centre is nearest (away from exact ties), zero outside the image
    r = np.floor(p + 0.5).astype(int)
    tie = (np.abs(p - np.floor(p) - 0.5) < 0.01).any(-1)
    inside = (r[..., 0] >= 0) & (r[..., 0] < 60) & (r[..., 1] >= 0) & (r[..., 1] < 40)
    seg = np.where(inside, s["segmentation"].numpy()[r[..., 1].clip(0, 39), r[..., 0].clip(0, 59)], 0)
    dep = np.where(inside, s["depth"][0].numpy()[r[..., 1].clip(0, 39), r[..., 0].clip(0, 59)], 0)
    assert (out["segmentation"].numpy() == seg)[~tie].all() and out["segmentation"].dtype == torch.int32
    assert (out["depth"][0].numpy() == dep)[~tie].all()
    lin = crop_resize(s, box, size, depth_mode="linear")["depth"][0].numpy()
    assert np.abs(lin - _bilinear_ref(s["depth"][0].numpy().astype(np.float64), p)).max() < 1e-4


def test_cv2_crop_shrinking_averages_blocks_and_keeps_keypoints_on_the_pixels():
    g = np.random.default_rng(0)
    img = g.integers(0, 256, (300, 400, 3), dtype=np.uint8)
    s = make_sample(image=torch.from_numpy(img).permute(2, 0, 1), K=torch.eye(3), world_to_cam=torch.eye(4),
                    body=None, bbox=torch.tensor([20.0, 10.0, 220.0, 160.0]), dataset="x", sequence="s", frame=0)
    out = crop_resize(s, torch.tensor([20.0, 10.0, 220.0, 160.0]), (30, 40))  # 5x smaller: blocks of 5 x 5
    blocks = img[10:160, 20:220].reshape(30, 5, 40, 5, 3).astype(np.float64).mean((1, 3))
    assert np.abs(out["image"].permute(1, 2, 0).numpy() - blocks).max() <= 1
    assert not bool(out["has_depth"]) and out["depth"].shape == (1, 30, 40) and out["depth"].eq(0).all()
    # a bright dot at a keypoint lands on the keypoint's new position at a non-integer shrink (3.3x)
    dot = np.zeros((300, 400, 3), np.uint8)
    dot[118:127, 250:259] = 250  # centre (254.5, 122.5) in continuous pixels
    kp = torch.zeros(18, 3)
    kp[0] = torch.tensor([254.5, 122.5, 1.0])
    s2 = make_sample(image=torch.from_numpy(dot).permute(2, 0, 1), K=torch.eye(3), world_to_cam=torch.eye(4),
                     body=None, bbox=torch.tensor([150.0, 40.0, 350.0, 240.0]), dataset="x", sequence="s", frame=0,
                     keypoints2d=kp)
    box = torch.tensor([131.0, 21.0, 368.6, 258.6])
    o2 = crop_resize(s2, box, (72, 72))
    got = marker_centroid(o2["image"], o2["keypoints2d"][0, :2].numpy(), radius=4, thresh=5.0)
    assert np.abs(got - o2["keypoints2d"][0, :2].numpy()).max() < 0.15
    assert torch.allclose(o2["keypoints2d"][0, :2], (kp[0, :2] - box[:2]) * 72 / (box[2:] - box[:2]))


def test_crop_around_box_of_one_sample_uses_the_batched_paths_box():
    s = _synthetic()
    out = CropAroundBox((48, 64), scale=1.3)(s)  # box computed in numpy for one CPU sample
    ref = crop_resize(s, crop_box(s["bbox"], (48, 64), 1.3), (48, 64))
    for k in ("image", "K", "keypoints2d", "bbox", "depth", "segmentation"):
        assert torch.equal(out[k], ref[k]), k
