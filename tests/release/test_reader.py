"""TrumansRelease on the synthetic release: exact recovery, scene lookup by name, chair slots and the
rotation convention, Euler tracks, actions, pickles, occupancy, video seeking, cameras, bad input."""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest
import torch

from trumans_vision._checks import DataError
from trumans_vision.body import rest_pelvis
from trumans_vision.cameras import (
    DEFAULT_K,
    cameras_for_views,
    ego_cameras,
    file_cameras,
    follow_cameras,
    orbit_cameras_for,
    parse_views,
    recover_video_camera,
    video_root_in_camera,
)
from trumans_vision.release import (
    GRID_SHAPE,
    PICKLE_KEYS,
    Action,
    TrumansRelease,
    apply_chair_matrix,
    base_name,
    chair_matrix_to_column,
    points_to_voxels,
)


@pytest.fixture(scope="module")
def rel(trumans_synth):
    return TrumansRelease(trumans_synth.root)


@pytest.fixture(scope="module")
def bm():
    from trumans_vision.body import BodyModel

    return BodyModel("smplx", gender="male")


def _pose(bm, params: dict, frames=None):
    p = {k: torch.as_tensor(np.asarray(v if frames is None else v[frames]), dtype=torch.float32)
         for k, v in params.items() if k in ("global_orient", "body_pose", "left_hand_pose", "right_hand_pose",
                                              "jaw_pose", "expression", "transl")}
    with torch.no_grad():
        out = bm(p)
    return out.vertices.numpy().astype(np.float64), out.joints.numpy().astype(np.float64)


def _copy(trumans_synth, tmp_path):
    dst = tmp_path / "Data_release"
    shutil.copytree(trumans_synth.root, dst)
    return dst


# ---- arrays, segments, scenes ------------------------------------------------------------------------
def test_arrays_recovered_exactly(rel, trumans_synth):
    for name, want in trumans_synth.arrays.items():
        got = rel.array(name)
        assert got.shape == want.shape, name
        if want.dtype.kind in "US":
            assert [str(x) for x in got] == [str(x) for x in want], name
        else:
            assert got.dtype == want.dtype, name
            np.testing.assert_array_equal(np.asarray(got), want, err_msg=name)
    assert isinstance(rel.array("human_pose"), np.memmap)  # numeric frame arrays are memory-mapped
    assert len(rel) == 120
    assert rel.human_joints.shape == (120, 24, 3)


def test_segments_and_base_names(rel, trumans_synth):
    segs = rel.segments
    assert [(s.name, s.base, s.start, s.stop) for s in segs] == [
        (d["name"], d["base"], d["start"], d["stop"]) for d in trumans_synth.segments]
    assert [s.is_augmented for s in segs] == [False, False, True]
    assert segs[2].name.endswith("_augment1") and segs[2].base == segs[0].name
    assert base_name("2023-02-12@22-16-01_augment12") == "2023-02-12@22-16-01"
    assert rel.segment_of(45).name == segs[1].name and rel.segment_of(0).name == segs[0].name
    with pytest.raises(KeyError, match="not in"):
        rel.segment("nope")


def test_scene_lookup_by_name_with_unsorted_scene_list(rel, trumans_synth):
    assert rel.scene_list == trumans_synth.scene_list
    assert sorted(rel.scene_list) != rel.scene_list  # the stored order is not the sorted order
    a, b = rel.segments[0], rel.segments[1]
    assert a.scene == rel.scene_list[0] and b.scene == rel.scene_list[1] == trumans_synth.table["scene"]
    top = trumans_synth.table["top"]
    vb, _ = rel.scene_mesh(b.scene)
    va, _ = rel.scene_mesh(a.scene)
    # only the table room has vertices at the table-top height
    assert np.isclose(vb[:, 1], top, atol=1e-5).sum() >= 4
    assert not np.isclose(va[:, 1], top, atol=1e-3).any()
    assert rel.scene_of_frame(b.start) == b.scene


# ---- chairs and the rotation convention ---------------------------------------------------------------
def test_chair_slots(rel, trumans_synth):
    a, b, aug = rel.segments
    got = {c.name: c.slot for c in rel.chairs(a.start)}
    assert got == {"chair_07": 1, "chair_03": 0}
    got = {c.name: c.slot for c in rel.chairs(aug.stop - 1)}
    assert got == {"chair_07(augment_1)": 1, "chair_03": 0}
    assert rel.chairs(b.start) == []
    for c in rel.chairs(a.start):
        np.testing.assert_allclose(c.transform, trumans_synth.chairs[c.name]["transform"], atol=1e-6)
        assert c.finite
    assert len(rel.nonfinite_chairs()) == 0
    # unused slots hold NaN (guarded, never used)
    assert np.isnan(np.asarray(rel.object_mat[a.start, 2:])).all()


def test_rotation_convention_hand_case():
    c, s = math.cos(math.pi / 2), math.sin(math.pi / 2)
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])  # Ry(90): +x -> -z
    M = np.eye(4)
    M[:3, :3] = R.T  # the official file layout stores R transposed
    M[:3, 3] = [1.0, 2.0, 3.0]
    p = np.array([[1.0, 0.0, 0.0]])
    np.testing.assert_allclose(apply_chair_matrix(p, M, "official"), [[1.0, 2.0, 2.0]], atol=1e-12)
    np.testing.assert_allclose(apply_chair_matrix(p, M, "column"), [[1.0, 2.0, 4.0]], atol=1e-12)
    T = chair_matrix_to_column(M, "official")
    np.testing.assert_allclose(T[:3, :3] @ p[0] + T[:3, 3], [1.0, 2.0, 2.0], atol=1e-12)
    with pytest.raises(ValueError, match="rotation"):
        chair_matrix_to_column(M, "transposed")


def test_rotation_convention_rejects_wrong_reading(trumans_synth, bm):
    """Official reading: the backrest is straight behind the seated pelvis; the column reading turns the
    chair by twice its yaw so the backrest ends up off to the side."""
    angles = {}
    for rotation in ("official", "column"):
        r = TrumansRelease(trumans_synth.root, rotation=rotation)
        a = r.segments[0]
        f = a.stop - 1
        chair = next(c for c in r.chairs(f) if c.name == "chair_07")
        shape = trumans_synth.chairs["chair_07"]["shape"]
        back_local = np.array([0.0, shape.seat_height + 0.2, -shape.seat_depth / 2])
        back = chair.transform[:3, :3] @ back_local + chair.transform[:3, 3]
        _, j = _pose(bm, r.body_params([f]))
        pelvis = j[0, 0]
        yaw = float(r.human_orient[f][1])  # heading-only orientation
        fwd = np.array([math.sin(yaw), 0.0, math.cos(yaw)])
        d = (back - pelvis)[[0, 2]]
        cosang = -(d @ fwd[[0, 2]]) / np.linalg.norm(d)
        angles[rotation] = math.degrees(math.acos(np.clip(cosang, -1, 1)))
    assert angles["official"] < 10.0
    assert angles["column"] > 30.0


# ---- object tracks, actions, bad frames -----------------------------------------------------------------
def test_euler_tracks(rel, trumans_synth):
    a, b, aug = rel.segments
    tracks = rel.object_tracks(a.name)
    assert set(tracks) == {"vase_01"}
    v = tracks["vase_01"]
    assert v.location.shape == (40, 3) and v.rotation.shape == (40, 3)
    o = trumans_synth.objects["vase_01"]
    np.testing.assert_allclose(v.location[0], o["location"], atol=1e-6)
    np.testing.assert_allclose(v.rotation[-1], o["rotation"], atol=1e-6)
    # xyz extrinsic (R = Rz Ry Rx): the tipped vase's axis (object +y) lies flat at heading 0.6 rad
    T = v.matrices()[0]
    axis = T[:3, :3] @ np.array([0.0, 1.0, 0.0])
    np.testing.assert_allclose(axis, [math.sin(0.6), 0.0, math.cos(0.6)], atol=1e-6)
    # and it rests on the floor: the lowest mesh vertex is at y = 0
    mv, _ = rel.object_mesh("vase_01")
    world = mv @ T[:3, :3].T + T[:3, 3]
    assert abs(world[:, 1].min()) < 1e-3
    assert set(rel.object_tracks(b.name)) == {"bottle_01"}
    with pytest.raises(KeyError, match="original segments"):
        rel.object_tracks(aug.name)


def test_actions(rel, trumans_synth):
    a, b, aug = rel.segments
    pa = trumans_synth.segments[0]["phases"]
    assert rel.actions(a.name) == [Action(0, pa["walk"][1] - 1, "walk towards the chair"),
                                   Action(pa["sit_down"][0], 39, "sit down on the chair")]
    assert rel.actions(aug.name) == rel.actions(a.name)  # augmented copies use the base's file
    assert rel.actions(b.name)[0].text.startswith("put the right hand on the table")
    assert rel.actions("2000-01-01@00-00-00") == [] and not rel.has_actions("2000-01-01@00-00-00")


def test_bad_frames_and_action_labels(rel):
    np.testing.assert_array_equal(rel.bad_frames, [45, 90])
    assert rel.is_bad([44, 45, 90]).tolist() == [False, True, True]
    al = rel.action_labels(np.arange(len(rel)))
    assert al.shape == (120, 10)
    on = al[:, 7] > 0
    assert on.sum() > 0 and np.all(al[on, 7] >= 1) and np.all(al[on, 7] <= 2)
    assert np.all(rel.segment_of(int(np.flatnonzero(on)[0])).name == rel.segments[1].name)
    np.testing.assert_array_equal(np.delete(al, 7, axis=1), 0)
    assert set(rel.norm) == {"mean", "std"} and rel.norm["mean"].shape == (72,)


# ---- pickles ------------------------------------------------------------------------------------------
def test_pickles_have_the_real_layout(rel):
    a = rel.segments[0]
    for in_cam in (False, True):
        d = rel.smplx_result(a.name, in_cam=in_cam)
        assert set(d) == set(PICKLE_KEYS)
        assert d["betas"].shape == (0,) and d["gender"] == ""
        for k in PICKLE_KEYS[:-1]:
            assert d[k].dtype == np.float32, k
        assert d["body_pose"].shape == (40, 63) and d["final_steps"].shape == (40,)
    w = rel.smplx_result(a.name)
    np.testing.assert_array_equal(w["body_pose"], rel.human_pose[a.start:a.stop])
    np.testing.assert_array_equal(w["transl"], rel.human_transl[a.start:a.stop])
    # an augmented segment falls back to its base's pickles
    assert rel.pickle_path(rel.segments[2].name) == rel.pickle_path(a.name)


def test_human_joints_are_the_posed_body(rel, bm):
    fr = np.arange(0, 120, 7)
    _, j = _pose(bm, rel.body_params(fr))
    ids = list(range(22)) + [25, 40]
    np.testing.assert_allclose(rel.human_joints[fr], j[:, ids], atol=1e-5)


# ---- occupancy ------------------------------------------------------------------------------------------
def test_points_to_voxels_hand_cases():
    idx, inb = points_to_voxels(np.array([[-3.0, 0.0, -4.0], [2.999, 1.999, 3.999], [0.01, 0.01, 0.01],
                                          [3.0, 0.5, 0.0], [0.0, -0.01, 0.0]]))
    assert idx[:3].tolist() == [[0, 0, 0], [299, 99, 399], [150, 0, 200]]
    assert inb.tolist() == [True, True, True, False, False]


def test_occupancy_grids(rel, trumans_synth):
    a, b = rel.segments[0].scene, rel.segments[1].scene
    g = rel.occupancy(a)
    assert g.shape == GRID_SHAPE and g.dtype == bool
    t = trumans_synth.table
    inside_table = [(t["x"][0] + t["x"][1]) / 2, t["top"] - 0.02, (t["z"][0] + t["z"][1]) / 2]
    pts = np.array([[2.55, 1.0, 0.0], [0.0, 1.0, 0.0], inside_table])
    assert rel.occupied(a, pts).tolist() == [True, False, False]
    assert rel.occupied(b, pts).tolist() == [True, False, True]


# ---- video ------------------------------------------------------------------------------------------
def test_video_sequential_and_seeking(rel):
    a = rel.segments[0]
    with rel.video(a.name) as vr:
        assert vr.size == (648, 484) and abs(vr.fps - 30.0) < 1e-6
        seq = list(vr.frames())
        assert len(seq) == 40 and seq[0].shape == (484, 648, 3) and seq[0].dtype == np.uint8
        for i in (33, 2, 39, 17, 18, 0, 25):
            np.testing.assert_array_equal(vr.read(i), seq[i])
        with pytest.raises(DataError, match="frame 40"):
            vr.read(40)
    with rel.video(a.name) as vr:  # every jump seeks (no forward decoding), each seek verified
        vr.max_skip = 0
        for i in (30, 5, 38, 12):
            np.testing.assert_array_equal(vr.read(i), seq[i])
        assert vr.seeks_verified + vr.seek_fallbacks == 4
        np.testing.assert_array_equal(np.stack(list(vr.frames(36, 39))), np.stack(seq[36:39]))
        assert len(list(vr.frames(37))) == 3 and list(vr.frames(5, 5)) == []
        vr._fallback(20)  # the path taken when a seek lands elsewhere: reopen, decode forward
        np.testing.assert_array_equal(vr._decode(20), seq[20])
        assert vr._timestamp_ok(20) and not vr._timestamp_ok(21)
    assert rel.video_path(rel.segments[2].name) == rel.video_path(a.name)


# ---- cameras ---------------------------------------------------------------------------------------
def test_recover_video_camera_inverts_the_root_transform():
    rng = np.random.default_rng(1)
    from scipy.spatial.transform import Rotation

    Tn = 6
    W = np.tile(np.eye(4), (Tn, 1, 1))
    W[:, :3, :3] = Rotation.random(Tn, random_state=2).as_matrix()
    W[:, :3, 3] = rng.normal(size=(Tn, 3))
    ow, tw = rng.normal(size=(Tn, 3)), rng.normal(size=(Tn, 3))
    j0 = np.array([0.003, -0.35, 0.012])
    oc, tc = video_root_in_camera(ow, tw, W, j0)
    np.testing.assert_allclose(recover_video_camera(ow, tw, oc, tc, j0), W, atol=1e-10)
    # ignoring the rest pelvis (rotating about the origin) is the wrong reading
    assert np.abs(recover_video_camera(ow, tw, oc, tc, np.zeros(3)) - W).max() > 1e-2


def test_recovered_camera_reproduces_the_in_camera_root(rel, trumans_synth, bm):
    for seg in rel.segments[:2]:
        cams = follow_cameras(rel, seg.name)
        assert cams.world_to_cam.shape == (40, 4, 4)
        np.testing.assert_allclose(cams.K, DEFAULT_K)
        np.testing.assert_allclose(cams.world_to_cam, trumans_synth.cameras[seg.name], atol=2e-5)
        w = rel.smplx_result(seg.name)
        c = rel.smplx_result(seg.name, in_cam=True)
        _, jw = _pose(bm, w)
        _, jc = _pose(bm, c)
        Tw = cams.world_to_cam
        pw = np.einsum("tij,tj->ti", Tw[:, :3, :3], jw[:, 0]) + Tw[:, :3, 3]

        def proj(p):
            return p[:, :2] / p[:, 2:] * DEFAULT_K[0, 0] + DEFAULT_K[:2, 2]

        err = np.linalg.norm(proj(pw) - proj(jc[:, 0]), axis=1)
        assert err.max() < 0.1, err.max()
    j0 = rest_pelvis("smplx", "male")
    assert j0.shape == (3,)


def test_view_specs():
    v = parse_views("follow, ego,orbit:4")
    assert [n for s in v for n in s.names] == ["follow", "ego", "orbit_0", "orbit_1", "orbit_2", "orbit_3"]
    for bad, msg in (("follow,side", "unknown view 'side'"), ("orbit:x", "orbit needs"), ("", "no view"),
                     ("ego,ego", "named twice"), ("file:", "unknown view")):
        with pytest.raises(ValueError, match=msg):
            parse_views(bad)


def test_orbit_ego_and_file_rigs(rel, bm, tmp_path):
    b = rel.segments[1]
    orbit = orbit_cameras_for(rel, b.name, 4, radius=2.0, height=1.5, keep_inside=False)  # the nominal ring
    centre = np.asarray(rel.human_joints[b.start:b.stop, 0], np.float64).mean(0)
    for c in orbit:
        T = c.world_to_cam[0]
        eye = -T[:3, :3].T @ T[:3, 3]
        assert abs(np.linalg.norm((eye - centre)[[0, 2]]) - 2.0) < 1e-9 and abs(eye[1] - 1.5) < 1e-9
        p = T[:3, :3] @ centre + T[:3, 3]
        np.testing.assert_allclose(p[:2] / p[2] * 414.70108 + [324, 242], [324, 242], atol=1e-6)
    ego = ego_cameras(rel, b.name, body_model=bm, offset=(0.0, 0.0, 0.0))
    _, j = _pose(bm, rel.body_params(np.arange(b.start, b.stop)))
    eyes = -np.einsum("tji,tj->ti", ego.world_to_cam[:, :3, :3], ego.world_to_cam[:, :3, 3])
    np.testing.assert_allclose(eyes, j[:, 15], atol=1e-4)  # at the head joint
    z = ego.world_to_cam[:, 2, :3]  # camera forward in world
    assert (z[:10] @ np.array([1.0, 0.0, 0.0])).min() > 0.9  # segment B walks along +x
    ego2 = ego_cameras(rel, b.name, body_model=bm)  # default: in front of the eyes
    eyes2 = -np.einsum("tji,tj->ti", ego2.world_to_cam[:, :3, :3], ego2.world_to_cam[:, :3, 3])
    d = eyes2 - eyes
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), math.hypot(0.09, 0.12), atol=1e-6)
    assert ((d * z).sum(1) > 0.11).all()  # mostly forward along the view axis
    # the head joint itself is behind the default ego camera: negative depth
    pz = np.einsum("tj,tj->t", ego2.world_to_cam[:, 2, :3], j[:, 15]) + ego2.world_to_cam[:, 2, 3]
    assert (pz < -0.1).all()
    # file rig: one fixed camera broadcast to every frame
    Tf = orbit[0].world_to_cam[0]
    np.savez(tmp_path / "cams.npz", K=DEFAULT_K, world_to_cam=Tf)
    fc = file_cameras(tmp_path / "cams.npz", rel, b.name)
    assert fc.name == "file_cams" and fc.world_to_cam.shape == (40, 4, 4)
    np.testing.assert_allclose(fc.world_to_cam[7], Tf)
    np.savez(tmp_path / "bad.npz", K=DEFAULT_K, world_to_cam=np.zeros((3, 4, 4)))
    with pytest.raises(DataError, match="bad.npz: world_to_cam"):
        file_cameras(tmp_path / "bad.npz", rel, b.name)
    allc = cameras_for_views(rel, b.name, f"follow,ego,orbit:2,file:{tmp_path / 'cams.npz'}", body_model=bm)
    assert list(allc) == ["follow", "ego", "orbit_0", "orbit_1", "file_cams"]


# ---- bad input ---------------------------------------------------------------------------------------
def _info(root, capsys):
    from trumans_vision.cli import main

    code = main(["info", str(root)])
    return code, capsys.readouterr().out


def test_info_on_the_good_release(trumans_synth, capsys):
    code, out = _info(trumans_synth.root, capsys)
    assert code == 0, out
    assert "0 error(s)" in out and "3 segments (1 augmented)" in out


def test_missing_scene_file(trumans_synth, tmp_path, capsys):
    root = _copy(trumans_synth, tmp_path)
    scene = trumans_synth.scene_list[1]
    (root / "Scene" / f"{scene}.npy").unlink()
    r = TrumansRelease(root)
    with pytest.raises(FileNotFoundError, match=f"Scene/{scene}.npy: scene occupancy grid not found"):
        r.occupancy(r.segments[1].scene)
    code, out = _info(root, capsys)
    assert code == 1 and f"error: {root / 'Scene' / scene}.npy: occupancy grid missing" in out


def test_truncated_video(trumans_synth, tmp_path, capsys):
    root = _copy(trumans_synth, tmp_path)
    seg = trumans_synth.segments[0]["name"]
    p = root / "video_render" / f"{seg}.pkl.mp4"
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    r = TrumansRelease(root)
    with pytest.raises(DataError, match=f"{seg}.pkl.mp4: "):
        with r.video(seg) as vr:
            for _ in vr.frames(0, 40):
                pass
    code, out = _info(root, capsys)
    assert code == 1 and f"{seg}.pkl.mp4" in out and "error:" in out


def test_nan_transform(trumans_synth, tmp_path, capsys):
    root = _copy(trumans_synth, tmp_path)
    m = np.load(root / "object_mat.npy")
    m[10, 1, 0, 0] = np.nan
    np.save(root / "object_mat.npy", m)
    r = TrumansRelease(root)
    with pytest.raises(DataError, match=r"object_mat.npy: non-finite transform at frame 10 slot 1 \(chair_07\)"):
        r.chairs(10, strict=True)
    c = {c.name: c for c in r.chairs(10)}
    assert not c["chair_07"].finite and c["chair_03"].finite
    np.testing.assert_array_equal(r.nonfinite_chairs(), [[10, 1]])
    code, out = _info(root, capsys)
    assert code == 1 and "object_mat.npy: 1 non-finite transform(s) of present chairs, first at frame 10 slot 1" in out


def test_missing_and_truncated_arrays(trumans_synth, tmp_path, capsys):
    root = _copy(trumans_synth, tmp_path)
    (root / "human_pose.npy").unlink()
    p = root / "human_joints.npy"
    p.write_bytes(p.read_bytes()[:-100])
    r = TrumansRelease(root)
    with pytest.raises(FileNotFoundError, match="human_pose.npy: file not found"):
        r.array("human_pose")
    with pytest.raises(DataError, match="human_joints.npy: truncated"):
        r.array("human_joints")
    code, out = _info(root, capsys)
    assert code == 1 and "human_pose.npy: missing" in out and "human_joints.npy: truncated" in out
    np.save(root / "human_orient.npy", np.zeros((119, 3), np.float32))  # one frame short
    code, out = _info(root, capsys)
    assert code == 1 and "frame arrays disagree with seg_name.npy (120 frames): human_orient 119" in out
    with pytest.raises(FileNotFoundError, match="TRUMANS release folder not found"):
        TrumansRelease(tmp_path / "nowhere")
    from trumans_vision.cli import main

    assert main(["info", str(tmp_path / "nowhere")]) == 2
    assert "nowhere: TRUMANS release folder not found" in capsys.readouterr().err


def test_release_pickles_cleanly_for_workers(rel):
    import pickle

    _ = rel.human_pose
    r2 = pickle.loads(pickle.dumps(rel))
    assert r2._arrays == {} and len(r2) == len(rel) and "frames=120, segments=3" in repr(r2)


def test_posed_objects(rel, trumans_synth):
    a, b, aug = rel.segments
    objs = {o.name: o for o in rel.posed_objects(a.stop - 1)}
    assert set(objs) == {"chair_07", "chair_03", "vase_01"}
    assert [objs[n].kind for n in ("chair_07", "vase_01")] == ["chair", "object"]
    shape = trumans_synth.chairs["chair_07"]["shape"]
    seat = objs["chair_07"].vertices
    assert abs(np.sort(seat[:, 1])[-1] - (shape.seat_height + shape.back_height)) < 1e-5  # backrest top
    assert set(o.name for o in rel.posed_objects(aug.start)) == {"chair_07(augment_1)", "chair_03", "vase_01"}
    (bottle,) = rel.posed_objects(b.start + 3)
    assert bottle.name == "bottle_01"
    assert abs(bottle.vertices[:, 1].min() - trumans_synth.table["top"]) < 1e-5  # stands on the table


def test_object_arrays_and_plain_pickles_are_read_safely(tmp_path):
    """Real-release variants: str arrays stored as pickled object arrays, Object_pose as a plain pickle."""
    import pickle

    root = tmp_path / "rel"
    root.mkdir()
    names = np.array(["s1", "s1", "s2_augment3", "s2_augment3", "s2_augment3"], dtype=object)
    np.save(root / "seg_name.npy", names, allow_pickle=True)
    np.save(root / "scene_list.npy", np.array(["zz-copy", "aa"], dtype=object), allow_pickle=True)
    np.save(root / "scene_flag.npy", np.array([1, 1, 0, 0, 0]))
    r = TrumansRelease(root)
    assert [(s.name, s.base, s.start, s.stop, s.scene) for s in r.segments] == [
        ("s1", "s1", 0, 2, "aa"), ("s2_augment3", "s2", 2, 5, "zz-copy")]
    (root / "Object_all" / "Object_pose").mkdir(parents=True)
    (root / "Object_all" / "Object_pose" / "s1.npy").write_bytes(pickle.dumps(
        {"cup": {"location": np.zeros((2, 3)), "rotation": np.array([[0.0, 0.0, np.pi / 2]] * 2)}}))
    tr = r.object_tracks("s1")["cup"]
    np.testing.assert_allclose(tr.matrices()[0, :3, :3] @ [1.0, 0, 0], [0, 1.0, 0], atol=1e-12)  # Rz(90)
    # a pickle that asks for code is refused, naming the file
    (root / "Object_all" / "Object_pose" / "s1.npy").write_bytes(pickle.dumps({"x": print}))
    with pytest.raises(DataError, match="s1.npy: refused to load global builtins.print"):
        r.object_tracks("s1")
    (root / "Actions").mkdir()
    (root / "Actions" / "s1.txt").write_text("0\t5\tpick up the cup\r\n\n7 9 no tabs\n")
    with pytest.raises(DataError, match=r"Actions/s1.txt:3: expected 'start<TAB>end<TAB>text'"):
        r.actions("s1")
    (root / "Actions" / "s1.txt").write_text("0\t5\tpick up the cup\r\n12\t30\tput\tit down\n")
    assert r.actions("s1") == [Action(0, 5, "pick up the cup"), Action(12, 30, "put\tit down")]
    assert r.actions("s2_augment3") == [] and not r.has_actions("s2")


def test_truncated_pickle(trumans_synth, tmp_path, capsys):
    root = _copy(trumans_synth, tmp_path)
    seg = trumans_synth.segments[1]["name"]
    p = root / "smplx_result_in_cam" / f"{seg}_smplx_results.pkl"
    p.write_bytes(p.read_bytes()[:5000])
    r = TrumansRelease(root)
    with pytest.raises(DataError, match=f"{seg}_smplx_results.pkl: not a readable pickle"):
        follow_cameras(r, seg)
    code, out = _info(root, capsys)
    assert code == 1 and f"error: {p}: not a readable pickle" in out
    from trumans_vision.cli import main

    assert main(["info", "--quick", str(root)]) == 0  # --quick only checks presence
