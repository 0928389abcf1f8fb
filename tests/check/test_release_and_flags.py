"""The checker on the public-release layout (video frames, in-camera pickle, recovered camera) and its
per-frame flags: bad_frames membership, non-finite parameters, schema violations."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
import torch


@pytest.fixture(scope="module")
def release_frames(trumans_synth):
    from trumans_vision.loaders import TrumansRelease

    rel = TrumansRelease(trumans_synth.root)
    bad = [int(b) for b in rel.bad_frames]
    assert bad, "the synthetic release lists bad frames"
    seg = rel.segment_of(bad[0])
    frames = sorted({seg.start, seg.start + 7, bad[0], min(seg.stop - 1, bad[0] + 3)})
    return rel, frames, bad


def _run(samples, out):
    from trumans_vision.check import run_check

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return run_check(samples, out, progress=False, contact_views=0)


def test_release_samples_camera_consistency_and_bad_frames(release_frames, tmp_path):
    from trumans_vision.check.sources import release_samples

    rel, frames, bad = release_frames
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        samples = list(release_samples(rel, frames))
    assert all(s["meta"]["dataset"] == "trumans-release" and "world_body" in s for s in samples)
    # a world body that disagrees with the in-camera pickle by 5 cm is caught
    moved = dict(samples[1], world_body=dict(samples[1]["world_body"]))
    moved["world_body"]["transl"] = moved["world_body"]["transl"] + torch.tensor([0.05, 0.0, 0.0])
    report = _run(samples + [moved], tmp_path)
    for f, fr in zip(report.frames, frames):
        assert f.scores["bad_frame"] == (0.0 if fr in bad else 1.0)
        assert f.raw["camera_consistency"] < 1e-3, f.raw  # metres: the pickles, arrays and camera agree
        assert f.scores["camera_consistency"] > 0.95
        assert f.scores.get("silhouette_iou") is None  # the release has no segmentation
    last = report.frames[-1]
    assert last.raw["camera_consistency"] == pytest.approx(0.05, abs=1e-3)
    assert last.scores["camera_consistency"] == 0.0 and "camera_consistency" in last.flagged
    flagged_bad = [f for f in report.frames[:-1] if "bad_frame" in f.flagged]
    assert len(flagged_bad) == sum(fr in bad for fr in frames) >= 1
    assert any("bad_frames" in n for f in flagged_bad for n in f.notes)


def test_cli_on_the_release_fails_under_for_bad_frames(release_frames, tmp_path, capsys):
    from trumans_vision.cli import main

    rel, frames, bad = release_frames
    every = 10
    listed = [i for i in range(0, len(rel), every) if i in bad]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rc = main(["check", str(rel.root), "--dataset", "trumans-release", "--every", str(every),
                   "--out", str(tmp_path / "r"), "--fail-under", "0.5", "--no-pictures"])
    out = capsys.readouterr().out
    data = json.loads((tmp_path / "r" / "scores.json").read_text())
    assert data["num_frames"] == len(range(0, len(rel), every))
    n_bad = sum(f["scores"].get("bad_frame") == 0.0 for f in data["frames"])
    assert n_bad == len(listed)
    assert rc == (1 if listed else 0), out


def test_nonfinite_and_schema_flags(tmp_path):
    from trumans_vision.sample import make_sample

    h, w = 40, 50
    K = np.array([[60.0, 0, 25], [0, 60.0, 20], [0, 0, 1]])
    img = np.full((3, h, w), 128, np.uint8)
    body = {"transl": np.array([0.0, 0.0, 3.0], np.float32)}
    ok = make_sample(image=img, K=K, world_to_cam=np.eye(4), body=body, bbox=[0, 0, w, h], dataset="x",
                     sequence="s", frame=0)
    nan = make_sample(image=img, K=K, world_to_cam=np.eye(4), body=body, bbox=[0, 0, w, h], dataset="x",
                      sequence="s", frame=1)
    nan["body"]["body_pose"] = nan["body"]["body_pose"].clone()
    nan["body"]["body_pose"][5] = float("nan")
    broken = dict(ok, meta=dict(ok["meta"], frame=2))
    broken["depth"] = torch.zeros(1, h + 1, w)
    report = _run([ok, nan, broken], tmp_path)
    a, b, c = report.frames
    assert a.scores["finite"] == 1.0 and a.scores["schema"] == 1.0
    assert b.scores["finite"] == 0.0 and b.scores["schema"] == 0.0 and "finite" in b.flagged
    assert any("non-finite" in n for n in b.notes)
    assert c.scores["schema"] == 0.0 and any("sample['depth']" in n for n in c.notes)
    assert [f.key for f in report.worst()][-1] == a.key
    assert report.below(0.5) and {k for _, k, _ in report.below(0.5)} >= {"finite", "schema"}


def test_bad_frames_argument(tmp_path):
    from trumans_vision.sample import make_sample

    img = np.full((3, 20, 20), 90, np.uint8)
    K = np.array([[30.0, 0, 10], [0, 30.0, 10], [0, 0, 1]])
    samples = [make_sample(image=img, K=K, world_to_cam=np.eye(4), body=None, bbox=[0, 0, 20, 20], dataset="x",
                           sequence="seq", frame=i) for i in range(3)]
    from trumans_vision.check import run_check

    report = run_check(samples, tmp_path, progress=False, bad_frames={("seq", 1)})
    assert [f.scores["bad_frame"] for f in report.frames] == [1.0, 0.0, 1.0]
    assert report.worst()[0].frame == 1
