"""Shading helpers: normals, Lambert, segmentation, normal/depth images, contact colours, golden images."""

import math
import os
from pathlib import Path

import numpy as np
import pytest
import torch

from tests.renderers.meshes import box, uv_sphere
from trumans_vision.cameras import intrinsics_from_fov, look_at
from trumans_vision.renderers import rasterize
from trumans_vision.renderers.shading import (
    contact_colors,
    depth_image,
    directional_intensity,
    face_normals,
    instance_palette,
    lambert_intensity,
    lit_rgb,
    normal_image,
    normal_map,
    segmentation_image,
    shade_lambert,
    vertex_normals,
)

GOLDEN = Path(__file__).parent / "golden"
REGEN = os.environ.get("TRUMANS_VISION_REGEN_GOLDEN") == "1"   # set to 1 to rewrite the golden PNGs
K64 = torch.tensor([[60.0, 0.0, 32.0], [0.0, 60.0, 24.0], [0.0, 0.0, 1.0]])


def _plane(z=2.0, tilt_deg=0.0):
    """Square facing the camera (front side towards -z), rotated about the x axis by tilt_deg."""
    t = math.radians(tilt_deg)
    pts = torch.tensor([[-3.0, -3.0, 0.0], [3.0, -3.0, 0.0], [3.0, 3.0, 0.0], [-3.0, 3.0, 0.0]])
    rot = torch.tensor([[1.0, 0, 0], [0, math.cos(t), -math.sin(t)], [0, math.sin(t), math.cos(t)]])
    v = pts @ rot.T + torch.tensor([0.0, 0.0, z])
    return v, torch.tensor([[0, 3, 2], [0, 2, 1]])


def test_face_and_vertex_normals():
    v, f = _plane()
    fn = face_normals(v, f)
    assert torch.allclose(fn, torch.tensor([[0.0, 0.0, -1.0]] * 2), atol=1e-6)   # faces the camera
    vs, fs = uv_sphere(12, 1.0)
    vn = vertex_normals(vs, fs)
    assert ((vn * vs).sum(-1) > 0.98).all()                                      # outward on a unit sphere
    assert torch.allclose(vn.norm(dim=-1), torch.ones(len(vs)), atol=1e-5)
    assert vertex_normals(vs[None].repeat(2, 1, 1), fs).shape == (2, len(vs), 3)


def test_lambert_values():
    v, f = _plane(tilt_deg=0.0)
    fr = rasterize(v, f, K64, (48, 64))
    rgb = shade_lambert(fr, v, f, face_colors=torch.tensor([[1.0, 0.5, 0.0]] * 2), ambient=0.2)
    assert rgb.shape == (3, 48, 64) and rgb.dtype == torch.uint8
    assert rgb[:, 24, 32].tolist() == [255, 128, 0]                              # n . l = 1
    v2, f2 = _plane(tilt_deg=60.0)
    fr2 = rasterize(v2, f2, K64, (48, 64))
    rgb2 = shade_lambert(fr2, v2, f2, smooth=False, ambient=0.2)
    expect = round(0.75 * (0.2 + 0.8 * 0.5) * 255)
    assert abs(int(rgb2[0, 24, 32]) - expect) <= 1
    empty = rasterize(v + torch.tensor([100.0, 0, 0]), f, K64, (48, 64))
    bg = shade_lambert(empty, v, f, background=(1, 2, 3))
    assert bg[:, 0, 0].tolist() == [1, 2, 3]
    with pytest.raises(ValueError, match="at most one"):
        shade_lambert(fr, v, f, vertex_colors=torch.zeros(4, 3), face_colors=torch.zeros(2, 3))


def test_segmentation_normals_depth_image():
    vb, fb = box((0.0, 0.0, 3.0), (1.0, 1.0, 1.0))
    vp, fp = _plane(z=5.0)
    v = torch.cat([vb, vp])
    f = torch.cat([fb, fp + len(vb)])
    inst = torch.tensor([7] * len(fb) + [2] * len(fp), dtype=torch.int32)
    fr = rasterize(v, f, K64, (48, 64))
    seg = segmentation_image(inst, fr)
    assert seg.dtype == torch.int32 and seg.shape == (48, 64)
    assert seg[24, 32].item() == 7 and seg[2, 2].item() == 2
    n = normal_map(fr, v, f, smooth=False)
    assert n.shape == (3, 48, 64)
    assert torch.allclose(n[:, 24, 32], torch.tensor([0.0, 0.0, -1.0]), atol=1e-5)
    img = normal_image(fr, v, f, smooth=False)
    assert img[:, 24, 32].tolist() == [128, 128, 0]
    d = depth_image(fr.depth, near=2.0, far=6.0)
    assert d.shape == (3, 48, 64) and d[0, 24, 32].item() == round(255 - 200 * 0.125)
    with pytest.raises(ValueError, match="face_instance"):
        segmentation_image(inst[:3], fr)


def test_contact_colors_and_palette():
    c = contact_colors(torch.tensor([0.0, 1.0, 0.5]))
    assert torch.allclose(c[0], torch.tensor([0.78, 0.78, 0.78]))
    assert torch.allclose(c[1], torch.tensor([0.9, 0.1, 0.1]))
    assert torch.allclose(c[2], (c[0] + c[1]) / 2)
    p = instance_palette(10)
    assert p.shape == (10, 3) and (p >= 0).all() and (p <= 1).all()
    assert len({tuple(x) for x in (p * 255).round().int().tolist()}) == 10


# --------------------------------------------------------------------------------------------- golden
def _golden_scene():
    parts = [box((0.0, 1.5, 0.0), (5.0, 3.0, 5.0)), box((0.8, 0.4, -0.5), (0.8, 0.8, 0.6)),
             uv_sphere(10, 0.35, (-0.5, 0.9, 0.3))]
    vs, fs, inst, off = [], [], [], 0
    for i, (v, f) in enumerate(parts):
        if i == 0:
            f = f[:, [0, 2, 1]]                                                  # room seen from inside
        vs.append(v)
        fs.append(f + off)
        inst.append(torch.full((len(f),), i + 1, dtype=torch.int32))
        off += len(v)
    v, f, inst = torch.cat(vs), torch.cat(fs), torch.cat(inst)
    w2c = torch.as_tensor(look_at((1.6, 1.7, 2.2), (0.0, 0.8, 0.0)), dtype=torch.float32)
    K = torch.as_tensor(intrinsics_from_fov(70.0, 96, 72), dtype=torch.float32)
    v_cam = v @ w2c[:3, :3].T + w2c[:3, 3]
    return v_cam, f, inst, K


def _images(device):
    v, f, inst, K = _golden_scene()
    fr = rasterize(v.to(device), f, K.to(device), (72, 96))
    seg = segmentation_image(inst, fr).cpu()
    pal = (instance_palette(8) * 255).round().to(torch.uint8)
    seg_rgb = torch.where(seg[None] > 0, pal[seg].permute(2, 0, 1), 0)
    return {"depth": depth_image(fr.depth.cpu(), near=0.5, far=6.0),
            "segmentation": seg_rgb,
            "shading": shade_lambert(fr, v.to(device), f, face_colors=instance_palette(8)[inst], smooth=False).cpu()}


@pytest.mark.parametrize("name", ["depth", "segmentation", "shading"])
def test_golden_images(name, device):
    import cv2

    img = _images(device)[name].permute(1, 2, 0).numpy()
    path = GOLDEN / f"{name}.png"
    if REGEN and device.type == "cpu":
        GOLDEN.mkdir(exist_ok=True)
        cv2.imwrite(str(path), img[:, :, ::-1])
    ref = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert ref is not None, f"missing golden image {path}; run with TRUMANS_VISION_REGEN_GOLDEN=1"
    ref = ref[:, :, ::-1].astype(int)
    diff = np.abs(img.astype(int) - ref).max(-1)
    # tolerance: a few edge pixels may flip between surfaces, values elsewhere within 2 levels
    assert (diff > 2).mean() <= 0.01, (diff > 2).mean()


def test_shared_normals_and_axis_light_give_the_same_bytes(device):
    """Passing precomputed pixel normals, and the head light's shortcut |n_z|, change no byte compared with
    recomputing them and with the general |n . l| of the same light."""
    from trumans_vision.renderers.shading import pixel_normals

    vs, fs = uv_sphere(16, 0.8)
    v = (vs + torch.tensor([0.1, 0.05, 2.0])).to(device)
    fr = rasterize(v, fs, K64.to(device), (48, 64))
    cols = torch.rand(len(fs), 3, generator=torch.Generator().manual_seed(1))
    n = pixel_normals(fr, v, fs)
    a = shade_lambert(fr, v, fs, face_colors=cols)
    assert torch.equal(a, shade_lambert(fr, v, fs, face_colors=cols, normals=n))
    assert torch.equal(normal_map(fr, v, fs), normal_map(fr, v, fs, normals=n))
    # general formula of the same light
    inten = 0.3 + 0.7 * (n * torch.tensor([0.0, 0.0, -1.0], device=device)).sum(-1).abs()
    ref = (cols.to(device)[fr.face_id.clamp(min=0)] * inten[..., None] * 255.0).round().clamp(0, 255).to(torch.uint8)
    ref = torch.where(fr.mask[..., None], ref, 0).movedim(-1, -3)
    assert torch.equal(a, ref)
    assert (a[:, fr.mask].float().mean() > 50) and (a[:, ~fr.mask] == 0).all()


def test_normals_face_the_camera_along_the_view_ray_at_a_wide_views_edge():
    """A wall seen at a grazing angle near the right edge of a 76-degree view: its visible side's normal
    (-1, 0, 0.3) has n_z > 0 but n . ray < 0. Orientation by the view ray keeps it; orienting by the sign
    of n_z (the old rule) flipped it to the back side."""
    K = torch.as_tensor(intrinsics_from_fov(76.0, 64, 48), dtype=torch.float32)
    n_vis = torch.tensor([-1.0, 0.0, 0.3]) / math.sqrt(1.09)
    # plane -x + 0.3 z = -0.55 (x = 0.55 + 0.3 z), a quad over y in [-1, 1], z in [1.2, 1.8]
    pts = torch.tensor([[0.55 + 0.3 * z, y, z] for z in (1.2, 1.8) for y in (-1.0, 1.0)])
    for faces in (torch.tensor([[0, 1, 3], [0, 3, 2]]), torch.tensor([[0, 3, 1], [0, 2, 3]])):  # both windings
        fr = rasterize(pts, faces, K, (48, 64))
        m = fr.mask
        assert m.sum() > 20 and m[:, :40].sum() == 0                     # only near the right edge
        for smooth in (False, True):
            n = normal_map(fr, pts, faces, smooth=smooth)[:, m].T        # (P, 3)
            assert torch.allclose(n, n_vis.expand_as(n), atol=1e-5), smooth
    # where n_z and the view ray agree (a plane facing the camera head-on), nothing changes
    v, f = _plane()
    fr = rasterize(v, f, K64, (48, 64))
    assert torch.allclose(normal_map(fr, v, f)[:, fr.mask].T, torch.tensor([0.0, 0.0, -1.0]), atol=1e-6)


def test_light_intensities_and_lit_rgb_match_hand_computed_values():
    """Two-sided head light, one-sided directional lights (clamped per light, summed), and the uint8
    encoding, on normals chosen by hand."""
    s2 = math.sqrt(0.5)
    n = torch.tensor([[[0.0, 0.0, -1.0], [0.0, 0.0, 1.0], [s2, 0.0, -s2], [0.0, -1.0, 0.0]]])   # (1, 4, 3)
    head = lambert_intensity(n)
    np.testing.assert_allclose(head.numpy(), [[1.0, 1.0, 0.3 + 0.7 * s2, 0.3]], atol=1e-6)
    np.testing.assert_allclose(lambert_intensity(n, (1.0, 0.0, 0.0), 0.5).numpy(), [[0.5, 0.5, 0.5 + 0.5 * s2, 0.5]],
                               atol=1e-6)
    d = torch.tensor([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])                 # towards the lights
    w = torch.tensor([0.4, 0.2])
    got = directional_intensity(n, d, w, 0.25)
    want = [0.25 + 0.4, 0.25, 0.25 + 0.4 * s2 + 0.2 * s2, 0.25]           # a light behind adds nothing
    np.testing.assert_allclose(got.numpy(), [want], atol=1e-6)
    rgb = lit_rgb(torch.full((1, 4, 3), 0.5), got, torch.tensor([[True, True, False, True]]), (1, 2, 3))
    assert rgb.shape == (3, 1, 4) and rgb.dtype == torch.uint8
    assert rgb[:, 0, 0].tolist() == [round(0.5 * 0.65 * 255)] * 3 and rgb[:, 0, 2].tolist() == [1, 2, 3]
    with pytest.raises(ValueError, match="ambient"):
        lambert_intensity(n, ambient=1.5)
