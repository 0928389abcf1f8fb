"""Datasets for a recipe: loaders by name or import path, a fixed-size crop, one topology per batch, and
where augmentation runs.

Mixed batches need one image size and one body topology, so every dataset of a recipe gets the
transform :class:`RecipeTransform`: ``trumans_vision.loaders.transforms.CropAroundBox`` (a crop around
the person box resized to the recipe's ``image_size``, with OpenCV in the worker; K, bbox and keypoints
follow), then a check that the body is in the recipe's ``body_model`` (converting the parameters if a
loader could not). Loaders are asked for the recipe's topology themselves (``body_model=`` in the
recipe's ``args``).

The recipe's ``augment`` (off by default) chooses where augmentation runs: ``where: worker`` jitters the
crop box and applies colour jitter and flips per sample in the DataLoader workers (inside
:class:`RecipeTransform`); ``where: device`` keeps the workers' crop fixed and :class:`BatchAugment`
applies, on the training device and batched with kornia, a further random crop of the batch (scale /
shift jitter inside the fixed crop), colour jitter and flips (K, boxes, keypoints, bodies, contact follow).
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping

import torch

from trumans_vision._checks import DataError, UsageError
from trumans_vision.body import convert_body
from trumans_vision.sample import NUM_VERTICES, validate_sample

__all__ = ["to_body_model", "RecipeTransform", "BatchAugment", "resolve_loader", "make_dataset", "build_datasets",
           "LOADERS"]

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
    """Crop/resize to ``size`` and move the body to ``body_model``; with ``augment`` (a recipe's ``augment``
    whose ``where`` is ``worker``) jittered per sample; then the optional ``then(sample)``."""

    def __init__(self, size: tuple[int, int], body_model: str, task: str = "mesh", scale: float = 1.2,
                 then=None, validate: bool = False, augment: Mapping | None = None, model_path=None):
        from trumans_vision.loaders.transforms import ColorJitter, CropAroundBox, RandomHorizontalFlip

        self.size, self.body_model, self.task, self.scale, self.then = tuple(size), body_model, task, scale, then
        self.validate = validate
        a = augment if augment is not None and augment.get("where") == "worker" else None
        self.crop = CropAroundBox(self.size, scale=scale, scale_jitter=float(a["scale_jitter"]) if a else 0.0,
                                  shift_jitter=float(a["shift_jitter"]) if a else 0.0)
        self.after = []
        if a and any(float(x) for x in a["color_jitter"]):
            self.after.append(ColorJitter(*[float(x) for x in a["color_jitter"]]))
        if a and float(a["hflip"]) > 0:
            self.after.append(RandomHorizontalFlip(float(a["hflip"]), model_path=model_path))

    def __call__(self, sample: dict) -> dict:
        s = self.crop(sample)
        for t in self.after:
            s = t(s)
        s = to_body_model(s, self.body_model, task=self.task)
        if self.then is not None:
            s = self.then(s)
        if self.validate:
            validate_sample(s)
        return s

    def __repr__(self) -> str:
        return f"RecipeTransform(size={self.size}, body_model={self.body_model!r}, scale={self.scale})"


class BatchAugment:
    """A recipe's ``augment`` with ``where: device``, applied to a collated batch on its device (kornia):
    a random re-crop inside the batch's images (side ``1 + u * scale_jitter`` of theirs, shifted by up to
    ``shift_jitter``, resized back), colour jitter, horizontal flips with probability ``hflip``.
    ``BatchAugment.from_recipe(recipe)`` is None when the recipe augments nothing on the device."""

    def __init__(self, augment: Mapping, *, model_path=None):
        self.cfg = dict(augment)
        self.model_path = model_path

    @classmethod
    def from_recipe(cls, recipe: Mapping, *, model_path=None):
        a = recipe.get("augment") or {}
        on = a.get("where") == "device" and (float(a.get("hflip", 0)) > 0 or float(a.get("scale_jitter", 0)) > 0
                                             or float(a.get("shift_jitter", 0)) > 0
                                             or any(float(x) for x in a.get("color_jitter", ())))
        return cls(a, model_path=model_path) if on else None

    def __call__(self, batch: dict) -> dict:
        from trumans_vision.loaders.transforms import RandomHorizontalFlip, color_jitter, crop_box, crop_resize_batch

        a = self.cfg
        img = batch["image"]
        b, h, w = img.shape[0], img.shape[-2], img.shape[-1]
        if float(a["scale_jitter"]) > 0 or float(a["shift_jitter"]) > 0:
            whole = torch.tensor([0.0, 0.0, float(w), float(h)], device=img.device).expand(b, 4)
            s = float(a["scale_jitter"])
            box = crop_box(whole, (h, w), 1.0 - s, s / (1.0 - s) if s else 0.0, float(a["shift_jitter"]))
            batch = crop_resize_batch(batch, box, (h, w))
        if any(float(x) for x in a["color_jitter"]):
            batch = color_jitter(batch, *[float(x) for x in a["color_jitter"]])
        if float(a["hflip"]) > 0:
            batch = RandomHorizontalFlip(float(a["hflip"]), model_path=self.model_path)(batch)
        return batch

    def __repr__(self) -> str:
        return f"BatchAugment({self.cfg})"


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
        transform = RecipeTransform(recipe["image_size"], recipe["body_model"], recipe["task"],
                                    augment=recipe.get("augment"), model_path=model_path)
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
    tf = RecipeTransform(recipe["image_size"], recipe["body_model"], recipe["task"], augment=recipe.get("augment"),
                         model_path=model_path)
    for name in names or recipe["datasets"]:
        if name not in recipe["datasets"]:
            raise UsageError(f"dataset: {name!r} is not in the recipe; known: {', '.join(recipe['datasets'])}")
        out[name] = make_dataset(recipe, name, recipe["datasets"][name], roots=roots, split=split,
                                 model_path=model_path, transform=tf)
        if len(out[name]) == 0:
            raise UsageError(f"dataset {name}: no samples under {dataset_root(recipe, name, roots)}")
    return out
