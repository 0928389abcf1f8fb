"""Reference estimators, plug-in models, recipes, overrides and dataset roots."""

import pytest
import torch

from trumans_vision.geometry import axis_angle_to_matrix
from trumans_vision.train.contract import check_predictions
from trumans_vision.train.models import (
    Backbone,
    ContactEstimator,
    MeshRegressor,
    build_model,
    matrix_to_rot6d,
    resolve_class,
    rot6d_to_matrix,
)
from trumans_vision.train.recipe import apply_overrides, dataset_root, env_var, list_recipes, load_recipe


def test_rot6d_roundtrip_and_orthonormal():
    R = axis_angle_to_matrix(torch.tensor([[0.3, -1.0, 2.0], [0.0, 0.0, 0.0]]))
    torch.testing.assert_close(rot6d_to_matrix(matrix_to_rot6d(R)), R, atol=1e-6, rtol=0)
    # the 6 numbers are the first two COLUMNS (not rows): a rotation about z by 90 degrees
    Rz = torch.tensor([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    assert matrix_to_rot6d(Rz).tolist() == [0.0, 1.0, 0.0, -1.0, 0.0, 0.0]
    M = rot6d_to_matrix(torch.randn(5, 6))
    torch.testing.assert_close(M @ M.transpose(1, 2), torch.eye(3).expand(5, 3, 3), atol=1e-5, rtol=0)
    torch.testing.assert_close(torch.linalg.det(M), torch.ones(5), atol=1e-5, rtol=0)


def test_mesh_regressor_shapes_and_rest_start():
    m = MeshRegressor(body_model="smpl").eval()
    out = m({"image": torch.randint(0, 255, (2, 3, 64, 64), dtype=torch.uint8)})  # a batch of the schema
    b = out["body"]
    assert b["global_orient"].shape == (2, 3) and b["body_pose"].shape == (2, 69)
    assert b["betas"].shape == (2, 10) and out["cam"].shape == (2, 3) and out["rotmat"].shape == (2, 24, 3, 3)
    assert b["body_pose"].abs().max() < 0.2  # starts near the rest pose (small last-layer init)
    check_predictions(out, "mesh", "smpl", 2)
    x = MeshRegressor(body_model="smplx").eval()({"image": torch.zeros(1, 3, 32, 32, dtype=torch.uint8)})
    assert x["body"]["body_pose"].shape == (1, 63)
    with pytest.raises(ValueError, match=r"body_pose'\] expected float \(2, 69\) \(smpl\), got .*\(1, 63\)"):
        check_predictions({"body": {**b, "body_pose": x["body"]["body_pose"]}}, "mesh", "smpl", 2)
    b["body_pose"].sum().backward()  # differentiable through the 6D -> axis-angle conversion
    assert m.head[-1].weight.grad is not None


def test_contact_estimator_and_plugins():
    c = ContactEstimator(body_model="smpl").eval()
    out = c({"image": torch.zeros(2, 3, 32, 32, dtype=torch.uint8)})
    assert out["contact"].shape == (2, 6890) and float(out["contact"].detach().max()) <= 1.0
    check_predictions(out, "contact", "smpl", 2)
    with pytest.raises(ValueError, match=r"out\['contact'\] expected a tensor"):
        check_predictions({"body": {}}, "contact", "smpl", 2)
    assert isinstance(build_model("contact", "smplx", "trumans_vision.train.models:ContactEstimator"),
                      ContactEstimator)
    with pytest.raises(ValueError, match="package.module:Class"):
        resolve_class("nocolon")
    with pytest.raises(ValueError, match="cannot import module 'no_such_pkg.mod'"):
        resolve_class("no_such_pkg.mod:X")
    with pytest.raises(ValueError, match="has no 'Nope'"):
        resolve_class("trumans_vision.train.models:Nope")


def test_backbone_weights_file(tmp_path):
    a = Backbone("resnet18")
    state = {k: v for k, v in a.net.state_dict().items()}
    state["fc.weight"] = torch.zeros(1000, 512)  # torchvision files carry a classifier: ignored
    torch.save(state, tmp_path / "r18.pth")
    b = Backbone("resnet18", weights=tmp_path / "r18.pth")
    for k, v in a.net.state_dict().items():
        assert torch.equal(v, b.net.state_dict()[k])
    torch.save({"conv1.weight": torch.zeros(1)}, tmp_path / "bad.pth")
    with pytest.raises((ValueError, RuntimeError)):
        Backbone("resnet18", weights=tmp_path / "bad.pth")
    with pytest.raises(FileNotFoundError, match="missing.pth"):
        Backbone("resnet18", weights=tmp_path / "missing.pth")


def test_shipped_recipes_mirror_the_paper():
    names = set(list_recipes())
    assert {"mesh_3dpw", "mesh_3dpw_trumans_2to1", "mesh_3dpw_trumans_1to1", "contact_rich",
            "contact_rich_trumans_2to1", "contact_rich_trumans_1to1", "contact_damon",
            "contact_damon_trumans_2to1", "contact_damon_trumans_1to1"} <= names
    r = load_recipe("mesh_3dpw_trumans_2to1")
    assert r["ratios"] == "3dpw:2,trumans:1" and r["task"] == "mesh" and r["body_model"] == "smpl"
    assert r["eval"]["protocol"] == "3dpw-official" and r["image_size"] == [224, 224]
    assert load_recipe("contact_damon_trumans_1to1")["eval"]["protocol"] == "deco"
    assert load_recipe("contact_rich")["eval"]["protocol"] == "bstro"


def test_overrides_and_roots(monkeypatch, tmp_path):
    r = load_recipe("mesh_3dpw_trumans_1to1", ["train.steps=7", "ratios=3dpw:3,trumans:1",
                                               "model.args.backbone=resnet34", "datasets.3dpw.root=/a"])
    assert r["train"]["steps"] == 7 and r["ratios"] == "3dpw:3,trumans:1"
    assert r["model"]["args"]["backbone"] == "resnet34"
    assert env_var("3dpw") == "TRUMANS_VISION_3DPW_ROOT"
    monkeypatch.setenv("TRUMANS_VISION_TRUMANS_ROOT", str(tmp_path))
    monkeypatch.setenv("TRUMANS_VISION_3DPW_ROOT", "/from/env")
    assert dataset_root(r, "trumans") == tmp_path  # environment
    assert str(dataset_root(r, "3dpw")) == "/a"  # the recipe beats the environment
    assert str(dataset_root(r, "3dpw", {"3dpw": "/cli"})) == "/cli"  # the command line beats both
    monkeypatch.delenv("TRUMANS_VISION_TRUMANS_ROOT")
    with pytest.raises(ValueError, match="TRUMANS_VISION_TRUMANS_ROOT"):
        dataset_root(r, "trumans")
    with pytest.raises(ValueError, match="key=value"):
        apply_overrides(r, ["novalue"])
    with pytest.raises(ValueError, match="train.steps"):
        load_recipe("mesh_3dpw", ["train.steps=-1"])
    with pytest.raises(FileNotFoundError, match="mesh_3dpw_trumans_2to1"):
        load_recipe("no_such_recipe")


def test_tiny_estimator_follows_the_contract():
    from trumans_vision.train.models import TinyEstimator

    m = TinyEstimator("mesh", "smplx", width=4)
    out = m({"image": torch.zeros(2, 3, 40, 40, dtype=torch.uint8)})
    check_predictions(out, "mesh", "smplx", 2)
    assert out["body"]["global_orient"][0].tolist() == pytest.approx([torch.pi, 0.0, 0.0])  # upright, y-down camera
    assert float(out["body"]["body_pose"].abs().max()) == 0.0
    c = TinyEstimator("contact", "smpl")({"image": torch.zeros(1, 3, 40, 40, dtype=torch.uint8)})
    check_predictions(c, "contact", "smpl", 1)
    assert float(c["contact"].max()) == pytest.approx(1 / (1 + torch.e**2))
    # a sample's prediction does not depend on the rest of the batch (no BatchNorm): what DDP needs
    x = torch.randint(0, 255, (3, 3, 40, 40), dtype=torch.uint8)
    torch.nn.init.normal_(m.head.weight)
    torch.testing.assert_close(m({"image": x})["body"]["betas"][1:2], m({"image": x[1:2]})["body"]["betas"])


def test_recipe_model_key_forms():
    base = {"task": "mesh", "datasets": {"a": {"loader": "PW3D"}}}
    assert load_recipe({**base, "model": "pkg.mod:make"})["model"] == {"name": "pkg.mod:make", "args": {}}
    # a plug-in named without args does not inherit the built-in's backbone arguments
    assert load_recipe({**base, "model": {"name": "pkg.mod:make"}})["model"] == {"name": "pkg.mod:make", "args": {}}
    assert load_recipe({**base, "model": {"name": "pkg.mod:make", "args": {"w": 3}}})["model"]["args"] == {"w": 3}
    assert load_recipe(base)["model"]["args"]["backbone"] == "resnet18"  # the built-in keeps its defaults
    with pytest.raises(ValueError, match="recipe model"):
        load_recipe({**base, "model": 3})
