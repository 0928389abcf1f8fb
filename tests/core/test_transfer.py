"""VertexTransfer: hand-computed closest points, official file layouts, labels, mannequin round trip."""

import pickle

import numpy as np
import pytest
import scipy.sparse as sp
import torch

from trumans_vision._checks import DataError
from trumans_vision.contact.transfer import (
    VertexTransfer,
    closest_points_on_triangles,
    correspondence_from_templates,
    load_correspondence,
)


def _grid_mesh(n=6):
    """A bumpy (n x n) vertex grid in the z = f(x, y) surface, 2 triangles per cell."""
    xs, ys = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    v = np.stack([xs.ravel(), ys.ravel(), 0.1 * np.sin(3 * xs.ravel()) * np.cos(2 * ys.ravel())], -1)
    f = []
    for r in range(n - 1):
        for c in range(n - 1):
            a, b, d, e = r * n + c, r * n + c + 1, (r + 1) * n + c, (r + 1) * n + c + 1
            f += [[a, b, e], [a, e, d]]
    return v, np.array(f)


def test_closest_point_hand_cases():
    a, b, c = np.array([0.0, 0, 0]), np.array([1.0, 0, 0]), np.array([0.0, 1, 0])
    d, w = closest_points_on_triangles(np.array([0.25, 0.25, 1.0]), a, b, c)  # above the interior
    assert d == pytest.approx(1.0) and w == pytest.approx([0.5, 0.25, 0.25])
    d, w = closest_points_on_triangles(np.array([2.0, -1.0, 0.0]), a, b, c)  # beyond vertex b
    assert d == pytest.approx(2.0) and w == pytest.approx([0.0, 1.0, 0.0])
    d, w = closest_points_on_triangles(np.array([0.5, -1.0, 0.3]), a, b, c)  # beside edge ab
    assert d == pytest.approx(1.09) and w == pytest.approx([0.5, 0.5, 0.0])


def test_templates_identity_and_exact_surface_points():
    v, f = _grid_mesh()
    m = correspondence_from_templates(v, f, v)
    assert np.allclose(m.toarray(), np.eye(len(v)), atol=1e-9)
    # targets placed on the surface with known barycentrics are reproduced exactly
    rng = np.random.default_rng(0)
    fid = rng.integers(0, len(f), 40)
    bary = rng.dirichlet([2, 2, 2], 40)
    tgt = np.einsum("nk,nkd->nd", bary, v[f[fid]])
    t = VertexTransfer.from_templates(v, f, tgt)
    assert t.matrix.shape == (40, len(v))
    assert np.abs(t.vertices(v) - tgt).max() < 1e-9
    assert np.allclose(np.asarray(t.matrix.sum(1)).ravel(), 1.0)
    assert np.all(np.diff(t.matrix.indptr) <= 3)


def test_numpy_torch_batch_and_gradients():
    v, f = _grid_mesh()
    tgt = v[::2] + np.array([0.0, 0.0, 0.05])
    t = VertexTransfer.from_templates(v, f, tgt)
    vb = np.stack([v, v + 1.0])  # (2, V, 3)
    out_np = t.vertices(vb)
    assert out_np.shape == (2, len(tgt), 3)
    x = torch.tensor(vb, dtype=torch.float32, requires_grad=True)
    out_t = t.vertices(x)
    assert torch.allclose(out_t, torch.tensor(out_np, dtype=torch.float32), atol=1e-6)
    out_t.sum().backward()
    assert torch.allclose(x.grad.sum(1), torch.full((2, 3), float(len(tgt))), atol=1e-4)
    with pytest.raises(ValueError, match="values: expected shape"):
        t.vertices(np.zeros((5, 3)))


def test_labels_binarised_at_half():
    m = sp.csr_matrix(np.array([[0.5, 0.5, 0.0], [0.6, 0.0, 0.4], [0.0, 0.2, 0.8], [0.3, 0.6, 0.1]]))
    t = VertexTransfer(m)
    lab = np.array([1.0, 0.0, 1.0])
    assert t.labels(lab).tolist() == [1.0, 1.0, 1.0, 0.0]  # 0.5 -> 1 (>= 0.5), 0.4 -> 0
    assert t.labels(torch.tensor(lab)).tolist() == [1.0, 1.0, 1.0, 0.0]
    assert t.labels(lab).dtype == np.float32


@pytest.mark.parametrize("layout", ["mtx_sparse_normals", "mtx_dense", "matrix_dense", "npz"])
def test_official_file_layouts(tmp_path, layout):
    rng = np.random.default_rng(1)
    dense = rng.random((7, 6890)) * (rng.random((7, 6890)) > 0.999)
    vs = rng.normal(size=(6890, 3))
    path = tmp_path / ("m.npz" if layout == "npz" else "m.pkl")
    if layout == "mtx_sparse_normals":  # deftrafo layout: (N_t, 2 N_s), normals in the second half
        data = {"mtx": sp.csc_matrix(np.concatenate([dense, rng.random((7, 6890))], 1)), "faces": np.zeros(3)}
    elif layout == "mtx_dense":
        data = {"mtx": dense}
    else:
        data = {"matrix": dense}
    if layout == "npz":
        VertexTransfer(dense).save(path)
    else:
        with open(path, "wb") as f:
            pickle.dump(data, f, protocol=2)
    t = VertexTransfer.from_file(path)
    assert (t.num_target, t.num_source) == (7, 6890)
    assert np.allclose(t.vertices(vs), dense @ vs)


def test_bad_files_name_the_file(tmp_path):
    p = tmp_path / "x.pkl"
    with open(p, "wb") as f:
        pickle.dump({"other": np.zeros(3)}, f, protocol=2)
    with pytest.raises(DataError, match=r"x\.pkl: missing key 'mtx' or 'matrix'"):
        load_correspondence(p)
    with open(p, "wb") as f:
        pickle.dump({"matrix": np.zeros((4, 10))}, f, protocol=2)
    with pytest.raises(DataError, match=r"x\.pkl: key 'matrix': expected 6890"):
        load_correspondence(p, num_source=6890)

    class Evil:
        def __reduce__(self):
            return (open, (str(tmp_path / "pwned"), "w"))

    with open(p, "wb") as f:
        pickle.dump({"mtx": Evil()}, f, protocol=2)
    with pytest.raises(DataError) as e:
        load_correspondence(p)
    assert "\n" not in str(e.value) and not (tmp_path / "pwned").exists()


def test_mannequin_round_trip_keeps_contact():
    import trumans_vision.body as body
    fwd = VertexTransfer.between("smpl", "smplx")
    back = VertexTransfer.between("smplx", "smpl")
    assert (fwd.num_source, fwd.num_target) == (6890, 10475)
    assert (back.num_source, back.num_target) == (10475, 6890)
    parts = body.body_part_vertices("smpl")
    lab = np.zeros(6890, dtype=np.float32)
    for name in ("left_foot_sole", "right_foot_sole", "buttocks", "right_hand"):
        lab[np.asarray(parts[name])] = 1
    rt = back.labels(fwd.labels(lab))
    pos = lab > 0
    recall = float(rt[pos].mean())
    agreement = float((rt == lab).mean())
    assert recall >= 0.95 and agreement >= 0.95, (recall, agreement)
    # vertices: the rest templates map onto each other closely
    sm, sx = body.BodyModel("smpl"), body.BodyModel("smplx")
    with torch.no_grad():
        vs, vx = sm({"betas": torch.zeros(1, 10)}).vertices[0], sx({"betas": torch.zeros(1, 10)}).vertices[0]
    err = (fwd.vertices(vs) - vx).norm(dim=-1)
    assert float(err.median()) < 0.01


def test_written_correspondences_are_found_in_the_model_folder(tmp_path):
    from trumans_vision.body import write_mannequins
    from trumans_vision.contact.transfer import _between_cached, write_correspondences

    write_mannequins(tmp_path)
    paths = write_correspondences(tmp_path, tmp_path)
    assert sorted(paths) == ["smpl2smplx.npz", "smplx2smpl.npz"]
    _between_cached.cache_clear()
    t = VertexTransfer.between("smplx", "smpl", tmp_path)
    assert t.origin == str(tmp_path / "smplx2smpl.npz") and t.num_target == 6890
    ref = VertexTransfer.between("smplx", "smpl")
    assert (t.matrix != ref.matrix).nnz == 0  # same models, same map
