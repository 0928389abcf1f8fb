"""Appearance of regenerated RGB views: textured scenes and objects, body palettes or textures, room light.

Only the RGB of the rendered views changes; depth, segmentation, normals and contact always come from the
release's own meshes (``Scene_mesh`` / ``Object_*/Object_mesh`` OBJs), exactly as without appearance.

* **Textured scenes and objects** (``scene_textures=DIR``): a textured twin of a release mesh lies at the
  same relative path under ``DIR`` with the suffix ``.glb``, ``.gltf`` or ``.obj`` (+ ``.mtl``), e.g.
  ``DIR/Scene_mesh/<scene>.glb``, ``DIR/Object_chairs/Object_mesh/<name>.glb``,
  ``DIR/Object_all/Object_mesh/<name>.glb`` (``tools/blender_export_gltf.py`` writes them from the
  ``.blend`` files; y-up). Its UVs and materials are moved onto the release mesh face by face: a release
  face takes the UVs of the textured face with the same three corner positions (within ``tol``); faces
  with no such twin keep their flat colour, and a mesh with less than 99 % matched faces is reported.
* **Body**: ``"flat"`` (one colour, as before), ``"palette"`` (seeded per segment: skin tone, top,
  bottom, shoes by body part, sleeve and trouser length) or ``"texture"``: the body-model folder (the one
  holding ``SMPLX_*.npz``) has ``smplx_uv.obj`` (the SMPL-X UV layout: ``f v/vt`` with the model's faces)
  and ``textures/*.png|jpg`` (one picked per segment); without them it falls back to the palette.
* **Lighting**: ``"headlight"`` (the Lambert head light of :func:`shade_lambert`, default) or ``"room"``:
  ambient + one or two directional lights from above, seeded per segment, one-sided on camera-facing
  normals.

Every random choice comes from ``numpy.random.default_rng([seed, crc32(segment name)])``, so a segment
looks the same in every view and every run; :meth:`SegmentAppearance.record` is what the manifest stores.
"""

from __future__ import annotations

import colorsys
import logging
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from trumans_vision._checks import DataError, UsageError, check_choice

from .texture import MipTexture, TextureSet, shade_albedo

__all__ = ["BODY_LOOKS", "LIGHTINGS", "AppearanceOptions", "SegmentAppearance", "FrameAppearance", "Lighting",
           "transfer_uvs",
           "body_palette", "room_lighting", "find_textured_twin", "segment_rng", "shade_appearance"]

log = logging.getLogger(__name__)

BODY_LOOKS = ("flat", "palette", "texture")
LIGHTINGS = ("headlight", "room")
SKIN_TONES = ((0.96, 0.80, 0.69), (0.93, 0.73, 0.60), (0.85, 0.64, 0.50), (0.74, 0.54, 0.40),
              (0.60, 0.42, 0.30), (0.45, 0.31, 0.21), (0.33, 0.22, 0.15))
SUFFIXES = (".glb", ".gltf", ".obj")


@dataclass
class AppearanceOptions:
    """What the job asks for: ``scene_textures`` folder or None, ``body`` look, ``lighting``, ``seed``."""

    scene_textures: Path | None = None
    body: str = "flat"
    lighting: str = "headlight"
    seed: int = 0

    def __post_init__(self):
        check_choice("body", self.body, BODY_LOOKS)
        check_choice("lighting", self.lighting, LIGHTINGS)
        if self.scene_textures is not None:
            self.scene_textures = Path(self.scene_textures)
            if not self.scene_textures.is_dir():
                raise FileNotFoundError(f"{self.scene_textures}: scene-textures folder not found")

    @property
    def is_default(self) -> bool:
        """True when RGB is rendered exactly as without appearance options."""
        return self.scene_textures is None and self.body == "flat" and self.lighting == "headlight"

    def header(self) -> dict:
        """Manifest header entry (settings that must match to resume an output)."""
        return {"scene_textures": None if self.scene_textures is None else str(self.scene_textures.resolve()),
                "body": self.body, "lighting": self.lighting, "seed": int(self.seed)}


def segment_rng(seed: int, segment: str) -> np.random.Generator:
    """The per-segment generator of every appearance choice."""
    return np.random.default_rng([int(seed) & 0xFFFFFFFF, zlib.crc32(segment.encode())])


# --------------------------------------------------------------------------------------------- lighting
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


# ----------------------------------------------------------------------------------------------- body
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


def _body_texture(body_model, rng, faces: np.ndarray):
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


# ---------------------------------------------------------------------------------------- UV transfer
def find_textured_twin(folder: Path, rel_path: str) -> Path | None:
    """``folder/<rel_path with .glb | .gltf | .obj>`` if one exists (first in that order)."""
    stem = Path(rel_path).with_suffix("")
    for s in SUFFIXES:
        p = Path(folder) / stem.with_suffix(s)
        if p.is_file():
            return p
    return None


def transfer_uvs(vertices: np.ndarray, faces: np.ndarray, textured, *, tol: float = 1e-4, plane_tol: float = 1e-3):
    """Move a textured mesh's UVs and materials onto faces of an untextured mesh with the same triangles.

    A face matches when a textured face has the same three corner positions (each within ``tol`` m,
    in any order); its corners take that face's UVs. A face without such a twin (e.g. the other diagonal
    of a quad) takes the UV map of a textured face it lies on: coplanar within ``plane_tol`` m with its
    centroid inside that face, corners mapped by the face's affine UV map (exact where the surface's UVs
    are affine across both triangulations, as for planar projections). Returns ``corner_uv (F, 3, 2)``
    float32 (NaN where unmatched), ``material (F,)`` int32 (-1 unmatched) and the matched fraction.
    """
    from scipy.spatial import cKDTree

    tv = np.asarray(textured.vertices, np.float32)
    _, cls = np.unique(tv, axis=0, return_inverse=True)                   # seam copies share a class
    cls = cls.reshape(-1).astype(np.int64)
    dist, near = cKDTree(tv.astype(np.float64)).query(np.asarray(vertices, np.float64), distance_upper_bound=tol)
    ok_v = np.isfinite(dist)
    vcls = np.where(ok_v, cls[np.minimum(near, len(tv) - 1)], -1)
    cg = cls[textured.faces]                                              # (G, 3)
    cf = vcls[np.asarray(faces, np.int64)]                                # (F, 3)
    n = int(cls.max()) + 2
    sg, sf = np.sort(cg, 1), np.sort(cf, 1)
    if n ** 3 < 2 ** 62:
        kg = (sg[:, 0] * n + sg[:, 1]) * n + sg[:, 2]
        kf = (sf[:, 0] * n + sf[:, 1]) * n + sf[:, 2]
        order = np.argsort(kg, kind="stable")
        pos = np.searchsorted(kg[order], kf).clip(max=len(kg) - 1)
        g = order[pos]
        hit = (kg[g] == kf) & (cf >= 0).all(1)
    else:  # huge meshes: a dictionary
        first: dict = {}
        for i, key in enumerate(map(tuple, sg)):
            first.setdefault(key, i)
        g = np.array([first.get(tuple(k), -1) for k in sf], np.int64)
        hit = (g >= 0) & (cf >= 0).all(1)
        g = g.clip(min=0)
    corner = np.full((len(faces), 3, 2), np.nan, np.float32)
    mat = np.full(len(faces), -1, np.int32)
    if hit.any():
        fi, gi = np.flatnonzero(hit), g[hit]
        j = (cf[fi][:, :, None] == cg[gi][:, None, :]).argmax(2)          # corner k of f = corner j of g
        corner[fi] = textured.corner_uv[gi[:, None], j]
        mat[fi] = textured.face_material[gi]
    if not hit.all():
        v64, f64, rest = np.asarray(vertices, np.float64), np.asarray(faces, np.int64), np.flatnonzero(~hit)
        for c in range(0, len(rest), 1 << 16):                             # bounded memory on big scenes
            todo = np.zeros(len(faces), bool)
            todo[rest[c:c + (1 << 16)]] = True
            _cover(v64, f64, textured, todo, corner, mat, plane_tol)
    frac = float((mat >= 0).mean()) if len(faces) else 1.0
    return corner, mat, frac


def _cover(v: np.ndarray, f: np.ndarray, textured, todo: np.ndarray, corner, mat, plane_tol: float, k: int = 8):
    """Fill ``corner`` / ``mat`` of faces ``todo`` from a coplanar textured face holding their centroid."""
    from scipy.spatial import cKDTree

    tv = np.asarray(textured.vertices, np.float64)
    tri = tv[textured.faces]                                             # (G, 3, 3)
    fi = np.flatnonzero(todo)
    pts = v[f[fi]]                                                       # (M, 3, 3)
    cen = pts.mean(1)
    _, cand = cKDTree(tri.mean(1)).query(cen, k=min(k, len(tri)))
    cand = cand.reshape(len(fi), -1)
    a, e1, e2 = tri[cand, 0], tri[cand, 1] - tri[cand, 0], tri[cand, 2] - tri[cand, 0]   # (M, k, 3)
    n = np.cross(e1, e2)
    nn = np.linalg.norm(n, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        un = n / nn[..., None]
        off = np.abs(((pts[:, None, :, :] - a[:, :, None, :]) * un[:, :, None, :]).sum(-1)).max(-1)  # (M, k)
        # barycentrics of the centroid and of the corners in each candidate (least squares on the plane)
        g = np.stack([e1, e2], -1)                                        # (M, k, 3, 2)
        gtg_inv = np.linalg.pinv(g)                                       # (M, k, 2, 3)
        bc = np.einsum("mkij,mkj->mki", gtg_inv, cen[:, None] - a)
        bp = np.einsum("mkij,mkcj->mkci", gtg_inv, pts[:, None] - a[:, :, None])   # (M, k, 3 corners, 2)
    inside = (bc >= -1e-6).all(-1) & (bc.sum(-1) <= 1 + 1e-6) & (off <= plane_tol) & (nn > 1e-12)
    ok = inside.any(1)
    if not ok.any():
        return
    best = inside.argmax(1)
    rows = np.flatnonzero(ok)
    gsel = cand[rows, best[rows]]
    b = bp[rows, best[rows]]                                              # (R, 3, 2)
    uvt = np.nan_to_num(textured.corner_uv[gsel].astype(np.float64))      # (R, 3, 2)
    du1, du2 = uvt[:, 1] - uvt[:, 0], uvt[:, 2] - uvt[:, 0]
    uv = uvt[:, None, 0] + b[..., :1] * du1[:, None] + b[..., 1:] * du2[:, None]
    has_uv = ~np.isnan(textured.corner_uv[gsel]).any((1, 2))
    dst = fi[rows]
    corner[dst] = np.where(has_uv[:, None, None], uv, np.nan).astype(np.float32)
    mat[dst] = textured.face_material[gsel]


# ------------------------------------------------------------------------------------ segment appearance
@dataclass
class _Part:
    corner_uv: np.ndarray
    material: np.ndarray
    color: np.ndarray


@dataclass
class SegmentAppearance:
    """Per-face appearance of one segment's scene, objects and body, and its lighting."""

    textures: TextureSet
    scene: _Part
    objects: list[_Part]
    body: _Part
    lighting: Lighting | None
    info: dict = field(default_factory=dict)
    _cache: dict = field(default_factory=dict, repr=False)

    @classmethod
    def build(cls, options: AppearanceOptions, sc, body_model, cache: dict | None = None) -> SegmentAppearance:
        """``sc``: the segment's :class:`~trumans_vision.renderers.scene.SegmentScene` (flat face colours
        already set); ``cache`` shares textured meshes between segments of one job."""
        cache = {} if cache is None else cache
        rng = segment_rng(options.seed, sc.segment)
        textures: list[MipTexture | None] = []
        info: dict = {}

        def textured(part_colors, vertices, faces, rel: str, what: str) -> _Part:
            flat = _Part(np.full((len(faces), 3, 2), np.nan, np.float32), np.full(len(faces), -1, np.int32),
                         np.asarray(part_colors, np.float32))
            if options.scene_textures is None:
                return flat
            twin = find_textured_twin(options.scene_textures, rel)
            if twin is None:
                info.setdefault("untextured", []).append(rel)
                return flat
            key = ("textured", str(twin), len(faces))
            if key not in cache:
                from trumans_vision.io.textured import read_textured_mesh

                tm = read_textured_mesh(twin)
                cuv, mat, frac = transfer_uvs(vertices, faces, tm)
                if frac < 0.99:
                    log.warning("%s: %.1f %% of the faces of %s %s have a textured twin; the rest keep flat "
                                "colours", twin, 100 * frac, what, rel)
                cache[key] = (tm, cuv, mat, frac, [MipTexture.from_image(m.texture) if m.texture is not None
                                                   else None for m in tm.materials])
            tm, cuv, mat, frac, mips = cache[key]
            base = len(textures)
            textures.extend(mips)
            col = flat.color.copy()
            ok = mat >= 0
            mcol = np.stack([m.color for m in tm.materials]).astype(np.float32) if tm.materials else None
            if mcol is not None:
                col[ok] = mcol[mat[ok]]
            has_tex = np.array([t is not None for t in mips] + [False], bool)
            gmat = np.where(ok & has_tex[np.where(ok, mat, -1)], mat + base, -1).astype(np.int32)
            info.setdefault("textured", {})[rel] = round(frac, 4)
            return _Part(cuv, gmat, col)

        scene = textured(sc.scene_face_colors, sc.scene_vertices, sc.scene_faces,
                         f"Scene_mesh/{sc.scene}.obj", "scene")
        objects = []
        for o in sc.objects:
            folder = "Object_chairs" if o.cls == "chair" else "Object_all"
            rel = f"{folder}/Object_mesh/{o.name}.obj"
            colors = o.face_colors()
            objects.append(textured(colors, o.vertices, o.faces, rel, "object"))
        missing = [r for r in info.get("untextured", []) if ("notice", r) not in cache]
        if missing:
            cache.update({("notice", r): True for r in missing})
            log.warning("%s: no textured twin of %s; flat colours for %s", options.scene_textures,
                        ", ".join(missing), "it" if len(missing) == 1 else "them")
        body = _body_part(options, rng, body_model, sc.body_faces, textures, info, cache)
        lighting = room_lighting(rng) if options.lighting == "room" else None
        if lighting is not None:
            info["lighting"] = lighting.record()
        return cls(TextureSet.pack(textures), scene, objects, body, lighting, info)

    def record(self) -> dict:
        """JSON-able per-segment appearance (palette, lighting, textured meshes and their matched fraction)."""
        return dict(self.info)

    def frame(self, sc, k: int) -> FrameAppearance:
        """The appearance of rendered frame ``k`` of ``sc`` (its :class:`~.scene.SoupLayout`)."""
        return FrameAppearance(self, sc.layout(k))

    def face_arrays(self, layout, device: torch.device):
        """(corner_uv (F, 3, 2), material (F,), colour (F, 3)) tensors of a frame's soup in the order of its
        :class:`~trumans_vision.renderers.scene.SoupLayout` ``layout``; cached per layout."""
        key = (layout, str(device))
        if key not in self._cache:
            parts = layout.arrange(self.scene, self.objects, self.body)
            self._cache[key] = tuple(torch.from_numpy(np.concatenate([getattr(p, a) for p in parts])).to(device)
                                     for a in ("corner_uv", "material", "color"))
            if len(self._cache) > 8:
                self._cache.pop(next(iter(self._cache)))
        return self._cache[key]


@dataclass
class FrameAppearance:
    """A segment's appearance for one frame's soup (which objects are present); see :func:`shade_appearance`."""

    segment: SegmentAppearance
    layout: object

    def shade(self, frags, vertices_cam: torch.Tensor, faces: torch.Tensor, K: torch.Tensor,
              world_to_cam_R: torch.Tensor, *, normals: torch.Tensor | None = None) -> torch.Tensor:
        """RGB (3, H, W) uint8 of one view of this frame (``normals``: see :func:`shade_appearance`)."""
        return shade_appearance(frags, vertices_cam, faces, K, self.segment, self.layout, world_to_cam_R,
                                normals=normals)



def _body_part(options, rng, body_model, body_faces, textures, info, cache) -> _Part:
    from .scene import CLASS_COLORS

    nf = len(body_faces)
    none_uv, none_mat = np.full((nf, 3, 2), np.nan, np.float32), np.full(nf, -1, np.int32)
    look = options.body
    if look == "texture":
        found = _body_texture(body_model, rng, np.asarray(body_faces, np.int64))
        if found is None:
            log.warning("%s: no smplx_uv.obj + textures/ beside the body model; using a body palette",
                        Path(body_model.model_file).parent)
            look = "palette"
        else:
            cuv, tex_path = found
            key = ("body_texture", str(tex_path))
            if key not in cache:
                from trumans_vision.io.textured import _read_image

                cache[key] = MipTexture.from_image(_read_image(tex_path, tex_path))
            textures.append(cache[key])
            info["body"] = {"look": "texture", "texture": tex_path.name}
            return _Part(cuv, np.full(nf, len(textures) - 1, np.int32), np.ones((nf, 3), np.float32))
    if look == "palette":
        from trumans_vision.body.parts import body_part_vertices

        parts = body_part_vertices("smplx", body_model.model_file)
        vcol, rec = body_palette(rng, parts, int(body_model.num_vertices))
        info["body"] = {"look": "palette", **rec}
        return _Part(none_uv, none_mat, vcol[np.asarray(body_faces, np.int64)].mean(1).astype(np.float32))
    return _Part(none_uv, none_mat, np.tile(np.asarray(CLASS_COLORS["human"], np.float32), (nf, 1)))


def shade_appearance(frags, vertices_cam: torch.Tensor, faces: torch.Tensor, K: torch.Tensor,
                     app: SegmentAppearance, layout,
                     world_to_cam_R: torch.Tensor | None = None, *, normals: torch.Tensor | None = None
                     ) -> torch.Tensor:
    """RGB (3, H, W) uint8 of one view: albedo from :func:`shade_albedo`, lit by the head light (``colour *
    (0.3 + 0.7 |n . l|)``, as :func:`shade_lambert`) or the segment's room lights (world-to-camera
    rotation ``world_to_cam_R`` (3, 3) needed). Background black. ``normals``: (H, W, 3) unit pixel
    normals in the camera frame (either orientation) when the caller has them already; else smooth
    vertex normals are interpolated here."""
    dev = frags.face_id.device
    cuv, mat, col = app.face_arrays(layout, dev)
    if len(col) != faces.shape[0]:
        raise UsageError(f"app: appearance has {len(col)} faces, the frame's soup {faces.shape[0]}")
    albedo = shade_albedo(frags, cuv, mat, col, app.textures, vertices_cam=vertices_cam, faces=faces, K=K)
    if normals is None:                                                      # as shade_lambert's smooth normals
        from .shading import pixel_normals

        normals = pixel_normals(frags, vertices_cam, faces)
    n = normals
    if app.lighting is None:
        inten = 0.3 + 0.7 * n[..., 2].abs()
    else:
        n = torch.where((n[..., 2] > 0)[..., None], -n, n)                    # facing the camera
        if world_to_cam_R is None:
            raise UsageError("world_to_cam_R: needed for room lighting")
        L = torch.as_tensor(app.lighting.directions, dtype=torch.float32, device=dev) @ world_to_cam_R.to(dev).T
        w = torch.as_tensor(app.lighting.intensities, dtype=torch.float32, device=dev)
        inten = app.lighting.ambient + ((n @ L.T).clamp(min=0) * w).sum(-1)
    rgb = (albedo * inten[..., None] * 255.0).round().clamp(0, 255).to(torch.uint8)
    rgb = torch.where(frags.mask[..., None], rgb, 0)
    return rgb.permute(2, 0, 1).contiguous()
