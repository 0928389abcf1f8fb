# RICH (BSTRO) -- mirrors Table 5 of "Scaling Up Dynamic Human-Scene Interaction Modeling" (CVPR 2024).
# trumans-vision train contact_rich --root rich=/data/RICH --out runs/contact_rich
# Roots may also come from $TRUMANS_VISION_RICH_ROOT.
# Contact is learnt and evaluated on SMPL-X (TRUMANS' own topology; the loader transfers RICH's labels).
# Geodesic errors: 'exact' surface geodesics on SMPL-X. The paper's Table 5 numbers come from the SMPL
# geodesic matrix that came with RICH (DECO / BSTRO read it): to compare with the paper, train with
# body_model: smpl and evaluate with --geodesic-matrix smpl_neutral_geodesic_dist.npy.
title: "RICH (BSTRO)"
task: contact
body_model: smplx
image_size: 224
datasets:
  rich: {loader: RICH, split: train, root: null, args: {body_model: smplx}}
ratios: "rich:1"
epoch_of: rich
model: {name: builtin, args: {backbone: resnet18, backbone_weights: null}}
train: {steps: 20000, batch_size: 32, lr: 1.0e-4, weight_decay: 1.0e-4, seed: 0, num_workers: 8, amp: true,
        log_every: 50, ckpt_every: 1000, grad_clip: 0.0}
loss: {contact: 1.0, contact_pos_weight: 3.0}
eval: {dataset: rich, split: test, protocol: bstro, batch_size: 64, geodesic: exact}
