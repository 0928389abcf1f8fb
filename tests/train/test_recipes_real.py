"""Shipped recipes on the real loaders: 3DPW / DAMON fixtures (exact official layouts) and, when the
renderer is there, a TRUMANS rendered dataset from `trumans-vision synth` + `trumans-vision render`."""

import importlib
import json

import pytest
import torch

from trumans_vision.cli import main


def _available(module: str, name: str) -> bool:
    try:
        return hasattr(importlib.import_module(module), name)
    except ImportError:
        return False


HAS_BODY = _available("trumans_vision.body", "BodyModel")
needs_body = pytest.mark.skipif(not HAS_BODY, reason="trumans_vision.body.BodyModel not there yet (the peer "
                                "fixtures and loaders pose mannequins)")


@pytest.fixture(autouse=True)
def _one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


SHORT = ["--set", "image_size=64", "--set", "train.batch_size=4", "--set", "train.num_workers=0",
         "--set", "train.log_every=1", "--set", "train.ckpt_every=0", "--set", "train.lr=1e-3",
         "--set", "eval.batch_size=8", "--no-progress"]


def _log(run):
    return [json.loads(x) for x in (run / "log.jsonl").read_text().splitlines()]


@needs_body
def test_mesh_3dpw_recipe_trains_and_eval_prints_table4(tmp_path, capsys):
    from tests.fixtures.peers import write_pw3d

    root = tmp_path / "3DPW"
    write_pw3d(root, "train")
    write_pw3d(root, "test", seed=1)
    run = tmp_path / "run"
    assert main(["train", "mesh_3dpw", "--out", str(run), "--root", f"3dpw={root}", "--set", "train.steps=16",
                 *SHORT]) == 0
    log = _log(run)
    assert sum(x["loss"] for x in log[-3:]) < 0.8 * sum(x["loss"] for x in log[:3])
    capsys.readouterr()
    assert main(["eval", str(run / "checkpoint.pt"), "--dataset", "3dpw", "--protocol", "3dpw-official",
                 "--root", f"3dpw={root}", "--no-progress", "--json", str(tmp_path / "r.json")]) == 0
    table = capsys.readouterr().out
    assert "Table 4 layout" in table and "3DPW" in table and "PA-MPJPE" in table
    res = json.loads((tmp_path / "r.json").read_text())[0]
    # the fixture's frame with an all-zero 2D pose and the one without a valid camera pose do not count
    assert 0 < res["n"] < 9 and res["mpjpe"] > 0 and res["pa_mpjpe"] <= res["mpjpe"] + 1e-6


@needs_body
def test_contact_damon_recipe_trains_and_eval_prints_table5(tmp_path, capsys):
    from tests.fixtures.peers import write_damon

    root = tmp_path / "DAMON"
    write_damon(root, n=4, file="hot_dca_trainval.npz")
    write_damon(root, n=3, file="hot_dca_test.npz", seed=5)
    run = tmp_path / "run"
    assert main(["train", "contact_damon", "--out", str(run), "--root", f"damon={root}",
                 "--set", "train.steps=12", *SHORT]) == 0
    log = _log(run)
    assert log[-1]["contact"] < 0.8 * log[0]["contact"]
    capsys.readouterr()
    assert main(["eval", str(run / "checkpoint.pt"), "--dataset", "damon", "--protocol", "deco",
                 "--root", f"damon={root}", "--no-progress"]) == 0
    table = capsys.readouterr().out
    assert "Table 5 layout" in table and "DAMON (DECO)" in table and "FN geo. (cm)" in table


HAS_TRUMANS = HAS_BODY and _available("trumans_vision.loaders.trumans_frames", "TrumansFrames") and \
    importlib.util.find_spec("trumans_vision.cli.render") is not None


@pytest.mark.skipif(not HAS_TRUMANS, reason="TrumansFrames / `trumans-vision render` not there yet")
def test_mesh_3dpw_trumans_recipe(tmp_path, capsys):  # pragma: no cover - enabled when the renderer lands
    pytest.skip("wire to the render CLI once its arguments are fixed")
