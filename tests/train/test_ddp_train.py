"""The training loop under DDP: two gloo processes on loopback, as `torchrun --nproc_per_node 2` runs it.

Weights: DDP all-reduces (averages) the gradients, so both ranks take the same step and end with the
same parameters. They also equal one process with the doubled batch where the maths allows it: each
rank's loss is a mean over its own samples, and the average of the two per-rank means is the mean of
the doubled batch only when (1) no layer mixes samples (BatchNorm normalises with per-rank batch
statistics and keeps per-rank running buffers), (2) nothing random differs per rank (dropout draws from
each rank's own generator), and (3) both ranks hold the same number of labelled samples for every loss
term (a masked mean over 3 + 1 labelled samples weighs them differently from one over 4). The user
model of these tests (tests/train/user_model_source.py: a conv, no BatchNorm, no dropout) on samples
that all carry a body satisfies all three; the built-in ResNet does not (BatchNorm, dropout), so for
it only the two ranks' parameters are compared.
"""

import json
import os
import sys

import pytest
import torch

from tests.train.spawn import free_port, run_spawned


def _worker(rank, port, out, mode, user_dir):
    os.environ.update(WORLD_SIZE="2", RANK=str(rank), LOCAL_RANK=str(rank), MASTER_ADDR="127.0.0.1",
                      MASTER_PORT=str(port), GLOO_SOCKET_IFNAME="lo", CUDA_VISIBLE_DEVICES="")
    import torch
    import torch.distributed as dist

    torch.set_num_threads(1)
    sys.path.insert(0, user_dir)
    import trumans_vision.train.contract as contract
    from tests.train.test_loop import Recorder
    from trumans_vision.train.data import build_datasets
    from trumans_vision.train.loop import train

    built_models = []
    real_build = contract.build_model

    def capture(*a, **k):  # keep the model the loop trains, to compare both ranks' weights
        m = real_build(*a, **k)
        built_models.append(m)
        return m

    contract.build_model = capture
    r = _recipe(mode, batch_size=6)
    seen = []
    built = build_datasets(r, roots={"3dpw": out, "trumans": out})
    summary = train(r, out, datasets={n: Recorder(n, d, seen) for n, d in built.items()}, progress=False)
    torch.save(built_models[0].state_dict(), os.path.join(out, f"rank{rank}.pt"))
    with open(os.path.join(out, f"rank{rank}.json"), "w") as f:
        json.dump({"summary": summary, "seen": seen}, f)
    dist.destroy_process_group()


def _recipe(mode, batch_size, steps=3):
    from tests.train.test_loop import mesh_recipe

    if mode == "builtin":
        return mesh_recipe(steps, batch_size=batch_size)
    r = mesh_recipe(steps, batch_size=batch_size, lr=3e-3, weight_decay=0.01, grad_clip=1.0,
                    schedule={"name": "cosine", "warmup_steps": 1})
    r["model"] = {"name": "my_estimators:make", "args": {"width": 6}}
    return r


def _spawn(tmp_path, mode):
    from tests.train.user_model_source import write_user_module

    user = tmp_path / "user"
    user.mkdir()
    write_user_module(user)
    out = tmp_path / "ddp"
    out.mkdir()
    run_spawned(_worker, (free_port(), str(out), mode, str(user)), nprocs=2, seconds=150, what="two-rank training")
    return out, user


@pytest.mark.slow
def test_two_rank_gloo_training(tmp_path):
    out, _ = _spawn(tmp_path, "builtin")
    ranks = [json.loads((out / f"rank{r}.json").read_text()) for r in range(2)]
    assert [x["summary"]["world_size"] for x in ranks] == [2, 2]
    assert all(x["summary"]["step"] == 3 for x in ranks)
    for x in ranks:  # each rank's batches have the exact per-rank counts (4 + 2 of batch 6)
        names = [n for n, _ in x["seen"]]
        assert len(names) == 18 and names.count("3dpw") == 12 and names.count("trumans") == 6
    # within one pass of the 10 3dpw samples (5 steps of 2 x 4) the ranks draw disjoint items
    first = [set(i for n, i in x["seen"][:6] if n == "3dpw") for x in ranks]
    assert not first[0] & first[1]
    log = [json.loads(x) for x in (out / "log.jsonl").read_text().splitlines()]
    assert [x["step"] for x in log] == [1, 2, 3] and all(x["world_size"] == 2 for x in log)
    assert (out / "checkpoint.pt").is_file()
    # the parameters agree bit for bit on both ranks (BatchNorm running buffers are per rank: not compared)
    a, b = torch.load(out / "rank0.pt"), torch.load(out / "rank1.pt")
    params = [k for k in a if not k.endswith(("running_mean", "running_var", "num_batches_tracked"))]
    assert len(params) > 60
    for k in params:
        assert torch.equal(a[k], b[k]), k


@pytest.mark.slow
def test_two_ranks_equal_one_process_with_the_global_batch(tmp_path, monkeypatch):
    from tests.train.test_loop import Recorder
    from trumans_vision.train.data import build_datasets
    from trumans_vision.train.loop import load_checkpoint, train

    out, user = _spawn(tmp_path, "user")
    a, b = torch.load(out / "rank0.pt"), torch.load(out / "rank1.pt")
    for k in a:
        assert torch.equal(a[k], b[k]), k
    ranks = [json.loads((out / f"rank{r}.json").read_text()) for r in range(2)]
    # one process, batch 12 = the two ranks' batches of 6 together, same seed and schedule
    monkeypatch.syspath_prepend(str(user))
    r = _recipe("user", batch_size=12)
    seen = []
    built = build_datasets(r, roots={"3dpw": str(out), "trumans": str(out)})
    train(r, tmp_path / "one", datasets={n: Recorder(n, d, seen) for n, d in built.items()}, progress=False)
    for step in range(3):  # the same samples per global step
        union = ranks[0]["seen"][step * 6 : step * 6 + 6] + ranks[1]["seen"][step * 6 : step * 6 + 6]
        assert sorted(map(tuple, union)) == sorted(map(tuple, seen[step * 12 : step * 12 + 12]))
    one = load_checkpoint(tmp_path / "one" / "checkpoint.pt")["model"]
    moved = 0.0
    for k in a:  # equal up to float32 rounding (sums in another order), and training moved them
        torch.testing.assert_close(a[k], one[k], rtol=1e-5, atol=1e-6)
        moved = max(moved, float((a[k] - load_init(user)[k]).abs().max()))
    assert moved > 1e-3


def load_init(user_dir):
    """The model as the loop initialises it (seed 0), to check that the runs moved the weights."""
    sys.path.insert(0, str(user_dir))
    from trumans_vision.train.contract import build_model

    torch.manual_seed(0)
    return build_model("mesh", "smpl", "my_estimators:make", width=6).state_dict()
