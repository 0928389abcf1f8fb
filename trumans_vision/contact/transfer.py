"""Per-vertex transfer between two mesh topologies (SMPL 6890 <-> SMPL-X 10475).

A transfer is one sparse matrix ``M`` of shape (N_target, N_source): ``V_target = M @ V_source`` for
vertices and ``labels_target = (M @ labels_source) >= 0.5`` for 0/1 labels. It comes either from the
official correspondence files (``smplx2smpl_deftrafo_setup.pkl``, ``smpl2smplx_deftrafo_setup.pkl``,
``smplx_to_smpl.pkl``: key ``mtx`` or ``matrix``, dense or scipy sparse, possibly with a second half of
columns for normals) or is computed from the two rest templates: each target vertex takes the nearest
point on the source surface and its barycentric weights (what the official files were built from).

Example::

    t = VertexTransfer.between("smpl", "smplx")           # official file if found, else templates
    contact_smplx = t.labels(contact_smpl)                # (6890,) -> (10475,) float32 0/1
    verts_smplx = t.vertices(verts_smpl)                  # (B, 6890, 3) -> (B, 10475, 3)
"""

from __future__ import annotations

import functools
import os
import warnings
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import torch
from scipy.spatial import cKDTree

from trumans_vision._checks import DataError, UsageError, check_choice, check_file, check_shape

__all__ = [
    "VertexTransfer",
    "closest_points_on_triangles",
    "correspondence_from_templates",
    "load_correspondence",
    "transfer_labels",
    "transfer_vertices",
    "write_correspondences",
]

_NUM_VERTICES = {"smplx": 10475, "smpl": 6890}
# Official file names, searched under the body-model folder (and a few usual sub-folders).
OFFICIAL_FILES = {
    ("smplx", "smpl"): ("smplx2smpl_deftrafo_setup.pkl", "smplx_to_smpl.pkl"),
    ("smpl", "smplx"): ("smpl2smplx_deftrafo_setup.pkl",),
}
# Files this project writes (:func:`write_correspondences`), found after the official ones.
WRITTEN_FILES = {("smplx", "smpl"): ("smplx2smpl.npz",), ("smpl", "smplx"): ("smpl2smplx.npz",)}
_SUBDIRS = ("", "transfer", "model_transfer", "transfer_data", "smplx", "smpl")
# Globals a correspondence pickle may need beyond numpy arrays: scipy sparse matrices (old and new module
# names) and the default object reconstructor of protocols 0/1. Nothing here runs code from the file.
SPARSE_GLOBALS = tuple(
    (f"scipy.sparse.{mod}", f"{kind}_matrix")
    for kind in ("csr", "csc", "coo")
    for mod in (kind, f"_{kind}")
) + (("copyreg", "_reconstructor"), ("copy_reg", "_reconstructor"), ("builtins", "object"),
     ("__builtin__", "object"))


# ----------------------------------------------------------------------------------------------------
# functions
# ----------------------------------------------------------------------------------------------------
def _as_csr(matrix, num_source: int | None, where: str) -> sp.csr_matrix:
    """Dense or sparse (N_t, N_s | 2 N_s) -> float64 CSR (N_t, N_s), dropping a normals half."""
    if sp.issparse(matrix):
        m = sp.csr_matrix(matrix, dtype=np.float64)
    else:
        if hasattr(matrix, "todense"):  # np.matrix and friends
            matrix = matrix.todense()
        arr = np.asarray(matrix, dtype=np.float64)
        if arr.ndim != 2:
            raise DataError(f"{where}: expected a 2-D correspondence matrix, got shape {arr.shape}")
        m = sp.csr_matrix(arr)
    n_t, n_s = m.shape
    if num_source is None:
        known = set(_NUM_VERTICES.values())
        if n_s not in known and n_s % 2 == 0 and n_s // 2 in known:
            num_source = n_s // 2
        else:
            num_source = n_s
    if n_s == 2 * num_source:  # second half maps normals (official deftrafo layout)
        m = m[:, :num_source]
    elif n_s != num_source:
        raise DataError(f"{where}: expected {num_source} or {2 * num_source} source columns, got shape {m.shape}")
    m.eliminate_zeros()
    return sp.csr_matrix(m)


def load_correspondence(path: str | Path, num_source: int | None = None) -> sp.csr_matrix:
    """Read an official correspondence file into a CSR matrix (N_target, N_source).

    ``.pkl``: a dict with key ``mtx`` (dense or scipy sparse, the second half of the columns for normals
    is dropped) or ``matrix``; read through :func:`trumans_vision.io.safe_load_pickle` (latin1).
    ``.npz``: a ``scipy.sparse.save_npz`` file, or arrays under ``mtx`` / ``matrix``.
    """
    path = check_file(path, "correspondence file")
    if path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as z:
            if "indptr" in z.files and "format" in z.files:
                return _as_csr(sp.load_npz(path), num_source, str(path))
            data = {k: z[k] for k in z.files}
    else:
        from trumans_vision.io import safe_load_pickle

        with warnings.catch_warnings():  # old scipy module names warn on import
            warnings.simplefilter("ignore", DeprecationWarning)
            data = safe_load_pickle(path, encoding="latin1", extra_globals=SPARSE_GLOBALS)
    if not isinstance(data, dict):
        raise DataError(f"{path}: expected a dict with key 'mtx' or 'matrix', got {type(data).__name__}")
    for key in ("mtx", "matrix"):
        if key in data:
            return _as_csr(data[key], num_source, f"{path}: key {key!r}")
    raise DataError(f"{path}: missing key 'mtx' or 'matrix' (has {', '.join(map(str, data)) or 'nothing'})")


def closest_points_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray):
    """Closest point to ``p`` on triangles ``abc`` (all (..., 3) float64, broadcast).

    Returns ``(squared_distance (...), barycentric weights (..., 3))`` with the point
    ``w0 a + w1 b + w2 c``. Exact: the plane projection when it falls inside, else the nearest edge point.
    """
    ab, ac = b - a, c - a
    n = np.cross(ab, ac)
    nn = np.einsum("...i,...i->...", n, n)
    safe = np.where(nn > 1e-30, nn, 1.0)
    ap = p - a
    # barycentric coordinates of the plane projection
    w2 = np.einsum("...i,...i->...", np.cross(ab, ap), n) / safe
    w1 = np.einsum("...i,...i->...", np.cross(ap, ac), n) / safe
    w0 = 1.0 - w1 - w2
    inside = (w0 >= 0) & (w1 >= 0) & (w2 >= 0) & (nn > 1e-30)
    proj = w0[..., None] * a + w1[..., None] * b + w2[..., None] * c
    best_d = np.where(inside, np.sum((p - proj) ** 2, -1), np.inf)
    best_w = np.stack([w0, w1, w2], -1)
    best_w = np.where(inside[..., None], best_w, 0.0)
    for i, j in ((0, 1), (1, 2), (2, 0)):
        verts = (a, b, c)
        s, e = verts[i], verts[j]
        d = e - s
        dd = np.einsum("...i,...i->...", d, d)
        t = np.clip(np.einsum("...i,...i->...", p - s, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
        q = s + t[..., None] * d
        dist = np.sum((p - q) ** 2, -1)
        better = dist < best_d
        w = np.zeros(best_w.shape)
        w[..., i] = 1.0 - t
        w[..., j] = t
        best_d = np.where(better, dist, best_d)
        best_w = np.where(better[..., None], w, best_w)
    return best_d, best_w


def correspondence_from_templates(
    source_vertices, source_faces, target_vertices, *, k: int = 8
) -> sp.csr_matrix:
    """Nearest-surface-point correspondence: CSR (N_target, N_source), 3 barycentric weights per row.

    source_vertices: (Ns, 3) metres; source_faces: (F, 3) int; target_vertices: (Nt, 3) metres, both
    templates in the same frame (rest pose). Candidates are the faces around the ``k`` nearest source
    vertices of each target vertex (scipy cKDTree); the exact closest point on those is kept.
    """
    src = np.asarray(torch.as_tensor(source_vertices).detach().cpu().double().numpy())
    faces = np.asarray(torch.as_tensor(source_faces).detach().cpu().numpy(), dtype=np.int64)
    tgt = np.asarray(torch.as_tensor(target_vertices).detach().cpu().double().numpy())
    check_shape("source_vertices", src, (None, 3))
    check_shape("source_faces", faces, (None, 3))
    check_shape("target_vertices", tgt, (None, 3))
    ns = src.shape[0]
    if faces.size and (faces.min() < 0 or faces.max() >= ns):
        raise UsageError(f"source_faces: indices must lie in [0, {ns}), got [{faces.min()}, {faces.max()}]")
    k = max(1, min(k, ns))
    # vertex -> incident faces as a padded table
    inc = sp.csr_matrix((np.ones(faces.size), (faces.reshape(-1), np.repeat(np.arange(len(faces)), 3))),
                        shape=(ns, len(faces)))
    valence = np.diff(inc.indptr)
    table = np.full((ns, max(1, valence.max(initial=1))), -1, dtype=np.int64)
    rows = np.repeat(np.arange(ns), valence)
    cols = np.arange(inc.nnz) - np.repeat(inc.indptr[:-1], valence)
    table[rows, cols] = inc.indices
    _, knn = cKDTree(src).query(tgt, k=k)
    knn = knn.reshape(len(tgt), -1)
    cand = table[knn].reshape(len(tgt), -1)  # (Nt, k * valence)
    # drop duplicate / padded candidates by pointing them at a dummy slot and masking
    cand.sort(axis=1)
    dup = np.zeros_like(cand, dtype=bool)
    dup[:, 1:] = cand[:, 1:] == cand[:, :-1]
    invalid = (cand < 0) | dup
    fc = faces[np.where(invalid, 0, cand)]  # (Nt, C, 3)
    best_d = np.full(len(tgt), np.inf)
    best_f = np.zeros((len(tgt), 3), dtype=np.int64)
    best_w = np.zeros((len(tgt), 3))
    chunk = 2048
    for s in range(0, len(tgt), chunk):
        sl = slice(s, s + chunk)
        a, b, c = (src[fc[sl, :, i]] for i in range(3))
        d, w = closest_points_on_triangles(tgt[sl, None, :], a, b, c)
        d = np.where(invalid[sl], np.inf, d)
        j = np.argmin(d, axis=1)
        r = np.arange(len(j))
        best_d[sl] = d[r, j]
        best_f[sl] = fc[sl][r, j]
        best_w[sl] = w[r, j]
    if not np.all(np.isfinite(best_d)):  # targets with no candidate face: nearest vertex
        bad = ~np.isfinite(best_d)
        best_f[bad] = knn[bad, :1]
        best_w[bad] = [1.0, 0.0, 0.0]
    m = sp.csr_matrix((best_w.reshape(-1), (np.repeat(np.arange(len(tgt)), 3), best_f.reshape(-1))),
                      shape=(len(tgt), ns))
    m.sum_duplicates()
    m.eliminate_zeros()
    return m


def _torch_sparse(m: sp.csr_matrix, device, dtype) -> torch.Tensor:
    coo = m.tocoo()
    idx = torch.as_tensor(np.stack([coo.row, coo.col]), dtype=torch.int64)
    t = torch.sparse_coo_tensor(idx, torch.as_tensor(coo.data), m.shape, check_invariants=False)
    return t.coalesce().to(device=device, dtype=dtype)


def transfer_vertices(matrix: sp.csr_matrix, values, *, _cache: dict | None = None):
    """``M @ values`` over the vertex axis: (..., Ns, C) or (..., Ns) -> (..., Nt, C) / (..., Nt).

    Works for numpy arrays (float64 result cast back to the input float type) and torch tensors (on the
    tensor's device, gradients flow through ``values``).
    """
    ns = matrix.shape[1]
    if isinstance(values, np.ndarray):
        vec = values.ndim >= 1 and values.shape[-1] == ns
        x = values[..., None] if vec else values
        if x.ndim < 2 or x.shape[-2] != ns:
            raise UsageError(f"values: expected shape (..., {ns}, C) or (..., {ns}), got {values.shape}")
        lead, c = x.shape[:-2], x.shape[-1]
        flat = np.moveaxis(x.reshape(-1, ns, c), 1, 0).reshape(ns, -1)
        out = np.asarray(matrix @ flat.astype(np.float64))
        out = np.moveaxis(out.reshape(matrix.shape[0], -1, c), 0, 1).reshape(*lead, matrix.shape[0], c)
        out = out.astype(values.dtype if np.issubdtype(values.dtype, np.floating) else np.float32)
        return out[..., 0] if vec else out
    if not isinstance(values, torch.Tensor):
        raise TypeError(f"values: expected a tensor or array, got {type(values).__name__}")
    vec = values.ndim >= 1 and values.shape[-1] == ns
    x = values[..., None] if vec else values
    if x.ndim < 2 or x.shape[-2] != ns:
        raise UsageError(f"values: expected shape (..., {ns}, C) or (..., {ns}), got {tuple(values.shape)}")
    dtype = values.dtype if values.is_floating_point() else torch.float32
    key = (str(values.device), dtype)
    cache = _cache if _cache is not None else {}
    if key not in cache:
        cache[key] = _torch_sparse(matrix, values.device, dtype)
    m = cache[key]
    lead, c = x.shape[:-2], x.shape[-1]
    flat = x.to(dtype).reshape(-1, ns, c).permute(1, 0, 2).reshape(ns, -1)
    out = torch.sparse.mm(m, flat).reshape(matrix.shape[0], -1, c).permute(1, 0, 2)
    out = out.reshape(*lead, matrix.shape[0], c)
    return out[..., 0] if vec else out


def transfer_labels(matrix: sp.csr_matrix, labels, threshold: float = 0.5, *, _cache: dict | None = None):
    """Per-vertex 0/1 labels (..., Ns) -> float32 0/1 labels (..., Nt): ``(M @ labels) >= threshold``."""
    if isinstance(labels, np.ndarray):
        return (transfer_vertices(matrix, labels.astype(np.float64)) >= threshold).astype(np.float32)
    if not isinstance(labels, torch.Tensor):
        raise TypeError(f"labels: expected a tensor or array, got {type(labels).__name__}")
    return (transfer_vertices(matrix, labels.float(), _cache=_cache) >= threshold).float()


# ----------------------------------------------------------------------------------------------------
# the class
# ----------------------------------------------------------------------------------------------------
class VertexTransfer:
    """A source -> target vertex map ``V_target = M @ V_source`` (M: CSR (N_target, N_source)).

    Picklable (DataLoader workers); torch copies of ``M`` are made lazily per device.
    """

    def __init__(self, matrix, *, source: str = "", target: str = "", origin: str = "matrix"):
        self.matrix = _as_csr(matrix, None, "matrix")
        self.source, self.target, self.origin = source, target, origin
        self._torch: dict = {}

    # construction ---------------------------------------------------------------------------------
    @classmethod
    def from_file(cls, path, *, num_source: int | None = None, source: str = "", target: str = ""):
        """Load an official correspondence file (see :func:`load_correspondence`)."""
        return cls(load_correspondence(path, num_source), source=source, target=target, origin=str(path))

    @classmethod
    def from_templates(cls, source_vertices, source_faces, target_vertices, *, source: str = "",
                       target: str = "", k: int = 8):
        """Compute the map from two rest templates (see :func:`correspondence_from_templates`)."""
        m = correspondence_from_templates(source_vertices, source_faces, target_vertices, k=k)
        return cls(m, source=source, target=target, origin="templates")

    @classmethod
    def between(cls, source: str, target: str, model_path: str | Path | None = None) -> VertexTransfer:
        """The map between two body topologies ("smpl", "smplx"), cached per process.

        Uses an official correspondence file found under ``model_path`` or
        ``$TRUMANS_VISION_BODY_MODELS`` (names in :data:`OFFICIAL_FILES`), else computes it from the
        rest templates of :class:`trumans_vision.body.BodyModel` (the mannequins without model files).
        """
        check_choice("source", source, tuple(_NUM_VERTICES))
        check_choice("target", target, tuple(_NUM_VERTICES))
        if model_path is None:
            model_path = os.environ.get("TRUMANS_VISION_BODY_MODELS") or None
        return _between_cached(source, target, None if model_path is None else str(model_path))

    def save(self, path: str | Path) -> Path:
        """Write ``M`` as a ``scipy.sparse.save_npz`` file (readable by :meth:`from_file`)."""
        from trumans_vision.io import atomic_write

        path = Path(path)
        with atomic_write(path) as tmp:
            with open(tmp, "wb") as f:
                sp.save_npz(f, self.matrix)
        return path

    # properties -----------------------------------------------------------------------------------
    @property
    def num_source(self) -> int:
        return int(self.matrix.shape[1])

    @property
    def num_target(self) -> int:
        return int(self.matrix.shape[0])

    # application ----------------------------------------------------------------------------------
    def vertices(self, values):
        """(..., N_source, C) tensor/array -> (..., N_target, C); also (..., N_source) -> (..., N_target)."""
        return transfer_vertices(self.matrix, values, _cache=self._torch)

    def labels(self, labels, threshold: float = 0.5):
        """0/1 labels (..., N_source) -> float32 0/1 (..., N_target), binarised at ``threshold``."""
        return transfer_labels(self.matrix, labels, threshold, _cache=self._torch)

    __call__ = vertices

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_torch"] = {}
        return state

    def __repr__(self) -> str:
        name = f"{self.source or '?'}->{self.target or '?'}"
        return (f"VertexTransfer({name}, ({self.num_target}, {self.num_source}), nnz={self.matrix.nnz}, "
                f"from {self.origin})")


def find_official_file(source: str, target: str, model_path: str | Path | None) -> Path | None:
    """The first official correspondence file for ``source -> target`` under ``model_path``, if any."""
    if model_path is None:
        return None
    root = Path(model_path)
    for name in OFFICIAL_FILES.get((source, target), ()) + WRITTEN_FILES.get((source, target), ()):
        for sub in _SUBDIRS:
            p = root / sub / name
            if p.is_file():
                return p
    return None


def write_correspondences(out_dir: str | Path, model_path: str | Path | None = None) -> dict[str, Path]:
    """Write ``smpl2smplx.npz`` and ``smplx2smpl.npz`` (CSR, scipy ``save_npz``) for the body models in
    ``model_path`` (default: ``$TRUMANS_VISION_BODY_MODELS``, else the mannequins) into ``out_dir``.

    :meth:`VertexTransfer.between` finds them when ``out_dir`` is the body-model folder.
    """
    out = Path(out_dir)
    paths = {}
    for (src, tgt), (name,) in WRITTEN_FILES.items():
        paths[name] = VertexTransfer.between(src, tgt, model_path).save(out / name)
    return paths


@functools.lru_cache(maxsize=8)
def _between_cached(source: str, target: str, model_path: str | None) -> VertexTransfer:
    if source == target:
        n = _NUM_VERTICES[source]
        return VertexTransfer(sp.identity(n, format="csr"), source=source, target=target, origin="identity")
    official = find_official_file(source, target, model_path)
    if official is not None:
        return VertexTransfer.from_file(official, num_source=_NUM_VERTICES[source], source=source,
                                        target=target)
    from trumans_vision.body import BodyModel, resolve_model_file

    files = [resolve_model_file(kind, "neutral", model_path)[0] for kind in (source, target)]
    if not files[0].is_file() or not files[1].is_file():
        BodyModel(source, model_path=model_path), BodyModel(target, model_path=model_path)  # writes mannequins
    cache = _cache_file(source, target, *files)
    if cache is not None and cache.is_file():
        try:
            return VertexTransfer(load_correspondence(cache), source=source, target=target,
                                  origin=f"templates (cached {cache})")
        except (DataError, OSError, ValueError):
            pass  # a broken cache entry is recomputed below
    src_bm = BodyModel(source, model_path=model_path)
    tgt_bm = BodyModel(target, model_path=model_path)
    with torch.no_grad():
        zero = {"betas": torch.zeros(1, 10)}
        src_v = src_bm(zero).vertices[0]
        tgt_v = tgt_bm(zero).vertices[0]
    t = VertexTransfer.from_templates(src_v, src_bm.faces, tgt_v, source=source, target=target)
    if cache is not None:
        try:
            t.save(cache)
        except OSError as e:  # read-only cache folder: keep going without it
            warnings.warn(f"could not cache the {source}->{target} correspondence in {cache}: {e}", stacklevel=3)
    return t


def cache_dir() -> Path:
    """Folder for computed correspondences: ``$XDG_CACHE_HOME`` (or ``~/.cache``) ``/trumans_vision/transfer``."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "trumans_vision" / "transfer"


def _cache_file(source: str, target: str, src_file: Path, tgt_file: Path) -> Path | None:
    """A cache path keyed by both model files (path, size, mtime) and the algorithm version."""
    import hashlib

    parts = [f"v1 {source} {target}"]
    for f in (src_file, tgt_file):
        if not Path(f).is_file():
            return None
        st = Path(f).stat()
        parts.append(f"{Path(f).resolve()} {st.st_size} {st.st_mtime_ns}")
    key = hashlib.sha1("|".join(parts).encode()).hexdigest()[:16]
    return cache_dir() / f"{source}2{target}-{key}.npz"
