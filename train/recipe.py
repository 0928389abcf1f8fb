"""Training recipes: YAML files plus ``--set key=value`` overrides, and dataset roots.

A recipe (see ``train/recipes/*.yaml``) names the task, the topology, the datasets with their loaders,
the mixing ratios, the model (``model: {name: package.module:factory, args: {...}}``, or the import path
alone; see :mod:`trumans_vision.train.contract`) and the optimisation
(:mod:`trumans_vision.train.schedule`).
Keys are dotted paths for overrides:
``--set train.steps=200 --set datasets.3dpw.root=/data/3DPW --set ratios=3dpw:1,trumans:1``.

Every key and value is checked against the schema (:mod:`trumans_vision.train.recipe_schema`): an
unknown ``--set`` key is a one-line error naming the nearest valid key, before anything is set. Ratios
are positive integers and ``train.batch_size`` a multiple of their sum (exact counts in every batch).

A dataset's root comes from, in order: ``--root NAME=PATH`` on the command line, the recipe (including
``--set datasets.NAME.root=...``), then the environment variable ``TRUMANS_VISION_<NAME>_ROOT``
(``NAME`` upper-cased, other characters as ``_``: ``TRUMANS_VISION_3DPW_ROOT``). A run writes the
absolute roots it read into its saved recipe (:func:`trumans_vision.train.loop.with_roots`), so a
resumed run and ``eval`` find them there.
"""

from __future__ import annotations

import copy
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

import yaml

from trumans_vision._checks import DataError, UsageError

__all__ = ["load_recipe", "apply_overrides", "recipe_dir", "list_recipes", "dataset_root", "env_var",
           "DEFAULTS", "DEFAULT_SCHEDULE", "BUILTIN_NAMES", "validate_recipe"]

# the learning-rate schedule a recipe gets when it names none (train/schedule.py reads it)
DEFAULT_SCHEDULE = {"name": "constant", "warmup_steps": 0, "min_lr_ratio": 0.0, "milestones": [], "gamma": 0.1}
# ``model.name`` values that mean the built-in reference model of the task (train/contract.py)
BUILTIN_NAMES = (None, "", "builtin")

DEFAULTS: dict = {
    "name": "",
    "title": "",
    "task": "mesh",
    "body_model": "smpl",
    "image_size": 224,
    "datasets": {},
    "ratios": "",
    "epoch_of": None,
    "model": {"name": "builtin", "args": {"backbone": "resnet18", "backbone_weights": None}},
    "train": {"steps": 1000, "batch_size": 32, "optimizer": "adamw", "lr": 1e-4, "weight_decay": 1e-4,
              "momentum": 0.9, "betas": None, "seed": 0, "num_workers": None, "amp": True, "amp_dtype": "bfloat16",
              "log_every": 10, "ckpt_every": 500, "grad_clip": 0.0,
              "schedule": copy.deepcopy(DEFAULT_SCHEDULE)},
    "loss": {"rot": 1.0, "betas": 0.01, "joints3d": 5.0, "contact": 1.0, "contact_pos_weight": 1.0},
    # augmentation (train.data): off by default; ``where`` runs it per sample in the DataLoader workers or
    # batched on the training device (kornia) after the workers' fixed crop
    "augment": {"where": "device", "hflip": 0.0, "color_jitter": [0.0, 0.0, 0.0, 0.0], "scale_jitter": 0.0,
                "shift_jitter": 0.0},
    "eval": {"dataset": None, "split": "test", "protocol": None, "batch_size": 32, "geodesic": "edges"},
}


def recipe_dir() -> Path:
    """The folder of the shipped recipes."""
    return Path(__file__).resolve().parent / "recipes"


def list_recipes() -> list[str]:
    return sorted(p.stem for p in recipe_dir().glob("*.yaml"))


def _merge(base: dict, over: Mapping) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def apply_overrides(recipe: dict, overrides: Sequence[str]) -> dict:
    """``["train.steps=20", "datasets.3dpw.root=/x"]`` -> a new recipe; values parse as YAML scalars.

    Each key must be one of the recipe schema (:mod:`trumans_vision.train.recipe_schema`): an unknown
    key is a one-line UsageError naming it and the nearest valid key, before anything is set."""
    from trumans_vision.train.recipe_schema import check_key

    out = copy.deepcopy(recipe)
    for item in overrides or ():
        key, sep, value = str(item).partition("=")
        if not sep or not key.strip():
            raise UsageError(f"--set: expected key=value, got {item!r}")
        key = key.strip()
        names = list(out.get("datasets") or ()) if isinstance(out.get("datasets"), Mapping) else []
        check_key(key, names, lead=f"--set {item}: ")
        parts = key.split(".")
        node = out
        for p in parts[:-1]:
            if not isinstance(node.get(p), dict):
                if p in node and node[p] is not None:
                    raise UsageError(f"--set {key}: {p!r} is not a section")
                node[p] = {}
            node = node[p]
        try:
            node[parts[-1]] = yaml.safe_load(value) if value.strip() else None
        except yaml.YAMLError:
            node[parts[-1]] = value
    return out


def _fill_defaults(r: dict, defaults: Mapping) -> None:
    """Keys of ``defaults`` missing from ``r`` (a section replaced whole by ``--set train={...}``), in place."""
    for k, v in defaults.items():
        if k not in r:
            r[k] = copy.deepcopy(v)
        elif isinstance(v, Mapping) and isinstance(r[k], dict):
            _fill_defaults(r[k], v)


def validate_recipe(r: dict) -> dict:
    """Check the recipe's keys and values against the schema (:mod:`trumans_vision.train.recipe_schema`),
    then the datasets, the ratios (positive integers, one per dataset) and the batch size against them
    (a multiple of the ratios' sum: exact counts in every batch); returns it. Errors are one line
    naming the key."""
    from trumans_vision.train.mixing import exact_counts, parse_ratios
    from trumans_vision.train.recipe_schema import check_values

    if isinstance(r.get("model"), str):  # model: package.module:factory
        r["model"] = {"name": r["model"], "args": {}}
    if not isinstance(r.get("model"), dict):
        raise UsageError(f"recipe model: expected 'package.module:factory' or {{name: ..., args: {{...}}}}, "
                         f"got {r.get('model')!r}")
    for section in ("train", "loss", "eval", "augment"):
        if isinstance(r.get(section), dict):
            _fill_defaults(r[section], DEFAULTS[section])
    check_values(r)
    if not r["datasets"]:
        raise UsageError("recipe datasets: expected at least one dataset")
    for name, d in r["datasets"].items():
        if not d.get("loader"):
            raise UsageError(f"recipe datasets.{name}: expected a mapping with a 'loader'")
    if not r["ratios"]:
        r["ratios"] = ",".join(f"{n}:1" for n in r["datasets"])
    weights = parse_ratios(str(r["ratios"]) if not isinstance(r["ratios"], dict) else r["ratios"], r["datasets"])
    for n, w in weights.items():
        if not float(w).is_integer():
            raise UsageError(f"recipe ratios: weight of {n!r} must be a positive integer, got {w:g}")
    missing = [n for n in r["datasets"] if n not in weights]
    if missing:
        raise UsageError(f"ratios: no weight for dataset {missing[0]!r} (recipe datasets: {', '.join(r['datasets'])})")
    exact_counts({n: weights[n] for n in r["datasets"]}, r["train"]["batch_size"], what="recipe train.batch_size")
    if r.get("epoch_of") is not None and r["epoch_of"] not in r["datasets"]:
        raise UsageError(f"recipe epoch_of: unknown dataset {r['epoch_of']!r}; known: {', '.join(r['datasets'])}")
    return r


def load_recipe(recipe: str | Path | Mapping, overrides: Sequence[str] = ()) -> dict:
    """A recipe by shipped name (``mesh_3dpw_trumans_2to1``), YAML path or mapping, merged over
    :data:`DEFAULTS`, with ``overrides`` applied and validated."""
    if isinstance(recipe, Mapping):
        data, name = dict(recipe), str(recipe.get("name", ""))
    else:
        p = Path(recipe)
        if not p.is_file():
            shipped = recipe_dir() / f"{recipe}.yaml"
            if not shipped.is_file():
                raise FileNotFoundError(f"{recipe}: recipe not found (a YAML file or one of: "
                                        f"{', '.join(list_recipes())})")
            p = shipped
        with open(p, encoding="utf-8") as f:
            data = yaml.safe_load(f) or {}
        if not isinstance(data, dict):
            raise DataError(f"{p}: expected a YAML mapping")
        name = p.stem
    r = _merge(DEFAULTS, data)
    m = data.get("model")
    if isinstance(m, Mapping) and m.get("name") not in BUILTIN_NAMES:  # not the built-ins' args
        r["model"] = {"name": m["name"], "args": copy.deepcopy(dict(m.get("args") or {}))}
    r["name"] = r.get("name") or name
    r = apply_overrides(r, overrides)
    return validate_recipe(r)


def env_var(name: str) -> str:
    """``TRUMANS_VISION_<NAME>_ROOT`` for dataset ``name``."""
    return "TRUMANS_VISION_" + re.sub(r"[^A-Za-z0-9]", "_", name).upper() + "_ROOT"


def dataset_root(recipe: dict, name: str, cli_roots: Mapping[str, str] | None = None) -> Path:
    """The root folder of dataset ``name`` (command line > recipe > environment); one-line error if none."""
    root = (cli_roots or {}).get(name) or recipe["datasets"].get(name, {}).get("root") or os.environ.get(env_var(name))
    if not root:
        raise UsageError(f"dataset {name}: no root folder (use --root {name}=PATH, --set datasets.{name}.root=PATH "
                         f"or ${env_var(name)})")
    return Path(root).expanduser()
