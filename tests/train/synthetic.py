"""A small dataset whose items are real schema samples (trumans_vision.sample.make_sample).

Stands in for a loader where the loop, not a dataset, is under test; recipes reach it by the import
path ``tests.train.synthetic:SchemaSamples``. The body pose is a fixed offset plus per-index noise
drawn into the image, so a model can learn it.
"""

from __future__ import annotations

import numpy as np
import torch

from trumans_vision.sample import BODY_SHAPES, NUM_VERTICES, make_sample


class SchemaSamples(torch.utils.data.Dataset):
    def __init__(self, root=None, split: str = "train", *, n: int = 16, name: str = "trumans",
                 body_model: str = "smplx", contact: bool = False, hw=(72, 88), seed: int = 0, transform=None,
                 keypoints: bool = False):
        self.root, self.split, self.n, self.name, self.body_model = root, split, int(n), name, body_model
        self.contact, self.hw, self.seed, self.transform = contact, tuple(hw), int(seed), transform
        self.keypoints = keypoints

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int) -> dict:
        rng = np.random.default_rng([self.seed, i])
        h, w = self.hw
        noise = rng.normal(scale=0.15, size=8)
        pose = np.zeros(BODY_SHAPES[self.body_model]["body_pose"][0])
        pose[: 21 * 3] = 0.3 + np.tile(noise[:3], 21) * 0.5
        body = {"global_orient": np.array([np.pi, 0.0, 0.0]) + 0.2 * noise[3:6], "body_pose": pose,
                "betas": np.r_[noise[6:8], np.zeros(8)], "transl": np.array([0.0, 0.2, 3.0]),
                "gender": "neutral"}
        yy, xx = np.mgrid[0:h, 0:w] / max(h, w)
        img = np.stack([np.sin(6 * xx * (1 + noise[0])), np.cos(6 * yy * (1 + noise[1])),
                        np.sin(4 * (xx + yy) * (1 + noise[2]))]) * 100 + 127
        img += rng.normal(scale=5, size=img.shape)
        contact = None
        if self.contact:
            nv = NUM_VERTICES[self.body_model]
            contact = np.zeros(nv, np.float32)
            contact[: nv // 20] = 1.0
            contact[rng.integers(0, nv, 50)] = 1.0
        s = make_sample(image=torch.from_numpy(img.clip(0, 255).astype(np.uint8)),
                        K=[[100.0, 0, w / 2], [0, 100.0, h / 2], [0, 0, 1]], world_to_cam=np.eye(4), body=body,
                        bbox=[w * 0.2, h * 0.1, w * 0.8, h * 0.9], dataset=self.name, sequence="synthetic",
                        frame=i, body_model=self.body_model, contact=contact,
                        keypoints2d=np.c_[np.linspace(10, w - 10, 18), np.full(18, h / 2), np.ones(18)]
                        if self.keypoints else None)
        return self.transform(s) if self.transform is not None else s


class PosingSamples(SchemaSamples):
    """SchemaSamples whose items are posed with a body model built lazily once per process, as the real
    loaders do (``TrumansFrames``' per-worker SMPL-X): the mannequin notice is then due in each worker."""

    _model = None

    def __getitem__(self, i: int) -> dict:
        from trumans_vision.body import BodyModel

        if PosingSamples._model is None:
            PosingSamples._model = BodyModel(self.body_model)
        return super().__getitem__(i)
