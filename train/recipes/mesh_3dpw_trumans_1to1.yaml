# 3DPW + TRUMANS (1:1): the DATA side of Table 4 of "Scaling Up Dynamic Human-Scene Interaction Modeling" (CVPR 2024).
# Mirrors the paper: datasets (3DPW train split + TRUMANS rendered frames (follow view, every segment of the rendered folder)),
#   the mix (3DPW : TRUMANS = 1 : 1, exact in every batch),
#   the 3DPW test split and the metrics / protocol (MPVE, MPJPE, PA-MPJPE in mm under 3dpw-official:
#   24 SMPL joints of the gendered GT, frames with a valid camera pose and a detected 2D pose), and SMPL
#   training targets for TRUMANS: SMPL fitted to each rendered SMPL-X frame by the render job
#   (render --smpl-fit; without it the loader copies pose and betas between the two models and warns).
# Does NOT mirror: the model (built-in: a ResNet-18 HMR regressor from random weights; the paper used a
#   virtual-marker mesh estimator), the schedule and optimiser (here AdamW 1e-4,
#   constant, 30k steps of 32; the paper's are not reproduced), the image size (224 here), augmentation.
#   Which TRUMANS frames and views the paper trained on is not published.
# Target, the paper's Table 4 (virtual-marker estimator, 3DPW test):
#   1:1: MPVE 78.5, MPJPE 78.5 mm as recorded in shared/ARCHITECTURE.md, PA-MPJPE not
#   recorded there (3DPW alone: 101.3 / 88.2 / 54.4).
#   Numbers from the built-in model are not comparable to these; plug in your estimator
#   (model: {name: package.module:factory, args: {...}}, contract in train/contract.py) to compare.
# trumans-vision train mesh_3dpw_trumans_1to1 --root 3dpw=/data/3DPW --root trumans=/data/trumans_rendered --out runs/mesh_3dpw_trumans_1to1
# Roots may also come from $TRUMANS_VISION_3DPW_ROOT / $TRUMANS_VISION_TRUMANS_ROOT.
title: "3DPW + TRUMANS (1:1)"
task: mesh
body_model: smpl
image_size: 224
datasets:
  3dpw: {loader: PW3D, split: train, root: null, args: {body_model: smpl}}
  trumans: {loader: TrumansFrames, root: null, args: {views: [follow], modalities: [rgb], body_model: smpl}}
ratios: "3dpw:1,trumans:1"
epoch_of: 3dpw
model: {name: builtin, args: {backbone: resnet18, backbone_weights: null, num_iters: 3}}
train: {steps: 30000, batch_size: 32, lr: 1.0e-4, weight_decay: 1.0e-4, seed: 0, amp: true,
        log_every: 50, ckpt_every: 1000, grad_clip: 0.0, optimizer: adamw,
        schedule: {name: constant, warmup_steps: 0}}
loss: {rot: 1.0, betas: 0.01, joints3d: 5.0}
eval: {dataset: 3dpw, split: test, protocol: 3dpw-official, batch_size: 64}
