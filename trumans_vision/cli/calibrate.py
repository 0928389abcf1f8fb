"""Measure the video camera's intrinsics (fx, fy, cx, cy) from a release's videos and scene meshes.

The release does not ship them; without a calibration every follow-view label uses the 76-degree guess.
Geometric edges of the scene and object meshes (creases and outlines; the body is masked out) are
matched to the videos' image edges over frames sampled across segments and scenes; texture edges in the
videos are never scored. Writes OUT.json for ``render --intrinsics OUT.json``; nothing is written when
the data cannot support an answer (one line says why, exit 2).

Example::

    trumans-vision calibrate Data_release intrinsics.json
    trumans-vision calibrate Data_release intrinsics.json --max-segments 40 --frames-per-segment 6
    trumans-vision render Data_release rendered --intrinsics intrinsics.json
"""

from __future__ import annotations

import argparse

from trumans_vision._checks import UsageError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("release", help="the TRUMANS release folder (Data_release/ layout, with video_render/)")
    parser.add_argument("out", help="the calibration JSON to write")
    parser.add_argument("--segments", nargs="+", default=None,
                        help="original segments to use (default: up to --max-segments, round-robin over scenes)")
    parser.add_argument("--max-segments", type=int, default=12, help="segments used without --segments (12)")
    parser.add_argument("--frames-per-segment", type=int, default=8,
                        help="frames sampled per segment, evenly spread, bad frames avoided (8)")
    parser.add_argument("--free-aspect", action="store_true", help="fit fx and fy apart (default: square pixels)")
    parser.add_argument("--fov-range", default="30,110", metavar="MIN,MAX",
                        help="horizontal field of view searched, degrees (default 30,110)")
    parser.add_argument("--min-frames", type=int, default=3,
                        help="fewest frames with scene edges in view to give an answer (3)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from trumans_vision.calibrate import SearchBox, calibrate_release
    from trumans_vision.cameras import DEFAULT_K
    from trumans_vision.intrinsics import write_intrinsics

    try:
        lo, hi = (float(x) for x in str(args.fov_range).split(","))
    except ValueError:
        raise UsageError(f"--fov-range: expected MIN,MAX in degrees, got {args.fov_range!r}") from None
    if args.max_segments < 1:
        raise UsageError(f"--max-segments: expected >= 1, got {args.max_segments}")
    cal = calibrate_release(args.release, segments=args.segments, frames_per_segment=args.frames_per_segment,
                            max_segments=args.max_segments, fixed_aspect=not args.free_aspect,
                            search=SearchBox(lo, hi), min_frames=args.min_frames, progress=not args.quiet)
    write_intrinsics(args.out, cal.record())
    K, s = cal.K, cal.spread
    print(f"intrinsics: {args.out}  fx {K[0, 0]:.2f}  fy {K[1, 1]:.2f}  cx {K[0, 2]:.2f}  cy {K[1, 2]:.2f} px  "
          f"(horizontal FOV {cal.fov_x_deg:.2f} deg; the 76-degree guess has fx {DEFAULT_K[0, 0]:.2f}: "
          f"{100 * (K[0, 0] / DEFAULT_K[0, 0] - 1):+.1f} %)")
    print(f"  confidence: {cal.frames_used} of {cal.frames_sampled} sampled frames; spread across frames "
          f"fx {s['fx']:.2f} px ({s['fx_percent']:.2f} %), cx {s['cx']:.2f}, cy {s['cy']:.2f} px; residual "
          f"{cal.residual_px:.2f} px RMS, {100 * cal.inlier_fraction:.0f} % of scene edges matched; "
          f"{cal.seconds:.0f} s")
    for scene, e in cal.per_scene.items():
        print(f"  scene {scene}: fx {e['fx']:.2f}  cx {e['cx']:.2f}  cy {e['cy']:.2f}  ({e['frames']} frames, "
              f"residual {e['residual_px']:.2f} px)")
    return 0
