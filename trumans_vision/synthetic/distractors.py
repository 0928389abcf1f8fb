"""Texture edges that no geometry has, painted into the synthetic videos only (never into the meshes): a
checker floor and posters on the walls. They make a video whose image edges are not all geometric edges,
so a calibration that scores geometry edges against video edges (``trumans-vision calibrate``) is tested
against distractors, as on the real videos (floor tiles, pictures, rugs).

Per pixel the painter needs the surface point in the world (from the rasterizer's depth), the face's
kind (:data:`FLOOR`, :data:`WALL` or :data:`OTHER`, from :func:`trumans_vision.synthetic.meshes.static_scene`)
and the room's interior box. World y-up metres, floor at y = 0.

Example::

    d = Distractors.for_room((-2.5, 2.5), (-3.0, 3.0))
    rgb = d.paint(rgb, world_points, kinds_per_pixel)      # (H, W, 3) float in [0, 1]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["OTHER", "FLOOR", "WALL", "Poster", "Distractors"]

OTHER, FLOOR, WALL = 0, 1, 2
"""Face kinds: the painter touches only floor and wall faces."""


@dataclass(frozen=True)
class Poster:
    """A flat rectangle on the wall plane ``axis`` (0: x, 2: z) = ``plane`` m: ``along`` (lo, hi) m on the other
    horizontal axis, ``height`` (lo, hi) m, an RGB colour in [0, 1] and a darker inner frame ``border`` m wide."""

    axis: int
    plane: float
    along: tuple[float, float]
    height: tuple[float, float]
    colour: tuple[float, float, float]
    border: float = 0.06


_POSTER_COLOURS = ((0.85, 0.2, 0.15), (0.15, 0.35, 0.8), (0.95, 0.8, 0.2), (0.2, 0.65, 0.3))


@dataclass(frozen=True)
class Distractors:
    """A checker of ``cell`` m squares on the floor (dark squares at ``dark`` times the colour) and
    ``posters`` on the walls."""

    cell: float
    dark: float
    posters: tuple[Poster, ...]

    @classmethod
    def for_room(cls, x: tuple[float, float], z: tuple[float, float], *, cell: float = 0.5,
                 dark: float = 0.55) -> Distractors:
        """One poster on each of the four inner wall faces of the room [x0, x1] x [z0, z1], a third of the
        way along the wall, 0.9 m wide and 0.6 m tall from 1.1 m up."""
        (x0, x1), (z0, z1) = x, z
        posters = []
        for k, (axis, plane, lo, hi) in enumerate(((0, x0, z0, z1), (0, x1, z0, z1), (2, z0, x0, x1),
                                                   (2, z1, x0, x1))):
            c = lo + (hi - lo) / 3.0
            posters.append(Poster(axis, float(plane), (c - 0.45, c + 0.45), (1.1, 1.7), _POSTER_COLOURS[k]))
        return cls(float(cell), float(dark), tuple(posters))

    def paint(self, rgb: np.ndarray, world: np.ndarray, kind: np.ndarray) -> np.ndarray:
        """Paint the distractors into ``rgb`` (H, W, 3) float in [0, 1] (a new array is returned).

        world: (H, W, 3) float world points of the pixels (any value where ``kind`` is OTHER);
        kind: (H, W) int face kind per pixel (:data:`OTHER` where no surface).
        """
        out = np.array(rgb, dtype=np.float32, copy=True)
        floor = kind == FLOOR
        if floor.any():
            w = world[floor]
            odd = (np.floor(w[:, 0] / self.cell) + np.floor(w[:, 2] / self.cell)).astype(np.int64) % 2 == 1
            out[floor] *= np.where(odd, self.dark, 1.0).astype(np.float32)[:, None]
        wall = kind == WALL
        if wall.any():
            w = world[wall]
            col = out[wall]
            for p in self.posters:
                other = 2 - p.axis
                on = ((np.abs(w[:, p.axis] - p.plane) < 0.02) & (w[:, other] >= p.along[0])
                      & (w[:, other] <= p.along[1]) & (w[:, 1] >= p.height[0]) & (w[:, 1] <= p.height[1]))
                inner = (on & (w[:, other] >= p.along[0] + p.border) & (w[:, other] <= p.along[1] - p.border)
                         & (w[:, 1] >= p.height[0] + p.border) & (w[:, 1] <= p.height[1] - p.border))
                col[on] = 0.25 * np.asarray(p.colour, np.float32)
                col[inner] = np.asarray(p.colour, np.float32)
            out[wall] = col
        return out
