"""The public tree layout of a contact piece (trumans_vision.contact.tree) against quantities recomputed from its
triangles, and the one arithmetic (contact.kernels) run on numpy arrays and on torch tensors against the brute
force of tests/fixtures/brute_contact.py."""

import numpy as np
import pytest
import torch

from tests.fixtures.brute_contact import point_triangle_distance, winding_number
from trumans_vision._checks import UsageError
from trumans_vision.contact import kernels
from trumans_vision.contact.array_ops import ops
from trumans_vision.contact.meshes import box_mesh, sphere_mesh
from trumans_vision.contact.sdf import MeshPiece
from trumans_vision.contact.torch_sdf import device_piece, signed_distances_torch
from trumans_vision.contact.tree import PieceTree


@pytest.fixture(scope="module")
def bumpy():
    """A closed, non-convex, not mirror-symmetric mesh (1280 triangles) and its tree."""
    v, f = sphere_mesh(radius=0.4, subdivisions=3)
    v = v * (1.0 + 0.15 * np.sin(6.0 * v[:, :1] + 1.0) * np.cos(4.0 * v[:, 1:2]))
    return v, f, PieceTree.build(v[f], leaf_size=4, max_leaf_extent=0.1)


def _below(t: PieceTree, node: int) -> list[int]:
    """Triangle rows under ``node``, from the left/right links and the leaf rows alone."""
    if t.left[node] < 0:
        row = t.leaf_tris[t.leaf[node]]
        return row[row < t.num_triangles].tolist()
    return _below(t, t.left[node]) + _below(t, t.right[node])


def test_tree_layout_matches_its_triangles(bumpy):
    v, f, t = bumpy
    tri = v[f]
    rows = t.leaf_tris[t.leaf_tris < len(f)]
    assert sorted(rows.tolist()) == list(range(len(f)))  # every triangle in exactly one leaf
    assert (t.leaf_tris[t.leaf_tris >= len(f)] == len(f)).all()  # padded with row F
    assert t.tris["x00"][-1] == 1e6 and not t.tris["ok"][-1]  # the far degenerate padding triangle
    area = 0.5 * np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    for node in range(len(t.lo)):
        under = _below(t, node)
        pts = tri[under].reshape(-1, 3)
        np.testing.assert_array_equal(t.lo[node], pts.min(0))
        np.testing.assert_array_equal(t.hi[node], pts.max(0))
        np.testing.assert_allclose(t.area_vec[node], area[under].sum(0), atol=1e-12)
        assert np.linalg.norm(pts - t.center[node], axis=1).max() <= t.radius[node] + 1e-12
        assert any((t.rep[node] == tri[i]).all(1).any() for i in under)  # a corner of one of its triangles
        if t.left[node] >= 0:  # kids = the nodes two levels down (a leaf child stands for itself)
            want = []
            for c in (t.left[node], t.right[node]):
                want += [c] if t.left[c] < 0 else [t.left[c], t.right[c]]
            assert sorted(k for k in t.kids[node] if k >= 0) == sorted(want)
        else:
            assert (t.kids[node] == -1).all() and t.leaf[node] >= 0
    np.testing.assert_allclose(t.area_vec[0], 0.0, atol=1e-12)  # closed surface: vector areas cancel


def test_cell_sets_are_supersets_of_the_near_points(bumpy):
    v, f, t = bumpy
    rng = np.random.default_rng(7)
    p = rng.uniform(-1.0, 1.0, size=(4000, 3))
    d = point_triangle_distance(p[:, None], v[f][None]).min(1)
    near = np.isin(kernels.cell_keys(p, 1.5 * t.cell_clamp), t.near_keys)
    assert near[d <= t.cell_clamp].all() and (~near).any()
    for radius, keys in t.far_keys:
        outside = ~np.isin(kernels.cell_keys(p, 1.5 * radius), keys)
        assert (d[outside] >= radius).all()


@pytest.mark.parametrize("library", ["numpy", "torch"])
def test_one_kernel_on_both_libraries_matches_brute_force(bumpy, library):
    v, f, t = bumpy
    rng = np.random.default_rng(8)
    p = np.concatenate([rng.uniform(-0.7, 0.7, size=(3000, 3)),
                        v[rng.integers(0, len(v), 1000)] * rng.uniform(0.9, 1.1, (1000, 1))])
    tree, q = (t, p) if library == "numpy" else (t.to("cpu"), torch.as_tensor(p))
    d = kernels.distance(tree, q, 0.1)
    w_direct = kernels.winding(tree, q)
    w_reuse = kernels.winding(tree, q, free_radius=d, clamp=0.1)
    d, w_direct, w_reuse = (np.asarray(x) for x in (d, w_direct, w_reuse))
    brute_d = point_triangle_distance(p[:, None], v[f][None]).min(1)
    brute_w = winding_number(p, v, f)
    np.testing.assert_allclose(d, np.minimum(brute_d, 0.1), atol=1e-12)
    assert ((brute_d < 0.1) & (brute_d > 0.02)).sum() > 300  # many exact distances, away from the clamp
    clear = brute_d > 1e-6
    np.testing.assert_array_equal(w_direct[clear] > 0.5, brute_w[clear] > 0.5)
    np.testing.assert_array_equal(w_reuse[clear] > 0.5, brute_w[clear] > 0.5)
    assert 500 < (brute_w > 0.5).sum() < 3500
    np.testing.assert_allclose(w_direct, brute_w, atol=0.05)  # the dipole far field's error only
    if library == "torch":  # the host's numbers to the last bit (torch's float64 CPU sqrt is off by one ulp
        np.testing.assert_allclose(d, kernels.distance(t, p, 0.1), rtol=3e-16, atol=0)  # for ~1% of inputs)


def test_array_ops_agree():
    rng = np.random.default_rng(9)
    keys = rng.integers(0, 50, 500)
    for got in (ops(torch.zeros(1)).unique_first(torch.as_tensor(keys)),):
        want = ops(np.zeros(1)).unique_first(keys)
        np.testing.assert_array_equal(got[0].numpy(), want[0])
        np.testing.assert_array_equal(got[1].numpy(), want[1])
    idx, val = rng.integers(0, 20, 300), rng.normal(size=300)
    a, b = np.full(20, 5.0), torch.full((20,), 5.0, dtype=torch.float64)
    ops(a).scatter_min_(a, idx, val)
    ops(b).scatter_min_(b, torch.as_tensor(idx), torch.as_tensor(val))
    np.testing.assert_array_equal(a, b.numpy())
    np.testing.assert_allclose(ops(b).scatter_sum(torch.as_tensor(idx), torch.as_tensor(val), 20).numpy(),
                               np.bincount(idx, val, minlength=20), atol=1e-12)


def test_device_path_checks_poses_like_the_host_path():
    piece = MeshPiece.build(*box_mesh([0, 0, 0], [1, 1, 1]))
    scaled = np.diag([2.0, 2.0, 2.0, 1.0])
    with pytest.raises(UsageError, match="rigid"):
        signed_distances_torch(torch.zeros(3, 3, dtype=torch.float64), [device_piece(piece, "cpu")], [scaled])
    with pytest.raises(UsageError, match="poses"):
        signed_distances_torch(torch.zeros(3, 3, dtype=torch.float64), [device_piece(piece, "cpu")], [])
