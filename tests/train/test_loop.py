"""Training loop: the same batches and bit-identical weights after a resume; the loss goes down."""

import json

import pytest
import torch

from trumans_vision.train.data import build_datasets
from trumans_vision.train.loop import load_checkpoint, train
from trumans_vision.train.recipe import load_recipe

SYN = "tests.train.synthetic:SchemaSamples"


def mesh_recipe(steps=20, **train):
    return load_recipe({
        "name": "mesh_syn", "title": "SYN-3DPW + SYN-TRUMANS (2:1)", "task": "mesh", "body_model": "smpl",
        "image_size": 48,
        "datasets": {"3dpw": {"loader": SYN, "args": {"n": 10, "name": "3dpw", "body_model": "smpl"}},
                     "trumans": {"loader": SYN,
                                 "args": {"n": 30, "name": "trumans", "body_model": "smplx", "seed": 1}}},
        "ratios": "3dpw:2,trumans:1", "epoch_of": "3dpw",
        "loss": {"joints3d": 0.0},
        "train": {"steps": steps, "batch_size": 6, "num_workers": 0, "log_every": 1, "ckpt_every": 0, "lr": 3e-4,
                  **train},
        "eval": {"dataset": "3dpw", "protocol": "3dpw-official", "batch_size": 8}}, [])


class Recorder(torch.utils.data.Dataset):
    """Logs which (dataset, index) the loop asks for, in order (num_workers=0: no prefetch)."""

    def __init__(self, name, ds, seen):
        self.name, self.ds, self.seen = name, ds, seen

    def __len__(self):
        return len(self.ds)

    def __getitem__(self, i):
        self.seen.append((self.name, int(i)))
        return self.ds[i]


def recorded(recipe, tmp_path, seen):
    built = build_datasets(recipe, roots={n: str(tmp_path) for n in recipe["datasets"]})
    return {n: Recorder(n, d, seen) for n, d in built.items()}


def test_resume_gives_same_batches_and_bit_identical_weights(tmp_path):
    r = mesh_recipe(20)
    seen_full, seen_split = [], []
    train(r, tmp_path / "full", datasets=recorded(r, tmp_path, seen_full), progress=False)
    s1 = train(r, tmp_path / "split", datasets=recorded(r, tmp_path, seen_split), stop_at=10, progress=False)
    assert s1["step"] == 10 and load_checkpoint(tmp_path / "split" / "checkpoint.pt")["step"] == 10
    with pytest.raises(FileExistsError, match="--resume"):
        train(r, tmp_path / "split", datasets=recorded(r, tmp_path, []), progress=False)
    s2 = train(r, tmp_path / "split", datasets=recorded(r, tmp_path, seen_split), resume=True, progress=False)
    assert s2["step"] == 20
    assert seen_split == seen_full and len(seen_full) == 20 * 6
    a = load_checkpoint(tmp_path / "full" / "checkpoint.pt")
    b = load_checkpoint(tmp_path / "split" / "checkpoint.pt")
    assert a["model"].keys() == b["model"].keys()
    for k in a["model"]:
        assert torch.equal(a["model"][k], b["model"][k]), k
    # every batch of the run had the exact 4 + 2 counts
    for step in range(20):
        names = [n for n, _ in seen_full[step * 6 : (step + 1) * 6]]
        assert names.count("3dpw") == 4 and names.count("trumans") == 2
    log = [json.loads(x) for x in (tmp_path / "split" / "log.jsonl").read_text().splitlines()]
    assert [x["step"] for x in log] == list(range(1, 21))
    full_log = [json.loads(x) for x in (tmp_path / "full" / "log.jsonl").read_text().splitlines()]
    assert [x["loss"] for x in log] == [x["loss"] for x in full_log]
    # and training does something: the loss of the last steps is well below the first ones
    assert sum(x["loss"] for x in log[-4:]) < 0.7 * sum(x["loss"] for x in log[:4])
