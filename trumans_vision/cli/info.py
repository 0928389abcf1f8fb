"""Show what is present, missing and inconsistent in a TRUMANS release (or the installed toolkit)."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("root", nargs="?", help="a TRUMANS release folder (Data_release/); omit for toolkit info")


def run(args: argparse.Namespace) -> int:
    import platform

    import torch

    from .. import __version__

    if args.root is None:
        print(f"trumans-vision {__version__}  python {platform.python_version()}  torch {torch.__version__}"
              f"  cuda {'yes' if torch.cuda.is_available() else 'no'}")
        return 0
    from pathlib import Path

    if not Path(args.root).is_dir():
        raise FileNotFoundError(f"{args.root}: release folder not found")
    from ..loaders.trumans import release_report  # provided by the TRUMANS release reader

    return release_report(args.root)
