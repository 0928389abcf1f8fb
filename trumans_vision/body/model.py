"""``BodyModel``: batched SMPL-X / SMPL posing over the ``smplx`` package, on licensed files or mannequins.

Model files are looked up in this order: the explicit ``model_path``, then
``$TRUMANS_VISION_BODY_MODELS``, then the project's generated mannequins (announced once per
process with a :class:`MannequinWarning`). ``model_path`` / the variable may name a model file, a
folder holding it, or a folder with ``smplx/`` and ``smpl/`` subfolders (the ``smplx.create`` layout).

Example::

    bm = BodyModel("smplx")                       # mannequins unless licensed files are configured
    out = bm({"body_pose": torch.zeros(2, 63)})   # missing blocks are zero
    out.vertices.shape, out.joints.shape          # (2, 10475, 3), (2, 55, 3)
"""

from __future__ import annotations

import contextlib
import io
import os
import warnings
import weakref
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from .._checks import UsageError, check_choice, check_shape
from ..warning_format import TrumansVisionWarning
from .mannequin import COUNTS, mannequin_dir, model_filename

__all__ = ["BodyModel", "BodyOutput", "MannequinWarning", "resolve_model_file", "ENV_VAR", "mark_shared"]

ENV_VAR = "TRUMANS_VISION_BODY_MODELS"
_ANNOUNCED = False
_ANNOUNCED_ENV = "TRUMANS_VISION_MANNEQUIN_NOTICE_SHOWN"  # set once the notice was shown (children inherit)
_SHARED: weakref.WeakSet = weakref.WeakSet()  # models handed out by body.shared: read-only


class MannequinWarning(TrumansVisionWarning):
    """Results are computed on the generated mannequin body models, not the licensed SMPL/SMPL-X."""


@dataclass
class BodyOutput:
    """Posed body. ``vertices`` (B, V, 3) and ``joints`` (B, J, 3) float32 metres, in the frame of the
    parameters (``global_orient``/``transl``); J = 55 (smplx) / 24 (smpl) kinematic joints."""

    vertices: torch.Tensor
    joints: torch.Tensor


def _candidates(root: Path, model_type: str, gender: str) -> list[Path]:
    names = [model_filename(model_type, gender)]
    if model_type == "smplx":
        names.append(f"SMPLX_{gender.upper()}.pkl")
    else:
        names.append(f"basicModel_{'neutral' if gender == 'neutral' else gender[0]}_lbs_10_207_0_v1.0.0.pkl")
    out = []
    for sub in (root / model_type, root):
        out += [sub / n for n in names]
    return out


def resolve_model_file(model_type: str, gender: str = "neutral", model_path: str | Path | None = None
                       ) -> tuple[Path, str]:
    """The model file to load and where it came from (``"model_path"``, ``"env"`` or ``"mannequin"``).

    Raises FileNotFoundError (one line, naming what was looked for) when an explicit path or the
    environment variable is set but holds no usable file.
    """
    check_choice("model_type", model_type, ("smplx", "smpl"))
    check_choice("gender", gender, ("neutral", "male", "female"))
    for source, value in (("model_path", model_path), ("env", os.environ.get(ENV_VAR) or None)):
        if value is None:
            continue
        p = Path(value).expanduser()
        label = "model_path" if source == "model_path" else f"${ENV_VAR}"
        if p.is_file():
            return p, source
        if p.is_dir():
            for c in _candidates(p, model_type, gender):
                if c.is_file():
                    return c, source
            raise FileNotFoundError(f"{label}={p}: no {model_filename(model_type, gender)} in it or in "
                                    f"{p / model_type}")
        raise FileNotFoundError(f"{label}={p}: no such file or folder")
    d = mannequin_dir()
    return d / model_type / model_filename(model_type, gender), "mannequin"


def _is_mannequin_file(path: Path) -> bool:
    if path.suffix == ".npz":
        with np.load(path) as z:
            return "mannequin_version" in z.files
    from ..io import safe_load_pickle

    try:
        data = safe_load_pickle(path, encoding="latin1")
    except Exception:  # licensed SMPL pickles hold chumpy objects: not ours
        return False
    return isinstance(data, dict) and "mannequin_version" in data


def _announce(path: Path) -> None:
    """The mannequin notice, once per process tree: a process that announced marks the environment,
    which spawned children (DataLoader workers, torchrun ranks) inherit; forked ones inherit the flag."""
    global _ANNOUNCED
    if not _ANNOUNCED and os.environ.get(_ANNOUNCED_ENV) != "1":
        _ANNOUNCED = True
        os.environ[_ANNOUNCED_ENV] = "1"
        warnings.warn(f"trumans_vision: no licensed SMPL-X/SMPL files configured (model_path or ${ENV_VAR}); "
                      f"using the generated mannequin body models in {path.parent.parent}: results are on "
                      "mannequins, not on the licensed models", MannequinWarning, stacklevel=3)


_BLOCKS = {
    "smplx": {"betas": None, "global_orient": 3, "body_pose": 63, "left_hand_pose": 45, "right_hand_pose": 45,
              "jaw_pose": 3, "leye_pose": 3, "reye_pose": 3, "expression": None, "transl": 3},
    "smpl": {"betas": None, "global_orient": 3, "body_pose": 69, "transl": 3},
}


class BodyModel(torch.nn.Module):
    """SMPL-X or SMPL with a batched, checked forward pass (see the module docstring).

    Args:
        model_type: ``"smplx"`` (10475 vertices, 55 joints) or ``"smpl"`` (6890, 24).
        gender: ``"neutral"``, ``"male"`` or ``"female"``.
        model_path: a model file or folder (beats ``$TRUMANS_VISION_BODY_MODELS``, which beats mannequins).
        device: where buffers live and outputs are computed.
        flat_hand_mean: SMPL-X hand poses are relative to the flat hand (True) or to the file's mean.
        num_betas: shape coefficients expected in ``params["betas"]`` (mannequins have 10).

    Code that only poses takes the process's shared copy, :func:`trumans_vision.body.shared_body_model`,
    which is read-only (moving, casting or ``requires_grad_(True)`` raise UsageError); build one here to
    own it.
    """

    def __init__(self, model_type: str = "smplx", gender: str = "neutral", model_path: str | Path | None = None,
                 device: str | torch.device = "cpu", flat_hand_mean: bool = True, num_betas: int = 10):
        super().__init__()
        import smplx

        path, source = resolve_model_file(model_type, gender, model_path)
        self.model_type = model_type
        self.gender = gender
        self.flat_hand_mean = bool(flat_hand_mean) if model_type == "smplx" else True
        self.model_file = path
        self.source = source
        self.is_mannequin = source == "mannequin" or _is_mannequin_file(path)
        if source == "mannequin":
            _announce(path)
        ext = "npz" if path.suffix == ".npz" else "pkl"
        with contextlib.redirect_stdout(io.StringIO()):  # smplx prints a warning for 10-component files
            if model_type == "smplx":
                self.smplx = smplx.SMPLX(str(path), ext=ext, gender=gender, use_pca=False,
                                         flat_hand_mean=flat_hand_mean, num_betas=num_betas,
                                         num_expression_coeffs=10)
            else:
                self.smplx = smplx.SMPL(str(path), gender=gender, num_betas=num_betas)
        self.smplx.requires_grad_(False)
        self.num_betas = int(self.smplx.num_betas)
        self.num_expression = int(self.smplx.num_expression_coeffs) if model_type == "smplx" else 0
        self.num_vertices = int(self.smplx.v_template.shape[0])
        self.num_joints = COUNTS[model_type][2]
        self.register_buffer("faces", self.smplx.faces_tensor.clone(), persistent=False)
        parents = self.smplx.parents.clone()
        self.register_buffer("parents", parents[: self.num_joints], persistent=False)
        self.to(device)

    @property
    def device(self) -> torch.device:
        return self.smplx.v_template.device

    def _refuse_if_shared(self, what: str) -> None:
        if self in _SHARED:
            raise UsageError(f"{what}: this {self.model_type} {self.gender} BodyModel is shared by the whole "
                             "process (trumans_vision.body.shared_body_model) and read-only; ask "
                             "shared_body_model(..., device=...) or build BodyModel(...) / copy.deepcopy it")

    def _apply(self, fn, *args, **kwargs):  # .to(), .cuda(), .double(), ... all end here
        self._refuse_if_shared("moving or casting")
        return super()._apply(fn, *args, **kwargs)

    def requires_grad_(self, requires_grad: bool = True):
        if requires_grad:
            self._refuse_if_shared("requires_grad_(True)")
        return super().requires_grad_(requires_grad)

    def _widths(self) -> dict[str, int]:
        w = dict(_BLOCKS[self.model_type])
        w["betas"] = self.num_betas
        if "expression" in w:
            w["expression"] = self.num_expression
        return w

    def _prepare(self, params: dict) -> tuple[dict[str, torch.Tensor], int]:
        if not isinstance(params, dict):
            raise TypeError(f"params: expected a dict of (B, n) tensors, got {type(params).__name__}")
        widths = self._widths()
        tensors = {}
        for k, v in params.items():
            if k == "body_model":
                if v != self.model_type:
                    raise UsageError(f"params['body_model']: expected {self.model_type!r}, got {v!r}")
                continue
            if k == "gender" or isinstance(v, str):
                continue
            if k not in widths:
                raise UsageError(f"params: unknown key {k!r} for {self.model_type}; valid: {', '.join(widths)}")
            if not torch.is_tensor(v):
                v = torch.as_tensor(np.asarray(v))
            if not (v.is_floating_point()):
                raise TypeError(f"{k}: expected a float tensor, got {str(v.dtype).replace('torch.', '')}")
            tensors[k] = v
        for k, v in tensors.items():
            check_shape(k, v, ("B", widths[k]))
        batch = max((int(v.shape[0]) for v in tensors.values()), default=1)
        out = {}
        for k, n in widths.items():
            if k in tensors:
                v = tensors[k]
                if v.shape[0] not in (1, batch):  # (1, n) blocks broadcast over the batch
                    raise UsageError(f"{k}: expected shape ({batch}, {n}) or (1, {n}), got {tuple(v.shape)}")
                out[k] = v.to(device=self.device, dtype=torch.float32).expand(batch, n)
            else:
                out[k] = torch.zeros(batch, n, device=self.device, dtype=torch.float32)
        return out, batch

    def forward(self, params: dict | None = None) -> BodyOutput:
        """Pose a batch. ``params``: dict of (B, n) float tensors named as smplx's arguments
        (``betas, global_orient, body_pose, transl`` and for smplx ``left_hand_pose, right_hand_pose,
        jaw_pose, leye_pose, reye_pose, expression``; hand poses are 45 axis-angle values); missing
        blocks are zero; a (1, n) block (e.g. one ``betas`` for a sequence) is broadcast over the batch.
        Returns :class:`BodyOutput` on ``self.device``."""
        p, _ = self._prepare(params or {})
        out = self.smplx(**p, return_verts=True)
        return BodyOutput(vertices=out.vertices, joints=out.joints[:, : self.num_joints])

    def joints_and_vertices(self, params: dict | None, vertex_ids) -> tuple[torch.Tensor, torch.Tensor]:
        """Posed kinematic joints (B, J, 3) and only the vertices ``vertex_ids`` (B, K, 3), metres: the
        numbers :meth:`forward` gives (smplx's blend shapes and skinning, restricted to those vertices),
        without posing all V vertices (a few 2D keypoints per sample cost a fraction of a full pose)."""
        from smplx.lbs import batch_rigid_transform, batch_rodrigues, blend_shapes, vertices2joints

        p, batch = self._prepare(params or {})
        m = self.smplx
        ids = torch.as_tensor(np.asarray(vertex_ids, np.int64), device=self.device)
        if self.model_type == "smplx":
            full = torch.cat([p["global_orient"], p["body_pose"], p["jaw_pose"], p["leye_pose"], p["reye_pose"],
                              p["left_hand_pose"], p["right_hand_pose"]], 1) + m.pose_mean
            shape, dirs = torch.cat([p["betas"], p["expression"]], -1), torch.cat([m.shapedirs, m.expr_dirs], -1)
        else:
            full = torch.cat([p["global_orient"], p["body_pose"]], 1)
            shape, dirs = p["betas"], m.shapedirs
        v_shaped = m.v_template + blend_shapes(shape, dirs)
        joints = vertices2joints(m.J_regressor, v_shaped)
        rot = batch_rodrigues(full.reshape(-1, 3)).reshape(batch, -1, 3, 3)
        feature = (rot[:, 1:] - torch.eye(3, dtype=rot.dtype, device=rot.device)).reshape(batch, -1)
        cols = (ids[:, None] * 3 + torch.arange(3, device=self.device)).reshape(-1)
        v_posed = v_shaped[:, ids] + (feature @ m.posedirs[:, cols]).reshape(batch, -1, 3)
        posed_joints, A = batch_rigid_transform(rot, joints, m.parents, dtype=rot.dtype)
        T = (m.lbs_weights[ids] @ A.reshape(batch, -1, 16)).reshape(batch, -1, 4, 4)
        verts = (T[..., :3, :3] @ v_posed[..., None])[..., 0] + T[..., :3, 3]
        t = p["transl"][:, None]
        return posed_joints[:, : self.num_joints] + t, verts + t

    def rest_joints(self, betas: torch.Tensor | None = None) -> torch.Tensor:
        """Rest-pose joints (B, J, 3) float32 metres for ``betas`` (B, num_betas) (None: one zero-shape body)."""
        p, batch = self._prepare({} if betas is None else {"betas": betas})
        m = self.smplx
        v = m.v_template[None] + torch.einsum("bl,vcl->bvc", p["betas"], m.shapedirs)
        return torch.einsum("jv,bvc->bjc", m.J_regressor, v)[:, : self.num_joints]

    def extra_repr(self) -> str:
        kind = "mannequin" if self.is_mannequin else "licensed"
        return (f"{self.model_type} {self.gender} ({kind}, {self.model_file}), V={self.num_vertices}, "
                f"J={self.num_joints}, betas={self.num_betas}")


def mark_shared(model: BodyModel) -> BodyModel:
    """Mark ``model`` as handed out to several callers: moving, casting or ``requires_grad_(True)`` on it
    then raise UsageError (copies made with ``copy.deepcopy`` are not marked). Returns ``model``."""
    _SHARED.add(model)
    return model


def _template(path: Path, model_type: str) -> np.ndarray:
    """Rest template (V, 3) float64 of a model file (loaded through smplx, so licensed pickles work)."""
    from .shared import shared_body_model

    bm = shared_body_model(model_type, model_path=str(path))
    return bm.smplx.v_template.cpu().numpy().astype(np.float64)
