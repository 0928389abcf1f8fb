"""RICH on a fixture in the release layout (XML calibration, PCA hands, contact pickle + green OBJ)."""

import shutil

import numpy as np
import pytest
import torch

from tests.fixtures.peers import marker_centroid, write_rich
from trumans_vision._checks import DataError
from trumans_vision.sample import validate_sample

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def rich(tmp_path_factory):
    root = tmp_path_factory.mktemp("rich")
    return root, write_rich(root, "train")


def _pose(kind, gender, body):
    from trumans_vision.loaders._peer_common import body_model

    params = {k: v.reshape(1, -1).float() for k, v in body.items() if isinstance(v, torch.Tensor)}
    with torch.no_grad():
        out = body_model(kind, gender)(params)
    return out.vertices[0].double(), out.joints[0].double()


def _proj(p, K):
    uvw = p @ K.double().T
    return uvw[..., :2] / uvw[..., 2:]


def test_samples_validate_and_match(rich):
    from trumans_vision.loaders.rich import RICH

    root, truth = rich
    ds = RICH(root, "train")
    assert len(ds) == 2 * 2 * 2  # sequences x frames x cameras
    for i in range(len(ds)):
        s = ds[i]
        validate_sample(s)
        cam = int(s["meta"]["view"][4:6])
        t = truth[(s["meta"]["sequence"], s["meta"]["frame"])]
        c = t["cams"][cam]
        h, w = s["image"].shape[1:]
        assert (w, h) == (round(4112 * c["scale"]), round(3008 * c["scale"]))
        K_expect = c["K"].copy()
        K_expect[:2, 2] += 0.5
        K_expect[:2] *= c["scale"]  # rescaled to the downsampled images
        assert torch.allclose(s["K"].double(), torch.tensor(K_expect), atol=1e-4)
        assert torch.allclose(s["world_to_cam"].double(), torch.tensor(c["world_to_cam"]), atol=1e-6)
        # camera-frame body == world_to_cam applied to the reference-frame (camera 0) body
        b = t["body"]
        world = {k: torch.tensor(b[k]) for k in ("global_orient", "body_pose", "betas", "transl")}
        world.update({k: s["body"][k] for k in ("left_hand_pose", "right_hand_pose", "jaw_pose", "expression")})
        vw, _ = _pose("smplx", "neutral", world)
        vc, jc = _pose("smplx", "neutral", s["body"])
        T = torch.tensor(c["world_to_cam"])
        assert (vc - (vw @ T[:3, :3].T + T[:3, 3])).abs().max() < 1e-5
        pel = _proj(jc[:1], s["K"])[0]
        assert (pel - torch.tensor(c["pelvis_cv"] + 0.5)).abs().max() < 0.5 * 1e-2
        tol = 0.35 if (s["meta"]["sequence"].startswith("Gym") and cam == 1) else 0.2  # resampled when undistorted
        assert (pel - torch.tensor(marker_centroid(s["image"], pel))).abs().max() < tol
        assert bool(s["has_contact"]) and torch.equal(s["contact"], torch.tensor(t["contact_smplx"]))
        assert not bool(s["has_keypoints2d"])


def test_distorted_images_are_undistorted_to_the_pinhole_K(rich):
    from trumans_vision.loaders.rich import RICH

    root, _ = rich
    on, off = (RICH(root, "train", cameras=[1], undistort=u) for u in (True, False))
    i = next(j for j in range(len(on)) if on[j]["meta"]["sequence"].startswith("Gym"))
    a, b = on[i], off[i]
    assert torch.equal(a["K"], b["K"])
    _, jc = _pose("smplx", "neutral", a["body"])
    pel = _proj(jc[:1], a["K"])[0]
    near = torch.tensor(marker_centroid(a["image"], pel))
    assert (pel - near).norm() < 0.35  # after undistortion the marker is at the pinhole projection
    far = marker_centroid(b["image"], pel, radius=30)
    assert (pel - torch.tensor(far)).norm() > 2.0  # the raw image has it where the lens put it


def test_image_extension_per_capture_and_camera_filter(rich):
    from trumans_vision.loaders.rich import RICH

    root, _ = rich
    ds = RICH(root, "train", cameras=[1])
    assert len(ds) == 4
    exts = {ds.image_path(i).parent.parent.name: ds.image_path(i).suffix for i in range(len(ds))}
    assert exts == {"Pavallion_003_yoga": ".png", "Gym_010_pushup": ".jpg"}
    assert {ds[i]["meta"]["view"] for i in range(len(ds))} == {"cam_01/003", "cam_01/010"}


def test_pca_hands_match_smplx_with_pca(rich):
    """The expanded 45-value hands pose the same mesh as smplx's own PCA path (flat_hand_mean=False)."""
    import smplx

    from trumans_vision.body import mannequin_dir
    from trumans_vision.loaders.rich import RICH

    root, truth = rich
    s = RICH(root, "train", cameras=[0])[0]  # camera 0 = reference frame: parameters as in the file
    b = truth[(s["meta"]["sequence"], s["meta"]["frame"])]["body"]
    m = smplx.create(str(mannequin_dir()), model_type="smplx", gender="neutral", use_pca=True, num_pca_comps=12,
                     flat_hand_mean=False)
    with torch.no_grad():
        ref = m(**{k: torch.tensor(b[k], dtype=torch.float32).reshape(1, -1) for k in
                   ("global_orient", "body_pose", "betas", "transl", "left_hand_pose", "right_hand_pose",
                    "jaw_pose", "expression")}).vertices[0].double()
    vc, _ = _pose("smplx", "neutral", s["body"])
    assert (vc - ref).abs().max() < 1e-5
    assert s["body"]["left_hand_pose"].shape == (45,)


def test_contact_in_both_topologies(rich, tmp_path):
    from trumans_vision.loaders.rich import RICH

    root, truth = rich
    s = RICH(root, "train", body_model="smpl")[0]
    validate_sample(s)
    t = truth[(s["meta"]["sequence"], s["meta"]["frame"])]
    assert s["body"]["body_model"] == "smpl" and torch.equal(s["contact"], torch.tensor(t["contact_smpl"]))
    # without the OBJ the SMPL-X labels come from the SMPL pickle through VertexTransfer
    copy = tmp_path / "rich"
    shutil.copytree(root, copy)
    for obj in (copy / "data" / "human_scene_contact").rglob("*.obj"):
        obj.unlink()
    s2 = RICH(copy, "train")[0]
    agree = float((s2["contact"] == torch.tensor(t["contact_smplx"])).float().mean())
    assert bool(s2["has_contact"]) and agree > 0.97


def test_calibration_parsing_and_errors(tmp_path, rich):
    from trumans_vision.loaders.rich import RICH, read_calibration

    root, _ = rich
    xml = (root / "data" / "scan_calibration" / "Pavallion" / "calibration" / "001.xml").read_text()
    p = tmp_path / "001.xml"
    p.write_text(xml.replace("<data>\n    0 0</data>", "<data>\n    -0.12 0.034</data>"))
    c = read_calibration(p)
    assert np.allclose(c["dist"], [-0.12, 0.034]) and c["K"][0, 0] == 4800.0
    assert np.allclose(c["world_to_cam"][3], [0, 0, 0, 1])
    p.write_text(xml.replace("Intrinsics", "Intrinsix"))
    with pytest.raises(DataError, match=r"001\.xml: missing element Intrinsics/data"):
        read_calibration(p)
    with pytest.raises(ValueError, match="split: expected one of train, val, test"):
        RICH(root, "training")


def test_missing_body_key_names_file_and_key(rich, tmp_path):
    import pickle

    from trumans_vision.loaders.rich import RICH

    root, _ = rich
    copy = tmp_path / "rich"
    shutil.copytree(root, copy)
    pkl = copy / "data" / "bodies" / "train" / "Gym_010_pushup" / "00000" / "010.pkl"
    with open(pkl, "rb") as f:
        d = pickle.load(f)
    del d["transl"]
    with open(pkl, "wb") as f:
        pickle.dump(d, f, protocol=2)
    with pytest.raises(DataError, match=r"010\.pkl: missing key 'transl'"):  # found when the index is built
        RICH(copy, "train", cameras=[0])
