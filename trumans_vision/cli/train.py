"""Train a mesh or contact estimator from a recipe, mixing datasets at exact ratios.

Examples::

    trumans-vision train mesh_3dpw_trumans_2to1 --root 3dpw=/data/3DPW --root trumans=/data/rendered --out runs/m21
    trumans-vision train mesh_3dpw_trumans_2to1 --out runs/m21 --resume --set train.steps=60000
    trumans-vision train mesh_3dpw_trumans_2to1 --model my_pkg.estimators:make_model --set model.args.width=64
    torchrun --nproc_per_node 4 -m trumans_vision train contact_damon_trumans_1to1 --set train.batch_size=16

Shipped recipes: mesh_3dpw, mesh_3dpw_trumans_{2to1,1to1}, contact_rich, contact_rich_trumans_{2to1,1to1},
contact_damon, contact_damon_trumans_{2to1,1to1}. Dataset roots: --root NAME=PATH, the recipe, or
$TRUMANS_VISION_<NAME>_ROOT; the run saves the roots it read (and its body model), so --resume needs
neither: it continues the run in --out with the recipe saved in its checkpoint (plus this command's
--set overrides); a --root given on resume replaces the saved one, with a line saying so. Recipe keys
are checked: an unknown --set key, a wrong type or range, or a batch size that the ratios do not
divide exactly is a one-line error before anything starts. --model swaps in your own estimator (any factory following
trumans_vision.train.contract; its model.args start empty, add them with --set model.args.KEY=VALUE).
"""

from __future__ import annotations

import argparse

from trumans_vision._checks import UsageError


def _roots(items) -> dict:
    out = {}
    for item in items or ():
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            raise UsageError(f"--root: expected NAME=PATH, got {item!r}")
        out[name] = path
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recipe", help="a shipped recipe name or a YAML file")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a recipe value (dotted key, YAML value), e.g. train.steps=200")
    parser.add_argument("--root", action="append", default=[], metavar="NAME=PATH",
                        help="root folder of a recipe dataset (repeatable)")
    parser.add_argument("--out", default=None, help="output folder (default runs/<recipe name>)")
    parser.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt")
    parser.add_argument("--model", default=None, metavar="PACKAGE.MODULE:FACTORY",
                        help="your estimator: a factory(task=, body_model=, **model.args) -> nn.Module following "
                             "trumans_vision.train.contract (or FILE.py:FACTORY); default: the recipe's model")
    parser.add_argument("--backbone-weights", default=None, metavar="PATH",
                        help="torchvision-layout state dict for the backbone (nothing is downloaded)")
    parser.add_argument("--model-path", default=None,
                        help="SMPL/SMPL-X model file or folder for the loaders and the loss (default "
                             "$TRUMANS_VISION_BODY_MODELS, else the mannequins)")
    parser.add_argument("--stop-at", type=int, default=None, metavar="STEP",
                        help="stop with a checkpoint after this step, keeping the schedule")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def recipe_overrides(args: argparse.Namespace) -> list[str]:
    """The ``--set`` list this command applies to the recipe (``--model`` and ``--backbone-weights`` first)."""
    overrides = ([f"model.name={args.model}", "model.args={}"] if args.model else []) + list(args.overrides)
    if args.backbone_weights:
        overrides.append(f"model.args.backbone_weights={args.backbone_weights}")
    return overrides


def run(args: argparse.Namespace) -> int:
    import json
    import sys
    from pathlib import Path

    from trumans_vision.train.loop import load_checkpoint, train
    from trumans_vision.train.recipe import load_recipe

    overrides = recipe_overrides(args)
    recipe = load_recipe(args.recipe, overrides)
    out = Path(args.out or Path("runs") / recipe["name"])
    roots = _roots(args.root)
    if args.resume and (out / "checkpoint.pt").is_file():
        # the run's own recipe (with the roots it read), plus this command's --set (e.g. train.steps=...)
        saved = load_checkpoint(out / "checkpoint.pt")["recipe"]
        recipe = load_recipe(saved, overrides)
        for name, path in roots.items():
            old = (saved["datasets"].get(name) or {}).get("root")
            if old and Path(path).expanduser().resolve() != Path(old):
                print(f"train: --root {name}={path} replaces the run's {name} root {old}", file=sys.stderr)
    summary = train(recipe, out, resume=args.resume, roots=roots, stop_at=args.stop_at,
                    progress=not args.no_progress, model_path=args.model_path)
    if summary["rank"] == 0:
        print(json.dumps(summary))
    return 0
