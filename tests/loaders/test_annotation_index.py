"""The peers' annotation index: built once into $TRUMANS_VISION_CACHE (never into the dataset folder),
rebuilt when a source file changes, equal to the per-sample computation it replaced, and a sample that
poses no body."""

import os
import sys
import warnings

import numpy as np
import pytest
import torch

from tests.fixtures.peers import write_damon, write_pw3d, write_rich

torch.set_num_threads(1)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """An empty cache folder holding only a link to the mannequins already generated."""
    from trumans_vision.body import mannequin_dir

    mq = mannequin_dir()
    c = tmp_path / "cache"
    c.mkdir()
    (c / mq.name).symlink_to(mq)
    monkeypatch.setenv("TRUMANS_VISION_CACHE", str(c))
    return c


def _tree(root):
    return sorted((str(p.relative_to(root)), p.stat().st_mtime_ns) for p in root.rglob("*"))


def _entries(cache, name):
    return sorted((cache / "annotations").glob(f"{name}-*"))


def _smplx_calls(fn):
    """Calls of smplx's posing kernels (lbs, vertices2joints, batch_rigid_transform) while ``fn`` runs."""
    import smplx.lbs

    watched = {f.__code__ for f in (smplx.lbs.lbs, smplx.lbs.vertices2joints, smplx.lbs.batch_rigid_transform)}
    seen = []

    def prof(frame, event, arg):
        if event == "call" and frame.f_code in watched:
            seen.append(frame.f_code.co_name)

    sys.setprofile(prof)
    try:
        fn()
    finally:
        sys.setprofile(None)
    return seen


def _vertex_box(kind, gender, sample):
    """The box the loaders computed per sample before the index: pose this sample's camera-frame body
    alone (batch of one, smplx directly), project with its K, clip to the image (bbox_from_points)."""
    import smplx

    from trumans_vision.body import resolve_model_file
    from trumans_vision.loaders._peer_common import bbox_from_points, project_np

    path, _ = resolve_model_file(kind, gender)
    m = smplx.create(str(path), model_type=kind, gender=gender, ext=path.suffix[1:], use_pca=False,
                     flat_hand_mean=True, num_betas=10)
    b = {k: v.reshape(1, -1).float() for k, v in sample["body"].items() if isinstance(v, torch.Tensor)}
    with torch.no_grad():
        v = m(**b).vertices[0].double().numpy()
    return bbox_from_points(project_np(v, sample["K"].double().numpy()), tuple(sample["image"].shape[1:]))


def test_built_once_in_the_cache_not_in_a_read_only_dataset(tmp_path, cache):
    from tests.fixtures.readonly import read_only_dir
    from trumans_vision.loaders import PW3D

    root = tmp_path / "3dpw"
    write_pw3d(root, "test")
    before = _tree(root)
    with read_only_dir(root):
        ds = PW3D(root, "test")
        s0 = ds[0]
        (entry,) = _entries(cache, "3dpw")
        stamp = (entry / "meta.json").stat().st_mtime_ns
        again = PW3D(root, "test")  # reads the index: nothing rebuilt
        assert _entries(cache, "3dpw") == [entry] and (entry / "meta.json").stat().st_mtime_ns == stamp
        assert torch.equal(again[0]["body"]["transl"], s0["body"]["transl"])
    assert _tree(root) == before  # the dataset folder is untouched
    # another topology is another index
    PW3D(root, "test", body_model="smplx")
    assert len(_entries(cache, "3dpw")) == 2


def test_a_changed_source_file_rebuilds_the_index(tmp_path, cache):
    from trumans_vision.loaders import PW3D

    root = tmp_path / "3dpw"
    write_pw3d(root, "test", seed=0)
    ds = PW3D(root, "test")
    (old,) = _entries(cache, "3dpw")
    t_old = ds[0]["body"]["transl"]
    truth = write_pw3d(root, "test", seed=7)  # same files, new content (size / mtime change)
    ds2 = PW3D(root, "test")
    (new,) = _entries(cache, "3dpw")
    assert new != old and not old.exists()  # the stale index of the same dataset and settings is removed
    s = ds2[0]
    assert not torch.allclose(s["body"]["transl"], t_old)
    # the rebuilt labels are the new file's: the pelvis projects onto the new truth's pelvis pixel
    import smplx

    from trumans_vision.body import resolve_model_file

    a = truth[s["meta"]["sequence"]]["actors"][0]
    path, _ = resolve_model_file("smpl", a["gender"])
    m = smplx.create(str(path), model_type="smpl", gender=a["gender"], ext=path.suffix[1:])
    with torch.no_grad():
        j = m(**{k: v.reshape(1, -1).float() for k, v in s["body"].items() if isinstance(v, torch.Tensor)}).joints[0, 0]
    uv = (s["K"].double() @ j.double())[:2] / j[2]
    assert torch.allclose(uv, torch.tensor(a["pelvis_cv"][s["meta"]["frame"]] + 0.5), atol=5e-3)


def test_stored_boxes_equal_the_per_sample_computation_and_no_body_is_posed(tmp_path, cache):
    from trumans_vision.loaders import DAMON, PW3D, RICH

    write_pw3d(tmp_path / "3dpw", "test")
    write_rich(tmp_path / "rich", "train")
    write_damon(tmp_path / "damon")
    sets = [(PW3D(tmp_path / "3dpw", "test"), "smpl"), (RICH(tmp_path / "rich", "train"), "smplx"),
            (DAMON(tmp_path / "damon", "train"), "smpl")]
    for ds, kind in sets:
        checked = 0
        for i in range(len(ds)):
            calls = _smplx_calls(lambda i=i, ds=ds: ds[i])
            assert calls == [], (type(ds).__name__, calls)  # a sample reads rows; it poses nothing
            s = ds[i]
            if not bool(s["has_body"]):
                continue
            box = None

            def pose(s=s, kind=kind):
                nonlocal box
                box = _vertex_box(kind, s["body"]["gender"], s)
            assert "lbs" in _smplx_calls(pose)  # the watch sees posing where there is some
            assert np.abs(s["bbox"].numpy() - box).max() < 1e-3, (type(ds).__name__, i)
            checked += 1
        assert checked >= 3


def test_an_unwritable_cache_keeps_the_index_in_memory(tmp_path, monkeypatch):
    from tests.fixtures.readonly import read_only_dir
    from trumans_vision.body import mannequin_dir
    from trumans_vision.loaders import DAMON

    write_damon(tmp_path / "damon")
    ref = DAMON(tmp_path / "damon", "train")[1]
    mq = os.path.realpath(mannequin_dir())
    with read_only_dir(tmp_path / "ro") as ro:
        monkeypatch.setenv("TRUMANS_VISION_CACHE", str(ro))
        # the mannequins resolve through the model path; only the annotation cache is unwritable
        monkeypatch.setenv("TRUMANS_VISION_BODY_MODELS", mq)
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            ds = DAMON(tmp_path / "damon", "train")
        assert any("not writable" in str(x.message) and "in memory" in str(x.message) for x in w)
        s = ds[1]
    assert torch.equal(s["contact"], ref["contact"]) and torch.allclose(s["bbox"], ref["bbox"])
