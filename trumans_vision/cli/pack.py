"""Pack a rendered dataset into WebDataset tar shards with an index (for clusters and object stores).

Writes <out>/shard-000000.tar ... (one key per sample: .jpg, .depth.exr, .seg.png, .json, .npz),
<out>/index.npy (byte offsets) and <out>/shards.json (written last). Resumable: re-run the same
command after a kill. TrumansFrames (and --root trumans=OUT in train/eval) reads the shards and
serves the same samples as the rendered folder.

Example::

    trumans-vision pack rendered shards --shard-size 1GB
    trumans-vision train mesh_3dpw_trumans_2to1 --root 3dpw=/data/3DPW --root trumans=shards --out runs/m21

Every frame file is verified before it is packed (JPEG end marker, PNG IEND, EXR chunk table): a
truncated one stops the pack with one line naming it.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("root", help="rendered dataset folder (output of trumans-vision render)")
    parser.add_argument("out", help="output folder of the shards")
    parser.add_argument("--shard-size", default="1GB", help="target bytes per shard, e.g. 1GB, 500MB (default 1GB)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from trumans_vision.loaders.trumans_shards import pack_rendered

    s = pack_rendered(args.root, args.out, shard_size=args.shard_size, progress=not args.quiet)
    print(f"shards: {s.out}  ({s.samples} samples, {s.written} shards written, {s.resumed} already finished, "
          f"{s.bytes / 1e6:.1f} MB)")
    return 0
