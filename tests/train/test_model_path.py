"""--model-path reaches the loaders of `train` and `eval`: a dataset rendered with another body model
trains and evaluates with it, and is refused (one line, exit 2) without it."""

import yaml

from tests.fixtures.models import write_other_smplx
from trumans_vision.cli import main


def _recipe(tmp_path):
    r = {"title": "TRUMANS only", "task": "contact", "body_model": "smplx", "image_size": 48,
         "datasets": {"trumans": {"loader": "TrumansFrames",
                                  "args": {"views": ["follow"], "modalities": ["rgb"], "body_model": "smplx"}}},
         "ratios": "trumans:1",
         "train": {"steps": 2, "batch_size": 2, "num_workers": 0, "log_every": 1, "ckpt_every": 0},
         "loss": {"contact": 1.0},
         "eval": {"dataset": "trumans", "protocol": "deco", "batch_size": 2, "geodesic": "edges"}}
    p = tmp_path / "trumans_contact.yaml"
    p.write_text(yaml.safe_dump(r))
    return p


def test_train_and_eval_model_path(trumans_synth, tmp_path, capsys):
    other = write_other_smplx(tmp_path / "model")
    data = tmp_path / "rendered"
    assert main(["render", str(trumans_synth.root), str(data), "--segments", trumans_synth.segments[0]["name"],
                 "--views", "follow", "--modalities", "rgb", "--scale", "0.25", "--every", "20", "--quiet",
                 "--model-path", str(other)]) == 0
    p = _recipe(tmp_path)
    root = ["--root", f"trumans={data}"]
    capsys.readouterr()
    assert main(["train", str(p), "--out", str(tmp_path / "bad"), *root, "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "contact labels are vertex ids of the licensed smplx male" in err
    run = tmp_path / "run"
    assert main(["train", str(p), "--out", str(run), *root, "--no-progress", "--model-path", str(other)]) == 0
    capsys.readouterr()
    assert main(["eval", str(run / "checkpoint.pt"), "--dataset", "trumans", *root, "--no-progress",
                 "--model-path", str(other)]) == 0
    table = capsys.readouterr().out
    assert "Table 5 layout" in table and "FP geo. edges (cm)" in table
    assert main(["eval", str(run / "checkpoint.pt"), "--dataset", "trumans", *root, "--no-progress"]) == 2
    assert "contact labels are vertex ids" in capsys.readouterr().err
