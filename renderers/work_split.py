"""Dealing the regeneration job's work: which segments one process renders (its job shard).

Segments are dealt by frame counts, not round-robin (real segments differ in length by 10x): longest
first (ties: release order), each to the shard with the fewest frames so far (ties: the lowest shard
id), i.e. greedy LPT. Deterministic (the same selection gives the same deal on every machine),
disjoint, covering; the heaviest and the lightest shard differ by at most the length of one segment of
the heaviest (the last segment dealt to it went to the lightest shard of that moment).

Where a process's shard comes from, first match wins:

1. ``--shard i/N`` / ``shard=(i, N)``;
2. ``RANK`` / ``WORLD_SIZE`` (torchrun);
3. Slurm: ``SLURM_PROCID`` / ``SLURM_NTASKS`` (tasks of one step, ``srun``) combined with a job array's
   ``SLURM_ARRAY_TASK_ID`` / ``SLURM_ARRAY_TASK_COUNT`` (ids counted from ``SLURM_ARRAY_TASK_MIN``):
   shard ``array_index * ntasks + procid`` of ``count * ntasks``;
4. (0, 1): everything.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

from trumans_vision._checks import UsageError

__all__ = ["parse_shard", "shard_from_env", "balanced_shards"]


def parse_shard(spec: str | None) -> tuple[int, int]:
    """``"i/N"`` -> (i, N) with 0 <= i < N; None -> (0, 1)."""
    if spec is None:
        return 0, 1
    try:
        a, b = (int(x) for x in str(spec).split("/"))
    except ValueError:
        raise UsageError(f"shard: expected i/N (e.g. 0/2), got {spec!r}") from None
    if not (b >= 1 and 0 <= a < b):
        raise UsageError(f"shard: expected 0 <= i < N, got {spec!r}")
    return a, b


def _ints(env: Mapping[str, str], *names: str) -> list[int]:
    try:
        return [int(env[n]) for n in names]
    except ValueError:
        raise UsageError(f"{'/'.join(names)}: expected integers, got "
                         f"{'/'.join(repr(env[n]) for n in names)}") from None


def shard_from_env(env: Mapping[str, str] | None = None) -> tuple[int, int]:
    """(shard, number of shards) from torchrun's or Slurm's variables (see the module docstring)."""
    env = os.environ if env is None else env
    if "RANK" in env or "WORLD_SIZE" in env:
        rank, world = _ints({"RANK": env.get("RANK", "0"), "WORLD_SIZE": env.get("WORLD_SIZE", "1")},
                            "RANK", "WORLD_SIZE")
        names = "RANK/WORLD_SIZE"
    else:
        proc, ntasks = 0, 1
        if "SLURM_PROCID" in env and "SLURM_NTASKS" in env:
            proc, ntasks = _ints(env, "SLURM_PROCID", "SLURM_NTASKS")
            if not (ntasks >= 1 and 0 <= proc < ntasks):
                raise UsageError(f"SLURM_PROCID/SLURM_NTASKS: expected 0 <= PROCID < NTASKS, got {proc}/{ntasks}")
        idx, count = 0, 1
        if "SLURM_ARRAY_TASK_ID" in env and "SLURM_ARRAY_TASK_COUNT" in env:
            tid, count = _ints(env, "SLURM_ARRAY_TASK_ID", "SLURM_ARRAY_TASK_COUNT")
            lo = _ints(env, "SLURM_ARRAY_TASK_MIN")[0] if "SLURM_ARRAY_TASK_MIN" in env else 0
            idx = tid - lo
            if not (count >= 1 and 0 <= idx < count):
                raise UsageError(f"SLURM_ARRAY_TASK_ID/SLURM_ARRAY_TASK_COUNT: expected 0 <= ID - MIN < COUNT, "
                                 f"got {tid} - {lo} / {count} (use a contiguous array, e.g. --array=0-{count - 1})")
        rank, world = idx * ntasks + proc, count * ntasks
        names = "SLURM task ids"
    if not (world >= 1 and 0 <= rank < world):
        raise UsageError(f"{names}: expected 0 <= rank < world size, got {rank}/{world}")
    return rank, world


def balanced_shards(lengths: Sequence[int], n: int) -> list[list[int]]:
    """Deal items of ``lengths`` (frames per segment) to ``n`` shards by frame count (greedy LPT).

    Returns ``n`` lists of item indices, each in ascending (release) order.
    """
    if n < 1:
        raise UsageError(f"n: expected at least one shard, got {n}")
    order = sorted(range(len(lengths)), key=lambda i: (-int(lengths[i]), i))
    load = [0] * n
    out: list[list[int]] = [[] for _ in range(n)]
    for i in order:
        s = min(range(n), key=lambda j: (load[j], j))
        out[s].append(i)
        load[s] += int(lengths[i])
    return [sorted(o) for o in out]
