"""The job with appearance: textured ego/orbit RGB on the synthetic release with generated textures, the
follow view still the video, depth / seg / contact byte-identical to an untextured run, manifest records."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

RUN = {"views": "follow,ego,orbit:2", "modalities": ("rgb", "depth", "seg"), "every": 13, "scale": 0.25,
       "progress": False}


@pytest.fixture(scope="module")
def body():
    from trumans_vision.body import BodyModel

    torch.set_num_threads(1)
    return BodyModel("smplx", gender="male")


@pytest.fixture(scope="module")
def runs(trumans_synth, tmp_path_factory, body):
    from trumans_vision.renderers.appearance import AppearanceOptions
    from trumans_vision.renderers.job import render_release
    from trumans_vision.synthetic.textures import write_synth_textures

    root = tmp_path_factory.mktemp("appearance")
    tex = root / "textures"
    write_synth_textures(trumans_synth.root, tex)
    seg = [trumans_synth.segments[0]["name"]]
    plain, textured = root / "plain", root / "textured"
    render_release(trumans_synth.root, plain, segments=seg, body_model=body, **RUN)
    look = AppearanceOptions(tex, body="palette", lighting="room", seed=1)
    render_release(trumans_synth.root, textured, segments=seg, body_model=body, appearance=look, **RUN)
    return plain, textured, tex, seg[0], look


def _files(root: Path, pattern: str) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob(pattern)) if p.is_file()}


def test_labels_and_follow_view_are_byte_identical(runs):
    plain, textured, _, seg, _ = runs
    a, b = _files(plain / seg, "*"), _files(textured / seg, "*")
    shaded = [k for k in a if "/rgb/" in k and not k.startswith("follow/")]
    assert len(shaded) == 3 * 4                                              # ego + 2 orbits x 4 frames
    assert a.keys() == b.keys()
    same = [k for k in a if k not in shaded]
    # depth, seg, contact + body + camera arrays, instance tables and the follow view's video frames
    assert all(a[k] == b[k] for k in same), [k for k in same if a[k] != b[k]]
    for part in ("depth/", "seg/", "follow/rgb/", "arrays/"):
        assert any(part in k for k in same), part
    assert all(a[k] != b[k] for k in shaded)


def test_ego_and_orbit_rgb_are_textured(runs):
    from trumans_vision.io import read_png16

    plain, textured, _, seg, _ = runs
    n_diff = 0
    for view in ("ego", "orbit_0", "orbit_1"):
        for p in sorted((plain / seg / view / "rgb").glob("*.jpg")):
            a = cv2.imread(str(p)).astype(np.float64)
            b = cv2.imread(str(textured / seg / view / "rgb" / p.name)).astype(np.float64)
            s = read_png16(plain / seg / view / "seg" / (p.stem + ".png"))
            scene = s == 2
            assert (a[s == 0] < 8).all() and (b[s == 0] < 8).all()            # background stays black
            # where the flat render is locally uniform (inside a wall or the floor), the textured one shows
            # detail: high-pass energy of the grey image
            ga, gb = a.mean(2), b.mean(2)
            k = np.ones((5, 5), np.uint8)
            uniform = scene & (cv2.dilate(ga, k) - cv2.erode(ga, k) <= 3)
            uniform = cv2.erode(uniform.astype(np.uint8), k).astype(bool)
            if uniform.sum() < 300:
                continue
            detail_a = np.abs(ga - cv2.blur(ga, (5, 5)))[uniform].mean()
            detail_b = np.abs(gb - cv2.blur(gb, (5, 5)))[uniform].mean()
            assert detail_a < 0.5 and detail_b > max(1.0, 10 * detail_a), (view, p.name, detail_a, detail_b)
            n_diff += 1
    assert n_diff >= 6


def test_manifest_records_appearance_and_resume_rules(runs, trumans_synth, body):
    from trumans_vision.renderers.appearance import AppearanceOptions
    from trumans_vision.renderers.job import render_release

    plain, textured, tex, seg, look = runs
    man = json.loads((textured / "manifest.json").read_text())
    assert man["appearance"] == {"scene_textures": str(tex.resolve()), "body": "palette", "lighting": "room",
                                 "seed": 1}
    rec = man["segments"][seg]["appearance"]
    assert rec["textured"] and all(v == 1.0 for v in rec["textured"].values())
    assert {"skin", "top", "bottom", "shoes"} <= set(rec["body"]) and len(rec["lighting"]["directions"]) in (1, 2)
    assert "appearance" not in json.loads((plain / "manifest.json").read_text())      # default: as before
    s = render_release(trumans_synth.root, textured, segments=[seg], body_model=body, appearance=look, **RUN)
    assert s.skipped == [seg] and s.frames == 0
    with pytest.raises(ValueError, match="appearance"):
        render_release(trumans_synth.root, textured, segments=[seg], body_model=body,
                       appearance=AppearanceOptions(tex, body="palette", lighting="room", seed=2), **RUN)
    with pytest.raises(ValueError, match="appearance"):
        render_release(trumans_synth.root, plain, segments=[seg], body_model=body, appearance=look, **RUN)


def test_cli_without_twins_falls_back_to_flat_with_one_notice(runs, trumans_synth, tmp_path, capfd, caplog):
    from trumans_vision.cli import main

    plain, _, _, seg, _ = runs
    empty = tmp_path / "no_textures"
    empty.mkdir()
    out = tmp_path / "out"
    caplog.set_level(logging.WARNING)
    rc = main(["render", str(trumans_synth.root), str(out), "--views", RUN["views"], "--modalities", "rgb,depth,seg",
               "--every", "13", "--scale", "0.25", "--segments", seg, "--scene-textures", str(empty), "--quiet"])
    assert rc == 0
    notices = [r.getMessage() for r in caplog.records if "no textured twin" in r.getMessage()]   # stderr
    assert len(notices) == 1 and "Scene_mesh/" in notices[0] and "flat colours" in notices[0]
    assert "\n" not in notices[0]
    a, b = _files(plain, "rgb/*.jpg"), _files(out, "rgb/*.jpg")
    assert a.keys() == b.keys() and all(a[k] == b[k] for k in a)              # exactly today's flat colours
    rc = main(["render", str(trumans_synth.root), str(tmp_path / "o2"), "--scene-textures", str(tmp_path / "nope")])
    assert rc == 2 and "nope: scene-textures folder not found" in capfd.readouterr().err


def test_checker_colour_score_flags_no_clean_textured_frame(runs, tmp_path):
    import warnings

    from trumans_vision.check import run_check
    from trumans_vision.loaders import TrumansFrames

    _, textured, _, _, _ = runs
    ds = TrumansFrames(textured, views=("follow", "ego", "orbit_0", "orbit_1"))
    samples = [ds[i] for i in range(len(ds))]
    assert len(samples) == 16
    k = next(i for i, x in enumerate(samples) if x["meta"]["view"] == "orbit_0")
    swapped = dict(samples[k])
    swapped["image"] = samples[k]["image"][[2, 1, 0]].clone()              # a BGR frame among them
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        clean = run_check(samples, tmp_path / "clean", progress=False, write=False)
        planted = run_check(samples[:k] + [swapped] + samples[k + 1:], tmp_path / "planted", progress=False,
                            write=False)
    scores = [f.scores["colour"] for f in clean.frames]
    assert all(s is not None and s >= 0.4 for s in scores), scores          # no clean frame flagged
    assert not any("colour" in f.flagged for f in clean.frames)
    assert "colour" in planted.frames[k].flagged, planted.frames[k].scores   # a swapped textured frame is
