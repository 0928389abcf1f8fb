"""Training losses of the reference recipes, masked by the batch's ``has_*`` flags.

mesh: ``rot`` (squared error of the J rotation matrices), ``betas`` (squared error), ``joints3d``
(root-relative joints of the posed body, metres, L1; needs :class:`trumans_vision.body.BodyModel`).
contact: ``contact`` (binary cross-entropy per vertex, ``contact_pos_weight`` on positives; on
``contact_logits`` when the model returns them, else on the probabilities clamped to [1e-6, 1 - 1e-6]).
Model outputs follow the contract of :mod:`trumans_vision.train.contract`.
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
    """Loss terms and their weighted ``total`` for a mesh model output ``out`` (``out["body"]``, optional
    ``out["rotmat"]``; see contract.py)."""
    from trumans_vision.geometry import axis_angle_to_matrix

    mask = batch["has_body"]
    body = batch["body"]
    pbody = out["body"]
    gt_aa = torch.cat([body["global_orient"], body["body_pose"]], dim=1).reshape(len(mask), -1, 3)
    gt_rot = axis_angle_to_matrix(gt_aa.float())
    if "rotmat" in out:
        pred_rot = out["rotmat"].float()
    else:
        pred_aa = torch.cat([pbody["global_orient"], pbody["body_pose"]], dim=1).reshape(len(mask), -1, 3)
        pred_rot = axis_angle_to_matrix(pred_aa.float())
    terms = {
        "rot": _masked_mean(((pred_rot - gt_rot) ** 2).flatten(1).mean(1), mask),
        "betas": _masked_mean(((pbody["betas"].float() - body["betas"]) ** 2).mean(1), mask),
    }
    if weights.get("joints3d", 0) and bm is not None:
        pred = {k: pbody[k] for k in ("global_orient", "body_pose", "betas")}
        gt = {k: v for k, v in body_params(body, body_model).items() if k in pred}
        with torch.no_grad():
            jg = posed(bm, {k: v.float() for k, v in gt.items()})
        jp = posed(bm, {k: v.float() for k, v in pred.items()})
        terms["joints3d"] = _masked_mean((jp - jg).abs().flatten(1).mean(1), mask)
    terms["total"] = sum(float(weights.get(k, 0.0)) * v for k, v in terms.items())
    return terms


def contact_loss(out: dict, batch: dict, weights: dict) -> dict[str, torch.Tensor]:
    """Masked per-vertex BCE of ``out["contact_logits"]`` (or ``out["contact"]`` probabilities) against
    ``batch["contact"]``."""
    mask = batch["has_contact"] & batch["contact_valid"]
    pw = float(weights.get("contact_pos_weight", 1.0))
    gt = batch["contact"].float()
    if out.get("contact_logits") is not None:
        pos_w = torch.tensor(pw, device=mask.device)
        bce = F.binary_cross_entropy_with_logits(out["contact_logits"].float(), gt, pos_weight=pos_w,
                                                 reduction="none").mean(1)
    else:
        p = out["contact"].float().clamp(1e-6, 1 - 1e-6)
        bce = -(pw * gt * torch.log(p) + (1 - gt) * torch.log1p(-p)).mean(1)
    terms = {"contact": _masked_mean(bce, mask)}
    terms["total"] = float(weights.get("contact", 1.0)) * terms["contact"]
    return terms
