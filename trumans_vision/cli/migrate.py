"""Rewrite a rendered dataset of format version 1 as version 2 in place (atomic steps, resumable).

Version 2 stores each per-frame array of a segment as its own .npy, so a sample reads only its rows.
TrumansFrames reads both versions; migrating makes version 1 datasets as fast to serve as new ones.

Example::

    trumans-vision migrate rendered
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("root", help="rendered dataset folder (format version 1)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from trumans_vision.renderers.migrate import migrate_to_v2

    s = migrate_to_v2(args.root, progress=not args.quiet)
    print(f"migrated: {s.out}  ({len(s.migrated)} segments rewritten, {len(s.skipped)} already version 2, "
          f"{s.removed} version-1 files removed)")
    return 0
