"""Synthetic releases whose videos were shot with a camera other than the 76-degree guess, with texture
distractors (a checker floor and wall posters painted into the videos only), and their calibrations."""

from __future__ import annotations

import time

import pytest

FRAMES = 30  # per segment (the generator's minimum): two videos of 30 frames each


def _release(tmp_path_factory, name: str, fov: float):
    from trumans_vision.cameras import intrinsics_from_fov
    from trumans_vision.synthetic import synth_release

    return synth_release(tmp_path_factory.mktemp(name) / "Data_release", frames=FRAMES, seed=0,
                         video_K=intrinsics_from_fov(fov, 648, 484), video_distractors=True)


@pytest.fixture(scope="session")
def video62(tmp_path_factory):
    """Videos at a 62-degree horizontal FOV (fx = 539.2 px, principal point at the centre)."""
    return _release(tmp_path_factory, "video62", 62.0)


@pytest.fixture(scope="session")
def video70pp(tmp_path_factory):
    """Videos at a 70-degree FOV with the principal point 14 px right of and 11 px above the centre,
    written by ``trumans-vision synth`` (its video options)."""
    from types import SimpleNamespace

    from trumans_vision.cameras import intrinsics_from_fov
    from trumans_vision.cli import main

    root = tmp_path_factory.mktemp("video70pp") / "Data_release"
    assert main(["synth", str(root), "--frames", str(FRAMES), "--video-fov", "70", "--video-principal", "338,231",
                 "--video-distractors"]) == 0
    K = intrinsics_from_fov(70.0, 648, 484)
    K[0, 2], K[1, 2] = 338.0, 231.0
    return SimpleNamespace(root=root, video_K=K)


@pytest.fixture(scope="session")
def cal62(video62, tmp_path_factory):
    """``trumans-vision calibrate`` on ``video62``: (exit code, the JSON record, its path, wall seconds)."""
    import json

    from trumans_vision.cli import main

    out = tmp_path_factory.mktemp("cal62") / "intrinsics.json"
    t0 = time.perf_counter()
    code = main(["calibrate", str(video62.root), str(out), "--quiet"])
    seconds = time.perf_counter() - t0
    return code, json.loads(out.read_text()) if out.is_file() else None, out, seconds
