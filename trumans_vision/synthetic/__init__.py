"""The synthetic-release generator (application layer, like torchvision's FakeData): writes a small
release in the official TRUMANS layout so every part of the toolkit runs without licensed data.

:func:`synth_release` (``trumans-vision synth``) orchestrates the writers in :mod:`.arrays`,
:mod:`.pickles`, :mod:`.meshes` and :mod:`.video`; :mod:`.motion` and :mod:`.shapes` make the motion
and the procedural rooms, chairs and objects. :mod:`.peers` writes small 3DPW, RICH and DAMON folders in
their official layouts (:func:`write_pw3d`, :func:`write_rich`, :func:`write_damon`); :mod:`.textures`
writes textured glTF twins of a release's meshes (what ``tools/blender_export_gltf.py`` makes from the
real ``.blend`` files).
"""

from .peers import write_damon, write_pw3d, write_rich
from .release import DEFAULT_FRAMES, SEGMENT_NAMES, SynthRelease, follow_camera_path, synth_release

__all__ = ["SynthRelease", "synth_release", "follow_camera_path", "DEFAULT_FRAMES", "SEGMENT_NAMES",
           "write_pw3d", "write_rich", "write_damon"]
