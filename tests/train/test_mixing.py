"""RatioBatchSampler: exact counts, reshuffling, epochs, DDP shards (two gloo processes), resume."""

import collections
import json
import os
import sys

import pytest

from tests.train.spawn import free_port, run_spawned
from trumans_vision.train import RatioBatchSampler
from trumans_vision.train.mixing import exact_counts

SIZES = {"trumans": 1000, "3dpw": 300}


def split(batch, sizes=SIZES):
    n0 = list(sizes.values())[0]
    return [i for i in batch if i < n0], [i - n0 for i in batch if i >= n0]


def test_exact_counts_over_1000_batches():
    s = RatioBatchSampler(sizes=SIZES, ratios="trumans:2,3dpw:1", batch_size=24, seed=0, steps=1000)
    assert s.counts == {"trumans": 16, "3dpw": 8}
    seen = collections.Counter()
    batches = list(s)
    assert len(batches) == 1000 == len(s)
    for b in batches:
        t, p = split(b)
        assert len(t) == 16 and len(p) == 8
        assert all(0 <= i < 1000 for i in t) and all(0 <= i < 300 for i in p)
        seen.update(p)
    # 3dpw is reshuffled each time it is exhausted: 8000 draws over 300 items, each pass a permutation
    flat = [i - 1000 for b in batches for i in b if i >= 1000]
    for k in range(len(flat) // 300):
        assert sorted(flat[k * 300 : (k + 1) * 300]) == list(range(300))
    assert flat[:300] != flat[300:600]  # a new order per pass
    assert set(seen.values()) <= {26, 27}  # 8000 / 300 = 26.67 draws each


def test_exact_counts_or_an_error_naming_batch_and_ratios():
    assert exact_counts({"a": 1, "b": 1, "c": 1}, 12) == {"a": 4, "b": 4, "c": 4}
    assert exact_counts({"a": 0.7, "b": 0.2, "c": 0.1}, 10) == {"a": 7, "b": 2, "c": 1}
    assert exact_counts({"a": 2, "b": 2}, 6) == {"a": 3, "b": 3}  # 2:2 is 1:1
    s = RatioBatchSampler({"a": 50, "b": 50, "c": 50}, "a:0.7,b:0.2,c:0.1", batch_size=10)
    assert s.counts == {"a": 7, "b": 2, "c": 1}  # floats that do not sum exactly to 1 are fine
    # a batch the ratios do not divide is an error, never rounded (3 + 1 is not 2:1)
    with pytest.raises(ValueError, match=r"^batch_size: 4 is not a multiple of 3, the sum of the ratios "
                                         r"trumans:2,3dpw:1: .*use 3 or 6$"):
        RatioBatchSampler(SIZES, "trumans:2,3dpw:1", batch_size=4)
    with pytest.raises(ValueError, match=r"7 is not a multiple of 2, the sum of the ratios a:2,b:2 \(reduced to "
                                         r"1:1\).*use 6 or 8$"):
        exact_counts({"a": 2, "b": 2}, 7)
    with pytest.raises(ValueError, match="use integer ratios"):
        exact_counts({"a": 0.7, "b": 0.25}, 10)
    with pytest.raises(ValueError, match="use 11$"):
        exact_counts({"a": 10, "b": 1}, 4)


def test_epoch_is_a_pass_over_the_named_dataset():
    s = RatioBatchSampler(SIZES, "trumans:2,3dpw:1", batch_size=24, epoch_of="3dpw")
    assert len(s) == 300 // 8 == 37
    e0 = list(s)
    assert len(e0) == 37 and s.epoch == 1
    e1 = list(s)
    assert len(e1) == 37 and e0 != e1
    # the default epoch is one pass over the first dataset in sizes
    assert len(RatioBatchSampler(SIZES, "trumans:2,3dpw:1", batch_size=24)) == 1000 // 16


def test_seeded_and_resume_gives_the_same_next_batch():
    a = RatioBatchSampler(SIZES, "trumans:1,3dpw:1", batch_size=8, seed=3, steps=50)
    b = RatioBatchSampler(SIZES, "trumans:1,3dpw:1", batch_size=8, seed=3, steps=50)
    c = RatioBatchSampler(SIZES, "trumans:1,3dpw:1", batch_size=8, seed=4, steps=50)
    full = list(a)
    assert full == list(b) and full != list(c)
    it = iter(RatioBatchSampler(SIZES, "trumans:1,3dpw:1", batch_size=8, seed=3, steps=50))
    first = [next(it) for _ in range(12)]  # a DataLoader may have drawn more than it consumed
    d = RatioBatchSampler(SIZES, "trumans:1,3dpw:1", batch_size=8, seed=3, steps=50)
    state = json.loads(json.dumps(d.state_dict(position=10)))  # plain data
    e = RatioBatchSampler(SIZES, "trumans:1,3dpw:1", batch_size=8, seed=3, steps=50)
    e.load_state_dict(state)
    rest = list(e)
    assert first[:10] + rest == full
    with pytest.raises(ValueError, match="seed"):
        c.load_state_dict(state)


@pytest.mark.parametrize("ratios, match", [
    ("trumans:0,3dpw:1", "must be > 0"),
    ("trumans:-2,3dpw:1", "must be > 0"),
    ("trumans:2,rich:1", "unknown dataset 'rich'"),
    ("trumans:2", "no weight for dataset '3dpw'"),
    ("trumans:x,3dpw:1", "must be a number"),
    ("trumans2,3dpw:1", "expected 'name:weight'"),
    ("", "expected 'name:weight,...'"),
    ("trumans:1,trumans:1,3dpw:1", "given twice"),
])
def test_ratio_errors_are_one_line(ratios, match):
    with pytest.raises(ValueError, match=match) as e:
        RatioBatchSampler(SIZES, ratios, batch_size=24)
    assert "\n" not in str(e.value)


def test_other_errors():
    with pytest.raises(ValueError, match="not a multiple of 11"):
        RatioBatchSampler(SIZES, "trumans:10,3dpw:1", batch_size=4)
    with pytest.raises(ValueError, match="rank"):
        RatioBatchSampler(SIZES, "trumans:2,3dpw:1", batch_size=24, rank=2, world_size=2)
    with pytest.raises(ValueError, match="epoch_of"):
        RatioBatchSampler(SIZES, "trumans:2,3dpw:1", batch_size=24, epoch_of="rich")


def test_ranks_disjoint_in_process():
    shards = [list(RatioBatchSampler(SIZES, "trumans:2,3dpw:1", 12, seed=1, rank=r, world_size=2,
                                     epoch_of="3dpw")) for r in range(2)]
    assert len(shards[0]) == len(shards[1]) == 300 // 8
    for dataset in (0, 1):
        got = [set(i for b in sh for i in split(b)[dataset]) for sh in shards]
        assert not got[0] & got[1]
    for b in shards[0] + shards[1]:
        assert [len(x) for x in split(b)] == [8, 4]


def _ddp_worker(rank, world, port, out_dir):
    import torch
    import torch.distributed as dist

    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), GLOO_SOCKET_IFNAME="lo")
    torch.set_num_threads(1)
    dist.init_process_group("gloo", rank=rank, world_size=world, timeout=__import__("datetime").timedelta(seconds=60))
    try:
        s = RatioBatchSampler(SIZES, "trumans:2,3dpw:1", batch_size=24, seed=7, rank=None, world_size=None,
                              epoch_of="3dpw")
        batches = list(s)
        gathered = [None] * world
        dist.all_gather_object(gathered, {"rank": s.rank, "world": s.world_size, "batches": batches})
        if rank == 0:
            with open(os.path.join(out_dir, "gathered.json"), "w") as f:
                json.dump(gathered, f)
    finally:
        dist.destroy_process_group()


@pytest.mark.skipif(sys.platform == "win32", reason="gloo over loopback")
def test_two_gloo_ranks(tmp_path):
    run_spawned(_ddp_worker, (2, free_port(), str(tmp_path)), nprocs=2, seconds=90, what="the two gloo ranks")
    gathered = json.loads((tmp_path / "gathered.json").read_text())
    assert [g["rank"] for g in gathered] == [0, 1] and all(g["world"] == 2 for g in gathered)
    b0, b1 = gathered[0]["batches"], gathered[1]["batches"]
    assert len(b0) == len(b1) == 300 // 16  # one pass over 3dpw: 8 per rank batch, 16 per global step
    for b in b0 + b1:
        t, p = split(b)
        assert len(t) == 16 and len(p) == 8
    flat = [set(i for b in bs for i in b) for bs in (b0, b1)]
    assert not flat[0] & flat[1]  # disjoint across ranks
    assert len(flat[0]) == len(b0) * 24  # and no repeats within a rank over the epoch
