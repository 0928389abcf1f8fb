"""A render with ``--modalities depth,seg`` (issue 20): the follow view's image is the release video's frame,
so TrumansFrames, pack, check and export-coco serve it from the video when the release is at hand, and
otherwise stop with one line saying how to get the images. Through the CLI, where a user meets it."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch

from trumans_vision.cli import main

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def _render(release, out, modalities, segment, views="follow"):
    assert main(["render", str(release), str(out), "--segments", segment, "--views", views, "--modalities", modalities,
                 "--scale", "0.25", "--every", "20", "--no-contact", "--quiet"]) == 0
    return out


@pytest.fixture(scope="module")
def renders(trumans_synth, tmp_path_factory):
    torch.set_num_threads(1)
    base = tmp_path_factory.mktemp("labels_only")
    seg = trumans_synth.segments[0]["name"]
    return (_render(trumans_synth.root, base / "labels", "depth,seg", seg),
            _render(trumans_synth.root, base / "rgb", "rgb,depth,seg", seg))


def test_the_image_comes_from_the_video(renders):
    from trumans_vision.loaders import TrumansFrames

    labels, rgb = renders
    ds = TrumansFrames(labels, modalities=("depth", "seg"))  # on main: "modalities: expected one of depth, seg"
    ref = TrumansFrames(rgb, modalities=("depth", "seg"))
    assert len(ds) == len(ref) == 2
    for i in range(len(ds)):
        a, b = ds[i], ref[i]
        assert a["image"].shape == b["image"].shape == (3, 121, 162)
        # the same video frame, resized the same way, as the job's rgb: JPEG-encoded as the job encodes, the
        # bytes are the rgb render's file
        import cv2

        seg, fid = a["meta"]["sequence"], a["meta"]["frame"]
        ok, buf = cv2.imencode(".jpg", cv2.cvtColor(a["image"].permute(1, 2, 0).numpy(), cv2.COLOR_RGB2BGR),
                               [cv2.IMWRITE_JPEG_QUALITY, 95])
        assert ok and buf.tobytes() == (rgb / seg / "follow" / "rgb" / f"{fid:06d}.jpg").read_bytes()
        assert float((a["image"].float() - b["image"].float()).abs().mean()) < 1.5
        for k in ("depth", "segmentation", "keypoints2d", "bbox"):
            assert torch.equal(a[k], b[k]), k


def test_pack_check_and_export_coco_use_the_video(renders, tmp_path, capsys):
    from trumans_vision.loaders import TrumansFrames

    labels, rgb = renders
    assert main(["pack", str(labels), str(tmp_path / "shards"), "--quiet"]) == 0  # main: "no rgb rendered"
    shards = TrumansFrames(tmp_path / "shards", modalities=("depth", "seg"))
    direct = TrumansFrames(labels, modalities=("depth", "seg"))
    for i in range(len(direct)):
        a, b = shards[i], direct[i]
        assert (a["image"].float() - b["image"].float()).abs().mean() < 1.5  # one JPEG encoding
        assert torch.equal(a["segmentation"], b["segmentation"]) and torch.equal(a["keypoints2d"], b["keypoints2d"])
    out = tmp_path / "coco.json"
    assert main(["export-coco", str(labels), str(out), "--quiet"]) == 0
    coco = json.loads(out.read_text())
    root = coco["info"]["image_root"]
    for im in coco["images"]:
        import cv2

        img = cv2.imread(str(__import__("pathlib").Path(root) / im["file_name"]))
        assert img is not None and img.shape[:2] == (im["height"], im["width"])
    assert main(["check", str(labels), "--dataset", "trumans", "--out", str(tmp_path / "check"),
                 "--no-pictures"]) == 0
    capsys.readouterr()


def test_without_the_release_one_line_says_how_to_get_the_images(renders, trumans_synth, tmp_path, capsys):
    from trumans_vision.loaders import TrumansFrames

    labels, _ = renders
    moved = tmp_path / "labels"
    shutil.copytree(labels, moved)
    man = json.loads((moved / "manifest.json").read_text())
    man["source_release"] = str(tmp_path / "gone" / "Data_release")
    (moved / "manifest.json").write_text(json.dumps(man, indent=1, sort_keys=True) + "\n")
    for argv in (["pack", str(moved), str(tmp_path / "shards"), "--quiet"],
                 ["export-coco", str(moved), str(tmp_path / "c.json"), "--quiet"],
                 ["check", str(moved), "--dataset", "trumans", "--out", str(tmp_path / "chk"), "--no-pictures"]):
        capsys.readouterr()
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "--modalities rgb,depth,seg" in err and "video" in err, (argv, err)
    # the release handed over explicitly, the images are back
    ds = TrumansFrames(moved, modalities=("seg",), release=trumans_synth.root)
    assert ds[0]["image"].float().mean() > 5
    # a view without a video: the same one line
    other = _render(trumans_synth.root, tmp_path / "ego", "depth,seg", trumans_synth.segments[0]["name"],
                    views="follow,ego")
    capsys.readouterr()
    assert main(["pack", str(other), str(tmp_path / "s2"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "ego view has no video" in err and "--modalities rgb" in err
    np.testing.assert_array_equal(TrumansFrames(other, views=("follow",), modalities=("seg",))[0]["image"],
                                  TrumansFrames(labels, modalities=("seg",))[0]["image"])
