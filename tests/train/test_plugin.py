"""A user's own estimator, in a module outside the package, trained and evaluated through the CLI."""

import json

import pytest
import torch
import yaml

from tests.train.user_model_source import write_user_module
from trumans_vision.cli import main
from trumans_vision.train.loop import load_checkpoint

SYN = "tests.train.synthetic:SchemaSamples"


def mesh_recipe_file(tmp_path, model=None):
    r = {"title": "SYN-3DPW + SYN-TRUMANS (2:1)", "task": "mesh", "body_model": "smpl", "image_size": 48,
         "datasets": {"3dpw": {"loader": SYN, "args": {"n": 10, "name": "3dpw", "body_model": "smpl",
                                                       "keypoints": True}},
                      "trumans": {"loader": SYN, "args": {"n": 20, "name": "trumans", "body_model": "smpl",
                                                          "seed": 1}}},
         "ratios": "3dpw:2,trumans:1", "epoch_of": "3dpw", "loss": {"joints3d": 0.0},
         "train": {"steps": 12, "batch_size": 6, "num_workers": 0, "log_every": 1, "ckpt_every": 0, "lr": 3e-3,
                   "schedule": {"name": "cosine", "warmup_steps": 2}, "grad_clip": 1.0},
         "eval": {"dataset": "3dpw", "protocol": "3dpw-official", "batch_size": 4}}
    if model is not None:
        r["model"] = model
    p = tmp_path / "mesh_syn.yaml"
    p.write_text(yaml.safe_dump(r))
    return p


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    folder = tmp_path / "elsewhere"
    folder.mkdir()
    path = write_user_module(folder)
    monkeypatch.syspath_prepend(str(folder))
    return path


def _roots(tmp_path):
    return ["--root", f"3dpw={tmp_path}", "--root", f"trumans={tmp_path}", "--no-progress"]


def test_user_model_from_the_recipe_yaml_trains_and_evaluates(tmp_path, user_module, capsys):
    p = mesh_recipe_file(tmp_path, model="my_estimators:make")  # the `model:` key, import path alone
    out = tmp_path / "run"
    assert main(["train", str(p), "--out", str(out), *_roots(tmp_path)]) == 0
    ckpt = load_checkpoint(out / "checkpoint.pt")
    assert sorted(ckpt["model"]) == ["conv.bias", "conv.weight", "head.bias", "head.weight"]  # the user's model
    assert ckpt["model"]["conv.weight"].shape == (8, 3, 5, 5)
    assert ckpt["recipe"]["model"] == {"name": "my_estimators:make", "args": {}}
    log = [json.loads(x) for x in (out / "log.jsonl").read_text().splitlines()]
    assert len(log) == 12 and sum(x["rot"] for x in log[-3:]) < 0.7 * sum(x["rot"] for x in log[:3])
    # the cosine schedule with 2 warm-up steps: lr(s) = 3e-3 * (s+1)/2 for s < 2, then cosine to 0
    assert [x["lr"] for x in log[:3]] == pytest.approx([1.5e-3, 3e-3, 3e-3])
    assert log[-1]["lr"] == pytest.approx(3e-3 * 0.5 * (1 + torch.cos(torch.tensor(torch.pi * 9 / 10)).item()))
    capsys.readouterr()
    assert main(["eval", str(out / "checkpoint.pt"), "--dataset", "3dpw", "--protocol", "3dpw-official",
                 "--json", str(tmp_path / "r.json"), *_roots(tmp_path)]) == 0
    assert "Table 4 layout" in capsys.readouterr().out
    res = json.loads((tmp_path / "r.json").read_text())[0]
    assert res["n"] == 10 and res["mpjpe"] > 0


def test_cli_model_flag_replaces_the_builtin_and_resumes_bit_exactly(tmp_path, user_module, capsys):
    p = mesh_recipe_file(tmp_path)  # the built-in model
    flag = ["--model", "my_estimators:make", "--set", "model.args.width=4"]
    straight, split = tmp_path / "straight", tmp_path / "split"
    assert main(["train", str(p), "--out", str(straight), *flag, *_roots(tmp_path)]) == 0
    assert main(["train", str(p), "--out", str(split), *flag, "--stop-at", "5", *_roots(tmp_path)]) == 0
    assert load_checkpoint(split / "checkpoint.pt")["step"] == 5
    assert main(["train", str(p), "--out", str(split), "--resume", *_roots(tmp_path)]) == 0
    a, b = load_checkpoint(straight / "checkpoint.pt"), load_checkpoint(split / "checkpoint.pt")
    assert a["model"]["conv.weight"].shape == (4, 3, 5, 5) and a["step"] == b["step"] == 12
    for k in a["model"]:
        assert torch.equal(a["model"][k], b["model"][k]), k
    assert a["optimizer"]["param_groups"][0]["lr"] == b["optimizer"]["param_groups"][0]["lr"]
    la = [json.loads(x) for x in (straight / "log.jsonl").read_text().splitlines()]
    lb = [json.loads(x) for x in (split / "log.jsonl").read_text().splitlines()]
    assert [(x["loss"], x["lr"]) for x in la] == [(x["loss"], x["lr"]) for x in lb]


def test_model_given_as_a_file_path(tmp_path, capsys):
    path = write_user_module(tmp_path, "not_on_sys_path")
    p = mesh_recipe_file(tmp_path)
    out = tmp_path / "run"
    assert main(["train", str(p), "--out", str(out), "--model", f"{path}:make", "--set", "train.steps=2",
                 *_roots(tmp_path)]) == 0
    assert load_checkpoint(out / "checkpoint.pt")["recipe"]["model"]["name"] == f"{path}:make"


@pytest.mark.parametrize("model, msg", [
    ("my_estimators:wrong_width", "model my_estimators:wrong_width: out['body']['body_pose'] expected float (6, 69)"),
    ("my_estimators:not_a_module", "the factory returned str, expected a torch.nn.Module"),
    ("my_estimators:nope", "module 'my_estimators' has no 'nope'"),
    ("no_such_module_x:make", "cannot import module 'no_such_module_x'"),
])
def test_bad_user_models_are_one_line(tmp_path, user_module, capsys, model, msg):
    p = mesh_recipe_file(tmp_path)
    assert main(["train", str(p), "--out", str(tmp_path / "r"), "--model", model, *_roots(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert msg in err and len(err.splitlines()) == 1
