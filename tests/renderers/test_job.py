"""The regeneration job (renderers.job, outputs, manifest, scene) on the synthetic release: contact labels of
the sitting / standing mannequin, the on-disk format, resume after a failure, sharding, bad input."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

FAST = {"views": "follow,ego", "modalities": ("rgb", "depth", "seg", "normal"), "every": 20, "scale": 0.25,
        "progress": False}


@pytest.fixture(scope="module")
def body():
    from trumans_vision.body import BodyModel

    torch.set_num_threads(1)
    return BodyModel("smplx", gender="male")


@pytest.fixture(scope="module")
def two_segments(trumans_synth):
    return [s["name"] for s in trumans_synth.segments[:2]]


@pytest.fixture(scope="module")
def full(trumans_synth, two_segments, tmp_path_factory, body):
    """One uninterrupted, unsharded run (2 segments x 2 frames x 2 views at quarter size)."""
    from trumans_vision.renderers.job import render_release

    out = tmp_path_factory.mktemp("full") / "out"
    render_release(trumans_synth.root, out, segments=two_segments, body_model=body, **FAST)
    return out


def _digest(p: Path) -> str:
    """sha256 of the file's bytes; for EXR the decoded pixels (OpenImageIO stamps a DateTime attribute
    into every EXR header, so two identical renders differ in those bytes only)."""
    if p.suffix == ".exr":
        from trumans_vision.io import read_exr

        return hashlib.sha256(read_exr(p).tobytes()).hexdigest()
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _tree(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): _digest(p)
            for p in sorted(root.rglob("*")) if p.is_file() and p.name != ".manifest.lock"}


def _pose(body, rel, frames):
    params = rel.body_params(frames)
    with torch.no_grad():
        return body({k: torch.from_numpy(v) for k, v in params.items()}).vertices.numpy().astype(np.float64)


# ------------------------------------------------------------------------------------------ contact labels
def _phase_frames(seg: dict, phase: str) -> np.ndarray:
    a, b = seg["phases"][phase]
    return np.arange(seg["start"] + a, seg["start"] + b)


def test_sitting_mannequin_touches_the_seat_not_with_the_head(trumans_synth, body):
    from trumans_vision.body import body_part_vertices
    from trumans_vision.contact.sdf import signed_distances
    from trumans_vision.release import TrumansRelease
    from trumans_vision.renderers.scene import load_segment_scene

    rel = TrumansRelease(trumans_synth.root)
    info = trumans_synth.segments[0]
    assert "sitting" in info["phases"]
    frames = _phase_frames(info, "sitting")[-2:]
    seg = rel.segment(info["name"])
    sc = load_segment_scene(rel, seg, frames, body.faces.numpy())
    parts = body_part_vertices("smplx")
    seat_zone = np.concatenate([parts["buttocks"], parts["left_thigh"], parts["right_thigh"]])
    verts = _pose(body, rel, frames)
    for k in range(len(frames)):
        s = sc.signed_distances(k, verts[k], clamp=0.1)
        assert s.dtype == np.float32 and s.shape == (10475,)
        lab = s < 0.02
        # the buttocks rest on the seat: many of them are in contact, and it is the chair they touch
        assert lab[parts["buttocks"]].mean() > 0.1
        chair = next(o for o in sc.objects if o.present[k] and o.cls == "chair"
                     and np.linalg.norm(o.poses[k][[0, 2], 3] - verts[k][parts["buttocks"]][:, [0, 2]].mean(0)) < 0.6)
        d_chair = signed_distances(verts[k][seat_zone], [chair.piece], [chair.poses[k]])
        touching = seat_zone[d_chair < 0.02]
        assert len(touching) > 50
        assert lab[touching].all()
        # head (and neck) vertices are far from everything
        assert not lab[parts["head"]].any()
        assert (s[parts["head"]] > 0.05).all()


def test_standing_soles_touch_the_floor(trumans_synth, body):
    from trumans_vision.body import body_part_vertices
    from trumans_vision.release import TrumansRelease
    from trumans_vision.renderers.scene import load_segment_scene

    rel = TrumansRelease(trumans_synth.root)
    info = trumans_synth.segments[1]
    frames = _phase_frames(info, "stand")[:2]
    sc = load_segment_scene(rel, rel.segment(info["name"]), frames, body.faces.numpy())
    parts = body_part_vertices("smplx")
    verts = _pose(body, rel, frames)
    for k in range(len(frames)):
        s = sc.signed_distances(k, verts[k], clamp=0.1)
        for side in ("left_foot_sole", "right_foot_sole"):
            sole = parts[side]
            assert (s[sole] < 0.02).mean() > 0.8, side
            # soles stand on the floor (y = 0): distance equals their height within a millimetre
            low = sole[verts[k][sole, 1] < 0.05]
            np.testing.assert_allclose(np.abs(s[low]), np.abs(verts[k][low, 1]), atol=1e-3)
        assert not (s[parts["head"]] < 0.02).any()


def test_vertex_one_cm_inside_the_chair_is_negative(trumans_synth, body):
    from trumans_vision.release import TrumansRelease
    from trumans_vision.renderers.scene import load_segment_scene

    rel = TrumansRelease(trumans_synth.root)
    info = trumans_synth.segments[0]
    frames = _phase_frames(info, "sitting")[-1:]
    sc = load_segment_scene(rel, rel.segment(info["name"]), frames, body.faces.numpy())
    chair = next(o for o in sc.objects if o.present[0] and o.cls == "chair")
    # a point 1 cm below the highest point of the chair's top surface, straight down (inside the top part)
    v = chair.vertices
    top = v[np.argmax(v[:, 1])]
    seat_pts = v[np.abs(v[:, 1] - top[1]) < 1e-6]
    p_local = seat_pts.mean(0) - np.array([0.0, 0.01, 0.0])
    T = chair.poses[0]
    p_world = T[:3, :3] @ p_local + T[:3, 3]
    pts = np.repeat(p_world[None], 10475, 0)
    s = sc.signed_distances(0, pts, clamp=0.1)
    assert abs(float(s[0]) + 0.01) < 1e-4


# ------------------------------------------------------------------------------------------ on-disk format
def test_format_on_disk(full, trumans_synth, two_segments):
    from trumans_vision.contact.sdf import unpack_labels
    from trumans_vision.io import read_exr, read_png16

    man = json.loads((full / "manifest.json").read_text())
    assert man["format"] == "trumans-vision-rendered" and man["format_version"] == 2
    assert man["source_release"] == str(Path(trumans_synth.root).resolve())
    assert man["views"] == ["follow", "ego"] and man["modalities"] == ["rgb", "depth", "seg", "normal"]
    assert man["contact_threshold"] == 0.02 and man["contact_clamp"] == 0.1
    assert sorted(man["segments"]) == sorted(two_segments)
    K = np.array(man["intrinsics"]["follow"])
    np.testing.assert_allclose(K, [[414.70108 / 4, 0, 81], [0, 414.70108 / 4, 60.5], [0, 0, 1]], rtol=1e-6)
    assert man["image_size"]["ego"] == [121, 162]
    seg = two_segments[0]
    arr = full / seg / "arrays"  # format version 2: one plain .npy per array
    w2c = np.load(arr / "cam.follow.world_to_cam.npy")
    assert w2c.shape == (2, 4, 4) and list(np.load(arr / "frame_ids.npy")) == [0, 20]
    np.testing.assert_allclose(w2c[:, 3], [[0, 0, 0, 1]] * 2)
    meta = json.loads((arr / "meta.json").read_text())
    assert meta["format_version"] == 2 and meta["num_vertices"] == 10475
    assert meta["K"]["follow"] == man["intrinsics"]["follow"]
    spans = sorted(meta["body_blocks"].values())
    assert spans[0][0] == 0 and all(a[1] == b[0] for a, b in zip(spans, spans[1:]))
    assert np.load(arr / "body.npy").shape == (2, spans[-1][1]) and meta["body_blocks"]["transl"][1] - \
        meta["body_blocks"]["transl"][0] == 3
    c = {"labels": np.load(arr / "contact.labels.npy"), "signed": np.load(arr / "contact.signed.npy")}
    assert c["labels"].dtype == np.uint8 and c["labels"].shape == (2, 1310)
    assert c["signed"].dtype == np.float16 and c["signed"].shape == (2, 10475)
    assert np.abs(c["signed"].astype(np.float32)).max() <= 0.1
    np.testing.assert_array_equal(unpack_labels(c["labels"], 10475), c["signed"].astype(np.float32) < 0.02)
    inst = json.loads((full / seg / "ego" / "instances.json").read_text())
    assert inst["1"] == {"name": "human", "class": "human"} and inst["2"]["class"] == "scene"
    d = read_exr(full / seg / "follow" / "depth" / "000020.exr")
    s = read_png16(full / seg / "follow" / "seg" / "000020.png")
    n = read_exr(full / seg / "follow" / "normal" / "000020.exr")
    assert d.shape == (121, 162, 1) and s.shape == (121, 162) and n.shape == (121, 162, 3)
    assert ((d[:, :, 0] > 0) == (s > 0)).all()
    assert (s == 1).sum() > 50  # the person is seen by the follow camera
    assert set(np.unique(s)) <= {0} | {int(k) for k in inst}
    unit = np.linalg.norm(n[s > 0], axis=-1)
    np.testing.assert_allclose(unit, 1.0, atol=2e-3)


# ------------------------------------------------------------------------------------------ resume / shard
def test_failure_then_rerun_gives_identical_files(full, trumans_synth, two_segments, tmp_path, monkeypatch, body):
    from trumans_vision.renderers.job import render_release

    out = tmp_path / "out"
    monkeypatch.setenv("TRUMANS_VISION_FAIL_AFTER", "1")
    with pytest.raises(RuntimeError, match="injected failure"):
        render_release(trumans_synth.root, out, segments=two_segments, body_model=body, **FAST)
    partial = _tree(out)
    assert not (out / "manifest.json").exists() and any(k.endswith(".jpg") for k in partial)
    monkeypatch.delenv("TRUMANS_VISION_FAIL_AFTER")
    s = render_release(trumans_synth.root, out, segments=two_segments, body_model=body, **FAST)
    assert s.frames == 4
    assert _tree(out) == _tree(full)
    # a third run skips everything and changes nothing
    s = render_release(trumans_synth.root, out, segments=two_segments, body_model=body, **FAST)
    assert s.frames == 0 and sorted(s.skipped) == sorted(two_segments)
    assert _tree(out) == _tree(full)


def test_sigkill_then_rerun_gives_identical_files(full, trumans_synth, two_segments, tmp_path, body):
    """A real kill: the CLI in a subprocess, SIGKILLed once its first frame files exist."""
    import signal
    import subprocess
    import sys
    import time

    from trumans_vision.renderers.job import render_release

    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "trumans_vision", "render", str(trumans_synth.root), str(out), "--quiet",
           "--views", FAST["views"], "--modalities", ",".join(FAST["modalities"]), "--every", str(FAST["every"]),
           "--scale", str(FAST["scale"]), "--threads", "1", "--segments", *two_segments]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 120
        while time.time() < deadline and proc.poll() is None and not list(out.rglob("*.jpg")):
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
    assert proc.returncode == -signal.SIGKILL, "the job finished before it could be killed"
    assert not (out / "manifest.json").exists()
    render_release(trumans_synth.root, out, segments=two_segments, body_model=body, **FAST)
    assert _tree(out) == _tree(full)


def test_union_of_two_shards_equals_unsharded(full, trumans_synth, two_segments, tmp_path, body):
    from trumans_vision.renderers.job import render_release

    out = tmp_path / "out"
    a = render_release(trumans_synth.root, out, segments=two_segments, body_model=body, shard=(0, 2), **FAST)
    b = render_release(trumans_synth.root, out, segments=two_segments, body_model=body, shard=(1, 2), **FAST)
    assert a.rendered == [two_segments[0]] and b.rendered == [two_segments[1]]
    assert _tree(out) == _tree(full)


def test_shard_parsing_and_env(monkeypatch):
    from trumans_vision.renderers.job import parse_shard, shard_from_env

    assert parse_shard("1/4") == (1, 4) and parse_shard(None) == (0, 1)
    for bad in ("4/4", "a/b", "1"):
        with pytest.raises(ValueError, match="shard"):
            parse_shard(bad)
    monkeypatch.setenv("RANK", "2")
    monkeypatch.setenv("WORLD_SIZE", "3")
    assert shard_from_env() == (2, 3)


# ------------------------------------------------------------------------------------------ bad input
def _linked_copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst, copy_function=os.symlink)
    return dst


def _replace(path: Path, data: bytes) -> None:
    path.unlink()
    path.write_bytes(data)


@pytest.mark.parametrize("damage", ["missing_scene", "truncated_video", "nan_transform", "unknown_view"])
def test_bad_input_one_line_nonzero_exit(damage, trumans_synth, two_segments, tmp_path, capsys):
    rel = _linked_copy(Path(trumans_synth.root), tmp_path / "rel")
    seg = trumans_synth.segments[0]
    extra = []
    if damage == "missing_scene":
        (rel / "Scene_mesh" / f"{seg['scene']}.obj").unlink()
        want = "scene mesh not found"
    elif damage == "truncated_video":
        v = rel / "video_render" / f"{seg['name']}.pkl.mp4"
        data = Path(os.path.realpath(v)).read_bytes()
        _replace(v, data[: len(data) // 3])
        want = "video"
    elif damage == "nan_transform":
        flag = np.load(rel / "object_flag.npy")
        mat = np.load(rel / "object_mat.npy")
        f = seg["start"]
        idx = int(np.flatnonzero(flag[f] >= 0)[0])
        mat[f, flag[f, idx]] = np.nan
        (rel / "object_mat.npy").unlink()
        np.save(rel / "object_mat.npy", mat)
        want = "non-finite"
    else:
        extra = ["--views", "follow,top"]
        want = "unknown view"
    out = tmp_path / "out"
    from trumans_vision.cli import main

    code = main(["render", str(rel), str(out), "--quiet", "--scale", "0.25", "--every", "20",
                 "--segments", seg["name"], "--views", "follow", *extra])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and want in err, err
    assert not (out / "manifest.json").exists()
    assert not list(out.rglob("*.jpg")) if out.exists() else True


def test_completed_output_is_never_overwritten_by_a_failing_run(full, trumans_synth, two_segments, capsys):
    from trumans_vision.cli import main

    before = _tree(full)
    code = main(["render", str(trumans_synth.root), str(full), "--quiet", "--scale", "0.25", "--every", "20",
                 "--views", "follow,ego", "--modalities", "rgb,depth,seg,normal", "--threshold", "0.03",
                 "--segments", *two_segments])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "other settings" in err and len(err.splitlines()) == 1
    assert _tree(full) == before


def test_augmented_copy_renders_its_base_objects_where_the_reader_puts_them(trumans_synth, body):
    """One object-posing path: the renderer's scene and TrumansRelease.posed_objects agree, and the augmented
    copy gets its base's Object_all vase at the base's Euler pose (hand-built R = Rz Ry Rx, location)."""
    from scipy.spatial.transform import Rotation

    from trumans_vision.release import TrumansRelease
    from trumans_vision.renderers.scene import load_segment_scene

    rel = TrumansRelease(trumans_synth.root)
    a, _, aug = rel.segments
    frames = np.array([aug.start, aug.stop - 1])
    sc = load_segment_scene(rel, aug, frames, body.faces.numpy(), contact=False)
    names = [o.name for o in sc.objects]
    assert names == sorted(names) and "vase_01" in names and "chair_07(augment_1)" in names
    vase = next(o for o in sc.objects if o.name == "vase_01")
    o = trumans_synth.objects["vase_01"]
    R = Rotation.from_euler("xyz", o["rotation"]).as_matrix()
    for k in range(len(frames)):
        np.testing.assert_allclose(vase.poses[k][:3, :3], R, atol=1e-6)
        np.testing.assert_allclose(vase.poses[k][:3, 3], o["location"], atol=1e-6)
    for k, fr in enumerate(frames):
        posed = {p.name: p for p in rel.posed_objects(int(fr))}
        assert sorted(posed) == sorted(o.name for o in sc.objects if o.present[k])
        np.testing.assert_allclose(posed["vase_01"].transform, vase.poses[k], atol=1e-12)
