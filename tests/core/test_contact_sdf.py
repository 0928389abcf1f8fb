"""Signed distances and contact labels (trumans_vision.contact.sdf / torch_sdf, the arithmetic of contact.kernels)
against hand-computed cases and the brute force of tests/fixtures/brute_contact.py."""

import numpy as np
import pytest

from tests.fixtures.brute_contact import point_triangle_distance, winding_number
from trumans_vision.contact.sdf import (
    MeshPiece,
    box_mesh,
    contact_labels,
    pack_labels,
    scene_pieces,
    signed_distances,
    sphere_mesh,
    split_components,
    unpack_labels,
)


@pytest.fixture(scope="module")
def cube():
    v, f = box_mesh([0, 0, 0], [1, 1, 1])
    return MeshPiece.build(v, f, name="cube")


def test_cube_distances_analytic(cube):
    pts = np.array([
        [0.5, 0.5, 1.05],   # above the top face: 0.05
        [1.03, 1.04, 0.5],  # beside an edge: hypot(0.03, 0.04) = 0.05
        [1.02, 1.02, 1.01],  # beside a corner: sqrt(0.0009) = 0.03
        [0.5, 0.5, 0.99],   # 1 cm inside: -0.01
        [0.97, 0.5, 0.5],   # 3 cm inside the x = 1 face: -0.03
        [0.5, 0.5, 0.5],    # deep inside: clamped to -0.1
        [3.0, 3.0, 3.0],    # far outside: clamped to +0.1
    ])
    want = np.array([0.05, 0.05, 0.03, -0.01, -0.03, -0.1, 0.1])
    got = signed_distances(pts, [cube])
    assert got.dtype == np.float32
    np.testing.assert_allclose(got, want, atol=1e-6)
    # unclamped distances inside the cube are the distance to the nearest face
    np.testing.assert_allclose(cube.distance(pts[[5]], clamp=1.0), [0.5], atol=1e-12)


def test_one_cm_inside_object_is_minus_one_cm():
    v, f = box_mesh([-0.3, 0.0, -0.2], [0.3, 0.45, 0.2])  # a seat-sized box
    seat = MeshPiece.build(v, f, name="seat")
    got = signed_distances(np.array([[0.0, 0.44, 0.0]]), [seat])
    assert abs(float(got[0]) - (-0.01)) < 1e-4


def test_sphere_distance_and_winding_analytic():
    r = 0.5
    v, f = sphere_mesh(radius=r, subdivisions=4)
    piece = MeshPiece.build(v, f)
    rng = np.random.default_rng(1)
    pts = rng.uniform(-0.65, 0.65, size=(3000, 3))
    radial = np.linalg.norm(pts, axis=1)
    d = piece.distance(pts, clamp=10.0)
    # faceting error of a 4-times-subdivided icosphere of radius 0.5 is below 1 mm
    np.testing.assert_allclose(d, np.abs(radial - r), atol=1e-3)
    w = piece.winding(pts)
    clear = np.abs(radial - r) > 2e-3
    np.testing.assert_array_equal(w[clear] > 0.5, radial[clear] < r)
    np.testing.assert_allclose(w[clear], (radial[clear] < r).astype(float), atol=0.05)


def test_agrees_with_brute_force_on_random_points():
    v, f = sphere_mesh(center=(0.1, 0.0, -0.05), radius=0.3, subdivisions=3)
    bv, bf = box_mesh([0.2, -0.4, -0.3], [0.6, 0.1, 0.2])
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.5, 0.8, size=(2000, 3))
    pieces = [MeshPiece.build(v, f), MeshPiece.build(bv, bf)]
    got = signed_distances(pts, pieces, clamp=0.1)
    dist = np.minimum(point_triangle_distance(pts[:, None], v[f][None]).min(1),
                      point_triangle_distance(pts[:, None], bv[bf][None]).min(1))
    inside = (winding_number(pts, v, f) > 0.5) | (winding_number(pts, bv, bf) > 0.5)
    want = np.clip(np.where(inside, -dist, dist), -0.1, 0.1)
    np.testing.assert_allclose(got, want, atol=1e-6)
    # the merged soup of two overlapping closed pieces would give winding 2 in the overlap: per piece it is 1
    w_soup = winding_number(pts, np.vstack([v, bv]), np.vstack([f, bf + len(v)]))
    assert (w_soup > 1.5).any()


def test_room_shell_interior_is_free_space_and_table_inside_room_is_inside():
    rv, rf = box_mesh([-2, 0, -2], [2, 2.5, 2], inward=True)
    tv, tf = box_mesh([-0.5, 0.0, -0.4], [0.5, 0.75, 0.4])
    v = np.vstack([rv, tv])
    f = np.vstack([rf, tf + len(rv)])
    pieces = scene_pieces(v, f)
    assert len(pieces) == 2
    pts = np.array([
        [1.0, 1.0, 1.0],    # in the room, away from everything: free, +0.1
        [0.0, 1.2, 0.0],    # 45 cm above the table top: free
        [0.0, 0.74, 0.0],   # 1 cm inside the table top: inside
        [0.0, 0.4, 0.0],    # deep inside the table: inside (clamped)
        [1.5, 0.015, 1.5],  # 1.5 cm above the floor: in contact, outside
    ])
    got = signed_distances(pts, pieces)
    np.testing.assert_allclose(got, [0.1, 0.1, -0.01, -0.1, 0.015], atol=1e-6)
    # winding numbers: -1 inside the inward room shell, 1 in the table
    room = next(p for p in pieces if p.num_triangles == 12 and p.vertices[:, 0].max() > 1.9)
    np.testing.assert_allclose(room.winding(pts[:1]), [-1.0], atol=1e-9)
    np.testing.assert_array_equal(contact_labels(got), [0, 0, 1, 1, 1])


def test_free_radius_reuse_matches_direct_winding():
    v, f = sphere_mesh(radius=0.3, subdivisions=3)
    piece = MeshPiece.build(v, f)
    rng = np.random.default_rng(2)
    pts = rng.uniform(-0.5, 0.5, size=(4000, 3))
    d = piece.distance(pts, 0.1)
    np.testing.assert_array_equal(piece.winding(pts, free_radius=d) > 0.5, piece.winding(pts) > 0.5)


def test_posed_piece_equals_moved_mesh():
    v, f = box_mesh([-0.2, 0, -0.2], [0.2, 0.5, 0.2])
    c, s = np.cos(0.7), np.sin(0.7)
    T = np.eye(4)
    T[:3, :3] = [[c, 0, s], [0, 1, 0], [-s, 0, c]]
    T[:3, 3] = [1.0, 0.0, -0.5]
    moved = v @ T[:3, :3].T + T[:3, 3]
    rng = np.random.default_rng(3)
    pts = rng.uniform(-0.5, 1.5, size=(500, 3)) * [1, 0.5, 1]
    a = signed_distances(pts, [MeshPiece.build(v, f)], [T])
    b = signed_distances(pts, [MeshPiece.build(moved, f)])
    np.testing.assert_allclose(a, b, atol=1e-6)
    bad = T.copy()
    bad[:3, :3] *= 2.0
    with pytest.raises(ValueError, match="rigid"):
        signed_distances(pts, [MeshPiece.build(v, f)], [bad])
    nan = T.copy()
    nan[0, 3] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        signed_distances(pts, [MeshPiece.build(v, f)], [nan])


def test_split_components_welds_duplicate_vertices():
    v, f = box_mesh([0, 0, 0], [1, 1, 1])
    # unweld: every face gets its own three vertex copies (as OBJ exporters do along seams)
    soup_v = v[f].reshape(-1, 3)
    soup_f = np.arange(len(soup_v)).reshape(-1, 3)
    bv, bf = box_mesh([2, 0, 0], [3, 1, 1])
    comps = split_components(np.vstack([soup_v, bv]), np.vstack([soup_f, bf + len(soup_v)]))
    assert [len(cf) for _, cf in comps] == [12, 12]
    assert [len(cv) for cv, _ in comps] == [8, 8]


def test_pack_unpack_labels_roundtrip():
    rng = np.random.default_rng(4)
    lab = (rng.random((3, 10475)) < 0.1).astype(np.float32)
    bits = pack_labels(lab)
    assert bits.shape == (3, 1310) and bits.dtype == np.uint8
    np.testing.assert_array_equal(unpack_labels(bits, 10475), lab)


def test_threshold_boundary():
    np.testing.assert_array_equal(contact_labels(np.array([-0.05, 0.0199, 0.02, 0.05]), 0.02), [1, 1, 0, 0])


def test_input_errors(cube):
    with pytest.raises(ValueError, match="points"):
        signed_distances(np.zeros((5, 2)), [cube])
    with pytest.raises(ValueError, match="poses"):
        signed_distances(np.zeros((5, 3)), [cube], poses=[])
    with pytest.raises(ValueError, match="no triangles"):
        MeshPiece.build(np.zeros((3, 3)), np.zeros((0, 3), dtype=np.int64))


# ------------------------------------------------------------------------------------------ torch path
_DEVICES = ["cpu", pytest.param("cuda", marks=[pytest.mark.cuda, pytest.mark.skipif(
    not __import__("torch").cuda.is_available(), reason="needs a CUDA device")])]


@pytest.mark.parametrize("device", _DEVICES)
def test_torch_signed_distances_match_brute_force_and_numpy(device):
    """Torch signed distances / winding numbers on ``device``: the exact brute-force values (independent
    point-triangle distances and solid-angle sums of tests/fixtures/brute_contact.py), and the numpy path to
    1e-6 m, for a dense sphere (tree walk), an overlapping small box (brute path), an inward room shell and a
    posed box."""
    import torch

    from trumans_vision.contact.torch_sdf import device_piece, signed_distances_torch

    sv, sf = sphere_mesh(center=(0.1, 0.0, -0.05), radius=0.3, subdivisions=4)      # 5120 triangles
    bv, bf = box_mesh([0.2, -0.4, -0.3], [0.6, 0.1, 0.2])
    rv, rf = box_mesh([-1.0, -1.0, -1.0], [1.5, 1.5, 1.5], inward=True)
    ov, of = box_mesh([-0.2, 0, -0.2], [0.2, 0.5, 0.2])
    c, s = np.cos(0.7), np.sin(0.7)
    T = np.eye(4)
    T[:3, :3] = [[c, 0, s], [0, 1, 0], [-s, 0, c]]
    T[:3, 3] = [-0.6, -0.3, 0.6]
    pieces = [MeshPiece.build(v, f) for v, f in ((sv, sf), (bv, bf), (rv, rf), (ov, of))]
    poses = [None, None, None, T]
    rng = np.random.default_rng(5)
    pts = np.concatenate([rng.uniform(-0.9, 1.0, size=(3000, 3)),
                          sv[rng.integers(0, len(sv), 500)] * rng.uniform(0.9, 1.1, (500, 1))])
    ref = signed_distances(pts, pieces, poses, clamp=0.1)
    tp = [device_piece(p, device) for p in pieces]
    got = signed_distances_torch(torch.as_tensor(pts, device=device), tp, poses, clamp=0.1)
    assert got.dtype == torch.float32 and got.device.type == device
    got = got.cpu().numpy()
    np.testing.assert_allclose(got, ref, atol=1e-6)
    # brute force, independent of both trees
    ow = ov @ T[:3, :3].T + T[:3, 3]
    meshes = [(sv, sf), (bv, bf), (rv, rf), (ow, of)]
    dist = np.min([point_triangle_distance(pts[:, None], v[f][None]).min(1) for v, f in meshes], 0)
    inside = np.any([winding_number(pts, v, f) > 0.5 for v, f in meshes], 0)
    want = np.clip(np.where(inside, -dist, dist), -0.1, 0.1)
    np.testing.assert_allclose(got, want, atol=1e-6)
    assert 100 < (got < 0).sum() < 2900 and (np.abs(got) < 0.1).sum() > 300       # both signs, many exact
    # winding numbers themselves: the numpy tree's (same dipole far field) to rounding, the exact ones to
    # the far-field error; -1 in the inward room
    w = tp[0].winding(torch.as_tensor(pts, device=device)).cpu().numpy()
    np.testing.assert_allclose(w, pieces[0].winding(pts), atol=1e-9)
    np.testing.assert_allclose(w, winding_number(pts, sv, sf), atol=0.05)
    np.testing.assert_allclose(tp[2].winding(torch.tensor([[0.9, 0.9, 0.9]], dtype=torch.float64,
                                                        device=device)).cpu().numpy(), [-1.0], atol=1e-9)
