# 3DPW: the DATA side of Table 4 of "Scaling Up Dynamic Human-Scene Interaction Modeling" (CVPR 2024).
# Mirrors the paper: datasets (3DPW train split; no TRUMANS: the baseline row),
#   the 3DPW test split and the metrics / protocol (MPVE, MPJPE, PA-MPJPE in mm under 3dpw-official:
#   24 SMPL joints of the gendered GT, frames with a valid camera pose and a detected 2D pose).
# Does NOT mirror: the model (built-in: a ResNet-18 HMR regressor from random weights; the paper used a
#   virtual-marker mesh estimator), the schedule and optimiser (here AdamW 1e-4,
#   constant, 30k steps of 32; the paper's are not reproduced), the image size (224 here), augmentation.
# Target, the paper's Table 4 (virtual-marker estimator, 3DPW test):
#   3DPW alone: MPVE 101.3, MPJPE 88.2, PA-MPJPE 54.4 mm.
#   Numbers from the built-in model are not comparable to these; plug in your estimator
#   (model: {name: package.module:factory, args: {...}}, contract in train/contract.py) to compare.
# trumans-vision train mesh_3dpw --root 3dpw=/data/3DPW --out runs/mesh_3dpw
# Roots may also come from $TRUMANS_VISION_3DPW_ROOT.
title: "3DPW"
task: mesh
body_model: smpl
image_size: 224
datasets:
  3dpw: {loader: PW3D, split: train, root: null, args: {body_model: smpl}}
ratios: "3dpw:1"
epoch_of: 3dpw
model: {name: builtin, args: {backbone: resnet18, backbone_weights: null, num_iters: 3}}
train: {steps: 30000, batch_size: 32, lr: 1.0e-4, weight_decay: 1.0e-4, seed: 0, amp: true,
        log_every: 50, ckpt_every: 1000, grad_clip: 0.0, optimizer: adamw,
        schedule: {name: constant, warmup_steps: 0}}
loss: {rot: 1.0, betas: 0.01, joints3d: 5.0}
eval: {dataset: 3dpw, split: test, protocol: 3dpw-official, batch_size: 64}
