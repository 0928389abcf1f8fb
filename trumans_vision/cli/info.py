"""Show what is present, missing and inconsistent in a TRUMANS release (or the installed toolkit, or which
intrinsics a rendered dataset used and where they came from)."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("root", nargs="?", help="a TRUMANS release folder (Data_release/) or a rendered dataset "
                                                "(its manifest.json); omit for toolkit info")
    parser.add_argument("--deep", action="store_true", help="decode every video frame (slow, exact frame counts)")
    parser.add_argument("--quick", action="store_true",
                        help="only check that per-segment pickles and videos exist (do not open them)")
    parser.add_argument("--quiet", action="store_true", help="print only errors, warnings and the summary")


def run(args: argparse.Namespace) -> int:
    """Exit 0 when the release has no errors, 1 when it has (each printed as one line naming the file)."""
    import platform

    from .. import __version__

    if args.root is None:
        import torch

        print(f"trumans-vision {__version__}  python {platform.python_version()}  torch {torch.__version__}"
              f"  cuda {'yes' if torch.cuda.is_available() else 'no'}")
        return 0
    from pathlib import Path

    from trumans_vision.release.info import inspect_release

    if not Path(args.root).is_dir():
        raise FileNotFoundError(f"{args.root}: TRUMANS release folder not found")
    if (Path(args.root) / "manifest.json").is_file():
        from trumans_vision.intrinsics import describe_rendered
        from trumans_vision.renderers.manifest import read_manifest

        man = read_manifest(args.root)
        print(f"rendered dataset: {args.root}  ({len(man.get('segments', {}))} segments, views "
              f"{', '.join(man.get('views', []))}; source release {man.get('source_release')})")
        for line in describe_rendered(man):
            print(line)
        return 0
    rep = inspect_release(args.root, deep=args.deep, quick=args.quick)
    for line in rep.lines():
        if args.quiet and line.startswith(("present:", "missing:")):
            continue
        print(line)
    return 0 if rep.ok else 1
