"""Datasets in the shared sample schema: TRUMANS (release and rendered frames), 3DPW, RICH, DAMON.

Classes are imported lazily so ``import trumans_vision.loaders`` stays cheap in DataLoader workers.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "TrumansRelease": "trumans_vision.release",  # the release format lives in the core; re-exported
    "TrumansFrames": "trumans_vision.loaders.trumans_frames",
    "PW3D": "trumans_vision.loaders.pw3d",
    "RICH": "trumans_vision.loaders.rich",
    "DAMON": "trumans_vision.loaders.damon",
}

__all__ = list(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'trumans_vision.loaders' has no attribute {name!r}")
