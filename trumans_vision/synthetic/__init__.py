"""The synthetic-release generator (application layer, like torchvision's FakeData): writes a small
release in the official TRUMANS layout so every part of the toolkit runs without licensed data.

:func:`synth_release` (``trumans-vision synth``) orchestrates the writers in :mod:`.arrays`,
:mod:`.pickles`, :mod:`.meshes` and :mod:`.video`; :mod:`.motion` and :mod:`.shapes` make the motion
and the procedural rooms, chairs and objects; :mod:`.textures` writes textured glTF twins of the meshes
(what ``tools/blender_export_gltf.py`` makes from the real ``.blend`` files).
"""

from .release import DEFAULT_FRAMES, SEGMENT_NAMES, SynthRelease, follow_camera_path, synth_release

__all__ = ["SynthRelease", "synth_release", "follow_camera_path", "DEFAULT_FRAMES", "SEGMENT_NAMES"]
