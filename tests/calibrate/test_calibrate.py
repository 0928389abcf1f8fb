"""``trumans-vision calibrate`` on synthetic releases whose videos were shot with a camera other than the
76-degree guess, among texture edges no geometry has (a checker floor, wall posters); its edges against an
independent ray cast; its refusals."""

from __future__ import annotations

import json

import numpy as np
import pytest

from .reference import copy_release, ray_cast, scene_and_body, truth

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def test_calibrate_finds_a_62_degree_camera_among_distractors(video62, cal62):
    code, rec, out, seconds = cal62
    assert code == 0
    t = truth(video62)
    assert abs(t[0] / 414.70108 - 1) > 0.25                          # the videos are not the guess
    assert abs(rec["fx"] / t[0] - 1) < 0.01 and rec["fx"] == rec["fy"]
    assert abs(rec["cx"] - t[2]) < 4 and abs(rec["cy"] - t[3]) < 4
    assert np.allclose(rec["K"], [[rec["fx"], 0, rec["cx"]], [0, rec["fy"], rec["cy"]], [0, 0, 1]])
    assert abs(rec["fov_x_deg"] - 62.0) < 0.6
    assert rec["image_size"] == [484, 648] and rec["frames_used"] >= 3
    # confidence: the per-frame spread and the residual are small; one camera served both scenes
    assert rec["spread"]["fx_percent"] < 1.0 and rec["residual_px"] < 1.0 and rec["inlier_fraction"] > 0.5
    assert set(rec["per_scene"]) == set(video62.scene_list)
    for e in rec["per_scene"].values():
        assert abs(e["fx"] / t[0] - 1) < 0.01
    used = [r for r in rec["per_frame"] if "fx" in r]
    assert len(used) == rec["frames_used"] and {r["segment"] for r in used} == {s["name"] for s in
                                                                               video62.segments[:2]}


def test_calibrate_finds_an_off_centre_principal_point(video70pp):
    from trumans_vision.calibrate import calibrate_release

    cal = calibrate_release(video70pp.root, frames_per_segment=6)
    t = truth(video70pp)
    assert abs(t[2] - 324) > 10 and abs(t[3] - 242) > 10                # off the centre by the test's design
    assert abs(cal.K[0, 0] / t[0] - 1) < 0.01
    assert abs(cal.K[0, 2] - t[2]) < 4 and abs(cal.K[1, 2] - t[3]) < 4
    assert abs(cal.fov_x_deg - 70.0) < 0.7


def test_free_aspect_fits_fx_and_fy_apart(video62):
    from trumans_vision.calibrate import calibrate_release

    cal = calibrate_release(video62.root, frames_per_segment=4, fixed_aspect=False)
    t = truth(video62)
    assert cal.fixed_aspect is False and cal.K[0, 0] != cal.K[1, 1]
    assert abs(cal.K[0, 0] / t[0] - 1) < 0.01 and abs(cal.K[1, 1] / t[1] - 1) < 0.01


def test_the_videos_hold_texture_edges_no_geometry_has(video62, trumans_synth):
    """The distractors are really in the test videos: many more image edges than in the plain videos."""
    from trumans_vision.calibrate.edges import video_edges
    from trumans_vision.release import TrumansRelease

    counts = []
    for root in (video62.root, trumans_synth.root):
        rel = TrumansRelease(root)
        with rel.video(rel.segments[0].name) as v:
            counts.append(sum(int(video_edges(v.read(k)).edges.sum()) for k in (0, 15, 29)))
    assert counts[0] > 1.4 * counts[1], counts


def test_geometry_edges_lie_on_the_boundaries_of_an_independent_ray_cast(video62):
    """Our exact edge points (one wide rasterization) drawn with the true K fall between ray-cast pixels
    that see different surfaces, and the ray cast's surface boundaries have an edge point nearby."""
    from trumans_vision.calibrate.frames import SearchBox, render_camera, segment_frames
    from trumans_vision.release import TrumansRelease

    rel = TrumansRelease(video62.root)
    seg = rel.segments[0]
    frame = seg.start + 12
    Kr, size = render_camera(SearchBox(), (484, 648), 300.0)
    fe = segment_frames(rel, seg, np.array([frame]), Kr, size, body_model=rel.body_model(), cache={})[0]
    v, f, body = scene_and_body(video62.root, seg.name, frame)
    T = video62.cameras[seg.name][frame - seg.start]
    vc = v @ T[:3, :3].T + T[:3, 3]
    s = 0.25                                                         # a quarter-size ray cast (162 x 121)
    K = video62.video_K.copy()
    K[:2] *= s
    H, W = 121, 162
    depth, face = ray_cast(vc, f, K, H, W)
    tri = vc[f]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)

    def differs(i0, j0, i1, j1):
        """Two ray-cast pixels see different surfaces: a crease (> 20 deg) or a depth step (> 3 %)."""
        fa, fb = face[i0, j0], face[i1, j1]
        if fa < 0 or fb < 0:
            return fa != fb
        step = abs(depth[i0, j0] - depth[i1, j1]) > 0.03 * min(depth[i0, j0], depth[i1, j1])
        return step or abs(float(n[fa] @ n[fb])) < np.cos(np.radians(20))

    g = fe.geometry
    uv = g.points * [K[0, 0], K[1, 1]] + K[:2, 2]
    near_body = np.zeros((H, W), bool)
    bmask = (face >= 0) & body[np.maximum(face, 0)]
    for di in range(-3, 4):
        for dj in range(-3, 4):
            near_body |= np.roll(np.roll(bmask, di, 0), dj, 1)
    checked = hits = 0
    for (u, vv), nr in zip(uv, g.normals):
        a, b = np.array([u, vv]) - 0.75 * nr, np.array([u, vv]) + 0.75 * nr
        ia, ja, ib, jb = int(a[1]), int(a[0]), int(b[1]), int(b[0])
        if not (0 <= ia < H and 0 <= ib < H and 0 <= ja < W and 0 <= jb < W) or near_body[ia, ja] or near_body[ib, jb]:
            continue
        checked += 1
        hits += differs(ia, ja, ib, jb)
    assert checked > 300 and hits / checked > 0.95, (hits, checked)
    # the converse: the ray cast's static surface boundaries (away from the body, which is masked) have
    # one of our edge points within a pixel
    from scipy.spatial import cKDTree

    tree = cKDTree(uv)
    far = np.ones((H, W), bool)
    for di in range(-8, 9):
        for dj in range(-8, 9):
            far &= ~np.roll(np.roll(bmask, di, 0), dj, 1)
    found = total = 0
    for i in range(2, H - 2):
        for j in range(2, W - 2):
            if far[i, j] and far[i, j + 1] and differs(i, j, i, j + 1):
                total += 1
                found += tree.query([j + 1.0, i + 0.5], distance_upper_bound=1.0)[0] < 1.0
    assert total > 50 and found / total > 0.9, (found, total)


def _run(argv, capsys):
    from trumans_vision.cli import main

    code = main(argv)
    return code, capsys.readouterr().err.strip().splitlines()


@pytest.fixture(scope="module")
def broken(trumans_synth, tmp_path_factory):
    """A writable copy of the default synthetic release per bad-input case."""
    def make(name):
        return copy_release(trumans_synth.root, tmp_path_factory.mktemp(name) / "Data_release")
    return make


def test_a_release_without_videos_is_refused(broken, tmp_path, capsys):
    import shutil

    root = broken("novideo")
    shutil.rmtree(root / "video_render")
    out = tmp_path / "k.json"
    code, err = _run(["calibrate", str(root), str(out)], capsys)
    assert code == 2 and len(err) == 1 and "video_render" in err[0] and "no videos" in err[0]
    assert not out.exists()


def test_a_video_shorter_than_its_motion_is_refused(broken, tmp_path, capsys):
    import cv2

    root = broken("short")
    seg = "2099-01-01@10-00-02"
    p = root / "video_render" / f"{seg}.pkl.mp4"
    cap = cv2.VideoCapture(str(p))
    frames = [cap.read()[1] for _ in range(25)]
    cap.release()
    w = cv2.VideoWriter(str(p), cv2.VideoWriter_fourcc(*"mp4v"), 30, (648, 484))
    for fr in frames:
        w.write(fr)
    w.release()
    out = tmp_path / "k.json"
    code, err = _run(["calibrate", str(root), str(out)], capsys)
    assert code == 2 and len(err) == 1, err
    assert f"{seg}.pkl.mp4" in err[0] and "25 frames" in err[0] and f"segment {seg} needs frame 39" in err[0]
    assert not out.exists()


def test_a_corrupt_video_is_refused(broken, tmp_path, capsys):
    root = broken("corrupt")
    seg = "2099-01-01@10-00-01"
    p = root / "video_render" / f"{seg}.pkl.mp4"
    data = bytearray(p.read_bytes())
    p.write_bytes(bytes(data[:2000]) + bytes(np.random.default_rng(0).integers(0, 256, 5000, dtype=np.uint8)))
    out = tmp_path / "k.json"
    code, err = _run(["calibrate", str(root), str(out)], capsys)
    assert code == 2 and len(err) == 1 and f"{seg}.pkl.mp4" in err[0], err
    assert not out.exists()


def test_a_scene_mesh_with_no_usable_edges_in_view_is_refused(broken, tmp_path, capsys):
    from trumans_vision.io import write_obj
    from trumans_vision.release import TrumansRelease

    root = broken("noedges")
    rel = TrumansRelease(root)
    seg = rel.segments[1]                                     # the table room: only a bottle besides the mesh
    far = np.array([[100.0, 100.0, 100.0], [100.1, 100.0, 100.0], [100.0, 100.1, 100.0]], np.float32)
    write_obj(root / "Scene_mesh" / f"{seg.scene}.obj", far, np.array([[0, 1, 2]]))
    out = tmp_path / "k.json"
    code, err = _run(["calibrate", str(root), str(out), "--segments", seg.name, "--quiet"], capsys)
    assert code == 2 and len(err) == 1, err
    assert f"segment {seg.name}" in err[0] and f"{seg.scene}.obj" in err[0] and "0 of 8" in err[0]
    assert not out.exists()


def test_bad_arguments_are_one_line_errors(trumans_synth, tmp_path, capsys):
    out = tmp_path / "k.json"
    for argv, what in ((["--segments", "2099-01-01@10-00-01_augment1"], "augmented copy"),
                       (["--segments", "nope"], "unknown segment"), (["--fov-range", "80,40"], "fov range"),
                       (["--fov-range", "x"], "--fov-range"), (["--frames-per-segment", "0"], "frames_per_segment")):
        code, err = _run(["calibrate", str(trumans_synth.root), str(out), *argv], capsys)
        assert code == 2 and len(err) == 1 and what in err[0], (argv, err)
    assert not out.exists()


def test_the_intrinsics_file_formats(tmp_path):
    from trumans_vision._checks import DataError
    from trumans_vision.intrinsics import read_intrinsics

    K = [[500.0, 0.0, 330.0], [0.0, 501.0, 240.0], [0.0, 0.0, 1.0]]
    for i, body in enumerate(({"K": K}, K, {"fx": 500.0, "fy": 501.0, "cx": 330.0, "cy": 240.0})):
        p = tmp_path / f"k{i}.json"
        p.write_text(json.dumps(body))
        got, src = read_intrinsics(p, image_size=(484, 648))
        assert np.array_equal(got, np.array(K)) and src["kind"] == "file" and src["file"] == str(p.resolve())
    p = tmp_path / "sq.json"
    p.write_text(json.dumps({"fx": 500.0, "cx": 330.0, "cy": 240.0}))
    assert read_intrinsics(p)[0][1, 1] == 500.0
    cal = tmp_path / "cal.json"
    cal.write_text(json.dumps({"format": "trumans-vision-intrinsics", "K": K, "image_size": [484, 648],
                               "fov_x_deg": 65.8}))
    got, src = read_intrinsics(cal, image_size=(484, 648))
    assert src["kind"] == "calibrate" and src["fov_x_deg"] == 65.8
    bad = {"skew": {"K": [[500, 1, 330], [0, 500, 240], [0, 0, 1]]}, "neg": {"fx": -5, "cx": 1, "cy": 1},
           "outside": {"fx": 500, "cx": 900, "cy": 240}, "shape": {"K": [[1, 2], [3, 4]]}, "text": "hello",
           "nan": {"K": [[float("nan"), 0, 1], [0, 1, 1], [0, 0, 1]]}}
    for name, body in bad.items():
        p = tmp_path / f"{name}.json"
        p.write_text(json.dumps(body) if name != "text" else body)
        with pytest.raises(DataError, match=str(p)):
            read_intrinsics(p, image_size=(484, 648))
    with pytest.raises(DataError, match="calibrated for 648x484 videos, these are 324x242"):
        read_intrinsics(cal, image_size=(242, 324))
    with pytest.raises(FileNotFoundError):
        read_intrinsics(tmp_path / "none.json")
