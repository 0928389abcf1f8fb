"""Texture sampling: perspective-correct UVs, bilinear lookups with repeat, mipmaps (CPU and CUDA)."""

import math

import numpy as np
import pytest
import torch

from tests.renderers.texref import bilinear_repeat, checker, ray_cast_bary, uv_cube
from trumans_vision.renderers import interpolate, rasterize
from trumans_vision.renderers.texture import (
    MipTexture,
    sample_bilinear,
    sample_texture,
    shade_albedo,
    uv_derivative_table,
    uv_derivatives,
)

K64 = np.array([[64.0, 0.0, 32.0], [0.0, 64.0, 32.0], [0.0, 0.0, 1.0]])
RED = (255, 0, 0)


def _quad(z=2.0, tilt_deg=0.0, half=1.0, uv_scale=1.0):
    """Square facing the camera, image-upright UVs (camera y is down, texture v is up), tilted about x."""
    v = np.array([[-half, -half, 0], [half, -half, 0], [half, half, 0], [-half, half, 0]], np.float64)
    t = math.radians(tilt_deg)
    rot = np.array([[1, 0, 0], [0, math.cos(t), -math.sin(t)], [0, math.sin(t), math.cos(t)]])
    v = v @ rot.T + [0, 0, z]
    f = np.array([[0, 2, 1], [0, 3, 2]], np.int64)
    uv = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float64) * uv_scale
    return v.astype(np.float32), f, uv[f].astype(np.float32)


def _render(v, f, cuv, tex, device, K=K64, size=(64, 64), mipmaps=True):
    frags = rasterize(torch.as_tensor(v, device=device), torch.as_tensor(f, device=device),
                      torch.as_tensor(K, dtype=torch.float32, device=device), size)
    nf = len(f)
    mip = dict(vertices_cam=torch.as_tensor(v), faces=torch.as_tensor(f), K=torch.as_tensor(K)) if mipmaps else {}
    albedo = shade_albedo(frags, torch.as_tensor(cuv, device=device), torch.zeros(nf, dtype=torch.int64),
                          torch.ones(nf, 3), [MipTexture.from_image(tex)], **mip)
    return albedo.cpu().numpy(), frags.face_id.cpu().numpy()


def _reference(v, f, cuv, tex, K=K64, size=(64, 64)):
    face, bary, screen = ray_cast_bary(v, f, K, *size)
    c = cuv[face.clip(0)]                                                  # (H, W, 3, 2)
    uv3d = (bary[..., None] * c).sum(-2)
    uv2d = (screen[..., None] * c).sum(-2)
    return face, bilinear_repeat(tex, uv3d), bilinear_repeat(tex, uv2d)


def test_quad_checkerboard_at_known_pixels(device):
    # 8 x 8 cells of 4 x 4 texels on a 2 m quad at 2 m: 2 pixels per texel, 8 pixels per cell
    tex = checker(8, 4, corner=RED)
    v, f, cuv = _quad()
    alb, fid = _render(v, f, cuv, tex, device)
    assert (fid >= 0).all()
    for i in range(8):
        for j in range(8):
            want = (1.0, 1.0, 1.0) if (i + j) % 2 == 0 else (0.0, 0.0, 0.0)
            if (i, j) == (0, 0):
                want = (1.0, 0.0, 0.0)           # texture row 0 (v = 1) is the TOP of the image
            for r, c in ((8 * i + 3, 8 * j + 3), (8 * i + 4, 8 * j + 4)):
                np.testing.assert_array_equal(alb[r, c], np.float32(want))
    assert alb[60, 3].tolist() == [0.0, 0.0, 0.0]   # bottom-left cell (7, 0) is black, not the red corner
    face, ref, _ = _reference(v, f, cuv, tex)
    np.testing.assert_allclose(alb, ref, atol=2e-5)


def test_perspective_correct_against_numpy_ray_caster(device):
    tex = checker(6, 8, a=(230, 40, 40), b=(20, 60, 200))
    v, f, cuv = _quad(z=2.4, tilt_deg=60.0, half=1.2)
    alb, fid = _render(v, f, cuv, tex, device, mipmaps=False)
    face, ref, affine = _reference(v, f, cuv, tex)
    same = (face == fid) & (face >= 0)
    assert same.sum() > 1500
    assert np.abs(alb - ref)[same].max() < 2e-4
    # the screen-space (affine) reading of the barycentrics is visibly wrong on this slanted quad
    assert np.abs(affine - ref)[same].max() > 0.5


def test_uv_cube_against_numpy_and_known_pixels(device):
    tex = checker(4, 8, corner=RED)
    v, f, cuv = uv_cube((0.0, 0.0, 0.0), 1.0, repeat_face=0)
    ang = math.radians(35.0)
    Ry = np.array([[math.cos(ang), 0, math.sin(ang)], [0, 1, 0], [-math.sin(ang), 0, math.cos(ang)]])
    ax = math.radians(-25.0)
    Rx = np.array([[1, 0, 0], [0, math.cos(ax), -math.sin(ax)], [0, math.sin(ax), math.cos(ax)]])
    R = Rx @ Ry
    vc = (v.astype(np.float64) @ R.T + [0, 0, 3.0]).astype(np.float32)
    K = np.array([[110.0, 0, 48], [0, 110.0, 48], [0, 0, 1]])
    alb, fid = _render(vc, f, cuv, tex, device, K=K, size=(96, 96), mipmaps=False)
    face, ref, _ = _reference(vc, f, cuv, tex, K=K, size=(96, 96))
    same = (face == fid) & (face >= 0)
    assert len(np.unique(face[face >= 0] // 2)) == 3                         # three sides visible
    assert np.abs(alb - ref)[same].max() < 2e-4
    # known pixels: the point at uv (0.375, 0.375) of each visible side is the centre of cell (row 2, col 1)
    # of the 4 x 4 checker -> black; uv (0.125, 0.875) the centre of the top-left (red) cell. Side 0 maps
    # [0, 2]^2: there the point at uv + (1, 1) must show the same (repeat addressing).
    for side in np.unique(face[face >= 0] // 2):
        tri = 2 * side
        corners = vc[f[tri]].astype(np.float64)
        for uvw, want in (((0.375, 0.375), (0.0, 0.0, 0.0)), ((0.125, 0.875), (1.0, 0.0, 0.0))):
            target = np.asarray(uvw) + (1.0 if side == 0 else 0.0)
            # solve for the barycentrics of target in the first triangle's UV chart (the point may lie in
            # the second triangle: use the quad's affine map, the same plane)
            A = np.stack([cuv[tri, 1] - cuv[tri, 0], cuv[tri, 2] - cuv[tri, 0]], 1)
            b1, b2 = np.linalg.solve(A, target - cuv[tri, 0])
            p = corners[0] + b1 * (corners[1] - corners[0]) + b2 * (corners[2] - corners[0])
            px = (K @ p)[:2] / p[2]
            c, r = int(px[0]), int(px[1])
            np.testing.assert_allclose(alb[r, c], want, atol=1e-6)


def test_minified_checkerboard_averages_instead_of_aliasing(device):
    tex = checker(128, 1)                                                   # 1-texel cells, 128 x 128
    v, f, cuv = _quad(z=2.0, half=1.0, uv_scale=1.0)
    K = np.array([[15.0, 0, 16], [0, 15.0, 16], [0, 0, 1]])                # 15 px across: 8.5 texels a pixel
    mip, fid = _render(v, f, cuv, tex, device, K=K, size=(32, 32))
    flat, _ = _render(v, f, cuv, tex, device, K=K, size=(32, 32), mipmaps=False)
    inner = np.zeros_like(fid, bool)
    inner[9:23, 9:23] = True
    assert (fid[inner] >= 0).all()
    assert abs(mip[inner].mean() - 0.5) < 0.02 and mip[inner].std() < 0.02
    assert flat[inner].std() > 0.1                                          # plain bilinear aliases


def test_mip_levels_are_area_averages():
    img = np.arange(4 * 4 * 3, dtype=np.uint8).reshape(4, 4, 3) * 5
    t = MipTexture.from_image(img)
    assert [tuple(x.shape) for x in t.levels] == [(4, 4, 3), (2, 2, 3), (1, 1, 3)]
    want = img.astype(np.float64).reshape(2, 2, 2, 2, 3).mean((1, 3))
    np.testing.assert_array_equal(t.levels[1].numpy(), np.round(want).astype(np.uint8))
    np.testing.assert_array_equal(t.levels[2].numpy()[0, 0], np.round(img.reshape(-1, 3).mean(0)).astype(np.uint8))
    big = MipTexture.from_image(np.zeros((40, 20, 3), np.uint8), max_size=16)
    assert big.size == (10, 5)
    with pytest.raises(TypeError, match="uint8"):
        MipTexture.from_image(np.zeros((4, 4, 3), np.float32))
    with pytest.raises(ValueError, match="image"):
        MipTexture.from_image(np.zeros((4, 4), np.uint8))


def test_bilinear_repeat_and_reference_agree(device):
    rng = np.random.default_rng(0)
    tex = rng.integers(0, 256, (5, 7, 3), dtype=np.uint8)
    uv = rng.uniform(-3, 3, (500, 2)).astype(np.float32)
    got = sample_bilinear(torch.as_tensor(tex, device=device), torch.as_tensor(uv, device=device)).cpu().numpy()
    np.testing.assert_allclose(got, bilinear_repeat(tex, uv), atol=3e-5)
    # texel centres return the texel; wrapping by whole periods changes nothing
    c = np.array([[(2 + 0.5) / 7, 1 - (3 + 0.5) / 5]], np.float32)
    t = torch.as_tensor(tex, device=device)
    np.testing.assert_allclose(sample_bilinear(t, torch.as_tensor(c, device=device)).cpu().numpy()[0],
                               tex[3, 2] / 255.0, atol=1e-6)
    np.testing.assert_allclose(sample_bilinear(t, torch.as_tensor(c + [2.0, -3.0], device=device)).cpu().numpy()[0],
                               tex[3, 2] / 255.0, atol=1e-5)
    tl = sample_texture(MipTexture.from_image(tex), torch.as_tensor(uv, device=device),
                        torch.zeros(500, device=device)).cpu().numpy()
    np.testing.assert_allclose(tl, got, atol=1e-6)


def test_uv_derivatives_match_numpy_finite_differences(device):
    v, f, cuv = _quad(z=2.4, tilt_deg=60.0, half=1.2, uv_scale=3.0)
    frags = rasterize(torch.as_tensor(v, device=device), torch.as_tensor(f, device=device),
                      torch.as_tensor(K64, dtype=torch.float32, device=device), (64, 64))
    face, bary, _ = ray_cast_bary(v, f, K64, 64, 64)
    uvn = (bary[..., None] * cuv[face.clip(0)]).sum(-2)                  # (H, W, 2) numpy, float64
    hit = face >= 0
    inner = hit.copy()
    inner[:, [0, -1]] = False
    inner[[0, -1], :] = False
    inner &= np.roll(hit, 1, 0) & np.roll(hit, -1, 0) & np.roll(hit, 1, 1) & np.roll(hit, -1, 1)
    ddx = (np.roll(uvn, -1, 1) - np.roll(uvn, 1, 1)) / 2                  # central differences
    ddy = (np.roll(uvn, -1, 0) - np.roll(uvn, 1, 0)) / 2
    want = np.concatenate([ddx, ddy], -1)[inner]
    pix = torch.as_tensor(np.flatnonzero(inner), device=device)
    fp = frags.face_id.reshape(-1)[pix]
    cu = torch.as_tensor(cuv, device=device)[fp]
    uv = (frags.bary.reshape(-1, 3)[pix][:, :, None] * cu).sum(1)
    table = uv_derivative_table(torch.as_tensor(v, device=device), torch.as_tensor(f, device=device),
                                torch.as_tensor(cuv, device=device), torch.as_tensor(K64))
    got = uv_derivatives(table[fp], uv, frags.depth.reshape(-1)[pix]).cpu().numpy()
    assert inner.sum() > 800
    scale = np.abs(want).max(1, keepdims=True)
    assert np.abs(got - want).max() / scale.min() < 0.02
    assert np.abs(want[:, 3]).max() > 3 * np.abs(want[:, 3]).min()        # the footprint really varies


def test_untextured_faces_keep_their_colour_and_nan_uv_means_none(device):
    v, f, cuv = _quad()
    frags = rasterize(torch.as_tensor(v, device=device), torch.as_tensor(f), torch.as_tensor(K64, dtype=torch.float32),
                      (64, 64))
    cuv = torch.as_tensor(cuv)
    cuv[1] = float("nan")
    col = torch.tensor([[1.0, 0.5, 0.25], [0.2, 0.4, 0.6]])
    grey = MipTexture.from_image(np.full((2, 2, 3), 128, np.uint8))
    alb = shade_albedo(frags, cuv, torch.tensor([0, 0]), col, [grey], vertices_cam=torch.as_tensor(v),
                       faces=torch.as_tensor(f), K=torch.as_tensor(K64))
    fid = frags.face_id.cpu()
    a = alb.cpu()
    np.testing.assert_allclose(a[fid == 1].numpy(), np.broadcast_to([0.2, 0.4, 0.6], a[fid == 1].shape), atol=1e-7)
    np.testing.assert_allclose(a[fid == 0].numpy(), np.broadcast_to(np.array([1.0, 0.5, 0.25]) * 128 / 255,
                                                                   a[fid == 0].shape), atol=1e-6)
    per_corner = interpolate(cuv, None, frags, per="corner").cpu()          # NaN corners: NaN on that face only
    assert torch.isnan(per_corner[fid == 1]).all() and bool(torch.isfinite(per_corner[fid == 0]).all())
