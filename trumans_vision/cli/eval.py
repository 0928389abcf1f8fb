"""Evaluate training checkpoints under a named protocol; prints a table like the paper's Tables 4 / 5.

Examples::

    trumans-vision eval runs/m/checkpoint.pt runs/m21/checkpoint.pt --dataset 3dpw --protocol 3dpw-official
    trumans-vision eval runs/c/checkpoint.pt --dataset damon --protocol deco --root damon=/data/DAMON

Protocols: 3dpw-official, h36m-14 (needs --regressor FILE, a (17, V) H36M joint regressor), deco, bstro.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("checkpoints", nargs="+", metavar="CHECKPOINT", help="checkpoint.pt files (one row each)")
    parser.add_argument("--dataset", required=True, help="dataset name: 3dpw, rich, damon, trumans or a recipe's")
    parser.add_argument("--protocol", default=None, help="3dpw-official, h36m-14, deco or bstro (default: recipe)")
    parser.add_argument("--split", default="test", help="dataset split (default test)")
    parser.add_argument("--root", action="append", default=[], metavar="NAME=PATH", help="dataset root")
    parser.add_argument("--regressor", default=None, metavar="FILE", help="H36M regressor for h36m-14 (.npy/.npz)")
    parser.add_argument("--geodesic", default=None, choices=("auto", "edges", "exact", "matrix"),
                        help="geodesic errors: mesh-edge paths, exact surface geodesics, or --geodesic-matrix; auto: "
                             "the SMPL matrix smpl_neutral_geodesic_dist.npy when the body-model folder holds it, "
                             "else exact (default: matrix when given, else the recipe's eval.geodesic, else edges)")
    parser.add_argument("--geodesic-matrix", default=None, metavar="FILE",
                        help="a (V, V) geodesic matrix (the RICH / DECO SMPL .npy: the paper's Table 5 numbers)")
    parser.add_argument("--model-path", default=None,
                        help="SMPL/SMPL-X model file or folder (default $TRUMANS_VISION_BODY_MODELS, else mannequins)")
    parser.add_argument("--limit", type=int, default=None, help="evaluate at most this many samples")
    parser.add_argument("--batch-size", type=int, default=None)
    parser.add_argument("--json", default=None, metavar="FILE", help="also write the results as JSON")
    parser.add_argument("--no-progress", action="store_true")


def run(args: argparse.Namespace) -> int:
    import json

    from trumans_vision.cli.train import _roots
    from trumans_vision.io import atomic_write_text
    from trumans_vision.train.eval import evaluate, format_table

    results = [evaluate(c, dataset=args.dataset, protocol=args.protocol, split=args.split, roots=_roots(args.root),
                        batch_size=args.batch_size, limit=args.limit, regressor=args.regressor,
                        geodesic_matrix=args.geodesic_matrix, geodesic=args.geodesic, model_path=args.model_path,
                        progress=not args.no_progress)
               for c in args.checkpoints]
    print(format_table(results))
    if args.json:
        atomic_write_text(args.json, json.dumps(results, indent=2) + "\n")
    return 0
