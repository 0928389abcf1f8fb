"""The synthetic release: every file of the official layout, plausible bodies (planted feet, seated on
the seat, hand on the table), watertight pieces, the video from the follow camera, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from trumans_vision.release import TrumansRelease
from trumans_vision.synthetic import shapes as sc
from trumans_vision.synthetic import synth_release


@pytest.fixture(scope="module")
def rel(trumans_synth):
    return TrumansRelease(trumans_synth.root)


@pytest.fixture(scope="module")
def posed(rel):
    """World vertices (N, V, 3) and joints of every frame, posed from the frame arrays."""
    from trumans_vision.body import BodyModel, body_part_vertices

    bm = BodyModel("smplx", gender="male")
    p = {k: torch.as_tensor(v) for k, v in rel.body_params(np.arange(len(rel))).items() if k != "betas"}
    with torch.no_grad():
        out = bm(p)
    parts = {k: np.asarray(v) for k, v in body_part_vertices("smplx").items()}
    return out.vertices.numpy().astype(np.float64), out.joints.numpy().astype(np.float64), parts


def test_every_file_of_the_layout(trumans_synth):
    root = trumans_synth.root
    names = [s["name"] for s in trumans_synth.segments]
    for f in ("human_pose", "human_orient", "human_transl", "left_hand_pose", "right_hand_pose", "human_joints",
              "seg_name", "frame_id", "scene_list", "scene_flag", "object_list", "object_flag", "object_mat",
              "bad_frames", "action_label", "idx_start", "norm", "betas"):
        assert (root / f"{f}.npy").is_file(), f
    for seg in names[:2]:
        for folder in ("smplx_result", "smplx_result_in_cam"):
            assert (root / folder / f"{seg}_smplx_results.pkl").is_file()
        assert (root / "Actions" / f"{seg}.txt").is_file()
        assert (root / "video_render" / f"{seg}.pkl.mp4").is_file()
        assert (root / "Object_all" / "Object_pose" / f"{seg}.npy").is_file()
    for scene in trumans_synth.scene_list:
        for p in (f"Scene/{scene}.npy", f"Scene_mesh/{scene}.obj", f"Scene_occ_render/{scene}.png",
                  f"Recordings_blend/{scene}/README.txt"):
            assert (root / p).is_file(), p
    assert len(trumans_synth.object_list) == 35
    for name in trumans_synth.object_list:
        assert (root / "Object_chairs" / "Object" / f"{name}.npy").is_file()
        assert (root / "Object_chairs" / "Object_mesh" / f"{name}.obj").is_file()
    for name in ("vase_01", "bottle_01"):
        assert (root / "Object_all" / "Object_mesh" / f"{name}.obj").is_file()


def test_closed_outward_pieces():
    for p in sc.room_pieces((-2.0, 2.0), (-1.0, 1.0)) + sc.chair_pieces(sc.ChairShape()) + [
            sc.cylinder("c", [0, 0, 0], 0.1, 0.3)]:
        e = np.sort(np.concatenate([p.faces[:, [0, 1]], p.faces[:, [1, 2]], p.faces[:, [2, 0]]]), axis=1)
        _, counts = np.unique(e, axis=0, return_counts=True)
        assert (counts == 2).all(), p.name  # every edge shared by exactly two faces: closed
        t = p.vertices[p.faces]
        vol = np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6
        assert vol > 0, p.name  # outward orientation
    b = sc.box("b", [0, 0, 0], [1.0, 2.0, 3.0])
    t = b.vertices[b.faces]
    assert abs(np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6 - 6.0) < 1e-12


def test_occupancy_voxels_hand_case():
    g = sc.occupancy_from_boxes([([0.0, 0.0, 0.0], [0.1, 0.04, 0.02])])
    assert g.shape == (300, 100, 400) and g.sum() == 5 * 2 * 1
    assert g[150:155, 0:2, 200].all() and not g[155, 0, 200] and not g[149, 0, 200]


def test_feet_planted_while_standing(rel, posed, trumans_synth):
    v, _, parts = posed
    soles = np.concatenate([parts["left_foot_sole"], parts["right_foot_sole"]])
    low = v[:, soles, 1].min(axis=1)
    np.testing.assert_allclose(low, 0.0, atol=1e-4)  # the lowest sole vertex is on the floor in every frame
    b = trumans_synth.segments[1]
    for name in ("stand", "reach", "touching"):
        a, z = b["phases"][name]
        for side in ("left_foot_sole", "right_foot_sole"):
            assert v[b["start"] + a:b["start"] + z, parts[side], 1].min(axis=1).max() < 0.01, (name, side)


def test_seated_on_the_seat(rel, posed, trumans_synth):
    v, j, parts = posed
    a = trumans_synth.segments[0]
    chair = trumans_synth.chairs["chair_07"]
    T, shape = chair["transform"], chair["shape"]
    f = a["stop"] - 1
    local = (v[f] - T[:3, 3]) @ T[:3, :3]  # world -> chair frame
    seat_ids = np.concatenate([parts["buttocks"], parts["left_thigh"], parts["right_thigh"]])
    on_seat = (np.abs(local[seat_ids, 0]) < shape.seat_width / 2) & (np.abs(local[seat_ids, 2]) < shape.seat_depth / 2)
    near = np.abs(local[seat_ids, 1] - shape.seat_height) < 0.02
    assert (on_seat & near).sum() >= max(10, 0.05 * len(seat_ids))  # buttocks and thighs touch the seat top
    assert local[seat_ids, 1].min() > shape.seat_height - 1e-4  # and do not sink into it
    soles = np.concatenate([parts["left_foot_sole"], parts["right_foot_sole"]])
    assert v[f, soles, 1].min() < 1e-4 and v[f, parts["left_foot_sole"], 1].min() < 0.02  # feet on the floor
    assert v[f, parts["head"], 1].min() > shape.seat_height + 0.4
    # no body vertex inside any piece of the chair (seat, legs, backrest) in any frame of the segment
    seg_local = (v[a["start"]:a["stop"]] - T[:3, 3]) @ T[:3, :3]
    for piece in sc.chair_pieces(shape):
        lo, hi = piece.box
        inside = np.all((seg_local > lo + 1e-4) & (seg_local < hi - 1e-4), axis=-1)
        assert not inside.any(), (piece.name, np.flatnonzero(inside.any(axis=1)))
    # and every vertex of every frame stays inside the room (x, z in [-2.5, 2.5] / [-3, 3])
    assert np.abs(v[..., 0]).max() < 2.5 and np.abs(v[..., 2]).max() < 2.5


def test_hand_on_the_table(rel, posed, trumans_synth):
    v, _, parts = posed
    b = trumans_synth.segments[1]
    t = trumans_synth.table
    a, z = b["phases"]["touching"]
    hand = v[b["start"] + a:b["start"] + z, parts["right_hand"]]
    np.testing.assert_allclose(hand[..., 1].min(axis=1), t["top"], atol=1e-4)
    c = hand[-1].mean(0)
    assert t["x"][0] < c[0] < t["x"][1] and t["z"][0] < c[2] < t["z"][1]
    seg = v[b["start"]:b["stop"]]
    inside = ((seg[..., 0] > t["x"][0]) & (seg[..., 0] < t["x"][1]) & (seg[..., 2] > t["z"][0])
              & (seg[..., 2] < t["z"][1]) & (seg[..., 1] < t["top"] - 1e-4))
    assert not inside.any()  # the body never passes through the table


def test_video_is_rendered_from_the_follow_camera(rel, posed, trumans_synth):
    from trumans_vision.synthetic.layout import COLORS

    _, j, _ = posed
    for seg in trumans_synth.segments[:2]:
        W = trumans_synth.cameras[seg["name"]]
        with rel.video(seg["name"]) as vr:
            assert vr.count_frames() == 40 and vr.size == (648, 484)
            for t in (0, 20, 39):
                img = vr.read(t).astype(np.float64) / 255
                p = W[t, :3, :3] @ j[seg["start"] + t, 3] + W[t, :3, 3]  # spine1: inside the torso
                u, w = (p[:2] / p[2] * 414.70108 + [324.0, 242.0]).astype(int)
                patch = img[w - 1:w + 2, u - 1:u + 2].reshape(-1, 3)
                # body colour (shaded) = skin albedo times a factor in [0.25, 1]: hue ratios survive
                albedo = np.array(COLORS["body"])
                ratio = patch.mean(0) / albedo
                assert ratio.max() - ratio.min() < 0.12 and ratio.mean() > 0.2, (seg["name"], t, patch.mean(0))


def test_deterministic_for_a_seed(tmp_path, trumans_synth):
    a = synth_release(tmp_path / "a", frames=30, seed=3, video=False)
    b = synth_release(tmp_path / "b", frames=30, seed=3, video=False)
    c = trumans_synth  # seed 0
    for f in ("human_pose.npy", "human_transl.npy", "object_mat.npy", "scene_list.npy",
              "smplx_result_in_cam/2099-01-01@10-00-01_smplx_results.pkl", "Object_chairs/Object/chair_11.npy"):
        assert (a.root / f).read_bytes() == (b.root / f).read_bytes(), f
    assert (a.root / "scene_list.npy").read_bytes() != (c.root / "scene_list.npy").read_bytes()
    with pytest.raises(FileExistsError, match="already holds a release"):
        synth_release(tmp_path / "a", frames=30, seed=3, video=False)
    (tmp_path / "e").mkdir()
    (tmp_path / "e" / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="exists and is not empty"):
        synth_release(tmp_path / "e", frames=30, video=False)
    # a failing run leaves neither a partial folder nor damage to the release already there
    before = (a.root / "human_pose.npy").read_bytes()
    with pytest.raises(ValueError, match="frames"):
        synth_release(tmp_path / "a", frames=12, overwrite=True)
    assert (a.root / "human_pose.npy").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "b", "e"]
    d = synth_release(tmp_path / "a", frames=31, seed=3, video=False, overwrite=True)
    assert d.root == tmp_path / "a" and np.load(d.root / "human_pose.npy").shape == (93, 63)
    with pytest.raises(ValueError, match="frames"):
        synth_release(tmp_path / "d", frames=10)


def test_synth_cli(tmp_path, capsys):
    from trumans_vision.cli import main

    assert main(["synth", str(tmp_path / "r"), "--frames", "30", "--no-video"]) == 0
    out = capsys.readouterr().out
    assert "90 frames, 3 segments, 2 scenes" in out
    assert main(["synth", str(tmp_path / "r"), "--frames", "30"]) == 2  # exists: one-line error
    assert "already holds a release" in capsys.readouterr().err
    assert math.isfinite(float(np.load(tmp_path / "r" / "human_transl.npy").sum()))
