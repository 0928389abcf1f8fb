"""contact_support leaves out labelled vertices hidden behind a nearer observed surface.

A camera of the synthetic release is put behind a wall (outside the room of segment B, where the person
touches the table) and the render job renders it: the body is drawn in the labels' own front surface
test but the depth map holds only the wall. Such a clean frame must not be flagged on contact_support.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch

from trumans_vision.check import run as R
from trumans_vision.check import scores as S


def test_observed_nearer_by_more_than_the_tolerance_hides_a_vertex():
    K = np.array([[10.0, 0.0, 5.0], [0.0, 10.0, 5.0], [0.0, 0.0, 1.0]])
    depth = np.zeros((10, 10), np.float32)
    # vertex i projects to pixel (u, v) = (i, 5): x = (i + 0.5 - 5) / 10 * z
    z = 2.0
    v = np.array([[(i + 0.5 - 5) / 10 * z, 0.05 * z, z] for i in range(5)])
    depth[5, 0] = 1.5  # a wall 50 cm in front: hidden
    depth[5, 1] = z - 0.02  # 2 cm nearer (< 3 cm): the body's own surface, seen
    depth[5, 2] = z - 0.04  # 4 cm nearer: hidden
    depth[5, 3] = 2.5  # farther: seen
    # pixel (4, 5): no observed depth: not known to be hidden
    got = R._observed_nearer(v, K, depth, tol=S.OCCLUSION_TOL)
    np.testing.assert_array_equal(got, [True, False, True, False, False])
    body_depth = np.full((10, 10), z, np.float32)
    np.testing.assert_array_equal(R._seen(v, K, body_depth, depth), [False, True, False, True, True])
    np.testing.assert_array_equal(R._seen(v, K, body_depth, None), [True] * 5)  # no depth: body test only


@pytest.fixture(scope="module")
def behind_wall(trumans_synth, tmp_path_factory):
    from trumans_vision.cameras import DEFAULT_K, look_at
    from trumans_vision.loaders import TrumansFrames
    from trumans_vision.release import TrumansRelease
    from trumans_vision.renderers.job import render_release

    torch.set_num_threads(2)
    rel = TrumansRelease(trumans_synth.root)
    seg = rel.segments[1]  # segment B: the person touches the table, room x, z in [-2.5, 2.5]
    centre = np.asarray(rel.human_joints[seg.start:seg.stop, 0], np.float64).mean(0)
    eye = np.array([-3.2, 1.6, centre[2]])  # 0.6 m behind the x = -2.6 face of the wall slab
    tmp = tmp_path_factory.mktemp("behind_wall")
    np.savez(tmp / "behind.npz", K=DEFAULT_K, world_to_cam=look_at(eye, centre))
    out = tmp / "rendered"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        render_release(trumans_synth.root, out, views=f"file:{tmp / 'behind.npz'}", modalities=("rgb", "depth", "seg"),
                       every=36, segments=[seg.name], scale=0.5, progress=False)
    ds = TrumansFrames(out, views=("file_behind",))
    return [ds[i] for i in range(len(ds))]


def test_body_behind_a_wall_is_not_flagged_on_contact_support(behind_wall, tmp_path):
    from trumans_vision.check import run_check
    from trumans_vision.check.bodies import BodyCache, pose_body, render_depth

    samples = behind_wall
    assert [s["meta"]["frame"] for s in samples] == [0, 36]  # walking; both hands on the table
    cache = BodyCache()
    checked = []
    for s in samples:
        # the scene: the wall hides the whole body, and no human pixel is left
        human_ids, _ = R._human_ids(s["meta"]["instances"])
        assert human_ids and not np.isin(s["segmentation"].numpy(), human_ids).any()
        depth = s["depth"].numpy()[0]
        assert (depth > 0).all()
        posed = pose_body(s["body"], cache)
        K = s["K"].numpy().astype(np.float64)
        body_depth, _ = render_depth(posed.vertices, posed.faces, K, depth.shape)
        assert (body_depth > 0).sum() > 200  # the body projects into the image
        on_body = body_depth > 0
        assert (depth[on_body] < body_depth[on_body] - 0.3).all()  # the wall is at least 30 cm nearer
        v = posed.vertices.astype(np.float64)
        lab = s["contact"].numpy() > 0.5
        # the body's own front-surface test alone would check these labelled vertices ...
        checked.append(int((lab & R._visible(v, K, body_depth)).sum()))
        # ... but every one of them is behind the wall
        assert (lab & R._seen(v, K, body_depth, depth)).sum() == 0
    assert checked[1] >= S.CONTACT_MIN_SEEN, checked  # at the table: enough to be scored (and flagged) before
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        report = run_check(samples, tmp_path / "report", progress=False, write=False)
    for f in report.frames:
        assert f.scores["contact_support"] is None and f.raw["contact_support"] == 0, f.scores
        assert "contact_support" not in f.flagged
