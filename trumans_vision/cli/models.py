"""Write or summarise the mannequin body models (SMPL-X / SMPL stand-ins in the official file layouts).

``trumans-vision models`` prints the summary of the cached mannequins (generating them on first use);
``trumans-vision models mannequin --out DIR`` writes the six files as ``smplx.create(DIR, ...)`` reads
them (DIR/smplx/SMPLX_{NEUTRAL,MALE,FEMALE}.npz, DIR/smpl/SMPL_{NEUTRAL,MALE,FEMALE}.pkl);
``trumans-vision models correspondence --out DIR`` writes the SMPL <-> SMPL-X vertex maps.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="models_command", metavar="SUBCOMMAND")
    m = sub.add_parser("mannequin", help="write the mannequin model files to a folder",
                       description="Write the six mannequin model files under --out and print their summary.")
    m.add_argument("--out", required=True, type=Path, help="output folder (smplx/ and smpl/ are created in it)")
    c = sub.add_parser("correspondence", help="write the SMPL <-> SMPL-X vertex correspondences",
                       description="Write smpl2smplx.npz and smplx2smpl.npz (sparse vertex maps) for the body "
                                   "models in --model-path (default: $TRUMANS_VISION_BODY_MODELS, else the "
                                   "mannequins).")
    c.add_argument("--out", required=True, type=Path, help="output folder")
    c.add_argument("--model-path", type=Path, default=None, help="body-model folder (smplx.create layout)")


def summary_lines(root: Path) -> list[str]:
    """One line per model file under ``root``: model, gender, vertex/face/joint counts, size, path."""
    import numpy as np

    from ..body.mannequin import GENDERS, model_filename
    from ..io import safe_load_pickle

    lines = [f"{'model':<6} {'gender':<8} {'vertices':>8} {'faces':>6} {'joints':>6} {'MiB':>6}  file"]
    for model_type in ("smplx", "smpl"):
        for gender in GENDERS:
            path = root / model_type / model_filename(model_type, gender)
            if not path.is_file():
                raise FileNotFoundError(f"{path}: mannequin file not found")
            if path.suffix == ".npz":
                with np.load(path) as z:
                    nv, nf, nj = len(z["v_template"]), len(z["f"]), z["J_regressor"].shape[0]
            else:
                d = safe_load_pickle(path, encoding="latin1")
                nv, nf, nj = len(d["v_template"]), len(d["f"]), d["J_regressor"].shape[0]
            size = path.stat().st_size / 2 ** 20
            lines.append(f"{model_type:<6} {gender:<8} {nv:>8} {nf:>6} {nj:>6} {size:>6.1f}  {path}")
    return lines


def run(args: argparse.Namespace) -> int:
    """Print the summary (and write the files for ``mannequin``); exit 0."""
    from ..body.mannequin import mannequin_dir, write_mannequins

    if getattr(args, "models_command", None) == "correspondence":
        from ..contact.transfer import write_correspondences

        for name, path in write_correspondences(args.out, args.model_path).items():
            print(f"wrote {name}: {path}")
        return 0
    if getattr(args, "models_command", None) == "mannequin":
        out = Path(args.out)
        if out.exists() and not out.is_dir():
            raise NotADirectoryError(f"{out}: --out must be a folder")
        write_mannequins(out)
        root = out
        print(f"wrote mannequin body models (generated stand-ins, not the licensed SMPL/SMPL-X) to {out}")
    else:
        root = mannequin_dir()
        print(f"cached mannequin body models (generated stand-ins, not the licensed SMPL/SMPL-X) in {root}")
    for line in summary_lines(root):
        print(line)
    return 0
