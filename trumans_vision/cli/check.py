"""Check labels: draw them over their images, score their consistency, write an HTML report (worst first).

Scores (each in [0, 1], flagged below its threshold, listed in the report with what it measures):
frame files intact (a truncated or corrupt image / depth / segmentation file scores 0, with the
reason), silhouette IoU against the human segment, depth on the body, intrinsics fit, in-camera vs world body
(TRUMANS release), contact near a surface / coherent / feet on the floor, colour channel order,
finite parameters, bad_frames membership, schema. The report folder opens from the file system.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from trumans_vision._checks import UsageError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from trumans_vision.check.sources import DATASETS

    parser.add_argument("root", help="dataset folder (rendered TRUMANS output, Data_release/, 3DPW, RICH or DAMON)")
    parser.add_argument("--dataset", required=True, choices=DATASETS, help="what ROOT holds")
    parser.add_argument("--split", default=None, help="dataset split (loader default when omitted)")
    parser.add_argument("--limit", type=int, default=None, help="check at most N frames")
    parser.add_argument("--every", type=int, default=1, help="check every K-th frame")
    parser.add_argument("--out", default=None, help="report folder (default: ./check_<dataset>)")
    parser.add_argument("--fail-under", type=float, default=None, metavar="SCORE",
                        help="exit 1 when any score of any frame is below SCORE (0..1)")
    parser.add_argument("--model-path", default=None, help="folder with SMPL/SMPL-X files (mannequins otherwise)")
    parser.add_argument("--views", default=None,
                        help="rendered TRUMANS: comma list of views to check (default: every rendered view)")
    parser.add_argument("--keypoints", default=None, metavar="COCO_JSON",
                        help="rendered TRUMANS: person keypoints from a COCO export (trumans-vision export-coco)")
    parser.add_argument("--no-pictures", action="store_true", help="scores and tables only")


def run(args: argparse.Namespace) -> int:
    from trumans_vision.check import run_check
    from trumans_vision.check.sources import open_samples

    if args.fail_under is not None and not 0.0 <= args.fail_under <= 1.0:
        raise UsageError(f"--fail-under: expected a score in [0, 1], got {args.fail_under}")
    out = Path(args.out) if args.out else Path(f"check_{args.dataset.replace('-', '_')}")
    samples, total = open_samples(args.dataset, args.root, split=args.split, every=args.every, limit=args.limit,
                                  model_path=args.model_path,
                                  views=[v for v in args.views.split(",") if v] if args.views else None,
                                  keypoints=args.keypoints)
    report = run_check(samples, out, total=total, model_path=args.model_path, pictures=not args.no_pictures,
                       title=f"trumans-vision check: {args.dataset} {Path(args.root).name}")
    flagged = report.flagged()
    print(f"checked {len(report.frames)} frames, {len(flagged)} flagged; report: {report.index_html}")
    for f in flagged[:5]:
        print(f"  {f.title}: " + ", ".join(f"{k}={f.scores[k]:.2f}" for k in f.flagged))
        if "integrity" in f.flagged:
            print("    " + next(n for n in f.notes if n.startswith("integrity: ")))
    if args.fail_under is not None:
        below = report.below(args.fail_under)
        if below:
            frames = len({k for k, _, _ in below})
            print(f"{len(below)} scores on {frames} frames below --fail-under {args.fail_under}")
            return 1
    return 0
