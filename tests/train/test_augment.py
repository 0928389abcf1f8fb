"""A recipe's ``augment`` chooses where augmentation runs: per sample in the workers (OpenCV crop with
jitter, flips, colour) or batched on the training device (kornia) after the workers' fixed crop."""

import re

import pytest
import torch
from torch.utils.data import default_collate

from tests.train.test_loop import mesh_recipe
from trumans_vision._checks import UsageError
from trumans_vision.train.data import BatchAugment, RecipeTransform, build_datasets
from trumans_vision.train.loop import train
from trumans_vision.train.recipe import load_recipe


def _sample(seed=0):
    from trumans_vision.sample import make_sample

    g = torch.Generator().manual_seed(seed)
    kp = torch.zeros(18, 3)
    kp[:, 0], kp[:, 1], kp[:, 2] = torch.linspace(30, 90, 18), torch.linspace(20, 70, 18), 1.0
    return make_sample(image=torch.randint(0, 256, (3, 96, 128), dtype=torch.uint8, generator=g),
                       K=torch.tensor([[100.0, 0, 64], [0, 100.0, 48], [0, 0, 1]]), world_to_cam=torch.eye(4),
                       body={"transl": torch.tensor([0.0, 0.0, 3.0])}, bbox=torch.tensor([30.0, 20.0, 90.0, 70.0]),
                       dataset="x", sequence="s", frame=0, body_model="smpl", keypoints2d=kp)


def _aug(**kw):
    a = {"where": "device", "hflip": 0.0, "color_jitter": [0.0, 0.0, 0.0, 0.0], "scale_jitter": 0.0,
         "shift_jitter": 0.0}
    a.update(kw)
    return a


def test_the_recipe_checks_augment_in_one_line():
    for bad, key in (({"where": "gpu"}, "augment.where"), ({"hflip": 1.5}, "augment.hflip"),
                     ({"color_jitter": [0.1, 0.1]}, "augment.color_jitter"),
                     ({"color_jitter": [0, 0, 0, 0.9]}, "augment.color_jitter[3]")):  # hue: at most 0.5
        r = mesh_recipe(2)
        r["augment"] = _aug(**bad)
        with pytest.raises(UsageError, match=re.escape(key)):
            load_recipe(r)
    assert mesh_recipe(2)["augment"]["where"] == "device" and BatchAugment.from_recipe(mesh_recipe(2)) is None


def test_worker_side_flip_and_jitter_run_per_sample():
    s = _sample()
    plain = RecipeTransform((64, 64), "smpl")(s)
    flipped = RecipeTransform((64, 64), "smpl", augment=_aug(where="worker", hflip=1.0))(s)
    assert torch.equal(flipped["image"], plain["image"].flip(-1))
    assert torch.allclose(flipped["K"][0, 2], 64 - plain["K"][0, 2])
    torch.manual_seed(0)
    jit = RecipeTransform((64, 64), "smpl", augment=_aug(where="worker", scale_jitter=0.3, shift_jitter=0.1))
    boxes = {tuple(jit(s)["K"][0].tolist()) for _ in range(4)}
    assert len(boxes) == 4  # a new crop each time
    # where: device leaves the workers' crop fixed
    assert torch.equal(RecipeTransform((64, 64), "smpl", augment=_aug(hflip=1.0))(s)["image"], plain["image"])


def test_device_side_augmentation_is_batched_and_keeps_labels_on_the_pixels():
    from trumans_vision.loaders.transforms import hflip

    t = RecipeTransform((64, 64), "smpl")
    batch = default_collate([t(_sample(0)), t(_sample(1))])
    out = BatchAugment(_aug(hflip=1.0))(batch)
    ref = hflip(batch)
    assert torch.equal(out["image"], ref["image"]) and torch.allclose(out["K"], ref["K"])
    torch.manual_seed(1)
    out = BatchAugment(_aug(scale_jitter=0.3, shift_jitter=0.1))(batch)
    assert out["image"].shape == batch["image"].shape
    # the re-crop moved K and the keypoints alike: a point's projection with the new K is its new keypoint
    for b in range(2):
        S = out["K"][b] @ torch.linalg.inv(batch["K"][b])
        p = torch.cat([batch["keypoints2d"][b, :, :2], torch.ones(18, 1)], 1) @ S.T
        assert torch.allclose(p[:, :2], out["keypoints2d"][b, :, :2], atol=1e-3)
    assert not torch.allclose(out["K"], batch["K"])
    torch.manual_seed(2)
    cj = BatchAugment(_aug(color_jitter=[0.4, 0.4, 0.4, 0.1]))(batch)
    assert not torch.equal(cj["image"], batch["image"]) and torch.equal(cj["K"], batch["K"])


def test_training_runs_with_device_augmentation(tmp_path):
    r = mesh_recipe(3)
    r["augment"] = _aug(hflip=0.5, scale_jitter=0.2, color_jitter=[0.2, 0.2, 0.2, 0.0])
    r = load_recipe(r)
    ds = build_datasets(r, roots={n: str(tmp_path) for n in r["datasets"]})
    assert train(r, tmp_path / "run", datasets=ds, progress=False)["step"] == 3
