"""Seeded per-segment look choices of regenerated RGB: a body palette or a body texture, room lights.

Every choice comes from :func:`segment_rng` (``numpy.random.default_rng([seed, crc32(segment name)])``), so
a segment looks the same in every view and every run; each choice has a JSON-able record for the
manifest.

* :func:`body_palette`: skin tone, top, bottom, shoes by body part, sleeve and trouser length.
* :func:`body_texture`: the body-model folder (the one holding ``SMPLX_*.npz``) has ``smplx_uv.obj`` (the
  SMPL-X UV layout: ``f v/vt`` with the model's faces) and ``textures/*.png|jpg``: one picked per segment.
* :func:`room_lighting`: ambient + one or two directional lights from above (world frame, y-up).
"""

from __future__ import annotations

import colorsys
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from trumans_vision._checks import DataError

__all__ = ["SKIN_TONES", "Lighting", "segment_rng", "body_palette", "body_texture", "room_lighting"]

SKIN_TONES = ((0.96, 0.80, 0.69), (0.93, 0.73, 0.60), (0.85, 0.64, 0.50), (0.74, 0.54, 0.40),
              (0.60, 0.42, 0.30), (0.45, 0.31, 0.21), (0.33, 0.22, 0.15))


def segment_rng(seed: int, segment: str) -> np.random.Generator:
    """The per-segment generator of every appearance choice."""
    return np.random.default_rng([int(seed) & 0xFFFFFFFF, zlib.crc32(segment.encode())])


@dataclass
class Lighting:
    """``ambient`` in [0, 1]; ``directions`` (L, 3) unit vectors TOWARDS the lights, world frame (y-up);
    ``intensities`` (L,)."""

    ambient: float
    directions: np.ndarray
    intensities: np.ndarray

    def record(self) -> dict:
        return {"ambient": round(float(self.ambient), 6), "directions": np.round(self.directions, 6).tolist(),
                "intensities": np.round(self.intensities, 6).tolist()}


def room_lighting(rng: np.random.Generator) -> Lighting:
    """Ambient 0.3-0.45 plus one or two directional lights 35-80 degrees above the horizon."""
    n = int(rng.integers(1, 3))
    az = rng.uniform(0, 2 * np.pi, n)
    el = np.radians(rng.uniform(35, 80, n))
    d = np.stack([np.cos(el) * np.cos(az), np.sin(el), np.cos(el) * np.sin(az)], 1)
    ambient = float(rng.uniform(0.3, 0.45))
    inten = rng.uniform(0.5, 1.0, n)
    inten *= (1.0 - ambient) / inten.sum() * rng.uniform(0.85, 1.1)
    return Lighting(ambient, d, inten)


def _hsv(h, s, v) -> tuple[float, float, float]:
    return tuple(float(x) for x in colorsys.hsv_to_rgb(h % 1.0, s, v))


def body_palette(rng: np.random.Generator, parts: dict[str, np.ndarray], num_vertices: int
                 ) -> tuple[np.ndarray, dict]:
    """Per-vertex colours (V, 3) float32 by body part and the choices made (for the manifest).

    ``parts``: :func:`trumans_vision.body.parts.body_part_vertices` of the body model.
    """
    skin = np.clip(np.asarray(SKIN_TONES[int(rng.integers(len(SKIN_TONES)))]) * rng.uniform(0.95, 1.05), 0, 1)
    top = _hsv(rng.uniform(), rng.uniform(0.15, 0.8), rng.uniform(0.25, 0.9))
    bottom = (_hsv(rng.uniform(0.55, 0.65), rng.uniform(0.3, 0.7), rng.uniform(0.2, 0.55)) if rng.uniform() < 0.5
              else _hsv(rng.uniform(), rng.uniform(0.0, 0.5), rng.uniform(0.15, 0.7)))
    shoes = _hsv(rng.uniform(), rng.uniform(0.0, 0.3), float(rng.choice([0.12, 0.25, 0.9])))
    long_sleeves, trousers = bool(rng.uniform() < 0.6), bool(rng.uniform() < 0.7)
    col = np.tile(np.asarray(skin, np.float32), (num_vertices, 1))

    def paint(names, c):
        for n in names:
            col[parts[n]] = c

    paint(["torso"] + (["left_arm", "right_arm"] if long_sleeves else []), top)
    paint(["buttocks", "left_thigh", "right_thigh"] + (["left_leg", "right_leg"] if trousers else []), bottom)
    paint(["left_foot", "right_foot"], shoes)
    rec = {"skin": np.round(skin, 4).tolist(), "top": np.round(top, 4).tolist(),
           "bottom": np.round(bottom, 4).tolist(), "shoes": np.round(shoes, 4).tolist(),
           "long_sleeves": long_sleeves, "trousers": trousers}
    return col, rec


def body_texture(body_model, rng: np.random.Generator, faces: np.ndarray):
    """(corner_uv (F, 3, 2), texture path) from the body-model folder, or None when it has none."""
    from trumans_vision.io.textured import read_textured_mesh

    folder = Path(body_model.model_file).parent
    uv_obj = folder / "smplx_uv.obj"
    texs = sorted(p for p in (folder / "textures").glob("*") if p.suffix.lower() in (".png", ".jpg", ".jpeg"))
    if not uv_obj.is_file() or not texs:
        return None
    m = read_textured_mesh(uv_obj)
    if m.faces.shape != faces.shape or not np.array_equal(m.faces, faces):
        raise DataError(f"{uv_obj}: UV layout faces differ from the body model's {len(faces)} faces")
    if np.isnan(m.corner_uv).any():
        raise DataError(f"{uv_obj}: some faces have no texture coordinates")
    return m.corner_uv, texs[int(rng.integers(len(texs)))]
