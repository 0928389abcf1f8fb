"""Pure-PyTorch rendering: the rasterizer (:func:`rasterize`; :func:`interpolate`, the one face-to-pixel
gather of per-vertex, per-corner and per-face values), shading helpers (:mod:`trumans_vision.renderers.shading`),
textures (:mod:`.texture`), scene assembly and the soup layout (:mod:`.scene`), the appearance of regenerated
RGB (:mod:`.appearance`, :mod:`.looks`, :mod:`.uv_transfer`) and the regeneration job (:func:`render_release`:
the loop in :mod:`.job`, its settings :class:`RenderSettings` in :mod:`.settings`, file writers in
:mod:`.outputs`, the manifest in :mod:`.manifest`). Camera rigs are core: :mod:`trumans_vision.cameras`."""

from .raster import Fragments, interpolate, rasterize

__all__ = ["Fragments", "rasterize", "interpolate", "render_release", "RenderSettings"]


def __getattr__(name: str):
    if name == "render_release":  # imported on use: the job pulls in contact, IO and the release reader
        from .job import render_release

        return render_release
    if name == "RenderSettings":
        from .settings import RenderSettings

        return RenderSettings
    raise AttributeError(f"module 'trumans_vision.renderers' has no attribute {name!r}")
