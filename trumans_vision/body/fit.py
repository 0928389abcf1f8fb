"""SMPL fitted to SMPL-X bodies: the SMPL parameters whose mesh matches a posed SMPL-X mesh.

TRUMANS is SMPL-X; the paper's image tasks (3DPW mesh recovery, RICH / DAMON contact) are on SMPL.
Copying parameters between the two models (:func:`~trumans_vision.body.convert_body`) keeps the pose of
the shared joints 0-21 but copies ``betas`` between two different shape spaces (and zero betas are two
different mean bodies), so every copied body has another shape. Here SMPL is *fitted* instead:

1. **Correspondence** ``M`` (6890, 10475) sparse, ``V_smpl = M @ V_smplx``
   (:func:`smplx_to_smpl`): the official deformation-transfer file (``smplx2smpl_deftrafo_setup.pkl``)
   when it is in the body-model folder, else computed from the two rest templates after *registering*
   SMPL's shape onto SMPL-X's rest surface (:func:`register_templates`: point-to-plane ICP over SMPL's
   betas and a translation, each step a linear least-squares problem), then the nearest-surface map of
   :func:`~trumans_vision.contact.transfer.correspondence_from_templates` on the registered template.
   Without the registration the nearest-surface map of two differently shaped templates slides
   vertices across the body (on the test-only SMPL of tests/fixtures/models.py: 10 mm mean, 40 mm max).
2. **Shape** (:func:`rest_shape`): per distinct SMPL-X ``betas``, SMPL betas and a rest offset by linear
   least squares between the two *rest* meshes (zero pose, so no pose enters and the problem is
   linear and exact); one shape per person, not one per frame.
3. **Pose** (:func:`fit_pose`): ``global_orient``, ``body_pose`` (69) and ``transl`` per frame, batched,
   by Levenberg-Marquardt on the squared vertex distances to ``M @ V_smplx`` (analytic Gauss-Newton
   normal equations of linear blend skinning; L-BFGS on the same loss needed hundreds of iterations
   for the feet, hands and head, which move few vertices), from the copy (joints 0-21 copied, SMPL's
   hand joints 22-23 zero, ``transl`` from the rest-pelvis formula) plus the correction the previous
   frames needed (:class:`SmplFitter` warm start). The loss is evaluated on every ``vertex_step``-th
   vertex (the problem has 75 unknowns per frame, thousands of residuals); the reported residual uses
   all vertices.
4. **Residual** (:func:`fit_residual`): per frame mean and max vertex distance (mm) between the fitted
   SMPL mesh and ``M @ V_smplx``. SMPL cannot represent SMPL-X's fingers, jaw or expression, so a
   frame with curled fingers has a large max residual at the fingertips by construction.

The per-frame work (correspondence, pose fit, residual) runs in torch on the device of the body models /
inputs (CPU or CUDA), float32; the one-off registration and the rest-shape least squares run in float64
on the CPU.

Example::

    smplx, smpl = BodyModel("smplx", "male"), BodyModel("smpl", "male")
    fitter = SmplFitter(smplx, smpl)                      # correspondence + cached rest shapes
    out = fitter(params_x)                               # dict of (B, n) SMPL-X blocks, world frame
    out.params["body_pose"].shape, out.mean_mm.shape     # (B, 69), (B,)
"""

from __future__ import annotations

import functools
import hashlib
import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from .._checks import UsageError, check_shape

__all__ = ["SmplFit", "SmplFitter", "smplx_to_smpl", "smpl_folder_beside", "register_templates", "rest_shape",
           "copy_pose", "fit_pose", "fit_residual", "REGISTRATION_VERSION"]

REGISTRATION_VERSION = 1
SMPL_BLOCKS = ("betas", "global_orient", "body_pose", "transl")


@dataclass
class SmplFit:
    """Fitted SMPL bodies of B frames, all on the device of the fit.

    ``params``: ``betas`` (B, 10), ``global_orient`` (B, 3), ``body_pose`` (B, 69), ``transl`` (B, 3)
    float32 (axis-angle, metres, the frame of the SMPL-X input); ``vertices`` (B, 6890, 3) float32 m;
    ``mean_mm`` / ``max_mm`` (B,) float32: mean / max distance to the corresponded SMPL-X vertices;
    ``pelvis_rest`` (B, 3) float32 m: SMPL's rest pelvis for ``betas`` (moves a body into a camera)."""

    params: dict[str, torch.Tensor]
    vertices: torch.Tensor
    mean_mm: torch.Tensor
    max_mm: torch.Tensor
    pelvis_rest: torch.Tensor


# ---------------------------------------------------------------------------------------------- shape
def _rest_vertices(model, betas: torch.Tensor) -> torch.Tensor:
    """Rest (zero-pose) vertices (B, V, 3) of ``model`` (a BodyModel) for ``betas`` (B, n): template +
    shape blend shapes (no pose, no expression, no hand mean)."""
    m = model.smplx
    dirs = m.shapedirs[..., : betas.shape[-1]]
    return m.v_template[None] + torch.einsum("bl,vcl->bvc", betas.to(dirs), dirs)


def _shape_basis(smpl) -> torch.Tensor:
    """(V * 3, num_betas + 3) float64: SMPL rest vertices = v_template + basis @ [betas, offset]."""
    sd = smpl.smplx.shapedirs.double()
    v = sd.shape[0]
    return torch.cat([sd.reshape(v * 3, -1), torch.eye(3, dtype=sd.dtype, device=sd.device).repeat(v, 1)], 1)


def register_templates(smpl, target_vertices, target_faces, *, iterations: int = 8,
                       point_weight: float = 0.1) -> tuple[np.ndarray, np.ndarray, float]:
    """Register SMPL's rest template onto a rest surface (SMPL-X's) by point-to-plane ICP over SMPL's
    betas and a translation.

    Args:
        smpl: a :class:`~trumans_vision.body.BodyModel` of type ``smpl``.
        target_vertices: (N, 3) metres, the target rest surface (same frame as SMPL's template).
        target_faces: (F, 3) int, its triangles (pass only the body surface, without eyeballs).
        iterations: ICP steps; each takes the nearest surface points of the current SMPL template
            (:func:`~trumans_vision.contact.transfer.correspondence_from_templates`) and solves
            ``min sum((n . (x - p))^2) + point_weight^2 |x - p|^2`` (linear in betas and translation).
    Returns ``(betas (num_betas,) float64, translation (3,) float64 m, mean distance m)``: the registered
    template is ``v_template + shapedirs @ betas + translation``.
    """
    from ..contact.transfer import correspondence_from_templates
    from ._mesh import vertex_normals

    tv = np.asarray(torch.as_tensor(target_vertices).detach().cpu().double().numpy())
    tf = np.asarray(torch.as_tensor(target_faces).detach().cpu().numpy(), dtype=np.int64)
    check_shape("target_vertices", tv, (None, 3))
    check_shape("target_faces", tf, (None, 3))
    tn = vertex_normals(tv, tf)
    basis = _shape_basis(smpl).cpu().numpy()
    vt = smpl.smplx.v_template.double().cpu().numpy()
    nv, k = vt.shape[0], basis.shape[1]
    b3 = basis.reshape(nv, 3, k)
    sol = np.zeros(k)
    for _ in range(int(iterations)):
        cur = vt + (basis @ sol).reshape(nv, 3)
        m = correspondence_from_templates(tv, tf, cur)
        p = np.asarray(m @ tv)
        n = np.asarray(m @ tn)
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        rows = np.vstack([np.einsum("vc,vck->vk", n, b3), point_weight * basis])
        rhs = np.concatenate([np.einsum("vc,vc->v", n, p - vt), point_weight * (p - vt).reshape(-1)])
        sol = np.linalg.lstsq(rows, rhs, rcond=None)[0]
    cur = vt + (basis @ sol).reshape(nv, 3)
    m = correspondence_from_templates(tv, tf, cur)
    dist = float(np.linalg.norm(np.asarray(m @ tv) - cur, axis=1).mean())
    return sol[:-3], sol[-3:], dist


def rest_shape(smpl, rest_targets: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """SMPL betas (B, num_betas) and rest offset (B, 3) m whose rest mesh best matches ``rest_targets``
    (B, 6890, 3) m (corresponded SMPL-X rest vertices): linear least squares, float64 internally."""
    check_shape("rest_targets", rest_targets, ("B", 6890, 3))
    basis = _shape_basis(smpl)
    vt = smpl.smplx.v_template.double()
    rhs = (rest_targets.to(basis) - vt[None]).reshape(len(rest_targets), -1).T
    sol = torch.linalg.lstsq(basis.cpu(), rhs.cpu()).solution.T.to(basis.device)
    return sol[:, :-3].float(), sol[:, -3:].float()


# ------------------------------------------------------------------------------------- correspondence
def smpl_folder_beside(smplx_file: str | Path) -> Path:
    """The body-model folder an SMPL-X file belongs to, where its SMPL is looked for: ``<dir>`` for
    ``<dir>/smplx/SMPLX_*.npz`` (the ``smplx.create`` layout, SMPL in ``<dir>/smpl/``), else the file's folder."""
    folder = Path(smplx_file).parent
    return folder.parent if folder.name == "smplx" else folder


def _registration_cache(smplx_file: Path, smpl_file: Path) -> Path:
    from ..contact.transfer import cache_dir

    parts = [f"registered v{REGISTRATION_VERSION}"]
    for f in (smplx_file, smpl_file):
        st = Path(f).stat()
        parts.append(f"{Path(f).resolve()} {st.st_size} {st.st_mtime_ns}")
    key = hashlib.sha1("|".join(parts).encode()).hexdigest()[:16]
    return cache_dir() / f"smplx2smpl-registered-{key}.npz"


@functools.lru_cache(maxsize=8)
def _registered(smplx_file: str, smpl_file: str):
    from .._checks import DataError
    from ..contact.geodesic import body_surface
    from ..contact.transfer import VertexTransfer, correspondence_from_templates, load_correspondence
    from .shared import shared_body_model

    cache = _registration_cache(Path(smplx_file), Path(smpl_file))
    if cache.is_file():
        try:
            return VertexTransfer(load_correspondence(cache), source="smplx", target="smpl",
                                  origin="registered templates")
        except (DataError, OSError, ValueError):
            pass  # a broken cache entry is recomputed
    bx, bs = shared_body_model("smplx", model_path=smplx_file), shared_body_model("smpl", model_path=smpl_file)
    tv = bx.smplx.v_template.double().cpu().numpy()
    faces = bx.faces.cpu().numpy().astype(np.int64)
    keep = body_surface(faces, len(tv))
    faces = faces[keep[faces].all(1)]  # the body surface: no eyeballs, no loose vertices
    betas, offset, _ = register_templates(bs, tv, faces)
    basis = _shape_basis(bs).cpu().numpy()
    reg = bs.smplx.v_template.double().cpu().numpy() + (basis @ np.concatenate([betas, offset])).reshape(-1, 3)
    t = VertexTransfer(correspondence_from_templates(tv, faces, reg), source="smplx", target="smpl",
                       origin="registered templates")
    try:
        t.save(cache)
    except OSError as e:  # read-only cache: keep going without it
        warnings.warn(f"could not cache the registered smplx->smpl correspondence in {cache}: {e}", stacklevel=3)
    return t


def smplx_to_smpl(smplx, smpl, model_path: str | Path | None = None):
    """The SMPL-X -> SMPL vertex map (:class:`~trumans_vision.contact.transfer.VertexTransfer`, (6890, 10475)).

    The official file (``smplx2smpl_deftrafo_setup.pkl`` / ``smplx_to_smpl.pkl``) under ``model_path``,
    ``$TRUMANS_VISION_BODY_MODELS`` or the folder of ``smpl``'s file (and their usual sub-folders); else
    computed from the two models' rest templates after registration (cached per pair of model files,
    in-process and on disk next to the other computed correspondences). ``origin`` says which. A
    ``smplx2smpl.npz`` written by ``trumans-vision models correspondence`` (unregistered templates) is not
    used here.
    """
    from ..contact.transfer import _SUBDIRS, OFFICIAL_FILES

    if smplx.model_type != "smplx" or smpl.model_type != "smpl":
        raise UsageError(f"smplx_to_smpl: expected an smplx and an smpl BodyModel, got {smplx.model_type!r} "
                         f"and {smpl.model_type!r}")
    roots = [model_path, os.environ.get("TRUMANS_VISION_BODY_MODELS") or None, Path(smpl.model_file).parent.parent,
             Path(smpl.model_file).parent]
    for root in roots:
        if root is None:
            continue
        for name in OFFICIAL_FILES[("smplx", "smpl")]:
            for sub in _SUBDIRS:
                found = Path(root) / sub / name
                if found.is_file():
                    return _official(str(found))
    return _registered(str(smplx.model_file), str(smpl.model_file))


@functools.lru_cache(maxsize=8)
def _official(path: str):
    from ..contact.transfer import VertexTransfer

    return VertexTransfer.from_file(path, num_source=10475, source="smplx", target="smpl")


# ----------------------------------------------------------------------------------------------- pose
def copy_pose(params_x: dict) -> dict[str, torch.Tensor]:
    """SMPL ``global_orient`` (B, 3) and ``body_pose`` (B, 69) copied from SMPL-X blocks: joints 0-21 as
    they are, SMPL's hand joints 22-23 zero (the start of the fit; what ``convert_body`` copies)."""
    go = torch.as_tensor(params_x["global_orient"], dtype=torch.float32)
    bp = torch.as_tensor(params_x["body_pose"], dtype=torch.float32)
    check_shape("body_pose", bp, ("B", 63))
    return {"global_orient": go, "body_pose": torch.cat([bp, bp.new_zeros(len(bp), 6)], 1)}


def _pelvis_aligned_transl(go: torch.Tensor, transl_x: torch.Tensor, j0x: torch.Tensor, j0s: torch.Tensor,
                           offset: torch.Tensor) -> torch.Tensor:
    """SMPL ``transl`` (B, 3) that poses SMPL's rest body (aligned to SMPL-X's rest body by ``offset``) with
    the root rotation ``go`` where SMPL-X's (rest pelvis ``j0x``, ``transl_x``) is:
    ``R (offset + j0s - j0x) + j0x + transl_x - j0s``."""
    from ..geometry import axis_angle_to_matrix

    R = axis_angle_to_matrix(go)
    return (R @ (offset + j0s - j0x)[..., None])[..., 0] + j0x + transl_x - j0s


class _Skinning:
    """SMPL's blend shapes and linear blend skinning (smplx's ``lbs``: shape blend shapes, rest joints
    by ``J_regressor``, pose blend shapes from ``R - I``, ``batch_rigid_transform``, skinning weights)
    for fixed betas on a vertex subset, with the Gauss-Newton normal equations of a vertex residual.

    ``betas`` (B, 10); ``ids`` (N,) int64 vertex ids. ``pose`` (B, 72) axis-angle, ``transl`` (B, 3) m."""

    def __init__(self, smpl, betas: torch.Tensor, ids: torch.Tensor):
        m = smpl.smplx
        shaped = m.v_template[None] + torch.einsum("bl,vcl->bvc", betas.to(m.shapedirs), m.shapedirs)
        self.joints = torch.einsum("jv,bvc->bjc", m.J_regressor, shaped).contiguous()
        self.shaped = shaped[:, ids]
        cols = (ids[:, None] * 3 + torch.arange(3, device=ids.device)).reshape(-1)
        self.posedirs = m.posedirs[:, cols]
        self.weights = m.lbs_weights[ids]                                   # (N, 24)
        self.parents = m.parents
        self.parent_list = [int(p) for p in self.parents.tolist()]
        below = self.weights.clone()                                        # (N, k): sum of w_ij, j below k
        for j in range(len(self.parent_list) - 1, 0, -1):
            below[:, self.parent_list[j]] += below[:, j]
        self.weight_sum_below = below

    def _posed(self, pose: torch.Tensor):
        from smplx.lbs import batch_rigid_transform, batch_rodrigues

        b = len(pose)
        rot = batch_rodrigues(pose.reshape(-1, 3)).reshape(b, -1, 3, 3)
        eye = torch.eye(3, dtype=rot.dtype, device=rot.device)
        posed = self.shaped + ((rot[:, 1:] - eye).reshape(b, -1) @ self.posedirs).reshape(b, -1, 3)
        joints, A = batch_rigid_transform(rot, self.joints.expand(b, -1, -1), self.parents, dtype=rot.dtype)
        return posed, joints, A

    def vertices(self, pose: torch.Tensor, transl: torch.Tensor) -> torch.Tensor:
        """(B, N, 3) posed vertices, m (smplx's skinning: blended transforms applied to the posed rest)."""
        posed, _, A = self._posed(pose)
        T = (self.weights @ A.reshape(len(pose), -1, 16)).reshape(len(pose), -1, 4, 4)
        return (T[..., :3, :3] @ posed[..., None])[..., 0] + T[..., :3, 3] + transl[:, None]

    def normal_equations(self, pose, transl, targets):
        """Residual ``r = v - targets`` (B, N, 3), ``H = J^T J`` (B, 75, 75), ``g = J^T r`` (B, 75) and the joints'
        world rotations ``R^g`` (B, 24, 3, 3) of the
        vertices with respect to a world-frame rotation increment ``w_k`` of every joint's subtree (72:
        ``R^g_k <- exp([w_k]x) R^g_k``, i.e. the local rotation times ``exp([R^g_k^T w_k]x)``) and ``transl`` (3).
        The increment turns every vertex part below joint k about the posed joint ``X_k``:
        ``dv_i = w_k x u_ik`` with ``u_ik = sum_{j below k} w_ij (A_j p_i - X_k)``, so ``J_ik = -[u_ik]x``.
        The pose blend shapes' change with the pose is left out of J (Gauss-Newton on an approximate
        Jacobian; the cost itself is exact, and a step is accepted only when it lowers it)."""
        posed, joints, A = self._posed(pose)
        b, n = posed.shape[:2]
        # where each joint's transform puts each vertex, weighted: (B, 24, N, 3)
        wy = self.weights.T[None, :, :, None] * (torch.einsum("bjcd,bnd->bjnc", A[..., :3, :3], posed)
                                                 + A[:, :, None, :3, 3])
        v = wy.sum(1) + transl[:, None]
        r = v - targets
        for j in range(len(self.parent_list) - 1, 0, -1):                  # sum over the subtree of each joint
            wy[:, self.parent_list[j]] += wy[:, j]
        u = wy - self.weight_sum_below.T[None, :, :, None] * joints[:, :, None]   # (B, 24, N, 3)
        flat = u.permute(0, 2, 1, 3).reshape(b, n, -1)
        G = (flat.transpose(1, 2) @ flat).reshape(b, 24, 3, 24, 3)          # sum_i u_ikc u_ild
        eye = torch.eye(3, dtype=u.dtype, device=u.device)
        trace = torch.diagonal(G, dim1=2, dim2=4).sum(-1)                    # (B, k, l)
        H = (trace[:, :, None, :, None] * eye[None, None, :, None, :] - G.transpose(2, 4)).reshape(b, 72, 72)
        su = u.sum(2)                                                        # (B, 24, 3)
        zero = torch.zeros_like(su[..., 0])
        Htk = -torch.stack([torch.stack([zero, -su[..., 2], su[..., 1]], -1),  # -[su_k]x, rows of (3, 3)
                            torch.stack([su[..., 2], zero, -su[..., 0]], -1),
                            torch.stack([-su[..., 1], su[..., 0], zero], -1)], -2)
        Htk = Htk.permute(0, 2, 1, 3).reshape(b, 3, 72)
        P = (flat.transpose(1, 2) @ r).reshape(b, 24, 3, 3)                  # sum_i u_ikc r_id
        ur = torch.stack([P[..., 1, 2] - P[..., 2, 1], P[..., 2, 0] - P[..., 0, 2], P[..., 0, 1] - P[..., 1, 0]], -1)
        g = torch.cat([ur.reshape(b, 72), r.sum(1)], 1)
        top = torch.cat([H, Htk.transpose(1, 2)], 2)
        bottom = torch.cat([Htk, n * eye.expand(b, 3, 3)], 2)
        return r, torch.cat([top, bottom], 1), g, A[..., :3, :3]


def fit_pose(smpl, targets: torch.Tensor, betas: torch.Tensor, init: dict, *, iterations: int = 10,
             vertex_step: int = 8, tolerance: float = 1e-3) -> dict[str, torch.Tensor]:
    """Fit SMPL ``global_orient`` (B, 3), ``body_pose`` (B, 69), ``transl`` (B, 3) with ``betas`` (B, 10)
    held, minimising the summed squared distance between every ``vertex_step``-th SMPL vertex and
    ``targets`` (B, 6890, 3) float32 m, from ``init`` (those three blocks).

    Levenberg-Marquardt per frame (batched; frames are independent): Gauss-Newton steps on rotation
    increments of the 24 joints and ``transl`` (:meth:`_Skinning.normal_equations`); a step that
    lowers the frame's cost is taken and its damping lowered (x 0.2), else the damping is raised (x 10).
    At most ``iterations`` steps; stops when every frame's last step gained less than ``tolerance``
    (relative cost) or was rejected 3 times in a row. Returns the blocks (B, n) float32."""
    from ..geometry import axis_angle_to_matrix, matrix_to_axis_angle

    check_shape("targets", targets, ("B", 6890, 3))
    b = len(targets)
    ids = torch.arange(0, targets.shape[1], max(1, int(vertex_step)), device=targets.device)
    want = targets[:, ids].float()
    with torch.no_grad():
        skin = _Skinning(smpl, torch.as_tensor(betas).to(targets).expand(b, -1), ids)
        pose = torch.cat([init["global_orient"], init["body_pose"]], 1).to(targets).clone()
        transl = init["transl"].to(targets).clone()
        damping = torch.full((b,), 1e-3, dtype=want.dtype, device=want.device)
        rejected = torch.zeros(b, dtype=torch.int64, device=want.device)
        for _ in range(int(iterations)):
            r, H, g, rg = skin.normal_equations(pose, transl, want)
            cost = r.square().sum((1, 2))
            diag = torch.diag_embed(torch.diagonal(H, dim1=1, dim2=2) + 1e-9)
            step = torch.linalg.solve(H + damping[:, None, None] * diag, -g[..., None])[..., 0]
            local = torch.einsum("bkca,bkc->bka", rg, step[:, :72].reshape(b, 24, 3))
            rot = axis_angle_to_matrix(pose.reshape(-1, 3)) @ axis_angle_to_matrix(local.reshape(-1, 3))
            new_pose, new_transl = matrix_to_axis_angle(rot).reshape(b, 72), transl + step[:, 72:]
            new_cost = (skin.vertices(new_pose, new_transl) - want).square().sum((1, 2))
            ok = new_cost < cost
            pose = torch.where(ok[:, None], new_pose, pose)
            transl = torch.where(ok[:, None], new_transl, transl)
            damping = torch.where(ok, damping * 0.2, damping * 10).clamp(1e-9, 1e9)
            rejected = torch.where(ok, 0, rejected + 1)
            gain = torch.where(ok, (cost - new_cost) / cost.clamp_min(1e-30), 0.0)
            # a frame is done when its accepted step gained less than tolerance, or after 3 rejections
            if bool(((ok & (gain < tolerance)) | (rejected >= 3)).all()):
                break
    return {"global_orient": pose[:, :3].contiguous(), "body_pose": pose[:, 3:].contiguous(), "transl": transl}


def fit_residual(vertices: torch.Tensor, targets: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean and max distance (B,) float32 mm between ``vertices`` and ``targets`` (B, V, 3) m."""
    d = (vertices - targets).norm(dim=-1) * 1000.0
    return d.mean(-1).float(), d.amax(-1).float()


# ---------------------------------------------------------------------------------------------- driver
class SmplFitter:
    """Fits SMPL to the SMPL-X bodies of a sequence, chunk by chunk, warm-started.

    Args:
        smplx: the :class:`~trumans_vision.body.BodyModel` (smplx) the bodies are posed with.
        smpl: the SMPL :class:`~trumans_vision.body.BodyModel` to fit (same gender, as the release's).
        correspondence: a SMPL-X -> SMPL :class:`~trumans_vision.contact.transfer.VertexTransfer`
            (default :func:`smplx_to_smpl`, with ``model_path``).
        iterations, vertex_step: see :func:`fit_pose`.

    Call it with consecutive chunks of a sequence (``params_x``: SMPL-X blocks (B, n), world frame;
    ``vertices_x``: their posed vertices (B, 10475, 3), computed if not given); each chunk starts from
    the copy plus the last fitted frame's correction. :meth:`reset` forgets it (a new sequence).
    Rest shapes are cached per distinct SMPL-X ``betas`` row.
    """

    def __init__(self, smplx, smpl, correspondence=None, *, model_path: str | Path | None = None,
                 iterations: int = 10, vertex_step: int = 8):
        if smplx.model_type != "smplx" or smpl.model_type != "smpl":
            raise UsageError(f"SmplFitter: expected an smplx and an smpl BodyModel, got {smplx.model_type!r} "
                             f"and {smpl.model_type!r}")
        if smpl.device != smplx.device:
            raise UsageError(f"SmplFitter: the two body models are on {smplx.device} and {smpl.device}")
        self.smplx, self.smpl = smplx, smpl
        self.transfer = correspondence if correspondence is not None else smplx_to_smpl(smplx, smpl, model_path)
        self.iterations, self.vertex_step = int(iterations), int(vertex_step)
        self._shapes: dict[bytes, tuple[torch.Tensor, torch.Tensor]] = {}
        self.reset()

    @property
    def device(self) -> torch.device:
        return self.smpl.device

    def reset(self) -> None:
        """Forget the warm start (the next chunk starts from the copy alone)."""
        self._correction: dict[str, torch.Tensor] | None = None

    def shape(self, betas_x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """SMPL betas (B, 10) and rest offsets (B, 3) for SMPL-X ``betas_x`` (B, n) (cached per row)."""
        betas_x = torch.as_tensor(betas_x, dtype=torch.float32).to(self.device)
        keys = [r.cpu().numpy().tobytes() for r in betas_x]
        new = [k for k in dict.fromkeys(keys) if k not in self._shapes]
        if new:
            rows = torch.stack([betas_x[keys.index(k)] for k in new])
            with torch.no_grad():
                rest = self.transfer.vertices(_rest_vertices(self.smplx, rows))
            b, o = rest_shape(self.smpl, rest)
            self._shapes.update({k: (b[j], o[j]) for j, k in enumerate(new)})
        b = torch.stack([self._shapes[k][0] for k in keys])
        o = torch.stack([self._shapes[k][1] for k in keys])
        return b, o

    def __call__(self, params_x: dict, vertices_x: torch.Tensor | None = None) -> SmplFit:
        dev = self.device
        p = {k: torch.as_tensor(np.asarray(v) if not torch.is_tensor(v) else v, dtype=torch.float32).to(dev)
             for k, v in params_x.items() if k not in ("gender", "body_model")}
        n = len(p["global_orient"])
        betas_x = p.get("betas", torch.zeros(n, self.smplx.num_betas, device=dev))
        if vertices_x is None:
            with torch.no_grad():
                vertices_x = self.smplx(p).vertices
        check_shape("vertices_x", vertices_x, (n, 10475, 3))
        with torch.no_grad():
            targets = self.transfer.vertices(vertices_x.to(dev, torch.float32))
            betas, offset = self.shape(betas_x[:, : self.smplx.num_betas])
            j0s = self.smpl.rest_joints(betas)[:, 0]
            j0x = self.smplx.rest_joints(betas_x[:, : self.smplx.num_betas])[:, 0]
            copy = copy_pose(p)
            transl_x = p.get("transl", torch.zeros(n, 3, device=dev))
            copy["transl"] = _pelvis_aligned_transl(copy["global_orient"], transl_x, j0x, j0s, offset)
            init = {k: v + self._correction[k] if self._correction is not None else v for k, v in copy.items()}
        fitted = fit_pose(self.smpl, targets, betas, init, iterations=self.iterations, vertex_step=self.vertex_step)
        with torch.no_grad():
            params = {"betas": betas, **fitted}
            verts = self.smpl(params).vertices
            mean_mm, max_mm = fit_residual(verts, targets)
        self._correction = {k: (fitted[k][-1] - copy[k][-1])[None] for k in fitted}
        return SmplFit(params=params, vertices=verts, mean_mm=mean_mm, max_mm=max_mm, pelvis_rest=j0s)
