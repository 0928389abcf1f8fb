"""The recipe schema: every key a recipe may hold, with its type and range, checked in one place.

:func:`check_key` is what ``--set KEY=VALUE`` goes through before anything is set: an unknown key is a
one-line :class:`~trumans_vision._checks.UsageError` naming it and the nearest valid key
(``--set train.stepz=3: unknown key 'train.stepz'; did you mean 'train.steps'?``).
:func:`check_values` walks a whole recipe (file keys and overrides alike): unknown keys as above, then
each value against its type and range (``recipe train.steps: expected an integer > 0, got 0``),
normalising YAML's spellings (``1e-3`` read as a string, ``image_size: 224`` -> ``[224, 224]``).

Free-form parts: the names under ``datasets`` (each entry: ``loader``, ``split``, ``root``, ``args``),
``datasets.<name>.args`` (the loader's keyword arguments, checked against the loader's signature when
the datasets are built: :func:`trumans_vision.train.data.make_dataset`) and ``model.args`` (the model
factory's). Ratios, ``epoch_of`` and the batch size against the ratios are checked by
:func:`trumans_vision.train.recipe.validate_recipe`, which needs the datasets.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Callable, Mapping

from trumans_vision._checks import UsageError, check_choice

__all__ = ["SCHEMA", "FREE", "check_key", "check_values", "valid_keys"]

FREE = "free-form mapping"  # a section whose keys are not checked here


def _int(lo: int | None = None, hi: int | None = None):
    def check(key, v):
        if not isinstance(v, int) or isinstance(v, bool) or (lo is not None and v < lo) or (hi is not None and v > hi):
            rng = f" >= {lo}" if lo is not None and lo != 1 else " > 0" if lo == 1 else ""
            raise UsageError(f"recipe {key}: expected an integer{rng}, got {v!r}")
        return v
    return check


def _number(lo: float = 0.0, hi: float | None = None, *, open_lo: bool = False):
    def check(key, v):
        if isinstance(v, str):  # YAML 1.1 reads 1e-3 (no dot) as a string
            try:
                v = float(v)
            except ValueError:
                pass
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
        ok = ok and (v > lo if open_lo else v >= lo) and (hi is None or v <= hi)
        if not ok:
            rng = f"> {lo:g}" if open_lo else f">= {lo:g}"
            rng = f"in [{lo:g}, {hi:g}]" if hi is not None else rng
            raise UsageError(f"recipe {key}: expected a number {rng}, got {v!r}")
        return v
    return check


def _bool(key, v):
    if not isinstance(v, bool):
        raise UsageError(f"recipe {key}: expected true or false, got {v!r}")
    return v


def _str(optional: bool = False):
    def check(key, v):
        if (v is None and optional) or isinstance(v, str):
            return v
        raise UsageError(f"recipe {key}: expected {'a name or null' if optional else 'a string'}, got {v!r}")
    return check


def _choice(*choices, optional: bool = False):
    def check(key, v):
        if v is None and optional:
            return v
        check_choice(f"recipe {key}", v, choices)
        return v
    return check


def _lazy_choice(load: Callable[[], tuple], optional: bool = False):
    def check(key, v):
        return _choice(*load(), optional=optional)(key, v)
    return check


def _workers(key, v):
    if v is None or v == "auto":
        return None
    return _int(0)(key, v)


def _image_size(key, v):
    if isinstance(v, int) and not isinstance(v, bool) and v > 0:
        return [v, v]
    if isinstance(v, list) and len(v) == 2 and all(isinstance(x, int) and not isinstance(x, bool) and x > 0
                                                    for x in v):
        return list(v)
    raise UsageError(f"recipe {key}: expected a size > 0 or [H, W], got {v!r}")


def _ratios(key, v):
    if isinstance(v, (str, Mapping)):
        return v
    raise UsageError(f"recipe {key}: expected 'name:weight,...' (e.g. '3dpw:2,trumans:1') or a mapping, got {v!r}")


def _milestones(key, v):
    v = [] if v is None else v
    if not isinstance(v, list) or any(not isinstance(m, int) or isinstance(m, bool) or m <= 0 for m in v) \
            or v != sorted(v):
        raise UsageError(f"recipe {key}: expected increasing positive step numbers, got {v!r}")
    return v


def _betas(key, v):
    if v is None:
        return v
    if isinstance(v, list) and len(v) == 2:
        return [_number(0.0, 1.0)(f"{key}[{i}]", b) for i, b in enumerate(v)]
    raise UsageError(f"recipe {key}: expected [beta1, beta2] or null, got {v!r}")


def _mapping_or_none(key, v):
    if v is None:
        return {}
    if not isinstance(v, Mapping):
        raise UsageError(f"recipe {key}: expected a mapping, got {v!r}")
    return v


def _schedules():
    from trumans_vision.train.schedule import SCHEDULES

    return SCHEDULES


def _optimizers():
    from trumans_vision.train.schedule import OPTIMIZERS

    return OPTIMIZERS


def _geodesics():
    from trumans_vision.train.eval import GEODESIC_CHOICES

    return GEODESIC_CHOICES


def _protocols():
    from trumans_vision.train.eval import PROTOCOL_TASK

    return tuple(PROTOCOL_TASK)


def _color_jitter(key, v):
    if not isinstance(v, list) or len(v) != 4:
        raise UsageError(f"recipe {key}: expected [brightness, contrast, saturation, hue], got {v!r}")
    return [_number(0.0, 0.5 if i == 3 else None)(f"{key}[{i}]", x) for i, x in enumerate(v)]


DATASET_ENTRY = {"loader": _str(), "split": _str(optional=True), "root": _str(optional=True), "args": FREE}

SCHEMA: dict = {
    "name": _str(),
    "title": _str(),
    "task": _choice("mesh", "contact"),
    "body_model": _choice("smpl", "smplx"),
    "image_size": _image_size,
    "datasets": {"*": DATASET_ENTRY},
    "ratios": _ratios,
    "epoch_of": _str(optional=True),
    "model": {"name": _str(optional=True), "args": FREE},
    "train": {
        "steps": _int(1), "batch_size": _int(1), "optimizer": _lazy_choice(_optimizers),
        "lr": _number(), "weight_decay": _number(), "momentum": _number(), "betas": _betas, "seed": _int(),
        "num_workers": _workers, "amp": _bool, "amp_dtype": _choice("bfloat16", "float16"),
        "log_every": _int(1), "ckpt_every": _int(0), "grad_clip": _number(),
        "schedule": {"name": _lazy_choice(_schedules), "warmup_steps": _int(0), "min_lr_ratio": _number(0.0, 1.0),
                     "milestones": _milestones, "gamma": _number(open_lo=True)},
    },
    "loss": {k: _number() for k in ("rot", "betas", "joints3d", "contact", "contact_pos_weight")},
    "eval": {"dataset": _str(optional=True), "split": _str(), "protocol": _lazy_choice(_protocols, optional=True),
             "batch_size": _int(1), "geodesic": _lazy_choice(_geodesics)},
    # where augmentation runs (train.data: RecipeTransform in the workers, BatchAugment on the device)
    "augment": {"where": _choice("worker", "device"), "hflip": _number(0.0, 1.0), "color_jitter": _color_jitter,
                "scale_jitter": _number(0.0, 0.9), "shift_jitter": _number()},
}


def valid_keys(datasets=(), schema: dict = SCHEMA, prefix: str = "") -> list[str]:
    """Every dotted key of the schema, with ``datasets.*`` expanded to the names in ``datasets``."""
    out = []
    for k, sub in schema.items():
        names = list(datasets) if k == "*" else [k]
        for name in names:
            key = f"{prefix}{name}"
            out.append(key)
            if isinstance(sub, dict):
                out += valid_keys(datasets, sub, key + ".")
    return out


def _unknown(key: str, datasets, lead: str) -> UsageError:
    keys = valid_keys(datasets)
    parent, _, leaf = key.rpartition(".")
    siblings = [k.rpartition(".")[2] for k in keys if k.rpartition(".")[0] == parent]
    if siblings and (not parent or parent in keys):  # a wrong last part: the nearest sibling
        near = [f"{parent}.{n}" if parent else n for n in difflib.get_close_matches(leaf, siblings, n=1, cutoff=0.6)]
    else:  # a wrong section: the nearest key as a whole
        near = difflib.get_close_matches(key, [k for k in keys if k.count(".") == key.count(".")], n=1, cutoff=0.6)
    if near:
        return UsageError(f"{lead}unknown key {key!r}; did you mean {near[0]!r}?")
    where = f"{parent} keys" if parent else "top-level keys"
    return UsageError(f"{lead}unknown key {key!r}; valid {where}: {', '.join(siblings)}")


def _node(parts: list[str], datasets):
    """The schema node of a dotted key (a dict, a checker or FREE); None when unknown."""
    node: object = SCHEMA
    for i, p in enumerate(parts):
        if node is FREE:
            return FREE
        if not isinstance(node, dict):
            return None
        if "*" in node and p not in node:
            if p not in datasets and not (len(parts) == i + 1 or parts[i + 1:] == ["loader"]):
                return None  # an unknown dataset name (a new one may be added whole or by its loader)
            node = node["*"]
        elif p in node:
            node = node[p]
        else:
            return None
    return node


def check_key(key: str, datasets=(), lead: str = "") -> None:
    """UsageError (naming ``key`` and the nearest valid key) unless ``key`` is a key of the schema;
    ``datasets``: the recipe's dataset names."""
    parts = key.split(".")
    if _node(parts, datasets) is None:
        raise _unknown(key, datasets, lead)


def check_values(r: dict, datasets=None, schema: dict = SCHEMA, prefix: str = "") -> None:
    """Check (and normalise in place) every key and value of the recipe mapping ``r`` against ``schema``."""
    if datasets is None:
        datasets = tuple(r.get("datasets") or ()) if isinstance(r.get("datasets"), Mapping) else ()
    for k in list(r):
        key = f"{prefix}{k}"
        sub = schema.get(k, schema.get("*"))
        if sub is None:
            raise _unknown(key, datasets, "recipe: ")
        v = r[k]
        if sub is FREE:
            r[k] = _mapping_or_none(key, v)
        elif isinstance(sub, dict):
            if not isinstance(v, Mapping):
                raise UsageError(f"recipe {key}: expected a mapping, got {v!r}")
            check_values(v, datasets, sub, key + ".")
        else:
            r[k] = sub(key, v)
