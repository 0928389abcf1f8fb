"""Body models: SMPL-X / SMPL posing (``BodyModel``) on licensed files or generated mannequins.

Licensed SMPL/SMPL-X files are never shipped. ``BodyModel`` looks for them in an explicit
``model_path``, then ``$TRUMANS_VISION_BODY_MODELS``; without them it uses *mannequins*: models the
project generates deterministically in the official file formats with the exact vertex, face and
joint counts and kinematic trees, loadable by ``smplx.create`` (see :mod:`.mannequin`).
"""

from .convert import convert_body, rest_pelvis
from .mannequin import COUNTS, mannequin_dir, write_mannequins
from .model import BodyModel, BodyOutput, MannequinWarning, resolve_model_file
from .parts import PART_NAMES, body_part_vertices
from .symmetry import flip_map, joint_flip_map

__all__ = ["BodyModel", "BodyOutput", "MannequinWarning", "resolve_model_file", "write_mannequins",
           "mannequin_dir", "convert_body", "rest_pelvis", "flip_map", "joint_flip_map", "body_part_vertices",
           "PART_NAMES", "COUNTS"]
