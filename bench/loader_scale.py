"""Loader scale benchmark: shuffled ``TrumansFrames`` throughput vs segment length, format v1 vs v2,
and index construction time / bytes per sample for a 1 M-sample manifest.

1. Base: the real regeneration job renders one segment of the synthetic release (views follow +
   orbit:3 = 4 views, rgb + depth + seg, contact) at ``--scale`` (default 0.5, the demo's half scale).
2. Replicas: ``--segments`` (default 40) segments of ``--rows`` (default 2000) rows ("long") and of
   2 rows ("short"), each written in format v1 (``contact.npz``/``body.npz``/``cameras.npz``, what
   the job wrote before version 2) and v2 (per-array ``.npy``, :mod:`trumans_vision.io.segment_arrays`).
   Row r of a replica is the base's row r % T0 (arrays tiled, frame files hard-linked), so long and
   short serve the same images. Frame files are linked only for the samples drawn, not for all of them.
3. ``DataLoader(TrumansFrames(...), batch_size=8, num_workers=2)`` over ``--samples`` indices drawn
   uniformly from the whole dataset and visited in shuffled order; samples/s after the first batch,
   configurations interleaved over ``--repeats`` rounds; printed as ratios to v2-short of the same run.
   Also the same samples read in one process from a cold copy of the dataset (ms per sample), which is
   less noisy than the DataLoader figure on a shared machine.
4. Construction: a synthetic manifest of ``--index-samples`` (default 1 M) samples; seconds to
   construct ``TrumansFrames`` and its pickled size per sample (what each worker receives), for v2
   and (unless ``--skip-v1-index``) v1, which reads one ``cameras.npz`` per segment and view.

    python bench/loader_scale.py [--scale 0.5] [--segments 40] [--rows 2000] [--samples 160] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

VIEWS = "follow,orbit:3"
MODS = ("rgb", "depth", "seg")
from trumans_vision.rendered_format import EXT as _EXT  # noqa: E402


def render_base(work: Path, scale: float, frames: int) -> Path:
    """One segment of the synthetic release rendered by the real job; returns the rendered root."""
    from trumans_vision.renderers.job import render_release
    from trumans_vision.synthetic import synth_release

    rel = synth_release(work / "Data_release", frames=40, seed=0, video=True)
    seg = rel.segments[0]["name"]
    out = work / "base"
    render_release(rel.root, out, views=VIEWS, modalities=MODS, every=max(1, 40 // frames), scale=scale,
                   segments=[seg], progress=False)
    return out


def _load_base(base: Path) -> dict:
    """The base segment's per-frame arrays, whichever format the job wrote."""
    from trumans_vision.io import safe_load_npz

    man = json.loads((base / "manifest.json").read_text())
    seg = sorted(man["segments"])[0]
    views = man["views"]
    d = base / seg
    out = {"man": man, "seg": seg, "views": views}
    if (d / "arrays" / "meta.json").is_file():
        from trumans_vision.io.segment_arrays import SegmentArrays

        a = SegmentArrays(d)
        m = a.meta
        out["frame_ids"] = a.array("frame_ids").read()
        body = a.array("body").read()
        out["body"] = {k: body[:, i:j] for k, (i, j) in m["body_blocks"].items()}
        out["pelvis_rest"], out["gender"] = np.asarray(m["pelvis_rest"]), m["gender"]
        out["labels"], out["signed"] = a.array("contact.labels").read(), a.array("contact.signed").read()
        out["cams"] = {v: (np.asarray(m["K"][v]), a.array(f"cam.{v}.world_to_cam").read(), m["image_size"][v])
                       for v in views}
    else:
        b, c = safe_load_npz(d / "body.npz"), safe_load_npz(d / "contact.npz")
        out["frame_ids"] = b["frame_ids"]
        out["body"] = {k: b[k] for k in ("global_orient", "body_pose", "left_hand_pose", "right_hand_pose",
                                         "jaw_pose", "expression", "betas", "transl") if k in b}
        out["pelvis_rest"], out["gender"] = b["pelvis_rest"], str(b["gender"])
        out["labels"], out["signed"] = c["labels"], c["signed"]
        out["cams"] = {}
        for v in views:
            cz = safe_load_npz(d / v / "cameras.npz")
            out["cams"][v] = (cz["K"], cz["world_to_cam"], [int(x) for x in cz["image_size"]])
    return out


def write_replica(base: Path, b: dict, out: Path, n_seg: int, rows: int, version: int) -> None:
    """``n_seg`` segments of ``rows`` rows tiled from the base (frame files linked later, on demand)."""
    from trumans_vision.io.segment_arrays import write_segment_arrays
    from trumans_vision.rendered_format import save_npz
    T0 = len(b["frame_ids"])
    tile = np.arange(rows) % T0
    fids = np.arange(rows, dtype=np.int64)
    man = dict(b["man"])
    man["format_version"] = version
    man["segments"] = {}
    body = {k: v[tile] for k, v in b["body"].items()}
    labels, signed = b["labels"][tile], b["signed"][tile]
    nv = int(man["num_vertices"])
    for s in range(n_seg):
        name = f"seg_{s:03d}"
        d = out / name
        cams = {v: (K, w2c[tile], size) for v, (K, w2c, size) in b["cams"].items()}
        for v in b["views"]:
            (d / v).mkdir(parents=True, exist_ok=True)
            shutil.copy(base / b["seg"] / v / "instances.json", d / v / "instances.json")
        if version == 1:
            for v, (K, w2c, size) in cams.items():
                save_npz(d / v / "cameras.npz", K=K, world_to_cam=w2c, frames=fids, frame_ids=fids,
                         image_size=np.asarray(size, np.int64))
            save_npz(d / "contact.npz", labels=labels, signed=signed, frames=fids, frame_ids=fids,
                     threshold=np.float32(man["contact_threshold"]), clamp=np.float32(man["contact_clamp"]),
                     num_vertices=np.int64(nv))
            save_npz(d / "body.npz", frames=fids, frame_ids=fids, pelvis_rest=b["pelvis_rest"],
                     body_model=np.array("smplx"), gender=np.array(b["gender"]), **body)
        else:
            write_segment_arrays(d, frame_ids=fids, frames=fids, body=body, pelvis_rest=b["pelvis_rest"],
                                 cameras=cams, gender=b["gender"], labels=labels, signed=signed, num_vertices=nv,
                                 threshold=man["contact_threshold"], clamp=man["contact_clamp"])
        man["segments"][name] = {"name": name, "scene": "bench", "num_frames": rows, "views": b["views"],
                                 "frame_ids": [int(x) for x in fids], "complete": True}
    (out / "manifest.json").write_text(json.dumps(man))


def link_frames(base: Path, b: dict, root: Path, ds, idx: np.ndarray) -> None:
    """Hard-link the base frame files for the drawn samples (row r -> base row r % T0)."""
    T0 = len(b["frame_ids"])
    for i in idx:
        seg, view, t = _locate(ds, int(i))
        src_fid = int(b["frame_ids"][t % T0])
        for m in MODS:
            dst = root / seg / view / m / f"{t:06d}.{_EXT[m]}"
            if not dst.exists():
                dst.parent.mkdir(parents=True, exist_ok=True)
                os.link(base / b["seg"] / view / m / f"{src_fid:06d}.{_EXT[m]}", dst)


def _locate(ds, i: int) -> tuple[str, str, int]:
    """(segment, view, row) of sample ``i`` (v1 list index or v2 numpy index)."""
    if hasattr(ds, "locate"):
        return ds.locate(i)
    return ds._index[i]


def loader_rate(ds, idx: np.ndarray, seed: int) -> float:
    """Samples/s of a 2-worker DataLoader (batch 8) over ``idx`` in shuffled order, after the first batch."""
    order = np.random.default_rng(seed).permutation(idx).tolist()
    dl = torch.utils.data.DataLoader(ds, batch_size=8, sampler=order, num_workers=2)
    it = iter(dl)
    next(it)
    t0 = time.perf_counter()
    n = 0
    for batch in it:
        n += len(batch["image"])
    return n / (time.perf_counter() - t0)


def bench_loader(args, work: Path) -> None:
    from trumans_vision.loaders import TrumansFrames

    base = render_base(work, args.scale, args.base_frames)
    b = _load_base(base)
    views = tuple(b["views"])
    print(f"base: 1 segment x {len(b['frame_ids'])} frames rendered by the job, views {', '.join(views)}, "
          f"scale {args.scale}")
    versions = (1, 2) if args.versions == "both" else (int(args.versions),)
    sets = {}
    for v in versions:
        for kind, rows in (("long", args.rows), ("short", 2)):
            root = work / f"v{v}_{kind}"
            t0 = time.perf_counter()
            write_replica(base, b, root, args.segments, rows, v)
            try:
                ds = TrumansFrames(root, views=views, modalities=MODS)
            except Exception as e:  # v2 before the reader supports it
                print(f"v{v} {kind}: not readable by this TrumansFrames ({e}); skipped")
                continue
            rng = np.random.default_rng(1)
            idx = rng.choice(len(ds), size=min(args.samples, len(ds)), replace=False)
            link_frames(base, b, root, ds, idx)
            sets[(v, kind)] = (ds, idx)
            print(f"v{v} {kind}: {args.segments} segments x {rows} rows x {len(views)} views = {len(ds)} samples "
                  f"(written in {time.perf_counter() - t0:.1f} s)")
    single: dict = {k: [] for k in sets}  # one process, no DataLoader: the per-sample cost itself
    for r in range(args.repeats):
        for k, (ds, idx) in sets.items():
            if k == (1, "long") and r >= args.v1_long_repeats:
                continue
            fresh = pickle.loads(pickle.dumps(ds))  # cold caches, as a new worker
            fresh[int(idx[0])]
            t0 = time.perf_counter()
            for i in idx[1:]:
                fresh[int(i)]
            single[k].append((time.perf_counter() - t0) / (len(idx) - 1) * 1e3)
    rates: dict = {k: [] for k in sets}
    for r in range(args.repeats):
        for k, (ds, idx) in sets.items():
            if k == (1, "long") and r >= args.v1_long_repeats:
                continue
            rates[k].append(loader_rate(ds, idx, seed=r))
    ref = (2, "short") if (2, "short") in rates else (1, "short")
    ref_rate = statistics.median(rates[ref])
    print(f"\nshuffled DataLoader, batch 8, 2 workers, {args.samples} samples drawn from each dataset, "
          f"median of {args.repeats} interleaved rounds (ratios to v{ref[0]}-short of the same run):")
    for k in sorted(rates):
        rs = rates[k]
        print(f"  v{k[0]} {k[1]:5s}  {statistics.median(rs):7.1f} samples/s   {statistics.median(rs) / ref_rate:5.2f}x")
    print("one process, cold dataset copy, ms per sample (median of rounds):")
    for k in sorted(single):
        print(f"  v{k[0]} {k[1]:5s}  {statistics.median(single[k]):7.2f} ms")
    for v in versions:
        if (v, "long") in single and (v, "short") in single:
            ratio = statistics.median(single[(v, "short")]) / statistics.median(single[(v, "long")])
            print(f"  v{v}: long / short speed = {ratio:.2f}")
    print("DataLoader ratios:")
    for v in versions:
        if (v, "long") in rates and (v, "short") in rates:
            ratio = statistics.median(rates[(v, "long")]) / statistics.median(rates[(v, "short")])
            print(f"  v{v}: long / short = {ratio:.2f}")


def write_index_manifest(root: Path, n_samples: int, rows: int, version: int) -> None:
    """A manifest of ``n_samples`` samples (one view) and, for v1, the small per-segment cameras files."""
    from trumans_vision.rendered_format import save_npz
    n_seg = -(-n_samples // rows)
    K = [[300.0, 0, 162], [0, 300.0, 121], [0, 0, 1]]
    man = {"format": "trumans-vision-rendered", "format_version": version, "views": ["follow"],
           "modalities": ["rgb"], "contact": False, "contact_clamp": 0.1, "intrinsics": {"follow": K},
           "image_size": {"follow": [242, 324]}, "segments": {}}
    fids = np.arange(rows, dtype=np.int64)
    for s in range(n_seg):
        name = f"seg_{s:04d}"
        man["segments"][name] = {"name": name, "scene": "x", "num_frames": rows, "views": ["follow"],
                                 "frame_ids": fids.tolist(), "complete": True}
        if version == 1:
            w2c = np.broadcast_to(np.eye(4), (rows, 4, 4))
            save_npz(root / name / "follow" / "cameras.npz", K=np.asarray(K), world_to_cam=w2c, frames=fids,
                     frame_ids=fids, image_size=np.array([242, 324]))
    root.mkdir(parents=True, exist_ok=True)
    (root / "manifest.json").write_text(json.dumps(man))


def bench_index(args, work: Path) -> None:
    from trumans_vision.loaders import TrumansFrames

    versions = (2,) if args.skip_v1_index else (1, 2)
    print(f"\nTrumansFrames construction over a {args.index_samples}-sample manifest "
          f"({args.index_rows} rows per segment, 1 view):")
    res = {}
    for v in versions:
        root = work / f"index_v{v}"
        write_index_manifest(root, args.index_samples, args.index_rows, v)
        try:
            t0 = time.perf_counter()
            ds = TrumansFrames(root, views=("follow",), modalities=("rgb",))
            dt = time.perf_counter() - t0
        except Exception as e:
            print(f"  v{v}: not readable by this TrumansFrames ({e}); skipped")
            continue
        nbytes = len(pickle.dumps(ds))
        res[v] = dt
        print(f"  v{v}: {dt:6.2f} s to construct, {len(ds)} samples, pickled dataset {nbytes / len(ds):6.2f} "
              f"bytes/sample ({nbytes / 1e6:.1f} MB sent to each worker)")
        del ds
    if len(res) == 2:
        print(f"  v2 / v1 construction time: {res[2] / res[1]:.3f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scale", type=float, default=0.5)
    ap.add_argument("--base-frames", type=int, default=8, help="frames of the base segment the job renders")
    ap.add_argument("--segments", type=int, default=40)
    ap.add_argument("--rows", type=int, default=2000)
    ap.add_argument("--samples", type=int, default=160)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--v1-long-repeats", type=int, default=1, help="rounds for v1-long (slow)")
    ap.add_argument("--versions", default="both", choices=("1", "2", "both"))
    ap.add_argument("--index-samples", type=int, default=1_000_000)
    ap.add_argument("--index-rows", type=int, default=2500)
    ap.add_argument("--skip-v1-index", action="store_true")
    ap.add_argument("--skip-loader", action="store_true")
    ap.add_argument("--out", default=None, help="work folder (default a temporary one, removed)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    work = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="loader_scale_"))
    try:
        if not args.skip_loader:
            bench_loader(args, work)
        bench_index(args, work)
    finally:
        if not args.out:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
