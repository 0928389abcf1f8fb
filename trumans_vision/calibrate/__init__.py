"""Calibration of the follow (video) camera's intrinsics from the release's videos (``trumans-vision
calibrate``), and the per-frame edge agreement the checker's ``video_alignment`` score uses.

An application layer beside :mod:`trumans_vision.check`, not core: drawing a frame's geometric edges needs
the rasterizer (:mod:`trumans_vision.renderers`), which the core may not import (docs/DESIGN.md, "Video
intrinsics from the videos"). The file format of the result is core (:mod:`trumans_vision.intrinsics`), so
the renderers read it without importing this package.

:mod:`.edges` (geometric edges of a rendered frame, image edges of a video frame), :mod:`.frames` (which
frames, their edges), :mod:`.fit` (grid search and point-to-line least squares), :mod:`.run`
(:func:`calibrate_release`), :mod:`.align` (the agreement of one frame under given intrinsics).
"""

from .frames import SearchBox
from .run import Calibration, calibrate_release

__all__ = ["Calibration", "SearchBox", "calibrate_release"]
