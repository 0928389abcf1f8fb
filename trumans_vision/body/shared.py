"""The one cached body model per process, and the rest pelvis computed from it.

Loaders, transforms, camera recovery and the synthetic generators only *pose* a body model; building
one costs ~0.2 s and ~65 MB (SMPL-X posedirs), so they share :func:`shared_body_model`: one
:class:`~trumans_vision.body.BodyModel` per (model type, gender, model path, ``$TRUMANS_VISION_BODY_MODELS``,
device, ``flat_hand_mean``, ``num_betas``), built on first use in each process. DataLoader workers
build their own on first use; nothing is created at import or in a Dataset's ``__init__``, so nothing is
pickled to workers.

**The rule: a shared model is read-only.** Its callers must not move or cast it (``.to()``, ``.cuda()``,
``.double()``; ask ``shared_body_model(..., device=...)`` for another device), switch gradients on
(``requires_grad_()``) or write its buffers: every other caller in the process would see the change.
Moving, casting and ``requires_grad_(True)`` raise :class:`~trumans_vision._checks.UsageError`; a
caller that needs a model of its own (to train, fit or move it) builds ``BodyModel(...)`` or takes
``copy.deepcopy(shared_body_model(...))``, which is not shared.

Example::

    bm = shared_body_model("smplx", "male")              # the same object on every call
    rest_pelvis("smplx", "male")                         # (3,) float64 m, zero betas
    rest_pelvis("smpl", ["male", "female"], torch.zeros(2, 10))   # (2, 3) tensor, the betas' dtype/device
"""

from __future__ import annotations

import functools
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from .._checks import UsageError, check_choice, check_shape
from .model import ENV_VAR, BodyModel, mark_shared

__all__ = ["shared_body_model", "rest_pelvis"]

_TOPOLOGIES = ("smplx", "smpl")


def _device_key(device) -> str:
    d = torch.device(device)
    if d.type == "cuda" and d.index is None:  # "cuda" and "cuda:0" are one model
        d = torch.device("cuda", torch.cuda.current_device())
    return str(d)


def shared_body_model(model_type: str = "smplx", gender: str = "neutral", model_path: str | Path | None = None,
                      device: str | torch.device = "cpu", *, flat_hand_mean: bool = True,
                      num_betas: int = 10) -> BodyModel:
    """The process's shared, read-only :class:`BodyModel` for these arguments (see the module docstring).

    Arguments as :class:`BodyModel`'s. The model file is resolved as ``BodyModel`` resolves it (explicit
    ``model_path``, then the environment variable, then the mannequins); the cache key holds the
    variable's value, so changing it gives the model it names. ``flat_hand_mean`` only matters for smplx.
    """
    check_choice("model_type", model_type, _TOPOLOGIES)
    path = None if model_path is None else os.fspath(model_path)
    flat = True if model_type == "smpl" else bool(flat_hand_mean)
    return _build(model_type, gender, path, os.environ.get(ENV_VAR) or None, _device_key(device), flat,
                  int(num_betas))


@functools.lru_cache(maxsize=16)
def _build(model_type: str, gender: str, model_path: str | None, env: str | None, device: str,
           flat_hand_mean: bool, num_betas: int) -> BodyModel:
    del env  # part of the key only: BodyModel reads the variable itself
    return mark_shared(BodyModel(model_type, gender=gender, model_path=model_path, device=device,
                                 flat_hand_mean=flat_hand_mean, num_betas=num_betas))


def rest_pelvis(model_type: str, gender: str | Sequence[str] = "neutral", betas=None,
                model_path: str | Path | None = None):
    """Rest-pose pelvis J0 (the point ``global_orient`` rotates about), metres, body frame.

    * ``betas`` None / numpy / list (10,) (None: zeros; extra entries ignored), ``gender`` a str:
      (3,) float64 numpy (computed in float32 on the CPU, cached per betas).
    * ``betas`` a (B, num_betas) torch tensor, ``gender`` a str or B strs (one per row): (B, 3) tensor of
      the betas' dtype on their device (posed in float32 on that device, one model per gender).
    """
    check_choice("model_type", model_type, _TOPOLOGIES)
    if isinstance(betas, torch.Tensor):
        return _rest_pelvis_batch(model_type, gender, betas, model_path)
    if not isinstance(gender, str):
        raise UsageError(f"gender: expected a str for numpy betas, got {type(gender).__name__}")
    b = np.zeros(10, np.float32) if betas is None else np.asarray(betas, dtype=np.float32).reshape(-1)[:10]
    path = None if model_path is None else os.fspath(model_path)
    return _rest_pelvis_one(model_type, gender, b.tobytes(), path, os.environ.get(ENV_VAR) or None).copy()


@functools.lru_cache(maxsize=256)
def _rest_pelvis_one(model_type: str, gender: str, betas: bytes, model_path: str | None,
                     env: str | None) -> np.ndarray:
    del env  # part of the key only (shared_body_model reads it again)
    b = torch.from_numpy(np.frombuffer(betas, dtype=np.float32).copy()).reshape(1, -1)
    with torch.no_grad():
        return shared_body_model(model_type, gender, model_path).rest_joints(b)[0, 0].double().numpy()


def _rest_pelvis_batch(model_type: str, gender, betas: torch.Tensor, model_path) -> torch.Tensor:
    check_shape("betas", betas, ("B", "n"))
    genders = [gender] * betas.shape[0] if isinstance(gender, str) else list(gender)
    if len(genders) != betas.shape[0]:
        raise UsageError(f"gender: expected one per betas row ({betas.shape[0]}), got {len(genders)}")
    out = torch.empty(betas.shape[0], 3, dtype=betas.dtype, device=betas.device)
    for g in sorted(set(genders)):
        idx = torch.tensor([i for i, x in enumerate(genders) if x == g], device=betas.device)
        bm = shared_body_model(model_type, g, model_path, betas.device)
        with torch.no_grad():
            out[idx] = bm.rest_joints(betas[idx].float())[:, 0].to(betas.dtype)
    return out
