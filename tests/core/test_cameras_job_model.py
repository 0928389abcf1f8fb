"""The job's cameras use the job's body model: the follow camera is recovered about its rest pelvis."""

import numpy as np

from tests.fixtures.models import write_other_smplx


def test_follow_camera_is_recovered_about_the_given_models_pelvis(trumans_synth, tmp_path):
    from trumans_vision.body import BodyModel, rest_pelvis
    from trumans_vision.cameras import cameras_for_views, follow_cameras
    from trumans_vision.release import TrumansRelease

    rel = TrumansRelease(trumans_synth.root)
    seg = rel.segments[0].name
    other = BodyModel("smplx", gender="male", model_path=write_other_smplx(tmp_path))
    j0 = other.rest_joints()[0, 0].numpy().astype(np.float64)
    assert np.abs(j0 - rest_pelvis("smplx", "male")).max() > 0.02
    got = cameras_for_views(rel, seg, "follow", body_model=other)["follow"].world_to_cam
    np.testing.assert_allclose(got, follow_cameras(rel, seg, pelvis_rest=j0).world_to_cam, atol=1e-9)
    default = cameras_for_views(rel, seg, "follow")["follow"].world_to_cam
    np.testing.assert_allclose(default, follow_cameras(rel, seg).world_to_cam, atol=1e-12)
    assert np.abs(got - default).max() > 1e-3
