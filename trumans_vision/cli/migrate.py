"""Bring a rendered dataset up to the current format in place (atomic steps, resumable).

Format version 1 -> 2 (each per-frame array of a segment as its own .npy, so a sample reads only its rows),
then the per-view annotation rows (keypoints, boxes, visible fraction, camera-frame parameters) renders
made before them lack, computed from the arrays and frame files as the job computes them. TrumansFrames
reads older folders too, computing those labels per sample; migrated, a folder equals a fresh render.

``--smpl-fit`` also adds fitted SMPL bodies and SMPL contact to a render made without them (what
``render --smpl-fit`` writes; needs the release it was rendered from for the contact).

Example::

    trumans-vision migrate rendered
    trumans-vision migrate rendered --model-path /models     # rendered with licensed SMPL-X files
    trumans-vision migrate rendered --smpl-fit --release Data_release
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("root", help="rendered dataset folder")
    parser.add_argument("--smpl-fit", action="store_true",
                        help="also add fitted SMPL bodies and SMPL contact (as render --smpl-fit writes them)")
    parser.add_argument("--release", default=None,
                        help="the release the dataset was rendered from (default: the manifest's source_release)")
    parser.add_argument("--model-path", default=None,
                        help="the render's SMPL-X model file or folder (default: the mannequins)")
    parser.add_argument("--device", default="cpu", help="where the fit runs (cpu, cuda, ...)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from trumans_vision.renderers.migrate import add_smpl_fits, migrate

    s = migrate(args.root, model_path=args.model_path, progress=not args.quiet)
    print(f"migrated: {s.out}  ({len(s.migrated)} segments rewritten, {len(s.skipped)} already version 2, "
          f"{s.removed} version-1 files removed, {len(s.annotated)} segments given annotation rows)")
    if args.smpl_fit:
        f = add_smpl_fits(args.root, release=args.release, model_path=args.model_path, device=args.device,
                          progress=not args.quiet)
        print(f"smpl fit: {len(f.migrated)} segments fitted, {len(f.skipped)} already fitted")
    return 0
