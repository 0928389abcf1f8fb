"""Smoke run of every shipped recipe on synthetic data, written to docs/RESULTS.md.

What it does: synthesises a small TRUMANS release, renders one segment (follow view, rgb + contact, the
SMPL fit),
writes synthetic 3DPW, RICH and DAMON folders in their official layouts
(:mod:`trumans_vision.synthetic.peers`), trains each shipped recipe for ``--steps`` steps on CPU through
the real CLI (small images, small batches), evaluates each checkpoint under the recipe's protocol with
``trumans-vision eval`` and
writes the tables ``eval`` prints, the exact command and the wall time.

The numbers are SYNTHETIC SMOKE NUMBERS: mannequin bodies, marker images, a few steps of a model
from random weights. They show the chain runs end to end and what the tables look like; they say
nothing about the paper's results (the paper's numbers are quoted next to them only as the target).

    python bench/recipes_smoke.py --steps 30 --out /tmp/recipes_smoke --write docs/RESULTS.md
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
import warnings
from pathlib import Path

SHORT = ["--set", "image_size=64", "--set", "train.num_workers=0", "--set", "train.log_every=1",
         "--set", "train.ckpt_every=0", "--set", "train.lr=1e-3", "--set", "eval.batch_size=8", "--no-progress"]
BATCH = {"mesh_3dpw": 3, "mesh_3dpw_trumans_2to1": 3, "mesh_3dpw_trumans_1to1": 4,  # 2:1 needs a multiple of 3
         "contact_rich_trumans_2to1": 3, "contact_damon_trumans_2to1": 3}
PAPER = {
    ("3dpw", "3dpw-official"): "Table 4 (virtual-marker estimator, 3DPW test): 3DPW 101.3 / 88.2 / 54.4 mm "
    "(MPVE / MPJPE / PA-MPJPE); + TRUMANS 2:1 88.8 / 77.2 / 46.4; 1:1 MPVE 78.5, MPJPE 78.5 (PA-MPJPE not recorded "
    "in shared/ARCHITECTURE.md).",
    ("rich", "bstro"): "Table 5 (BSTRO on RICH): geodesic error 10.27 cm -> 9.46 cm with TRUMANS mixed in.",
    ("damon", "deco"): "Table 5 (DECO on DAMON): geodesic error 25.06 cm -> 18.87 cm with TRUMANS mixed in.",
}



def build_data(out: Path) -> dict[str, Path]:
    """Synthetic TRUMANS (rendered), 3DPW, RICH and DAMON under ``out``; returns the dataset roots."""
    from trumans_vision.cli.demo_train import run_cli, write_peers
    from trumans_vision.synthetic import synth_release, write_rich

    roots = {**write_peers(out), "rich": out / "RICH", "trumans": out / "rendered"}
    if not (roots["trumans"] / "manifest.json").is_file():
        rel = synth_release(out / "Data_release", frames=40, seed=0, overwrite=True)
        seg = rel.segments[0]["name"]
        run_cli(["render", str(rel.root), str(roots["trumans"]), "--views", "follow", "--modalities", "rgb",
                 "--contact", "--smpl-fit", "--every", "8", "--scale", "0.25", "--segments", seg, "--quiet"])
    if not roots["rich"].is_dir():
        write_rich(roots["rich"], "train")
        write_rich(roots["rich"], "test", seed=3)
    return roots


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=30, help="training steps per recipe (default 30)")
    ap.add_argument("--out", default="recipes_smoke_out", help="work folder (data, runs)")
    ap.add_argument("--write", default=None, metavar="FILE", help="write the Markdown report here")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(args.threads)
    warnings.filterwarnings("ignore")
    from trumans_vision.train.recipe import list_recipes, load_recipe

    t0 = time.perf_counter()
    load0 = os.getloadavg()[0]
    out = Path(args.out)
    roots = build_data(out)
    t_data = time.perf_counter() - t0
    root_args = [a for n, p in roots.items() for a in ("--root", f"{n}={p}")]
    tables: dict[tuple, list] = {}
    from trumans_vision.cli.demo_train import run_cli

    reused, loop_s = 0, 0.0
    for name in list_recipes():
        r = load_recipe(name)
        dataset, protocol = r["eval"]["dataset"], r["eval"]["protocol"]
        run = out / "runs" / name
        bs = BATCH.get(name, 4)
        if not (run / "checkpoint.pt").is_file():
            cmd = ["train", name, "--out", str(run), *root_args, "--set", f"train.steps={args.steps}",
                   "--set", f"train.batch_size={bs}", *SHORT]
            run_cli(cmd)
        else:
            reused += 1
        loop_s += json.loads((run / "log.jsonl").read_text().splitlines()[-1])["elapsed_s"]
        js = run / "eval.json"
        geo = ["--geodesic", r["eval"]["geodesic"]] if r["eval"].get("geodesic") else []
        ecmd = ["eval", str(run / "checkpoint.pt"), "--dataset", dataset, "--protocol", protocol, *geo, *root_args,
                "--json", str(js), "--no-progress"]
        run_cli(ecmd)
        tables.setdefault((dataset, protocol), []).extend(json.loads(js.read_text()))
    wall = time.perf_counter() - t0
    from trumans_vision.train.eval import format_table

    text = [format_table(rows) for rows in tables.values()]
    report = render_report(tables, text, args, wall, t_data, load0, os.getloadavg()[0], reused, loop_s)
    print("\n\n".join(text))
    print(f"wall time {wall:.0f} s (data {t_data:.0f} s)")
    if args.write:
        from trumans_vision.io import atomic_write_text

        atomic_write_text(args.write, report)
    return 0


def render_report(tables, text, args, wall, t_data, load0, load1, reused, loop_s) -> str:
    import torch

    cmd = f"python bench/recipes_smoke.py --steps {args.steps} --out {args.out}" + (
        f" --write {args.write}" if args.write else "")
    lines = [
        "# Results: synthetic smoke numbers (NOT the paper's)",
        "",
        "Every shipped recipe, trained for a few steps on CPU on **synthetic** data and evaluated under its",
        "protocol: a synthetic TRUMANS release rendered by `trumans-vision render` (one segment, follow view,",
        "5 frames), and synthetic 3DPW / RICH / DAMON folders in their official layouts (mannequin bodies,",
        "marker images). The model is the built-in reference (ResNet-18 from random weights) at 64x64 pixels,",
        f"{args.steps} steps of 3-4 samples. These numbers only show that the chain (loaders -> exact-ratio",
        "mixing -> training -> evaluation -> the paper's table layout) runs; they are not comparable to the",
        "paper's and must not be quoted as results. Real numbers need the real datasets, and an estimator",
        "like the paper's plugged in with `--model package.module:factory` (see `train/contract.py`).",
        "",
        f"Command: `{cmd}`  ",
        f"Wall time: {wall:.0f} s in all ({t_data:.0f} s to write and render the data), on {platform.machine()} "
        f"CPU with {args.threads} torch threads, torch {torch.__version__}; load average {load0:.1f} at the start, "
        f"{load1:.1f} at the end (a shared 2-core machine: times are indicative only). Training runs reused from an "
        f"earlier invocation: {reused} of {sum(len(v) for v in tables.values())}; the nine training loops took "
        f"{loop_s:.0f} s together (each run's log.jsonl).",
        "",
        "How to read them: the synthetic DAMON and RICH folders label the same vertices in every image (DAMON:",
        "feet soles and a hand; RICH: feet soles), so a per-vertex head learns that constant set within a",
        "few steps and scores P = R = F1 = 1 with zero geodesic error: the contact rows test the plumbing,",
        "not contact estimation.",
        "The mesh rows are hundreds of millimetres: 30 steps from random weights on 10-30 marker images.",
        "Geodesic errors count only the body surface (its largest connected piece): SMPL-X's eyeballs and,",
        "on the mannequin, the 15 vertices used by no face are left out, so the errors stay finite.",
        "",
    ]
    for (dataset, protocol), t in zip(tables, text):
        lines += [f"## {dataset} ({protocol})", "", "```", t, "```", "",
                  f"The paper's target for this table: {PAPER[(dataset, protocol)]}", ""]
    lines += ["Per-sample means are what the tables show; for contact, `eval --json` also gives each metric's",
              "mean of per-batch means (`<metric>_batch_mean`, BSTRO's averaging), which depends on the batch size.",
              ""]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    sys.exit(main())
