"""`trumans-vision train --root trumans=SHARDS` trains exactly as on the rendered folder (same samples)."""

from __future__ import annotations

import json

import pytest
import torch
import yaml

from trumans_vision.cli import main

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")
SYN = "tests.train.synthetic:SchemaSamples"


@pytest.fixture(scope="module")
def rendered_and_shards(trumans_synth, tmp_path_factory):
    from trumans_vision.body import BodyModel
    from trumans_vision.loaders.trumans_shards import pack_rendered
    from trumans_vision.renderers.job import render_release

    torch.set_num_threads(1)
    d = tmp_path_factory.mktemp("train_shards")
    segs = [s["name"] for s in trumans_synth.segments[:2]]
    render_release(trumans_synth.root, d / "rendered", views="follow", modalities=("rgb", "depth", "seg"),
                   every=10, scale=0.25, segments=segs, body_model=BodyModel("smplx", gender="male"), progress=False)
    pack_rendered(d / "rendered", d / "shards", shard_size="50KB", progress=False)
    return d / "rendered", d / "shards"


def test_train_on_shards_equals_train_on_folder(rendered_and_shards, tmp_path, capsys):
    rendered, shards = rendered_and_shards
    r = {"title": "SYN-DAMON + TRUMANS (1:1)", "task": "contact", "body_model": "smplx", "image_size": 48,
         "datasets": {
             "damon": {"loader": SYN, "split": "train", "args": {"n": 8, "name": "damon", "contact": True}},
             "trumans": {"loader": "TrumansFrames", "args": {"views": ["follow"], "modalities": ["rgb"]}}},
         "ratios": "damon:1,trumans:1",
         "train": {"steps": 4, "batch_size": 4, "num_workers": 2, "log_every": 1, "ckpt_every": 0, "lr": 1e-3},
         "loss": {"contact": 1.0, "contact_pos_weight": 1.0},
         "eval": {"dataset": "damon", "protocol": "deco", "batch_size": 8}}
    p = tmp_path / "contact_mix.yaml"
    p.write_text(yaml.safe_dump(r))
    logs = {}
    for name, root in (("folder", rendered), ("shards", shards)):
        out = tmp_path / name
        assert main(["train", str(p), "--out", str(out), "--root", f"damon={tmp_path}", "--root",
                     f"trumans={root}", "--no-progress"]) == 0
        capsys.readouterr()
        logs[name] = [json.loads(x) for x in (out / "log.jsonl").read_text().splitlines()]
    assert len(logs["shards"]) == 4
    assert [x["contact"] for x in logs["shards"]] == [x["contact"] for x in logs["folder"]]
