"""The sample schema: make_sample fills absent labels, validate_sample gives one-line errors, batches collate."""

import json

import pytest
import torch
from torch.utils.data import default_collate

from trumans_vision.sample import BODY_SHAPES, make_sample, validate_sample


def _sample(**kw):
    args = dict(image=torch.zeros(3, 8, 10, dtype=torch.uint8), K=torch.eye(3), world_to_cam=torch.eye(4),
                body={"global_orient": [0.1, 0.2, 0.3], "gender": "male"}, bbox=[1, 2, 3, 4],
                dataset="unit", sequence="s", frame=3, view="follow")
    args.update(kw)
    return make_sample(**args)


def test_make_sample_fills_absent_labels_with_zeros_and_flags():
    s = _sample()
    validate_sample(s)
    assert s["depth"].shape == (1, 8, 10) and not s["has_depth"]
    assert s["segmentation"].dtype == torch.int32 and not s["has_segmentation"]
    assert s["contact"].shape == (10475,) and not s["has_contact"] and not s["contact_valid"]
    assert s["body"]["global_orient"].tolist() == pytest.approx([0.1, 0.2, 0.3])
    assert s["body"]["body_pose"].shape == (63,) and s["body"]["body_pose"].abs().sum() == 0
    assert s["body"]["gender"] == "male" and s["has_body"]
    assert json.loads(s["meta"]["instances"]) == {}


def test_smpl_topology_and_present_labels():
    s = _sample(body_model="smpl", body={"body_pose": torch.ones(69)}, contact=torch.ones(6890),
                depth=torch.ones(1, 8, 10), segmentation=torch.ones(8, 10), instances={1: {"name": "human",
                                                                                          "class": "human"}})
    assert set(s["body"]) - {"body_model", "gender"} == set(BODY_SHAPES["smpl"])
    assert s["has_contact"] and s["has_depth"] and s["has_segmentation"]
    assert json.loads(s["meta"]["instances"]) == {"1": {"name": "human", "class": "human"}}


def test_validator_names_key_expected_and_got():
    s = _sample()
    s["K"] = torch.eye(4)
    with pytest.raises(ValueError, match=r"sample\['K'\]: expected shape \(3, 3\), got \(4, 4\)"):
        validate_sample(s)
    s = _sample()
    s["image"] = s["image"].float()
    with pytest.raises(ValueError, match=r"sample\['image'\]: expected dtype uint8, got float32"):
        validate_sample(s)
    s = _sample()
    del s["bbox"]
    with pytest.raises(ValueError, match=r"sample\['bbox'\]: expected the key to be present"):
        validate_sample(s)
    s = _sample()
    s["body"]["betas"] = torch.zeros(16)
    with pytest.raises(ValueError, match=r"body.betas'\]: expected shape \(10,\), got \(16,\)"):
        validate_sample(s)
    with pytest.raises(ValueError, match="body.body_pose"):
        _sample(body={"body_pose": torch.zeros(69)})  # SMPL width on an SMPL-X sample


def test_samples_with_and_without_labels_collate():
    a = _sample(contact=torch.ones(10475), depth=torch.ones(1, 8, 10))
    b = _sample()
    batch = default_collate([a, b])
    assert batch["has_contact"].tolist() == [True, False]
    assert batch["contact"].shape == (2, 10475) and batch["depth"].shape == (2, 1, 8, 10)
    assert batch["meta"]["frame"].tolist() == [3, 3] and batch["body"]["body_model"] == ["smplx", "smplx"]


def test_arrays_must_come_in_their_exact_shape():
    """A (3, 18) keypoint array (3DPW's poses2d layout, not transposed) or a (9,) K used to be reshaped
    silently into nonsense; now they are refused with the key, the expected and the given shape."""
    kp = torch.arange(54, dtype=torch.float32).reshape(3, 18)
    with pytest.raises(ValueError, match=r"sample\['keypoints2d'\]: expected shape \(18, 3\), got \(3, 18\)"):
        _sample(keypoints2d=kp)
    with pytest.raises(ValueError, match=r"sample\['K'\]: expected shape \(3, 3\), got \(9,\)"):
        _sample(K=torch.eye(3).reshape(9))
    with pytest.raises(ValueError, match=r"body.betas'\]: expected shape \(10,\), got \(1, 10\)"):
        _sample(body={"betas": torch.zeros(1, 10)})
    with pytest.raises(ValueError, match=r"sample\['contact'\]: expected shape \(10475,\)"):
        _sample(contact=torch.zeros(1, 10475))
    assert _sample(keypoints2d=kp.T)["keypoints2d"][1, 0] == 1.0  # the right layout passes


def test_has_bbox_flag():
    s = _sample()
    assert s["has_bbox"] and s["bbox"].tolist() == [1, 2, 3, 4]
    none = _sample(bbox=None)
    assert not none["has_bbox"] and none["bbox"].eq(0).all()
    for degenerate in ([0, 0, 0, 0], [5, 2, 5, 9], [3, 4, 1, 8]):  # zero area: the person is not seen
        d = _sample(bbox=degenerate)
        assert not d["has_bbox"] and d["bbox"].eq(0).all()
    validate_sample(none)
    del none["has_bbox"]
    with pytest.raises(ValueError, match="has_bbox"):
        validate_sample(none)


def test_collate_fills_optional_keys_and_flags_them():
    """`normal` (TrumansFrames) and DAMON's `extra` break default_collate against samples without them;
    `collate` fills zeros / empty strings and adds has_<key>."""
    from trumans_vision.sample import collate

    a = _sample()
    a["normal"] = torch.full((3, 8, 10), 0.5)
    a["extra"] = {"polygon_mask": torch.ones(8, 10, dtype=torch.uint8), "has_polygon": torch.tensor(True),
                  "objectwise": '{"chair": [1, 2]}', "scene_seg": "/x/seg.png"}
    b = _sample(contact=torch.ones(10475))
    with pytest.raises(KeyError):
        default_collate([a, b])
    assert "normal" not in default_collate([b, a])  # or drops them silently, by the order of the samples
    batch = collate([b, a])
    assert batch["has_normal"].tolist() == [False, True] and batch["has_extra"].tolist() == [False, True]
    assert batch["normal"].shape == (2, 3, 8, 10) and batch["normal"][0].eq(0).all()
    assert batch["normal"][1].eq(0.5).all()
    assert batch["extra"]["polygon_mask"][0].eq(0).all() and batch["extra"]["polygon_mask"][1].eq(1).all()
    assert batch["extra"]["has_polygon"].tolist() == [False, True]
    assert batch["extra"]["objectwise"] == ["", '{"chair": [1, 2]}']
    assert batch["extra"]["scene_seg"] == ["", "/x/seg.png"]
    assert batch["has_contact"].tolist() == [True, False]
    plain = collate([b, b])  # nothing optional: the same as default_collate
    assert set(plain) == set(default_collate([b, b])) and "has_normal" not in plain
