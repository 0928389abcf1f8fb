"""Geodesic errors: on-the-fly mesh graph vs a brute-force all-pairs computation vs a matrix file."""

import itertools

import numpy as np
import pytest

from trumans_vision.contact.geodesic import all_pairs_geodesic, load_distance_matrix, mesh_graph
from trumans_vision.contact.sdf import sphere_mesh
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


# ----------------------------------------------------------------------------------------------- sphere
# geodesic_errors(..., faces, vertices) on sphere_mesh(subdivisions=3) (the unit icosphere, 642 vertices) with
# sphere_labels(642), computed by main at e8f4b05
EDGES_FP = (1.2043332037447974, 0.4314705993672945, 0.445492976666251)
EDGES_FN = (0.8360777831031581, 0.5218348890986302, 0.4882779260775494)



def great_circle(verts):
    return np.arccos(np.clip(verts @ verts.T, -1.0, 1.0))


def sphere_labels(n_vert, seed=1):
    rng = np.random.default_rng(seed)
    gt = np.zeros((3, n_vert), np.float32)
    pred = np.zeros((3, n_vert), np.float32)
    for i in range(3):
        gt[i, rng.choice(n_vert, 5 + 10 * i, replace=False)] = 1
        pred[i, rng.choice(n_vert, 8 + 7 * i, replace=False)] = 0.9
    return pred, gt


def test_exact_geodesics_within_one_percent_of_great_circle():
    from trumans_vision.contact.geodesic import exact_geodesic

    verts, faces = sphere_mesh(subdivisions=3)
    assert len(verts) == 642
    gc = great_circle(verts)
    ex = exact_geodesic(faces, verts)
    for src in (0, 100, 641):
        d = ex.nearest_source_distance(np.array([src]))
        far = np.arange(len(verts)) != src  # every vertex but the source
        ratio = d[far] / gc[src][far]
        assert 0.99 < ratio.min() and ratio.max() < 1.01, (ratio.min(), ratio.max())
        assert d[src] == 0.0
    # a source set: distance to the nearest source (brute force over great circles)
    srcs = np.array([3, 77, 300, 500])
    want = gc[:, srcs].min(1)
    got = ex.nearest_source_distance(srcs)
    np.testing.assert_allclose(got, want, rtol=0.01, atol=1e-6)
    # the edge graph is 5-10% longer than the surface at this resolution (why "exact" exists)
    edges = all_pairs_geodesic(faces, verts)[0]
    far = np.arange(len(verts)) != 0
    assert 1.05 < np.mean(edges[far] / gc[0][far]) < 1.10


def test_exact_errors_match_great_circle_brute_force():
    verts, faces = sphere_mesh(subdivisions=3)
    pred, gt = sphere_labels(len(verts))
    want_fp, want_fn = brute_errors(great_circle(verts), pred, gt)
    fp, fn = geodesic_errors(pred, gt, faces=faces, vertices=verts, method="exact")
    np.testing.assert_allclose(fp, want_fp, rtol=0.01)
    np.testing.assert_allclose(fn, want_fn, rtol=0.01)
    assert (fp > 0).all() and (fn > 0).all()


def test_exact_on_grid_is_euclidean_and_separate_components_are_inf():
    """On a flat grid the exact geodesic is the straight line (the edge graph's 0.6 becomes 0.3 sqrt 2)."""
    from trumans_vision.contact.geodesic import ExactGeodesic

    faces, verts = grid()
    d = ExactGeodesic(faces, verts).nearest_source_distance(np.array([3]))
    np.testing.assert_allclose(d, np.linalg.norm(verts - verts[3], axis=1), atol=1e-9)
    # a second, separate triangle and an unused vertex: unreachable from the grid
    more = np.vstack([verts, [[5, 5, 5], [6, 5, 5], [5, 6, 5], [9, 9, 9]]])
    f2 = np.vstack([faces, [[16, 17, 18]]])
    d2 = ExactGeodesic(f2, more).nearest_source_distance(np.array([0]))
    assert np.isinf(d2[16:]).all() and np.isfinite(d2[:16]).all()
    d3 = ExactGeodesic(f2, more).nearest_source_distance(np.array([16, 19]))
    np.testing.assert_allclose(d3[16:], [0, 1, 1, 0])  # a source on no face is at 0 from itself only
    assert np.isinf(d3[:16]).all()


def test_edges_keep_their_values_on_the_sphere():
    """Pinned from the code before "exact" existed (main at e8f4b05): the edge path is unchanged."""
    verts, faces = sphere_mesh(subdivisions=3)
    pred, gt = sphere_labels(len(verts))
    fp, fn = geodesic_errors(pred, gt, faces=faces, vertices=verts)
    fp2, fn2 = geodesic_errors(pred, gt, faces=faces, vertices=verts, method="edges")
    np.testing.assert_array_equal(fp, fp2)
    np.testing.assert_array_equal(fn, fn2)
    np.testing.assert_allclose(fp, EDGES_FP, rtol=1e-12)
    np.testing.assert_allclose(fn, EDGES_FN, rtol=1e-12)


def test_method_argument_checks(tmp_path):
    faces, verts = grid()
    z = np.zeros((1, 16))
    with pytest.raises(ValueError, match="method"):
        geodesic_errors(z, z, faces=faces, vertices=verts, method="heat")
    with pytest.raises(ValueError, match="matrix"):
        geodesic_errors(z, z, faces=faces, vertices=verts, method="matrix")
    with pytest.raises(ValueError, match="faces"):
        geodesic_errors(z, z, matrix=np.zeros((16, 16)), method="exact")


# ----------------------------------------------------------------------------------------------- DECO
def _deco_det_error_metric():
    """DECO's own ``det_error_metric`` (utils/metrics.py of sha2nkt/deco), read from a local checkout
    named by $DECO_REPO (a work tree or a git directory); the test skips without one. The function is
    executed as published, with its module-level ``DIST_MATRIX`` supplied by the test."""
    import ast
    import os
    import subprocess
    from pathlib import Path

    root = os.environ.get("DECO_REPO")
    if not root:
        pytest.skip("no DECO checkout ($DECO_REPO)")
    p = Path(root)
    if (p / "utils" / "metrics.py").is_file():
        src = (p / "utils" / "metrics.py").read_text()
    elif p.is_dir():
        r = subprocess.run(["git", "--git-dir", str(p), "show", "HEAD:utils/metrics.py"], capture_output=True,
                           text=True)
        if r.returncode:
            pytest.skip(f"no DECO checkout at {root}")
        src = r.stdout
    else:
        pytest.skip("no DECO checkout ($DECO_REPO)")
    tree = ast.parse(src)
    fn = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "det_error_metric")
    return ast.get_source_segment(src, fn)


def test_matrix_path_equals_deco_det_error_metric():
    import torch

    code = _deco_det_error_metric()
    rng = np.random.default_rng(3)
    nv = 40
    pts = rng.normal(size=(nv, 3))
    dmat = np.linalg.norm(pts[:, None] - pts[None], axis=-1).astype(np.float32)  # any symmetric matrix
    gt = (rng.random((8, nv)) < 0.2).astype(np.float32)
    pred = rng.random((8, nv)).astype(np.float32)
    gt[2] = 0
    pred[3] = 0.2
    gt[4] = 1
    ns = {"torch": torch, "np": np, "DIST_MATRIX": dmat}
    exec(code, ns)  # noqa: S102 - the peer's published function, run as is
    want_fp, want_fn = ns["det_error_metric"](torch.from_numpy(pred), torch.from_numpy(gt))
    fp, fn = geodesic_errors(pred, gt, matrix=dmat)
    np.testing.assert_allclose(fp, want_fp.numpy(), rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(fn, want_fn.numpy(), rtol=1e-6, atol=1e-7)
    assert (want_fp.numpy()[[0, 1, 5]] > 0).all()


def test_errors_count_only_the_body_surface():
    """Pieces no surface path reaches (SMPL-X eyeballs, vertices on no face) are left out of both sets.

    Before, an empty prediction on SMPL-X made every vertex a prediction row, the eyeballs included,
    and the FP error was inf. Hand values: on the flat grid the exact distance is the straight line,
    the edge distance the Floyd-Warshall path.
    """
    from trumans_vision.contact.geodesic import body_surface

    faces, verts = grid()
    more = np.vstack([verts, [[5, 5, 5], [6, 5, 5], [5, 6, 5], [9, 9, 9]]])  # a separate triangle + a lone vertex
    f2 = np.vstack([faces, [[16, 17, 18]]])
    assert body_surface(f2, 20).tolist() == [True] * 16 + [False] * 4
    euclid0 = np.linalg.norm(verts - verts[0], axis=1)
    edges0 = floyd_warshall(faces, verts)[0]
    gt = np.zeros((3, 20))
    gt[:, 0] = 1
    pred = np.zeros((3, 20))
    pred[1, 17] = 1  # only on the separate piece: counts as an empty prediction
    pred[2, [5, 17, 19]] = 1  # vertex 5 (0.1 m, 0.1 m) counts, 17 and 19 do not
    for method, dist0 in (("exact", euclid0), ("edges", edges0)):
        fp, fn = geodesic_errors(pred, gt, faces=f2, vertices=more, method=method)
        assert np.isfinite(fp).all() and np.isfinite(fn).all()
        np.testing.assert_allclose(fp[:2], dist0.mean(), atol=1e-9)  # all 16 surface vertices are rows
        np.testing.assert_allclose(fn[:2], 0.0)
        np.testing.assert_allclose([fp[2], fn[2]], [dist0[5], dist0[5]], atol=1e-9)
    # GT only off the surface reads as empty GT: FP = 0 by DECO's rule
    gt_off = np.zeros((1, 20))
    gt_off[0, 18] = 1
    fp, fn = geodesic_errors(pred[2:], gt_off, faces=f2, vertices=more, method="exact")
    np.testing.assert_allclose(fp, 0.0)
    np.testing.assert_allclose(fn, np.linalg.norm(verts - verts[5], axis=1).mean(), atol=1e-9)
