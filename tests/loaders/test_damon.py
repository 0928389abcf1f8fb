"""DAMON on a fixture npz with object arrays (paths, dicts) and its images and masks."""

import json

import numpy as np
import pytest
import torch

from tests.fixtures.peers import marker_centroid, write_damon
from trumans_vision._checks import DataError
from trumans_vision.sample import validate_sample

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def damon(tmp_path_factory):
    root = tmp_path_factory.mktemp("damon")
    return root, write_damon(root)


def _pose(kind, body):
    from trumans_vision.loaders._peer_common import body_model

    params = {k: v.reshape(1, -1).float() for k, v in body.items() if isinstance(v, torch.Tensor)}
    with torch.no_grad():
        out = body_model(kind)(params)
    return out.vertices[0].double(), out.joints[0].double()


def test_samples_validate_and_match(damon):
    from trumans_vision.loaders.damon import DAMON

    root, truth = damon
    ds = DAMON(root, "train")
    assert len(ds) == 3
    for i in range(3):
        s, t = ds[i], truth[i]
        validate_sample(s)
        K = t["K"].copy()
        K[:2, 2] += 0.5
        assert torch.allclose(s["K"].double(), torch.tensor(K), atol=1e-5)
        assert torch.equal(s["world_to_cam"], torch.eye(4))
        world = {k: torch.tensor(v) for k, v in t["body"].items()}
        vw, _ = _pose("smpl", world)
        vc, jc = _pose("smpl", s["body"])
        T = s["world_to_cam"].double()
        assert (vc - (vw @ T[:3, :3].T + T[:3, 3])).abs().max() < 1e-5
        uvw = jc[:1] @ s["K"].double().T
        pel = uvw[0, :2] / uvw[0, 2]
        assert (pel - torch.tensor(t["pelvis_cv"] + 0.5)).abs().max() < 0.5 * 1e-2
        assert (pel - torch.tensor(marker_centroid(s["image"], pel))).abs().max() < 0.15
        assert torch.equal(s["contact"], torch.tensor(t["contact"])) and bool(s["has_contact"])
        assert s["meta"]["view"] == f"img_{i:03d}.jpg"


def test_smplx_contact_is_binarised(damon):
    from trumans_vision.loaders.damon import DAMON

    root, truth = damon
    s = DAMON(root, "train", body_model="smplx")[0]
    validate_sample(s)
    want = (truth[0]["contact_smplx"] >= 0.5).astype(np.float32)
    assert torch.equal(s["contact"], torch.tensor(want))
    assert set(s["contact"].unique().tolist()) == {0.0, 1.0}


def test_extras_objectwise_polygon_and_seg_paths(damon):
    from trumans_vision.loaders.damon import DAMON

    root, truth = damon
    ds = DAMON(root, "train", extras=True)
    s = ds[1]
    e = s["extra"]
    assert bool(e["has_polygon"]) and torch.equal(e["polygon_mask"], torch.tensor(truth[1]["polygon"] > 127,
                                                                                      dtype=torch.uint8))
    obj = json.loads(e["objectwise"])
    assert sorted(obj) == ["cup", "supporting"]
    assert obj["supporting"] == truth[1]["objectwise"]["supporting"]
    assert e["scene_seg"].endswith("HOT-Annotated/scene_seg/img_001.png")
    assert e["part_seg"].startswith(str(root))
    ox = DAMON(root, "train", body_model="smplx").objectwise_contact(1)
    assert ox["cup"].dtype == np.int64 and len(ox["cup"]) > 0


def test_val_is_its_own_split_or_refused(tmp_path):
    """The release has trainval + test only: "val" must never silently be the test set."""
    from trumans_vision.loaders.damon import DAMON

    write_damon(tmp_path, n=2, seed=2, file="hot_dca_trainval.npz")
    write_damon(tmp_path, n=3, seed=5, file="hot_dca_test.npz")
    with pytest.raises(FileNotFoundError, match=r"hot_dca_val\.npz: DAMON has no validation split"):
        DAMON(tmp_path, "val")
    assert len(DAMON(tmp_path, "test")) == 3
    write_damon(tmp_path, n=4, seed=7, file="hot_dca_val.npz")
    val = DAMON(tmp_path, "val")
    assert len(val) == 4 and val.npz.name == "hot_dca_val.npz"
    with pytest.raises(ValueError, match="split: expected one of train, val, test"):
        DAMON(tmp_path, "trainval")


@pytest.mark.parametrize("bad", ["../../etc/passwd", "/etc/passwd", "datasets/../../x.jpg"])
def test_paths_outside_the_root_are_refused(tmp_path, bad):
    from trumans_vision.loaders.damon import DAMON

    write_damon(tmp_path, n=2, imgnames=["datasets/HOT-Annotated/images/img_000.jpg", bad])
    with pytest.raises(DataError) as e:
        DAMON(tmp_path, "train")
    msg = str(e.value)
    assert "\n" not in msg and "imgname" in msg and repr(bad) in msg and "refused" in msg


def test_missing_key_and_wrong_shape_name_file_and_key(tmp_path):
    from trumans_vision.loaders.damon import DAMON

    write_damon(tmp_path / "a", n=2, drop_key="cam_k")
    with pytest.raises(DataError, match=r"hot_dca_trainval\.npz: missing key 'cam_k'"):
        DAMON(tmp_path / "a", "train")
    write_damon(tmp_path / "b", n=2, bad_shape_key="contact_label")
    with pytest.raises(DataError, match=r"hot_dca_trainval\.npz: key 'contact_label': expected shape \(2, 6890\), "
                                        r"got \(2, 6889\)"):
        DAMON(tmp_path / "b", "train")


def test_object_array_with_code_is_refused(tmp_path):
    from trumans_vision.loaders.damon import DAMON

    write_damon(tmp_path, n=2)
    target = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            return (open, (str(target), "w"))

    from trumans_vision.io import safe_load_npz

    npz = tmp_path / "hot_dca_trainval.npz"
    arrays = safe_load_npz(npz)
    arrays["scene_seg"] = np.empty(2, dtype=object)
    arrays["scene_seg"][:] = [Evil(), Evil()]
    np.savez(npz, **arrays)  # pickles Evil's reduce (open) into the object array
    with pytest.raises(DataError) as e:
        DAMON(tmp_path, "train")
    assert "\n" not in str(e.value) and not target.exists()


def test_extras_collate_after_a_crop(damon):
    from torch.utils.data import DataLoader

    from trumans_vision.loaders.damon import DAMON
    from trumans_vision.loaders.transforms import CropAroundBox

    root, _ = damon
    ds = DAMON(root, "train", extras=True, transform=CropAroundBox((32, 32)))
    batch = next(iter(DataLoader(ds, batch_size=3)))
    assert batch["image"].shape == (3, 3, 32, 32) and batch["extra"]["polygon_mask"].shape == (3, 32, 32)
    assert batch["extra"]["has_polygon"].all() and len(batch["extra"]["objectwise"]) == 3
    assert batch["extra"]["polygon_mask"].dtype == torch.uint8 and batch["extra"]["polygon_mask"].max() == 1
