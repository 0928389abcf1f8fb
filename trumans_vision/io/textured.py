"""Textured meshes: glTF / GLB (through trimesh) and OBJ + MTL (``map_Kd``), read into one form.

A :class:`TexturedMesh` keeps texture coordinates PER FACE CORNER (``corner_uv (F, 3, 2)``), so UV seams
need no vertex splitting and a mesh's faces stay the faces of the file. UV convention (OBJ's, and
trimesh's for glTF too): ``u`` to the right, ``v`` UP, so texel row 0 of the image is at ``v = 1``;
coordinates outside [0, 1] repeat (glTF's default sampler). Colours are display (sRGB) values in [0, 1];
a material's colour multiplies its texture (glTF ``baseColorFactor``; OBJ ``Kd`` is used only when the
material has no ``map_Kd``, as most viewers do).

Axes: ``up="y"`` keeps the file's coordinates (glTF is y-up by its specification, and Blender's glTF and
OBJ exporters write y-up by default); ``up="z"`` reads raw Blender (z-up) coordinates and maps them to
the TRUMANS release frame, ``(x, y, z)_zup -> (x, z, -y)_yup``.

Example::

    m = read_textured_mesh("Textured/Scene_mesh/<scene>.glb")
    m.corner_uv.shape, m.face_material.shape, [mat.name for mat in m.materials]
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._checks import DataError, UsageError, check_choice
from .atomic import atomic_write, atomic_write_text

__all__ = ["Material", "TexturedMesh", "read_textured_mesh", "write_textured_obj", "write_textured_gltf",
           "TEXTURED_SUFFIXES", "ZUP_TO_YUP"]

TEXTURED_SUFFIXES = (".glb", ".gltf", ".obj")
ZUP_TO_YUP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # row-vector: p_yup = R @ p_zup


@dataclass
class Material:
    """``name``; ``color`` (3,) float32 in [0, 1] (multiplies the texture); ``texture`` (H, W, 3) uint8 RGB
    (row 0 = top of the image = ``v = 1``) or None."""

    name: str
    color: np.ndarray
    texture: np.ndarray | None = None


@dataclass
class TexturedMesh:
    """``vertices`` (V, 3) float32 m (y-up); ``faces`` (F, 3) int64; ``corner_uv`` (F, 3, 2) float32 (NaN
    where a face has no UV); ``face_material`` (F,) int32 index into ``materials`` (-1 = none)."""

    vertices: np.ndarray
    faces: np.ndarray
    corner_uv: np.ndarray
    face_material: np.ndarray
    materials: list[Material] = field(default_factory=list)


def read_textured_mesh(path: str | Path, *, up: str = "y") -> TexturedMesh:
    """Read a ``.glb`` / ``.gltf`` (trimesh) or ``.obj`` (+ its ``.mtl`` and ``map_Kd`` images) file.

    ``up``: ``"y"`` (as stored) or ``"z"`` (Blender axes, mapped to y-up). Errors name the file.
    """
    check_choice("up", up, ("y", "z"))
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: textured mesh not found")
    suffix = path.suffix.lower()
    check_choice("path suffix", suffix, TEXTURED_SUFFIXES)
    m = _read_obj(path) if suffix == ".obj" else _read_gltf(path)
    if len(m.faces) == 0:
        raise DataError(f"{path}: textured mesh has no faces")
    if not np.isfinite(m.vertices).all():
        raise DataError(f"{path}: textured mesh has non-finite vertices")
    if up == "z":
        m.vertices = (m.vertices.astype(np.float64) @ ZUP_TO_YUP.T).astype(np.float32)
    return m


# ------------------------------------------------------------------------------------------------ OBJ
def _read_image(path: Path, what: Path) -> np.ndarray:
    from .images import read_rgb

    if not path.is_file():
        raise DataError(f"{what}: texture {path} not found")
    return read_rgb(path).permute(1, 2, 0).contiguous().numpy()  # verified read (DataError naming the file)


def _read_mtl(path: Path) -> list[Material]:
    mats: list[Material] = []
    with open(path, encoding="utf-8", errors="replace") as f:
        for lineno, line in enumerate(f, 1):
            tok = line.split()
            if not tok:
                continue
            if tok[0] == "newmtl":
                mats.append(Material(" ".join(tok[1:]), np.ones(3, np.float32)))
            elif tok[0] in ("Kd", "map_Kd") and not mats:
                raise DataError(f"{path}:{lineno}: {tok[0]} before any newmtl")
            elif tok[0] == "Kd":
                try:
                    mats[-1].color = np.asarray([float(x) for x in tok[1:4]], np.float32)
                except ValueError:
                    raise DataError(f"{path}:{lineno}: bad Kd line") from None
            elif tok[0] == "map_Kd" and len(tok) > 1:
                mats[-1].texture = _read_image(path.parent / tok[-1], path)   # options (-s, -o ...) ignored
    for mat in mats:
        if mat.texture is not None:
            mat.color = np.ones(3, np.float32)
    return mats


def _read_obj(path: Path) -> TexturedMesh:
    verts, uvs, faces, fuv, fmat = [], [], [], [], []
    mats: list[Material] = []
    current = -1
    with open(path, encoding="utf-8", errors="replace") as f:
        for lineno, line in enumerate(f, 1):
            tok = line.split()
            if not tok:
                continue
            try:
                if tok[0] == "v":
                    verts.append([float(x) for x in tok[1:4]])
                elif tok[0] == "vt":
                    uvs.append([float(x) for x in tok[1:3]])
                elif tok[0] == "f":
                    corners = [c.split("/") for c in tok[1:]]
                    vi = [int(c[0]) for c in corners]
                    ti = [int(c[1]) if len(c) > 1 and c[1] else 0 for c in corners]
                    nv, nt = len(verts), len(uvs)
                    vi = [i - 1 if i > 0 else nv + i for i in vi]
                    ti = [(i - 1 if i > 0 else nt + i) if i else -1 for i in ti]
                    for k in range(1, len(vi) - 1):
                        faces.append([vi[0], vi[k], vi[k + 1]])
                        fuv.append([ti[0], ti[k], ti[k + 1]])
                        fmat.append(current)
                elif tok[0] == "mtllib":
                    mtl = path.parent / " ".join(tok[1:])
                    if not mtl.is_file():
                        raise DataError(f"{path}:{lineno}: material library {mtl} not found")
                    mats.extend(_read_mtl(mtl))
                elif tok[0] == "usemtl":
                    name = " ".join(tok[1:])
                    current = next((i for i, m in enumerate(mats) if m.name == name), -1)
                    if current < 0:
                        raise DataError(f"{path}:{lineno}: material {name!r} is not in the material library")
            except DataError:
                raise
            except (ValueError, IndexError):
                raise DataError(f"{path}:{lineno}: bad {tok[0]} line") from None
    v = np.asarray(verts, np.float32).reshape(-1, 3)
    fa = np.asarray(faces, np.int64).reshape(-1, 3)
    ti = np.asarray(fuv, np.int64).reshape(-1, 3)
    if fa.size and (fa.min() < 0 or fa.max() >= len(v)):
        raise DataError(f"{path}: face index out of range (mesh has {len(v)} vertices)")
    if ti.size and ti.max() >= len(uvs):
        raise DataError(f"{path}: texture-coordinate index out of range ({len(uvs)} vt lines)")
    uv = np.concatenate([np.asarray(uvs, np.float32).reshape(-1, 2), np.full((1, 2), np.nan, np.float32)])
    corner = uv[np.where(ti < 0, len(uv) - 1, ti)]
    corner[(ti < 0).any(1)] = np.nan
    return TexturedMesh(v, fa, corner.astype(np.float32), np.asarray(fmat, np.int32), mats)


def write_textured_obj(path: str | Path, mesh: TexturedMesh) -> Path:
    """Write ``mesh`` as OBJ + MTL (``<stem>.mtl``) + one PNG per textured material (``<stem>_<i>.png``)."""
    import cv2

    path = Path(path)
    stem = path.stem
    mtl = [f"newmtl m{i}\nKd {m.color[0]:.6f} {m.color[1]:.6f} {m.color[2]:.6f}\n"
           + (f"map_Kd {stem}_{i}.png\n" if m.texture is not None else "") for i, m in enumerate(mesh.materials)]
    for i, m in enumerate(mesh.materials):
        if m.texture is not None:
            with atomic_write(path.with_name(f"{stem}_{i}.png")) as tmp:
                if not cv2.imwrite(str(tmp), np.ascontiguousarray(m.texture[:, :, ::-1])):
                    raise OSError(f"{path}: cannot write texture")
    atomic_write_text(path.with_name(f"{stem}.mtl"), "".join(mtl))
    lines = [f"mtllib {stem}.mtl"] + [f"v {a:.7g} {b:.7g} {c:.7g}" for a, b, c in mesh.vertices]
    uv = mesh.corner_uv.reshape(-1, 2)
    lines += [f"vt {a:.8g} {b:.8g}" for a, b in np.nan_to_num(uv)]
    last = None
    for f, (tri, mat) in enumerate(zip(mesh.faces + 1, mesh.face_material)):
        if mat != last and mat >= 0:
            lines.append(f"usemtl m{mat}")
            last = mat
        if np.isnan(mesh.corner_uv[f]).any():
            lines.append(f"f {tri[0]} {tri[1]} {tri[2]}")
        else:
            lines.append("f " + " ".join(f"{tri[k]}/{3 * f + k + 1}" for k in range(3)))
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path


# ----------------------------------------------------------------------------------------------- glTF
def _read_gltf(path: Path) -> TexturedMesh:
    import trimesh

    try:
        scene = trimesh.load(str(path), force="scene", process=False)
    except Exception as e:  # trimesh raises many kinds on broken files
        raise DataError(f"{path}: cannot read glTF ({type(e).__name__}: {e})") from None
    verts, faces, corner, fmat, mats = [], [], [], [], []
    n = 0
    mat_index: dict[int, int] = {}
    for node in scene.graph.nodes_geometry:
        T, gname = scene.graph[node]
        g = scene.geometry[gname]
        if not isinstance(g, trimesh.Trimesh) or len(g.faces) == 0:
            continue
        v = np.asarray(g.vertices, np.float64) @ T[:3, :3].T + T[:3, 3]
        f = np.asarray(g.faces, np.int64)
        vis = g.visual
        uv = getattr(vis, "uv", None)
        if uv is not None and len(uv) == len(v):
            corner.append(np.asarray(uv, np.float32)[:, :2][f])
        else:
            corner.append(np.full((len(f), 3, 2), np.nan, np.float32))
        mat = getattr(vis, "material", None)
        if mat is None:
            mid = -1
        else:
            if id(mat) not in mat_index:
                mat_index[id(mat)] = len(mats)
                mats.append(_gltf_material(mat, len(mats)))
            mid = mat_index[id(mat)]
        verts.append(v.astype(np.float32))
        faces.append(f + n)
        fmat.append(np.full(len(f), mid, np.int32))
        n += len(v)
    if not faces:
        raise DataError(f"{path}: glTF holds no triangle mesh")
    return TexturedMesh(np.concatenate(verts), np.concatenate(faces), np.concatenate(corner),
                        np.concatenate(fmat), mats)


def _gltf_material(mat, i: int) -> Material:
    name = getattr(mat, "name", None) or f"material_{i}"
    tex = getattr(mat, "baseColorTexture", None)
    if tex is None:
        tex = getattr(mat, "image", None)
    color = getattr(mat, "baseColorFactor", None)
    if color is None:
        color = getattr(mat, "main_color", None)
    col = np.ones(3, np.float32) if color is None else np.asarray(color, np.float64)[:3]
    if col.max() > 1.0:      # trimesh keeps factors as uint8 0..255
        col = col / 255.0
    texture = None
    if tex is not None:
        texture = np.ascontiguousarray(np.asarray(tex.convert("RGB"), np.uint8))
    return Material(str(name), col.astype(np.float32), texture)


def write_textured_gltf(path: str | Path, mesh: TexturedMesh) -> Path:
    """Write ``mesh`` as ``.glb`` / ``.gltf`` through trimesh: one primitive per material, vertices split
    per face corner (positions unchanged), textures embedded as PNG."""
    import trimesh
    from PIL import Image

    path = Path(path)
    scene = trimesh.Scene()
    mids = np.unique(mesh.face_material)
    for mid in mids:
        sel = np.flatnonzero(mesh.face_material == mid)
        v = mesh.vertices[mesh.faces[sel]].reshape(-1, 3)
        f = np.arange(len(v), dtype=np.int64).reshape(-1, 3)
        uv = np.nan_to_num(mesh.corner_uv[sel].reshape(-1, 2))
        if mid >= 0:
            m = mesh.materials[mid]
            col = np.append(np.asarray(m.color, np.float64), 1.0)
            img = Image.fromarray(m.texture) if m.texture is not None else None
            mat = trimesh.visual.material.PBRMaterial(name=m.name, baseColorFactor=col, baseColorTexture=img,
                                                      metallicFactor=0.0, roughnessFactor=1.0)
            vis = trimesh.visual.TextureVisuals(uv=uv, material=mat)
        else:
            vis = None
        scene.add_geometry(trimesh.Trimesh(v, f, visual=vis, process=False), geom_name=f"part_{int(mid) + 1}")
    data = scene.export(file_type=path.suffix.lower().lstrip("."))
    if isinstance(data, dict):     # .gltf: JSON + side buffers; embed is the default in trimesh for .glb only
        raise UsageError(f"{path}: write .glb (one self-contained file)")
    with atomic_write(path) as tmp:
        tmp.write_bytes(data)
    return path
