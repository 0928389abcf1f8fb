"""Mesh and contact metrics under named protocols (facts and sources: docs/FORMATS.md).

Mesh metrics take (N, J, 3) or (N, V, 3) arrays or tensors in **metres** and return per-sample values
(N,) in **millimetres**; average over samples yourself (the papers report the mean over frames).
Results come back as the kind that came in: a numpy float64 array for numpy input, a tensor of the
input's float dtype (on its device) for tensor input.

Contact metrics take per-vertex probabilities (N, V) and 0/1 ground truth (N, V) and return per-sample
values; geodesic errors are in metres (papers print them x100 as cm).

Example::

    >>> import numpy as np
    >>> gt = np.random.rand(2, 24, 3)
    >>> mpjpe(gt + 0.01, gt).round(3)                  # 1 cm along every axis
    array([17.321, 17.321])
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from trumans_vision._checks import DataError, UsageError, check_choice, check_file, check_shape

__all__ = [
    "mpjpe", "pa_mpjpe", "mpve", "pck", "auc", "umeyama", "procrustes_align",
    "contact_prf", "geodesic_errors", "MeshProtocol", "PROTOCOLS", "get_protocol", "evaluate_mesh",
    "valid_3dpw_frames", "load_regressor", "H36M_TO_J14", "MPVE_ALIGN", "PW3D_PCK_JOINTS",
]

H36M_TO_J14 = (6, 5, 4, 1, 2, 3, 16, 15, 14, 11, 12, 13, 8, 10)
MPVE_ALIGN = ("none", "root", "centroid", "procrustes")
AUC_THRESHOLDS_MM = tuple(float(t) for t in np.arange(0.0, 200.0 + 1e-9, 5.0))
# the official 3DPW evaluation script: PCK / AUC on 12 limb joints, error <= threshold, AUC as the
# trapezoid area of the PCK curve over thresholds 0..199 mm (1 mm steps) mapped onto [0, 1]
PW3D_PCK_JOINTS = (1, 2, 4, 5, 7, 8, 16, 17, 18, 19, 20, 21)
PW3D_AUC_THRESHOLDS_MM = tuple(float(t) for t in range(200))


# ----------------------------------------------------------------------------------------------- helpers
def _as_tensor(name: str, x) -> tuple[torch.Tensor, Callable]:
    """float64 tensor of ``x`` plus a function turning a result back into the input's kind."""
    if isinstance(x, torch.Tensor):
        dtype = x.dtype if x.is_floating_point() else torch.float32
        return x.detach().to(torch.float64), lambda r: r.to(dtype)
    if isinstance(x, np.ndarray) or isinstance(x, (list, tuple)):
        return torch.as_tensor(np.asarray(x, dtype=np.float64)), lambda r: r.cpu().numpy()
    raise TypeError(f"{name}: expected a tensor or array, got {type(x).__name__}")


def _pair(pred, gt, what: str = "J") -> tuple[torch.Tensor, torch.Tensor, Callable]:
    check_shape("pred", pred, ("N", what, 3))
    check_shape("gt", gt, ("N", what, 3))
    if tuple(pred.shape) != tuple(gt.shape):
        raise UsageError(f"pred: expected the shape of gt {tuple(gt.shape)}, got {tuple(pred.shape)}")
    p, back = _as_tensor("pred", pred)
    g, _ = _as_tensor("gt", gt)
    return p, g.to(p.device), back


def _per_point_mm(p: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
    return torch.linalg.norm(p - g, dim=-1) * 1000.0


def umeyama(src, dst) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Similarity (scale s, rotation R, translation t) minimising ||s R src + t - dst|| per sample.

    src, dst: (N, P, 3). Returns s (N,), R (N, 3, 3) with det(R) = +1 (the reflection fix), t (N, 3),
    float64 tensors, so that ``dst ~ s * src @ R.T + t``.
    """
    x1, _ = _as_tensor("src", src)
    x2, _ = _as_tensor("dst", dst)
    x2 = x2.to(x1.device)
    mu1, mu2 = x1.mean(1, keepdim=True), x2.mean(1, keepdim=True)
    a, b = (x1 - mu1).transpose(1, 2), (x2 - mu2).transpose(1, 2)  # (N, 3, P)
    k = a @ b.transpose(1, 2)  # K = X1 X2^T
    u, _, vh = torch.linalg.svd(k)
    v = vh.transpose(1, 2)
    z = torch.eye(3, dtype=k.dtype, device=k.device).repeat(len(k), 1, 1)
    det = torch.linalg.det(u @ vh)
    z[:, -1, -1] = torch.where(det < 0, -1.0, 1.0).to(k.dtype)
    r = v @ z @ u.transpose(1, 2)
    var1 = (a**2).sum((1, 2)).clamp_min(1e-30)
    s = torch.einsum("nii->n", r @ k) / var1
    t = mu2[:, 0] - s[:, None] * (r @ mu1[:, 0, :, None])[..., 0]
    return s, r, t


def procrustes_align(pred, gt):
    """``pred`` (N, P, 3) moved onto ``gt`` by the best similarity transform (same kind as ``pred``)."""
    p, g, back = _pair(pred, gt, "P")
    s, r, t = umeyama(p, g)
    return back(s[:, None, None] * p @ r.transpose(1, 2) + t[:, None])


# ----------------------------------------------------------------------------------------------- mesh metrics
def mpjpe(pred, gt, *, root: int | None = None):
    """Mean per-joint position error, (N, J, 3) metres -> (N,) mm.

    ``root``: subtract joint ``root`` of each set first (root-relative MPJPE); ``None`` compares as given.
    """
    p, g, back = _pair(pred, gt)
    if root is not None:
        p, g = p - p[:, root : root + 1], g - g[:, root : root + 1]
    return back(_per_point_mm(p, g).mean(1))


def pa_mpjpe(pred, gt):
    """MPJPE after Procrustes (Umeyama similarity with the reflection fix), (N, J, 3) m -> (N,) mm."""
    p, g, back = _pair(pred, gt)
    s, r, t = umeyama(p, g)
    aligned = s[:, None, None] * p @ r.transpose(1, 2) + t[:, None]
    return back(_per_point_mm(aligned, g).mean(1))


def mpve(pred, gt, *, align: str, pred_root=None, gt_root=None):
    """Mean per-vertex error, (N, V, 3) metres -> (N,) mm, under an explicit alignment.

    align: ``"none"`` (VIBE / mmhuman3d), ``"root"`` (subtract ``pred_root`` / ``gt_root`` (N, 3), e.g.
    the pelvis joints: VirtualMarker), ``"centroid"`` (subtract the vertex means), ``"procrustes"``.
    """
    check_choice("align", align, MPVE_ALIGN)
    p, g, back = _pair(pred, gt, "V")
    if align == "root":
        if pred_root is None or gt_root is None:
            raise UsageError("mpve: align='root' needs pred_root and gt_root, (N, 3) metres")
        check_shape("pred_root", pred_root, (p.shape[0], 3))
        check_shape("gt_root", gt_root, (p.shape[0], 3))
        pr, _ = _as_tensor("pred_root", pred_root)
        gr, _ = _as_tensor("gt_root", gt_root)
        p, g = p - pr.to(p.device)[:, None], g - gr.to(p.device)[:, None]
    elif align == "centroid":
        p, g = p - p.mean(1, keepdim=True), g - g.mean(1, keepdim=True)
    elif align == "procrustes":
        s, r, t = umeyama(p, g)
        p = s[:, None, None] * p @ r.transpose(1, 2) + t[:, None]
    return back(_per_point_mm(p, g).mean(1))


def _hits(err: torch.Tensor, th, inclusive: bool) -> torch.Tensor:
    return (err <= th) if inclusive else (err < th)


def pck(pred, gt, *, threshold_mm: float = 50.0, root: int | None = None, inclusive: bool = False):
    """Fraction of joints (N,) closer than ``threshold_mm`` to their GT (optionally root-relative).

    ``inclusive=True`` counts an error equal to the threshold (the official 3DPW script's ``<=``).
    """
    p, g, back = _pair(pred, gt)
    if root is not None:
        p, g = p - p[:, root : root + 1], g - g[:, root : root + 1]
    return back(_hits(_per_point_mm(p, g), threshold_mm, inclusive).to(p.dtype).mean(1))


def auc(pred, gt, *, thresholds_mm=AUC_THRESHOLDS_MM, root: int | None = None, inclusive: bool = False,
        method: str = "mean"):
    """Area under the PCK curve (N,) in [0, 1] over ``thresholds_mm`` (default 0..200 mm in 5 mm steps).

    ``method="mean"``: mean PCK over the thresholds; ``"trapezoid"``: trapezoid area of the PCK curve with
    the thresholds mapped onto [0, 1] (the official 3DPW script, with 0..199 mm in 1 mm steps).
    """
    check_choice("method", method, ("mean", "trapezoid"))
    p, g, back = _pair(pred, gt)
    if root is not None:
        p, g = p - p[:, root : root + 1], g - g[:, root : root + 1]
    err = _per_point_mm(p, g)
    th = torch.as_tensor(list(thresholds_mm), dtype=err.dtype, device=err.device)
    curve = _hits(err[..., None], th, inclusive).to(err.dtype).mean(1)  # (N, T)
    if method == "mean":
        return back(curve.mean(1))
    x = torch.linspace(0.0, 1.0, len(th), dtype=err.dtype, device=err.device)
    return back(torch.trapezoid(curve, x, dim=1))


# ----------------------------------------------------------------------------------------------- protocols
def load_regressor(path: str | Path) -> np.ndarray:
    """A joint regressor (J, V) float64 from ``.npy`` or ``.npz`` (first array, or key ``regressor``)."""
    p = check_file(path, "joint regressor")
    if p.suffix == ".npz":
        with np.load(p, allow_pickle=False) as z:
            arr = z["regressor"] if "regressor" in z.files else z[z.files[0]]
    else:
        arr = np.load(p, allow_pickle=False)
    if arr.ndim != 2:
        raise DataError(f"{p}: expected a (J, V) joint regressor, got shape {arr.shape}")
    return np.asarray(arr, dtype=np.float64)


@dataclass(frozen=True)
class MeshProtocol:
    """How mesh numbers are computed; never mix two in one table.

    joints: ``"model"`` (the body model's kinematic joints, given by the caller) or ``"regressor"``
    (joints = regressor @ vertices); joint_ids: which joints count (None = all); root: index, in the
    joints *before* selection, subtracted for MPJPE / PCK / AUC and for MPVE's ``"root"`` alignment.
    """

    name: str
    joints: str
    num_joints: int | None
    joint_ids: tuple[int, ...] | None
    root: int
    mpve_align: str = "root"
    metrics: tuple[str, ...] = ("mpve", "mpjpe", "pa_mpjpe")
    pck_joint_ids: tuple[int, ...] | None = None  # joints (before selection) for PCK / AUC; None = joint_ids
    pck_inclusive: bool = False
    auc_thresholds_mm: tuple[float, ...] = AUC_THRESHOLDS_MM
    auc_method: str = "mean"
    notes: str = ""
    extra: dict = field(default_factory=dict)


PROTOCOLS: dict[str, MeshProtocol] = {
    "3dpw-official": MeshProtocol(
        name="3dpw-official", joints="model", num_joints=24, joint_ids=None, root=0,
        metrics=("mpve", "mpjpe", "pa_mpjpe", "pck50", "auc"),
        pck_joint_ids=PW3D_PCK_JOINTS, pck_inclusive=True, auc_thresholds_mm=PW3D_AUC_THRESHOLDS_MM,
        auc_method="trapezoid",
        notes="24 SMPL joints of the gendered GT, root joint 0, frames with valid camera pose and "
        "nonzero poses2d; PCK@50 / AUC on the official script's 12 limb joints with <= and a trapezoid "
        "AUC over 0..199 mm"),
    "h36m-14": MeshProtocol(
        name="h36m-14", joints="regressor", num_joints=17, joint_ids=H36M_TO_J14, root=0,
        notes="H36M regressor (user file) on vertices, 14 LSP joints, regressed pelvis root"),
}


def get_protocol(name: str) -> MeshProtocol:
    """The named :class:`MeshProtocol`; unknown names list the valid ones."""
    check_choice("protocol", name, tuple(PROTOCOLS))
    return PROTOCOLS[name]


def valid_3dpw_frames(campose_valid, poses2d) -> np.ndarray:
    """3DPW frames that count (valid camera pose, detected 2D pose): (N,), (N, 3, 18) -> (N,) bool."""
    cv = np.asarray(campose_valid).astype(bool).reshape(-1)
    kp = np.asarray(poses2d, dtype=np.float64).reshape(len(cv), -1)
    return cv & (np.abs(kp).sum(1) > 0)


def evaluate_mesh(protocol: str | MeshProtocol, *, pred_vertices, gt_vertices, pred_joints=None,
                  gt_joints=None, regressor=None, valid=None) -> dict[str, np.ndarray]:
    """All metrics of ``protocol`` per kept sample, as numpy float64 (K,) arrays (mm; pck50 / auc in [0, 1]).

    pred_vertices, gt_vertices: (N, V, 3) metres, same topology. ``"model"`` protocols need pred_joints /
    gt_joints (N, J, 3); ``"regressor"`` protocols need ``regressor`` (J, V) array or a file path.
    ``valid`` (N,) bool drops frames (e.g. :func:`valid_3dpw_frames`).
    """
    proto = get_protocol(protocol) if isinstance(protocol, str) else protocol
    pv, _ = _as_tensor("pred_vertices", pred_vertices)
    gv, _ = _as_tensor("gt_vertices", gt_vertices)
    check_shape("pred_vertices", pv, ("N", "V", 3))
    check_shape("gt_vertices", gv, (pv.shape[0], pv.shape[1], 3))
    if proto.joints == "model":
        if pred_joints is None or gt_joints is None:
            need = f"(N, {proto.num_joints}, 3)"
            raise UsageError(f"protocol {proto.name}: needs pred_joints and gt_joints {need}")
        pj, _ = _as_tensor("pred_joints", pred_joints)
        gj, _ = _as_tensor("gt_joints", gt_joints)
        if proto.num_joints is not None:
            check_shape("pred_joints", pj, (pv.shape[0], proto.num_joints, 3))
            check_shape("gt_joints", gj, (pv.shape[0], proto.num_joints, 3))
    else:
        if regressor is None:
            raise UsageError(f"protocol {proto.name}: needs a joint regressor (J, V) array or file")
        reg = load_regressor(regressor) if isinstance(regressor, (str, Path)) else regressor
        reg, _ = _as_tensor("regressor", reg)
        check_shape("regressor", reg, (proto.num_joints, pv.shape[1]))
        pj, gj = torch.einsum("jv,nvc->njc", reg, pv), torch.einsum("jv,nvc->njc", reg, gv)
    if valid is not None:
        keep = torch.as_tensor(np.asarray(valid, dtype=bool).reshape(-1))
        check_shape("valid", keep, (pv.shape[0],))
        pv, gv, pj, gj = pv[keep], gv[keep], pj[keep], gj[keep]
    proot, groot = pj[:, proto.root], gj[:, proto.root]
    pjr, gjr = pj - proot[:, None], gj - groot[:, None]
    pck_ids = proto.pck_joint_ids if proto.pck_joint_ids is not None else proto.joint_ids
    ppk, gpk = (pjr, gjr) if pck_ids is None else (pjr[:, list(pck_ids)], gjr[:, list(pck_ids)])
    if proto.joint_ids is not None:
        pjr, gjr = pjr[:, list(proto.joint_ids)], gjr[:, list(proto.joint_ids)]
    out = {
        "mpve": mpve(pv, gv, align=proto.mpve_align, pred_root=proot, gt_root=groot),
        "mpjpe": mpjpe(pjr, gjr),
        "pa_mpjpe": pa_mpjpe(pjr, gjr),
        "pck50": pck(ppk, gpk, threshold_mm=50.0, inclusive=proto.pck_inclusive),
        "auc": auc(ppk, gpk, thresholds_mm=proto.auc_thresholds_mm, inclusive=proto.pck_inclusive,
                   method=proto.auc_method),
    }
    return {k: out[k].numpy() for k in proto.metrics}


# ----------------------------------------------------------------------------------------------- contact
def _contact_pair(pred_prob, gt, threshold: float):
    check_shape("pred_prob", pred_prob, ("N", "V"))
    check_shape("gt", gt, (pred_prob.shape[0], pred_prob.shape[1]))
    p, back = _as_tensor("pred_prob", pred_prob)
    g, _ = _as_tensor("gt", gt)
    return p >= threshold, g.to(p.device) >= 0.5, back


def contact_prf(pred_prob, gt, semantics: str = "deco", threshold: float = 0.5) -> dict:
    """Per-sample contact precision, recall and F1: (N, V) probabilities and 0/1 GT -> dict of (N,).

    A vertex is predicted in contact when ``pred_prob >= threshold``; GT is binarised at 0.5.
    semantics ``"deco"``: no prediction -> P=1, R=0, F1=0; else no GT -> P=0, R=1, F1=0.
    semantics ``"bstro"``: 1e-10 added to every denominator (an empty side gives 0).
    """
    check_choice("semantics", semantics, ("deco", "bstro"))
    p, g, back = _contact_pair(pred_prob, gt, threshold)
    tp = (p & g).sum(1).double()
    npred, ngt = p.sum(1).double(), g.sum(1).double()
    if semantics == "bstro":
        prec = tp / (npred + 1e-10)
        rec = tp / (ngt + 1e-10)
        f1 = 2 * prec * rec / (prec + rec + 1e-10)
    else:
        prec = tp / npred.clamp_min(1)
        rec = tp / ngt.clamp_min(1)
        f1 = torch.where(prec + rec > 1e-10, 2 * prec * rec / (prec + rec).clamp_min(1e-30), 0.0)
        no_gt, no_pred = ngt == 0, npred == 0
        prec = torch.where(no_gt, 0.0, prec)
        rec = torch.where(no_gt, 1.0, rec)
        prec = torch.where(no_pred, 1.0, prec)
        rec = torch.where(no_pred, 0.0, rec)
        f1 = torch.where(no_gt | no_pred, 0.0, f1)
    return {"precision": back(prec), "recall": back(rec), "f1": back(f1)}


def geodesic_errors(pred_prob, gt, *, faces=None, vertices=None, matrix=None, method: str | None = None,
                    threshold: float = 0.5):
    """Geodesic false-positive and false-negative errors (DECO's definition), each (N,) in metres.

    FP = mean over predicted vertices of the distance to the nearest GT vertex; FN = mean over GT
    vertices of the distance to the nearest predicted vertex. An empty GT set means all vertices are
    GT columns (FP = 0); an empty prediction means all vertices are prediction rows (FN = 0).
    With ``"edges"`` and ``"exact"`` only the body surface counts (the largest connected piece of
    the mesh, :func:`~trumans_vision.contact.geodesic.body_surface`): vertices no surface path
    reaches (SMPL-X eyeballs, vertices on no face) are left out of both sets, so the errors stay
    finite; on a one-piece mesh (SMPL) nothing changes.

    ``method`` (see :mod:`trumans_vision.contact.geodesic`): ``"matrix"`` reads ``matrix`` ((V, V)
    array, or a ``.npy`` / ``.npz`` file in the DECO / BSTRO layout, memory-mapped) and equals DECO's
    ``det_error_metric`` on the same matrix; ``"edges"`` (mesh-edge shortest paths) and ``"exact"``
    (exact polyhedral geodesics) need ``faces`` (F, 3) int and rest ``vertices`` (V, 3) metres and
    work for any topology (SMPL-X included). Default: ``"matrix"`` when ``matrix`` is given, else
    ``"edges"``.
    """
    from trumans_vision.contact.geodesic import (
        METHODS,
        body_surface,
        exact_geodesic,
        load_distance_matrix,
        mesh_graph,
        nearest_source_distance,
    )

    p, g, back = _contact_pair(pred_prob, gt, threshold)
    n, nv = p.shape
    if method is None:
        method = "matrix" if matrix is not None else "edges"
    check_choice("method", method, METHODS)
    if method == "matrix":
        if matrix is None or faces is not None or vertices is not None:
            raise UsageError("geodesic_errors: method 'matrix' takes matrix=... (and no faces / vertices)")
        d = load_distance_matrix(matrix) if isinstance(matrix, (str, Path)) else matrix
        check_shape("matrix", d, (nv, nv))
        field = None
    else:
        if matrix is not None or faces is None or vertices is None:
            raise UsageError(f"geodesic_errors: give either matrix=... or both faces=... and vertices=... "
                             f"(method {method!r} takes faces and vertices)")
        check_shape("vertices", vertices, (None, 3))
        if vertices.shape[0] != nv:
            raise UsageError(f"vertices: expected {nv} vertices to match pred_prob, got {vertices.shape[0]}")
        if method == "edges":
            graph = mesh_graph(faces, vertices)

            def field(src):
                return nearest_source_distance(graph, src)
        else:
            field = exact_geodesic(faces, vertices).nearest_source_distance
    pn, gn = p.cpu().numpy(), g.cpu().numpy()
    fp, fn = np.zeros(n), np.zeros(n)
    every = np.ones(nv, dtype=bool)
    if field is not None:  # graph / surface methods: only the body surface counts (see the docstring)
        every = body_surface(faces, nv)
        pn, gn = pn & every, gn & every
    for i in range(n):
        rows = pn[i] if pn[i].any() else every
        cols = gn[i] if gn[i].any() else every
        if field is None:
            sub = np.asarray(d[np.flatnonzero(rows)][:, np.flatnonzero(cols)], dtype=np.float64)
            fp[i], fn[i] = sub.min(1).mean(), sub.min(0).mean()
        else:
            fp[i] = 0.0 if cols is every else field(cols)[rows].mean()
            fn[i] = 0.0 if rows is every else field(rows)[cols].mean()
    return back(torch.from_numpy(fp)), back(torch.from_numpy(fn))
