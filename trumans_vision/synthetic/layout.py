"""Names, sizes and colours shared by the synthetic-release writers."""

from __future__ import annotations

import numpy as np

DEFAULT_FRAMES = 72
SEGMENT_NAMES = ("2099-01-01@10-00-01", "2099-01-01@10-00-02")
AUGMENT_SUFFIX = "_augment1"
NUM_CHAIRS = 35
USED_CHAIR, STOOL = 7, 3
AUG_CHAIR = 20 + USED_CHAIR
HUMAN_JOINT_IDS = list(range(22)) + [25, 40]
K_VIDEO = np.array([[414.70108, 0.0, 324.0], [0.0, 414.70108, 242.0], [0.0, 0.0, 1.0]])
VIDEO_SIZE = (484, 648)
FPS = 30
FOLLOW_DISTANCE = 2.1
COLORS = {"floor": (0.55, 0.5, 0.45), "wall": (0.82, 0.82, 0.78), "table": (0.45, 0.3, 0.18),
          "chair": (0.6, 0.35, 0.15), "stool": (0.3, 0.45, 0.6), "object": (0.2, 0.6, 0.35),
          "body": (0.85, 0.7, 0.6)}
