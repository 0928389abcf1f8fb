"""The training loop: one process or ``torchrun`` DDP, exact-ratio batches, atomic resumable checkpoints.

Files under ``out_dir``:
``checkpoint.pt`` (latest: model, optimiser, sampler position, RNG states, the recipe, the body-model
record and ``model_path``; written atomically), ``log.jsonl`` (one JSON object per logged step),
``recipe.yaml`` (the resolved recipe: every dataset's ``root`` is the absolute folder the run read).

The run's roots and body model travel with it: ``resume=True`` reads the data from the recipe's saved
roots (``roots`` / ``--root`` still override them) and the body model from the saved ``model_path``;
a body model whose record (:mod:`trumans_vision.body.provenance`) differs from the saved one is a
one-line error. ``train.num_workers`` null (the default) is ``min(8, CPUs)``.

Resuming (``resume=True``) restores everything (model, optimiser, gradient scaler, sampler position,
RNG states; the learning rate is a function of the step, :mod:`trumans_vision.train.schedule`), so on
CPU 10 + 10 steps give bit-identical weights and rates to 20 uninterrupted ones. Data transforms must
be deterministic per sample for that to hold with workers.

The model is any factory of the contract in :mod:`trumans_vision.train.contract`: ``model(batch)``
-> ``{"body": ...}`` / ``{"contact": ...}``, checked every step; the recipe's task picks the loss.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import random
import time
import warnings
from pathlib import Path

import numpy as np
import torch
import yaml
from torch.utils.data import ConcatDataset, DataLoader

from trumans_vision._checks import DataError, UsageError
from trumans_vision.io import atomic_write
from trumans_vision.train.mixing import RatioBatchSampler
from trumans_vision.warning_format import TrumansVisionWarning

__all__ = ["train", "load_checkpoint", "to_device", "rng_state", "set_rng_state", "make_body_model",
           "resolve_num_workers", "with_roots", "CHECKPOINT_FORMAT"]

log = logging.getLogger(__name__)
CHECKPOINT_FORMAT = "trumans-vision-train/1"


def to_device(x, device):
    """Tensors (nested in dicts / lists) moved to ``device``; other values unchanged."""
    if isinstance(x, torch.Tensor):
        return x.to(device, non_blocking=True)
    if isinstance(x, dict):
        return {k: to_device(v, device) for k, v in x.items()}
    if isinstance(x, list):
        return [to_device(v, device) for v in x]
    return x


def rng_state() -> dict:
    np_state = np.random.get_state()
    state = {"torch": torch.get_rng_state(), "python": random.getstate(),
             "numpy": [np_state[0], torch.from_numpy(np_state[1].astype(np.int64)), *np_state[2:]]}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    random.setstate(tuple(tuple(x) if isinstance(x, list) else x for x in state["python"]))
    n = state["numpy"]
    np.random.set_state((n[0], n[1].numpy().astype(np.uint32), *n[2:]))
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def load_checkpoint(path: str | Path, map_location="cpu") -> dict:
    """A checkpoint written by :func:`train` (tensors and plain data only: ``weights_only`` loading)."""
    from trumans_vision._checks import check_file

    p = check_file(path, "checkpoint")
    ckpt = torch.load(p, map_location=map_location, weights_only=True)
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise DataError(f"{p}: not a trumans-vision training checkpoint")
    return ckpt


def make_body_model(body_model: str, device, gender: str = "neutral", model_path=None):
    """``trumans_vision.body.BodyModel`` or None (with a warning) when the body package is missing."""
    try:
        from trumans_vision.body import BodyModel
    except ImportError as e:  # the body package is optional for the loss, not for mesh eval
        warnings.warn(f"trumans_vision.body unavailable ({e}); training without the joints3d loss",
                      TrumansVisionWarning, stacklevel=2)
        return None
    return BodyModel(body_model, gender=gender, device=str(device), model_path=model_path)


def resolve_num_workers(value) -> int:
    """``train.num_workers``: an integer, or None / ``"auto"``: ``min(8, CPUs this process may use)``
    (``os.sched_getaffinity``, as torch counts them for its too-many-workers warning)."""
    if value is None or value == "auto":
        try:
            cpus = len(os.sched_getaffinity(0))
        except AttributeError:  # pragma: no cover (not Linux)
            cpus = os.cpu_count() or 1
        return min(8, cpus)
    return int(value)


def with_roots(recipe: dict, roots=None) -> dict:
    """A copy of ``recipe`` whose every dataset names its resolved root (absolute; command line >
    recipe > environment, :func:`trumans_vision.train.recipe.dataset_root`): what a run stores, so that
    ``--resume`` and ``eval`` find the data without ``--root``."""
    import copy

    from trumans_vision.train.recipe import dataset_root

    out = copy.deepcopy(recipe)
    for name, spec in out["datasets"].items():
        spec["root"] = str(dataset_root(recipe, name, roots).resolve())
    return out


def _run_body_model(ckpt, bmodel: str, model_path, use_joints: bool, dev):
    """(body model for the loss or None, the run's body-model record, the model_path it used: the file or
    folder given, or ``$TRUMANS_VISION_BODY_MODELS``'s, absolute; None for the mannequins).

    On resume the checkpoint's ``model_path`` is the default, and the record must match the one saved
    (contact labels and joints are vertex ids of one model file): else a one-line UsageError."""
    from trumans_vision.body.model import ENV_VAR
    from trumans_vision.body.provenance import describe_model, model_mismatch, model_record

    if ckpt is not None and model_path is None:
        model_path = ckpt.get("model_path")
    bm = make_body_model(bmodel, dev, model_path=model_path) if use_joints else None
    if bm is None:  # the record only: the process's shared read-only model (trumans_vision.body.shared)
        from trumans_vision.body import shared_body_model

        rec_bm = shared_body_model(bmodel, model_path=model_path)
    else:
        rec_bm = bm
    record = model_record(rec_bm) if rec_bm is not None else None
    saved = ckpt.get("body_model") if ckpt is not None else None
    if saved and record and model_mismatch(saved, record):
        raise UsageError(f"--resume: the run was trained on {describe_model(saved)}, this command resolves "
                         f"{describe_model(record)} ({model_mismatch(saved, record)}); pass --model-path to the "
                         "model it was trained on")
    if model_path is None and rec_bm is not None and rec_bm.source == "env":
        model_path = os.environ.get(ENV_VAR)  # the run keeps the folder it used, whatever the variable says later
    used = None if model_path is None else str(Path(model_path).expanduser().resolve())  # a file or a folder
    return bm, record, used


def _dist_setup():
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        dev = torch.device("cuda" if torch.cuda.is_available() else "cpu")
        return 0, 1, dev, False
    import torch.distributed as dist

    local = int(os.environ.get("LOCAL_RANK", "0"))
    if torch.cuda.is_available():
        torch.cuda.set_device(local)
        dev = torch.device("cuda", local)
    else:
        dev = torch.device("cpu")
    if not dist.is_initialized():
        dist.init_process_group("nccl" if dev.type == "cuda" else "gloo")
    return dist.get_rank(), dist.get_world_size(), dev, True


def _write_log_upto(path: Path, step: int) -> None:
    if not path.is_file():
        return
    keep = [ln for ln in path.read_text().splitlines() if ln.strip() and json.loads(ln).get("step", 0) <= step]
    with atomic_write(path) as tmp:
        tmp.write_text("".join(ln + "\n" for ln in keep))


def train(recipe: dict, out_dir: str | Path, *, resume: bool = False, roots=None, datasets=None,
          stop_at: int | None = None, progress: bool = True, device: str | None = None, model_path=None) -> dict:
    """Train ``recipe`` (see :func:`trumans_vision.train.recipe.load_recipe`) into ``out_dir``.

    datasets: name -> Dataset to use instead of building the recipe's loaders (same names and order as
    ``recipe["datasets"]``); stop_at: stop (with a checkpoint) after this global step without changing
    the schedule, as an interrupted job would; model_path: body-model file or folder for the loaders
    and the loss (default ``$TRUMANS_VISION_BODY_MODELS``, else the mannequins). Batches are put together
    by :func:`trumans_vision.sample.collate` (optional keys of some datasets filled, ``has_<key>``).
    Returns a summary dict (step, last losses, paths).
    """
    from tqdm.auto import tqdm

    from trumans_vision.train.contract import build_model, check_predictions
    from trumans_vision.train.data import build_datasets
    from trumans_vision.train.losses import contact_loss, mesh_loss
    from trumans_vision.train.schedule import build_optimizer, lr_at

    out = Path(out_dir)
    rank, world, dev, distributed = _dist_setup()
    if device is not None:
        dev = torch.device(device)
    cfg, task, bmodel = recipe["train"], recipe["task"], recipe["body_model"]
    ckpt_path = out / "checkpoint.pt"
    ckpt = None
    if resume:
        if not ckpt_path.is_file():
            raise FileNotFoundError(f"{ckpt_path}: no checkpoint to resume from")
        ckpt = load_checkpoint(ckpt_path)
    elif ckpt_path.is_file():
        raise FileExistsError(f"{ckpt_path}: exists; pass --resume to continue or choose another --out")
    seed = int(cfg["seed"])
    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)
    random.seed(seed)

    use_joints = task == "mesh" and recipe["loss"].get("joints3d", 0)
    bm, body_record, model_path = _run_body_model(ckpt, bmodel, model_path, use_joints, dev)
    if datasets is None:
        if ckpt is not None:  # a recipe without roots resumes on the run's own
            saved = {n: (d or {}).get("root") for n, d in ckpt["recipe"]["datasets"].items()}
            roots = {**{n: r for n, r in saved.items() if r and not recipe["datasets"].get(n, {}).get("root")},
                     **(roots or {})}
        recipe = with_roots(recipe, roots)
    dsets = datasets if datasets is not None else build_datasets(recipe, model_path=model_path)
    if list(dsets) != list(recipe["datasets"]):
        raise UsageError(f"datasets: expected {list(recipe['datasets'])}, got {list(dsets)}")
    sampler = RatioBatchSampler({n: len(d) for n, d in dsets.items()}, recipe["ratios"], cfg["batch_size"],
                                seed=seed, rank=rank, world_size=world, epoch_of=recipe.get("epoch_of"))
    gen = torch.Generator().manual_seed(seed)
    nw = resolve_num_workers(cfg["num_workers"])
    from trumans_vision.sample import collate

    loader = DataLoader(ConcatDataset(list(dsets.values())), batch_sampler=sampler, num_workers=nw,
                        collate_fn=collate, generator=gen, pin_memory=dev.type == "cuda", persistent_workers=False,
                        multiprocessing_context="spawn" if nw > 0 and dev.type == "cuda" else None)

    from trumans_vision.train.data import BatchAugment

    augment = BatchAugment.from_recipe(recipe, model_path=model_path)
    margs = dict(recipe["model"].get("args") or {})
    mname = recipe["model"].get("name")
    model = build_model(task, bmodel, mname, **margs).to(dev)
    opt = build_optimizer(model.parameters(), cfg)
    use_amp = bool(cfg.get("amp")) and dev.type == "cuda"
    amp_dtype = torch.float16 if str(cfg.get("amp_dtype")) == "float16" else torch.bfloat16
    scaler = torch.amp.GradScaler("cuda", enabled=use_amp and amp_dtype == torch.float16)
    step = 0
    if ckpt is not None:
        model.load_state_dict(ckpt["model"])
        opt.load_state_dict(ckpt["optimizer"])
        if ckpt.get("scaler"):
            scaler.load_state_dict(ckpt["scaler"])
        sampler.load_state_dict(ckpt["sampler"])
        step = int(ckpt["step"])
        gen.set_state(ckpt["loader_generator"])
        set_rng_state(ckpt["rng"])
    net = model
    if distributed:
        from torch.nn.parallel import DistributedDataParallel

        net = DistributedDataParallel(model, device_ids=[dev.index] if dev.type == "cuda" else None)
    amp = (lambda: torch.autocast("cuda", dtype=amp_dtype)) if use_amp else contextlib.nullcontext

    total = int(cfg["steps"])
    last = total if stop_at is None else min(total, int(stop_at))
    log_path = out / "log.jsonl"
    if rank == 0:
        out.mkdir(parents=True, exist_ok=True)
        with atomic_write(out / "recipe.yaml") as tmp:
            tmp.write_text(yaml.safe_dump(recipe, sort_keys=False))
        if resume:
            _write_log_upto(log_path, step)

    def save() -> None:
        if rank != 0:
            return
        state = {"format": CHECKPOINT_FORMAT, "recipe": recipe, "body_model": body_record, "model_path": model_path,
                 "step": step, "model": model.state_dict(),
                 "optimizer": opt.state_dict(), "scaler": scaler.state_dict(),
                 "sampler": sampler.state_dict(position=step),
                 "loader_generator": gen.get_state(), "rng": rng_state()}
        with atomic_write(ckpt_path) as tmp:
            torch.save(state, tmp)

    bar = tqdm(total=last, initial=step, disable=not progress or rank != 0, desc=f"train {recipe['name']}",
               unit="step", dynamic_ncols=True)
    terms: dict = {}
    t_start = time.perf_counter()
    ckpt_every, log_every = int(cfg.get("ckpt_every") or 0), int(cfg.get("log_every") or 1)
    with open(log_path, "a", encoding="utf-8") if rank == 0 else contextlib.nullcontext() as logf:
        while step < last:
            sampler.load_state_dict(sampler.state_dict(position=step))  # workers ran ahead last time
            net.train()
            t_data = time.perf_counter()
            for batch in loader:
                batch = to_device(batch, dev)
                if augment is not None:  # recipe augment.where: device (batched, kornia)
                    batch = augment(batch)
                t_model = time.perf_counter()
                lr = lr_at(step, cfg)
                for g in opt.param_groups:
                    g["lr"] = lr
                with amp():
                    res = net(batch)
                    check_predictions(res, task, bmodel, len(batch["has_body"]), mname)
                    terms = (mesh_loss(res, batch, recipe["loss"], bmodel, bm) if task == "mesh"
                             else contact_loss(res, batch, recipe["loss"]))
                opt.zero_grad(set_to_none=True)
                scaler.scale(terms["total"]).backward()
                if float(cfg.get("grad_clip") or 0) > 0:
                    scaler.unscale_(opt)
                    torch.nn.utils.clip_grad_norm_(model.parameters(), float(cfg["grad_clip"]))
                scaler.step(opt)
                scaler.update()
                step += 1
                t_end = time.perf_counter()
                if rank == 0 and (step % log_every == 0 or step == last):
                    rec = {"step": step, "epoch": (step - 1) // len(sampler),
                           "loss": float(terms["total"].detach())}
                    rec.update({k: float(v.detach()) for k, v in terms.items() if k != "total"})
                    rec.update(lr=opt.param_groups[0]["lr"], data_s=round(t_model - t_data, 5),
                               step_s=round(t_end - t_model, 5), elapsed_s=round(t_end - t_start, 3),
                               world_size=world, batch_size=cfg["batch_size"], num_workers=nw)
                    logf.write(json.dumps(rec) + "\n")
                    logf.flush()
                bar.update(1)
                bar.set_postfix(loss=f"{float(terms['total'].detach()):.4f}")
                if step == last or (ckpt_every and step % ckpt_every == 0):
                    save()
                if step >= last:
                    break
                t_data = time.perf_counter()
    bar.close()
    if distributed:
        import torch.distributed as dist

        dist.barrier()
    return {"step": step, "loss": float(terms["total"].detach()) if terms else None,
            "checkpoint": str(ckpt_path), "log": str(log_path), "rank": rank, "world_size": world}
