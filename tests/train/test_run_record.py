"""A run stores the roots it read and its body model; `--resume` (and `eval`) reuse them, `--root` on resume
replaces a saved root with a printed line, another body model is refused in one line. Through the CLI."""

import json
from pathlib import Path

import pytest
import yaml

from tests.train.test_cli import contact_recipe
from trumans_vision.cli import main
from trumans_vision.train.loop import load_checkpoint


@pytest.fixture(autouse=True)
def _no_env_roots(monkeypatch):
    for name in ("DAMON", "TRUMANS"):
        monkeypatch.delenv(f"TRUMANS_VISION_{name}_ROOT", raising=False)
    monkeypatch.delenv("TRUMANS_VISION_BODY_MODELS", raising=False)


def _first_run(tmp_path, monkeypatch, *extra):
    monkeypatch.chdir(tmp_path)  # a relative --root is saved as the absolute folder it named
    p = contact_recipe(tmp_path)
    (tmp_path / "damon_data").mkdir()
    (tmp_path / "trumans_data").mkdir()
    out = tmp_path / "run"
    assert main(["train", str(p), "--out", str(out), "--root", "damon=damon_data", "--root",
                 f"trumans={tmp_path / 'trumans_data'}", "--set", "train.steps=4", "--stop-at", "2",
                 "--no-progress", *extra]) == 0
    return p, out


def _step(capsys) -> int:
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])["step"]


def test_the_readme_resume_example_needs_no_root(tmp_path, capsys, monkeypatch):
    """`train RECIPE --out RUN --resume --set train.steps=N` as the README writes it (no --root): it used
    to stop with `dataset damon: no root folder`."""
    p, out = _first_run(tmp_path, monkeypatch)
    saved = yaml.safe_load((out / "recipe.yaml").read_text())
    assert saved["datasets"]["damon"]["root"] == str((tmp_path / "damon_data").resolve())
    assert saved["datasets"]["trumans"]["root"] == str((tmp_path / "trumans_data").resolve())
    capsys.readouterr()
    monkeypatch.chdir(tmp_path.parent)  # and found from another working folder
    assert main(["train", str(p), "--out", str(out), "--resume", "--set", "train.steps=6", "--no-progress"]) == 0
    assert _step(capsys) == 6
    # eval finds the recipe's datasets without --root too
    assert main(["eval", str(out / "checkpoint.pt"), "--dataset", "damon", "--protocol", "deco", "--no-progress"]) == 0
    assert "Table 5 layout" in capsys.readouterr().out


def test_root_on_resume_replaces_the_saved_one_with_a_printed_line(tmp_path, capsys, monkeypatch):
    p, out = _first_run(tmp_path, monkeypatch)
    capsys.readouterr()
    moved = tmp_path / "moved_damon"
    moved.mkdir()
    assert main(["train", str(p), "--out", str(out), "--resume", "--root", f"damon={moved}", "--no-progress"]) == 0
    captured = capsys.readouterr()
    old = (tmp_path / "damon_data").resolve()
    assert f"train: --root damon={moved} replaces the run's damon root {old}" in captured.err.splitlines()
    assert json.loads(captured.out.strip().splitlines()[-1])["step"] == 4
    assert load_checkpoint(out / "checkpoint.pt")["recipe"]["datasets"]["damon"]["root"] == str(moved.resolve())
    # the same root again says nothing
    assert main(["train", str(p), "--out", str(out), "--resume", "--root", f"damon={moved}",
                 "--set", "train.steps=5", "--no-progress"]) == 0
    assert "replaces" not in capsys.readouterr().err


@pytest.fixture(scope="module")
def other_models(tmp_path_factory):
    from tests.fixtures.models import write_other_smplx

    root = tmp_path_factory.mktemp("other_models")
    return write_other_smplx(root / "a", lift=0.03), write_other_smplx(root / "b", lift=0.05)


def test_the_body_model_is_recorded_and_reused_on_resume(tmp_path, capsys, monkeypatch, other_models):
    from trumans_vision.body import BodyModel
    from trumans_vision.body.provenance import model_record

    a, b = other_models
    p, out = _first_run(tmp_path, monkeypatch, "--model-path", str(a))
    ck = load_checkpoint(out / "checkpoint.pt")
    assert ck["model_path"] == str(a.resolve())  # the folder given (loaders pick their gendered files in it)
    assert ck["body_model"] == model_record(BodyModel("smplx", model_path=a))
    assert ck["body_model"]["mannequin"] is False
    capsys.readouterr()
    monkeypatch.setenv("TRUMANS_VISION_BODY_MODELS", str(b))  # the saved model beats the environment
    assert main(["train", str(p), "--out", str(out), "--resume", "--set", "train.steps=3", "--no-progress"]) == 0
    assert _step(capsys) == 3
    code = main(["train", str(p), "--out", str(out), "--resume", "--model-path", str(b), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert "--resume: the run was trained on licensed smplx neutral" in err and "body_model_sha256" in err


def test_a_mannequin_run_refuses_to_resume_on_another_model(tmp_path, capsys, monkeypatch, other_models):
    p, out = _first_run(tmp_path, monkeypatch)
    ck = load_checkpoint(out / "checkpoint.pt")
    assert ck["model_path"] is None and ck["body_model"]["mannequin"] is True
    capsys.readouterr()
    code = main(["train", str(p), "--out", str(out), "--resume", "--model-path", str(other_models[0]),
                 "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert "the run was trained on mannequin smplx neutral" in err and "this command resolves licensed" in err
    assert not Path(out / "checkpoint.pt.tmp").exists() and load_checkpoint(out / "checkpoint.pt")["step"] == 2
