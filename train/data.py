"""Datasets for a recipe: loaders by name or import path, a fixed-size crop, one topology per batch.

Mixed batches need one image size and one body topology, so every dataset of a recipe gets the
transform :class:`RecipeTransform`: ``trumans_vision.loaders.transforms.CropAroundBox`` (a crop around
the person box resized to the recipe's ``image_size``; K, bbox and keypoints follow), then a check
that the body is in the recipe's ``body_model`` (converting the parameters if a loader could not).
Loaders are asked for the recipe's topology themselves (``body_model=`` in the recipe's ``args``).
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping

import torch

from trumans_vision._checks import DataError, UsageError
from trumans_vision.body import convert_body
from trumans_vision.sample import NUM_VERTICES, validate_sample

__all__ = ["to_body_model", "RecipeTransform", "resolve_loader", "make_dataset", "build_datasets", "LOADERS"]

LOADERS = ("PW3D", "RICH", "DAMON", "TrumansFrames")


def to_body_model(sample: dict, body_model: str, *, task: str = "mesh") -> dict:
    """Express the sample's body in ``body_model`` with :func:`trumans_vision.body.convert_body` (the 21
    shared body joints copied, the other blocks zero, betas copied, ``transl`` keeping the rest pelvis in
    place: an approximation, the two models' shape spaces differ).

    Contact cannot change topology here: a contact recipe raises (ask the loader for labels on the
    recipe's topology); a mesh recipe drops the label.
    """
    body = sample["body"]
    src = body["body_model"]
    if src == body_model:
        return sample
    out = dict(sample)
    out["body"] = convert_body(body, src, body_model)
    if bool(sample["has_contact"]) and task == "contact":
        m = sample["meta"]
        raise DataError(f"{m['dataset']} {m['sequence']} frame {m['frame']}: contact is on {src} "
                        f"({NUM_VERTICES[src]} vertices), the recipe needs {body_model}: ask its loader for "
                        f"{body_model} labels")
    out["contact"] = torch.zeros(NUM_VERTICES[body_model])
    out["has_contact"] = torch.tensor(False)
    out["contact_valid"] = torch.tensor(False)
    return out


class RecipeTransform:
    """Crop/resize to ``size`` and move the body to ``body_model``; then the optional ``then(sample)``."""

    def __init__(self, size: tuple[int, int], body_model: str, task: str = "mesh", scale: float = 1.2,
                 then=None, validate: bool = False):
        from trumans_vision.loaders.transforms import CropAroundBox

        self.size, self.body_model, self.task, self.scale, self.then = tuple(size), body_model, task, scale, then
        self.validate = validate
        self.crop = CropAroundBox(self.size, scale=scale)

    def __call__(self, sample: dict) -> dict:
        s = to_body_model(self.crop(sample), self.body_model, task=self.task)
        if self.then is not None:
            s = self.then(s)
        if self.validate:
            validate_sample(s)
        return s

    def __repr__(self) -> str:
        return f"RecipeTransform(size={self.size}, body_model={self.body_model!r}, scale={self.scale})"


def resolve_loader(name: str):
    """``"PW3D"`` / ``"RICH"`` / ``"DAMON"`` / ``"TrumansFrames"`` from trumans_vision.loaders, or an import
    path ``package.module:Class`` for your own dataset (it must emit the sample schema)."""
    if ":" in name:
        from trumans_vision.train.models import resolve_class

        return resolve_class(name, "loader")
    if name not in LOADERS:
        raise UsageError(f"loader: expected one of {', '.join(LOADERS)} or 'package.module:Class', got {name!r}")
    loaders = importlib.import_module("trumans_vision.loaders")
    try:
        return getattr(loaders, name)
    except (AttributeError, ImportError) as e:
        raise UsageError(f"loader {name}: not available from trumans_vision.loaders ({e})") from None


def make_dataset(recipe: dict, name: str, spec: Mapping, *, roots: Mapping[str, str] | None = None,
                 split: str | None = None, model_path=None, transform=None):
    """One dataset of ``recipe`` from its entry ``spec`` (see :func:`build_datasets`), with ``transform``
    (default: the recipe's :class:`RecipeTransform`)."""
    from trumans_vision.train.recipe import dataset_root

    kwargs = dict(spec.get("args") or {})
    sp = split if split is not None else spec.get("split")
    if sp is not None:
        kwargs["split"] = sp
    if transform is None:
        transform = RecipeTransform(recipe["image_size"], recipe["body_model"], recipe["task"])
    cls = resolve_loader(spec["loader"])
    takes = _check_args(cls, spec.get("args") or {}, f"recipe datasets.{name}.args")
    if model_path is not None and (takes is None or "model_path" in takes):  # loaders that pose bodies
        kwargs.setdefault("model_path", str(model_path))
    return cls(dataset_root(recipe, name, roots), transform=transform, **kwargs)


def _check_args(cls, args: Mapping, where: str) -> list[str] | None:
    """UsageError naming an argument the loader ``cls`` does not take, and its nearest parameter;
    returns the names it takes (None: any, ``**kwargs``)."""
    import difflib
    import inspect

    try:
        params = inspect.signature(cls).parameters
    except (TypeError, ValueError):  # pragma: no cover (no signature to read)
        return None
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return None
    names = [n for n, p in params.items() if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
    for k in args:
        if k not in names:
            near = difflib.get_close_matches(k, names, n=1, cutoff=0.6)
            hint = f"did you mean {near[0]!r}?" if near else f"it takes: {', '.join(names[1:])}"
            raise UsageError(f"{where}.{k}: {getattr(cls, '__name__', cls)} takes no argument {k!r}; {hint}")
    return names


def build_datasets(recipe: dict, *, split: str | None = None, names=None,
                   roots: Mapping[str, str] | None = None, model_path=None) -> dict:
    """name -> dataset for the recipe's datasets (or ``names``), each with :class:`RecipeTransform`.

    Each entry: ``loader`` (name or import path), optional ``root``, ``split`` (passed as ``split=``
    when not null; ``split`` here overrides it) and ``args`` (extra keyword arguments, checked against
    the loader's signature). ``model_path`` (body-model file or folder) is passed to every loader that
    takes one and whose ``args`` do not name one.
    """
    from trumans_vision.train.recipe import dataset_root

    out = {}
    tf = RecipeTransform(recipe["image_size"], recipe["body_model"], recipe["task"])
    for name in names or recipe["datasets"]:
        if name not in recipe["datasets"]:
            raise UsageError(f"dataset: {name!r} is not in the recipe; known: {', '.join(recipe['datasets'])}")
        out[name] = make_dataset(recipe, name, recipe["datasets"][name], roots=roots, split=split,
                                 model_path=model_path, transform=tf)
        if len(out[name]) == 0:
            raise UsageError(f"dataset {name}: no samples under {dataset_root(recipe, name, roots)}")
    return out
