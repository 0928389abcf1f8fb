"""Orbit cameras stay inside the scene: Moller-Trumbore ray casts against the scene mesh and the posed
objects pull a camera in front of the first surface between it and the person."""

from __future__ import annotations

import logging
import math
import shutil

import numpy as np
import pytest

from trumans_vision.cameras import (
    ORBIT_MARGIN,
    ORBIT_MIN_DISTANCE,
    orbit_cameras_for,
    pull_in_eyes,
)
from trumans_vision.geometry import ray_mesh_hits
from trumans_vision.io import write_obj
from trumans_vision.release import TrumansRelease

_CUBE_V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float)
_CUBE_F = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                    [3, 7, 6], [3, 6, 2], [0, 4, 7], [0, 7, 3], [1, 2, 6], [1, 6, 5]], np.int64)


def box_mesh(lo, hi):
    """Closed box (8 vertices, 12 triangles) from corner ``lo`` to ``hi``."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return lo + _CUBE_V * (hi - lo), _CUBE_F.copy()


def merge(*meshes):
    vs, fs, n = [], [], 0
    for v, f in meshes:
        vs.append(v)
        fs.append(f + n)
        n += len(v)
    return np.concatenate(vs), np.concatenate(fs)


def eye_of(T):
    return -T[:3, :3].T @ T[:3, 3]


def test_ray_mesh_hits_distances_and_chunking():
    v, f = box_mesh([-2, 0, -2], [2, 3, 2])  # room 4 m wide, 3 m high
    o = np.array([[0.0, 1.0, 0.0]] * 4 + [[0.0, 1.0, 5.0]])
    d = np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0], [0.6, 0.0, 0.8], [0, 0, 1]], float)
    want = [2.0, 2.0, 2.0, 2.0 / 0.8, np.inf]  # the last starts outside, pointing away
    for chunk in (1, 5, 65536):
        np.testing.assert_allclose(ray_mesh_hits(o, d, v, f, chunk=chunk), want, rtol=1e-12)
    # direction length scales t; t_min / t_max select hits
    np.testing.assert_allclose(ray_mesh_hits(o[:1], 2 * d[:1], v, f), [1.0])
    assert ray_mesh_hits(o[:1], d[:1], v, f, t_max=1.9)[0] == np.inf
    o2 = np.array([[0.0, 1.0, 5.0]])
    np.testing.assert_allclose(ray_mesh_hits(o2, [[0, 0, -1]], v, f), [3.0])  # from outside: the near face
    np.testing.assert_allclose(ray_mesh_hits(o2, [[0, 0, -1]], v, f, t_min=3.5), [7.0])  # then the far one


def test_pull_in_eyes_box_room_hand_computed():
    v, f = box_mesh([-2, 0, -2], [2, 3, 2])
    c = np.array([0.0, 1.0, 0.0])
    a = 2 * np.pi * np.arange(3) / 3  # 0, 120, 240 degrees from +z
    eyes = np.stack([3 * np.sin(a), np.full(3, 1.6), 3 * np.cos(a)], 1)
    new, dist, blocked = pull_in_eyes(c, eyes, v, f)
    L = math.sqrt(3**2 + 0.6**2)  # nominal distance, 3.0594 m
    # camera 0 meets z = 2 after 2 m horizontally; cameras 1, 2 meet x = +-2 after 2 / sin 60 m
    t_wall = np.array([2.0, 2.0 / math.sin(math.radians(60)), 2.0 / math.sin(math.radians(60))]) * L / 3
    np.testing.assert_allclose(dist, t_wall - 0.15, atol=1e-9)  # 1.8896, 2.2051, 2.2051
    np.testing.assert_allclose(dist, [1.889608, 2.205136, 2.205136], atol=1e-6)
    assert not blocked.any()
    np.testing.assert_allclose(new, c + (eyes - c) / L * dist[:, None], atol=1e-12)


def test_pull_in_eyes_blocked_and_near_obstacles():
    room = box_mesh([-2, 0, -2], [2, 3, 2])
    c = np.array([1.6, 1.0, 0.0])
    eyes = np.array([[4.6, 1.0, 0.0], [-1.4, 1.0, 0.0]])  # 3 m along +x and -x
    new, dist, blocked = pull_in_eyes(c, eyes, *room)
    # +x: the wall is 0.4 m away, closer than min_distance + margin: kept at min_distance, reported
    # -x: the wall x = -2 is 3.6 m away, beyond the camera: unchanged
    np.testing.assert_allclose(dist, [ORBIT_MIN_DISTANCE, 3.0])
    np.testing.assert_array_equal(blocked, [True, False])
    np.testing.assert_allclose(new, [[2.4, 1.0, 0.0], [-1.4, 1.0, 0.0]])
    # a thin panel (a chair backrest) 0.3 m from the centre, then the room wall at 2 m: the camera goes in
    # front of the wall (a surface within min_distance cannot be avoided), and is reported blocked
    panel = box_mesh([-0.5, 0.0, 0.3], [0.5, 2.0, 0.35])
    v, f = merge(room, panel)
    new, dist, blocked = pull_in_eyes([0.0, 1.0, 0.0], [[0.0, 1.0, 3.0]], v, f)
    np.testing.assert_allclose(dist, [2.0 - ORBIT_MARGIN])
    assert blocked.tolist() == [True]
    with pytest.raises(ValueError, match="sits at the centre"):
        pull_in_eyes([0, 1, 0], [[0, 1, 0]], v, f)


@pytest.fixture(scope="module")
def box_release(trumans_synth, tmp_path_factory):
    """A copy of the synthetic release whose segment B stands still at c = (0.3, 1, -0.2) in a closed box
    room 4 m wide (x, z in c +- 2 m, y in [0, 3]) with no objects."""
    dst = tmp_path_factory.mktemp("box_release") / "Data_release"
    shutil.copytree(trumans_synth.root, dst, ignore=shutil.ignore_patterns("*.mp4"))
    rel = TrumansRelease(dst)
    seg = rel.segments[1]
    c = np.array([0.3, 1.0, -0.2])
    write_obj(dst / "Scene_mesh" / f"{seg.scene}.obj", *box_mesh([c[0] - 2, 0, c[2] - 2], [c[0] + 2, 3, c[2] + 2]))
    hj = np.load(dst / "human_joints.npy")
    hj[seg.start:seg.stop, 0] = c
    np.save(dst / "human_joints.npy", hj)
    fl = np.load(dst / "object_flag.npy")
    fl[seg.start:seg.stop] = -1
    np.save(dst / "object_flag.npy", fl)
    (dst / "Object_all" / "Object_pose" / f"{seg.base}.npy").unlink()
    return TrumansRelease(dst), seg.name, c.astype(np.float32).astype(np.float64)


def test_orbit_cameras_in_a_box_room(box_release):
    rel, seg, c = box_release
    assert rel.posed_objects(rel.segment(seg).start) == []
    L = math.sqrt(3**2 + 0.6**2)
    for n, t_wall in ((4, [2.0] * 4), (3, [2.0, 2.0 / math.sin(math.radians(60)), 2.0 / math.sin(math.radians(60))])):
        cams = orbit_cameras_for(rel, seg, n, radius=3.0, height=1.6)
        old = orbit_cameras_for(rel, seg, n, radius=3.0, height=1.6, keep_inside=False)
        for k, (cam, o) in enumerate(zip(cams, old)):
            a = 2 * math.pi * k / n
            nominal = np.array([c[0] + 3 * math.sin(a), 1.6, c[2] + 3 * math.cos(a)])
            np.testing.assert_allclose(eye_of(o.world_to_cam[0]), nominal, atol=1e-6)  # the old circle
            e = eye_of(cam.world_to_cam[0])
            want = t_wall[k] * L / 3 - ORBIT_MARGIN
            assert np.linalg.norm(e - c) == pytest.approx(want, abs=1e-6), (n, k)
            np.testing.assert_allclose(e, c + (nominal - c) / L * want, atol=1e-6)
            assert (np.abs(e[[0, 2]] - c[[0, 2]]) < 2.0).all() and 0 < e[1] < 3  # inside the room
            # still looking at the centre: it projects to the principal point, same view direction
            T = cam.world_to_cam[0]
            p = T[:3, :3] @ c + T[:3, 3]
            np.testing.assert_allclose(p[:2] / p[2], [0.0, 0.0], atol=1e-9)
            np.testing.assert_allclose(T[:3, :3], o.world_to_cam[0][:3, :3], atol=1e-9)
            assert (cam.world_to_cam == T).all() and len(cam) == 40


def test_orbit_camera_against_a_wall_warns(box_release, caplog):
    rel, seg, c = box_release
    with caplog.at_level(logging.WARNING, logger="trumans_vision.cameras"):
        cams = orbit_cameras_for(rel, seg, 4, radius=3.0, height=1.6)
    assert not caplog.records
    # with min_distance 1.95 m every ray meets a wall within min_distance + margin (2.04 < 2.1)
    with caplog.at_level(logging.WARNING, logger="trumans_vision.cameras"):
        cams = orbit_cameras_for(rel, seg, 4, radius=3.0, height=1.6, min_distance=1.95)
    assert len(caplog.records) == 4 and "orbit_0 of segment" in caplog.records[0].getMessage()
    for cam in cams:  # every wall is 2 m away horizontally, 2.04 m along the ray < 1.95 + 0.15: kept at 1.95
        assert np.linalg.norm(eye_of(cam.world_to_cam[0]) - c) == pytest.approx(1.95)


def _room_bounds(rel, scene):
    """Inner x, z bounds of a synthetic room: the scene mesh's outer box less the 0.1 m wall slabs."""
    v, _ = rel.scene_mesh(scene)
    return v.min(0)[[0, 2]] + 0.1, v.max(0)[[0, 2]] - 0.1


def test_orbit_cameras_of_the_synthetic_release_see_the_person(trumans_synth):
    rel = TrumansRelease(trumans_synth.root)
    pulled = 0
    for seg in rel.segments:
        lo, hi = _room_bounds(rel, seg.scene)
        v, f = rel.scene_mesh(seg.scene)
        objs = rel.posed_objects(seg.start)
        pelvis = np.asarray(rel.human_joints[seg.start:seg.stop, 0], np.float64)
        head = np.asarray(rel.human_joints[seg.start:seg.stop, 15], np.float64)  # SMPL joint order: 15 head
        old = orbit_cameras_for(rel, seg, 4, keep_inside=False)
        for cam, o in zip(orbit_cameras_for(rel, seg, 4), old):
            e = eye_of(cam.world_to_cam[0])
            assert (e[[0, 2]] > lo).all() and (e[[0, 2]] < hi).all(), (seg.name, cam.name, e)
            assert 0 < e[1] < 2.6
            pulled += not np.allclose(e, eye_of(o.world_to_cam[0]))
            # the line of sight from the camera to the pelvis of every frame crosses no scene surface (a
            # seated pelvis may be behind the chair's backrest), that to the head no object either
            d = pelvis - e
            t = ray_mesh_hits(np.tile(e, (len(d), 1)), d, v, f, t_max=1.0)
            assert np.isinf(t).all(), (seg.name, cam.name, np.flatnonzero(np.isfinite(t)))
            d = head - e
            for mesh in [(v, f)] + [(ob.vertices, ob.faces) for ob in objs]:
                t = ray_mesh_hits(np.tile(e, (len(d), 1)), d, *mesh, t_max=1.0)
                assert np.isinf(t).all(), (seg.name, cam.name, np.flatnonzero(np.isfinite(t)))
    assert pulled >= 1  # segment B's orbit_3 was behind the x = -2.5 wall
