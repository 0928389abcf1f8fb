"""Geodesic errors: on-the-fly mesh graph vs a brute-force all-pairs computation vs a matrix file."""

import itertools

import numpy as np
import pytest

from trumans_vision.contact.geodesic import all_pairs_geodesic, load_distance_matrix, mesh_graph
from trumans_vision.metrics import geodesic_errors


def grid(n=4, step=0.1):
    """n x n vertices 0.1 m apart, two triangles per cell (diagonal from (i, j) to (i+1, j+1))."""
    verts = np.array([[i * step, j * step, 0.0] for j in range(n) for i in range(n)])
    faces = []
    for j, i in itertools.product(range(n - 1), range(n - 1)):
        a, b, c, d = j * n + i, j * n + i + 1, (j + 1) * n + i + 1, (j + 1) * n + i
        faces += [[a, b, c], [a, c, d]]
    return np.array(faces), verts


def floyd_warshall(faces, verts):
    n = len(verts)
    d = np.full((n, n), np.inf)
    np.fill_diagonal(d, 0)
    for f in faces:
        for a, b in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0])):
            d[a, b] = d[b, a] = np.linalg.norm(verts[a] - verts[b])
    for k in range(n):
        d = np.minimum(d, d[:, k : k + 1] + d[k : k + 1, :])
    return d


def brute_errors(d, pred, gt):
    fp, fn = [], []
    for p, g in zip(pred >= 0.5, gt >= 0.5):
        rows = np.flatnonzero(p) if p.any() else np.arange(len(p))
        cols = np.flatnonzero(g) if g.any() else np.arange(len(g))
        fp.append(np.mean([min(d[r, c] for c in cols) for r in rows]))
        fn.append(np.mean([min(d[r, c] for r in rows) for c in cols]))
    return np.array(fp), np.array(fn)


def test_graph_distances_hand():
    faces, verts = grid()
    d = all_pairs_geodesic(faces, verts)
    assert d[0, 3] == pytest.approx(0.3)  # along a row
    assert d[0, 15] == pytest.approx(3 * np.sqrt(2) * 0.1)  # along the diagonals
    assert d[3, 12] == pytest.approx(0.6)  # the other diagonal has no edges: 3 + 3 steps
    np.testing.assert_allclose(d, floyd_warshall(faces, verts))
    assert mesh_graph(faces, verts).nnz == 2 * (3 * 4 * 2 + 9)  # 24 axis edges + 9 diagonals, both ways


def test_errors_match_brute_force_and_matrix_file(tmp_path):
    faces, verts = grid()
    rng = np.random.default_rng(0)
    gt = (rng.random((6, 16)) < 0.3).astype(np.float32)
    pred = rng.random((6, 16)).astype(np.float32)
    gt[4] = 0  # empty GT
    pred[5] = 0.1  # empty prediction
    d = floyd_warshall(faces, verts)
    want_fp, want_fn = brute_errors(d, pred, gt)
    fp, fn = geodesic_errors(pred, gt, faces=faces, vertices=verts)
    np.testing.assert_allclose(fp, want_fp, atol=1e-12)
    np.testing.assert_allclose(fn, want_fn, atol=1e-12)
    assert fp[4] == 0.0 and fn[5] == 0.0
    np.save(tmp_path / "smpl_neutral_geodesic_dist.npy", d.astype(np.float32))
    fp2, fn2 = geodesic_errors(pred, gt, matrix=tmp_path / "smpl_neutral_geodesic_dist.npy")
    np.testing.assert_allclose(fp2, want_fp, atol=1e-6)
    np.testing.assert_allclose(fn2, want_fn, atol=1e-6)
    np.savez(tmp_path / "d.npz", matrix=d)
    assert load_distance_matrix(tmp_path / "d.npz").shape == (16, 16)


def test_hand_case_one_vertex():
    faces, verts = grid()
    gt = np.zeros((1, 16))
    gt[0, 0] = 1
    pred = np.zeros((1, 16))
    pred[0, [3, 15]] = 1
    fp, fn = geodesic_errors(pred, gt, faces=faces, vertices=verts)
    assert fp[0] == pytest.approx((0.3 + 3 * np.sqrt(2) * 0.1) / 2)
    assert fn[0] == pytest.approx(0.3)


def test_errors_bad_input(tmp_path):
    faces, verts = grid()
    with pytest.raises(ValueError, match="either matrix"):
        geodesic_errors(np.zeros((1, 16)), np.zeros((1, 16)))
    with pytest.raises(ValueError, match="16"):
        geodesic_errors(np.zeros((1, 10)), np.zeros((1, 10)), faces=faces, vertices=verts)
    with pytest.raises(FileNotFoundError, match="nope.npy"):
        geodesic_errors(np.zeros((1, 16)), np.zeros((1, 16)), matrix=tmp_path / "nope.npy")
