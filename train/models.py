"""Reference estimators: the built-in implementations of the model contract (``train/contract.py``).

Both take a collated batch (or, for convenience, the image tensor alone) and return the contract's
dict: :class:`MeshRegressor` (HMR-style: a torchvision ResNet, then ``num_iters`` rounds of iterative
error feedback on 6D joint rotations, betas and a camera) -> ``{"body": {global_orient, body_pose,
betas}, "rotmat", "cam"}``; :class:`ContactEstimator` (ResNet features -> per-vertex logits) ->
``{"contact", "contact_logits"}``. :class:`TinyEstimator` is a small conv net for smoke runs (the demo).
No weights are downloaded: backbones start random unless
``backbone_weights`` names a torchvision-layout state dict file. These are *not* the paper's models
(a virtual-marker mesh estimator, BSTRO, DECO); plug yours in with ``--model package.module:factory``.
"""

from __future__ import annotations

from pathlib import Path

import torch
import torch.nn as nn
import torch.nn.functional as F

from trumans_vision._checks import DataError, UsageError, check_choice, check_file, check_shape
from trumans_vision.sample import BODY_SHAPES, NUM_VERTICES
from trumans_vision.train.contract import build_model, resolve_class

__all__ = ["Backbone", "MeshRegressor", "ContactEstimator", "build_model", "resolve_class",
           "rot6d_to_matrix", "matrix_to_rot6d", "num_pose_joints", "BACKBONES", "BUILTIN", "TinyEstimator"]

BACKBONES = ("resnet18", "resnet34", "resnet50")
_MEAN = (0.485, 0.456, 0.406)
_STD = (0.229, 0.224, 0.225)


def rot6d_to_matrix(x: torch.Tensor) -> torch.Tensor:
    """(..., 6) -> (..., 3, 3) rotation matrices (Zhou et al. 2019): the 6 numbers are the first two
    columns, orthonormalised by Gram-Schmidt."""
    a1, a2 = x[..., 0:3], x[..., 3:6]
    b1 = F.normalize(a1, dim=-1)
    b2 = F.normalize(a2 - (b1 * a2).sum(-1, keepdim=True) * b1, dim=-1)
    b3 = torch.cross(b1, b2, dim=-1)
    return torch.stack([b1, b2, b3], dim=-1)


def matrix_to_rot6d(R: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) -> (..., 6): the first two columns, column by column."""
    return torch.cat([R[..., :, 0], R[..., :, 1]], dim=-1)


def num_pose_joints(body_model: str) -> int:
    """Rotations a mesh model regresses: the root plus body_pose joints (SMPL 1 + 23, SMPL-X 1 + 21)."""
    check_choice("body_model", body_model, tuple(BODY_SHAPES))
    return 1 + BODY_SHAPES[body_model]["body_pose"][0] // 3


def normalise_images(images: torch.Tensor) -> torch.Tensor:
    """(B, 3, H, W) uint8 RGB -> float32 ImageNet-normalised; float input is taken as already in [0, 1]."""
    check_shape("images", images, (None, 3, None, None))
    x = images.float() / 255.0 if images.dtype == torch.uint8 else images.float()
    mean = torch.tensor(_MEAN, device=x.device).view(1, 3, 1, 1)
    std = torch.tensor(_STD, device=x.device).view(1, 3, 1, 1)
    return (x - mean) / std


def _images(batch) -> torch.Tensor:
    """The (B, 3, H, W) image tensor of a batch dict (or the tensor itself)."""
    return batch["image"] if isinstance(batch, dict) else batch


class Backbone(nn.Module):
    """A torchvision ResNet without its classifier: (B, 3, H, W) uint8 -> (B, C) pooled features.

    weights: a state dict file in torchvision's layout (``fc.*`` keys are ignored); None = random init.
    """

    def __init__(self, name: str = "resnet18", weights: str | Path | None = None):
        super().__init__()
        check_choice("backbone", name, BACKBONES)
        import torchvision

        net = getattr(torchvision.models, name)(weights=None)
        self.out_channels = net.fc.in_features
        net.fc = nn.Identity()
        self.net = net
        if weights is not None:
            path = check_file(weights, "backbone weights")
            state = torch.load(path, map_location="cpu", weights_only=True)
            state = state.get("state_dict", state) if isinstance(state, dict) else state
            state = {k.removeprefix("module."): v for k, v in state.items() if not k.startswith("fc.")}
            missing, unexpected = self.net.load_state_dict(state, strict=False)
            if missing or unexpected:
                bad = (missing or unexpected)[0]
                raise DataError(f"{path}: not a {name} state dict ({'missing' if missing else 'unexpected'} "
                                 f"key {bad!r})")

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.net(normalise_images(images))


class MeshRegressor(nn.Module):
    """Image -> body parameters by iterative regression (HMR): 6D rotations, betas and a camera.

    Starts from the rest pose (identity rotations, zero betas, camera s=0.9) and refines it
    ``num_iters`` times from [features, current estimate]. Output: the contract's ``body``, plus
    ``rotmat`` (B, J, 3, 3) with J = :func:`num_pose_joints` and ``cam`` (B, 3) weak-perspective
    (s, tx, ty) on the crop normalised to [-1, 1] (not supervised by the reference losses).
    """

    def __init__(self, task: str = "mesh", body_model: str = "smpl", backbone: str = "resnet18",
                 backbone_weights: str | Path | None = None, num_iters: int = 3, hidden: int = 1024):
        super().__init__()
        if task != "mesh":
            raise UsageError(f"task: MeshRegressor does mesh, got {task!r}")
        self.body_model = body_model
        self.num_joints = num_pose_joints(body_model)
        self.num_iters = int(num_iters)
        self.backbone = Backbone(backbone, backbone_weights)
        self.n_params = self.num_joints * 6 + 10 + 3
        self.head = nn.Sequential(
            nn.Linear(self.backbone.out_channels + self.n_params, hidden), nn.ReLU(), nn.Dropout(0.1),
            nn.Linear(hidden, hidden), nn.ReLU(), nn.Dropout(0.1), nn.Linear(hidden, self.n_params))
        nn.init.xavier_uniform_(self.head[-1].weight, gain=0.01)
        nn.init.zeros_(self.head[-1].bias)
        init = torch.cat([matrix_to_rot6d(torch.eye(3)).repeat(self.num_joints), torch.zeros(10),
                          torch.tensor([0.9, 0.0, 0.0])])
        self.register_buffer("init_params", init)

    def forward(self, batch) -> dict:
        from trumans_vision.geometry import matrix_to_axis_angle

        feat = self.backbone(_images(batch))
        params = self.init_params.expand(len(feat), -1)
        for _ in range(self.num_iters):
            params = params + self.head(torch.cat([feat, params], dim=1))
        j = self.num_joints
        rotmat = rot6d_to_matrix(params[:, : j * 6].reshape(-1, j, 6))
        aa = matrix_to_axis_angle(rotmat.reshape(-1, 3, 3).float()).reshape(-1, j, 3)
        body = {"global_orient": aa[:, 0], "body_pose": aa[:, 1:].reshape(len(feat), -1),
                "betas": params[:, j * 6 : j * 6 + 10]}
        return {"body": body, "cam": params[:, j * 6 + 10 :], "rotmat": rotmat}


class ContactEstimator(nn.Module):
    """Image -> per-vertex contact probabilities on the ``body_model`` topology."""

    def __init__(self, task: str = "contact", body_model: str = "smplx", backbone: str = "resnet18",
                 backbone_weights: str | Path | None = None, hidden: int = 512):
        super().__init__()
        if task != "contact":
            raise UsageError(f"task: ContactEstimator does contact, got {task!r}")
        check_choice("body_model", body_model, tuple(NUM_VERTICES))
        self.body_model = body_model
        self.num_vertices = NUM_VERTICES[body_model]
        self.backbone = Backbone(backbone, backbone_weights)
        self.head = nn.Sequential(nn.Linear(self.backbone.out_channels, hidden), nn.ReLU(),
                                  nn.Linear(hidden, self.num_vertices))
        nn.init.constant_(self.head[-1].bias, -2.0)  # contact is rare: start near p = 0.12

    def forward(self, batch) -> dict[str, torch.Tensor]:
        logits = self.head(self.backbone(_images(batch)))
        return {"contact_logits": logits, "contact": torch.sigmoid(logits)}


class TinyEstimator(nn.Module):
    """A deliberately small estimator for smoke runs (``make demo``, quick checks): two strided
    convolutions, a global mean and one linear head. No BatchNorm and no dropout, so a sample's
    prediction depends on that sample alone (DDP then matches one process with the global batch).
    Same contract as the built-ins: mesh -> ``{"body"}`` (starting at the rest pose, upright in the
camera), contact ->
    ``{"contact", "contact_logits"}``. Not meant to be accurate.
    """

    def __init__(self, task: str = "mesh", body_model: str = "smpl", width: int = 16):
        super().__init__()
        check_choice("task", task, ("mesh", "contact"))
        check_choice("body_model", body_model, tuple(NUM_VERTICES))
        self.task, self.body_model = task, body_model
        self.features = nn.Sequential(nn.Conv2d(3, width, 5, stride=4), nn.ReLU(),
                                      nn.Conv2d(width, 2 * width, 3, stride=2), nn.ReLU())
        self.n_pose = BODY_SHAPES[body_model]["body_pose"][0]
        n_out = 3 + self.n_pose + 10 if task == "mesh" else NUM_VERTICES[body_model]
        self.head = nn.Linear(2 * width, n_out)
        nn.init.zeros_(self.head.weight)
        nn.init.constant_(self.head.bias, 0.0 if task == "mesh" else -2.0)
        if task == "mesh":  # start upright in an OpenCV (y-down) camera: a half turn about x
            with torch.no_grad():
                self.head.bias[0] = torch.pi

    def forward(self, batch) -> dict:
        y = self.head(self.features(normalise_images(_images(batch))).mean((2, 3)))
        if self.task == "contact":
            return {"contact_logits": y, "contact": torch.sigmoid(y)}
        p = self.n_pose
        return {"body": {"global_orient": y[:, :3], "body_pose": y[:, 3 : 3 + p], "betas": y[:, 3 + p :]}}


BUILTIN = {"mesh": MeshRegressor, "contact": ContactEstimator}
