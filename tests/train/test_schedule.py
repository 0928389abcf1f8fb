"""Learning-rate schedules and optimisers from the recipe; N + M resumed steps == N + M straight."""

import math

import pytest
import torch

from tests.train.test_loop import mesh_recipe, recorded
from tests.train.user_model_source import write_user_module
from trumans_vision.train.loop import load_checkpoint, train
from trumans_vision.train.recipe import load_recipe
from trumans_vision.train.schedule import build_optimizer, lr_at, lr_factor


def test_lr_factor_hand_values():
    cos = {"name": "cosine", "warmup_steps": 4, "min_lr_ratio": 0.1}
    # warm-up: (s + 1) / 4, then 0.1 + 0.9 * (1 + cos(pi t)) / 2 with t = (s - 4) / (14 - 4)
    assert [lr_factor(s, 14, cos) for s in range(4)] == [0.25, 0.5, 0.75, 1.0]
    assert lr_factor(9, 14, cos) == pytest.approx(0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * 0.5)))  # 0.55
    assert lr_factor(9, 14, cos) == pytest.approx(0.55)
    assert lr_factor(14, 14, cos) == pytest.approx(0.1) and lr_factor(40, 14, cos) == pytest.approx(0.1)
    step = {"name": "step", "milestones": [3, 6], "gamma": 0.5}
    assert [lr_factor(s, 10, step) for s in range(8)] == [1, 1, 1, 0.5, 0.5, 0.5, 0.25, 0.25]
    assert lr_factor(5, 10, {"name": "constant", "warmup_steps": 10}) == 0.6
    assert lr_at(1, {"lr": 0.2, "steps": 10, "schedule": step}) == 0.2


def test_optimizer_settings():
    p = [torch.nn.Parameter(torch.ones(2))]
    sgd = build_optimizer(p, {"optimizer": "sgd", "lr": 0.1, "momentum": 0.8, "weight_decay": 0.01})
    assert isinstance(sgd, torch.optim.SGD) and sgd.param_groups[0]["momentum"] == 0.8
    adamw = build_optimizer(p, {"lr": 0.1, "weight_decay": 0.05, "betas": [0.8, 0.9]})
    assert isinstance(adamw, torch.optim.AdamW) and adamw.param_groups[0]["betas"] == (0.8, 0.9)
    # AdamW's decay is decoupled: with zero gradient one step multiplies the weight by (1 - lr * wd)
    p[0].grad = torch.zeros(2)
    adamw.step()
    torch.testing.assert_close(p[0].detach(), torch.full((2,), 1 - 0.1 * 0.05))


@pytest.mark.parametrize("bad, msg", [
    ("train.schedule.name=linear", "schedule.name"),
    ("train.schedule.warmup_steps=-1", "warmup_steps"),
    ("train.schedule.milestones=[5,2]", "milestones"),
    ("train.schedule.decay=3", "unknown key 'train.schedule.decay'"),
    ("train.optimizer=lamb", "train.optimizer"),
    ("train.grad_clip=-1", "train.grad_clip"),
    ("train.amp_dtype=float8", "amp_dtype"),
])
def test_bad_schedule_is_one_line(bad, msg):
    with pytest.raises(ValueError, match=msg) as e:
        load_recipe("mesh_3dpw", [bad])
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("opt", [
    {"optimizer": "adamw", "weight_decay": 0.05, "grad_clip": 0.5,
     "schedule": {"name": "cosine", "warmup_steps": 3, "min_lr_ratio": 0.05}},
    {"optimizer": "sgd", "lr": 0.05, "momentum": 0.9, "weight_decay": 1e-3, "grad_clip": 0.1,
     "schedule": {"name": "step", "warmup_steps": 2, "milestones": [4, 8], "gamma": 0.3}},
])
def test_resumed_run_equals_straight_run_bit_for_bit(tmp_path, monkeypatch, opt):
    folder = tmp_path / "user"
    folder.mkdir()
    write_user_module(folder)
    monkeypatch.syspath_prepend(str(folder))
    r = mesh_recipe(11, **opt)
    r["model"] = {"name": "my_estimators:make", "args": {"width": 6}}
    train(r, tmp_path / "straight", datasets=recorded(r, tmp_path, []), progress=False)
    assert train(r, tmp_path / "split", datasets=recorded(r, tmp_path, []), stop_at=6, progress=False)["step"] == 6
    train(r, tmp_path / "split", datasets=recorded(r, tmp_path, []), resume=True, progress=False)
    a = load_checkpoint(tmp_path / "straight" / "checkpoint.pt")
    b = load_checkpoint(tmp_path / "split" / "checkpoint.pt")
    for k in a["model"]:
        assert torch.equal(a["model"][k], b["model"][k]), k
    for k, st in a["optimizer"]["state"].items():
        for name, v in st.items():
            assert torch.equal(torch.as_tensor(v), torch.as_tensor(b["optimizer"]["state"][k][name])), name
    ga, gb = a["optimizer"]["param_groups"][0], b["optimizer"]["param_groups"][0]
    assert ga["lr"] == gb["lr"] == lr_at(10, r["train"])  # the rate of the last step (0-based 10), bit-equal
    # and the clip / decay / schedule were live: the straight run differs from one without them
    plain = dict(r, train={**r["train"], "grad_clip": 0.0, "schedule": {"name": "constant"}})
    train(plain, tmp_path / "plain", datasets=recorded(plain, tmp_path, []), progress=False)
    c = load_checkpoint(tmp_path / "plain" / "checkpoint.pt")
    assert not torch.equal(a["model"]["head.weight"], c["model"]["head.weight"])
