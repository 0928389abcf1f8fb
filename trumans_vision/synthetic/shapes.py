"""Procedural geometry for the synthetic TRUMANS release: closed boxes and cylinders, box rooms, chairs,
tables, small objects, occupancy grids and their top-down pictures.

Every piece is a closed, outward-facing triangle mesh (watertight), so generalized winding numbers are
1 inside and 0 outside each piece. Units metres, y-up, floor at y = 0. Meshes are (V, 3) float32
vertices and (F, 3) int64 faces.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "Piece", "box", "cylinder", "merge", "room_pieces", "table_pieces", "chair_pieces", "ChairShape",
    "sample_surface", "occupancy_from_boxes", "occupancy_picture", "transform",
]

# unit cube corners and outward CCW triangles (right-handed, normals point out)
_CUBE_V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                    [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], dtype=np.float64)
_CUBE_F = np.array([[0, 2, 1], [0, 3, 2],      # z = 0 (normal -z)
                    [4, 5, 6], [4, 6, 7],      # z = 1 (+z)
                    [0, 1, 5], [0, 5, 4],      # y = 0 (-y)
                    [3, 7, 6], [3, 6, 2],      # y = 1 (+y)
                    [0, 4, 7], [0, 7, 3],      # x = 0 (-x)
                    [1, 2, 6], [1, 6, 5]],     # x = 1 (+x)
                   dtype=np.int64)


@dataclass
class Piece:
    """One closed mesh component: vertices (V, 3) float64, faces (F, 3) int64, a name, and its
    axis-aligned box (lo, hi) when it is a box (used for exact voxelisation)."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    box: tuple[np.ndarray, np.ndarray] | None = field(default=None)


def box(name: str, lo, hi) -> Piece:
    """Closed axis-aligned box from corner ``lo`` (3,) to ``hi`` (3,), 8 vertices, 12 outward triangles."""
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    return Piece(name, lo + _CUBE_V * (hi - lo), _CUBE_F.copy(), (lo, hi))


def cylinder(name: str, base_center, radius: float, height: float, n: int = 20) -> Piece:
    """Closed upright (y) cylinder with caps: 2n + 2 vertices, 4n outward triangles."""
    c = np.asarray(base_center, np.float64)
    a = 2 * math.pi * np.arange(n) / n
    ring = np.stack([radius * np.sin(a), np.zeros(n), radius * np.cos(a)], 1)
    v = np.concatenate([c + ring, c + ring + [0, height, 0], [c, c + [0, height, 0]]])
    bc, tc = 2 * n, 2 * n + 1
    f = []
    for i in range(n):
        j = (i + 1) % n
        f += [[i, j, n + j], [i, n + j, n + i],  # side: outward for angles increasing about +y
              [bc, j, i], [tc, n + i, n + j]]
    f = np.asarray(f, np.int64)
    # make the side outward whatever the angle direction: check one face normal against the radial
    p = v[f[0]]
    nrm = np.cross(p[1] - p[0], p[2] - p[0])
    if np.dot(nrm, (p.mean(0) - c) * [1, 0, 1]) < 0:
        f = f[:, ::-1].copy()
    return Piece(name, v, f)


def transform(piece: Piece, T: np.ndarray, name: str | None = None) -> Piece:
    """Apply a column-form rigid transform (4, 4) to a piece (its box is dropped)."""
    v = piece.vertices @ T[:3, :3].T + T[:3, 3]
    return Piece(name or piece.name, v, piece.faces.copy(), None)


def merge(pieces: list[Piece]) -> tuple[np.ndarray, np.ndarray]:
    """Concatenate pieces into one mesh: vertices (V, 3) float32, faces (F, 3) int64."""
    vs, fs, off = [], [], 0
    for p in pieces:
        vs.append(p.vertices)
        fs.append(p.faces + off)
        off += len(p.vertices)
    return np.concatenate(vs).astype(np.float32), np.concatenate(fs).astype(np.int64)


def room_pieces(x: tuple[float, float], z: tuple[float, float], *, height: float = 2.6,
                wall: float = 0.1, floor: float = 0.1) -> list[Piece]:
    """A box room: a floor slab (top face at y = 0) and four wall slabs around [x0, x1] x [z0, z1]."""
    (x0, x1), (z0, z1) = x, z
    w = wall
    return [
        box("floor", [x0 - w, -floor, z0 - w], [x1 + w, 0.0, z1 + w]),
        box("wall_x0", [x0 - w, 0.0, z0 - w], [x0, height, z1 + w]),
        box("wall_x1", [x1, 0.0, z0 - w], [x1 + w, height, z1 + w]),
        box("wall_z0", [x0, 0.0, z0 - w], [x1, height, z0]),
        box("wall_z1", [x0, 0.0, z1], [x1, height, z1 + w]),
    ]


def table_pieces(x: tuple[float, float], z: tuple[float, float], top: float, *, thickness: float = 0.04,
                 leg: float = 0.05) -> list[Piece]:
    """A table: top slab [x0,x1] x [top - thickness, top] x [z0,z1] and four legs from the floor to it."""
    (x0, x1), (z0, z1) = x, z
    out = [box("table_top", [x0, top - thickness, z0], [x1, top, z1])]
    for i, (lx, lz) in enumerate([(x0 + 0.03, z0 + 0.03), (x1 - 0.03 - leg, z0 + 0.03),
                                   (x0 + 0.03, z1 - 0.03 - leg), (x1 - 0.03 - leg, z1 - 0.03 - leg)]):
        out.append(box(f"table_leg{i}", [lx, 0.0, lz], [lx + leg, top - thickness, lz + leg]))
    return out


@dataclass(frozen=True)
class ChairShape:
    """Chair dimensions (m). Object frame: origin on the floor under the seat centre, y up, the sitter
    faces +z, the backrest is at -z."""

    seat_height: float = 0.45
    seat_width: float = 0.46
    seat_depth: float = 0.44
    seat_thickness: float = 0.04
    back_height: float = 0.45
    back_thickness: float = 0.04
    leg: float = 0.04


def chair_pieces(s: ChairShape) -> list[Piece]:
    """Seat slab, four legs (floor to seat underside) and a backrest on the seat's back edge."""
    hw, hd = s.seat_width / 2, s.seat_depth / 2
    y0 = s.seat_height - s.seat_thickness
    out = [box("seat", [-hw, y0, -hd], [hw, s.seat_height, hd])]
    for i, (lx, lz) in enumerate([(-hw, -hd), (hw - s.leg, -hd), (-hw, hd - s.leg), (hw - s.leg, hd - s.leg)]):
        out.append(box(f"leg{i}", [lx, 0.0, lz], [lx + s.leg, y0, lz + s.leg]))
    if s.back_height > 0:
        out.append(box("back", [-hw, s.seat_height, -hd], [hw, s.seat_height + s.back_height,
                                                             -hd + s.back_thickness]))
    return out


def sample_surface(vertices: np.ndarray, faces: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points (n, 3) float32 uniformly on the surface (area-weighted), deterministic for ``rng``."""
    tri = np.asarray(vertices, np.float64)[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    idx = rng.choice(len(faces), size=n, p=area / area.sum())
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    t = tri[idx]
    return (t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])).astype(np.float32)


def occupancy_from_boxes(boxes, *, shape=(300, 100, 400), origin=(-3.0, 0.0, -4.0),
                         voxel: float = 0.02) -> np.ndarray:
    """(300, 100, 400) bool grid: a voxel is occupied when its centre lies inside one of the boxes.

    Voxel (i, j, k) covers origin + [i, i+1) * voxel along x (j along y, k along z); point -> voxel is
    floor((p - origin) / voxel), the release's mapping.
    """
    g = np.zeros(shape, dtype=bool)
    o = np.asarray(origin, np.float64)
    for lo, hi in boxes:
        a = np.ceil((np.asarray(lo) - o) / voxel - 0.5).astype(int)
        b = np.floor((np.asarray(hi) - o) / voxel - 0.5).astype(int) + 1
        a = np.clip(a, 0, shape)
        b = np.clip(b, 0, shape)
        if np.all(b > a):
            g[a[0]:b[0], a[1]:b[1], a[2]:b[2]] = True
    return g


def occupancy_picture(grid: np.ndarray) -> np.ndarray:
    """Top-down picture (400, 300) uint8 of a grid: rows = z, columns = x, brightness = tallest occupied y."""
    occ = grid.any(axis=1)
    top = np.where(occ, grid.shape[1] - np.argmax(grid[:, ::-1, :], axis=1), 0)
    img = (255 * top / grid.shape[1]).astype(np.uint8)
    return np.ascontiguousarray(img.T)
