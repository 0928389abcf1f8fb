"""trumans-vision: TRUMANS frames and labels without Blender, in one sample schema with 3DPW, RICH and DAMON."""

__version__ = "0.1.0"

from .warning_format import install as _install_warning_format

_install_warning_format()  # this package's warnings print as one line (trumans_vision.warning_format)
