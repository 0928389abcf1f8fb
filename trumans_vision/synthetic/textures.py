"""Textured twins of a synthetic release's meshes, as ``tools/blender_export_gltf.py`` would write them.

For every ``Scene_mesh/<scene>.obj``, ``Object_chairs/Object_mesh/<name>.obj`` and
``Object_all/Object_mesh/<name>.obj`` of a release, writes ``<out>/<same path>.glb``: the same triangles
(positions unchanged) with box-projected UVs (each face projected along its dominant normal axis) and
procedural textures: wooden planks on upward faces of the scene, patterned plaster on its walls, a plain
base colour (no texture) on downward faces, wood on chairs, a coloured checker on other objects.
Deterministic for a seed.

Example::

    write_synth_textures("synth_release", "synth_textures")       # or: trumans-vision synth ... --textures DIR
    # then: trumans-vision render synth_release out --scene-textures synth_textures
"""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np

__all__ = ["write_synth_textures", "box_uvs", "plank_texture", "plaster_texture", "checker_texture"]


def box_uvs(vertices: np.ndarray, faces: np.ndarray, scale: float) -> np.ndarray:
    """Per-corner UVs (F, 3, 2) float32: each face projected along its dominant normal axis, ``scale`` m
    per UV unit."""
    v = np.asarray(vertices, np.float64)[faces]                            # (F, 3, 3)
    n = np.abs(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]))
    axis = n.argmax(1)
    keep = np.array([[2, 1], [0, 2], [0, 1]])[axis]                        # x-facing: (z, y); y: (x, z); z: (x, y)
    uv = np.take_along_axis(v, np.broadcast_to(keep[:, None, :], (len(v), 3, 2)), 2)
    return (uv / scale).astype(np.float32)


def _noise(rng, shape, smooth: int) -> np.ndarray:
    import cv2

    x = rng.standard_normal(shape).astype(np.float32)
    k = int(4 * smooth) + 1
    big = cv2.GaussianBlur(np.pad(x, k, mode="wrap"), (0, 0), smooth)     # padded by wrapping: tiles seamlessly
    return big[k:-k, k:-k]


def plank_texture(rng: np.random.Generator, size: int = 256, base=(0.62, 0.44, 0.28)) -> np.ndarray:
    """Wooden planks along u, (size, size, 3) uint8, tiling."""
    planks = 4
    row = np.arange(size) * planks // size
    tone = rng.uniform(0.8, 1.15, planks)[row][:, None]
    grain = 0.06 * _noise(rng, (size, size), 1.5) + 0.04 * np.sin(np.arange(size) * 0.35)[None, :]
    seam = (np.arange(size) % (size // planks) < 2)[:, None] * -0.35
    g = np.clip(tone * (1 + grain) + seam, 0, 1.3)
    return np.clip(np.asarray(base)[None, None] * g[..., None] * 255, 0, 255).astype(np.uint8)


def plaster_texture(rng: np.random.Generator, size: int = 256, base=(0.86, 0.84, 0.78)) -> np.ndarray:
    """Light plaster with a diamond pattern, (size, size, 3) uint8, tiling."""
    i = np.arange(size)
    diamonds = ((i[:, None] + i[None, :]) // (size // 4) + (i[:, None] - i[None, :]) // (size // 4)) % 2
    tint = np.where(diamonds[..., None] == 0, 1.0, 0.9) * np.asarray(rng.uniform(0.9, 1.0, 3))
    g = tint * (1 + 0.04 * _noise(rng, (size, size), 2.0)[..., None])
    return np.clip(np.asarray(base) * g * 255, 0, 255).astype(np.uint8)


def checker_texture(rng: np.random.Generator, size: int = 128, cells: int = 4) -> np.ndarray:
    """Checker of two random colours, (size, size, 3) uint8, tiling."""
    a, b = rng.uniform(0.2, 0.95, 3), rng.uniform(0.1, 0.6, 3)
    i = np.arange(size) * cells // size
    m = ((i[:, None] + i[None, :]) % 2 == 0)[..., None]
    return (np.where(m, a, b) * 255).astype(np.uint8)


def _twin(mesh, kind: str, rng: np.random.Generator):
    from trumans_vision.io.textured import Material, TexturedMesh

    v, f = mesh.vertices.astype(np.float32), mesh.faces
    if kind == "scene":
        cuv = box_uvs(v, f, 1.0)
        e = v[f].astype(np.float64)
        ny = np.cross(e[:, 1] - e[:, 0], e[:, 2] - e[:, 0])
        ny = ny[:, 1] / np.maximum(np.linalg.norm(ny, axis=1), 1e-12)
        mat = np.where(ny > 0.7, 0, np.where(ny < -0.7, 2, 1)).astype(np.int32)
        mats = [Material("floor", np.ones(3, np.float32), plank_texture(rng)),
                Material("wall", np.ones(3, np.float32), plaster_texture(rng)),
                Material("underside", np.asarray(rng.uniform(0.4, 0.8, 3), np.float32))]
    else:
        cuv = box_uvs(v, f, 0.25)
        mat = np.zeros(len(f), np.int32)
        tex = plank_texture(rng, 128, base=rng.uniform(0.35, 0.7, 3)) if kind == "chair" else checker_texture(rng)
        mats = [Material(kind, np.ones(3, np.float32), tex)]
    return TexturedMesh(v, f, cuv, mat, mats)


def write_synth_textures(release_root: str | Path, out: str | Path, *, seed: int = 0) -> list[Path]:
    """Write the ``.glb`` twins of every scene and object mesh of ``release_root`` into ``out``; returns
    the paths written."""
    from trumans_vision.io import read_obj
    from trumans_vision.io.textured import write_textured_gltf

    root, out = Path(release_root), Path(out)
    written = []
    for rel, kind in (("Scene_mesh", "scene"), ("Object_chairs/Object_mesh", "chair"),
                      ("Object_all/Object_mesh", "object")):
        for p in sorted((root / rel).glob("*.obj")):
            rng = np.random.default_rng([seed, zlib.crc32(f"{rel}/{p.name}".encode())])
            written.append(write_textured_gltf(out / rel / f"{p.stem}.glb", _twin(read_obj(p), kind, rng)))
    return written
