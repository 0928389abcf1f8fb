# 3DPW + TRUMANS (2:1) -- mirrors Table 4 of "Scaling Up Dynamic Human-Scene Interaction Modeling" (CVPR 2024).
# trumans-vision train mesh_3dpw_trumans_2to1 --root 3dpw=/data/3DPW --root trumans=/data/trumans_rendered --out runs/mesh_3dpw_trumans_2to1
# Roots may also come from $TRUMANS_VISION_3DPW_ROOT / $TRUMANS_VISION_TRUMANS_ROOT.
title: "3DPW + TRUMANS (2:1)"
task: mesh
body_model: smpl
image_size: 224
datasets:
  3dpw: {loader: PW3D, split: train, root: null, args: {body_model: smpl}}
  trumans: {loader: TrumansFrames, root: null, args: {views: [follow], modalities: [rgb], body_model: smpl}}
ratios: "3dpw:2,trumans:1"
epoch_of: 3dpw
model: {name: builtin, args: {backbone: resnet18, backbone_weights: null, num_iters: 3}}
train: {steps: 30000, batch_size: 32, lr: 1.0e-4, weight_decay: 1.0e-4, seed: 0, num_workers: 8, amp: true,
        log_every: 50, ckpt_every: 1000, grad_clip: 0.0}
loss: {rot: 1.0, betas: 0.01, joints3d: 5.0}
eval: {dataset: 3dpw, split: test, protocol: 3dpw-official, batch_size: 64}
