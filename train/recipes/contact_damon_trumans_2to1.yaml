# DAMON + TRUMANS (2:1) -- mirrors Table 5 of "Scaling Up Dynamic Human-Scene Interaction Modeling" (CVPR 2024).
# trumans-vision train contact_damon_trumans_2to1 --root damon=/data/DAMON --root trumans=/data/trumans_rendered --out runs/contact_damon_trumans_2to1
# Roots may also come from $TRUMANS_VISION_DAMON_ROOT / $TRUMANS_VISION_TRUMANS_ROOT.
# Contact is learnt and evaluated on SMPL-X (TRUMANS' own topology; the loader transfers DAMON's labels).
# Geodesic errors: 'exact' surface geodesics on SMPL-X. The paper's Table 5 numbers come from the SMPL
# geodesic matrix that came with RICH (DECO / BSTRO read it): to compare with the paper, train with
# body_model: smpl and evaluate with --geodesic-matrix smpl_neutral_geodesic_dist.npy.
title: "DAMON + TRUMANS (2:1)"
task: contact
body_model: smplx
image_size: 224
datasets:
  damon: {loader: DAMON, split: train, root: null, args: {body_model: smplx}}
  trumans: {loader: TrumansFrames, root: null, args: {views: [follow], modalities: [rgb], body_model: smplx}}
ratios: "damon:2,trumans:1"
epoch_of: damon
model: {name: builtin, args: {backbone: resnet18, backbone_weights: null}}
train: {steps: 20000, batch_size: 32, lr: 1.0e-4, weight_decay: 1.0e-4, seed: 0, num_workers: 8, amp: true,
        log_every: 50, ckpt_every: 1000, grad_clip: 0.0}
loss: {contact: 1.0, contact_pos_weight: 3.0}
eval: {dataset: damon, split: test, protocol: deco, batch_size: 64, geodesic: exact}
