"""SMPL <-> SMPL-X body parameters, approximately (no fitting), about the rest pelvis
(:func:`trumans_vision.body.rest_pelvis`).

Mixed batches need one topology. The two models share joints 0-21 (global orientation and 21 body
joints), so :func:`convert_body` copies those; SMPL's hand joints 22-23 and SMPL-X's jaw, eyes,
fingers and expression become zero; betas are copied although the two shape spaces differ (exact on
the mannequins, which share one shape space); ``transl`` is set so the rest pelvis — the point the
root rotation acts about — stays where it was, so the posed pelvis does not move. Use it to batch
datasets, not as ground truth for shape or hands.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch

from .._checks import check_choice
from .shared import rest_pelvis

__all__ = ["convert_body"]

_TOPOLOGIES = ("smplx", "smpl")
_SMPLX_ZERO = (("left_hand_pose", 45), ("right_hand_pose", 45), ("jaw_pose", 3), ("expression", 10))


def convert_body(body: Mapping, source: str, target: str, *, gender: str | None = None,
                 model_path: str | None = None) -> dict:
    """A body dict (smplx argument names; arrays or tensors) on ``source`` -> the same body on ``target``.

    Returns a new dict of the same kind as ``body["global_orient"]`` (float32 tensors for tensors,
    float64 numpy otherwise) with the blocks of ``target``; ``body_model``/``gender`` entries are
    carried over (``body_model`` set to ``target``). See the module docstring for what is approximate.
    """
    check_choice("source", source, _TOPOLOGIES)
    check_choice("target", target, _TOPOLOGIES)
    as_tensor = isinstance(body.get("global_orient"), torch.Tensor)
    if source == target:
        return dict(body)
    gender = gender or str(body.get("gender") or "neutral")

    def arr(key, n):
        v = body.get(key)
        return np.zeros(n) if v is None else np.asarray(v.detach().cpu() if isinstance(v, torch.Tensor) else v,
                                                        dtype=np.float64).reshape(-1)

    betas = arr("betas", 10)[:10]
    pelvis = rest_pelvis(source, gender, betas, model_path) + arr("transl", 3)
    pose21 = arr("body_pose", 69 if source == "smpl" else 63)[: 21 * 3]
    out: dict = {"global_orient": arr("global_orient", 3), "betas": betas}
    if target == "smpl":
        out["body_pose"] = np.concatenate([pose21, np.zeros(6)])
    else:
        out["body_pose"] = pose21
        for k, n in _SMPLX_ZERO:
            out[k] = np.zeros(n)
    out["transl"] = pelvis - rest_pelvis(target, gender, betas, model_path)
    if as_tensor:
        out = {k: torch.as_tensor(v, dtype=torch.float32) for k, v in out.items()}
    for k in ("gender",):
        if k in body:
            out[k] = body[k]
    if "body_model" in body:
        out["body_model"] = target
    return out
