"""The job does no work twice: the orbit cameras take the job's scene mesh (the scene OBJ is not parsed again
per segment), and a view whose missing files the video supplies (the follow view's RGB) is not rasterized.
Outputs are unchanged (tests/renderers/test_job_identity.py holds the bytes)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


@pytest.fixture(scope="module")
def body():
    from trumans_vision.body import BodyModel

    torch.set_num_threads(1)
    return BodyModel("smplx", gender="male")


def test_orbit_cameras_use_the_given_scene_mesh(trumans_synth, body, monkeypatch):
    from trumans_vision import cameras
    from trumans_vision.release import TrumansRelease

    rel = TrumansRelease(trumans_synth.root)
    seg = rel.segments[0]
    read = cameras.cameras_for_views(rel, seg, "orbit:3", body_model=body)
    mesh = rel.scene_mesh(seg.scene)

    def no_reading(*_):
        raise AssertionError("the scene mesh was read again")

    monkeypatch.setattr(TrumansRelease, "scene_mesh", no_reading)
    given = cameras.cameras_for_views(rel, seg, "orbit:3", body_model=body, scene_mesh=mesh)
    assert read.keys() == given.keys()
    for name in read:
        assert np.array_equal(read[name].world_to_cam, given[name].world_to_cam)
    with pytest.raises(AssertionError, match="read again"):
        cameras.cameras_for_views(rel, seg, "orbit:3", body_model=body)


def test_job_reads_each_scene_mesh_once(trumans_synth, body, tmp_path, monkeypatch):
    """Two segments of one scene: the scene OBJ is parsed once for the whole job (the job's scene cache),
    not again by the orbit rig of each segment."""
    import trumans_vision.io as io_pkg
    from trumans_vision.renderers import scene as scene_mod
    from trumans_vision.renderers.job import render_release

    scene = trumans_synth.segments[0]["scene"]
    segs = [s["name"] for s in trumans_synth.segments if s["scene"] == scene][:2]
    assert len(segs) == 2
    calls = []
    real = io_pkg.read_mesh

    def counting(path, *a, **k):
        calls.append(str(path))
        return real(path, *a, **k)

    monkeypatch.setattr(io_pkg, "read_mesh", counting)                     # the release reader's
    monkeypatch.setattr(scene_mod, "read_mesh", counting)                  # the job's scene cache
    render_release(trumans_synth.root, tmp_path / "out", segments=segs, views="ego,orbit:2", modalities=("depth",),
                   contact=False, every=40, scale=0.25, body_model=body, progress=False)
    scene_reads = [c for c in calls if "Scene_mesh" in c]
    assert len(scene_reads) == 1, scene_reads


def test_follow_view_with_only_video_rgb_is_not_rasterized(trumans_synth, body, tmp_path, monkeypatch):
    from trumans_vision.renderers import raster
    from trumans_vision.renderers.job import render_release

    calls = []
    real = raster.rasterize

    def counting(*a, **k):
        calls.append(tuple(a[3]) if len(a) > 3 else k.get("image_size"))
        return real(*a, **k)

    monkeypatch.setattr(raster, "rasterize", counting)
    seg = trumans_synth.segments[0]["name"]
    s = render_release(trumans_synth.root, tmp_path / "rgb", segments=[seg], views="follow,ego", modalities=("rgb",),
                       contact=False, every=20, scale=0.25, body_model=body, progress=False)
    assert s.frames == 2 and len(calls) == 2                                # the ego view of each frame only
    assert len(list((tmp_path / "rgb" / seg / "follow" / "rgb").glob("*.jpg"))) == 2
    calls.clear()
    render_release(trumans_synth.root, tmp_path / "depth", segments=[seg], views="follow,ego",
                   modalities=("rgb", "depth"), contact=False, every=20, scale=0.25, body_model=body, progress=False)
    assert len(calls) == 4                                                  # depth needs both views
