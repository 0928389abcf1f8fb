"""``render --intrinsics`` with the calibration of videos shot at 62 degrees: depth against an independent
ray cast with the true K, the manifest's record, resume refusal, ``info``; and the checker's
``video_alignment`` on renders with the right, the calibrated, the guessed and a 5 %-off focal length."""

from __future__ import annotations

import json

import numpy as np
import pytest

from .reference import ray_cast, scene_and_body, truth

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

SCALE = 0.5
ARGS = ["--views", "follow", "--modalities", "rgb,depth,seg", "--no-contact", "--every", "5", "--scale", str(SCALE),
        "--quiet"]


@pytest.fixture(scope="module")
def renders(video62, cal62, tmp_path_factory):
    """Rendered follow views of ``video62``'s two original segments: name -> output folder, for the
    calibration, no intrinsics (the guess), the true K and the true K with a 5 % longer focal length."""
    from trumans_vision.cli import main

    tmp = tmp_path_factory.mktemp("renders62")
    t = truth(video62)
    files = {"calibrated": cal62[2], "guess": None}
    for name, f in (("true", 1.0), ("off5", 1.05)):
        p = tmp / f"{name}.json"
        p.write_text(json.dumps({"fx": t[0] * f, "fy": t[1] * f, "cx": t[2], "cy": t[3]}))
        files[name] = p
    segs = [s["name"] for s in video62.segments[:2]]
    out = {}
    for name, f in files.items():
        out[name] = tmp / name
        extra = [] if f is None else ["--intrinsics", str(f)]
        assert main(["render", str(video62.root), str(out[name]), *ARGS, "--segments", *segs, *extra]) == 0
    return out


def _depth_error(root, release, picks: int):
    """Mean |depth - ray cast with the TRUE K| over pixels both cover, for ``picks`` frames spread over the
    rendered follow frames."""
    from trumans_vision.loaders import TrumansFrames

    ds = TrumansFrames(root, views=["follow"], modalities=["depth"])
    K = release.video_K.copy()
    K[:2] *= SCALE
    errs = []
    for i in np.linspace(0, len(ds) - 1, picks).round().astype(int):
        s = ds[int(i)]
        seg, fid = s["meta"]["sequence"], int(s["meta"]["frame"])
        start = next(x["start"] for x in release.segments if x["name"] == seg)
        v, f, _ = scene_and_body(release.root, seg, start + fid)
        T = release.cameras[seg][fid]
        h, w = s["depth"].shape[-2:]
        ref, _ = ray_cast(v @ T[:3, :3].T + T[:3, 3], f, K, h, w)
        got = s["depth"][0].numpy().astype(np.float64)
        both = (got > 0) & (ref > 0)
        assert both.mean() > 0.95                                           # a room: every pixel is covered
        errs.append(float(np.abs(got[both] - ref[both]).mean()))
    return errs


def test_render_with_the_calibration_gives_the_depth_of_the_true_camera(renders, video62):
    cal = _depth_error(renders["calibrated"], video62, 4)
    exact = _depth_error(renders["true"], video62, 4)
    guess = _depth_error(renders["guess"], video62, 2)
    assert max(exact) < 1e-4, exact                   # our rasterizer and the ray caster agree
    assert np.mean(cal) < 1e-3, cal                  # the calibrated K renders the true camera's depth
    assert min(guess) > 0.05, guess                  # the 76-degree guess does not


def test_the_manifest_records_the_intrinsics_and_resume_refuses_others(renders, cal62, video62, capsys):
    from trumans_vision.cli import main

    man = json.loads((renders["calibrated"] / "manifest.json").read_text())
    rec = cal62[1]
    fi = man["follow_intrinsics"]
    assert np.allclose(fi["K"], rec["K"]) and fi["source"]["kind"] == "calibrate"
    assert fi["source"]["file"] == str(cal62[2].resolve()) and fi["source"]["residual_px"] == rec["residual_px"]
    assert np.allclose(man["intrinsics"]["follow"], np.diag([SCALE, SCALE, 1.0]) @ np.array(rec["K"]))
    assert "follow_intrinsics" not in json.loads((renders["guess"] / "manifest.json").read_text())
    plain = json.loads((renders["true"] / "manifest.json").read_text())["follow_intrinsics"]
    assert plain["source"]["kind"] == "file"
    segs = [s["name"] for s in video62.segments[:2]]
    capsys.readouterr()
    # the same intrinsics resume (nothing to do); others, or none, are refused with one line
    assert main(["render", str(video62.root), str(renders["calibrated"]), *ARGS, "--segments", *segs,
                 "--intrinsics", str(cal62[2])]) == 0
    assert "0 segments rendered, 2 already complete" in capsys.readouterr().out
    for extra in (["--intrinsics", str(renders["true"].parent / "off5.json")], []):
        code = main(["render", str(video62.root), str(renders["calibrated"]), *ARGS, "--segments", *segs, *extra])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and "follow_intrinsics" in err[0] and "other settings" in err[0], err
    # info says which intrinsics each render used and where they came from
    assert main(["info", str(renders["calibrated"])]) == 0
    out = capsys.readouterr().out
    assert "intrinsics follow:" in out and "from trumans-vision calibrate" in out and str(cal62[2]) in out
    assert main(["info", str(renders["guess"])]) == 0
    assert "from the 76-degree guess" in capsys.readouterr().out


def test_video_alignment_flags_wrong_focal_lengths_and_passes_right_ones(renders, tmp_path):
    from trumans_vision.check import run_check
    from trumans_vision.check.sources import open_samples

    flagged = {}
    for name, root in renders.items():
        samples, n = open_samples("trumans", root)
        rep = run_check(samples, tmp_path / name, total=n, progress=False, pictures=name == "guess",
                        write=name == "guess", contact_views=0)
        scores = [f.scores.get("video_alignment") for f in rep.frames]
        assert n >= 10 and all(s is not None for s in scores), (name, scores)
        flagged[name] = np.mean([s < 0.8 for s in scores])
        if name == "guess":  # the frame page shows the overlay and the best focal scale
            f = rep.frames[0]
            assert "video_alignment" in f.pictures and (tmp_path / name / f.pictures["video_alignment"]).is_file()
            assert abs(f.raw["video_alignment"] / (truth_scale := 539.2266 / 414.70108) - 1) < 0.03, truth_scale
            page = (tmp_path / name / "frames" / f"{f.key}.html").read_text()
            assert "video_alignment.png" in page and "focal scale" in page
    assert flagged["guess"] >= 0.8 and flagged["off5"] >= 0.8, flagged
    assert flagged["calibrated"] == 0 and flagged["true"] == 0, flagged
