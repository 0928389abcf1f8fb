"""Optimisers and learning-rate schedules of a recipe's ``train`` section.

The learning rate of step ``s`` (0-based, the step about to be taken) is a pure function of ``s``, the
run's total ``train.steps`` and ``train.schedule``, so a resumed run takes exactly the same rates::

    lr(s) = train.lr * warmup(s) * decay(s)
    warmup(s) = (s + 1) / warmup_steps  while s < warmup_steps, else 1
    decay: constant  1
           cosine    min_lr_ratio + (1 - min_lr_ratio) * (1 + cos(pi * t)) / 2,
                     t = (s - warmup_steps) / max(1, steps - warmup_steps), clamped to [0, 1]
           step      gamma ** (number of milestones <= s)

Recipe keys (``train.``): ``optimizer`` (``adamw`` | ``sgd``), ``lr``, ``weight_decay`` (AdamW's
decoupled decay; SGD's L2 term), ``momentum`` (SGD), ``betas`` (AdamW), ``grad_clip`` (max global L2
norm of the gradients, 0 = off), ``amp`` (CUDA only: autocast in ``amp_dtype``, ``bfloat16`` or
``float16``; float16 adds a gradient scaler whose state is checkpointed), ``schedule``
(``{name, warmup_steps, min_lr_ratio, milestones, gamma}``); their types and ranges are checked with
the rest of the recipe (:mod:`trumans_vision.train.recipe_schema`). Extending a run
(``--set train.steps=``) stretches a cosine schedule from that step on.
"""

from __future__ import annotations

import math

import torch

from trumans_vision._checks import check_choice

from .recipe import DEFAULT_SCHEDULE

__all__ = ["lr_factor", "lr_at", "build_optimizer", "SCHEDULES", "OPTIMIZERS", "DEFAULT_SCHEDULE"]

SCHEDULES = ("constant", "cosine", "step")
OPTIMIZERS = ("adamw", "sgd")


def lr_factor(step: int, total: int, schedule: dict) -> float:
    """The multiplier of ``train.lr`` at 0-based ``step`` of a run of ``total`` steps (see module doc)."""
    sch = {**DEFAULT_SCHEDULE, **(schedule or {})}
    warm = int(sch["warmup_steps"] or 0)
    f = (step + 1) / warm if step < warm else 1.0
    name = sch["name"]
    if name == "cosine":
        t = min(1.0, max(0.0, (step - warm) / max(1, total - warm)))
        lo = float(sch["min_lr_ratio"])
        f *= lo + (1.0 - lo) * 0.5 * (1.0 + math.cos(math.pi * t))
    elif name == "step":
        f *= float(sch["gamma"]) ** sum(1 for m in sch["milestones"] or () if step >= int(m))
    return f


def lr_at(step: int, cfg: dict) -> float:
    """The learning rate of 0-based ``step`` for a recipe's ``train`` section."""
    return float(cfg["lr"]) * lr_factor(step, int(cfg["steps"]), cfg.get("schedule"))


def build_optimizer(params, cfg: dict) -> torch.optim.Optimizer:
    """AdamW or SGD over ``params`` with the recipe's ``lr`` / ``weight_decay`` / ``momentum`` / ``betas``."""
    name = str(cfg.get("optimizer") or "adamw").lower()
    check_choice("recipe train.optimizer", name, OPTIMIZERS)
    lr, wd = float(cfg["lr"]), float(cfg.get("weight_decay") or 0.0)
    if name == "sgd":
        return torch.optim.SGD(params, lr=lr, momentum=float(cfg.get("momentum") or 0.0), weight_decay=wd)
    betas = tuple(float(b) for b in (cfg.get("betas") or (0.9, 0.999)))
    return torch.optim.AdamW(params, lr=lr, betas=betas, weight_decay=wd)
