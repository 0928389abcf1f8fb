"""The TRUMANS release format (core vocabulary, read by the renderers and the loaders alike).

- :mod:`.conventions`: array names and shapes, segment names, chair-matrix readings, the occupancy grid;
- :mod:`.files`: memory-mapped ``.npy`` arrays, the SMPL-X and Object_pose pickles;
- :mod:`.objects`: chairs and Object_all objects, and the one path that poses them;
- :mod:`.reader`: :class:`TrumansRelease`, the lazy reader of ``Data_release/``;
- :mod:`.info`: :func:`inspect_release` (``trumans-vision info``).

The video decoder is :class:`trumans_vision.io.video.VideoReader`; camera rigs are in
:mod:`trumans_vision.cameras`.
"""

from .conventions import (
    ACTION_CHANNELS,
    FRAME_ARRAYS,
    GRID_ORIGIN,
    GRID_SHAPE,
    GRID_VOXEL,
    NUM_CHAIR_NAMES,
    NUM_OBJECT_SLOTS,
    PICKLE_KEYS,
    ROTATION_CONVENTIONS,
    apply_chair_matrix,
    base_name,
    chair_matrix_to_column,
    points_to_voxels,
)
from .files import load_smplx_result
from .objects import ChairPose, ObjectPoses, ObjectTrack, PosedObject, object_class, segment_object_poses
from .reader import Action, Segment, TrumansRelease

__all__ = [
    "TrumansRelease", "Segment", "Action", "ChairPose", "ObjectTrack", "PosedObject", "ObjectPoses",
    "segment_object_poses", "object_class", "base_name", "load_smplx_result",
    "chair_matrix_to_column", "apply_chair_matrix", "points_to_voxels",
    "FRAME_ARRAYS", "NUM_OBJECT_SLOTS", "NUM_CHAIR_NAMES", "ACTION_CHANNELS", "ROTATION_CONVENTIONS",
    "GRID_SHAPE", "GRID_ORIGIN", "GRID_VOXEL", "PICKLE_KEYS",
]
