"""Exact-ratio batch mixing over concatenated datasets, shardable across DDP ranks and resumable.

Peers (mmhuman3d, DECO, BEDLAM, SPIN) draw each sample's source at random, so their ratios hold only
on average. :class:`RatioBatchSampler` composes every batch with the same exact counts instead.

How indices are drawn: each dataset has an endless *stream*, the concatenation of independent
permutations (pass 0, 1, 2, ... each seeded by ``(seed, dataset position, pass)``), so a dataset is
reshuffled each time it is exhausted. Global step ``p`` on rank ``r`` of ``W`` takes, from dataset
``i`` with per-batch count ``c_i``, stream elements ``[(p W + r) c_i, (p W + r + 1) c_i)``. So ranks are
disjoint within a pass, every rank's batch has the exact counts, and the whole state is the step
``p``: resuming from ``p`` gives the same next batch.

Example::

    >>> s = RatioBatchSampler(sizes={"trumans": 1000, "3dpw": 300}, ratios="trumans:2,3dpw:1",
    ...                       batch_size=24, seed=0)
    >>> s.counts
    {'trumans': 16, '3dpw': 8}
    >>> b = next(iter(s)); len(b), sum(i < 1000 for i in b)
    (24, 16)
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping

import numpy as np

from trumans_vision._checks import UsageError

__all__ = ["RatioBatchSampler", "parse_ratios", "exact_counts"]

_STATE_VERSION = 1


def parse_ratios(ratios: str | Mapping[str, float], names) -> dict[str, float]:
    """``"trumans:2,3dpw:1"`` (or a mapping) -> ``{"trumans": 2.0, "3dpw": 1.0}``, validated against ``names``.

    Every weight must be a finite number > 0 and every name one of ``names``; each error is one line.
    """
    names = list(names)
    if isinstance(ratios, Mapping):
        items = [(str(k), v) for k, v in ratios.items()]
    else:
        if not isinstance(ratios, str) or not ratios.strip():
            raise UsageError(f"ratios: expected 'name:weight,...' (e.g. 'trumans:2,3dpw:1'), got {ratios!r}")
        items = []
        for part in ratios.split(","):
            name, sep, w = part.strip().rpartition(":")
            if not sep or not name.strip():
                raise UsageError(f"ratios: expected 'name:weight' in {ratios!r}, got {part.strip()!r}")
            items.append((name.strip(), w.strip()))
    out: dict[str, float] = {}
    for name, w in items:
        try:
            wf = float(w)
        except (TypeError, ValueError):
            raise UsageError(f"ratios: weight of {name!r} must be a number, got {w!r}") from None
        if not np.isfinite(wf) or wf <= 0:
            raise UsageError(f"ratios: weight of {name!r} must be > 0, got {w}")
        if name not in names:
            raise UsageError(f"ratios: unknown dataset {name!r}; known: {', '.join(names)}")
        if name in out:
            raise UsageError(f"ratios: dataset {name!r} is given twice")
        out[name] = wf
    return out


def exact_counts(weights: Mapping[str, float], batch_size: int, *, what: str = "batch_size") -> dict[str, int]:
    """Per-batch counts ``batch_size * w / sum(w)``, each a whole number (the exact counts of every batch).

    Anything else is a one-line UsageError naming ``what`` (the batch size) and the ratios, with the
    nearest batch sizes that work: with integer weights the batch size must be a multiple of
    ``sum(w) / gcd(w)`` (``3dpw:2,trumans:1`` at 24 is 16 + 8; at 4 it is an error, never 3 + 1).
    """
    names = list(weights)
    w = np.array([weights[n] for n in names], dtype=np.float64)
    quota = int(batch_size) * w / w.sum()
    counts = np.round(quota)
    if np.all(np.abs(quota - counts) < 1e-6) and np.all(counts >= 1):
        return {n: int(c) for n, c in zip(names, counts)}
    mix = ",".join(f"{n}:{weights[n]:g}" for n in names)
    if all(float(x).is_integer() for x in w):
        wi = [int(x) for x in w]
        g = math.gcd(*wi)
        step = sum(wi) // g
        lo = batch_size // step * step
        near = f"{lo} or {lo + step}" if lo > 0 else f"{step}"
        total = f"the sum of the ratios {mix}" + (f" (reduced to {':'.join(str(x // g) for x in wi)})" if g > 1 else "")
        raise UsageError(f"{what}: {batch_size} is not a multiple of {step}, {total}: no batch could hold those "
                         f"exact counts; use {near}")
    raise UsageError(f"{what}: {batch_size} does not split by the ratios {mix} into whole counts "
                     f"({', '.join(f'{n}: {q:.3g}' for n, q in zip(names, quota))}); use integer ratios and a "
                     "batch size that is a multiple of their sum")


class RatioBatchSampler:
    """Yields lists of global indices into the datasets concatenated in ``sizes`` order.

    sizes: ordered ``name -> len(dataset)`` (use ``torch.utils.data.ConcatDataset`` in the same order);
    ratios: ``"trumans:2,3dpw:1"`` or a mapping (every dataset in ``sizes`` needs a weight);
    batch_size: samples per batch *per rank*, split exactly by the ratios (:func:`exact_counts`: with
    integer ratios a multiple of their sum, else a one-line error), the same every batch;
    seed: the whole sequence is a function of it; rank / world_size: DDP shard (``None`` reads them from
    ``torch.distributed`` when it is initialised, else 0 / 1);
    epoch_of: the epoch is one pass over this dataset (``floor(size / (world_size * count))`` steps);
    steps: or a fixed number of steps per epoch. Default: one pass over the first dataset in ``sizes``.

    Iterating yields the batches from the current position to the end of its epoch; ``state_dict()`` /
    ``load_state_dict()`` save and restore the position (pass ``position=`` the number of batches the
    training loop really consumed: a DataLoader with workers runs ahead of it).
    """

    def __init__(self, sizes: Mapping[str, int], ratios, batch_size: int, seed: int = 0,
                 rank: int | None = 0, world_size: int | None = 1, epoch_of: str | None = None,
                 steps: int | None = None):
        if not isinstance(sizes, Mapping) or not sizes:
            raise UsageError("sizes: expected a non-empty mapping name -> dataset length")
        self.sizes = {str(k): int(v) for k, v in sizes.items()}
        for name, n in self.sizes.items():
            if n <= 0:
                raise UsageError(f"sizes: dataset {name!r} is empty (length {n})")
        if not isinstance(batch_size, (int, np.integer)) or batch_size <= 0:
            raise UsageError(f"batch_size: expected a positive integer, got {batch_size!r}")
        self.batch_size = int(batch_size)
        weights = parse_ratios(ratios, self.sizes)
        missing = [n for n in self.sizes if n not in weights]
        if missing:
            raise UsageError(f"ratios: no weight for dataset {missing[0]!r} (give every dataset in sizes a weight)")
        self.ratios = {n: weights[n] for n in self.sizes}
        self.counts = exact_counts(self.ratios, self.batch_size)
        if rank is None or world_size is None:
            rank, world_size = _dist_rank_world()
        if not (0 <= int(rank) < int(world_size)):
            raise UsageError(f"rank: expected 0 <= rank < world_size={world_size}, got {rank}")
        self.rank, self.world_size = int(rank), int(world_size)
        self.seed = int(seed)
        if steps is not None and epoch_of is not None:
            raise UsageError("epoch: give epoch_of or steps, not both")
        if steps is not None:
            if int(steps) <= 0:
                raise UsageError(f"steps: expected a positive integer, got {steps}")
            self.steps_per_epoch = int(steps)
            self.epoch_of = None
        else:
            self.epoch_of = next(iter(self.sizes)) if epoch_of is None else str(epoch_of)
            if self.epoch_of not in self.sizes:
                raise UsageError(f"epoch_of: unknown dataset {self.epoch_of!r}; known: {', '.join(self.sizes)}")
            per_step = self.world_size * self.counts[self.epoch_of]
            self.steps_per_epoch = max(1, self.sizes[self.epoch_of] // per_step)
        self.offsets = dict(zip(self.sizes, np.cumsum([0] + list(self.sizes.values()))[:-1].tolist()))
        self.position = 0  # global steps drawn so far (advanced as batches are yielded)
        self._perm_cache: dict[tuple[int, int], np.ndarray] = {}

    # ------------------------------------------------------------------ the streams
    def _perm(self, i: int, k: int) -> np.ndarray:
        key = (i, k)
        if key not in self._perm_cache:
            if len(self._perm_cache) > 4 * len(self.sizes):
                self._perm_cache.clear()
            rng = np.random.default_rng([self.seed, i, k])
            self._perm_cache[key] = rng.permutation(list(self.sizes.values())[i])
        return self._perm_cache[key]

    def _stream(self, i: int, start: int, count: int) -> list[int]:
        n = list(self.sizes.values())[i]
        out: list[int] = []
        q = start
        while len(out) < count:
            k, off = divmod(q, n)
            take = min(count - len(out), n - off)
            out.extend(self._perm(i, k)[off : off + take].tolist())
            q += take
        return out

    def batch_at(self, position: int) -> list[int]:
        """The batch (global indices) of global step ``position`` on this rank."""
        batch: list[int] = []
        for i, (name, c) in enumerate(self.counts.items()):
            start = (position * self.world_size + self.rank) * c
            off = self.offsets[name]
            batch.extend(off + j for j in self._stream(i, start, c))
        return batch

    # ------------------------------------------------------------------ iteration and state
    @property
    def epoch(self) -> int:
        """The epoch the next batch belongs to."""
        return self.position // self.steps_per_epoch

    def __len__(self) -> int:
        return self.steps_per_epoch

    def __iter__(self) -> Iterator[list[int]]:
        end = (self.position // self.steps_per_epoch + 1) * self.steps_per_epoch
        while self.position < end:
            batch = self.batch_at(self.position)
            self.position += 1
            yield batch

    def state_dict(self, position: int | None = None) -> dict:
        """Plain-data state; ``position`` overrides the drawn count with the number of batches consumed."""
        return {"version": _STATE_VERSION, "position": int(self.position if position is None else position),
                "seed": self.seed, "counts": dict(self.counts), "sizes": dict(self.sizes),
                "world_size": self.world_size, "steps_per_epoch": self.steps_per_epoch}

    def load_state_dict(self, state: Mapping) -> None:
        """Restore the position; the seed, sizes, counts and world size must match the saved ones."""
        for key in ("seed", "counts", "sizes", "world_size"):
            mine = getattr(self, key)
            if key in state and _plain(state[key]) != _plain(mine):
                raise UsageError(f"sampler state: {key} was {state[key]!r} when saved, now {mine!r}")
        pos = int(state["position"])
        if pos < 0:
            raise UsageError(f"sampler state: position must be >= 0, got {pos}")
        self.position = pos

    def __repr__(self) -> str:
        mix = ", ".join(f"{n}: {c}/{self.sizes[n]}" for n, c in self.counts.items())
        return (f"RatioBatchSampler({mix}; batch {self.batch_size}, rank {self.rank}/{self.world_size}, "
                f"{self.steps_per_epoch} steps/epoch, position {self.position}, seed {self.seed})")


def _plain(x):
    return {str(k): v for k, v in x.items()} if isinstance(x, Mapping) else x


def _dist_rank_world() -> tuple[int, int]:
    try:
        import torch.distributed as dist
    except ImportError:  # pragma: no cover
        return 0, 1
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1
