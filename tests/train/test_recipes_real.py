"""Shipped mixing recipes on the real loaders: 3DPW / DAMON fixtures in their exact official layouts and
a TRUMANS rendered dataset made by `trumans-vision render` from the synthetic release (tests/conftest.py)."""

import json

import pytest
import torch

from trumans_vision.cli import main

SHORT = ["--set", "image_size=64", "--set", "train.num_workers=0",
         "--set", "train.log_every=1", "--set", "train.ckpt_every=0", "--set", "train.lr=1e-3",
         "--set", "eval.batch_size=8", "--no-progress"]


def _log(run):
    return [json.loads(x) for x in (run / "log.jsonl").read_text().splitlines()]


pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


@pytest.fixture(scope="module")
def rendered(trumans_synth, tmp_path_factory):
    """One segment of the synthetic release rendered by the CLI: follow view, RGB, SMPL-X contact and the SMPL
    fit (the contact recipes train on SMPL)."""
    out = tmp_path_factory.mktemp("trumans_rendered") / "rendered"
    seg = trumans_synth.segments[0]["name"]
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        assert main(["render", str(trumans_synth.root), str(out), "--views", "follow", "--modalities", "rgb",
                     "--contact", "--smpl-fit", "--every", "8", "--scale", "0.25", "--segments", seg, "--quiet"]) == 0
    finally:
        torch.set_num_threads(n)
    return out


def test_mesh_3dpw_trumans_2to1_trains_and_eval_prints_table4(rendered, tmp_path, capsys):
    from trumans_vision.synthetic.peers import write_pw3d

    root = tmp_path / "3DPW"
    write_pw3d(root, "train")
    write_pw3d(root, "test", seed=1)
    run = tmp_path / "run"
    roots = ["--root", f"3dpw={root}", "--root", f"trumans={rendered}"]
    assert main(["train", "mesh_3dpw_trumans_2to1", "--out", str(run), *roots, "--set", "train.steps=12",
                 "--set", "train.batch_size=3", *SHORT]) == 0  # 2 x 3DPW + 1 x TRUMANS per batch
    log = _log(run)
    assert sum(x["loss"] for x in log[-3:]) < 0.8 * sum(x["loss"] for x in log[:3])
    capsys.readouterr()
    assert main(["eval", str(run / "checkpoint.pt"), "--dataset", "3dpw", "--protocol", "3dpw-official",
                 *roots, "--no-progress", "--json", str(tmp_path / "r.json")]) == 0
    table = capsys.readouterr().out
    assert "Table 4 layout: mesh estimation on 3dpw (test), protocol 3dpw-official" in table
    assert "3DPW + TRUMANS (2:1)" in table and "PA-MPJPE" in table
    res = json.loads((tmp_path / "r.json").read_text())[0]
    # of the fixture's 9 samples, the all-zero 2D pose and the invalid camera pose do not count
    assert res["n"] == 7 and res["mpjpe"] > 0 and res["pa_mpjpe"] <= res["mpjpe"] + 1e-6


def test_contact_damon_trumans_1to1_trains_and_eval_prints_table5(rendered, tmp_path, capsys):
    from trumans_vision.synthetic.peers import write_damon

    root = tmp_path / "DAMON"
    write_damon(root, n=4, file="hot_dca_trainval.npz")
    write_damon(root, n=3, file="hot_dca_test.npz", seed=5)
    run = tmp_path / "run"
    roots = ["--root", f"damon={root}", "--root", f"trumans={rendered}"]
    assert main(["train", "contact_damon_trumans_1to1", "--out", str(run), *roots,
                 "--set", "train.steps=10", "--set", "train.batch_size=4", *SHORT]) == 0  # 2 DAMON + 2 TRUMANS
    log = _log(run)
    assert log[-1]["contact"] < 0.8 * log[0]["contact"]
    capsys.readouterr()
    assert main(["eval", str(run / "checkpoint.pt"), "--dataset", "damon", "--protocol", "deco", *roots,
                 "--no-progress"]) == 0
    table = capsys.readouterr().out
    assert "Table 5 layout: contact estimation on damon (test), protocol deco" in table
    # the recipe says auto: exact on SMPL, as the mannequins' folder holds no smpl_neutral_geodesic_dist.npy
    assert "DAMON + TRUMANS (1:1)" in table and "FN geo. exact (cm)" in table
    assert "geodesic = exact surface geodesics" in table and "the smpl mesh of" in table
    from trumans_vision.train.loop import load_checkpoint

    assert load_checkpoint(run / "checkpoint.pt")["recipe"]["body_model"] == "smpl"
    row = table.splitlines()[3].split()
    assert row[-1] == "3" and 0 <= float(row[-4]) <= 1  # 3 test images; F1 in [0, 1]


def test_mesh_3dpw_trumans_2to1_with_a_user_model_and_resume(rendered, tmp_path, capsys, monkeypatch):
    """`train mesh_3dpw_trumans_2to1 --model ...` on the real loaders; stopped at 3 and resumed to 6 steps
    equals 6 straight steps bit for bit."""
    from tests.train.user_model_source import write_user_module
    from trumans_vision.synthetic.peers import write_pw3d
    from trumans_vision.train.loop import load_checkpoint

    (tmp_path / "user").mkdir()
    write_user_module(tmp_path / "user")
    monkeypatch.syspath_prepend(str(tmp_path / "user"))
    root = tmp_path / "3DPW"
    write_pw3d(root, "train")
    write_pw3d(root, "test", seed=1)
    roots = ["--root", f"3dpw={root}", "--root", f"trumans={rendered}"]
    common = ["mesh_3dpw_trumans_2to1", "--model", "my_estimators:make", *roots, "--set", "train.steps=6",
              "--set", "train.batch_size=3", "--set", "train.schedule.name=cosine",
              "--set", "train.schedule.warmup_steps=2", "--set", "train.grad_clip=1.0", *SHORT]
    assert main(["train", *common, "--out", str(tmp_path / "straight")]) == 0
    assert main(["train", *common, "--out", str(tmp_path / "split"), "--stop-at", "3"]) == 0
    assert main(["train", "mesh_3dpw_trumans_2to1", "--out", str(tmp_path / "split"), "--resume", *roots,
                 "--no-progress"]) == 0
    a = load_checkpoint(tmp_path / "straight" / "checkpoint.pt")
    b = load_checkpoint(tmp_path / "split" / "checkpoint.pt")
    assert a["step"] == b["step"] == 6
    assert sorted(a["model"]) == ["conv.bias", "conv.weight", "head.bias", "head.weight"]
    for k in a["model"]:
        assert torch.equal(a["model"][k], b["model"][k]), k
    la, lb = _log(tmp_path / "straight"), _log(tmp_path / "split")
    assert [(x["loss"], x["lr"]) for x in la] == [(x["loss"], x["lr"]) for x in lb] and len(la) == 6
    capsys.readouterr()
    assert main(["eval", str(tmp_path / "split" / "checkpoint.pt"), "--dataset", "3dpw", *roots, "--no-progress"]) == 0
    assert "Table 4 layout" in capsys.readouterr().out


def test_demo_training_step_writes_peers_trains_and_prints_tables_4_and_5(rendered, tmp_path):
    """`make demo`'s step 4: synthetic 3DPW + DAMON in the official layouts, both recipes, both tables."""
    from trumans_vision.cli.demo_train import train_and_evaluate
    from trumans_vision.train.loop import load_checkpoint

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        tables = train_and_evaluate(tmp_path, rendered, steps=2)
    finally:
        torch.set_num_threads(n)
    assert (tmp_path / "3DPW" / "sequenceFiles" / "test").is_dir()
    assert (tmp_path / "DAMON" / "hot_dca_test.npz").is_file()
    t4, t5 = (t.splitlines() for t in tables)
    assert t4[0] == "Table 4 layout: mesh estimation on 3dpw (test), protocol 3dpw-official"
    assert t4[3].startswith("3DPW + TRUMANS (2:1)") and t4[3].split()[-1] == "7"
    assert t5[0] == "Table 5 layout: contact estimation on damon (test), protocol deco"
    assert t5[3].startswith("DAMON + TRUMANS (1:1)") and t5[3].split()[-1] == "3"
    ck = load_checkpoint(tmp_path / "runs" / "mesh_3dpw_trumans_2to1" / "checkpoint.pt")
    assert ck["step"] == 2 and ck["recipe"]["model"]["name"] == "trumans_vision.train.models:TinyEstimator"
    # re-running reuses the finished runs; asking for more steps resumes them
    assert train_and_evaluate(tmp_path, rendered, steps=3)[0].splitlines()[3].split()[-1] == "7"
    assert load_checkpoint(tmp_path / "runs" / "contact_damon_trumans_1to1" / "checkpoint.pt")["step"] == 3
