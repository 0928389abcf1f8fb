"""The estimator contract: how any model (built-in or your own) plugs into ``train`` and ``eval``.

A recipe's ``model: {name: ..., args: {...}}`` (or ``--model package.module:factory`` on the command
line) names a *factory*: any callable (a class or a function) that builds a ``torch.nn.Module``::

    model = factory(task="mesh" | "contact", body_model="smpl" | "smplx", **args)   # args: recipe model.args
    out = model(batch)

``batch`` is a collated batch of the sample schema (``trumans_vision/sample.py``) on the training
device: ``image`` (B, 3, H, W) uint8 RGB at the recipe's ``image_size``, ``K`` (B, 3, 3) of that crop,
``bbox`` (B, 4), ``keypoints2d`` (B, 18, 3), ``meta`` (dict of lists) and the labels (``body``,
``contact``, ``depth``, ...). A model must predict from the inputs, not the labels: the loop cannot
stop it reading them, so this is the user's side of the contract. ``out`` is a dict:

- task ``mesh``: ``out["body"]`` a dict of float tensors in the batch's topology (the recipe's
  ``body_model``), smplx argument names, axis-angle, camera frame: ``global_orient`` (B, 3),
  ``body_pose`` (B, 69) SMPL / (B, 63) SMPL-X, ``betas`` (B, 10). Optional ``out["rotmat"]``
  (B, J, 3, 3) rotation matrices of the same joints (J = 24 / 22), used by the loss instead of
  converting the axis-angles.
- task ``contact``: ``out["contact"]`` (B, V) per-vertex contact probabilities in [0, 1] on the
  recipe's topology (V = 6890 / 10475). Optional ``out["contact_logits"]`` (B, V): the loss then uses
  BCE-with-logits (numerically safer) instead of BCE on the clamped probabilities.

A model may return both; the recipe's ``task`` picks the loss (``trumans_vision.train.losses``) and the
metrics. :func:`check_predictions` checks the output of every step and names the first bad key.
The built-ins (:class:`~trumans_vision.train.models.MeshRegressor`,
:class:`~trumans_vision.train.models.ContactEstimator`) are the reference implementations.

The factory is imported by path: ``package.module:factory`` (the module must be importable in every
process that trains or evaluates: install it or put its folder on ``PYTHONPATH``) or
``path/to/file.py:factory``. ``eval`` rebuilds the model from the checkpoint's recipe the same way.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path

import torch
import torch.nn as nn

from trumans_vision._checks import UsageError, check_choice
from trumans_vision.sample import BODY_SHAPES, NUM_VERTICES

from .recipe import BUILTIN_NAMES

__all__ = ["resolve_class", "build_model", "check_predictions", "BUILTIN_NAMES"]



def _import_module(mod_name: str, what: str):
    if mod_name.endswith(".py"):
        path = Path(mod_name).expanduser()
        if not path.is_file():
            raise UsageError(f"{what}: {path}: no such file")
        name = "trumans_vision_plugin_" + path.stem
        if name in sys.modules and getattr(sys.modules[name], "__file__", None) == str(path.resolve()):
            return sys.modules[name]
        spec = importlib.util.spec_from_file_location(name, path.resolve())
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
        return mod
    try:
        return importlib.import_module(mod_name)
    except ImportError as e:
        raise UsageError(f"{what}: cannot import module {mod_name!r} ({e})") from None


def resolve_class(path: str, what: str = "model"):
    """``"package.module:Name"`` (or ``"file.py:Name"``) -> the object; a one-line error names what was
    not found."""
    mod_name, sep, cls_name = str(path).rpartition(":")
    if not sep or not mod_name or not cls_name or (len(mod_name) == 1 and mod_name.isalpha()):
        raise UsageError(f"{what}: expected an import path 'package.module:Class', got {path!r}")
    obj = _import_module(mod_name, what)
    for part in cls_name.split("."):
        if not hasattr(obj, part):
            raise UsageError(f"{what}: module {mod_name!r} has no {cls_name!r}")
        obj = getattr(obj, part)
    return obj


def build_model(task: str, body_model: str, name: str | None = None, **args) -> nn.Module:
    """The recipe's model: the built-in for ``task`` when ``name`` is None / "builtin", else
    ``factory(task=task, body_model=body_model, **args)`` for the factory at import path ``name``."""
    from trumans_vision.train.models import BUILTIN

    check_choice("task", task, tuple(BUILTIN))
    factory = BUILTIN[task] if name in BUILTIN_NAMES else resolve_class(name)
    if not callable(factory):
        raise UsageError(f"model {name}: not callable (expected a class or function building an nn.Module)")
    try:
        model = factory(task=task, body_model=body_model, **args)
    except TypeError as e:
        raise UsageError(f"model {name or 'builtin'}: cannot be built with task=, body_model= and the recipe's "
                         f"model.args {sorted(args)} ({e})") from None
    if not isinstance(model, nn.Module):
        raise UsageError(f"model {name}: the factory returned {type(model).__name__}, expected a torch.nn.Module")
    return model


def _bad(name: str, key: str, want, got) -> UsageError:
    return UsageError(f"model {name}: out[{key}] expected {want}, got {got}")


def check_predictions(out, task: str, body_model: str, batch_size: int, name: str = "") -> None:
    """Raise a one-line UsageError when ``out`` does not follow the contract for ``task``."""
    name = name or "builtin"
    if not isinstance(out, dict):
        raise UsageError(f"model {name}: forward must return a dict, got {type(out).__name__}")
    if task == "mesh":
        body = out.get("body")
        if not isinstance(body, dict):
            raise _bad(name, "'body'", "a dict of body parameters (mesh task)", type(body).__name__)
        for key in ("global_orient", "body_pose", "betas"):
            shape = (batch_size, *BODY_SHAPES[body_model][key])
            x = body.get(key)
            if not isinstance(x, torch.Tensor):
                raise _bad(name, f"'body'][{key!r}", f"a tensor {shape}", type(x).__name__)
            if tuple(x.shape) != shape or not x.is_floating_point():
                raise _bad(name, f"'body'][{key!r}", f"float {shape} ({body_model})", f"{x.dtype} {tuple(x.shape)}")
    else:
        shape = (batch_size, NUM_VERTICES[body_model])
        for key in ("contact", "contact_logits"):
            x = out.get(key)
            if x is None and key == "contact_logits":
                continue
            if not isinstance(x, torch.Tensor):
                raise _bad(name, f"{key!r}", f"a tensor {shape} of per-vertex probabilities", type(x).__name__)
            if tuple(x.shape) != shape or not x.is_floating_point():
                raise _bad(name, f"{key!r}", f"float {shape} ({body_model})", f"{x.dtype} {tuple(x.shape)}")
