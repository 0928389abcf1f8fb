"""Appearance of regenerated RGB views: what each face of a segment's soup looks like, and one view shaded
with it (textured scenes and objects, body palettes or textures, room light).

Only the RGB of the rendered views changes; depth, segmentation, normals and contact always come from the
release's own meshes (``Scene_mesh`` / ``Object_*/Object_mesh`` OBJs), exactly as without appearance.

* **Textured scenes and objects** (``scene_textures=DIR``): the textured twin of each release mesh
  (``DIR/Scene_mesh/<scene>.glb``, ``DIR/Object_chairs/Object_mesh/<name>.glb``,
  ``DIR/Object_all/Object_mesh/<name>.glb``; ``tools/blender_export_gltf.py`` writes them from the
  ``.blend`` files; y-up) lends its UVs and materials face by face (:mod:`.uv_transfer`); faces with no
  twin keep their flat colour, and a mesh with less than 99 % matched faces is reported.
* **Body**: ``"flat"`` (one colour, as before), ``"palette"`` or ``"texture"`` (:mod:`.looks`; without a
  UV layout and textures beside the body model it falls back to the palette).
* **Lighting**: ``"headlight"`` (:func:`~.shading.lambert_intensity`, the light of :func:`shade_lambert`,
  default) or ``"room"``: the segment's :func:`~.looks.room_lighting`, one-sided
  (:func:`~.shading.directional_intensity`) on the normals turned towards the camera along the view ray
  (:func:`~.shading.facing_normals`, as the normal maps).

Every random choice comes from :func:`~.looks.segment_rng`, so a segment looks the same in every view and
every run; :meth:`SegmentAppearance.record` is what the manifest stores.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from trumans_vision._checks import UsageError, check_choice

from .looks import Lighting, body_palette, body_texture, room_lighting, segment_rng
from .shading import directional_intensity, facing_normals, lambert_intensity, lit_rgb, pixel_normals
from .texture import MipTexture, TextureSet, shade_albedo
from .uv_transfer import find_textured_twin, transfer_uvs

if TYPE_CHECKING:
    from .scene import SoupLayout

__all__ = ["BODY_LOOKS", "LIGHTINGS", "AppearanceOptions", "PartAppearance", "SegmentAppearance", "FrameAppearance",
           "shade_appearance"]

log = logging.getLogger(__name__)

BODY_LOOKS = ("flat", "palette", "texture")
LIGHTINGS = ("headlight", "room")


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


@dataclass
class PartAppearance:
    """Per-face appearance of one part of the soup (the scene, an object, the body): ``corner_uv`` (F, 3, 2)
    float32 (NaN = none), ``material`` (F,) int32 index into the segment's textures (-1 = untextured),
    ``color`` (F, 3) float32 in [0, 1] (multiplies the texture)."""

    corner_uv: np.ndarray
    material: np.ndarray
    color: np.ndarray


@dataclass
class SegmentAppearance:
    """Per-face appearance of one segment's scene, objects and body, and its lighting."""

    textures: TextureSet
    scene: PartAppearance
    objects: list[PartAppearance]
    body: PartAppearance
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

        def textured(part_colors, vertices, faces, rel: str, what: str) -> PartAppearance:
            flat = PartAppearance(np.full((len(faces), 3, 2), np.nan, np.float32),
                                  np.full(len(faces), -1, np.int32), np.asarray(part_colors, np.float32))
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
            return PartAppearance(cuv, gmat, col)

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

    def face_arrays(self, layout: SoupLayout, device: torch.device):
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
    """A segment's appearance for one frame's soup (its layout: which objects are present); see
    :func:`shade_appearance`."""

    segment: SegmentAppearance
    layout: SoupLayout

    def shade(self, frags, vertices_cam: torch.Tensor, faces: torch.Tensor, K: torch.Tensor,
              world_to_cam_R: torch.Tensor, *, normals: torch.Tensor | None = None,
              compiled: bool = False) -> torch.Tensor:
        """RGB (3, H, W) uint8 of one view of this frame (``normals``, ``compiled``: see
        :func:`shade_appearance`)."""
        return shade_appearance(frags, vertices_cam, faces, K, self.segment, self.layout, world_to_cam_R,
                                normals=normals, compiled=compiled)


def _body_part(options, rng, body_model, body_faces, textures, info, cache) -> PartAppearance:
    from .scene import CLASS_COLORS

    nf = len(body_faces)
    none_uv, none_mat = np.full((nf, 3, 2), np.nan, np.float32), np.full(nf, -1, np.int32)
    look = options.body
    if look == "texture":
        found = body_texture(body_model, rng, np.asarray(body_faces, np.int64))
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
            return PartAppearance(cuv, np.full(nf, len(textures) - 1, np.int32), np.ones((nf, 3), np.float32))
    if look == "palette":
        from trumans_vision.body.parts import body_part_vertices

        parts = body_part_vertices("smplx", body_model.model_file)
        vcol, rec = body_palette(rng, parts, int(body_model.num_vertices))
        info["body"] = {"look": "palette", **rec}
        return PartAppearance(none_uv, none_mat, vcol[np.asarray(body_faces, np.int64)].mean(1).astype(np.float32))
    return PartAppearance(none_uv, none_mat, np.tile(np.asarray(CLASS_COLORS["human"], np.float32), (nf, 1)))


def shade_appearance(frags, vertices_cam: torch.Tensor, faces: torch.Tensor, K: torch.Tensor,
                     app: SegmentAppearance, layout: SoupLayout, world_to_cam_R: torch.Tensor | None = None, *,
                     normals: torch.Tensor | None = None, compiled: bool = False) -> torch.Tensor:
    """RGB (3, H, W) uint8 of one view: albedo from :func:`shade_albedo` of the face arrays in ``layout``
    order (the frame's :class:`~.scene.SoupLayout`), lit by the head light (:func:`~.shading.lambert_intensity`
    with its defaults, as :func:`~.shading.shade_lambert`) or the segment's room lights (world-to-camera
    rotation ``world_to_cam_R`` (3, 3) needed; one-sided on :func:`~.shading.facing_normals`). Background
    black. ``normals``: (H, W, 3) :func:`~.shading.pixel_normals` of the view (either orientation) when the
    caller has them already; else computed here. ``compiled``: the whole view in one ``torch.compile``
    kernel (:func:`~._shading_compiled.textured_view`; equal within 1/255, ``normals`` not needed), the
    eager path where no compiler works."""
    dev = frags.face_id.device
    cuv, mat, col = app.face_arrays(layout, dev)
    if len(col) != faces.shape[0]:
        raise UsageError(f"app: appearance has {len(col)} faces, the frame's soup {faces.shape[0]}")
    if app.lighting is not None and world_to_cam_R is None:
        raise UsageError("world_to_cam_R: needed for room lighting")
    if compiled and frags.face_id.dim() == 2:
        rgb = _shade_compiled(frags, vertices_cam, faces, K, app, cuv, mat, col, world_to_cam_R)
        if rgb is not None:
            return rgb
    albedo = shade_albedo(frags, cuv, mat, col, app.textures, vertices_cam=vertices_cam, faces=faces, K=K)
    if normals is None:
        normals = pixel_normals(frags, vertices_cam, faces)
    if app.lighting is None:
        inten = lambert_intensity(normals)
    else:
        n = facing_normals(frags, vertices_cam, faces, normals=normals)
        L = torch.as_tensor(app.lighting.directions, dtype=torch.float32, device=dev) @ world_to_cam_R.to(dev).T
        w = torch.as_tensor(app.lighting.intensities, dtype=torch.float32, device=dev)
        inten = directional_intensity(n, L, w, app.lighting.ambient)
    return lit_rgb(albedo, inten, frags.mask)


def _shade_compiled(frags, vertices_cam, faces, K, app, cuv, mat, col, world_to_cam_R):
    """:func:`shade_appearance` through :func:`~._shading_compiled.textured_view` -> (3, H, W) uint8, or None
    when no compiler works here."""
    from . import compiling

    dev = frags.face_id.device
    if not compiling.available(dev):
        return None
    from ._shading_compiled import textured_view
    from .texture import uv_derivative_table

    ts = app.textures.on(dev)
    if mat.numel() and int(mat.max()) >= ts.base.numel():
        raise UsageError(f"face_material: index {int(mat.max())} but only {ts.base.numel()} textures")
    cu = cuv.to(dev, torch.float32)
    deriv = uv_derivative_table(vertices_cam, faces, torch.nan_to_num(cu), K)
    lights = None
    if app.lighting is not None:
        L = torch.as_tensor(app.lighting.directions, dtype=torch.float32, device=dev) @ world_to_cam_R.to(dev).T
        lights = (L, torch.as_tensor(app.lighting.intensities, dtype=torch.float32, device=dev), app.lighting.ambient)
    try:
        rgb = textured_view(frags, vertices_cam, faces, cu, mat.to(dev), col.to(dev, torch.float32), deriv, ts, lights)
    except compiling.CompileUnavailable:
        return None
    return rgb.permute(2, 0, 1).contiguous()
