"""What ``keypoints2d`` costs a TrumansFrames sample: posing SMPL-X once per sample (+ the depth read
when depth is not asked for), as a ratio to ``keypoints=False`` in the same run.

Renders one segment of the synthetic release (follow view, rgb + depth + seg, ``--scale``), then reads
every sample in one process, the two settings interleaved over ``--repeats`` rounds (median ms per
sample). Two cases: modalities rgb + depth + seg (depth already read) and rgb only (the keypoints
read the depth map for their occlusion test).

    python bench/keypoints_cost.py [--scale 0.5] [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
import warnings
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", type=float, default=0.5)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    import torch

    from trumans_vision.loaders import TrumansFrames
    from trumans_vision.renderers import render_release
    from trumans_vision.synthetic import synth_release

    torch.set_num_threads(1)
    tmp = Path(tempfile.mkdtemp(prefix="kp_bench_"))
    rel = synth_release(tmp / "Data_release", frames=40, seed=0)
    out = tmp / "rendered"
    render_release(rel.root, out, views="follow", modalities=("rgb", "depth", "seg"), every=4, scale=args.scale,
                   segments=[rel.segments[0]["name"]], progress=False)
    for mods in (("rgb", "depth", "seg"), ("rgb",)):
        sets = {kp: TrumansFrames(out, modalities=mods, keypoints=kp) for kp in (False, True)}
        times = {False: [], True: []}
        for _ in range(args.repeats):
            for kp, ds in sets.items():
                t0 = time.perf_counter()
                for i in range(len(ds)):
                    ds[i]
                times[kp].append((time.perf_counter() - t0) / len(ds))
        off, on = statistics.median(times[False]), statistics.median(times[True])
        print(f"modalities {','.join(mods):<14} keypoints off {off * 1e3:7.1f} ms/sample, on {on * 1e3:7.1f} "
              f"ms/sample, ratio {on / off:5.2f}x ({len(sets[True])} samples)")


if __name__ == "__main__":
    main()
