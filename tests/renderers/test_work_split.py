"""renderers.work_split: balanced deal by frame counts and shard ids from torchrun / Slurm variables."""

from __future__ import annotations

import numpy as np
import pytest

from trumans_vision.renderers.work_split import balanced_shards, parse_shard, shard_from_env


def test_hand_example():
    # one long segment and six short ones: round-robin would give 100+10+10 vs 10+10+10 frames
    assert balanced_shards([100, 10, 10, 10, 10, 10, 10], 2) == [[0], [1, 2, 3, 4, 5, 6]]
    assert balanced_shards([5, 5, 5, 5], 3) == [[0, 3], [1], [2]]
    assert balanced_shards([7], 3) == [[0], [], []]


@pytest.mark.parametrize("seed", range(6))
def test_disjoint_covering_balanced_deterministic(seed):
    rng = np.random.default_rng(seed)
    lengths = rng.integers(300, 3000, size=int(rng.integers(5, 120))).tolist()    # 10x spread, like the release
    for n in (1, 2, 3, 7, 16, 64):
        shards = balanced_shards(lengths, n)
        flat = [i for s in shards for i in s]
        assert sorted(flat) == list(range(len(lengths)))                        # disjoint and covering
        assert all(s == sorted(s) for s in shards)
        loads = [sum(lengths[i] for i in s) for s in shards]
        heavy = int(np.argmax(loads))
        # heaviest - lightest <= one segment of the heaviest shard
        assert max(loads) - min(loads) <= max(lengths[i] for i in shards[heavy])
        assert balanced_shards(list(lengths), n) == shards                      # deterministic
        if n == 7 and len(lengths) > 50:
            rr = [sum(lengths[i::n]) for i in range(n)]
            assert max(loads) - min(loads) <= max(rr) - min(rr)                 # never worse than round-robin


def test_env_torchrun_slurm_and_array():
    assert shard_from_env({}) == (0, 1)
    assert shard_from_env({"RANK": "3", "WORLD_SIZE": "8", "SLURM_PROCID": "1", "SLURM_NTASKS": "2"}) == (3, 8)
    assert shard_from_env({"SLURM_PROCID": "1", "SLURM_NTASKS": "4"}) == (1, 4)
    assert shard_from_env({"SLURM_ARRAY_TASK_ID": "5", "SLURM_ARRAY_TASK_COUNT": "10"}) == (5, 10)
    assert shard_from_env({"SLURM_ARRAY_TASK_ID": "5", "SLURM_ARRAY_TASK_COUNT": "10",
                           "SLURM_ARRAY_TASK_MIN": "1"}) == (4, 10)
    # an array of 3 jobs with 4 tasks each: 12 shards
    env = {"SLURM_ARRAY_TASK_ID": "2", "SLURM_ARRAY_TASK_COUNT": "3", "SLURM_PROCID": "1", "SLURM_NTASKS": "4"}
    assert shard_from_env(env) == (9, 12)
    seen = {shard_from_env({**env, "SLURM_ARRAY_TASK_ID": str(a), "SLURM_PROCID": str(p)})
            for a in range(3) for p in range(4)}
    assert seen == {(i, 12) for i in range(12)}
    with pytest.raises(ValueError, match="SLURM_ARRAY_TASK_ID"):
        shard_from_env({"SLURM_ARRAY_TASK_ID": "10", "SLURM_ARRAY_TASK_COUNT": "10"})
    with pytest.raises(ValueError, match="RANK/WORLD_SIZE"):
        shard_from_env({"RANK": "x"})
    with pytest.raises(ValueError, match="RANK/WORLD_SIZE"):
        shard_from_env({"RANK": "2", "WORLD_SIZE": "2"})
    assert parse_shard("1/3") == (1, 3)
    with pytest.raises(ValueError, match="i/N"):
        parse_shard("1-3")
