"""Training losses of the reference recipes, masked by the batch's ``has_*`` flags.

mesh: ``rot`` (squared error of the J rotation matrices), ``betas`` (squared error), ``joints3d``
(root-relative joints of the posed body, metres, L1; needs :class:`trumans_vision.body.BodyModel`).
contact: ``contact`` (binary cross-entropy per vertex, ``contact_pos_weight`` on positives).
Each term is averaged over the samples that have the label; a batch without any gives 0.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

__all__ = ["mesh_loss", "contact_loss", "body_params", "posed"]


def body_params(body: dict, body_model: str) -> dict[str, torch.Tensor]:
    """The float tensors of a collated body dict (strings dropped)."""
    from trumans_vision.sample import BODY_SHAPES

    return {k: body[k] for k in BODY_SHAPES[body_model] if k in body}


def posed(bm, params: dict[str, torch.Tensor]) -> torch.Tensor:
    """Root-relative joints (B, J, 3) metres of ``params`` posed by BodyModel ``bm`` (no transl)."""
    p = {k: v for k, v in params.items() if k != "transl"}
    joints = bm(p).joints
    return joints - joints[:, :1]


def _masked_mean(per_sample: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    m = mask.to(per_sample.dtype)
    return (per_sample * m).sum() / m.sum().clamp_min(1.0)


def mesh_loss(out: dict, batch: dict, weights: dict, body_model: str, bm=None) -> dict[str, torch.Tensor]:
    """Loss terms and their weighted ``total`` for a mesh model output ``out`` (see models.py)."""
    from trumans_vision.geometry import axis_angle_to_matrix

    mask = batch["has_body"]
    body = batch["body"]
    gt_aa = torch.cat([body["global_orient"], body["body_pose"]], dim=1).reshape(len(mask), -1, 3)
    gt_rot = axis_angle_to_matrix(gt_aa.float())
    if "rotmat" in out:
        pred_rot = out["rotmat"].float()
    else:
        pred_aa = torch.cat([out["global_orient"], out["body_pose"]], dim=1).reshape(len(mask), -1, 3)
        pred_rot = axis_angle_to_matrix(pred_aa.float())
    terms = {
        "rot": _masked_mean(((pred_rot - gt_rot) ** 2).flatten(1).mean(1), mask),
        "betas": _masked_mean(((out["betas"].float() - body["betas"]) ** 2).mean(1), mask),
    }
    if weights.get("joints3d", 0) and bm is not None:
        pred = {"global_orient": out["global_orient"], "body_pose": out["body_pose"], "betas": out["betas"]}
        gt = {k: v for k, v in body_params(body, body_model).items() if k in pred}
        with torch.no_grad():
            jg = posed(bm, {k: v.float() for k, v in gt.items()})
        jp = posed(bm, {k: v.float() for k, v in pred.items()})
        terms["joints3d"] = _masked_mean((jp - jg).abs().flatten(1).mean(1), mask)
    terms["total"] = sum(float(weights.get(k, 0.0)) * v for k, v in terms.items())
    return terms


def contact_loss(out: dict, batch: dict, weights: dict) -> dict[str, torch.Tensor]:
    """Masked per-vertex BCE of ``out["contact_logits"]`` against ``batch["contact"]``."""
    mask = batch["has_contact"] & batch["contact_valid"]
    pos_w = torch.tensor(float(weights.get("contact_pos_weight", 1.0)), device=mask.device)
    bce = F.binary_cross_entropy_with_logits(out["contact_logits"].float(), batch["contact"].float(),
                                             pos_weight=pos_w, reduction="none").mean(1)
    terms = {"contact": _masked_mean(bce, mask)}
    terms["total"] = float(weights.get("contact", 1.0)) * terms["contact"]
    return terms
