"""Body models: SMPL-X / SMPL posing (``BodyModel``) on licensed files or generated mannequins.

Licensed SMPL/SMPL-X files are never shipped. ``BodyModel`` looks for them in an explicit
``model_path``, then ``$TRUMANS_VISION_BODY_MODELS``; without them it uses *mannequins*: models the
project generates deterministically in the official file formats with the exact vertex, face and
joint counts and kinematic trees, loadable by ``smplx.create`` (see :mod:`.mannequin`).

Code that only poses a model shares one per process: :func:`shared_body_model` (read-only, see
:mod:`.shared`); :func:`rest_pelvis` is the rest pelvis of numpy or batched torch betas.
"""

from .convert import convert_body
from .mannequin import COUNTS, mannequin_dir, write_mannequins
from .model import BodyModel, BodyOutput, MannequinWarning, resolve_model_file
from .parts import PART_NAMES, body_part_vertices
from .shared import rest_pelvis, shared_body_model
from .symmetry import flip_map, joint_flip_map

__all__ = ["BodyModel", "BodyOutput", "shared_body_model", "rest_pelvis", "MannequinWarning", "resolve_model_file",
           "write_mannequins", "mannequin_dir", "convert_body", "flip_map", "joint_flip_map", "body_part_vertices",
           "PART_NAMES", "COUNTS"]
