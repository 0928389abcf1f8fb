"""Write a small synthetic TRUMANS release in the official layout (two rooms, sit and touch, videos)."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("out", help="output folder (becomes a Data_release/-style tree)")
    parser.add_argument("--frames", type=int, default=72, help="frames per segment (default 72, at least 30)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0); same seed, same files")
    parser.add_argument("--no-video", action="store_true", help="skip the video_render/*.pkl.mp4 files")
    parser.add_argument("--force", action="store_true", help="overwrite a release already in OUT")
    parser.add_argument("--video-fov", type=float, default=None, metavar="DEG",
                        help="horizontal FOV of the video camera (default: the 76-degree guess); to try calibrate")
    parser.add_argument("--video-principal", default=None, metavar="CX,CY",
                        help="principal point of the video camera in pixels (default: the image centre)")
    parser.add_argument("--video-distractors", action="store_true",
                        help="paint a checker floor and wall posters into the videos only (texture edges no mesh has)")
    parser.add_argument("--textures", default=None, metavar="DIR",
                        help="also write textured glTF twins of the meshes into DIR (for render --scene-textures)")


def _video_K(args: argparse.Namespace):
    """The video camera's K from --video-fov / --video-principal (None: the release's default)."""
    from trumans_vision._checks import DataError, UsageError
    from trumans_vision.cameras import DEFAULT_FOV_X_DEG, DEFAULT_IMAGE_SIZE, intrinsics_from_fov
    from trumans_vision.intrinsics import check_K

    if args.video_fov is None and args.video_principal is None:
        return None
    h, w = DEFAULT_IMAGE_SIZE
    K = intrinsics_from_fov(DEFAULT_FOV_X_DEG if args.video_fov is None else args.video_fov, w, h)
    if args.video_principal is not None:
        try:
            K[0, 2], K[1, 2] = (float(x) for x in str(args.video_principal).split(","))
        except ValueError:
            raise UsageError(f"--video-principal: expected CX,CY in pixels, got {args.video_principal!r}") from None
        try:
            check_K(K, "--video-principal", DEFAULT_IMAGE_SIZE)
        except DataError as e:
            raise UsageError(str(e)) from None
    return K


def run(args: argparse.Namespace) -> int:
    from trumans_vision.synthetic import synth_release

    info = synth_release(args.out, frames=args.frames, seed=args.seed, video=not args.no_video,
                         overwrite=args.force, progress=True, video_K=_video_K(args),
                         video_distractors=args.video_distractors)
    t = info.timings
    n = sum(s["stop"] - s["start"] for s in info.segments)
    print(f"synthetic release: {info.root}  ({n} frames, {len(info.segments)} segments, "
          f"{len(info.scene_list)} scenes)  in {t['total']:.1f} s "
          f"(motion {t['motion']:.1f}, arrays {t['arrays']:.1f}, meshes {t['meshes']:.1f}, video {t['video']:.1f})")
    if args.textures:
        from trumans_vision.synthetic.textures import write_synth_textures

        paths = write_synth_textures(info.root, args.textures, seed=args.seed)
        print(f"textured twins: {args.textures}  ({len(paths)} glTF files)")
    return 0
