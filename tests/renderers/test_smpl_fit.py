"""The render job's SMPL fit (renderers/smpl_fit.py, ``render --smpl-fit``, ``migrate --smpl-fit``) on the
test-only SMPL whose shape space differs from the SMPL-X mannequin's (tests/fixtures/models.py).

References: the stored rows posed again with the SMPL model file (the residual recomputed from the
parameters alone), the SMPL-X rows posed and carried over by the correspondence, SMPL-X contact carried
over by the same correspondence, and the scene's signed distances of the fitted mesh."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch

from trumans_vision._checks import UsageError
from trumans_vision.body import BodyModel, convert_body
from trumans_vision.body.fit import smplx_to_smpl
from trumans_vision.body.provenance import file_sha256
from trumans_vision.contact.transfer import transfer_labels
from trumans_vision.io.segment_arrays import SegmentArrays

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def _segments(root):
    return sorted(json.loads((root / "manifest.json").read_text())["segments"])


def _smplx_rows(arrays):
    rows = arrays.array("body").read()
    return {k: torch.from_numpy(rows[:, a:b].copy()) for k, (a, b) in arrays.meta["body_blocks"].items()}


def _smpl_rows(arrays):
    rows = arrays.array("smpl.body").read()
    return {k: torch.from_numpy(rows[:, a:b].copy()) for k, (a, b) in arrays.meta["smpl"]["body_blocks"].items()}


@pytest.fixture(scope="module")
def models(other_smpl_models):
    bx = BodyModel("smplx", "male", model_path=other_smpl_models)
    bs = BodyModel("smpl", "male", model_path=other_smpl_models)
    return bx, bs, smplx_to_smpl(bx, bs)


def test_job_writes_fitted_smpl_within_bounds_where_the_copy_is_off(smpl_fit_render, models, other_smpl_models):
    bx, bs, transfer = models
    seen = 0
    for seg in _segments(smpl_fit_render):
        a = SegmentArrays(smpl_fit_render / seg)
        assert a.meta["smpl"]["body_blocks"] == {"betas": [0, 10], "body_pose": [10, 79],
                                                 "global_orient": [79, 82], "transl": [82, 85]}
        x, s = _smplx_rows(a), _smpl_rows(a)
        with torch.no_grad():
            target = transfer.vertices(bx(x).vertices)
            fitted = bs(s).vertices
        d = (fitted - target).norm(dim=-1) * 1000
        fit_mm = a.array("smpl.fit_mm").read()
        assert np.allclose(fit_mm[:, 0], d.mean(-1).numpy(), atol=0.01)      # the stored residual is the real one
        assert np.allclose(fit_mm[:, 1], d.amax(-1).numpy(), atol=0.01)
        assert float(d.mean()) < 5.0 and float(d.max()) < 20.0, (float(d.mean()), float(d.max()))
        j0 = bs.rest_joints(s["betas"])[:, 0].double().numpy()
        assert np.allclose(a.array("smpl.pelvis_rest").read(), j0, atol=1e-6)
        # today's copy of the same frames (betas copied between the two shape spaces) is centimetres off
        copies = [convert_body({k: v[i].numpy() for k, v in x.items()}, "smplx", "smpl", gender="male",
                               model_path=str(other_smpl_models)) for i in range(len(fitted))]
        with torch.no_grad():
            vc = bs({k: torch.as_tensor(np.stack([c[k] for c in copies]), dtype=torch.float32)
                     for k in copies[0]}).vertices
        assert float(((vc - target).norm(dim=-1) * 1000).mean()) > 3 * float(d.mean())
        seen += len(fitted)
    assert seen == 10


def test_smpl_contact_comes_from_the_fitted_mesh_and_agrees_with_smplx(smpl_fit_render, models, trumans_synth):
    """SMPL labels = (SMPL signed distances < threshold); the signed distances are the scene's of the fitted
    mesh; on >= 97 % of the vertices of every frame they agree with SMPL-X contact carried over by the
    correspondence, with contact present."""
    from trumans_vision.release import TrumansRelease
    from trumans_vision.renderers.scene import load_segment_scene

    bx, bs, transfer = models
    man = json.loads((smpl_fit_render / "manifest.json").read_text())
    thr, clamp = man["contact_threshold"], man["contact_clamp"]
    rel = TrumansRelease(trumans_synth.root)
    agree, touching = [], 0
    for seg in _segments(smpl_fit_render):
        a = SegmentArrays(smpl_fit_render / seg)
        assert a.meta["smpl"]["contact"] is True
        signed = a.array("smpl.contact.signed").read()
        labels = np.unpackbits(a.array("smpl.contact.labels").read(), axis=1, count=6890)
        assert labels.shape == signed.shape == (len(signed), 6890)
        assert np.array_equal(labels.astype(bool), signed.astype(np.float32) < thr)
        x_labels = np.unpackbits(a.array("contact.labels").read(), axis=1, count=10475).astype(np.float32)
        carried = transfer_labels(transfer.matrix, x_labels)
        agree += list((carried == labels).mean(1))
        touching += int((labels.sum(1) > 20).sum())
        frames = a.array("frames").read()
        sc = load_segment_scene(rel, next(g for g in rel.segments if g.name == seg), frames, bx.faces.numpy())
        k = int(np.argmax(labels.sum(1)))
        with torch.no_grad():
            v = bs({kk: vv[k:k + 1] for kk, vv in _smpl_rows(a).items()}).vertices[0].numpy()
        again = np.clip(sc.signed_distances(k, v, clamp=clamp), -clamp, clamp).astype(np.float16)
        assert np.abs(again.astype(np.float32) - signed[k].astype(np.float32)).max() < 2e-4
    assert min(agree) >= 0.97, agree
    assert touching >= 4


def test_manifest_records_the_smpl_model_and_a_resume_checks_it(smpl_fit_render, other_smpl_models, trumans_synth,
                                                                tmp_path):
    from tests.conftest import SMPL_FIT_RENDER
    from trumans_vision.renderers.job import render_release

    rec = json.loads((smpl_fit_render / "manifest.json").read_text())["smpl_fit"]
    assert rec["body_model"] == "smpl" and rec["gender"] == "male" and rec["mannequin"] is False
    assert rec["body_model_sha256"] == file_sha256(other_smpl_models / "smpl" / "SMPL_MALE.pkl")
    assert rec["correspondence"] == {"kind": "registered templates", "version": 1}
    assert rec["fit"] == {"iterations": 10, "vertex_step": 8, "chunk": 16}
    out = tmp_path / "copy"
    shutil.copytree(smpl_fit_render, out)
    segs = [s["name"] for s in trumans_synth.segments[:2]]
    s = render_release(trumans_synth.root, out, **SMPL_FIT_RENDER, model_path=other_smpl_models, smpl_fit=True,
                       segments=segs)
    assert s.rendered == [] and sorted(s.skipped) == sorted(segs)
    with pytest.raises(UsageError, match="smpl_fit"):     # the default mannequin SMPL: another SMPL model
        render_release(trumans_synth.root, out, **SMPL_FIT_RENDER, smpl_fit=True, segments=segs)
    with pytest.raises(UsageError, match="smpl_fit"):     # the fit off on a fitted output
        render_release(trumans_synth.root, out, **SMPL_FIT_RENDER, model_path=other_smpl_models, segments=segs)


def test_migrate_adds_the_rows_the_job_writes(smpl_fit_render, other_smpl_models, trumans_synth, tmp_path):
    from tests.conftest import SMPL_FIT_RENDER
    from trumans_vision.cli import main
    from trumans_vision.renderers.job import render_release

    out = tmp_path / "plain"
    segs = [s["name"] for s in trumans_synth.segments[:2]]
    render_release(trumans_synth.root, out, **SMPL_FIT_RENDER, model_path=other_smpl_models, segments=segs)
    assert "smpl_fit" not in json.loads((out / "manifest.json").read_text())
    assert main(["migrate", str(out), "--smpl-fit", "--model-path", str(other_smpl_models), "--quiet"]) == 0
    for seg in segs:
        for name in ("smpl.body", "smpl.pelvis_rest", "smpl.fit_mm", "smpl.contact.labels", "smpl.contact.signed"):
            got = (out / seg / "arrays" / f"{name}.npy").read_bytes()
            assert got == (smpl_fit_render / seg / "arrays" / f"{name}.npy").read_bytes(), (seg, name)
        assert SegmentArrays(out / seg).meta == SegmentArrays(smpl_fit_render / seg).meta
    a, b = (json.loads((p / "manifest.json").read_text()) for p in (out, smpl_fit_render))
    assert a["smpl_fit"] == b["smpl_fit"]
    # a re-run has nothing left to do; another model is refused in one line
    assert main(["migrate", str(out), "--smpl-fit", "--model-path", str(other_smpl_models), "--quiet"]) == 0
    assert main(["migrate", str(out), "--smpl-fit", "--quiet"]) == 2
