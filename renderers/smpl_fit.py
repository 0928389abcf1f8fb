"""The render job's SMPL fit (``render --smpl-fit``, ``migrate --smpl-fit``): per segment, SMPL fitted to
every rendered frame's SMPL-X mesh (:mod:`trumans_vision.body.fit`), and SMPL contact computed from the
fitted mesh with the same signed-distance rule, clamp and threshold as SMPL-X's.

The rows go into the segment's arrays (:func:`trumans_vision.io.segment_arrays.write_segment_arrays`,
``smpl.*.npy``); the manifest header records the SMPL model and the correspondence (``smpl_fit``), so a
resume with another SMPL file refuses. The job and ``migrate`` run the same code on the same chunks
(``body_chunk`` frames, warm-started in order), so both write the same rows.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

__all__ = ["smpl_model_for", "smpl_fitter_for", "smpl_record", "SegmentSmplFit"]


def smpl_model_for(body_model, device="cpu"):
    """The SMPL :class:`~trumans_vision.body.BodyModel` that goes with the job's SMPL-X ``body_model``: same
    gender, from the folder of its file (``<dir>/smpl/SMPL_<GENDER>.pkl`` beside ``<dir>/smplx/``, or the same
    folder; :func:`~trumans_vision.body.fit.smpl_folder_beside`), on ``device``: the process's shared,
    read-only model (the fit only poses it). A folder without an SMPL file is a one-line FileNotFoundError."""
    from trumans_vision.body import shared_body_model
    from trumans_vision.body.fit import smpl_folder_beside

    return shared_body_model("smpl", body_model.gender, smpl_folder_beside(body_model.model_file), device)


def smpl_fitter_for(pose_model, device="cpu"):
    """A :class:`~trumans_vision.body.fit.SmplFitter` for SMPL-X bodies posed by ``pose_model`` (on ``device``)."""
    from trumans_vision.body.fit import SmplFitter, smplx_to_smpl

    smpl = smpl_model_for(pose_model, device)
    return SmplFitter(pose_model, smpl, smplx_to_smpl(pose_model, smpl))


def smpl_record(fitter, chunk: int) -> dict:
    """The manifest header's ``smpl_fit`` record: the SMPL model (:func:`~trumans_vision.body.provenance.model_record`),
    where the correspondence came from, and the fit's settings (``chunk``: frames fitted together, the
    job's ``body_chunk``; the warm start runs from chunk to chunk, so it changes the rows)."""
    from trumans_vision.body.fit import REGISTRATION_VERSION
    from trumans_vision.body.provenance import file_sha256, model_record

    origin = str(fitter.transfer.origin)
    if origin.startswith("registered"):
        corr = {"kind": "registered templates", "version": REGISTRATION_VERSION}
    else:
        corr = {"kind": "file", "file": Path(origin).name, "sha256": file_sha256(origin)}
    return {**model_record(fitter.smpl), "correspondence": corr,
            "fit": {"iterations": fitter.iterations, "vertex_step": fitter.vertex_step, "chunk": int(chunk)}}


class SegmentSmplFit:
    """Collects one segment's fitted SMPL rows, chunk by chunk.

    Args:
        fitter: the run's :class:`~trumans_vision.body.fit.SmplFitter` (its warm start is reset here).
        num_frames: T, the segment's rendered frames.
        contact: also keep SMPL signed distances (``add`` then needs ``signed``).
    """

    def __init__(self, fitter, num_frames: int, contact: bool):
        fitter.reset()
        self.fitter, self.contact = fitter, bool(contact)
        T = int(num_frames)
        self.body = {"betas": np.zeros((T, 10), np.float32), "global_orient": np.zeros((T, 3), np.float32),
                     "body_pose": np.zeros((T, 69), np.float32), "transl": np.zeros((T, 3), np.float32)}
        self.pelvis = np.zeros((T, 3), np.float64)
        self.fit_mm = np.zeros((T, 2), np.float32)
        self.signed = np.zeros((T, 6890), np.float16) if self.contact else None

    def add(self, start: int, params: dict, vertices_x: torch.Tensor,
            signed: Callable[[int, torch.Tensor], np.ndarray] | None = None) -> torch.Tensor:
        """Fit frames ``start:start + B`` (``params``: SMPL-X blocks (B, n) numpy or tensors, world frame;
        ``vertices_x``: their posed vertices (B, 10475, 3)); ``signed(k, vertices)`` gives frame ``k``'s
        clamped signed distances (6890,) m of the fitted SMPL vertices. Returns those vertices (B, 6890, 3)."""
        out = self.fitter(params, vertices_x)
        sl = slice(start, start + len(vertices_x))
        for k, v in out.params.items():
            self.body[k][sl] = v.detach().cpu().numpy()
        self.pelvis[sl] = out.pelvis_rest.detach().cpu().double().numpy()
        self.fit_mm[sl] = torch.stack([out.mean_mm, out.max_mm], 1).cpu().numpy()
        if self.contact:
            for j in range(len(out.vertices)):
                self.signed[start + j] = signed(start + j, out.vertices[j])
        return out.vertices

    def rows(self, gender: str) -> dict:
        """The ``smpl`` argument of :func:`~trumans_vision.io.segment_arrays.write_segment_arrays` (labels are
        added from ``signed`` by the writer's caller)."""
        rows = {"body": self.body, "pelvis_rest": self.pelvis, "fit_mm": self.fit_mm, "gender": gender,
                "correspondence": str(self.fitter.transfer.origin)}
        if self.contact:
            rows["signed"] = self.signed
        return rows
