"""How much of a training step is the data pipeline? (2 DataLoader workers vs the model-only step.)

Measures, in one run and on one device (model-only, full, model-only blocks, so a drifting load cancels):
  model_step_s   forward + backward + optimiser step on a batch already on the device;
  loader_batch_s time per batch of the DataLoader alone (``--workers`` processes, default 2);
  full_step_s    a real step: wait for the next batch, move it, forward, backward, step;
  data_wait_s    the part of full_step_s spent waiting for the loader;
  data_share     data_wait_s / full_step_s (the loader could not keep up);
  overhead_share (full_step_s - model_step_s) / full_step_s (waiting plus workers competing for the CPU).

Data: by default JPEG frames written to a temporary folder in the TRUMANS rendered-frame size
(``--src-size``, default 540x960) and decoded per sample into the schema (``make_sample``), then the
recipe transform (crop around the person, resize to ``--image-size``). With ``--recipe`` and ``--root``
it uses that recipe's real loaders instead.

    python bench/train_step.py                         # mesh recipe, resnet18, batch 16, 224 px, 2 workers
    python bench/train_step.py --task contact --batch-size 32 --steps 30
    python bench/train_step.py --recipe mesh_3dpw_trumans_2to1 --root 3dpw=/data/3DPW --root trumans=/data/r
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


class JpegFrames(torch.utils.data.Dataset):
    """Frames decoded from JPEG files into the sample schema (a stand-in loader with real decode cost)."""

    def __init__(self, root, *, n: int, body_model: str, contact: bool, transform=None):
        self.files = sorted(Path(root).glob("*.jpg"))[:n]
        self.body_model, self.contact, self.transform = body_model, contact, transform

    def __len__(self):
        return len(self.files)

    def __getitem__(self, i):
        import cv2

        from trumans_vision.sample import NUM_VERTICES, make_sample

        bgr = cv2.imread(str(self.files[i]), cv2.IMREAD_COLOR)
        img = torch.from_numpy(np.ascontiguousarray(bgr[:, :, ::-1].transpose(2, 0, 1)))
        h, w = img.shape[1:]
        rng = np.random.default_rng(i)
        body = {"global_orient": rng.normal(size=3) * 0.1, "body_pose": rng.normal(size=69 if self.body_model
                == "smpl" else 63) * 0.1, "betas": rng.normal(size=10) * 0.1, "transl": [0, 0, 3.0]}
        nv = NUM_VERTICES[self.body_model]
        s = make_sample(image=img, K=[[w, 0, w / 2], [0, w, h / 2], [0, 0, 1]], world_to_cam=np.eye(4), body=body,
                        bbox=[w * 0.35, h * 0.1, w * 0.65, h * 0.95], dataset="bench", sequence="s", frame=i,
                        body_model=self.body_model,
                        contact=(rng.random(nv) < 0.05).astype(np.float32) if self.contact else None)
        return self.transform(s) if self.transform else s


def write_jpegs(folder: Path, n: int, hw: tuple[int, int]) -> None:
    import cv2

    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[0 : hw[0], 0 : hw[1]]
    for i in range(n):
        img = (np.stack([np.sin(xx / (20 + i)), np.cos(yy / 30), np.sin((xx + yy) / 40)], -1) * 90 + 128
               + rng.normal(scale=12, size=(*hw, 3))).clip(0, 255).astype(np.uint8)
        cv2.imwrite(str(folder / f"{i:06d}.jpg"), img, [cv2.IMWRITE_JPEG_QUALITY, 90])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", choices=("mesh", "contact"), default="mesh")
    ap.add_argument("--recipe", default=None, help="use this recipe's real datasets (needs --root or env vars)")
    ap.add_argument("--root", action="append", default=[], metavar="NAME=PATH")
    ap.add_argument("--backbone", default="resnet18")
    ap.add_argument("--batch-size", type=int, default=16)
    ap.add_argument("--image-size", type=int, default=224)
    ap.add_argument("--src-size", default="540x960", help="HxW of the generated JPEG frames")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--steps", type=int, default=20, help="timed steps per measurement (after 3 warm-up)")
    ap.add_argument("--threads", type=int, default=None, help="torch threads in the main process")
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    ap.add_argument("--json", default=None, help="write the numbers here too")
    args = ap.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)

    from trumans_vision.cli.train import _roots
    from trumans_vision.train.data import RecipeTransform, build_datasets
    from trumans_vision.train.loop import to_device
    from trumans_vision.train.losses import contact_loss, mesh_loss
    from trumans_vision.train.mixing import RatioBatchSampler
    from trumans_vision.train.models import build_model
    from trumans_vision.train.recipe import load_recipe

    dev = torch.device(args.device)
    warm, steps = 3, args.steps
    tmp = None
    if args.recipe:
        recipe = load_recipe(args.recipe, [f"image_size={args.image_size}", f"model.args.backbone={args.backbone}"])
        dsets = build_datasets(recipe, roots=_roots(args.root))
        task, bmodel, ratios = recipe["task"], recipe["body_model"], recipe["ratios"]
    else:
        task, bmodel = args.task, "smpl" if args.task == "mesh" else "smplx"
        tmp = tempfile.TemporaryDirectory(prefix="trumans_bench_")
        n = args.batch_size * (warm + steps) * 2
        h, w = (int(x) for x in args.src_size.lower().split("x"))
        write_jpegs(Path(tmp.name), min(n, 400), (h, w))
        tf = RecipeTransform((args.image_size, args.image_size), bmodel, task)
        dsets = {"frames": JpegFrames(tmp.name, n=n, body_model=bmodel, contact=task == "contact", transform=tf)}
        ratios = "frames:1"
        recipe = load_recipe({"name": "bench", "task": task, "body_model": bmodel, "datasets":
                              {"frames": {"loader": "x:y"}}, "loss": {"joints3d": 0.0}}, [])
    sizes = {k: len(d) for k, d in dsets.items()}
    sampler = RatioBatchSampler(sizes, ratios, args.batch_size, seed=0, steps=10**6)
    loader = torch.utils.data.DataLoader(torch.utils.data.ConcatDataset(list(dsets.values())), batch_sampler=sampler,
                                         num_workers=args.workers, pin_memory=dev.type == "cuda",
                                         persistent_workers=args.workers > 0)
    model = build_model(task, bmodel, None, backbone=args.backbone).to(dev)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)

    def step(batch):
        out = model(batch)
        if task == "mesh":
            terms = mesh_loss(out, batch, recipe["loss"], bmodel)
        else:
            terms = contact_loss(out, batch, recipe["loss"])
        opt.zero_grad(set_to_none=True)
        terms["total"].backward()
        opt.step()

    def sync():
        if dev.type == "cuda":
            torch.cuda.synchronize()

    it = iter(loader)
    first = to_device(next(it), dev)
    model.train()
    # 1. loader alone (workers warm, nothing else running in this process)
    times = []
    for i in range(warm + steps):
        t = time.perf_counter()
        next(it)
        if i >= warm:
            times.append(time.perf_counter() - t)
    loader_batch = statistics.mean(times)
    # 2. model-only / full / model-only blocks (A-B-A: a linear drift in machine load cancels); during the
    #    model-only blocks the workers only refill their small prefetch queue, then idle
    def model_block(n):
        out = []
        for _ in range(n):
            sync()
            t = time.perf_counter()
            step(first)
            sync()
            out.append(time.perf_counter() - t)
        return out

    for _ in range(warm):
        step(to_device(next(it), dev))
    model_times = model_block(max(1, steps // 2))
    waits, totals = [], []
    for _ in range(steps):
        t0 = time.perf_counter()
        batch = to_device(next(it), dev)
        sync()
        t1 = time.perf_counter()
        step(batch)
        sync()
        t2 = time.perf_counter()
        waits.append(t1 - t0)
        totals.append(t2 - t0)
    model_times += model_block(max(1, steps // 2))
    model_step = statistics.mean(model_times)
    res = {"device": str(dev) if dev.type != "cuda" else torch.cuda.get_device_name(dev),
           "torch_threads": torch.get_num_threads(), "task": task, "backbone": args.backbone,
           "batch_size": args.batch_size, "image_size": args.image_size, "workers": args.workers,
           "data": args.recipe or f"jpeg {args.src_size}", "steps": steps,
           "model_step_s": round(model_step, 4), "loader_batch_s": round(loader_batch, 4),
           "full_step_s": round(statistics.mean(totals), 4), "data_wait_s": round(statistics.mean(waits), 4)}
    res["data_share"] = round(res["data_wait_s"] / res["full_step_s"], 3)
    # workers on the same CPUs also slow the model down: the whole overhead of loading over model-only
    res["overhead_share"] = round(max(0.0, res["full_step_s"] - res["model_step_s"]) / res["full_step_s"], 3)
    print(json.dumps(res))
    print(f"{task} {args.backbone} b{args.batch_size} {args.image_size}px on {res['device']}: model-only step "
          f"{model_step * 1000:.0f} ms, loader alone {loader_batch * 1000:.0f} ms/batch ({args.workers} workers), "
          f"full step {res['full_step_s'] * 1000:.0f} ms of which waiting for data {res['data_wait_s'] * 1000:.0f} ms "
          f"({100 * res['data_share']:.0f}%); loading overhead {100 * res['overhead_share']:.0f}% of the full step")
    if args.json:
        from trumans_vision.io import atomic_write_text

        atomic_write_text(args.json, json.dumps(res, indent=2) + "\n")
    del it
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
