"""The demo's training step: synthetic 3DPW, RICH and DAMON beside the rendered TRUMANS frames, a few steps of
``mesh_3dpw_trumans_2to1`` and ``contact_damon_trumans_1to1`` through the real CLI, then ``eval`` of each
under the recipe's protocol, printed in the layouts of the paper's Tables 4 and 5.

Small on purpose (64 x 64 crops, a few steps of :class:`~trumans_vision.train.models.TinyEstimator`
plugged in with ``--model``, from random weights): the numbers show the chain runs, nothing about
accuracy (docs/RESULTS.md says the same of its longer smoke run with the built-in models).
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

__all__ = ["write_peers", "run_cli", "train_and_evaluate"]

TINY = "trumans_vision.train.models:TinyEstimator"  # the demo also shows the --model plug-in path
SMALL = ["--model", TINY, "--set", "image_size=64", "--set", "train.num_workers=0", "--set", "train.log_every=1",
         "--set", "train.ckpt_every=0", "--set", "train.lr=1e-3", "--set", "eval.batch_size=8", "--no-progress"]
RUNS = (("mesh_3dpw_trumans_2to1", "3dpw", "3dpw-official", 3), ("contact_damon_trumans_1to1", "damon", "deco", 2))


def write_peers(out: Path) -> dict[str, Path]:
    """Synthetic 3DPW (train + test), RICH (train + test) and DAMON (trainval + test) in their official
    layouts under ``out`` (``out/3DPW``, ``out/RICH``, ``out/DAMON``: the README's snippets read them)."""
    from trumans_vision.synthetic.peers import write_damon, write_pw3d, write_rich

    roots = {"3dpw": out / "3DPW", "rich": out / "RICH", "damon": out / "DAMON"}
    if not (roots["3dpw"] / "sequenceFiles" / "test").is_dir():
        write_pw3d(roots["3dpw"], "train")
        write_pw3d(roots["3dpw"], "test", seed=1)
    if not (roots["rich"] / "data" / "bodies" / "test").is_dir():
        write_rich(roots["rich"], "train")
        write_rich(roots["rich"], "test", seed=3)
    if not (roots["damon"] / "hot_dca_test.npz").is_file():
        write_damon(roots["damon"], n=4, file="hot_dca_trainval.npz")
        write_damon(roots["damon"], n=3, file="hot_dca_test.npz", seed=5)
    return roots


def run_cli(args: list[str]) -> str:
    """Run the real CLI in-process; returns its stdout (raises RuntimeError on a non-zero exit)."""
    from trumans_vision.cli import main

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(args)
    if code != 0:
        raise RuntimeError(f"trumans-vision {' '.join(args)}: exit {code}")
    return buf.getvalue()


def train_and_evaluate(out: Path, rendered: Path, steps: int = 4) -> list[str]:
    """Train both recipes ``steps`` steps into ``out/runs`` (reused when complete) and return the two
    tables ``eval`` prints."""
    from trumans_vision.train.loop import load_checkpoint

    roots = {**write_peers(out), "trumans": rendered}
    tables = []
    for name, dataset, protocol, batch in RUNS:
        run = out / "runs" / name
        root_args = ["--root", f"{dataset}={roots[dataset]}", "--root", f"trumans={rendered}"]
        ckpt = run / "checkpoint.pt"
        if ckpt.is_file() and load_checkpoint(ckpt)["step"] < steps:
            run_cli(["train", name, "--out", str(run), "--resume", "--set", f"train.steps={steps}", *root_args,
                  "--no-progress"])
        elif not ckpt.is_file():
            run_cli(["train", name, "--out", str(run), "--set", f"train.steps={steps}",
                  "--set", f"train.batch_size={batch}", *root_args, *SMALL])
        text = run_cli(["eval", str(ckpt), "--dataset", dataset, "--protocol", protocol, *root_args,
                     "--json", str(run / "eval.json"), "--no-progress"])
        tables.append(text.strip())
        json.loads((run / "eval.json").read_text())  # written and readable
    return tables
