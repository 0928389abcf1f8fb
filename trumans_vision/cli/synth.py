"""Write a small synthetic TRUMANS release in the official layout (two rooms, sit and touch, videos)."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("out", help="output folder (becomes a Data_release/-style tree)")
    parser.add_argument("--frames", type=int, default=72, help="frames per segment (default 72, at least 30)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0); same seed, same files")
    parser.add_argument("--no-video", action="store_true", help="skip the video_render/*.pkl.mp4 files")
    parser.add_argument("--force", action="store_true", help="overwrite a release already in OUT")
    parser.add_argument("--textures", default=None, metavar="DIR",
                        help="also write textured glTF twins of the meshes into DIR (for render --scene-textures)")


def run(args: argparse.Namespace) -> int:
    from trumans_vision.synthetic import synth_release

    info = synth_release(args.out, frames=args.frames, seed=args.seed, video=not args.no_video,
                         overwrite=args.force, progress=True)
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
