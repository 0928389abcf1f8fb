"""Training data path: one sample of each loader with its recipe transform vs the usual HMR-style pipeline
(``cv2.imread`` + ``cv2.warpAffine`` crop to 224 px) on the same image files, in one run.

Data (written once, by this checkout's code, into a temporary folder):
  * TRUMANS: one segment of the synthetic release (``trumans-vision synth``) rendered by the job at full
    scale (follow view, 648x484, rgb + depth + seg, contact on): what a user's render holds;
  * 3DPW: ``synthetic.peers.write_pw3d`` at the release's 1080x1920 (portrait), 2 sequences;
  * RICH: ``write_rich`` (514x376 JPEG and 257x188 PNG copies of the raw 4112x3008 frames);
  * DAMON: ``write_damon`` at 640x480.

Per sample (one process, one thread for torch and OpenCV): each loader built by
``trumans_vision.train.data.make_dataset`` from a shipped recipe (its args and its RecipeTransform at
224 px) against the cv2 pipeline on the same image file and the same crop box (the loader's person box,
scaled 1.2 like the recipe), calls interleaved sample by sample over ``--rounds`` passes after one
warm-up pass; median ms per sample. The cv2 pipeline is what HMR-style loaders pay: decode, BGR->RGB,
one ``warpAffine`` (bilinear, zero border), a tensor view.

DataLoader: ``batch_size=8``, ``num_workers=2``, the same shuffled index list for both, samples/s after
the first batch, ours and the cv2 pipeline alternated over ``--rounds``.

``--baseline REV``: the same measurement with the code of git revision REV (``git archive`` into a
temporary folder, imported through ``PYTHONPATH``; nothing is installed), on the same files; runs of
the two versions interleaved (old, new, old, new, ...). Each run prints its own ratio to the cv2 pipeline
measured in the same process, so the two columns compare like with like.

    python bench/data_path.py [--rounds 3] [--dl-samples 96] [--baseline REV] [--only trumans,3dpw]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# (row name, recipe, dataset name in the recipe): the loader, its args and its transform come from there
CASES = (
    ("trumans", "contact_rich_trumans_1to1", "trumans"),
    ("trumans-smpl", "mesh_3dpw_trumans_2to1", "trumans"),
    ("3dpw", "mesh_3dpw_trumans_2to1", "3dpw"),
    ("rich", "contact_rich", "rich"),
    ("damon", "contact_damon", "damon"),
)
LABEL = {"trumans": "TrumansFrames follow 648x484 (smplx, contact recipe)",
         "trumans-smpl": "TrumansFrames follow 648x484 (smpl, mesh recipe)",
         "3dpw": "PW3D 1080x1920 (smpl, mesh recipe)", "rich": "RICH 514x376 / 257x188 (smplx)",
         "damon": "DAMON 640x480 (smplx)"}


# ---------------------------------------------------------------------------------------------------
# data
# ---------------------------------------------------------------------------------------------------
def write_data(base: Path, frames: int) -> dict:
    """The four datasets' folders under ``base`` (reused when ``base/roots.json`` exists)."""
    done = base / "roots.json"
    if done.is_file():
        return json.loads(done.read_text())
    import warnings

    import torch

    from trumans_vision.renderers import render_release
    from trumans_vision.synthetic import synth_release
    from trumans_vision.synthetic.peers import write_damon, write_pw3d, write_rich

    warnings.simplefilter("ignore")
    torch.set_num_threads(1)
    t = time.perf_counter()
    rel = synth_release(base / "release", frames=frames, seed=0)
    render_release(rel.root, base / "rendered", views="follow", modalities=("rgb", "depth", "seg"), contact=True,
                   segments=[rel.segments[0]["name"]], progress=False)
    write_pw3d(base / "3dpw", "train", n_frames=8, size=(1920, 1080))
    write_rich(base / "rich", "train")
    write_damon(base / "damon", n=12, size=(480, 640), file="hot_dca_trainval.npz")
    roots = {"trumans": str(base / "rendered"), "3dpw": str(base / "3dpw"), "rich": str(base / "rich"),
             "damon": str(base / "damon"), "seconds": time.perf_counter() - t}
    done.write_text(json.dumps(roots))
    return roots


def baseline_tree(rev: str, where: Path) -> Path:
    """An importable copy of git revision ``rev``: ``where/site/trumans_vision`` with ``loaders``,
    ``renderers`` and ``train`` moved inside it (the layout ``setup.cfg``'s package_dir maps)."""
    import shutil

    repo = Path(__file__).resolve().parents[1]
    src = where / "src"
    src.mkdir(parents=True, exist_ok=True)
    arch = subprocess.run(["git", "-C", str(repo), "archive", rev], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(src)], input=arch, check=True)
    site = where / "site"
    site.mkdir(exist_ok=True)
    shutil.move(str(src / "trumans_vision"), str(site / "trumans_vision"))
    for sub in ("loaders", "renderers", "train"):
        shutil.move(str(src / sub), str(site / "trumans_vision" / sub))
    return site


# ---------------------------------------------------------------------------------------------------
# measurement (runs in a subprocess with the code under test)
# ---------------------------------------------------------------------------------------------------
def _cv2_threads_one(_worker_id=None) -> None:
    import cv2

    cv2.setNumThreads(1)


class Cv2Pipeline:
    """The reference pipeline on the same files: ``cv2.imread`` + BGR->RGB + one ``warpAffine`` of the
    crop box to ``size`` (bilinear, zero border); returns the (3, S, S) uint8 tensor and the 2x3 map."""

    def __init__(self, paths: list[str], boxes, size: int):
        import numpy as np

        self.paths, self.boxes, self.size = list(paths), np.asarray(boxes, np.float64), int(size)

    def __len__(self) -> int:
        return len(self.paths)

    def __getitem__(self, i: int):
        import cv2
        import numpy as np
        import torch

        img = cv2.imread(self.paths[i], cv2.IMREAD_COLOR)
        img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
        x0, y0, x1, y1 = self.boxes[i]
        s = self.size / (x1 - x0)
        A = np.array([[s, 0.0, (0.5 - x0) * s - 0.5], [0.0, s, (0.5 - y0) * s - 0.5]])
        out = cv2.warpAffine(img, A, (self.size, self.size), flags=cv2.INTER_LINEAR,
                             borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        return {"image": torch.from_numpy(out).permute(2, 0, 1), "A": torch.from_numpy(A)}


def _image_path(ds, i: int) -> str:
    if hasattr(ds, "image_path"):
        return str(ds.image_path(i))
    seg, view, t = ds.locate(i)
    fid = ds._index.locate(i)[3]
    return str(ds.path(seg, view, "rgb", fid))


def _square_boxes(ds, n: int):
    """The crop box the recipe transform uses for each sample (person box, scale 1.2, square), from one
    untimed pass without the transform."""
    import torch

    from trumans_vision.loaders.transforms import crop_box

    tf, ds.transform = ds.transform, None
    boxes = []
    try:
        for i in range(n):
            s = ds[i]
            if bool(s["has_bbox"]):
                boxes.append(crop_box(s["bbox"], (224, 224), 1.2).tolist())
            else:
                h, w = s["image"].shape[-2:]
                side = max(h, w)
                boxes.append([w / 2 - side / 2, h / 2 - side / 2, w / 2 + side / 2, h / 2 + side / 2])
    finally:
        ds.transform = tf
    return torch.tensor(boxes, dtype=torch.float64).numpy()


def _per_sample(ds, ref, rounds: int) -> dict:
    """Median wall and process-CPU ms per sample of ``ds[i]`` and ``ref[i]``, interleaved sample by sample,
    after a warm-up pass (CPU time is the steadier figure on a shared machine)."""
    order = list(range(len(ds)))
    for i in order:
        ds[i]
        ref[i]
    t = {k: [] for k in ("ms_ours", "ms_cv2", "cpu_ours", "cpu_cv2")}
    for _ in range(rounds):
        for i in order:
            for key, f in (("ours", ds), ("cv2", ref)):
                w, c = time.perf_counter(), time.process_time()
                f[i]
                t[f"cpu_{key}"].append(time.process_time() - c)
                t[f"ms_{key}"].append(time.perf_counter() - w)
    return {k: statistics.median(v) * 1e3 for k, v in t.items()}


def _loader_rate(ds, order, workers: int) -> float:
    import torch

    dl = torch.utils.data.DataLoader(ds, batch_size=8, num_workers=workers, sampler=order,
                                     worker_init_fn=_cv2_threads_one)
    it = iter(dl)
    next(it)  # worker start-up and the first batch are not timed
    t, n = time.perf_counter(), 0
    for b in it:
        n += len(b["image"])
    return n / (time.perf_counter() - t)


def measure(cfg: dict) -> dict:
    """Per-sample ms and DataLoader samples/s of every case in ``cfg`` with the importable trumans_vision."""
    import random
    import warnings

    import torch

    warnings.simplefilter("ignore")
    torch.set_num_threads(1)
    _cv2_threads_one()
    import trumans_vision
    from trumans_vision.train.data import make_dataset
    from trumans_vision.train.recipe import load_recipe

    out = {"code": str(Path(trumans_vision.__file__).resolve().parent), "cases": {}}
    for name, recipe_name, dname in CASES:
        if cfg["only"] and name not in cfg["only"]:
            continue
        recipe = load_recipe(recipe_name)
        spec = recipe["datasets"][dname]
        t = time.perf_counter()
        ds = make_dataset(recipe, dname, spec, roots={dname: cfg["roots"][name.split("-")[0]]})
        build = time.perf_counter() - t
        n = len(ds)
        ref = Cv2Pipeline([_image_path(ds, i) for i in range(n)], _square_boxes(ds, n), cfg["size"])
        per = _per_sample(ds, ref, cfg["rounds"])
        order = [i % n for i in range(max(cfg["dl_samples"], n))]
        random.Random(0).shuffle(order)
        rates = {"ours": [], "cv2": []}
        for _ in range(cfg["dl_rounds"]):
            rates["ours"].append(_loader_rate(ds, order, cfg["workers"]))
            rates["cv2"].append(_loader_rate(ref, order, cfg["workers"]))
        h, w = ds[0]["image"].shape[-2:]
        out["cases"][name] = {"samples": n, "build_s": build, **per,
                              "dl_ours": statistics.median(rates["ours"]), "dl_cv2": statistics.median(rates["cv2"]),
                              "out_size": [int(h), int(w)]}
    return out


def run_measure(env_path: str | None, cfg: dict, where: Path) -> dict:
    """:func:`measure` in a fresh interpreter; ``env_path`` put first on PYTHONPATH (a baseline tree)."""
    cfg_path = where / f"cfg_{os.getpid()}_{time.monotonic_ns()}.json"
    cfg_path.write_text(json.dumps(cfg))
    env = dict(os.environ)
    if env_path:
        env["PYTHONPATH"] = env_path + os.pathsep + env.get("PYTHONPATH", "")
    res = subprocess.run([sys.executable, __file__, "--measure", str(cfg_path)], capture_output=True, text=True,
                         env=env)
    if res.returncode:
        raise RuntimeError(f"measure run failed ({env_path or 'this checkout'}):\n{res.stderr[-3000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def _table(runs: list[dict], title: str) -> None:
    print(f"\n{title}  (code: {runs[0]['code']}; {len(runs)} run(s), medians over runs)")
    print(f"{'sample (recipe transform, crop to 224)':<54} {'ours ms':>8} {'cv2 ms':>7} {'ratio':>6}  "
          f"{'CPU ours':>8} {'CPU cv2':>7} {'ratio':>6}   {'DL ours/s':>9} {'DL cv2/s':>8} {'ratio':>6}")
    med = statistics.median
    for name in runs[0]["cases"]:
        c = [r["cases"][name] for r in runs]
        wall = [med(x[f"ms_{k}"] for x in c) for k in ("ours", "cv2")] + [med(x["ms_ours"] / x["ms_cv2"] for x in c)]
        cpu = [med(x[f"cpu_{k}"] for x in c) for k in ("ours", "cv2")] + [med(x["cpu_ours"] / x["cpu_cv2"] for x in c)]
        dl = [med(x[f"dl_{k}"] for x in c) for k in ("ours", "cv2")] + [med(x["dl_cv2"] / x["dl_ours"] for x in c)]
        print(f"{LABEL[name]:<54} {wall[0]:8.2f} {wall[1]:7.2f} {wall[2]:5.1f}x  {cpu[0]:8.2f} {cpu[1]:7.2f} "
              f"{cpu[2]:5.1f}x   {dl[0]:9.1f} {dl[1]:8.1f} {dl[2]:5.1f}x   ({c[0]['samples']} samples, built in "
              f"{med(x['build_s'] for x in c):.1f} s)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3, help="timed passes over each dataset (per-sample ms)")
    ap.add_argument("--dl-rounds", type=int, default=2, help="DataLoader runs per pipeline")
    ap.add_argument("--dl-samples", type=int, default=96, help="samples per DataLoader run")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--size", type=int, default=224)
    ap.add_argument("--frames", type=int, default=30, help="frames of the synthetic TRUMANS segment")
    ap.add_argument("--runs", type=int, default=1, help="measurement runs per code version (interleaved)")
    ap.add_argument("--baseline", default=None, help="git revision of the old code, measured in the same run")
    ap.add_argument("--only", default="", help="comma list of cases: " + ", ".join(c[0] for c in CASES))
    ap.add_argument("--data", default=None, help="folder for the data (kept, reused); default: temporary")
    ap.add_argument("--measure", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.measure:
        print(json.dumps(measure(json.loads(Path(args.measure).read_text()))))
        return
    tmp = tempfile.TemporaryDirectory(prefix="bench_data_path_")
    base = Path(args.data) if args.data else Path(tmp.name)
    base.mkdir(parents=True, exist_ok=True)
    roots = write_data(base / "data", args.frames)
    print(f"data: {base / 'data'} (written in {roots['seconds']:.0f} s)")
    cfg = {"roots": roots, "rounds": args.rounds, "dl_rounds": args.dl_rounds, "dl_samples": args.dl_samples,
           "workers": args.workers, "size": args.size, "only": [s for s in args.only.split(",") if s]}
    versions = {"new": None}
    if args.baseline:
        import shutil

        where = base / "baseline"
        shutil.rmtree(where, ignore_errors=True)
        versions = {"old": str(baseline_tree(args.baseline, where)), "new": None}
    runs = {k: [] for k in versions}
    for _ in range(args.runs):
        for k, path in versions.items():
            runs[k].append(run_measure(path, cfg, base))
    for k in versions:
        _table(runs[k], f"[{k}{' ' + args.baseline if k == 'old' else ''}]")
    if "old" in runs:
        print("\nper-sample ratio to the cv2 pipeline (ours / cv2), before -> after:")
        for name in runs["new"][0]["cases"]:
            r = {(k, m): statistics.median(x["cases"][name][f"{m}_ours"] / x["cases"][name][f"{m}_cv2"]
                                           for x in runs[k]) for k in runs for m in ("ms", "cpu")}
            print(f"  {LABEL[name]:<54} wall {r['old', 'ms']:5.1f}x -> {r['new', 'ms']:5.1f}x   "
                  f"CPU {r['old', 'cpu']:5.1f}x -> {r['new', 'cpu']:5.1f}x")


if __name__ == "__main__":
    main()
