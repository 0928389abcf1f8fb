"""The synthetic release's geometry files: ``Scene_mesh/<scene>.obj``, the occupancy grids
``Scene/<scene>.npy`` (300, 100, 400) and their pictures, the chair meshes and point sets, the Object_all
meshes, and the static scene of a segment (coloured triangle soup for the video). Shapes come from
:mod:`.shapes`."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from . import shapes as sc
from .arrays import save_npy
from .layout import AUG_CHAIR, COLORS, NUM_CHAIRS, STOOL, USED_CHAIR
from .video import face_colors

__all__ = ["ry", "rigid", "euler_xyz", "chair_shapes", "write_meshes", "static_scene"]


def ry(a: float) -> np.ndarray:
    """(3, 3) rotation by ``a`` radians about world y."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rigid(R: np.ndarray, t) -> np.ndarray:
    """(4, 4) column-form transform from R (3, 3) and t (3,)."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def euler_xyz(e) -> np.ndarray:
    """R = Rz Ry Rx (extrinsic xyz, Blender 'XYZ')."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("xyz", e).as_matrix()


def chair_shapes(rng, seat_height: float, seat_depth: float, back_thickness: float) -> list[sc.ChairShape]:
    """The 35 chair shapes of object_list: random ones, the used chair and its augmented copy fitted to the
    sitting motion, and a stool."""
    shapes = []
    for _ in range(NUM_CHAIRS):
        shapes.append(sc.ChairShape(seat_height=float(rng.uniform(0.42, 0.5)), seat_width=float(rng.uniform(0.4, 0.55)),
                                    seat_depth=float(rng.uniform(0.38, 0.5)), back_height=float(rng.uniform(0.3, 0.55)),
                                    back_thickness=0.04, leg=float(rng.uniform(0.03, 0.05))))
    shapes[USED_CHAIR] = sc.ChairShape(seat_height=seat_height, seat_width=0.5, seat_depth=seat_depth,
                                       back_height=0.45, back_thickness=back_thickness, leg=0.04)
    shapes[AUG_CHAIR] = sc.ChairShape(seat_height=seat_height, seat_width=0.5, seat_depth=seat_depth,
                                      back_height=0.62, back_thickness=back_thickness, leg=0.055)
    shapes[STOOL] = sc.ChairShape(seat_height=0.5, seat_width=0.36, seat_depth=0.36, back_height=0.0, leg=0.04)
    return shapes


def write_meshes(out: Path, rng: np.random.Generator, rooms: dict[str, list], object_list: list[str],
                 shapes: list, meshes_all: dict) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Scene meshes, grids and pictures of ``rooms`` (scene -> pieces), chair meshes and point sets, and the
    Object_all meshes. Returns chair name -> (vertices, faces) in object coordinates."""
    import cv2

    from trumans_vision.io import atomic_write_bytes, atomic_write_text, write_obj

    for scene, pieces in rooms.items():
        v, f = sc.merge(pieces)
        write_obj(out / "Scene_mesh" / f"{scene}.obj", v, f)
        grid = sc.occupancy_from_boxes([p.box for p in pieces])
        save_npy(out / "Scene" / f"{scene}.npy", grid)
        ok, png = cv2.imencode(".png", sc.occupancy_picture(grid))
        atomic_write_bytes(out / "Scene_occ_render" / f"{scene}.png", png.tobytes())
        atomic_write_text(out / "Recordings_blend" / scene / "README.txt",
                          f"Placeholder: {scene}.blend (Blender scene, z-up) is not written by the synthetic "
                          "release; Blender files cannot be produced without Blender.\n")
    chair_meshes = {}
    for k, name in enumerate(object_list):
        v, f = sc.merge(sc.chair_pieces(shapes[k]))
        chair_meshes[name] = (v, f)
        write_obj(out / "Object_chairs" / "Object_mesh" / f"{name}.obj", v, f)
        save_npy(out / "Object_chairs" / "Object" / f"{name}.npy", sc.sample_surface(v, f, 1024, rng))
    for name, piece in meshes_all.items():
        write_obj(out / "Object_all" / "Object_mesh" / f"{name}.obj", *sc.merge([piece]))
    return chair_meshes


def static_scene(room: list, chairs: list, objs: list[str], chair_meshes: dict, objects: dict,
                 meshes_all: dict, *, kinds: bool = False) -> tuple[np.ndarray, ...]:
    """One segment's static soup: the ``room`` pieces, ``chairs`` [(name, world transform, colour kind)]
    and the Object_all ``objs`` at their poses -> vertices (V, 3), faces (F, 3), face colours (F, 3), and
    with ``kinds`` also (F,) int8 face kinds for the video's distractors (:mod:`.distractors`: the floor
    piece's upward faces FLOOR, the wall pieces' faces WALL, the rest OTHER)."""
    pieces_c = []
    for p in room:
        kind = "floor" if p.name == "floor" else ("table" if p.name.startswith("table") else "wall")
        pieces_c.append((p, COLORS[kind]))
    for name, Tc, kind in chairs:
        v, f = chair_meshes[name]
        pieces_c.append((sc.transform(sc.Piece(name, v.astype(np.float64), f), Tc), COLORS[kind]))
    for name in objs:
        o = objects[name]
        Tc = rigid(euler_xyz(o["rotation"]), o["location"])
        pieces_c.append((sc.transform(meshes_all[name], Tc), COLORS["object"]))
    v, f = sc.merge([p for p, _ in pieces_c])
    c = face_colors([(len(p.faces), col) for p, col in pieces_c])
    if not kinds:
        return v, f, c
    from .distractors import FLOOR, OTHER, WALL

    k = []
    for p, _ in pieces_c:
        e = p.vertices[p.faces]
        up = np.cross(e[:, 1] - e[:, 0], e[:, 2] - e[:, 0])[:, 1] > 0
        code = FLOOR if p.name == "floor" else (WALL if p.name.startswith("wall") else OTHER)
        k.append(np.where(up, code, OTHER) if code == FLOOR else np.full(len(p.faces), code))
    return v, f, c, np.concatenate(k).astype(np.int8)
