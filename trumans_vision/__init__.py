"""trumans-vision: TRUMANS frames and labels without Blender, in one sample schema with 3DPW, RICH and DAMON."""

__version__ = "0.1.0"
