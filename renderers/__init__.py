"""Pure-PyTorch rendering: the rasterizer (:func:`rasterize`, :func:`interpolate`), shading helpers
(:mod:`trumans_vision.renderers.shading`) and camera rigs (:mod:`trumans_vision.renderers.views`)."""

from .raster import Fragments, interpolate, rasterize

__all__ = ["Fragments", "rasterize", "interpolate"]
