# DAMON + TRUMANS (1:1): the DATA side of Table 5 of "Scaling Up Dynamic Human-Scene Interaction Modeling" (CVPR 2024).
# Mirrors the paper: datasets (DAMON: hot_dca_trainval.npz for training, hot_dca_test.npz for test;
#   TRUMANS rendered frames (follow view, every segment of the
#   rendered folder)), the mix (DAMON : TRUMANS = 1 : 1, exact in every batch),
#   and the metrics (precision / recall / F1 at 0.5 with DECO's empty-set semantics, protocol deco;
#   geodesic false-positive / false-negative errors in cm), the topology (SMPL, 6890 vertices, as DECO and the
#   paper: DAMON's native SMPL labels; TRUMANS bodies are SMPL fitted to each rendered SMPL-X frame by the render job (--smpl-fit)
#   with their own contact from the fitted mesh, same signed-distance rule and threshold) and, when the
#   body-model folder holds smpl_neutral_geodesic_dist.npy (the RICH SMPL matrix DECO / BSTRO read), the
#   geodesic distances (eval.geodesic auto; without the file: exact surface geodesics on the SMPL mesh,
#   and the table says which).
# Does NOT mirror: the model
#   (built-in: a ResNet-18 with a per-vertex linear head from random weights, not DECO), the schedule and optimiser (here AdamW 1e-4,
#   constant, 20k steps of 32), the image size (224 here), augmentation. Which TRUMANS frames and views
#   the paper trained on, and which of its mixes gave the target below, are not in our notes.
# Target, the paper's Table 5: DAMON (DECO) geodesic error 25.06 cm alone -> 18.87 cm with TRUMANS mixed in
#   (F1 rose; its values are not recorded in shared/ARCHITECTURE.md).
#   Numbers from the built-in model are not comparable to these; plug in your estimator
#   (model: {name: package.module:factory, args: {...}}, contract in train/contract.py) to compare.
# trumans-vision train contact_damon_trumans_1to1 --root damon=/data/DAMON --root trumans=/data/trumans_rendered --out runs/contact_damon_trumans_1to1
# Render TRUMANS with --smpl-fit (SMPL bodies and contact fitted per frame). Roots may also come from $TRUMANS_VISION_DAMON_ROOT / $TRUMANS_VISION_TRUMANS_ROOT.
# SMPL-X instead (TRUMANS' own topology): --set body_model=smplx and body_model: smplx in every dataset's args;
#   geodesics then exact on SMPL-X (no SMPL-X matrix exists).
title: "DAMON + TRUMANS (1:1)"
task: contact
body_model: smpl
image_size: 224
datasets:
  damon: {loader: DAMON, split: train, root: null, args: {body_model: smpl}}
  trumans: {loader: TrumansFrames, root: null, args: {views: [follow], modalities: [rgb], body_model: smpl}}
ratios: "damon:1,trumans:1"
epoch_of: damon
model: {name: builtin, args: {backbone: resnet18, backbone_weights: null}}
train: {steps: 20000, batch_size: 32, lr: 1.0e-4, weight_decay: 1.0e-4, seed: 0, amp: true,
        log_every: 50, ckpt_every: 1000, grad_clip: 0.0, optimizer: adamw,
        schedule: {name: constant, warmup_steps: 0}}
loss: {contact: 1.0, contact_pos_weight: 3.0}
eval: {dataset: damon, split: test, protocol: deco, batch_size: 64, geodesic: auto}
