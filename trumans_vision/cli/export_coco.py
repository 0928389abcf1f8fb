"""Export instance masks, boxes and person keypoints of a rendered dataset as COCO JSON (pycocotools).

One image per rendered frame and view; one annotation per visible instance (RLE mask, bbox, area;
categories person / scene / object classes); the person carries the 17 COCO keypoints projected from
the posed SMPL-X body, visibility from the depth map.

Example::

    trumans-vision export-coco rendered rendered/coco.json --views follow,ego
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("root", help="rendered dataset folder (or tar shards of it)")
    parser.add_argument("out", help="COCO JSON file to write")
    parser.add_argument("--views", default=None, help="comma list of views (default every rendered view)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from trumans_vision.loaders.trumans_coco import export_coco

    views = [v.strip() for v in args.views.split(",") if v.strip()] if args.views else None
    n = export_coco(args.root, args.out, views=views, progress=not args.quiet)
    print(f"COCO annotations: {args.out}  ({n['images']} images, {n['annotations']} annotations, "
          f"{n['categories']} categories)")
    return 0
