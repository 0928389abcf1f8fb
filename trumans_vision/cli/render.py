"""Regenerate views, depth, segmentation, normals and per-vertex contact from a TRUMANS release.

Writes the rendered dataset format (manifest.json, <seg>/arrays/*.npy, <seg>/<view>/...); resumable
(re-run the same command after a kill), sharded by frame counts with --shard i/N, torchrun's RANK/WORLD_SIZE
or Slurm's task ids (SLURM_PROCID/SLURM_NTASKS, SLURM_ARRAY_TASK_ID/SLURM_ARRAY_TASK_COUNT).

Example::

    trumans-vision render Data_release rendered --views follow,ego,orbit:4 \\
        --modalities rgb,depth,seg,normal --contact --threshold 0.02 --every 2
    trumans-vision render Data_release rendered --scene-textures Textured --body-look palette --lighting room
    trumans-vision render Data_release rendered --compile          # torch.compile kernels (opt-in)
    torchrun --nproc_per_node 8 -m trumans_vision render Data_release rendered --device cuda   # 8 shards
    sbatch --array=0-63 --gres=gpu:1 --wrap "trumans-vision render Data_release rendered --device cuda"
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("release", help="the TRUMANS release folder (Data_release/ layout)")
    parser.add_argument("out", help="output folder of the rendered dataset")
    parser.add_argument("--views", default="follow,ego,orbit:4",
                        help="comma list of follow, ego, orbit:N, file:PATH (default follow,ego,orbit:4)")
    parser.add_argument("--modalities", default="rgb,depth,seg",
                        help="comma list of rgb, depth, seg, normal (default rgb,depth,seg)")
    parser.add_argument("--contact", action=argparse.BooleanOptionalAction, default=True,
                        help="write per-vertex SMPL-X contact (default on; --no-contact to skip)")
    parser.add_argument("--threshold", type=float, default=0.02,
                        help="contact threshold on the signed distance, metres (default 0.02; the paper's "
                             "threshold was never published)")
    parser.add_argument("--clamp", type=float, default=0.1, help="stored signed distances clamp, metres (0.1)")
    parser.add_argument("--every", type=int, default=1, help="render every K-th frame of each segment")
    parser.add_argument("--segments", nargs="+", default=None, help="segment names to render (default all)")
    parser.add_argument("--shard", default=None,
                        help="i/N: render shard i of N, segments dealt by frame counts (default RANK/WORLD_SIZE "
                             "or Slurm's task ids)")
    parser.add_argument("--device", default="cpu",
                        help="where posing, rasterization, shading and contact run: cpu (default), cuda, cuda:1")
    parser.add_argument("--compile", action="store_true",
                        help="rasterize and shade through torch.compile kernels (needs a C++ compiler for the CPU, "
                             "Triton for CUDA; compiled once, cached on disk; same depth and segmentation, RGB "
                             "within 1/255); falls back to the default eager path with a warning")
    parser.add_argument("--writers", type=int, default=2, help="writer threads for encoding + fsync (default 2)")
    parser.add_argument("--rotation", default="official", choices=("official", "column"),
                        help="reading of the chair matrices in object_mat.npy (default official: row vectors)")
    parser.add_argument("--scale", type=float, default=1.0,
                        help="image scale of every view (default 1: 648x484 for the default cameras)")
    parser.add_argument("--model-path", default=None,
                        help="SMPL-X model file or folder (default $TRUMANS_VISION_BODY_MODELS, else the mannequins)")
    parser.add_argument("--flat-hand-mean", type=_bool, default=True, metavar="true|false",
                        help="hand poses relative to the flat hand (true, default: the official Blender add-on "
                             "and the released data) or to the model's mean hand (false); recorded in the manifest")
    parser.add_argument("--scene-textures", default=None, metavar="DIR",
                        help="textured twins of the release meshes (DIR/Scene_mesh/<scene>.glb, "
                             "DIR/Object_*/Object_mesh/<name>.glb; tools/blender_export_gltf.py writes them) for "
                             "the RGB of ego/orbit/file views; meshes without a twin keep flat colours")
    parser.add_argument("--body-look", default="flat", choices=("flat", "palette", "texture"),
                        help="body RGB: flat colour (default), a seeded per-segment palette by body part, or the "
                             "texture in the body-model folder (smplx_uv.obj + textures/)")
    parser.add_argument("--lighting", default="headlight", choices=("headlight", "room"),
                        help="headlight (default) or room: ambient + 1-2 seeded directional lights per segment")
    parser.add_argument("--appearance-seed", type=int, default=0, help="seed of palettes and lights (default 0)")
    parser.add_argument("--smpl-fit", action="store_true",
                        help="also fit SMPL to every frame's SMPL-X mesh and compute SMPL contact from it (needs "
                             "the SMPL file beside the SMPL-X one; body_model=smpl loaders then serve the fits)")
    parser.add_argument("--intrinsics", default=None, metavar="FILE",
                        help="the follow (video) view's intrinsics: trumans-vision calibrate's JSON, or {\"K\": 3x3} "
                             "/ fx,fy,cx,cy JSON (default: the 76-degree guess, which the release does not ship); "
                             "recorded in the manifest")
    parser.add_argument("--threads", type=int, default=0, help="torch CPU threads (default: up to 2)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _bool(text: str) -> bool:
    t = str(text).strip().lower()
    if t in ("true", "1", "yes", "on"):
        return True
    if t in ("false", "0", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")


def settings_from_args(args: argparse.Namespace):
    """The :class:`~trumans_vision.renderers.settings.RenderSettings` of parsed ``render`` arguments (checked
    there: one UsageError line naming the setting)."""
    from trumans_vision.renderers.appearance import AppearanceOptions
    from trumans_vision.renderers.settings import RenderSettings

    look = AppearanceOptions(args.scene_textures, body=args.body_look, lighting=args.lighting,
                             seed=args.appearance_seed)
    return RenderSettings(views=args.views, modalities=str(args.modalities), contact=args.contact,
                          threshold=args.threshold, clamp=args.clamp, every=args.every, segments=args.segments,
                          shard=args.shard or None, rotation=args.rotation, scale=args.scale,
                          model_path=args.model_path, flat_hand_mean=args.flat_hand_mean, appearance=look,
                          progress=not args.quiet, device=args.device, compile=args.compile, writers=args.writers,
                          smpl_fit=args.smpl_fit, intrinsics=args.intrinsics)


def run(args: argparse.Namespace) -> int:
    import torch

    from trumans_vision.renderers.job import render_release

    torch.set_num_threads(args.threads if args.threads > 0 else max(1, min(2, torch.get_num_threads())))
    summary = render_release(args.release, args.out, settings=settings_from_args(args))
    fps = summary.frames / summary.seconds if summary.seconds > 0 else 0.0
    print(f"rendered dataset: {summary.out}  ({len(summary.rendered)} segments rendered, "
          f"{len(summary.skipped)} already complete, {summary.frames} frames in {summary.seconds:.1f} s, "
          f"{fps:.2f} frames/s)")
    return 0
