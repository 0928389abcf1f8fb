"""TrumansFrames(body_model="smpl") on a render with the SMPL fit (tests/conftest.py smpl_fit_render, on the
test-only SMPL of tests/fixtures/models.py): fitted bodies in the camera frame and their own contact; the
fit residual; the SMPL file checked; tar shards serve the same; without the fit a warning and the old
approximation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tests.fixtures.rendered import assert_same
from trumans_vision._checks import DataError
from trumans_vision.body import BodyModel
from trumans_vision.io.segment_arrays import SegmentArrays
from trumans_vision.loaders import TrumansFrames
from trumans_vision.sample import validate_sample

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


@pytest.fixture(scope="module")
def smpl_ds(smpl_fit_render, other_smpl_models):
    return TrumansFrames(smpl_fit_render, body_model="smpl", model_path=other_smpl_models, keypoints=False)


def test_samples_carry_the_fitted_body_in_the_camera_and_its_contact(smpl_ds, smpl_fit_render, other_smpl_models):
    bs = BodyModel("smpl", "male", model_path=other_smpl_models)
    assert len(smpl_ds) == 10
    for i in (0, 4, 9):
        s = smpl_ds[i]
        validate_sample(s)
        seg, view, t = smpl_ds.locate(i)
        a = SegmentArrays(smpl_fit_render / seg)
        world = {k: torch.from_numpy(v)[None] for k, v in a.smpl_body_row(t).items()}
        assert s["body"]["body_model"] == "smpl" and s["body"]["body_pose"].shape == (69,)
        assert torch.equal(s["body"]["betas"], world["betas"][0])            # the fitted shape, not SMPL-X's
        T = np.asarray(s["world_to_cam"], np.float64)
        with torch.no_grad():
            v_world = bs(world).vertices[0].double().numpy()
            v_cam = bs({k: torch.as_tensor(s["body"][k])[None] for k in ("betas", "global_orient", "body_pose",
                                                                           "transl")}).vertices[0].double().numpy()
        assert np.abs(v_world @ T[:3, :3].T + T[:3, 3] - v_cam).max() < 2e-4   # moved about SMPL's own pelvis
        want = np.unpackbits(a.row("smpl.contact.labels", t), count=6890).astype(np.float32)
        assert s["contact"].shape == (6890,) and np.array_equal(s["contact"].numpy(), want)
        assert np.allclose(smpl_ds.smpl_fit_residual(i), a.row("smpl.fit_mm", t))
    assert sum(float(smpl_ds[i]["contact"].sum()) for i in range(len(smpl_ds))) > 100


def test_rethreshold_uses_the_smpl_signed_distances(smpl_fit_render, other_smpl_models):
    ds = TrumansFrames(smpl_fit_render, body_model="smpl", model_path=other_smpl_models, keypoints=False,
                       contact_threshold=0.05)
    seg, _, t = ds.locate(9)
    signed = SegmentArrays(smpl_fit_render / seg).row("smpl.contact.signed", t).astype(np.float32)
    assert np.array_equal(ds[9]["contact"].numpy(), (signed < 0.05).astype(np.float32))


def test_another_smpl_file_is_refused(smpl_fit_render):
    with pytest.raises(DataError, match="SMPL bodies were fitted for the licensed smpl male"):
        TrumansFrames(smpl_fit_render, body_model="smpl")          # the default mannequin SMPL
    assert len(TrumansFrames(smpl_fit_render, body_model="smplx")) == 10   # SMPL-X is unaffected


def test_shards_serve_the_same_smpl_samples(smpl_ds, smpl_fit_render, other_smpl_models, tmp_path):
    from trumans_vision.loaders.trumans_shards import pack_rendered

    pack_rendered(smpl_fit_render, tmp_path / "shards", shard_size="1MB", progress=False)
    packed = TrumansFrames(tmp_path / "shards", body_model="smpl", model_path=other_smpl_models, keypoints=False)
    assert len(packed) == len(smpl_ds)
    for i in range(len(smpl_ds)):
        assert_same(smpl_ds[i], packed[i])
        assert np.array_equal(packed.smpl_fit_residual(i), smpl_ds.smpl_fit_residual(i))


def test_without_the_fit_smpl_samples_are_approximate_and_say_so(trumans_synth, tmp_path):
    from tests.fixtures.rendered import render_quarter

    out = render_quarter(trumans_synth, tmp_path / "plain", ("rgb",), 20, segments=1, views="follow")
    with pytest.warns(UserWarning, match="no fitted SMPL bodies"):
        ds = TrumansFrames(out, body_model="smpl", modalities=("rgb",), keypoints=False)
    s = ds[0]
    assert s["contact"].shape == (6890,) and s["body"]["body_pose"].shape == (69,)
    assert ds.smpl_fit_residual(0) is None
