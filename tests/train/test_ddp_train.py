"""The training loop under DDP: two gloo processes on loopback, as `torchrun --nproc_per_node 2` runs it."""

import json
import os

import pytest

from tests.train.spawn import free_port, run_spawned


def _worker(rank, port, out):
    os.environ.update(WORLD_SIZE="2", RANK=str(rank), LOCAL_RANK=str(rank), MASTER_ADDR="127.0.0.1",
                      MASTER_PORT=str(port), GLOO_SOCKET_IFNAME="lo", CUDA_VISIBLE_DEVICES="")
    import torch
    import torch.distributed as dist

    torch.set_num_threads(1)
    from tests.train.test_loop import Recorder, mesh_recipe
    from trumans_vision.train.data import build_datasets
    from trumans_vision.train.loop import train

    r = mesh_recipe(3)
    seen = []
    built = build_datasets(r, roots={"3dpw": out, "trumans": out})
    summary = train(r, out, datasets={n: Recorder(n, d, seen) for n, d in built.items()}, progress=False)
    with open(os.path.join(out, f"rank{rank}.json"), "w") as f:
        json.dump({"summary": summary, "seen": seen}, f)
    dist.destroy_process_group()


@pytest.mark.slow
def test_two_rank_gloo_training(tmp_path):
    run_spawned(_worker, (free_port(), str(tmp_path)), nprocs=2, seconds=120, what="two-rank training")
    ranks = [json.loads((tmp_path / f"rank{r}.json").read_text()) for r in range(2)]
    assert [x["summary"]["world_size"] for x in ranks] == [2, 2]
    assert all(x["summary"]["step"] == 3 for x in ranks)
    for x in ranks:  # each rank's batches have the exact per-rank counts (4 + 2 of batch 6)
        names = [n for n, _ in x["seen"]]
        assert len(names) == 18 and names.count("3dpw") == 12 and names.count("trumans") == 6
    # within one pass of the 10 3dpw samples (5 steps of 2 x 4) the ranks draw disjoint items
    first = [set(i for n, i in x["seen"][:6] if n == "3dpw") for x in ranks]
    assert not first[0] & first[1]
    log = [json.loads(x) for x in (tmp_path / "log.jsonl").read_text().splitlines()]
    assert [x["step"] for x in log] == [1, 2, 3] and all(x["world_size"] == 2 for x in log)
    assert (tmp_path / "checkpoint.pt").is_file()
