"""The per-frame work of the regeneration job on one device: the frame's triangle soup, every view's
rasterization and shading, the body's signed distances; file encoding goes to a writer pool.

Per segment (:class:`SegmentRenderer`), built once: the scene's float32 vertices, and per set of present
objects the soup's faces, instance ids and colours on the device (they change only when an object
appears or leaves), the views' intrinsics on the device, the contact pieces moved to the device. Per
frame: the posed objects' vertices (numpy float64, as :meth:`SegmentScene.geometry`), the body's vertices
(posed on the device by the job), then per view: camera transform, :func:`rasterize`, the pixel normals
once (shared by the shaded RGB and the normal map), segmentation; only the arrays leave the device, and
JPEG / EXR / PNG encoding + fsync run on the :class:`~trumans_vision.io.writer_pool.WriterPool`.

On the CPU the outputs are byte-identical to :meth:`SegmentScene.geometry` + the per-view calls of the
earlier job (tests/renderers/test_job_identity.py). On CUDA the same code runs on the device; rasterizer
and shading results match the CPU within their float32 tolerances, contact uses
:mod:`trumans_vision.contact.torch_sdf` (1e-6 m of the numpy path).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from trumans_vision.rendered_format import MODALITIES, frame_file

from .raster import Fragments
from .scene import SegmentScene

__all__ = ["SegmentRenderer"]


class SegmentRenderer:
    """Renders the frames of one segment (a :class:`SegmentScene`) in ``views`` on ``device``.

    ``views``: name -> cameras (``K`` (3, 3), ``world_to_cam`` (T, 4, 4) float64, ``image_size`` (H, W)) of
    the segment's rendered frames; ``out``: the rendered dataset's folder; ``pool``: where file writes go;
    ``torch_contact``: signed distances through :mod:`~trumans_vision.contact.torch_sdf` (default: on any
    device but the CPU, where the numpy path is faster); ``compiled``: rasterize the frame's views of one
    image size in one batched call of the compiled rasterizer (the same fragments bit for bit) and shade each
    view with one compiled kernel (:mod:`._shading_compiled`, equal within 1/255); the eager path where no
    compiler works (one logged warning).
    """

    def __init__(self, sc: SegmentScene, views: dict, modalities, out: Path, *, device="cpu", pool=None,
                 torch_contact: bool | None = None, compiled: bool = False):
        self.sc, self.views, self.modalities, self.out = sc, views, tuple(modalities), Path(out)
        self.device = torch.device(device)
        self.compiled = bool(compiled)
        if self.compiled:
            from . import compiling

            self.compiled = compiling.available(self.device)
        self.torch_contact = self.device.type != "cpu" if torch_contact is None else bool(torch_contact)
        self.pool = pool
        self._soups: dict = {}
        self._K = {n: torch.from_numpy(np.asarray(c.K, np.float32)).to(self.device) for n, c in views.items()}
        self._scene_v = torch.from_numpy(sc.scene_vertices32()).to(self.device)
        self._dirs: set = set()

    # ------------------------------------------------------------------------------------ geometry
    def _soup(self, layout):
        """(faces (F, 3) int64, face_instance (F,) int32, face_colors (F, 3) float32) on the device of a
        frame's soup (``layout``: its :class:`~trumans_vision.renderers.scene.SoupLayout`, the cache key)."""
        hit = self._soups.get(layout)
        if hit is None:
            faces, inst, cols = self.sc.soup_faces(layout)
            faces_t = torch.from_numpy(faces)
            hit = (faces_t if self.device.type == "cpu" else faces_t.to(self.device),
                   torch.from_numpy(inst).to(self.device), torch.from_numpy(cols).to(self.device))
            if len(self._soups) >= 8:
                self._soups.pop(next(iter(self._soups)))
            self._soups[layout] = hit
        return hit

    def _vertices(self, layout, k: int, body_vertices: torch.Tensor) -> torch.Tensor:
        """(N, 3) float32 world m on the device: the soup's vertices of frame ``k`` in ``layout`` order (the
        objects posed in float64 numpy as :meth:`SegmentScene.geometry`, the body as given)."""
        dev = self.device
        return torch.cat(layout.arrange(self._scene_v,
                                        lambda i: torch.from_numpy(self.sc.posed_object_vertices(i, k)).to(dev),
                                        body_vertices.to(device=dev, dtype=torch.float32)))

    # --------------------------------------------------------------------------------------- views
    def render(self, k: int, fid: int, body_vertices: torch.Tensor, rgb_video=None, appearance=None) -> dict:
        """Render frame ``k`` (index into the segment's rendered frames, release frame id ``fid``) with the
        posed body ``body_vertices`` (V, 3) float32 world m, writing the missing modality files (encoders of
        :data:`trumans_vision.rendered_format.MODALITIES`);
        ``rgb_video``: a callable giving the follow view's video frame (H, W, 3) uint8 RGB, or None;
        ``appearance``: a :class:`~trumans_vision.renderers.appearance.FrameAppearance` for the non-follow
        RGB (None: flat Lambert); depth, seg and normals never depend on it. A view whose missing files the
        video supplies (the follow view's RGB) is not rasterized.

        Returns view -> {"depth": (H, W) float32 m, "seg": (H, W) ids} of the maps written now (what the
        annotation rows are computed from; a map whose file existed is not in it)."""
        from .raster import rasterize

        layout = self.sc.layout(k)
        faces, inst, cols = self._soup(layout)
        v_world = self._vertices(layout, k, body_vertices)
        seg = self.sc.segment
        plans, maps = [], {}
        for name, cam in self.views.items():
            todo = [m for m in self.modalities if not frame_file(self.out, seg, name, m, fid).is_file()]
            if not todo:
                continue
            shaded = "rgb" in todo and not (name == "follow" and rgb_video is not None)
            T = torch.from_numpy(cam.world_to_cam[k].astype(np.float32)).to(self.device)
            size = tuple(int(x) for x in cam.image_size)
            need = shaded or any(m != "rgb" for m in todo)
            v_cam = v_world @ T[:3, :3].T + T[:3, 3] if need else None
            plans.append((name, todo, shaded, T, size, v_cam))
        frags = self._rasterize_batched(plans, faces) if self.compiled else {}
        for name, todo, shaded, T, size, v_cam in plans:
            fr = frags.get(name)
            if fr is None and v_cam is not None:
                fr = rasterize(v_cam, faces, self._K[name], image_size=size)
            images = None
            if self.compiled and fr is not None:
                images = self._images_compiled(name, todo, shaded, T, fr, v_cam, faces, inst, cols, appearance)
            if images is None:
                images = self._images(name, todo, shaded, T, fr, v_cam, faces, inst, cols, appearance)
            for m in todo:
                path = frame_file(self.out, seg, name, m, fid)
                if path.parent not in self._dirs:
                    path.parent.mkdir(parents=True, exist_ok=True)
                    self._dirs.add(path.parent)
                written = self._write_modality(m, path, images, fr, size, rgb_video)
                if m in ("depth", "seg"):
                    maps.setdefault(name, {})[m] = written
            maps.setdefault(name, {})
        return maps

    def _images(self, name, todo, shaded, T, frags, v_cam, faces, inst, cols, appearance) -> dict:
        """The eager path: modality -> host array of one view ("rgb" only when shaded here)."""
        from .shading import normal_map, pixel_normals, segmentation_image, shade_lambert

        out = {}
        lambert = shaded and appearance is None
        normals = pixel_normals(frags, v_cam, faces) if (shaded or "normal" in todo) else None
        for m in todo:
            if m == "rgb" and lambert:
                out[m] = shade_lambert(frags, v_cam, faces, face_colors=cols, normals=normals).permute(1, 2, 0)
            elif m == "rgb" and shaded:
                out[m] = appearance.shade(frags, v_cam, faces, self._K[name], T[:3, :3],
                                          normals=normals).permute(1, 2, 0)
            elif m == "seg":
                out[m] = segmentation_image(inst, frags)
            elif m == "normal":
                out[m] = normal_map(frags, v_cam, faces, normals=normals).permute(1, 2, 0)
        return {m: x.cpu().numpy() for m, x in out.items()}

    def _images_compiled(self, name, todo, shaded, T, frags, v_cam, faces, inst, cols, appearance) -> dict | None:
        """The compiled path of :meth:`_images`; None (and the eager path from now on) if compiling fails."""
        from ._shading_compiled import flat_view
        from .compiling import CompileUnavailable
        from .shading import segmentation_image

        if not shaded and "normal" not in todo:                          # segmentation at most: one gather
            return {"seg": segmentation_image(inst, frags).cpu().numpy()} if "seg" in todo else {}
        textured = shaded and appearance is not None
        try:
            rgb = seg_img = normal = None
            if not textured or "seg" in todo or "normal" in todo:               # the flat kernel's outputs wanted
                rgb, seg_img, normal = flat_view(frags, v_cam, faces, cols, inst)
            if textured:
                rgb = appearance.shade(frags, v_cam, faces, self._K[name], T[:3, :3], compiled=True).permute(1, 2, 0)
        except CompileUnavailable:
            self.compiled = False
            return None
        out = {"rgb": rgb if shaded else None, "seg": seg_img, "normal": normal}
        return {m: out[m].cpu().numpy() for m in todo if out.get(m) is not None}

    def _rasterize_batched(self, plans, faces) -> dict:
        """Fragments of the planned views that need them: views of one image size in one batched compiled
        call; {} where compiling fails (the caller rasterizes view by view)."""
        from .raster import rasterize

        by_size: dict = {}
        for name, _, _, _, size, v_cam in plans:
            if v_cam is not None:
                by_size.setdefault(size, []).append((name, v_cam))
        out = {}
        for size, group in by_size.items():
            names = [n for n, _ in group]
            fr = rasterize(torch.stack([v for _, v in group]), faces, torch.stack([self._K[n] for n in names]),
                           image_size=size, compiled=True)
            for n, *parts in zip(names, fr.depth.unbind(0), fr.face_id.unbind(0), fr.bary.unbind(0)):
                out[n] = Fragments(*parts)
        return out

    def _write_modality(self, m, path, images, frags, size, rgb_video) -> np.ndarray:
        """Queue the file of modality ``m``; returns the array written (host)."""
        if m == "rgb":
            a = images.get("rgb")
            if a is None:
                a = rgb_video()
                h, w = size
                if a.shape[:2] != (h, w):
                    import cv2

                    a = cv2.resize(a, (w, h), interpolation=cv2.INTER_AREA)
        elif m == "depth":
            a = frags.depth.cpu().numpy().astype(np.float32)
        elif m == "seg":
            a = images["seg"].astype(np.uint16)
        else:
            a = images[m]
        self._write(MODALITIES[m].write, path, a)
        return a

    def _write(self, fn, *args, **kwargs) -> None:
        if self.pool is None:
            fn(*args, **kwargs)
        else:
            self.pool.submit(fn, *args, **kwargs)

    # ------------------------------------------------------------------------------------- contact
    def signed_distances(self, k: int, body_vertices: torch.Tensor, *, clamp: float) -> np.ndarray:
        """Clamped signed distances (V,) float32 m of the body vertices of frame ``k`` (the numpy path, or
        :mod:`~trumans_vision.contact.torch_sdf` with ``torch_contact``)."""
        if not self.torch_contact:
            return self.sc.signed_distances(k, body_vertices.cpu().numpy(), clamp=clamp)
        from trumans_vision.contact.torch_sdf import device_piece, signed_distances_torch

        pieces, poses = self.sc.contact_pieces(k)
        pieces = [device_piece(p, self.device) for p in pieces]
        d = signed_distances_torch(body_vertices.to(self.device), pieces, poses, clamp=clamp)
        return d.cpu().numpy()
