"""Exactness of rasterize(): coverage, fill rule, depth, near clipping, barycentrics, batching, culling."""

import math

import numpy as np
import pytest
import torch

from tests.renderers.meshes import box, grid_plane, inside_margin, ray_cast, uv_sphere
from trumans_vision.renderers import Fragments, interpolate, rasterize

K64 = torch.tensor([[60.0, 0.0, 32.0], [0.0, 60.0, 24.0], [0.0, 0.0, 1.0]])


def _pixel_tri(p, device, z=1.0, K=K64):
    """Triangle from pixel-space corners p (3, 2) placed at depth z."""
    p = torch.as_tensor(p, dtype=torch.float32)
    x = (p[:, 0] - K[0, 2]) / K[0, 0] * z
    y = (p[:, 1] - K[1, 2]) / K[1, 1] * z
    return torch.stack([x, y, torch.full_like(x, z)], -1).to(device)


def _brute_cover(p, height, width):
    """Top-left rule point-in-triangle in float64 for a triangle given in pixel coordinates."""
    p = np.asarray(p, np.float64)
    if (p[1, 0] - p[0, 0]) * (p[2, 1] - p[0, 1]) - (p[1, 1] - p[0, 1]) * (p[2, 0] - p[0, 0]) < 0:
        p = p[[0, 2, 1]]
    uu, vv = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    ok = np.ones((height, width), bool)
    for i, j in ((0, 1), (1, 2), (2, 0)):
        (xi, yi), (xj, yj) = p[i], p[j]
        e = (xi - uu) * (yj - vv) - (yi - vv) * (xj - uu)
        tl = (yj - yi < 0) or (yj == yi and xj - xi > 0)
        ok &= (e >= 0) if tl else (e > 0)
    return ok


def test_fragments_shapes_and_background(device):
    v = _pixel_tri([[10, 10], [30, 12], [15, 40]], device)
    fr = rasterize(v, torch.tensor([[0, 1, 2]]), K64.to(device), (48, 64))
    assert isinstance(fr, Fragments)
    assert fr.depth.shape == (48, 64) and fr.depth.dtype == torch.float32
    assert fr.face_id.shape == (48, 64) and fr.face_id.dtype == torch.int64
    assert fr.bary.shape == (48, 64, 3)
    bg = fr.face_id == -1
    assert bg.any() and (fr.depth[bg] == 0).all() and (fr.bary[bg] == 0).all()
    assert fr.depth.device.type == device.type


@pytest.mark.parametrize("seed", range(4))
def test_covered_count_matches_area_and_point_in_triangle(seed, device):
    g = np.random.default_rng(seed)
    p = g.uniform([2, 2], [62, 46], size=(3, 2))
    fr = rasterize(_pixel_tri(p, device), torch.tensor([[0, 1, 2]]), K64.to(device), (48, 64))
    cover = fr.mask.cpu().numpy()
    area = 0.5 * abs((p[1, 0] - p[0, 0]) * (p[2, 1] - p[0, 1]) - (p[1, 1] - p[0, 1]) * (p[2, 0] - p[0, 0]))
    perim = sum(np.linalg.norm(p[i] - p[(i + 1) % 3]) for i in range(3))
    assert abs(cover.sum() - area) <= perim * math.sqrt(2) / 2 + 1
    brute = _brute_cover(p, 48, 64)
    # identical except pixel centres within snapping distance (1/256 px) of an edge
    margin = inside_margin(_pixel_tri(p, "cpu"), [[0, 1, 2]], K64, 48, 64)
    assert ((cover != brute) <= (margin < 0.01)).all()


def test_fill_rule_shared_edge_through_pixel_centres(device):
    # square with corners on pixel centres, split along the diagonal that passes through pixel centres
    sq = [[2.5, 2.5], [10.5, 2.5], [10.5, 10.5], [2.5, 10.5]]
    v = _pixel_tri(sq[:3], device)
    v = torch.cat([v, _pixel_tri([sq[0], sq[3], sq[2]], device)])
    f = torch.tensor([[0, 1, 2], [3, 4, 5]])
    single = [rasterize(v, f[i:i + 1], K64.to(device), (48, 64)).mask.cpu().numpy().astype(int) for i in range(2)]
    total = single[0] + single[1]
    assert total.max() == 1                                               # never twice
    # top-left rule: left and top sides in, right and bottom out -> columns 2..9, rows 2..9
    expected = np.zeros((48, 64), int)
    expected[2:10, 2:10] = 1
    assert (total == expected).all()
    both = rasterize(v, f, K64.to(device), (48, 64)).mask.cpu().numpy()
    assert (both == expected.astype(bool)).all()
    # the diagonal pixels (centre exactly on the shared edge) go to exactly one of the two triangles
    diag = [(i, i) for i in range(3, 10)]
    assert all(single[0][r, c] + single[1][r, c] == 1 for r, c in diag)


def test_closed_sphere_no_cracks_each_pixel_once(device):
    v, f = uv_sphere(16, 0.5, (0.05, -0.03, 2.0))
    fr = rasterize(v.to(device), f, K64.to(device), (48, 64), cull_backfaces=True)
    cover = fr.mask.cpu().numpy()
    # silhouette of the tessellated sphere: every pixel with a ray hit per the ray caster is covered
    ref_depth, _ = ray_cast(v, f, K64, 48, 64)
    margin = inside_margin(v, f, K64, 48, 64)
    assert ((cover != (ref_depth > 0)) <= (margin < 0.01)).all()
    # each pixel covered by exactly one front face: sum of single-face masks
    front = torch.nonzero(fr.face_id.flatten().unique() >= 0).numel()
    assert front > 50
    counts = np.zeros((48, 64), int)
    for i in range(len(f)):
        m = rasterize(v.to(device), f[i:i + 1], K64.to(device), (48, 64), cull_backfaces=True).mask
        counts += m.cpu().numpy()
    assert counts.max() == 1
    assert (counts.astype(bool) == cover).all()


def test_planar_grid_with_edges_on_pixel_centres_covered_once(device):
    # grid vertices on pixel centres (u = 4.5 + 4 i): every shared edge passes through pixel centres
    z = 1.5
    x0, x1 = (4.5 - 32) / 60 * z, (60.5 - 32) / 60 * z
    y0, y1 = (4.5 - 24) / 60 * z, (44.5 - 24) / 60 * z
    v, f = grid_plane(14, 10, x0, x1, y0, y1, z)
    counts = np.zeros((48, 64), int)
    for i in range(len(f)):
        counts += rasterize(v.to(device), f[i:i + 1], K64.to(device), (48, 64)).mask.cpu().numpy()
    expected = np.zeros((48, 64), int)
    expected[4:44, 4:60] = 1
    assert (counts == expected).all()
    fr = rasterize(v.to(device), f, K64.to(device), (48, 64))
    assert (fr.mask.cpu().numpy() == expected.astype(bool)).all()
    # axis-aligned plane: depth exact
    assert (fr.depth[fr.mask] - z).abs().max().item() < 1e-5


def test_nearer_surface_wins_and_ties_go_to_smaller_face_id(device):
    far = _pixel_tri([[5, 5], [60, 5], [5, 45]], device, z=3.0)
    near = _pixel_tri([[10, 8], [50, 8], [10, 40]], device, z=2.0)
    K = K64.to(device)
    for order in ((far, near), (near, far)):
        v = torch.cat(order)
        fr = rasterize(v, torch.tensor([[0, 1, 2], [3, 4, 5]]), K, (48, 64))
        near_id = 1 if order[0] is far else 0
        assert fr.face_id[20, 15].item() == near_id
        assert abs(fr.depth[20, 15].item() - 2.0) < 1e-5
        assert abs(fr.depth[40, 8].item() - 3.0) < 1e-5
    same = torch.cat([near, near])
    fr = rasterize(same, torch.tensor([[0, 1, 2], [3, 4, 5]]), K, (48, 64))
    assert set(fr.face_id[fr.mask].unique().tolist()) == {0}
    fr = rasterize(same, torch.tensor([[3, 4, 5], [0, 1, 2]]), K, (48, 64))
    assert set(fr.face_id[fr.mask].unique().tolist()) == {0}


def test_slanted_plane_depth_matches_analytic(device):
    # plane n . p = d with n = (0.3, -0.2, 1) normalised, d = 2
    n = torch.tensor([0.3, -0.2, 1.0])
    dval = 2.0
    xy = torch.tensor([[-3.0, -3.0], [3.0, -3.0], [3.0, 3.0], [-3.0, 3.0]])
    zc = (dval - xy @ n[:2]) / n[2]
    v = torch.cat([xy, zc[:, None]], 1)
    f = torch.tensor([[0, 2, 1], [0, 3, 2]])
    fr = rasterize(v.to(device), f, K64.to(device), (48, 64))
    uu, vv = torch.meshgrid(torch.arange(64) + 0.5, torch.arange(48) + 0.5, indexing="xy")
    ray = torch.stack([(uu - 32) / 60, (vv - 24) / 60, torch.ones_like(uu)], -1)
    z = dval / (ray @ n)
    assert fr.mask.all()
    assert (fr.depth.cpu() - z).abs().max().item() < 1e-5


def test_barycentrics_reproduce_positions(device):
    g = torch.Generator().manual_seed(0)
    v, f = uv_sphere(12, 0.6, (0.1, 0.0, 2.5))
    v = v + 0.02 * torch.randn(v.shape, generator=g)
    fr = rasterize(v.to(device), f, K64.to(device), (48, 64))
    pos = interpolate(v.to(device), f, fr).cpu()
    m = fr.mask.cpu()
    uu, vv = torch.meshgrid(torch.arange(64) + 0.5, torch.arange(48) + 0.5, indexing="xy")
    ray = torch.stack([(uu - 32) / 60, (vv - 24) / 60, torch.ones_like(uu)], -1)
    p_ray = ray * fr.depth.cpu()[..., None]
    assert (pos[m] - p_ray[m]).abs().max().item() < 1e-4
    b = fr.bary.cpu()[m]
    assert (b.sum(-1) - 1).abs().max().item() < 1e-5
    assert b.min().item() > -1e-2        # only vertex snapping (1/256 px) can push a centre just outside


def test_distant_small_triangles_stay_precise(device):
    # 2 cm triangles 40 m away seen through a long lens: float32 setup relative to vertex A
    K = torch.tensor([[12000.0, 0, 32], [0, 12000.0, 24], [0, 0, 1]])
    v, f = grid_plane(8, 6, -0.08, 0.08, -0.06, 0.06, 40.0)
    rot = torch.tensor([[1.0, 0, 0], [0, math.cos(0.5), -math.sin(0.5)], [0, math.sin(0.5), math.cos(0.5)]])
    v = (v - torch.tensor([0, 0, 40.0])) @ rot.T + torch.tensor([0.01, 0.0, 40.0])
    fr = rasterize(v.to(device), f, K.to(device), (48, 64))
    pos = interpolate(v.to(device), f, fr).cpu()
    m = fr.mask.cpu()
    assert m.sum() > 500
    ref, ref_face = ray_cast(v, f, K, 48, 64)
    assert np.abs(fr.depth.cpu().numpy()[m.numpy()] - ref[m.numpy()]).max() < 1e-3
    uu, vv = torch.meshgrid(torch.arange(64) + 0.5, torch.arange(48) + 0.5, indexing="xy")
    ray = torch.stack([(uu - 32) / 12000, (vv - 24) / 12000, torch.ones_like(uu)], -1)
    assert (pos[m] - (ray * fr.depth.cpu()[..., None])[m]).abs().max().item() < 1e-4


def test_near_plane_crossing_triangle_renders_visible_part(device):
    # a floor-like triangle from behind the camera to far ahead (y = 0.5 below the camera)
    v = torch.tensor([[-2.0, 0.5, -1.0], [2.0, 0.5, -1.0], [0.0, 0.5, 6.0]])
    f = torch.tensor([[0, 1, 2]])
    fr = rasterize(v.to(device), f, K64.to(device), (48, 64), near=0.05)
    ref, _ = ray_cast(v, f, K64, 48, 64, near=0.05)
    cover = fr.mask.cpu().numpy()
    assert cover.sum() > 300                                             # not dropped
    diff = cover != (ref > 0)
    assert diff.sum() <= 2
    both = cover & (ref > 0)
    assert np.abs(fr.depth.cpu().numpy()[both] - ref[both]).max() < 1e-4
    # barycentrics refer to the original vertices: interpolating them gives points on the ray
    pos = interpolate(v.to(device), f, fr).cpu().numpy()
    assert np.abs(pos[cover][:, 1] - 0.5).max() < 1e-4
    assert np.abs(pos[cover][:, 2] - fr.depth.cpu().numpy()[cover]).max() < 1e-4
    # entirely behind the near plane: nothing
    fr2 = rasterize(v.to(device) - torch.tensor([0, 0, 7.0], device=device), f, K64.to(device), (48, 64))
    assert not fr2.mask.any()


def test_camera_inside_box_room_sees_walls_everywhere(device):
    v, f = box((0.0, 0.0, 0.0), (5.0, 3.0, 5.0))
    fr = rasterize(v.to(device), f, K64.to(device), (48, 64))
    assert fr.mask.all()                                                 # walls pass behind the camera
    ref, _ = ray_cast(v, f, K64, 48, 64)
    assert np.abs(fr.depth.cpu().numpy() - ref).max() < 1e-4


@pytest.mark.parametrize("seed", range(3))
def test_agrees_with_brute_force_ray_caster(seed, device):
    g = np.random.default_rng(100 + seed)
    n = 12
    centers = g.uniform([-1.2, -0.9, -0.3], [1.2, 0.9, 3.0], size=(n, 1, 3))
    v = (centers + g.normal(0, 0.5, size=(n, 3, 3))).reshape(-1, 3).astype(np.float32)
    f = np.arange(3 * n).reshape(n, 3)
    fr = rasterize(torch.from_numpy(v).to(device), torch.from_numpy(f), K64.to(device), (48, 64), near=0.05)
    ref, ref_face = ray_cast(v, f, K64, 48, 64, near=0.05)
    cover, rc = fr.mask.cpu().numpy(), ref > 0
    diff = cover != rc
    assert diff.sum() <= 3, diff.sum()
    same = (fr.face_id.cpu().numpy() == ref_face) & cover
    assert same.sum() >= 0.97 * (cover & rc).sum()
    assert np.abs(fr.depth.cpu().numpy()[same] - ref[same]).max() < 1e-4


def test_batched_equals_per_item(device):
    v, f = uv_sphere(10, 0.5, (0.0, 0.0, 2.0))
    vb = torch.stack([v, v + torch.tensor([0.3, 0.1, 0.5]), v * 0.7 + torch.tensor([0.0, 0.0, 1.0])]).to(device)
    Kb = torch.stack([K64, K64 * torch.tensor([[1.2], [1.2], [1.0]]), K64]).to(device)
    frb = rasterize(vb, f, Kb, (48, 64))
    assert frb.depth.shape == (3, 48, 64) and frb.bary.shape == (3, 48, 64, 3)
    for i in range(3):
        fr = rasterize(vb[i], f, Kb[i], (48, 64))
        assert torch.equal(fr.face_id, frb.face_id[i])
        assert torch.equal(fr.depth, frb.depth[i])
        assert torch.equal(fr.bary, frb.bary[i])
    assert interpolate(vb, f, frb).shape == (3, 48, 64, 3)


def test_backface_culling(device):
    v = _pixel_tri([[10, 10], [40, 10], [10, 40]], device)              # clockwise on screen = back face
    K = K64.to(device)
    f_back = torch.tensor([[0, 1, 2]])
    f_front = torch.tensor([[0, 2, 1]])
    assert rasterize(v, f_back, K, (48, 64)).mask.sum() > 100
    assert not rasterize(v, f_back, K, (48, 64), cull_backfaces=True).mask.any()
    assert rasterize(v, f_front, K, (48, 64), cull_backfaces=True).mask.sum() > 100
    # a closed sphere from outside: culling keeps exactly the visible surface
    vs, fs = uv_sphere(12, 0.5, (0.0, 0.0, 2.0))
    a = rasterize(vs.to(device), fs, K, (48, 64))
    b = rasterize(vs.to(device), fs, K, (48, 64), cull_backfaces=True)
    assert torch.equal(a.mask, b.mask)
    assert (a.depth - b.depth).abs().max().item() < 1e-6


def test_opencv_axes_not_opengl(device):
    # OpenCV: +x right, +y DOWN, +z forward. A triangle at x > 0, y > 0, z > 0 lands bottom-right.
    v = torch.tensor([[0.2, 0.15, 1.0], [0.35, 0.15, 1.0], [0.2, 0.3, 1.0]], device=device)
    fr = rasterize(v, torch.tensor([[0, 1, 2]]), K64.to(device), (48, 64))
    rows, cols = torch.nonzero(fr.mask, as_tuple=True)
    assert rows.numel() > 0
    assert rows.min().item() >= 24 and cols.min().item() >= 32             # bottom-right quadrant
    # projected like u = fx x / z + cx, v = fy y / z + cy (the OpenGL reading puts it top-right)
    assert abs(cols.min().item() - (60 * 0.2 + 32)) <= 1 and abs(rows.min().item() - (60 * 0.15 + 24)) <= 1
    # the same triangle at negative z (in front of an OpenGL camera) is behind an OpenCV camera
    v_gl = v * torch.tensor([1.0, -1.0, -1.0], device=device)
    assert not rasterize(v_gl, torch.tensor([[0, 1, 2]]), K64.to(device), (48, 64)).mask.any()


def test_input_errors():
    v = torch.zeros(3, 3)
    f = torch.tensor([[0, 1, 2]])
    with pytest.raises(ValueError, match="vertices_cam"):
        rasterize(torch.zeros(3, 2), f, K64, (48, 64))
    with pytest.raises(TypeError, match="faces"):
        rasterize(v, f.float(), K64, (48, 64))
    with pytest.raises(ValueError, match="faces"):
        rasterize(v, torch.tensor([[0, 1, 5]]), K64, (48, 64))
    with pytest.raises(ValueError, match="K"):
        rasterize(v, f, torch.eye(4), (48, 64))
    with pytest.raises(ValueError, match="image_size"):
        rasterize(v, f, K64, (0, 64))
    with pytest.raises(ValueError, match="near"):
        rasterize(v, f, K64, (48, 64), near=0.0)


def test_huge_triangle_clipped_by_guard_band(device):
    # a 20 km ground triangle through the camera's feet: crosses the near plane and the guard band
    v = torch.tensor([[-1e4, 0.4, -1e4], [1e4, 0.4, -1e4], [0.0, 0.4, 1e4]])
    f = torch.tensor([[0, 1, 2]])
    fr = rasterize(v.to(device), f, K64.to(device), (48, 64))
    ref, _ = ray_cast(v, f, K64, 48, 64)
    cover = fr.mask.cpu().numpy()
    assert cover.sum() > 600 and (cover != (ref > 0)).sum() <= 2
    both = cover & (ref > 0)
    assert np.abs(fr.depth.cpu().numpy()[both] - ref[both]).max() / ref[both].max() < 1e-4


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_interpolate_bit_identical_to_per_pixel_corner_sum(dtype, device):
    """The one-gather interpolate equals ``(bary[..., None] * attr[faces[face_id]]).sum(-2)`` (the formula of
    the previous implementation) bit for bit, unbatched and batched, background 0."""
    g = torch.Generator().manual_seed(3)
    v, f = uv_sphere(10, 0.7, (0.0, 0.0, 2.0))
    vb = torch.stack([v, v + torch.tensor([0.1, 0.0, 0.2])])
    frb = rasterize(vb.to(device), f, K64.to(device), (48, 64))
    attr = (torch.randn(2, len(v), 5, generator=g) * 10).to(dtype).to(device)
    for fr, a in ((Fragments(frb.depth[0], frb.face_id[0], frb.bary[0]), attr[0]), (frb, attr)):
        fid = fr.face_id
        vid = f.to(device)[fid.clamp(min=0)]
        vals = torch.stack([a[i][vid[i]] for i in range(2)]) if fid.dim() == 3 else a[vid]
        ref = (fr.bary.to(dtype)[..., None] * vals).sum(-2)
        ref = torch.where(fr.mask[..., None], ref, torch.zeros((), dtype=dtype, device=device))
        got = interpolate(a, f, fr)
        assert got.dtype == dtype and torch.equal(got, ref)
        assert fr.mask.any() and not fr.mask.all() and (got[~fr.mask] == 0).all()


def test_interpolate_per_face_and_per_corner_paths(device):
    """The face-id path copies each pixel's face row exactly (any dtype, background 0), the corner path equals
    the vertex path on corners taken from the vertices (bit for bit), and ``pixels`` picks the same values;
    unbatched and batched, with tables per image or shared."""
    g = torch.Generator().manual_seed(5)
    v, f = uv_sphere(10, 0.7, (0.0, 0.0, 2.0))
    vb = torch.stack([v, v + torch.tensor([0.15, 0.0, 0.3])])
    frb = rasterize(vb.to(device), f, K64.to(device), (48, 64))
    nf = len(f)
    ids = torch.randint(1, 1 << 30, (2, nf, 1), generator=g, dtype=torch.int32).to(device)
    vals = torch.randn(2, nf, 3, generator=g, dtype=torch.float64).to(device)
    attr = torch.randn(2, len(v), 4, generator=g).to(device)
    one = Fragments(frb.depth[1], frb.face_id[1], frb.bary[1])
    for fr, i_, v_, a_ in ((one, ids[1], vals[1], attr[1]), (frb, ids, vals, attr), (frb, ids[0], vals[0], attr[0])):
        fid = fr.face_id
        for table in (i_, v_):
            got = interpolate(table, None, fr, per="face")
            rows = table if table.dim() == 3 else table[None].expand(2, -1, -1)
            if fid.dim() == 2:
                want = table[fid.clamp(min=0)]
            else:
                want = torch.stack([rows[b][fid[b].clamp(min=0)] for b in range(2)])
            want = torch.where(fr.mask[..., None], want, torch.zeros((), dtype=table.dtype, device=device))
            assert got.dtype == table.dtype and torch.equal(got, want)
        corner = a_[..., f.to(device), :]                                  # (..., F, 3, C)
        assert torch.equal(interpolate(corner, None, fr, per="corner"), interpolate(a_, f, fr))
        pix = torch.nonzero(fr.mask.reshape(-1)).squeeze(1)[::7]
        assert pix.numel() > 50
        assert torch.equal(interpolate(corner, None, fr, per="corner", pixels=pix),
                           interpolate(a_, f, fr).reshape(-1, 4)[pix])
        assert torch.equal(interpolate(v_, None, fr, per="face", pixels=pix),
                           interpolate(v_, None, fr, per="face").reshape(-1, 3)[pix])
    assert one.mask.any() and not one.mask.all()


def test_interpolate_input_errors():
    v, f = uv_sphere(6, 0.7, (0.0, 0.0, 2.0))
    fr = rasterize(v, f, K64, (48, 64))
    with pytest.raises(ValueError, match="per: expected one of vertex, corner, face"):
        interpolate(v, f, fr, per="pixel")
    with pytest.raises(ValueError, match="faces: expected None for per-face"):
        interpolate(torch.zeros(len(f), 3), f, fr, per="face")
    with pytest.raises(ValueError, match=r"attributes: expected shape \(F, 3, C\)"):
        interpolate(torch.zeros(len(f), 2, 2), None, fr, per="corner")
    with pytest.raises(ValueError, match=r"attributes: expected shape \(V, C\) for per-vertex values of unbatched"):
        interpolate(v[None], f, fr)
    frb = rasterize(torch.stack([v, v]), f, K64, (48, 64))
    with pytest.raises(ValueError, match=r"\(2, F, C\)"):
        interpolate(torch.zeros(3, len(f), 1), None, frb, per="face")
