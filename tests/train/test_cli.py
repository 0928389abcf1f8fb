"""`trumans-vision train` / `eval` through the real CLI entry point, on schema samples."""

import json

import pytest
import yaml

from trumans_vision.cli import main

SYN = "tests.train.synthetic:SchemaSamples"


def contact_recipe(tmp_path):
    r = {"title": "SYN-DAMON + SYN-TRUMANS (1:1)", "task": "contact", "body_model": "smplx", "image_size": 48,
         "datasets": {
             "damon": {"loader": SYN, "split": "train", "args": {"n": 8, "name": "damon", "contact": True}},
             "trumans": {"loader": SYN, "args": {"n": 8, "name": "trumans", "contact": True, "seed": 3}}},
         "ratios": "damon:1,trumans:1",
         "train": {"steps": 16, "batch_size": 4, "num_workers": 0, "log_every": 1, "ckpt_every": 0, "lr": 1e-3},
         "loss": {"contact": 1.0, "contact_pos_weight": 1.0},
         "eval": {"dataset": "damon", "protocol": "deco", "batch_size": 8}}
    p = tmp_path / "contact_syn.yaml"
    p.write_text(yaml.safe_dump(r))
    return p


def test_train_contact_recipe_lowers_loss(tmp_path, capsys):
    p = contact_recipe(tmp_path)
    out = tmp_path / "run"
    assert main(["train", str(p), "--out", str(out), "--root", f"damon={tmp_path}", "--root",
                 f"trumans={tmp_path}", "--set", "train.steps=8", "--no-progress"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["step"] == 8
    log = [json.loads(x) for x in (out / "log.jsonl").read_text().splitlines()]
    assert len(log) == 8 and log[-1]["contact"] < 0.7 * log[0]["contact"]
    saved = yaml.safe_load((out / "recipe.yaml").read_text())
    assert saved["train"]["steps"] == 8 and saved["name"] == "contact_syn"
    # resume uses the run's saved recipe (8 steps: nothing to do) plus --set (extend to 10)
    assert main(["train", str(p), "--out", str(out), "--resume", "--root", f"damon={tmp_path}", "--root",
                 f"trumans={tmp_path}", "--no-progress"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["step"] == 8
    assert main(["train", str(p), "--out", str(out), "--resume", "--root", f"damon={tmp_path}", "--root",
                 f"trumans={tmp_path}", "--set", "train.steps=10", "--no-progress"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["step"] == 10
    assert len((out / "log.jsonl").read_text().splitlines()) == 10


@pytest.mark.parametrize("args, msg", [
    (["--set", "ratios=damon:0,trumans:1"], "weight of 'damon' must be > 0"),
    (["--set", "ratios=damon:1,rich:1"], "unknown dataset 'rich'"),
    (["--root", "damon"], "--root: expected NAME=PATH"),
])
def test_train_bad_input_is_one_line(tmp_path, capsys, args, msg):
    p = contact_recipe(tmp_path)
    code = main(["train", str(p), "--out", str(tmp_path / "r"), "--root", f"trumans={tmp_path}",
                 "--root", f"damon={tmp_path}", *args])
    err = capsys.readouterr().err.strip()
    assert code == 2 and msg in err and len(err.splitlines()) == 1


def test_train_missing_root_names_the_variable(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("TRUMANS_VISION_DAMON_ROOT", raising=False)
    p = contact_recipe(tmp_path)
    assert main(["train", str(p), "--out", str(tmp_path / "r"), "--root", f"trumans={tmp_path}"]) == 2
    assert "TRUMANS_VISION_DAMON_ROOT" in capsys.readouterr().err


def test_eval_contact_prints_table5_layout(tmp_path, capsys):
    p = contact_recipe(tmp_path)
    out = tmp_path / "run"
    roots = ["--root", f"damon={tmp_path}", "--root", f"trumans={tmp_path}"]
    assert main(["train", str(p), "--out", str(out), *roots, "--set", "train.steps=4", "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["eval", str(out / "checkpoint.pt"), "--dataset", "damon", "--protocol", "deco", *roots,
                 "--json", str(tmp_path / "res.json"), "--no-progress"]) == 0
    table = capsys.readouterr().out
    assert "Table 5 layout" in table and "SYN-DAMON + SYN-TRUMANS (1:1)" in table
    for col in ("Precision", "Recall", "F1", "FP geo. edges (cm)", "FN geo. edges (cm)"):
        assert col in table
    assert "geodesic = shortest paths along mesh edges" in table  # which geodesic the columns used
    res = json.loads((tmp_path / "res.json").read_text())[0]
    assert res["n"] == 8 and 0 <= res["f1"] <= 1 and res["geo_fp_cm"] >= 0 and res["geodesic"] == "edges"
    assert main(["eval", str(out / "checkpoint.pt"), "--dataset", "damon", "--protocol", "deco", *roots,
                 "--geodesic", "exact", "--json", str(tmp_path / "exact.json"), "--no-progress"]) == 0
    table = capsys.readouterr().out
    assert "FP geo. exact (cm)" in table and "geodesic = exact surface geodesics" in table
    exact = json.loads((tmp_path / "exact.json").read_text())[0]
    assert exact["geodesic"] == "exact" and exact["precision"] == res["precision"]
    assert main(["eval", str(out / "checkpoint.pt"), "--dataset", "damon", "--protocol", "deco", *roots,
                 "--geodesic", "matrix", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--geodesic-matrix" in err
    assert main(["eval", str(out / "checkpoint.pt"), "--dataset", "damon", "--protocol", "3dpw-official",
                 *roots]) == 2
    assert "for mesh models" in capsys.readouterr().err


def test_eval_explains_the_contact_columns_of_an_empty_prediction(tmp_path, capsys):
    """A model that predicts no contact (TinyEstimator at its initial weights: every probability 0.12) reads
    `Precision 1.000 Recall 0.000 F1 0.000` beside a large FP error; the table says why, per protocol."""
    p = contact_recipe(tmp_path)
    out = tmp_path / "run"
    roots = ["--root", f"damon={tmp_path}", "--root", f"trumans={tmp_path}"]
    assert main(["train", str(p), "--out", str(out), *roots, "--model", "trumans_vision.train.models:TinyEstimator",
                 "--set", "train.steps=1", "--set", "train.lr=0", "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["eval", str(out / "checkpoint.pt"), "--dataset", "damon", "--protocol", "deco", *roots,
                 "--json", str(tmp_path / "r.json"), "--no-progress"]) == 0
    table = capsys.readouterr().out
    row = table.splitlines()[3].split()
    assert row[-6:-3] == ["1.000", "0.000", "0.000"] and float(row[-3]) > 5.0 and float(row[-2]) == 0.0
    assert ("8 of 8 samples have an empty prediction (no vertex >= 0.5): precision 1, recall 0 (DECO's rule), F1 0, "
            "and their FP geo. is the mean distance of every vertex to the GT contact") in table
    res = json.loads((tmp_path / "r.json").read_text())[0]
    assert res["empty_prediction"] == 8 and res["empty_gt"] == 0
    assert main(["eval", str(out / "checkpoint.pt"), "--dataset", "damon", "--protocol", "bstro", *roots,
                 "--no-progress"]) == 0
    table = capsys.readouterr().out
    assert table.splitlines()[3].split()[-6:-4] == ["0.000", "0.000"]
    assert "precision 0, recall 0 (BSTRO's rule)" in table
