"""Bring a rendered dataset up to the current format in place (atomic steps, resumable).

Format version 1 -> 2 (each per-frame array of a segment as its own .npy, so a sample reads only its rows),
then the per-view annotation rows (keypoints, boxes, visible fraction, camera-frame parameters) renders
made before them lack, computed from the arrays and frame files as the job computes them. TrumansFrames
reads older folders too, computing those labels per sample; migrated, a folder equals a fresh render.

Example::

    trumans-vision migrate rendered
    trumans-vision migrate rendered --model-path /models     # rendered with licensed SMPL-X files
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("root", help="rendered dataset folder")
    parser.add_argument("--model-path", default=None,
                        help="the body-model files the frames were rendered with (default: the mannequins)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from trumans_vision.renderers.migrate import migrate

    s = migrate(args.root, model_path=args.model_path, progress=not args.quiet)
    print(f"migrated: {s.out}  ({len(s.migrated)} segments rewritten, {len(s.skipped)} already version 2, "
          f"{s.removed} version-1 files removed, {len(s.annotated)} segments given annotation rows)")
    return 0
