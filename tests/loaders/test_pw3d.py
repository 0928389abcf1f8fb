"""PW3D on a fixture written in the exact 3DPW layout (Python-2 pickles, image files)."""

import pickle

import numpy as np
import pytest
import torch

from tests.fixtures.peers import marker_centroid, write_malicious_pickle, write_pw3d, write_py2_pickle
from trumans_vision._checks import DataError
from trumans_vision.sample import validate_sample

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def pw3d(tmp_path_factory):
    root = tmp_path_factory.mktemp("3dpw")
    truth = write_pw3d(root, "test")
    return root, truth


def _pose(kind, gender, body):
    from trumans_vision.loaders._peer_common import body_model

    bm = body_model(kind, gender)
    params = {k: v.reshape(1, -1).double().float() for k, v in body.items() if isinstance(v, torch.Tensor)}
    with torch.no_grad():
        out = bm(params)
    return out.vertices[0].double(), out.joints[0].double()


def _proj(p, K):
    uvw = p @ K.double().T
    return uvw[..., :2] / uvw[..., 2:]


def test_fixture_is_a_python2_pickle(pw3d):
    root, _ = pw3d
    path = root / "sequenceFiles" / "test" / "downtown_walk_00.pkl"
    with pytest.raises(UnicodeDecodeError):  # numpy data as py2 str: needs encoding='latin1'
        with open(path, "rb") as f:
            pickle.load(f)


def test_samples_validate_and_match_the_fixture(pw3d):
    from trumans_vision.loaders.pw3d import PW3D

    root, truth = pw3d
    ds = PW3D(root, "test")
    assert len(ds) == 3 + 2 * 3
    for i in range(len(ds)):
        s = ds[i]
        validate_sample(s)
        seq, p, f = s["meta"]["sequence"], int(s["meta"]["view"][-1]), s["meta"]["frame"]
        t, a = truth[seq], truth[seq]["actors"][p]
        K_expect = t["K"].copy()
        K_expect[:2, 2] += 0.5  # project pixel-centre convention
        assert torch.allclose(s["K"].double(), torch.tensor(K_expect), atol=1e-5)
        assert torch.allclose(s["world_to_cam"].double(), torch.tensor(t["cam_poses"][f]), atol=1e-6)
        assert s["body"]["gender"] == a["gender"] and s["body"]["body_model"] == "smpl"
        assert torch.allclose(s["body"]["betas"].double(), torch.tensor(a["betas"]), atol=1e-6)
        # camera-frame vertices == world_to_cam applied to the world-frame body
        world = {"global_orient": torch.tensor(a["poses"][f, :3]), "body_pose": torch.tensor(a["poses"][f, 3:]),
                 "betas": torch.tensor(a["betas"]), "transl": torch.tensor(a["trans"][f])}
        vw, _ = _pose("smpl", a["gender"], world)
        vc, jc = _pose("smpl", a["gender"], s["body"])
        T = torch.tensor(t["cam_poses"][f])
        assert (vc - (vw @ T[:3, :3].T + T[:3, 3])).abs().max() < 1e-5
        # the pelvis lands on the pixel written into the fixture; hips on their COCO-18 keypoints
        pel = _proj(jc[:1], s["K"])[0]
        assert (pel - torch.tensor(a["pelvis_cv"][f] + 0.5)).abs().max() < 0.5 * 1e-2
        assert (pel - torch.tensor(marker_centroid(s["image"], pel))).abs().max() < 0.15
        kp = s["keypoints2d"].double()
        if bool(s["has_keypoints2d"]):
            for joint, coco in ((1, 11), (2, 8), (16, 5), (17, 2)):
                assert (_proj(jc[joint:joint + 1], s["K"])[0] - kp[coco, :2]).norm() < 0.5
            assert torch.allclose(kp[:, :2], torch.tensor(a["poses2d"][f][:2].T + 0.5) * (kp[:, 2:] > 0), atol=1e-4)
            assert kp[14:, 2].eq(0).all() and kp[14:, :2].eq(0).all()  # undetected stay zero
            seen = kp[kp[:, 2] > 0, :2]
            bb = s["bbox"].double()
            assert (seen[:, 0] >= bb[0]).all() and (seen[:, 0] <= bb[2]).all()
            assert (seen[:, 1] >= bb[1]).all() and (seen[:, 1] <= bb[3]).all()
        assert not bool(s["has_contact"]) and s["contact"].shape == (6890,)


def test_the_wrong_pixel_convention_is_rejected(pw3d):
    from trumans_vision.loaders.pw3d import PW3D

    root, truth = pw3d
    s = PW3D(root, "test")[0]
    _, jc = _pose("smpl", s["body"]["gender"], s["body"])
    K_wrong = s["K"].clone()
    K_wrong[:2, 2] -= 0.5  # reading the file's K without the half-pixel shift
    c = torch.tensor(marker_centroid(s["image"], _proj(jc[:1], s["K"])[0]))
    assert (_proj(jc[:1], s["K"])[0] - c).norm() < 0.15
    assert (_proj(jc[:1], K_wrong)[0] - c).norm() > 0.55


def test_validity_flags_and_valid_only(pw3d):
    from trumans_vision.loaders.pw3d import PW3D

    root, _ = pw3d
    ds = PW3D(root, "test")
    flags = {(s["meta"]["sequence"], s["meta"]["view"], s["meta"]["frame"]):
             (bool(s["has_body"]), bool(s["has_keypoints2d"])) for s in (ds[i] for i in range(len(ds)))}
    assert flags[("courtyard_dancing_01", "actor1", 1)] == (False, True)  # campose_valid False
    assert flags[("courtyard_dancing_01", "actor0", 1)] == (True, False)  # all-zero 2D pose
    assert sum(b and k for b, k in flags.values()) == 7
    assert len(PW3D(root, "test", valid_only=True)) == 7
    genders = {ds[i]["meta"]["view"]: ds[i]["body"]["gender"] for i in range(3, len(ds))}
    assert genders == {"actor0": "male", "actor1": "female"}
    assert repr(ds).splitlines()[:2] == ["Dataset PW3D", "    Number of datapoints: 9"]


def test_smplx_topology_keeps_the_pelvis(pw3d):
    from trumans_vision.loaders.pw3d import PW3D

    root, _ = pw3d
    a, b = PW3D(root, "test")[0], PW3D(root, "test", body_model="smplx")[0]
    validate_sample(b)
    assert b["body"]["body_model"] == "smplx" and b["contact"].shape == (10475,)
    _, ja = _pose("smpl", a["body"]["gender"], a["body"])
    _, jb = _pose("smplx", b["body"]["gender"], b["body"])
    assert (ja[0] - jb[0]).abs().max() < 1e-5
    assert torch.equal(a["body"]["body_pose"][:63], b["body"]["body_pose"])


def test_malicious_pickle_is_refused_and_runs_nothing(tmp_path):
    from trumans_vision.loaders.pw3d import PW3D

    target = tmp_path / "created_by_pickle.txt"
    write_malicious_pickle(tmp_path / "sequenceFiles" / "test" / "evil.pkl", target)
    with pytest.raises(DataError) as e:
        PW3D(tmp_path, "test")
    msg = str(e.value)
    assert "\n" not in msg and "evil.pkl" in msg and "refused" in msg
    assert not target.exists()


def _good_data(tmp_path):
    root = tmp_path / "src"
    write_pw3d(root, "test", sequences=("s0",), n_frames=2)
    from trumans_vision.io import safe_load_pickle

    return safe_load_pickle(root / "sequenceFiles" / "test" / "s0.pkl", encoding="latin1")


def test_missing_key_or_wrong_shape_names_file_and_key(tmp_path):
    from trumans_vision.loaders.pw3d import PW3D

    data = _good_data(tmp_path)
    bad = dict(data)
    del bad["cam_poses"]
    write_py2_pickle(tmp_path / "a" / "sequenceFiles" / "test" / "s0.pkl", bad)
    with pytest.raises(DataError, match=r"s0\.pkl: missing key 'cam_poses'"):
        PW3D(tmp_path / "a", "test")
    bad = dict(data)
    bad["poses"] = [data["poses"][0][:, :70]]
    write_py2_pickle(tmp_path / "b" / "sequenceFiles" / "test" / "s0.pkl", bad)
    with pytest.raises(DataError, match=r"s0\.pkl: key 'poses\[0\]': expected shape \(2, 72\), got \(2, 70\)"):
        PW3D(tmp_path / "b", "test")


def test_bad_arguments_and_missing_files(tmp_path, pw3d):
    from trumans_vision.loaders.pw3d import PW3D

    root, _ = pw3d
    with pytest.raises(ValueError, match="split: expected one of train, val, validation, test"):
        PW3D(root, "dev")
    with pytest.raises(FileNotFoundError, match="sequenceFiles"):
        PW3D(tmp_path, "train")
    ds = PW3D(root, "test")
    ds.root = tmp_path  # images now missing
    with pytest.raises(FileNotFoundError, match=r"image_00000\.jpg: image not found"):
        ds[0]


def test_pw3d_pickle_arrays_are_plain(pw3d):
    root, _ = pw3d
    from trumans_vision.io import safe_load_pickle

    data = safe_load_pickle(root / "sequenceFiles" / "test" / "courtyard_dancing_01.pkl", encoding="latin1")
    from trumans_vision.loaders.pw3d import KEYS

    assert set(KEYS) <= set(data)
    assert np.asarray(data["poses2d"][0]).shape == (3, 3, 18) and data["genders"] == ["m", "f"]
