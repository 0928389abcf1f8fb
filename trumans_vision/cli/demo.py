"""Run the whole pipeline on a synthetic release: synth -> render -> load (2 workers) -> train + eval -> check.

Steps: ``synth`` writes a small release in the official TRUMANS layout (two rooms; a mannequin that
walks to a chair and sits, one that walks to a table and touches it); ``render`` regenerates the
follow, ego and 4 orbit views (rgb, depth, seg), per-vertex contact and the SMPL fit (SMPL bodies and
their contact, which the SMPL contact recipe trains on); ``TrumansFrames`` serves them
through a DataLoader with 2 workers; synthetic 3DPW, RICH and DAMON folders (official layouts) are
written beside it (``<out>/3DPW``, ``<out>/RICH``, ``<out>/DAMON``: what the README's snippets read) and
``mesh_3dpw_trumans_2to1`` / ``contact_damon_trumans_1to1`` train a few steps and are
evaluated, printing the Table 4 / 5 layouts (smoke numbers, not results); the label checker writes
its HTML report. Re-running reuses
what is already complete. Runs on mannequins (no licensed body model needed).
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="demo_out", help="output folder (default ./demo_out)")
    parser.add_argument("--frames", type=int, default=30, help="frames per synthetic segment (default 30)")
    parser.add_argument("--every", type=int, default=29,
                        help="render every K-th frame (default 29: the first and the last, seated / touching, frame)")
    parser.add_argument("--scale", type=float, default=0.5, help="image scale of the rendered views (default 0.5)")
    parser.add_argument("--views", default="follow,ego,orbit:4", help="views to render (default follow,ego,orbit:4)")
    parser.add_argument("--workers", type=int, default=2, help="DataLoader workers (default 2)")
    parser.add_argument("--all-segments", action="store_true",
                        help="also render the augmented copy (default: the two original segments)")
    parser.add_argument("--check-limit", type=int, default=8, help="samples given to the checker (default 8)")
    parser.add_argument("--no-check", action="store_true", help="skip the label checker")
    parser.add_argument("--train-steps", type=int, default=4,
                        help="training steps of each of the two recipes (default 4; 0 skips training)")


def run(args: argparse.Namespace) -> int:
    import time
    import warnings

    import torch

    torch.set_num_threads(max(1, min(2, torch.get_num_threads())))
    warnings.filterwarnings("ignore", message=".*mannequin.*")
    from trumans_vision.loaders.trumans_frames import TrumansFrames
    from trumans_vision.renderers.job import render_release
    from trumans_vision.synthetic import synth_release

    out = Path(args.out)
    times: dict[str, float] = {}
    t0 = time.perf_counter()
    release = out / "Data_release"
    if (release / "seg_name.npy").is_file() and (release / "video_render").is_dir():
        print(f"[1/5] synthetic release: reusing {release}")
    else:
        print(f"[1/5] synthetic release -> {release}")
        synth_release(release, frames=args.frames, seed=0, overwrite=True, progress=True)
    times["synth"] = time.perf_counter() - t0

    t = time.perf_counter()
    rendered = out / "rendered"
    print(f"[2/5] render {args.views} (rgb, depth, seg, contact, SMPL fit) every {args.every} frames -> {rendered}")
    from trumans_vision.release import TrumansRelease

    segs = [s.name for s in TrumansRelease(release).segments if args.all_segments or not s.is_augmented]
    summary = render_release(release, rendered, views=args.views, modalities=("rgb", "depth", "seg"),
                             contact=True, every=args.every, scale=args.scale, segments=segs, progress=True,
                             smpl_fit=True)
    times["render"] = time.perf_counter() - t

    t = time.perf_counter()
    import json

    views = json.loads((rendered / "manifest.json").read_text())["views"]
    ds = TrumansFrames(rendered, views=views, modalities=("rgb", "depth", "seg"))
    print(f"[3/5] {ds!r} through a DataLoader with {args.workers} workers")
    loader = torch.utils.data.DataLoader(ds, batch_size=4, num_workers=args.workers)
    n_batches, first = 0, None
    for batch in loader:
        n_batches += 1
        first = first or batch
    times["load"] = time.perf_counter() - t
    shapes = {k: tuple(first[k].shape) for k in ("image", "depth", "segmentation", "contact", "bbox")}

    tables = []
    t = time.perf_counter()
    from trumans_vision.cli.demo_train import train_and_evaluate, write_peers

    peers = write_peers(out)
    if args.train_steps > 0:
        print(f"[4/5] synthetic 3DPW, RICH, DAMON in {', '.join(str(p) for p in peers.values())}; train "
              f"mesh_3dpw_trumans_2to1 and contact_damon_trumans_1to1 {args.train_steps} steps each "
              "(TinyEstimator, 64 px: a smoke run), then eval")
        tables = train_and_evaluate(out, rendered, steps=args.train_steps)
        for table in tables:
            print("\n".join("      " + line for line in table.splitlines()))
        times["train+eval"] = time.perf_counter() - t
    else:
        print(f"[4/5] synthetic 3DPW, RICH, DAMON in {', '.join(str(p) for p in peers.values())}; "
              "training skipped (--train-steps 0)")

    report_path = None
    if not args.no_check:
        t = time.perf_counter()
        try:
            from trumans_vision.check import run_check
        except ImportError:
            run_check = None
            print("[5/5] label checker not available (trumans_vision.check): skipped")
        if run_check is not None:
            n = min(len(ds), max(1, args.check_limit))
            pick = [round(i * (len(ds) - 1) / max(1, n - 1)) for i in range(n)] if n > 1 else [0]
            print(f"[5/5] label checker over {n} of {len(ds)} samples")
            subset = torch.utils.data.Subset(ds, pick)
            samples = torch.utils.data.DataLoader(subset, batch_size=None, num_workers=args.workers)
            report = run_check(samples, out / "check", total=n,
                               title="trumans-vision demo: rendered synthetic TRUMANS")
            report_path = report.index_html or (out / "check" / "index.html")
            flagged = sum(1 for f in report.frames if f.flagged)
            print(f"      {len(report.frames)} frames checked, {flagged} flagged")
        times["check"] = time.perf_counter() - t
    else:
        print("[5/5] label checker skipped (--no-check)")
    total = time.perf_counter() - t0

    seg = sorted(json.loads((rendered / "manifest.json").read_text())["segments"])[0]
    print("\nsummary")
    print(f"  release          {release}")
    print(f"  rendered dataset {rendered / 'manifest.json'}  ({summary.frames} frames rendered now, "
          f"{len(summary.skipped)} segments reused)")
    print(f"  one segment      {rendered / seg}  (views: {', '.join(views)}; arrays/: contact, body, cameras, "
          "fitted SMPL + its contact)")
    print(f"  loader           {len(ds)} samples in {n_batches} batches; batch shapes {shapes}")
    if report_path is not None:
        print(f"  check report     {report_path}")
    print("  seconds          " + ", ".join(f"{k} {v:.1f}" for k, v in times.items()) + f", total {total:.1f}")
    return 0
