"""``trumans-vision check`` over the peer datasets' official layouts (files written by tests.fixtures.peers)."""

from __future__ import annotations

import json
import warnings

import pytest


def _check(root, dataset, out, *extra):
    from trumans_vision.cli import main

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rc = main(["check", str(root), "--dataset", dataset, "--out", str(out), *extra])
    return rc, json.loads((out / "scores.json").read_text())


def test_check_3dpw_fits_intrinsics_from_keypoints(tmp_path):
    from tests.fixtures.peers import write_pw3d

    write_pw3d(tmp_path / "3dpw", "test")
    rc, data = _check(tmp_path / "3dpw", "3dpw", tmp_path / "out", "--split", "test")
    assert rc == 0 and data["num_frames"] >= 6
    with_kp = [f for f in data["frames"] if f["scores"].get("intrinsics_fit") is not None]
    assert with_kp, "frames with 2D keypoints get an intrinsics fit"
    for f in with_kp:  # the fixture's keypoints are exact projections under the file's K
        assert f["raw"]["intrinsics_fit"] == 1.0, f
    assert all("body" in f["pictures"] and "thumb" in f["pictures"] for f in data["frames"])
    assert (tmp_path / "out" / "index.html").read_text().count('class="frame-row"') == data["num_frames"]


@pytest.mark.parametrize("dataset", ["rich", "damon"])
def test_check_contact_datasets(tmp_path, dataset):
    from tests.fixtures import peers

    if dataset == "rich":
        peers.write_rich(tmp_path / dataset, "train")
    else:
        peers.write_damon(tmp_path / dataset)
    rc, data = _check(tmp_path / dataset, dataset, tmp_path / "out", "--split", "train", "--limit", "3")
    assert data["num_frames"] >= 2
    for f in data["frames"]:
        assert f["scores"]["schema"] == 1.0 and f["scores"]["finite"] == 1.0
        assert f["scores"].get("contact_coherence") is not None  # contact labels are checked
        assert "contact_image" in f["pictures"]
    assert rc == 0
